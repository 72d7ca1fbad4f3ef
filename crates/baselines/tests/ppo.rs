use burn::tensor::Device;
use sa_baselines::{FlatPpoConfig, PpoAgent};
use sa_core::rng::seeded;
use sa_core::{Env, ObsNormalizer};
use sa_ppo::{Agent, Metrics, Outcome, PpoConfig};

fn get(m: &Metrics, k: &str) -> f64 {
    m.iter()
        .find(|(n, _)| n == k)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

fn run(env_id: &str, lr: f64) -> Metrics {
    let mut env = sa_envs::make(env_id).unwrap();
    let d = env.observation_space().dim();
    let ppo = PpoConfig {
        rollout_length: 256,
        epochs: 1,
        lr,
        ..PpoConfig::default()
    };
    let mut agent = PpoAgent::new(
        d,
        env.action_space().clone(),
        FlatPpoConfig::default(),
        ppo,
        &mut seeded(0, 0),
        &Device::flex(),
    );
    let mut rng = seeded(1, 0);
    let mut norm = ObsNormalizer::new(d);
    let mut obs = norm.observe(&env.reset(Some(1)));
    while !agent.rollout_full() {
        let a = agent.act(&obs, &mut rng);
        let s = env.step(&a).unwrap();
        let done = s.terminated || s.truncated;
        let fin = [done.then(|| norm.normalize(&s.obs))];
        obs = norm.observe(&if done { env.reset(None) } else { s.obs.clone() });
        agent.record(&Outcome {
            rewards: &[s.reward],
            terminated: &[s.terminated],
            truncated: &[s.truncated],
            final_obs: &fin,
        });
    }
    agent.update(&obs, &mut rng).unwrap()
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
