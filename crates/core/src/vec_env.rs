//! A vector of environments stepped in lock step, with auto-reset and episode statistics.

use crate::env::{Env, EnvError};
use crate::space::{BoxSpace, Space};
use serde::{Deserialize, Serialize};

/// A finished episode, as Gymnasium's `RecordEpisodeStatistics` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// Which env of the vector finished.
    pub env_index: usize,
    /// Undiscounted sum of rewards.
    pub ret: f64,
    pub length: usize,
}

/// Running return and length of the current episode of one env.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeTracker {
    pub ret: f64,
    pub length: usize,
}

impl EpisodeTracker {
    /// Add one step; returns the finished episode's `(return, length)` when `done`.
    pub fn record(&mut self, reward: f64, done: bool) -> Option<(f64, usize)> {
        self.ret += reward;
        self.length += 1;
        if done {
            let out = (self.ret, self.length);
            *self = Self::default();
            Some(out)
        } else {
            None
        }
    }
}

/// The result of stepping every env once.
#[derive(Debug, Clone, PartialEq)]
pub struct VecStep {
    /// Next observations, `n_envs x obs_dim`, row-major. For an env whose episode ended this
    /// step, the row is the first observation of its *new* episode (auto-reset).
    pub obs: Vec<f64>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// For every env whose episode ended this step, the last observation of that episode
    /// (needed to bootstrap a truncated episode); `None` elsewhere.
    pub final_obs: Vec<Option<Vec<f64>>>,
    /// Episodes that finished this step.
    pub episodes: Vec<EpisodeInfo>,
}

/// `n` copies of an environment in lock step (Gymnasium's `SyncVectorEnv` with same-step
/// auto-reset, as SB3 does it).
pub struct VecEnv<E> {
    envs: Vec<E>,
    trackers: Vec<EpisodeTracker>,
    obs: Vec<f64>,
    obs_dim: usize,
}

impl<E: Env> VecEnv<E> {
    /// Panics if `envs` is empty or the envs disagree on their spaces (programming errors).
    pub fn new(envs: Vec<E>) -> Self {
        assert!(!envs.is_empty(), "VecEnv needs at least one env");
        let obs_dim = envs[0].observation_space().dim();
        assert!(
            envs.iter()
                .all(|e| e.observation_space() == envs[0].observation_space()
                    && e.action_space() == envs[0].action_space()),
            "VecEnv: envs have different spaces"
        );
        let n = envs.len();
        Self {
            envs,
            trackers: vec![EpisodeTracker::default(); n],
            obs: Vec::new(),
            obs_dim,
        }
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    pub fn observation_space(&self) -> &BoxSpace {
        self.envs[0].observation_space()
    }

    pub fn action_space(&self) -> &Space {
        self.envs[0].action_space()
    }

    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// Reset every env; env `i` gets seed `seed + i` (Gymnasium's convention).
    pub fn reset(&mut self, seed: Option<u64>) -> &[f64] {
        self.obs.clear();
        for (i, env) in self.envs.iter_mut().enumerate() {
            let o = env.reset(seed.map(|s| s.wrapping_add(i as u64)));
            self.obs.extend_from_slice(&o);
        }
        self.trackers = vec![EpisodeTracker::default(); self.envs.len()];
        &self.obs
    }

    /// The current observations, `n_envs x obs_dim`.
    pub fn obs(&self) -> &[f64] {
        &self.obs
    }

    /// Step env `i` with `actions[i * len..(i + 1) * len]`, `len = action_space().action_len()`.
    pub fn step(&mut self, actions: &[f64]) -> Result<VecStep, EnvError> {
        let n = self.envs.len();
        let len = self.action_space().action_len();
        if actions.len() != n * len {
            return Err(EnvError::ActionLength {
                env: format!("{} x{n}", self.envs[0].id()),
                expected: n * len,
                got: actions.len(),
            });
        }
        let mut out = VecStep {
            obs: Vec::with_capacity(n * self.obs_dim),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            final_obs: vec![None; n],
            episodes: Vec::new(),
        };
        for (i, env) in self.envs.iter_mut().enumerate() {
            let step = env.step(&actions[i * len..(i + 1) * len])?;
            let done = step.terminated || step.truncated;
            if let Some((ret, length)) = self.trackers[i].record(step.reward, done) {
                out.episodes.push(EpisodeInfo {
                    env_index: i,
                    ret,
                    length,
                });
            }
            if done {
                out.final_obs[i] = Some(step.obs);
                let o = env.reset(None);
                out.obs.extend_from_slice(&o);
            } else {
                out.obs.extend_from_slice(&step.obs);
            }
            out.rewards.push(step.reward);
            out.terminated.push(step.terminated);
            out.truncated.push(step.truncated);
        }
        self.obs.clone_from(&out.obs);
        Ok(out)
    }

    /// Every env's state, the episode trackers and the current observations, for checkpoints.
    pub fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        let envs = self
            .envs
            .iter()
            .map(|e| e.save_state())
            .collect::<Result<Vec<_>, _>>()?;
        Ok(serde_json::json!({
            "envs": envs,
            "trackers": self.trackers,
            "obs": self.obs,
        }))
    }

    pub fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let bad = |reason: String| EnvError::BadState {
            env: format!("VecEnv({})", self.envs[0].id()),
            reason,
        };
        let envs = state
            .get("envs")
            .and_then(|v| v.as_array())
            .ok_or_else(|| bad("no `envs` array".into()))?;
        if envs.len() != self.envs.len() {
            return Err(bad(format!(
                "state has {} envs, this vector has {}",
                envs.len(),
                self.envs.len()
            )));
        }
        let trackers: Vec<EpisodeTracker> =
            serde_json::from_value(state.get("trackers").cloned().unwrap_or_default())
                .map_err(|e| bad(format!("trackers: {e}")))?;
        let obs: Vec<f64> = serde_json::from_value(state.get("obs").cloned().unwrap_or_default())
            .map_err(|e| bad(format!("obs: {e}")))?;
        if trackers.len() != self.envs.len() || obs.len() != self.envs.len() * self.obs_dim {
            return Err(bad("trackers or obs have the wrong length".into()));
        }
        for (env, s) in self.envs.iter_mut().zip(envs) {
            env.load_state(s)?;
        }
        self.trackers = trackers;
        self.obs = obs;
        Ok(())
    }
}
