//! `TimeLimit`: truncate episodes after a fixed number of steps (Gymnasium's wrapper).

use crate::env::{Env, EnvError, Step};
use crate::space::{BoxSpace, Space};

/// Sets `truncated = true` on every step at or past `max_steps`, as Gymnasium's `TimeLimit`
/// does, even when the inner env terminated on that very step (then both flags are set;
/// `terminated` wins for bootstrapping: the agents bootstrap only `truncated && !terminated`).
pub struct TimeLimit<E> {
    inner: E,
    max_steps: usize,
    elapsed: Option<usize>,
}

impl<E: Env> TimeLimit<E> {
    pub fn new(inner: E, max_steps: usize) -> Self {
        Self {
            inner,
            max_steps,
            elapsed: None,
        }
    }

    pub fn inner(&self) -> &E {
        &self.inner
    }

    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }

    /// Steps taken in the current episode (`None` before the first reset).
    pub fn elapsed(&self) -> Option<usize> {
        self.elapsed
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> &BoxSpace {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        self.elapsed = Some(0);
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let elapsed = self
            .elapsed
            .ok_or_else(|| EnvError::NotReset(self.inner.id().to_string()))?;
        let mut step = self.inner.step(action)?;
        let elapsed = elapsed + 1;
        self.elapsed = Some(elapsed);
        if elapsed >= self.max_steps {
            step.truncated = true;
        }
        Ok(step)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.max_steps)
    }
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        Ok(serde_json::json!({
            "elapsed": self.elapsed,
            "inner": self.inner.save_state()?,
        }))
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let bad = |reason: &str| EnvError::BadState {
            env: self.inner.id().to_string(),
            reason: reason.to_string(),
        };
        let elapsed = state.get("elapsed").ok_or_else(|| bad("no `elapsed`"))?;
        let elapsed = match elapsed {
            serde_json::Value::Null => None,
            v => Some(
                v.as_u64()
                    .ok_or_else(|| bad("`elapsed` is not an integer"))? as usize,
            ),
        };
        let inner = state.get("inner").ok_or_else(|| bad("no `inner`"))?;
        self.inner.load_state(inner)?;
        self.elapsed = elapsed;
        Ok(())
    }
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.physical_state()
    }
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        self.inner.set_physical_state(qpos, qvel)
    }
}
