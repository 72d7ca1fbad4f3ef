//! A lower bound on the memory a training config needs, checked against the machine's memory
//! before anything is allocated (a 100,000-skill SA or a 10^12-step rollout is refused with the
//! number, instead of aborting or never finishing).

use crate::config::{Algo, TrainConfig};
use sa_core::Space;

/// The memory a config needs at least, in bytes, by part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The rollout buffer: observations, actions and per-step scalars.
    pub rollout: f64,
    /// Parameters, their gradients, Adam's two moments and the acting copy.
    pub networks: f64,
    /// The update's largest batched pass (SA's `Q_O` for every skill over the rollout; the
    /// option network's per-option heads).
    pub activations: f64,
}

impl Estimate {
    pub fn total(&self) -> f64 {
        self.rollout + self.networks + self.activations
    }
}

/// A config that cannot fit in this machine's memory.
#[derive(Debug, thiserror::Error)]
#[error(
    "this config needs at least {need:.1} GiB of memory ({detail}), more than this machine's {have:.1} GiB; {fix}"
)]
pub struct MemoryError {
    pub need: f64,
    pub have: f64,
    pub detail: String,
    pub fix: String,
}

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

fn mlp_params(input: usize, hidden: &[usize], out: usize) -> f64 {
    let mut sizes = vec![input as f64];
    sizes.extend(hidden.iter().map(|h| *h as f64));
    sizes.push(out as f64);
    sizes.windows(2).map(|w| (w[0] + 1.0) * w[1]).sum()
}

/// The estimate for `cfg` on an env with `obs_dim` observations and `action_space`.
pub fn estimate(cfg: &TrainConfig, obs_dim: usize, action_space: &Space) -> Estimate {
    let act = match action_space {
        Space::Box(b) => b.dim(),
        Space::Discrete(n) => *n,
    };
    let batch = cfg.ppo.num_envs as f64 * cfg.ppo.rollout_length as f64;
    let f32s = 4.0;
    let rollout = batch * ((obs_dim + act) as f64 * f32s + 24.0);
    let (params, activations) = match cfg.algo {
        Algo::Sa => {
            let (m, e, h) = (cfg.sa.num_skills, cfg.sa.embed_dim, &cfg.sa.hidden);
            let params = (m * e + e) as f64
                + mlp_params(obs_dim + e, h, e)
                + (e as f64 + 1.0) * m as f64
                + mlp_params(obs_dim + e, h, 2 * act)
                + mlp_params(obs_dim + e, h, 1);
            let width = (obs_dim + e + h.iter().sum::<usize>() + 1) as f64;
            (params, batch * m as f64 * width * f32s)
        }
        Algo::Ppo => {
            let h = &cfg.flat_ppo.hidden;
            let params = mlp_params(obs_dim, h, 2 * act) + mlp_params(obs_dim, h, 1);
            let width = (obs_dim + 2 * h.iter().sum::<usize>() + act) as f64;
            (params, batch * width * f32s)
        }
        Algo::Dac | Algo::Ahp | Algo::Ppoc | Algo::Oc => {
            let (m, h) = (cfg.options.num_options, &cfg.options.hidden);
            let per_option = mlp_params(obs_dim, h, act) + 2.0 * mlp_params(obs_dim, h, 1);
            let params = m as f64 * per_option + 2.0 * mlp_params(obs_dim, h, m);
            let width = (h.iter().sum::<usize>() + act) as f64;
            (params, batch * m as f64 * width * f32s)
        }
    };
    Estimate {
        rollout,
        networks: params * f32s * 5.0,
        activations,
    }
}

/// The machine's memory in bytes (`MemTotal` of `/proc/meminfo`), if it can be read.
pub fn machine_memory() -> Option<f64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// Refuse `cfg` when its estimate exceeds the machine's memory.
pub fn check(cfg: &TrainConfig, obs_dim: usize, action_space: &Space) -> Result<(), MemoryError> {
    let Some(have) = machine_memory() else {
        return Ok(());
    };
    let est = estimate(cfg, obs_dim, action_space);
    if est.total() <= have {
        return Ok(());
    }
    let parts = [
        (est.rollout, "ppo.num_envs x ppo.rollout_length"),
        (est.networks, "the network sizes"),
        (
            est.activations,
            match cfg.algo {
                Algo::Sa => "sa.num_skills or the rollout (ppo.num_envs x ppo.rollout_length)",
                Algo::Ppo => "the rollout (ppo.num_envs x ppo.rollout_length)",
                _ => "options.num_options or the rollout (ppo.num_envs x ppo.rollout_length)",
            },
        ),
    ];
    let largest = parts
        .iter()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or("", |p| p.1);
    Err(MemoryError {
        need: est.total() / GIB,
        have: have / GIB,
        detail: format!(
            "rollout buffer {:.1} GiB, networks and optimiser {:.1} GiB, the update's largest batched pass {:.1} GiB",
            est.rollout / GIB,
            est.networks / GIB,
            est.activations / GIB
        ),
        fix: format!("lower {largest}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_core::BoxSpace;

    fn pendulum() -> Space {
        Space::Box(BoxSpace::new(vec![-2.0], vec![2.0]))
    }

    #[test]
    fn the_defaults_need_little_and_absurd_sizes_are_counted() {
        for algo in Algo::ALL {
            let cfg = TrainConfig::defaults_for(algo);
            let est = estimate(&cfg, 348, &pendulum());
            assert!(est.total() < 1.0 * GIB, "{algo}: {est:?}");
        }
        let mut cfg = TrainConfig::defaults_for(Algo::Sa);
        cfg.sa.num_skills = 100_000;
        assert!(estimate(&cfg, 3, &pendulum()).activations > 100.0 * GIB);
        let mut cfg = TrainConfig::defaults_for(Algo::Ppo);
        cfg.ppo.rollout_length = 1_000_000_000_000;
        assert!(estimate(&cfg, 3, &pendulum()).rollout > 1000.0 * GIB);
    }

    #[test]
    fn machine_memory_is_read() {
        if std::path::Path::new("/proc/meminfo").exists() {
            assert!(machine_memory().is_some_and(|m| m > 100.0 * 1024.0 * 1024.0));
        }
    }
}
