//! `sa train` is the library's training loop (`sa_ppo::Trainer` on `sa_core::VecNormalize`) inside
//! a run directory, nothing else: the same config run in process with the library alone gives
//! every row of the run's `metrics.csv`, timing rows aside. Examples and tests use the same
//! `Trainer`, so no copy of the loop can drift from what `sa train` does.

mod common;

use common::{Tmp, deterministic_metrics, sa, stderr};
use sa_core::VecNormalize;
use sa_experiments::agents::make_agent;
use sa_experiments::algo::Algo;
use sa_experiments::config::TrainConfig;
use sa_experiments::train::make_envs;
use sa_ppo::Trainer;
use sa_run::metrics::{
    EPISODIC_LENGTH, EPISODIC_RETURN, ITERATION, ROLLOUT_SECONDS, SPS, UPDATE_SECONDS,
};

/// The rows `sa train` writes, computed by the library: episodes at the step they ended, then
/// the update's metrics (logged every iteration with the defaults).
fn library_rows(cfg: &TrainConfig) -> String {
    let envs = VecNormalize::new(make_envs(cfg).unwrap());
    let agent = make_agent(cfg, envs.obs_dim(), &envs.action_space().clone());
    let mut t = Trainer::new(agent, envs, cfg.seed);
    let mut rows = vec!["global_step,metric,value".to_string()];
    while t.global_step < cfg.total_steps {
        let mut episodes = Vec::new();
        let m = t
            .iteration(|step, eps| episodes.extend(eps.iter().map(|e| (step, e.ret, e.length))))
            .unwrap();
        for (step, ret, len) in episodes {
            rows.push(format!("{step},{EPISODIC_RETURN},{ret}"));
            rows.push(format!("{step},{EPISODIC_LENGTH},{}", len as f64));
        }
        let timing = [SPS, ROLLOUT_SECONDS, UPDATE_SECONDS];
        for (k, v) in m.iter().filter(|(k, _)| !timing.contains(&k.as_str())) {
            rows.push(format!("{},{k},{v}", t.global_step));
        }
        assert!(m.iter().any(|(k, _)| k == ITERATION));
    }
    rows.join("\n")
}

#[test]
fn sa_train_is_the_library_trainer_inside_a_run_directory() {
    for (algo, env) in [(Algo::Sa, "Pendulum-v1"), (Algo::Dac, "rapier/Reacher-v0")] {
        let mut cfg = TrainConfig::defaults_for(algo);
        cfg.env = env.into();
        cfg.total_steps = 3 * 512;
        cfg.seed = 5;
        cfg.ppo.rollout_length = 512;
        let out = Tmp::new(&format!("trainer-{}", algo.name()));
        let run = out.join("run");
        let steps = cfg.total_steps.to_string();
        let o = sa(&[
            "train",
            "--algo",
            algo.name(),
            "--env",
            env,
            "--steps",
            &steps,
            "--seed",
            "5",
            "--set",
            "ppo.rollout_length=512",
            "--no-tensorboard",
            "--out",
            run.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let expected = library_rows(&cfg);
        let got = deterministic_metrics(&run);
        assert!(got.lines().count() > 20, "{got}");
        assert_eq!(
            got,
            expected,
            "{}: sa train and the library Trainer differ",
            algo.name()
        );
    }
}
