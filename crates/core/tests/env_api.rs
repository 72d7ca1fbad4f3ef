use sa_core::distributions::{Categorical, DiagGaussian, LN_SQRT_2PI, softplus};
use sa_core::rng::seeded;
use sa_core::{BoxSpace, Env, EnvError, ObsNormalizer, Space, Step, TimeLimit, VecEnv};

/// Counts up by the action; terminates when the count reaches 5.
struct Counter {
    x: f64,
    obs: BoxSpace,
    act: Space,
}

impl Counter {
    fn new() -> Self {
        Self {
            x: 0.0,
            obs: BoxSpace::symmetric(1, f64::INFINITY),
            act: Space::Box(BoxSpace::symmetric(1, 1.0)),
        }
    }
}

impl Env for Counter {
    fn id(&self) -> &str {
        "Counter-v0"
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.obs
    }
    fn action_space(&self) -> &Space {
        &self.act
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        self.x = seed.unwrap_or(0) as f64 * 100.0;
        vec![self.x]
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let a = sa_core::check_action(self.id(), &self.act, action)?;
        self.x += a[0];
        Ok(Step {
            obs: vec![self.x],
            reward: 1.0,
            terminated: self.x.rem_euclid(100.0) >= 5.0,
            truncated: false,
            info: vec![],
        })
    }
}

#[test]
fn time_limit_truncates_on_the_limit_step_only() {
    let mut env = TimeLimit::new(Counter::new(), 3);
    assert!(matches!(env.step(&[0.0]), Err(EnvError::NotReset(_))));
    env.reset(None);
    assert!(!env.step(&[0.0]).unwrap().truncated);
    assert!(!env.step(&[0.0]).unwrap().truncated);
    let s = env.step(&[0.0]).unwrap();
    assert!(s.truncated && !s.terminated);
    env.reset(None);
    assert_eq!(env.elapsed(), Some(0));
}

#[test]
fn terminated_and_truncated_are_both_set_on_the_limit_step_as_in_gymnasium() {
    let mut env = TimeLimit::new(Counter::new(), 5);
    env.reset(None);
    for _ in 0..4 {
        env.step(&[1.0]).unwrap();
    }
    let s = env.step(&[1.0]).unwrap();
    assert!(s.terminated && s.truncated);
}

#[test]
fn actions_are_clipped_and_bad_actions_are_errors() {
    let mut env = Counter::new();
    env.reset(None);
    assert_eq!(env.step(&[7.0]).unwrap().obs, vec![1.0]);
    assert!(matches!(
        env.step(&[1.0, 2.0]),
        Err(EnvError::ActionLength {
            expected: 1,
            got: 2,
            ..
        })
    ));
    assert!(matches!(
        env.step(&[f64::NAN]),
        Err(EnvError::NonFiniteAction { .. })
    ));
    let d = Space::Discrete(3);
    assert!(sa_core::check_action("x", &d, &[2.0]).is_ok());
    assert!(sa_core::check_action("x", &d, &[3.0]).is_err());
    assert!(sa_core::check_action("x", &d, &[0.5]).is_err());
}

#[test]
fn vec_env_auto_resets_and_keeps_the_final_observation() {
    let mut venv = VecEnv::new(vec![Counter::new(), Counter::new()]);
    assert_eq!(venv.reset(Some(0)), &[0.0, 100.0]);
    let mut finished = Vec::new();
    for t in 0..5 {
        let s = venv.step(&[1.0, 0.5]).unwrap();
        if t < 4 {
            assert!(s.final_obs.iter().all(|f| f.is_none()));
        } else {
            // env 0 reached 5 and ended: its final obs is kept, its row is the reset obs.
            assert!(s.terminated[0] && !s.terminated[1]);
            assert_eq!(s.final_obs[0], Some(vec![5.0]));
            assert_eq!(s.obs[0], 0.0);
            assert_eq!(s.obs[1], 102.5);
            finished = s.episodes.clone();
        }
    }
    assert_eq!(finished.len(), 1);
    assert_eq!(
        (finished[0].env_index, finished[0].ret, finished[0].length),
        (0, 5.0, 5)
    );
}

#[test]
fn normalizer_matches_the_batch_statistics_and_clips() {
    let mut n = ObsNormalizer::new(2);
    let batch = [1.0, 10.0, 3.0, 20.0, 5.0, 30.0];
    n.update(&batch);
    // count 1e-4 of prior (mean 0, var 1) barely moves the batch statistics.
    assert!((n.mean[0] - 3.0).abs() < 1e-3 && (n.mean[1] - 20.0).abs() < 1e-2);
    assert!((n.var[0] - 8.0 / 3.0).abs() < 1e-2);
    let z = n.normalize(&[3.0, 20.0 + 1e6]);
    assert!(z[0].abs() < 1e-3);
    assert_eq!(z[1], 10.0);
    let frozen = ObsNormalizer {
        frozen: true,
        ..n.clone()
    };
    let mut f2 = frozen.clone();
    f2.update(&[100.0, 100.0]);
    assert_eq!(f2, frozen);
    let json = serde_json::to_string(&n).unwrap();
    assert_eq!(serde_json::from_str::<ObsNormalizer>(&json).unwrap(), n);
}

#[test]
fn gaussian_matches_closed_forms() {
    let (mean, std) = ([0.5, -1.0], [0.3, 2.0]);
    let g = DiagGaussian::new(&mean, &std);
    let a = [0.2, 1.0];
    let expected: f64 = (0..2)
        .map(|i| {
            let z: f64 = (a[i] - mean[i]) / std[i];
            -0.5 * z * z - std[i].ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
        })
        .sum();
    assert!((g.log_prob(&a) - expected).abs() < 1e-12);
    let h: f64 = std
        .iter()
        .map(|s| 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * s * s).ln())
        .sum();
    assert!((g.entropy() - h).abs() < 1e-12);
    assert!((LN_SQRT_2PI - (2.0 * std::f64::consts::PI).sqrt().ln()).abs() < 1e-15);
    // Sample moments.
    let mut rng = seeded(3, 0);
    let n = 20_000;
    let xs: Vec<Vec<f64>> = (0..n).map(|_| g.sample(&mut rng)).collect();
    for i in 0..2 {
        let m = xs.iter().map(|x| x[i]).sum::<f64>() / n as f64;
        let v = xs.iter().map(|x| (x[i] - m).powi(2)).sum::<f64>() / n as f64;
        assert!((m - mean[i]).abs() < 0.05, "mean {m}");
        assert!(
            (v.sqrt() - std[i]).abs() < 0.05 * std[i] + 0.01,
            "std {}",
            v.sqrt()
        );
    }
    assert!((softplus(0.0) - 2f64.ln()).abs() < 1e-12);
    assert_eq!(softplus(50.0), 50.0);
}

#[test]
fn categorical_matches_closed_forms() {
    let c = Categorical::from_logits(&[1.0, 2.0, 3.0]);
    let z: f64 = [1f64, 2.0, 3.0].iter().map(|l| l.exp()).sum();
    let p: Vec<f64> = [1f64, 2.0, 3.0].iter().map(|l| l.exp() / z).collect();
    for k in 0..3 {
        assert!((c.log_prob(k) - p[k].ln()).abs() < 1e-12);
    }
    let h = -p.iter().map(|q| q * q.ln()).sum::<f64>();
    assert!((c.entropy() - h).abs() < 1e-12);
    assert_eq!(c.mode(), 2);
    let mut rng = seeded(5, 0);
    let mut counts = [0usize; 3];
    for _ in 0..30_000 {
        counts[c.sample(&mut rng)] += 1;
    }
    for k in 0..3 {
        assert!((counts[k] as f64 / 30_000.0 - p[k]).abs() < 0.01);
    }
    // A class with zero probability is never drawn.
    let c = Categorical::from_logits(&[0.0, f64::NEG_INFINITY]);
    assert!((0..1000).all(|_| c.sample(&mut rng) == 0));
}
