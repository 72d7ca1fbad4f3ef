//! `sa env-speed`: env-steps per second of an environment under uniformly random actions, on
//! one thread, resetting whenever an episode ends (what `cargo xtask bench` reports per env).

use sa_core::Space;
use sa_core::rng::{seeded, uniform};
use serde::Serialize;
use std::time::Instant;

/// One measurement.
#[derive(Debug, Clone, Serialize)]
pub struct EnvSpeed {
    pub env: String,
    pub steps: u64,
    pub episodes: u64,
    pub seconds: f64,
    pub steps_per_s: f64,
}

/// Step `id` for `steps` random actions from `reset(seed)`. Time includes resets and the random
/// numbers, not building the env.
pub fn measure(id: &str, steps: u64, seed: u64) -> Result<EnvSpeed, anyhow::Error> {
    let mut env = sa_envs::make(id)?;
    let mut rng = seeded(seed, 99);
    let space = env.action_space().clone();
    let mut action = vec![0.0; space.action_len()];
    env.reset(Some(seed));
    let mut episodes = 0;
    let start = Instant::now();
    for _ in 0..steps {
        match &space {
            Space::Box(b) => {
                for (i, a) in action.iter_mut().enumerate() {
                    *a = uniform(&mut rng, b.low[i], b.high[i]);
                }
            }
            Space::Discrete(n) => action[0] = (uniform(&mut rng, 0.0, *n as f64) as usize) as f64,
        }
        let s = env.step(&action)?;
        if s.terminated || s.truncated {
            episodes += 1;
            env.reset(None);
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    Ok(EnvSpeed {
        env: id.to_string(),
        steps,
        episodes,
        seconds,
        steps_per_s: steps as f64 / seconds.max(1e-12),
    })
}
