//! The action decoder `P(a_t | s_t, o_hat_t)` (docs/decisions.md §4.1, Eq. 13-14): one FFN for
//! every skill on `concat[s, o_hat]`, a Gaussian head (tanh mean, softplus state-independent
//! std) or a categorical head. Shapes, the closed-form densities, and where gradients go.

use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};
use sa_action_decoder::{ActionDecoder, ActionDecoderConfig, ActionDist, ActionHead};
use sa_core::nn::to_vec;
use sa_core::rng::{seeded, uniform};

const OBS: usize = 3;
const E: usize = 6;
const LN_2PI: f64 = 1.8378770664093453;

fn dev() -> Device {
    Device::flex()
}

fn decoder(head: ActionHead, std_init: f64, d: &Device) -> ActionDecoder {
    ActionDecoderConfig::new(OBS, E, head)
        .with_hidden(vec![16, 16])
        .with_std_init(std_init)
        .with_seed(3)
        .init(d)
}

fn rand(rows: usize, cols: usize, seed: u64, lo: f64, hi: f64, d: &Device) -> Tensor<2> {
    let mut rng = seeded(seed, 2);
    let v: Vec<f32> = (0..rows * cols)
        .map(|_| uniform(&mut rng, lo, hi) as f32)
        .collect();
    Tensor::from_data(TensorData::new(v, [rows, cols]), d)
}

fn gaussian(dist: ActionDist) -> sa_core::distributions::DiagGaussianTensor {
    match dist {
        ActionDist::Gaussian(g) => g,
        ActionDist::Categorical(_) => panic!("expected a Gaussian head"),
    }
}

fn softplus(x: f64) -> f64 {
    (1.0 + x.exp()).ln()
}

#[test]
fn gaussian_head_has_the_action_dim_and_a_positive_state_independent_softplus_std() {
    let d = dev();
    for (std_init, a) in [(0.0, 2), (-3.0, 4), (1.5, 1)] {
        let dec = decoder(ActionHead::Gaussian { dim: a }, std_init, &d);
        let g = gaussian(dec.forward(rand(5, OBS, 1, -1.0, 1.0, &d), rand(5, E, 2, -1.0, 1.0, &d)));
        assert_eq!(g.mean.dims(), [5, a]);
        // One std per action dimension, shared by every state: [1, A].
        assert_eq!(g.std.dims(), [1, a]);
        for s in to_vec(g.std) {
            assert!(s > 0.0);
            assert!((s as f64 - softplus(std_init)).abs() < 1e-6, "{s}");
        }
    }
    // std_init 0 gives DAC's initial std, softplus(0) = ln 2.
    let dec = decoder(ActionHead::Gaussian { dim: 1 }, 0.0, &d);
    let g = gaussian(dec.forward(rand(1, OBS, 1, -1.0, 1.0, &d), rand(1, E, 2, -1.0, 1.0, &d)));
    assert!((to_vec(g.std)[0] - std::f32::consts::LN_2).abs() < 1e-6);
}

#[test]
fn gaussian_mean_is_squashed_into_minus_one_one_by_tanh() {
    let d = dev();
    let mut dec = decoder(ActionHead::Gaussian { dim: 3 }, 0.0, &d);
    // Blow the output layer up so that the pre-activation is far outside [-1, 1].
    dec.out.weight = Param::from_tensor(dec.out.weight.val().mul_scalar(1e5));
    let g = gaussian(dec.forward(
        rand(16, OBS, 4, -5.0, 5.0, &d),
        rand(16, E, 5, -5.0, 5.0, &d),
    ));
    let mean = to_vec(g.mean);
    assert!(mean.iter().all(|m| m.abs() <= 1.0), "{mean:?}");
    assert!(mean.iter().any(|m| m.abs() > 0.99), "{mean:?}");
}

#[test]
fn gaussian_log_prob_and_entropy_are_the_closed_form_diagonal_gaussian() {
    let d = dev();
    let a = 3;
    let dec = decoder(ActionHead::Gaussian { dim: a }, -0.7, &d);
    let b = 4;
    let dist = dec.forward(rand(b, OBS, 6, -2.0, 2.0, &d), rand(b, E, 7, -1.0, 1.0, &d));
    let g = gaussian(dist.clone());
    let mean = to_vec(g.mean.clone());
    let std = to_vec(g.std.clone());
    for (k, actions) in [
        rand(b, a, 8, -1.0, 1.0, &d),
        rand(b, a, 9, -3.0, 3.0, &d),
        g.mean.clone(),
    ]
    .into_iter()
    .enumerate()
    {
        let act = to_vec(actions.clone());
        let lp = to_vec(dist.log_prob(actions));
        assert_eq!(lp.len(), b);
        for r in 0..b {
            let want: f64 = (0..a)
                .map(|j| {
                    let (x, m, s) = (act[r * a + j] as f64, mean[r * a + j] as f64, std[j] as f64);
                    -0.5 * ((x - m) / s).powi(2) - s.ln() - 0.5 * LN_2PI
                })
                .sum();
            assert!(
                (lp[r] as f64 - want).abs() < 1e-5,
                "set {k} row {r}: {} vs {want}",
                lp[r]
            );
        }
    }
    let h = to_vec(dist.entropy());
    let want: f64 = std
        .iter()
        .map(|s| (*s as f64).ln() + 0.5 + 0.5 * LN_2PI)
        .sum();
    for v in h {
        assert!((v as f64 - want).abs() < 1e-5);
    }
}

#[test]
fn categorical_head_gives_normalised_log_probs_and_picks_the_class_of_each_row() {
    let d = dev();
    let n = 5;
    let dec = decoder(ActionHead::Categorical { n }, 0.0, &d);
    assert!(
        dec.std_param.is_none(),
        "a categorical head has no std parameter"
    );
    let b = 4;
    let dist = dec.forward(
        rand(b, OBS, 10, -2.0, 2.0, &d),
        rand(b, E, 11, -1.0, 1.0, &d),
    );
    let c = match &dist {
        ActionDist::Categorical(c) => c.clone(),
        ActionDist::Gaussian(_) => panic!("expected a categorical head"),
    };
    assert_eq!(c.log_probs.dims(), [b, n]);
    let lp = to_vec(c.log_probs.clone());
    for row in lp.chunks(n) {
        let total: f64 = row.iter().map(|l| (*l as f64).exp()).sum();
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        assert!(row.iter().all(|l| *l <= 0.0));
    }
    // Discrete actions come as [B, 1] floats holding class indices.
    let classes = [4.0f32, 0.0, 2.0, 4.0];
    let actions = Tensor::<2>::from_data(TensorData::new(classes.to_vec(), [b, 1]), &d);
    let idx = to_vec(ActionDecoder::classes(actions.clone()).float());
    assert_eq!(idx, classes.to_vec());
    let got = to_vec(dist.log_prob(actions));
    for (r, k) in classes.iter().enumerate() {
        assert_eq!(got[r], lp[r * n + *k as usize], "row {r}");
    }
    // Entropy: -sum p log p; at init (output layer scaled 1e-3) close to ln n.
    let h = to_vec(dist.entropy());
    for (r, row) in lp.chunks(n).enumerate() {
        let want: f64 = -row
            .iter()
            .map(|l| (*l as f64).exp() * *l as f64)
            .sum::<f64>();
        assert!((h[r] as f64 - want).abs() < 1e-5);
        assert!((want - (n as f64).ln()).abs() < 1e-3);
    }
}

#[test]
fn one_decoder_serves_every_skill_its_output_depends_on_the_context() {
    let d = dev();
    let dec = decoder(ActionHead::Gaussian { dim: 2 }, 0.0, &d);
    let x = rand(1, OBS, 12, -1.0, 1.0, &d).repeat_dim(0, 2);
    let ctx = rand(2, E, 13, -1.0, 1.0, &d);
    let mean = to_vec(gaussian(dec.forward(x.clone(), ctx)).mean);
    assert!(
        (mean[0] - mean[2]).abs() + (mean[1] - mean[3]).abs() > 1e-7,
        "two skill contexts, same state: same mean {mean:?}"
    );
    // Rows do not interact: a row decoded alone equals the same row in a batch.
    let ctx = rand(2, E, 13, -1.0, 1.0, &d);
    let alone =
        to_vec(gaussian(dec.forward(x.slice([0..1, 0..OBS]), ctx.slice([0..1, 0..E]))).mean);
    assert!((alone[0] - mean[0]).abs() < 1e-7 && (alone[1] - mean[1]).abs() < 1e-7);
}

#[test]
fn std_parameter_gets_the_closed_form_gradient_of_the_log_prob() {
    // d/d rho sum_b log N(a_b; m_b, softplus(rho)) = sum_b ((a - m)^2 / s^2 - 1) / s * sigmoid(rho)
    // per action dimension: the std is trained by the log-probability, through softplus.
    let d = dev().autodiff();
    let rho = [-0.5f64, 0.8];
    let mut dec = decoder(ActionHead::Gaussian { dim: 2 }, 0.0, &d);
    dec.std_param = Some(Param::from_data(
        TensorData::new(rho.iter().map(|v| *v as f32).collect::<Vec<_>>(), [2]),
        &d,
    ));
    let b = 3;
    let dist = dec.forward(
        rand(b, OBS, 14, -1.0, 1.0, &d),
        rand(b, E, 15, -1.0, 1.0, &d),
    );
    let g = gaussian(dist.clone());
    let mean = to_vec(g.mean.clone());
    let actions = rand(b, 2, 16, -2.0, 2.0, &d);
    let act = to_vec(actions.clone());
    let grads = dist.log_prob(actions).sum().backward();
    let got = to_vec(
        dec.std_param
            .as_ref()
            .unwrap()
            .val()
            .grad(&grads)
            .expect("std parameter gets a gradient"),
    );
    for j in 0..2 {
        let s = softplus(rho[j]);
        let sig = 1.0 / (1.0 + (-rho[j]).exp());
        let want: f64 = (0..b)
            .map(|r| {
                let z = (act[r * 2 + j] as f64 - mean[r * 2 + j] as f64) / s;
                (z * z - 1.0) / s * sig
            })
            .sum();
        assert!(
            (got[j] as f64 - want).abs() < 1e-4 * want.abs().max(1.0),
            "{} vs {want}",
            got[j]
        );
    }
    // The body and the mean layer are trained too.
    assert!(dec.out.weight.val().grad(&grads).is_some());
    assert!(dec.body.layers[0].weight.val().grad(&grads).is_some());
}

#[test]
fn the_log_prob_passes_a_gradient_to_the_skill_context() {
    // The action loss reaches W_S through o_hat_t (Eq. 13-14): the context input gets a gradient.
    let d = dev().autodiff();
    let dec = decoder(ActionHead::Categorical { n: 3 }, 0.0, &d);
    let ctx = rand(2, E, 17, -1.0, 1.0, &d).require_grad();
    let dist = dec.forward(rand(2, OBS, 18, -1.0, 1.0, &d), ctx.clone());
    let actions = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 2.0], [2, 1]), &d);
    let grads = dist.log_prob(actions).sum().backward();
    let g = to_vec(ctx.grad(&grads).expect("context gets a gradient"));
    assert!(g.iter().any(|v| v.abs() > 0.0), "{g:?}");
}
