//! The interface between an on-policy algorithm and the training loop that drives it.

use sa_core::rng::Rng;
use sa_core::{BoxSpace, Space};
use serde::{Deserialize, Serialize};

use crate::AdamState;
use crate::config::ActionScaling;
use crate::params::NamedTensor;

/// What happened after the actions of the last [`Agent::act`] (one entry per env).
pub struct Outcome<'a> {
    pub rewards: &'a [f64],
    pub terminated: &'a [bool],
    pub truncated: &'a [bool],
    /// Normalised final observation of each episode that ended this step.
    pub final_obs: &'a [Option<Vec<f32>>],
}

/// Named scalars an update reports (CleanRL names, e.g. `losses/value_loss`).
pub type Metrics = Vec<(String, f64)>;

/// Why an update failed.
#[derive(Debug, thiserror::Error)]
pub enum UpdateError {
    #[error(
        "the loss became {value} (not finite) in update {update}, epoch {epoch}; check the rewards and observations for extreme values, or start a new run (another --out: `--resume` keeps a run's settings) with a lower ppo.lr or a larger sa.std_init"
    )]
    NonFinite {
        update: u64,
        epoch: usize,
        value: f64,
    },
}

/// Everything an agent needs to continue exactly where it was.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    pub params: Vec<NamedTensor>,
    pub adam: AdamState,
    /// Algorithm-specific state (e.g. each env's previous skill).
    pub extra: serde_json::Value,
}

/// An on-policy learner: acts on normalised observations, stores its rollout, updates.
pub trait Agent {
    /// The `--algo` name (`sa`, `ppo`, ...).
    fn algo(&self) -> &'static str;
    /// Sample actions for all envs from `obs` (`n_envs x obs_dim`, normalised) and store what
    /// the update needs. Returns env actions, `n_envs x action_len`.
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64>;
    /// Record the outcome of the last `act`. Panics if a truncated env's final observation is
    /// missing (it is needed to bootstrap), unless truncation counts as termination.
    fn record(&mut self, outcome: &Outcome);
    /// Whether the rollout is full.
    fn rollout_full(&self) -> bool;
    /// Learn from the stored rollout; `next_obs` are the observations after its last step.
    fn update(&mut self, next_obs: &[f32], rng: &mut Rng) -> Result<Metrics, UpdateError>;
    /// Actions for evaluation (nothing stored); `deterministic`: the mode of each distribution.
    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64>;
    /// An episode of env `env_index` ended (for agents with per-episode state, like SA's
    /// previous skill). `record` calls this itself during training.
    fn episode_end(&mut self, env_index: usize);
    fn state(&self) -> AgentState;
    fn load_state(&mut self, state: &AgentState) -> Result<(), String>;
    /// The run switched to its second task (`--then-env`): freeze what a transfer freezes. The
    /// baselines carry everything over and keep training (the DAC code), so by default nothing.
    /// Also called after `load_state` when a checkpoint is from after the switch.
    fn switch_task(&mut self) {}
}

/// A boxed agent, or one borrowed mutably, is an agent (`sa train` picks the algorithm at run
/// time; tests keep theirs to inspect it).
macro_rules! delegate_agent {
    ($($ty:ty),*) => {$(
        impl<T: Agent + ?Sized> Agent for $ty {
            fn algo(&self) -> &'static str {
                (**self).algo()
            }
            fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64> {
                (**self).act(obs, rng)
            }
            fn record(&mut self, outcome: &Outcome) {
                (**self).record(outcome)
            }
            fn rollout_full(&self) -> bool {
                (**self).rollout_full()
            }
            fn update(&mut self, next_obs: &[f32], rng: &mut Rng) -> Result<Metrics, UpdateError> {
                (**self).update(next_obs, rng)
            }
            fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
                (**self).act_eval(obs, deterministic, rng)
            }
            fn episode_end(&mut self, env_index: usize) {
                (**self).episode_end(env_index)
            }
            fn state(&self) -> AgentState {
                (**self).state()
            }
            fn load_state(&mut self, state: &AgentState) -> Result<(), String> {
                (**self).load_state(state)
            }
            fn switch_task(&mut self) {
                (**self).switch_task()
            }
        }
    )*};
}
delegate_agent!(Box<T>, &mut T);

/// Turn raw policy samples (`n x dim`) into env actions for `space`.
pub fn env_actions(raw: &[f32], space: &Space, scaling: ActionScaling) -> Vec<f64> {
    match space {
        Space::Discrete(_) => raw.iter().map(|v| *v as f64).collect(),
        Space::Box(b) => raw
            .chunks(b.dim().max(1))
            .flat_map(|row| scale_row(row, b, scaling))
            .collect(),
    }
}

fn scale_row<'a>(
    row: &'a [f32],
    b: &'a BoxSpace,
    scaling: ActionScaling,
) -> impl Iterator<Item = f64> + 'a {
    row.iter().enumerate().map(move |(i, &a)| {
        let (lo, hi) = (b.low[i], b.high[i]);
        match scaling {
            ActionScaling::Rescale if lo.is_finite() && hi.is_finite() => {
                lo + (a as f64 + 1.0) * 0.5 * (hi - lo)
            }
            _ => a as f64,
        }
    })
}
