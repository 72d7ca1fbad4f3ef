//! What the four option baselines share: the option network (§2.0), the option-continuation
//! distribution, their settings, the rollout buffer with the per-env previous option, sampling
//! and the option-usage metrics.

mod acting;
mod continuation;
mod core;
mod net;
mod plain;

pub use acting::Acting;
pub use continuation::{continuation, continuation_at, continuation_dac_code_update};
pub use core::Core;
pub(crate) use core::delegate_to_core;
pub use net::{OptionNet, OptionOut, StackedMlp, groups_at, log_pi_all, pick};
pub use plain::PlainOptionNet;

use sa_core::distributions::DiagGaussian;
use sa_core::nn::Activation;
use sa_core::rng::Rng;
use sa_core::{BoxSpace, Space};
use sa_ppo::Rollout;
use sa_ppo::util::sample_classes;
use serde::{Deserialize, Serialize};

/// Settings of the option baselines (docs/decisions.md §2.6; the shared PPO ones are in
/// [`PpoConfig`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptionsConfig {
    /// M, the number of options (4).
    pub num_options: usize,
    /// Hidden sizes of every body of the option network (DAC: 64, 64).
    pub hidden: Vec<usize>,
    /// The gate of every body: `tanh` (DAC on MuJoCo) or `relu` (DAC on the DeepMind Control
    /// Suite).
    pub activation: Activation,
    /// Reproduce the DAC code's quirks: element-wise beta in the continuation distribution,
    /// `log(p + 1e-5)` instead of exact log-densities, AHP's beta at the current option and at
    /// forced starts (docs/decisions.md §2.0, §2.3). Off: the maths as written.
    pub dac_compat: bool,
    /// DAC+PPO, a bug of the DAC code kept only for the ablation (needs `dac_compat`): its
    /// update recomputes `pi_hat` with the one-hot of `o_{t-1}` indexed by the rollout's worker
    /// index (`[0]` with one worker), so in a minibatch every row's `o_{t-1}` lands in row 0 and
    /// the other rows keep no continuation term ([`continuation_dac_code_update`]). The rollout's
    /// `pi_hat` is right; only the high MDP's loss and entropy see the bug.
    pub dac_pi_hat_row0_bug: bool,
    /// DAC+PPO: epochs per augmented MDP (5).
    pub dac_epochs: usize,
    /// DAC+PPO: entropy weight on `pi_hat` in the high MDP (0.01).
    pub dac_entropy_coef: f64,
    /// PPOC and OC: the termination regulariser xi (0.01).
    pub xi: f64,
    /// PPOC: the master policy's entropy weight (0.01).
    pub ppoc_entropy_coef: f64,
    /// OC: epsilon of the epsilon-greedy option choice (0.1).
    pub oc_epsilon: f64,
    /// OC: entropy weight on the intra-option Gaussians (0.01).
    pub oc_entropy_coef: f64,
    /// OC: copy the target network every this many iterations (1000).
    pub oc_target_every: u64,
}

impl Default for OptionsConfig {
    fn default() -> Self {
        Self {
            num_options: 4,
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            dac_compat: false,
            dac_pi_hat_row0_bug: false,
            dac_epochs: 5,
            dac_entropy_coef: 0.01,
            xi: 0.01,
            ppoc_entropy_coef: 0.01,
            oc_epsilon: 0.1,
            oc_entropy_coef: 0.01,
            oc_target_every: 1000,
        }
    }
}

impl OptionsConfig {
    /// Check the settings; `prefix` names the config section in errors.
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        let bad = |k: &str, why: &str| Err(format!("{prefix}{k}: {why}"));
        if self.num_options < 1 {
            return bad("num_options", "must be at least 1");
        }
        if self.hidden.contains(&0) {
            return bad("hidden", "sizes must be positive");
        }
        if self.dac_pi_hat_row0_bug && !self.dac_compat {
            return bad(
                "dac_pi_hat_row0_bug",
                "reproduces a bug of the DAC code's form; set options.dac_compat = true as well",
            );
        }
        if self.dac_epochs < 1 {
            return bad("dac_epochs", "must be at least 1");
        }
        if !(0.0..=1.0).contains(&self.oc_epsilon) {
            return bad("oc_epsilon", "must be in [0, 1]");
        }
        if self.oc_target_every < 1 {
            return bad("oc_target_every", "must be at least 1");
        }
        for (k, v) in [
            ("dac_entropy_coef", self.dac_entropy_coef),
            ("xi", self.xi),
            ("ppoc_entropy_coef", self.ppoc_entropy_coef),
            ("oc_entropy_coef", self.oc_entropy_coef),
        ] {
            if !v.is_finite() {
                return bad(k, "must be finite");
            }
        }
        Ok(())
    }
}

/// The box the option policies act in; the option baselines are continuous-control methods.
pub fn box_space(space: &Space) -> &BoxSpace {
    match space {
        Space::Box(b) => b,
        Space::Discrete(_) => panic!(
            "the option baselines (oc, ppoc, ahp, dac) need a continuous (Box) action space; use sa or ppo for discrete envs"
        ),
    }
}

/// A log-probability as the algorithms store it: exact, or DAC's `log(p + 1e-5)` of the
/// probability (or density) `exp(log_p)` under `dac_compat`.
pub fn stored_log(log_p: f32, dac_compat: bool) -> f32 {
    if dac_compat {
        (log_p.exp() + 1e-5).ln()
    } else {
        log_p
    }
}

/// One rollout: the shared part and each step's previous and chosen option, in the same order.
#[derive(Default)]
pub struct OptionRollout {
    pub base: Rollout,
    /// `o_{t-1}` (`M` at an episode start).
    pub prev: Vec<i64>,
    /// `o_t`.
    pub option: Vec<i64>,
}

/// Per-env state that survives across rollouts and checkpoints.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// The previous option per env (`M` = episode start).
    pub prev: Vec<usize>,
    pub updates: u64,
}

impl Track {
    pub fn new(m: usize, n: usize) -> Self {
        Self {
            prev: vec![m; n],
            updates: 0,
        }
    }

    pub fn ensure(&mut self, m: usize, n: usize) {
        if self.prev.len() != n {
            self.prev = vec![m; n];
        }
    }

    pub fn prev_i64(&self) -> Vec<i64> {
        self.prev.iter().map(|p| *p as i64).collect()
    }
}

/// Each row's previous option `o_{t-1}`, an episode start (`M`) read as option 0: where a
/// per-option value is read that the start's mask then drops.
pub fn prev_or_zero(prev: &[i64], m: usize) -> Vec<i64> {
    prev.iter()
        .map(|&p| if (p as usize) < m { p } else { 0 })
        .collect()
}

/// Sample one option per row of `probs` (`[B, M]`, renormalised as PyTorch's
/// `Categorical(probs=...)` does), or take the most likely one.
pub fn sample_options(probs: &[f32], m: usize, rng: &mut Rng, deterministic: bool) -> Vec<usize> {
    let logs: Vec<f32> = probs.iter().map(|p| p.max(1e-30).ln()).collect();
    sample_classes(&logs, m, rng, deterministic)
}

/// Sample `a ~ N(mean_o, std_o)` per row: `means [B, A]` of the chosen options, `std [M, A]`.
pub fn sample_actions(
    means: &[f32],
    std: &[f32],
    options: &[usize],
    rng: &mut Rng,
    deterministic: bool,
) -> Vec<f32> {
    let a = means.len() / options.len().max(1);
    let mut out = Vec::with_capacity(means.len());
    for (row, &o) in means.chunks(a.max(1)).zip(options) {
        let mu: Vec<f64> = row.iter().map(|v| *v as f64).collect();
        let sd: Vec<f64> = std[o * a..(o + 1) * a].iter().map(|v| *v as f64).collect();
        let d = DiagGaussian::new(&mu, &sd);
        let x = if deterministic {
            d.mode()
        } else {
            d.sample(rng)
        };
        out.extend(x.into_iter().map(|v| v as f32));
    }
    out
}

/// The mean entropy (nats) of the rows of `probs` (`[B, M]` option distributions).
pub fn mean_entropy(probs: &[f32], m: usize) -> f64 {
    let rows = probs.len() / m.max(1);
    let h: f64 = probs
        .iter()
        .filter(|p| **p > 0.0)
        .map(|&p| -f64::from(p) * f64::from(p).ln())
        .sum();
    h / rows.max(1) as f64
}

/// Option usage and switching over a rollout: `options/usage_k` (share of steps in option k)
/// and `options/switch_rate` (share of non-start steps whose option differs from the previous).
pub fn option_metrics(prev: &[i64], option: &[i64], m: usize) -> Vec<(String, f64)> {
    let len = option.len().max(1) as f64;
    let mut out: Vec<(String, f64)> = (0..m)
        .map(|k| {
            let used = option.iter().filter(|o| **o == k as i64).count();
            (format!("options/usage_{k}"), used as f64 / len)
        })
        .collect();
    let cont: Vec<(i64, i64)> = prev
        .iter()
        .zip(option)
        .filter(|(p, _)| (**p as usize) < m)
        .map(|(p, o)| (*p, *o))
        .collect();
    if !cont.is_empty() {
        let switches = cont.iter().filter(|(p, o)| p != o).count();
        out.push((
            "options/switch_rate".into(),
            switches as f64 / cont.len() as f64,
        ));
    }
    out
}
