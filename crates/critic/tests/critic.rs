//! The critic (docs/decisions.md §4.1): `Q_O(s, o_hat) = FFN(concat[s, o_hat])` (Eq. 15), `q_all`
//! for every skill at once, and the skill value upon arrival
//! `V[s, o_hat_prev] = sum_o P(o | s, o_hat_prev) Q_O(s, W_S[o])` (Eq. 5).

use burn::module::Param;
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::nn::to_vec;
use sa_core::rng::{seeded, uniform};
use sa_critic::{SkillCritic, SkillCriticConfig, v_arrival};

const OBS: usize = 3;
const E: usize = 5;
const M: usize = 4;

fn dev() -> Device {
    Device::flex()
}

fn critic(d: &Device) -> SkillCritic {
    SkillCriticConfig::new(OBS, E)
        .with_hidden(vec![16, 16])
        .with_seed(11)
        .init(d)
}

fn rand(rows: usize, cols: usize, seed: u64, d: &Device) -> Tensor<2> {
    let mut rng = seeded(seed, 3);
    let v: Vec<f32> = (0..rows * cols)
        .map(|_| uniform(&mut rng, -1.5, 1.5) as f32)
        .collect();
    Tensor::from_data(TensorData::new(v, [rows, cols]), d)
}

fn t2(v: &[f32], rows: usize, cols: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), d)
}

#[test]
fn forward_is_one_q_value_per_sample() {
    let d = dev();
    let c = critic(&d);
    let q = c.forward(rand(6, OBS, 1, &d), rand(6, E, 2, &d));
    assert_eq!(q.dims(), [6]);
    // Output layer scaled by 1e-3: the first values are small, but not all zero.
    let q = to_vec(q);
    assert!(q.iter().all(|v| v.abs() < 0.1), "{q:?}");
    assert!(q.iter().any(|v| v.abs() > 0.0), "{q:?}");
}

#[test]
fn q_all_is_b_by_m_and_entry_b_o_is_q_of_sample_b_with_skill_row_o() {
    // Guards the expand/reshape of q_all: sample index major, skill index minor.
    let d = dev();
    let c = critic(&d);
    let b = 3;
    let obs = rand(b, OBS, 3, &d);
    let w_s = rand(M, E, 4, &d);
    let q = c.q_all(obs.clone(), w_s.clone());
    assert_eq!(q.dims(), [b, M]);
    let q = to_vec(q);
    for i in 0..b {
        for o in 0..M {
            let one = c.forward(
                obs.clone().slice([i..i + 1, 0..OBS]),
                w_s.clone().slice([o..o + 1, 0..E]),
            );
            let want = to_vec(one)[0];
            assert!(
                (q[i * M + o] - want).abs() < 1e-7,
                "Q[{i}, {o}] = {} but Q_O(s_{i}, W_S[{o}]) = {want}",
                q[i * M + o]
            );
        }
    }
    // Different skills give different values for the same state (the context is an input).
    for i in 0..b {
        let row = &q[i * M..(i + 1) * M];
        assert!(row.iter().any(|v| (v - row[0]).abs() > 1e-9), "{row:?}");
    }
}

#[test]
fn v_arrival_is_the_row_wise_expectation_of_q_under_the_skill_policy() {
    let d = dev();
    // Rows: a generic distribution, a one-hot (V = Q of that skill), the uniform one (the mean).
    #[rustfmt::skip]
    let probs = [
        0.1f32, 0.2, 0.3, 0.4,
        1.0, 0.0, 0.0, 0.0,
        0.25, 0.25, 0.25, 0.25,
    ];
    #[rustfmt::skip]
    let q = [
        1.0f32, -2.0, 3.0, 0.5,
        7.0, 100.0, -100.0, 3.0,
        4.0, 8.0, -2.0, 2.0,
    ];
    let v = v_arrival(t2(&probs, 3, M, &d), t2(&q, 3, M, &d));
    assert_eq!(v.dims(), [3]);
    let v = to_vec(v);
    let want = [0.1 - 0.4 + 0.9 + 0.2, 7.0, 3.0];
    for (got, want) in v.iter().zip(want) {
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }
    // With the critic's own Q and a random distribution, same rule.
    let c = critic(&d);
    let q = c.q_all(rand(2, OBS, 5, &d), rand(M, E, 6, &d));
    let logits = rand(2, M, 7, &d);
    let p = burn::tensor::activation::softmax(logits, 1);
    let v = to_vec(v_arrival(p.clone(), q.clone()));
    let (p, q) = (to_vec(p), to_vec(q));
    for r in 0..2 {
        let want: f64 = (0..M)
            .map(|o| p[r * M + o] as f64 * q[r * M + o] as f64)
            .sum();
        assert!((v[r] as f64 - want).abs() < 1e-7);
    }
}

#[test]
fn v_arrival_passes_gradients_to_both_the_probabilities_and_q() {
    // dV/dP = Q and dV/dQ = P: the skill policy can learn through V and the critic through Q.
    let d = dev().autodiff();
    let p = [0.1f32, 0.2, 0.3, 0.4, 0.7, 0.1, 0.1, 0.1];
    let q = [1.0f32, -2.0, 3.0, 0.5, 2.0, 4.0, 6.0, -8.0];
    let pt = t2(&p, 2, M, &d).require_grad();
    let qt = t2(&q, 2, M, &d).require_grad();
    let grads = v_arrival(pt.clone(), qt.clone()).sum().backward();
    assert_eq!(to_vec(pt.grad(&grads).expect("dV/dP")), q.to_vec());
    assert_eq!(to_vec(qt.grad(&grads).expect("dV/dQ")), p.to_vec());
}

#[test]
fn q_all_passes_gradients_to_the_skill_rows_and_the_critic_but_not_to_a_detached_w_s() {
    let d = dev().autodiff();
    let c = critic(&d);
    let obs = rand(2, OBS, 8, &d);
    let w_s = rand(M, E, 9, &d).require_grad();
    let grads = c.q_all(obs.clone(), w_s.clone()).sum().backward();
    let g = to_vec(w_s.grad(&grads).expect("W_S gets a gradient through Q_O"));
    // Every skill row is evaluated, so every row gets a gradient.
    for (o, row) in g.chunks(E).enumerate() {
        assert!(row.iter().any(|v| v.abs() > 0.0), "row {o}: {row:?}");
    }
    assert!(c.head.weight.val().grad(&grads).is_some());
    assert!(c.body.layers[0].weight.val().grad(&grads).is_some());
    // A detached W_S (what a caller passes when only the critic should learn) gets none.
    let w_s = rand(M, E, 9, &d).require_grad();
    let grads = c.q_all(obs, w_s.clone().detach()).sum().backward();
    assert!(w_s.grad(&grads).is_none());
    assert!(c.head.weight.val().grad(&grads).is_some());
}

fn assert_close(what: &str, got: Vec<f32>, want: Vec<f32>) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    let scale = want.iter().fold(0f32, |a, v| a.max(v.abs()));
    assert!(scale > 0.0, "{what}: all zero");
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-5 * scale,
            "{what}[{i}]: {g} vs {w} (scale {scale})"
        );
    }
}

#[test]
fn q_all_equals_the_critic_at_every_skill() {
    // q_all splits the first layer's product, s W_s once per sample and W_S W_e + b once per
    // skill: the same values and gradients as the concatenated rows, up to the order of the
    // first layer's sums. The paper's sizes (HalfCheetah's 17-wide state, E = 40, 64-64) at
    // M = 64, and a one-skill, one-sample case.
    let d = dev().autodiff();
    for (b, s, m, seed) in [(37, 17, 64, 21), (1, 3, 1, 22)] {
        let mut c = SkillCriticConfig::new(s, 40).with_seed(seed).init(&d);
        // Biases start at zero: give every layer one, so that the values exercise them too.
        let layers = c.body.layers.iter_mut().chain([&mut c.head]);
        for (i, layer) in layers.enumerate() {
            let [_, width] = layer.weight.dims();
            let bias = rand(1, width, seed + 10 + i as u64, &d).reshape([width]);
            layer.bias = Some(Param::from_tensor(bias));
        }
        let obs = rand(b, s, seed + 1, &d).require_grad();
        let w_s = rand(m, 40, seed + 2, &d).require_grad();
        let weights = rand(b, m, seed + 3, &d); // a loss that reads every entry differently
        let run = |q: Tensor<2>| {
            let grads = (q.clone() * weights.clone()).sum().backward();
            let grad = |t: Tensor<2>| to_vec(t.grad(&grads).expect("a gradient"));
            let bias = |l: &Linear| {
                let b = l.bias.as_ref().expect("a bias").val();
                to_vec(b.grad(&grads).expect("a gradient"))
            };
            let [first, second] = [&c.body.layers[0], &c.body.layers[1]];
            [
                to_vec(q),
                grad(obs.clone()),
                grad(w_s.clone()),
                grad(first.weight.val()),
                bias(first),
                grad(second.weight.val()),
                bias(second),
                grad(c.head.weight.val()),
                bias(&c.head),
            ]
        };
        let got = run(c.q_all(obs.clone(), w_s.clone()));
        let want = run(c.q_all_concatenated(obs.clone(), w_s.clone()));
        let names = [
            "Q", "dobs", "dW_S", "dW_1", "db_1", "dW_2", "db_2", "dW_head", "db_head",
        ];
        for ((name, g), w) in names.iter().zip(got).zip(want) {
            assert_close(&format!("b={b} m={m} {name}"), g, w);
        }
    }
}
