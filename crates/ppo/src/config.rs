//! The PPO hyperparameters every on-policy algorithm of the workspace shares.

use crate::adam::AdamConfig;
use serde::{Deserialize, Serialize};

/// Which return the critic regresses on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueTarget {
    /// `A_t + V(s_t)` (CleanRL, SB3).
    LambdaReturn,
    /// DAC's discounted bootstrapped return.
    DiscountedReturn,
}

/// How a policy's unbounded sample becomes an env action (continuous spaces).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionScaling {
    /// Send the sample as is; the env clips it to its bounds (DAC).
    Clip,
    /// Map `[-1, 1]` affinely onto the box `[low, high]`, then the env clips.
    Rescale,
}

/// Rollout, advantage and optimisation settings (defaults: DAC/SA, docs/decisions.md §2.6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoConfig {
    /// Parallel envs (workers).
    pub num_envs: usize,
    /// Steps per env per rollout.
    pub rollout_length: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub epochs: usize,
    pub minibatch_size: usize,
    /// PPO's clip of the probability ratio, `1 +- clip_ratio` (was `clip`, still read).
    #[serde(alias = "clip")]
    pub clip_ratio: f64,
    /// Weight of `1/2 (V - R)^2`.
    pub value_coef: f64,
    pub normalize_advantages: bool,
    pub value_target: ValueTarget,
    /// Treat time-limit truncation as termination (DAC/SA's code); default: bootstrap.
    pub truncation_as_termination: bool,
    pub action_scaling: ActionScaling,
    pub lr: f64,
    pub adam_eps: f64,
    /// Global gradient-norm clip (0 disables).
    pub max_grad_norm: f64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            num_envs: 1,
            rollout_length: 2048,
            gamma: 0.99,
            gae_lambda: 0.95,
            epochs: 10,
            minibatch_size: 64,
            clip_ratio: 0.2,
            value_coef: 1.0,
            normalize_advantages: true,
            value_target: ValueTarget::LambdaReturn,
            truncation_as_termination: false,
            action_scaling: ActionScaling::Rescale,
            lr: 3e-4,
            adam_eps: 1e-5,
            max_grad_norm: 0.5,
        }
    }
}

/// A hyperparameter that cannot work, found before training starts.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid setting `{key}` = {value}: {reason}")]
pub struct ConfigError {
    pub key: String,
    pub value: String,
    pub reason: String,
}

impl ConfigError {
    pub fn new(key: &str, value: impl ToString, reason: &str) -> Self {
        let value = value.to_string();
        // A float prints in full (`1e300` as 301 digits): show a long number as Rust writes a
        // float (`1e300`).
        let value = match value.parse::<f64>() {
            Ok(v) if value.len() > 17 => format!("{v:?}"),
            _ => value,
        };
        Self {
            key: key.to_string(),
            value,
            reason: reason.to_string(),
        }
    }
}

impl PpoConfig {
    /// Samples per rollout (`num_envs * rollout_length`).
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.rollout_length
    }

    pub fn adam(&self) -> AdamConfig {
        AdamConfig {
            lr: self.lr,
            eps: self.adam_eps,
            max_grad_norm: (self.max_grad_norm > 0.0).then_some(self.max_grad_norm),
            ..AdamConfig::default()
        }
    }

    /// Reject impossible values; `prefix` names the section (e.g. `ppo.`).
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let k = |s: &str| format!("{prefix}{s}");
        let positive = [
            ("num_envs", self.num_envs),
            ("rollout_length", self.rollout_length),
            ("epochs", self.epochs),
            ("minibatch_size", self.minibatch_size),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(ConfigError::new(&k(name), v, "must be at least 1"));
            }
        }
        if self.minibatch_size > self.batch_size() {
            return Err(ConfigError::new(
                &k("minibatch_size"),
                self.minibatch_size,
                &format!(
                    "larger than the rollout (num_envs x rollout_length = {}); lower it or lengthen the rollout",
                    self.batch_size()
                ),
            ));
        }
        let unit = [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)];
        for (name, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                return Err(ConfigError::new(&k(name), v, "must be in [0, 1]"));
            }
        }
        if !(self.lr > 0.0 && self.lr <= 1.0) {
            return Err(ConfigError::new(
                &k("lr"),
                format!("{:?}", self.lr),
                "must be in (0, 1] (Adam moves each parameter by about lr per step: above 1 \
                 the networks diverge at their first update; the paper's is 3e-4)",
            ));
        }
        if !(self.adam_eps > 0.0) {
            return Err(ConfigError::new(
                &k("adam_eps"),
                self.adam_eps,
                "must be positive",
            ));
        }
        if !(self.clip_ratio > 0.0) {
            return Err(ConfigError::new(
                &k("clip_ratio"),
                self.clip_ratio,
                "must be positive",
            ));
        }
        if !(self.value_coef >= 0.0) || !(self.max_grad_norm >= 0.0) {
            return Err(ConfigError::new(
                &k("value_coef / max_grad_norm"),
                format!("{} / {}", self.value_coef, self.max_grad_norm),
                "must not be negative",
            ));
        }
        Ok(())
    }
}
