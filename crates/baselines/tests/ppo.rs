use burn::tensor::Device;
use sa_baselines::{FlatPpoConfig, PpoAgent};
use sa_core::rng::seeded;
use sa_core::{Env, VecEnv, VecNormalize};
use sa_ppo::{Metrics, PpoConfig, Trainer};

fn get(m: &Metrics, k: &str) -> f64 {
    m.iter()
        .find(|(n, _)| n == k)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

fn run(env_id: &str, lr: f64) -> Metrics {
    run_with(env_id, lr, FlatPpoConfig::default())
}

fn run_with(env_id: &str, lr: f64, cfg: FlatPpoConfig) -> Metrics {
    let env = sa_envs::make(env_id).unwrap();
    let d = env.observation_space().dim();
    let ppo = PpoConfig {
        rollout_length: 256,
        epochs: 1,
        lr,
        ..PpoConfig::default()
    };
    let agent = PpoAgent::new(
        d,
        env.action_space().clone(),
        cfg,
        ppo,
        &mut seeded(0, 0),
        &Device::flex(),
    );
    let mut t = Trainer::new(agent, VecNormalize::new(VecEnv::new(vec![env])), 1);
    t.rollout(|_, _| {}).unwrap();
    t.update().unwrap()
}

#[test]
fn ratio_is_one_in_the_first_update_step_for_both_heads() {
    for env in ["Pendulum-v1", "CartPole-v1"] {
        let m = run(env, 1e-12);
        assert!(get(&m, "losses/approx_kl").abs() < 1e-5, "{env}: {m:?}");
        assert_eq!(get(&m, "losses/clipfrac"), 0.0, "{env}");
        assert!(get(&m, "losses/entropy") > 0.0);
    }
}

#[test]
fn the_relu_gate_changes_the_update_and_tanh_stays_the_default() {
    use sa_core::nn::Activation;
    assert_eq!(FlatPpoConfig::default().activation, Activation::Tanh);
    let relu = FlatPpoConfig {
        activation: Activation::Relu,
        ..FlatPpoConfig::default()
    };
    assert_ne!(
        run("Pendulum-v1", 3e-4),
        run_with("Pendulum-v1", 3e-4, relu)
    );
}
