//! `eval`: run a checkpoint's policy for K episodes with the normaliser frozen.

use crate::agents::make_agent;
use crate::checkpoint::Checkpoint;
use anyhow::{Result, bail};
use sa_core::Env;
use sa_core::rng::seeded;
use std::path::Path;

/// Mean and standard deviation of `episodes` returns, and the returns themselves.
pub struct EvalResult {
    /// The env the episodes ran on (a transfer run's second task after its switch).
    pub env: String,
    pub returns: Vec<f64>,
    pub mean: f64,
    pub std: f64,
}

/// A checkpoint and a fresh env of the task it was training on (a transfer run's second task
/// after the switch), checked to match it.
pub fn open(path: &Path) -> Result<(Checkpoint, Box<dyn Env>)> {
    let ck = Checkpoint::load(path)?;
    // A transfer run's checkpoint after the switch is one of its second task.
    let id = ck.config.env_at(ck.state.global_step);
    let env = sa_envs::make(id)?;
    if env.observation_space().dim() != ck.obs_dim || *env.action_space() != ck.action_space {
        bail!(
            "checkpoint {} was written for observation size {}, but {id} has {}",
            path.display(),
            ck.obs_dim,
            env.observation_space().dim()
        );
    }
    Ok((ck, env))
}

pub fn evaluate(
    path: &Path,
    episodes: usize,
    deterministic: bool,
    seed: u64,
) -> Result<EvalResult> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (ck, mut env) = open(path)?;
    let cfg = ck.config.clone();
    let mut agent = make_agent(&cfg, ck.obs_dim, &ck.action_space);
    agent
        .load_state(&ck.agent)
        .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", path.display()))?;
    let mut norm = ck.state.normalizer.clone();
    norm.frozen = true;
    let mut rng = seeded(seed, 7);
    let mut returns = Vec::with_capacity(episodes);
    for k in 0..episodes {
        agent.episode_end(0);
        let mut obs = norm.normalize(&env.reset(Some(seed.wrapping_add(k as u64))));
        let mut ret = 0.0;
        loop {
            let a = agent.act_eval(&obs, deterministic, &mut rng);
            let s = env.step(&a)?;
            ret += s.reward;
            if s.terminated || s.truncated {
                break;
            }
            obs = norm.normalize(&s.obs);
        }
        returns.push(ret);
    }
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    let std =
        (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / returns.len() as f64).sqrt();
    Ok(EvalResult {
        env: env.id().to_owned(),
        returns,
        mean,
        std,
    })
}
