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
    /// With `--physics`, for MuJoCo envs: env-steps/s of the physics alone (`frame_skip`
    /// `mj_step`s per env step, random controls, no env logic), measured right after.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub physics_steps_per_s: Option<f64>,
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
        physics_steps_per_s: None,
    })
}

/// The physics-only rate of a MuJoCo env or DeepMind Control Suite task (`None` for other envs
/// or without the feature).
pub fn physics(id: &str, steps: u64, seed: u64) -> Result<Option<f64>, anyhow::Error> {
    #[cfg(feature = "mujoco")]
    if let Some(r) = sa_envs::mujoco::physics_rate(id, steps, seed)
        .or_else(|| sa_envs::dmc::physics_rate(id, steps, seed))
    {
        return Ok(Some(r?));
    }
    let _ = (id, steps, seed);
    Ok(None)
}
