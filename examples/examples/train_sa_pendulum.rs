//! Train SA on Pendulum-v1 with the library API alone (no run directory), printing the mean
//! return of each rollout's finished episodes and how often each skill was used.
//!
//! `cargo run -p sa-examples --example train_sa_pendulum`

use burn::tensor::Device;
use sa_core::rng::seeded;
use sa_core::{ObsNormalizer, VecEnv};
use skill_action::ppo::{Agent, Outcome, PpoConfig};
use skill_action::{SaAgent, SaConfig};

fn main() {
    let ppo = PpoConfig {
        num_envs: 4,
        rollout_length: 256,
        gamma: 0.9,
        lr: 1e-3,
        ..PpoConfig::default()
    };
    let envs = (0..ppo.num_envs)
        .map(|_| sa_envs::make("Pendulum-v1").expect("registered env"))
        .collect();
    let mut venv = VecEnv::new(envs);
    let (obs_dim, space) = (venv.obs_dim(), venv.action_space().clone());
    let mut rng = seeded(1, 0);
    let mut agent = SaAgent::new(
        obs_dim,
        space,
        SaConfig::default(),
        ppo,
        &mut rng,
        &Device::flex(),
    );
    let mut norm = ObsNormalizer::new(obs_dim);
    let mut obs = norm.observe(venv.reset(Some(1)));
    for iteration in 1..=40 {
        let mut returns = Vec::new();
        while !agent.rollout_full() {
            let actions = agent.act(&obs, &mut rng);
            let step = venv.step(&actions).expect("valid actions");
            let final_obs: Vec<_> = step
                .final_obs
                .iter()
                .map(|f| f.as_ref().map(|o| norm.normalize(o)))
                .collect();
            obs = norm.observe(&step.obs);
            agent.record(&Outcome {
                rewards: &step.rewards,
                terminated: &step.terminated,
                truncated: &step.truncated,
                final_obs: &final_obs,
            });
            returns.extend(step.episodes.iter().map(|e| e.ret));
        }
        let metrics = agent.update(&obs, &mut rng).expect("finite loss");
        let usage: Vec<String> = metrics
            .iter()
            .filter(|(k, _)| k.starts_with("skill/usage_"))
            .map(|(_, v)| format!("{v:.2}"))
            .collect();
        if !returns.is_empty() {
            let mean = returns.iter().sum::<f64>() / returns.len() as f64;
            println!(
                "iteration {iteration:>3}: return {mean:>8.1}  skill usage [{}]",
                usage.join(", ")
            );
        }
    }
}
