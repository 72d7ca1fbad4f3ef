//! Train SA on Pendulum-v1 with the library API alone (no run directory), printing the mean
//! return of each rollout's finished episodes and how often each skill was used.
//!
//! `cargo run -p sa-examples --example train_sa_pendulum`

use burn::tensor::Device;
use sa_core::rng::seeded;
use sa_core::{VecEnv, VecNormalize};
use skill_action::ppo::{PpoConfig, Trainer};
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
    let envs = VecNormalize::new(VecEnv::new(envs));
    let (obs_dim, space) = (envs.obs_dim(), envs.action_space().clone());
    let agent = SaAgent::new(
        obs_dim,
        space,
        SaConfig::default(),
        ppo,
        &mut seeded(1, 3),
        &Device::flex(),
    );
    // The same loop `sa train` runs: rollout, normalised observations, update.
    let mut trainer = Trainer::new(agent, envs, 1);
    for iteration in 1..=40 {
        let mut returns = Vec::new();
        let metrics = trainer
            .iteration(|_step, episodes| returns.extend(episodes.iter().map(|e| e.ret)))
            .expect("finite loss");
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
