//! The environment trait, with Gymnasium's semantics.

use crate::space::{BoxSpace, Space};

/// What one call to [`Env::step`] returns.
///
/// `terminated`: the MDP reached a terminal state (do not bootstrap).
/// `truncated`: the episode was cut short, e.g. by a time limit (bootstrap from `obs`).
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// Named extra values (reward terms and the like); empty unless the env fills it.
    pub info: Vec<(&'static str, f64)>,
}

/// Errors an environment reports instead of panicking.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    #[error("action has {got} entries but the action space of {env} needs {expected}")]
    ActionLength {
        env: String,
        expected: usize,
        got: usize,
    },
    #[error(
        "action entry {index} is {value}, which is not finite (env {env}); check the policy for NaN"
    )]
    NonFiniteAction {
        env: String,
        index: usize,
        value: f64,
    },
    #[error("discrete action {value} is not an integer in 0..{n} (env {env})")]
    BadDiscreteAction { env: String, value: f64, n: usize },
    #[error("step() called before reset() on {0}; call reset(seed) first")]
    NotReset(String),
    #[error("{0} cannot save or restore its state")]
    StateUnsupported(String),
    #[error("state for {env} is malformed: {reason}")]
    BadState { env: String, reason: String },
}

/// A single (non-vectorised) environment, as in Gymnasium:
/// `reset(seed)` starts an episode, `step(action)` advances it.
///
/// Actions outside a [`Space::Box`] are clipped by the environment; wrong-length or
/// non-finite actions are an [`EnvError`].
pub trait Env: Send {
    /// The registered id, e.g. `Pendulum-v1`.
    fn id(&self) -> &str;
    fn observation_space(&self) -> &BoxSpace;
    fn action_space(&self) -> &Space;
    /// Start a new episode. `Some(seed)` re-seeds the environment's random generator (as
    /// Gymnasium's `reset(seed=...)`); `None` continues with the current generator.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64>;
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError>;
    /// The time limit a registered env is wrapped with (`TimeLimit`), if any.
    fn max_episode_steps(&self) -> Option<usize> {
        None
    }
    /// The complete state (simulator state, step counters and RNG) as JSON, so that a training
    /// run can be checkpointed mid-episode and resumed bit for bit.
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        Err(EnvError::StateUnsupported(self.id().to_string()))
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let _ = state;
        Err(EnvError::StateUnsupported(self.id().to_string()))
    }
    /// The physical state as MuJoCo's `(qpos, qvel)` (classic control: its state vector split
    /// into positions and velocities), once reset; `None` where the env has no such state.
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        None
    }
    /// Gymnasium's `set_state(qpos, qvel)`: put the system in that state, keeping the episode's
    /// other state (goal, step count); returns the observation there.
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        let _ = (qpos, qvel);
        Err(EnvError::StateUnsupported(self.id().to_string()))
    }
}

/// Check a `(qpos, qvel)` pair for [`Env::set_physical_state`]: the lengths `nq` and `nv`, and
/// finite entries.
pub fn check_physical_state(
    env: &str,
    qpos: &[f64],
    qvel: &[f64],
    nq: usize,
    nv: usize,
) -> Result<(), EnvError> {
    let bad = |reason: String| EnvError::BadState {
        env: env.to_string(),
        reason,
    };
    if qpos.len() != nq || qvel.len() != nv {
        return Err(bad(format!(
            "qpos has {} entries and qvel {}, but this env has nq = {nq} and nv = {nv}",
            qpos.len(),
            qvel.len()
        )));
    }
    if let Some(x) = qpos.iter().chain(qvel).find(|x| !x.is_finite()) {
        return Err(bad(format!("qpos/qvel hold {x}, which is not finite")));
    }
    Ok(())
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn id(&self) -> &str {
        (**self).id()
    }
    fn observation_space(&self) -> &BoxSpace {
        (**self).observation_space()
    }
    fn action_space(&self) -> &Space {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        (**self).step(action)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        (**self).max_episode_steps()
    }
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        (**self).save_state()
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        (**self).load_state(state)
    }
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        (**self).physical_state()
    }
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        (**self).set_physical_state(qpos, qvel)
    }
}

/// Check an action against a space: returns the action clipped into a box, or the error a
/// caller should see. Env implementations call this first in `step`.
pub fn check_action(env: &str, space: &Space, action: &[f64]) -> Result<Vec<f64>, EnvError> {
    let expected = space.action_len();
    if action.len() != expected {
        return Err(EnvError::ActionLength {
            env: env.to_string(),
            expected,
            got: action.len(),
        });
    }
    if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::NonFiniteAction {
            env: env.to_string(),
            index,
            value,
        });
    }
    match space {
        Space::Box(b) => {
            let mut a = action.to_vec();
            b.clip(&mut a);
            Ok(a)
        }
        Space::Discrete(n) => {
            let v = action[0];
            if v.fract() != 0.0 || v < 0.0 || v >= *n as f64 {
                return Err(EnvError::BadDiscreteAction {
                    env: env.to_string(),
                    value: v,
                    n: *n,
                });
            }
            Ok(vec![v])
        }
    }
}
