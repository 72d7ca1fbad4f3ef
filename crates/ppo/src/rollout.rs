//! The part of a rollout every algorithm stores, and the states whose values bootstrap it.

use crate::agent::Outcome;

/// Observations, raw actions and outcomes of one rollout, time-major
/// (`index = t * n_envs + env`). Algorithms keep what else they need (skills, options,
/// stored log-probabilities) beside it, in the same order.
#[derive(Default)]
pub struct Rollout {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// `(flat index, normalised final observation)` of episodes that ended there.
    pub final_obs: Vec<(usize, Vec<f32>)>,
    /// Steps of all envs recorded so far.
    pub steps: usize,
}

impl Rollout {
    /// Samples stored (`steps x n_envs`).
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    /// Store one step's (normalised) observations and raw policy actions of all envs.
    pub fn push(&mut self, obs: &[f32], action: &[f32]) {
        self.obs.extend_from_slice(obs);
        self.action.extend_from_slice(action);
    }

    /// Store an [`Outcome`]; returns the envs whose episode ended, in order. Panics if a
    /// truncated env's final observation is missing (it is needed to bootstrap), unless
    /// `truncation_as_termination`.
    pub fn record(&mut self, o: &Outcome, truncation_as_termination: bool) -> Vec<usize> {
        let base = self.reward.len();
        let mut ended = Vec::new();
        for i in 0..o.rewards.len() {
            self.reward.push(o.rewards[i] as f32);
            self.terminated.push(o.terminated[i]);
            self.truncated.push(o.truncated[i]);
            if o.terminated[i] || o.truncated[i] {
                assert!(
                    o.final_obs[i].is_some() || !o.truncated[i] || truncation_as_termination,
                    "Outcome: env {i} was truncated but its final observation is missing (needed to bootstrap)"
                );
                if let Some(f) = &o.final_obs[i] {
                    self.final_obs.push((base + i, f.clone()));
                }
                ended.push(i);
            }
        }
        self.steps += 1;
        ended
    }

    /// `(terminated, done)` per sample: `terminated` (no bootstrap; time limits too if
    /// `truncation_as_termination`) and `done` (the episode ended: the recursion stops).
    pub fn flags(&self, truncation_as_termination: bool) -> (Vec<bool>, Vec<bool>) {
        let tat = truncation_as_termination;
        let t = (0..self.len())
            .map(|i| self.terminated[i] || (tat && self.truncated[i]))
            .collect();
        let d = (0..self.len())
            .map(|i| self.terminated[i] || self.truncated[i])
            .collect();
        (t, d)
    }

    /// The states whose values bootstrap the rollout: the final observation of every truncated
    /// (not terminated) episode, and `next_obs` (the observations after the rollout, `n` envs
    /// of `obs_dim`) for every env whose last step did not end an episode. Returns the rows
    /// (flattened) and the sample index each value belongs to.
    pub fn bootstrap_states(
        &self,
        next_obs: &[f32],
        n: usize,
        obs_dim: usize,
    ) -> (Vec<f32>, Vec<usize>) {
        let len = self.len();
        let mut rows = Vec::new();
        let mut at = Vec::new();
        for (i, f) in &self.final_obs {
            if self.truncated[*i] && !self.terminated[*i] {
                rows.extend_from_slice(f);
                at.push(*i);
            }
        }
        for e in 0..n {
            let i = len - n + e;
            if !(self.terminated[i] || self.truncated[i]) {
                rows.extend_from_slice(&next_obs[e * obs_dim..(e + 1) * obs_dim]);
                at.push(i);
            }
        }
        (rows, at)
    }
}
