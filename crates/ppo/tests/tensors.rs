use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::distributions::{Categorical, CategoricalTensor, DiagGaussian, DiagGaussianTensor};
use sa_core::nn::{Init, linear, orthogonal, to_vec};
use sa_core::rng::seeded;
use sa_ppo::{Adam, AdamConfig, check_snapshot, clipped_surrogate, load_snapshot, snapshot};

fn dev() -> Device {
    Device::flex()
}

fn t1(v: &[f32]) -> Tensor<1> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), &dev())
}

fn scalar(t: Tensor<1>) -> f32 {
    to_vec(t)[0]
}

#[test]
fn tensor_distributions_match_the_closed_forms() {
    let mean = vec![0.5f32, -1.0, 0.1, 0.2];
    let std = vec![0.3f32, 2.0];
    let acts = vec![0.2f32, 1.0, -0.4, 0.0];
    let g = DiagGaussianTensor::new(
        Tensor::from_data(TensorData::new(mean.clone(), [2, 2]), &dev()),
        Tensor::from_data(TensorData::new(std.clone(), [1, 2]), &dev()),
    );
    let lp = to_vec(g.log_prob(Tensor::from_data(
        TensorData::new(acts.clone(), [2, 2]),
        &dev(),
    )));
    let h = to_vec(g.entropy());
    let s64: Vec<f64> = std.iter().map(|v| *v as f64).collect();
    for r in 0..2 {
        let m: Vec<f64> = mean[2 * r..2 * r + 2].iter().map(|v| *v as f64).collect();
        let a: Vec<f64> = acts[2 * r..2 * r + 2].iter().map(|v| *v as f64).collect();
        let cpu = DiagGaussian::new(&m, &s64);
        assert!((lp[r] as f64 - cpu.log_prob(&a)).abs() < 1e-5);
        assert!((h[r] as f64 - cpu.entropy()).abs() < 1e-5);
    }
    let logits = vec![1.0f32, 2.0, 3.0, 0.0, 0.0, -1.0];
    let c = CategoricalTensor::from_logits(Tensor::from_data(
        TensorData::new(logits.clone(), [2, 3]),
        &dev(),
    ));
    let lp = to_vec(c.log_prob(Tensor::<1, Int>::from_data(
        TensorData::new(vec![2i64, 1], [2]),
        &dev(),
    )));
    let h = to_vec(c.entropy());
    for (r, k) in [(0usize, 2usize), (1, 1)] {
        let row: Vec<f64> = logits[3 * r..3 * r + 3].iter().map(|v| *v as f64).collect();
        let cpu = Categorical::from_logits(&row);
        assert!((lp[r] as f64 - cpu.log_prob(k)).abs() < 1e-5);
        assert!((h[r] as f64 - cpu.entropy()).abs() < 1e-5);
    }
}

#[test]
fn ppo_ratio_is_one_before_the_first_step_and_clipping_acts_only_outside_the_band() {
    let logp = t1(&[-1.0, -2.0, -0.5]);
    let adv = t1(&[1.0, -1.0, 2.0]);
    let s = clipped_surrogate(logp.clone(), logp, adv, 0.2);
    assert!((scalar(s.loss) + (1.0 - 1.0 + 2.0) / 3.0).abs() < 1e-6);
    assert_eq!(scalar(s.approx_kl), 0.0);
    assert_eq!(scalar(s.clipfrac), 0.0);

    // ratios e^{0.5} = 1.65 (A>0: clipped to 1.2), e^{-0.5} = 0.61 (A>0: unclipped, min),
    // e^{0.1} = 1.105 (inside the band).
    let new = t1(&[0.5, -0.5, 0.1]);
    let old = t1(&[0.0, 0.0, 0.0]);
    let adv = t1(&[1.0, 1.0, 1.0]);
    let s = clipped_surrogate(new, old, adv, 0.2);
    let expected = -(1.2 + (-0.5f32).exp() + 0.1f32.exp()) / 3.0;
    assert!((scalar(s.loss) - expected).abs() < 1e-5);
    assert!((scalar(s.clipfrac) - 2.0 / 3.0).abs() < 1e-6);

    // Negative advantage, ratio below 1 - eps: the clipped term (0.8 * A) is the min.
    let s = clipped_surrogate(t1(&[-0.5]), t1(&[0.0]), t1(&[-1.0]), 0.2);
    assert!((scalar(s.loss) - 0.8).abs() < 1e-6);
}

#[derive(Module, Debug)]
struct Two {
    a: Param<Tensor<1>>,
    b: Param<Tensor<1>>,
}

#[test]
fn adam_matches_the_pytorch_update_and_clips_the_global_norm() {
    let d = dev().autodiff();
    let m = Two {
        a: Param::from_data(TensorData::new(vec![1.0f32, 2.0], [2]), &d),
        b: Param::from_data(TensorData::new(vec![-1.0f32], [1]), &d),
    };
    // loss = 3 a0 + 4 a1 + 12 b: gradient (3, 4, 12), global norm 13.
    let loss = (m.a.val() * t1(&[3.0, 4.0]).to_device(&d)).sum() + m.b.val().mul_scalar(12.0).sum();
    let cfg = AdamConfig {
        lr: 0.1,
        max_grad_norm: Some(1.3),
        ..AdamConfig::default()
    };
    let mut adam = Adam::new(cfg);
    let (m, norm) = adam.step(m, loss.backward());
    assert!((norm - 13.0).abs() < 1e-4);
    // Step 1 of Adam moves every coordinate by lr * sign(g) (m_hat / sqrt(v_hat) = +-1, eps
    // aside), whatever the clip scale: check the values, then that the clip changed v.
    let a = to_vec(m.a.val());
    let b = to_vec(m.b.val());
    let scale = 1.3 / (13.0 + 1e-6);
    for (x, (x0, g)) in a
        .iter()
        .chain(&b)
        .zip([(1.0, 3.0), (2.0, 4.0), (-1.0, 12.0)])
    {
        let gc = g * scale;
        let expected = x0 - 0.1 * gc / (gc + 1e-5);
        assert!((*x as f64 - expected).abs() < 1e-6, "{x} vs {expected}");
    }
    let state = adam.state();
    let v0 = state.moments[0].as_ref().unwrap().1[0] as f64;
    assert!((v0 - 0.001 * (3.0 * scale).powi(2)).abs() < 1e-9);
    // The state round-trips into an optimiser that continues identically.
    let restored = Adam::from_state(cfg, state.clone());
    assert_eq!(restored.state(), state);
}

#[test]
fn snapshots_round_trip_and_refuse_other_shapes() {
    let d = dev();
    let mut rng = seeded(1, 0);
    let l: Linear = linear(3, 2, Init::TorchDefault, &mut rng, &d);
    let snap = snapshot(&l);
    assert_eq!(snap.len(), 2);
    let other = linear(3, 2, Init::TorchDefault, &mut rng, &d);
    let loaded = load_snapshot(other, &snap).unwrap();
    assert_eq!(snapshot(&loaded), snap);
    let wrong = linear(4, 2, Init::TorchDefault, &mut rng, &d);
    let e = check_snapshot(&wrong, &snap).unwrap_err().to_string();
    assert!(e.contains("shape"), "{e}");
}

#[test]
fn orthogonal_init_has_orthonormal_rows_or_columns() {
    let mut rng = seeded(2, 0);
    for (r, c) in [(5, 3), (3, 5), (4, 4)] {
        let w = orthogonal(r, c, &mut rng);
        let (n, m, by_col) = if r >= c { (r, c, true) } else { (c, r, false) };
        for i in 0..m {
            for j in 0..m {
                let dot: f64 = (0..n)
                    .map(|k| {
                        let (x, y) = if by_col {
                            (w[k * c + i], w[k * c + j])
                        } else {
                            (w[i * c + k], w[j * c + k])
                        };
                        x * y
                    })
                    .sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-9);
            }
        }
    }
}
