//! dm_control's `control.Environment` for one suite task, behind [`sa_core::Env`]
//! (docs/dmc-spec.md §1.2-§1.9).
//!
//! [`DmcEnv<T>`] runs any [`DmcTask`] (one per suite domain, with its variants):
//! - `reset(Some(seed))` is `suite.load(domain, task, task_kwargs={'random': seed})` followed by
//!   `reset()`: the task's `np.random.RandomState(seed)` ([`RandomState`]), then `mj_resetData`,
//!   a forward without actuation, the task's `initialize_episode` draws, and the `after_reset`
//!   forward. `reset(None)` continues the same generator, as the next `reset()` of one
//!   dm_control env does. numpy takes seeds in `0..2^32`; a larger `u64` seed is reduced to its
//!   low 32 bits (`seed as u32`), so `2^32 + s` starts as `s` does. Before any seeded reset the
//!   generator is `RandomState(0)` (dm_control would draw from OS entropy).
//! - `step(action)` writes the action into `data.ctrl` unclipped (MuJoCo clamps to `ctrlrange`
//!   inside the actuation stage and leaves `ctrl` as written, which cartpole's reward reads), runs
//!   the legacy `Physics.step(n_sub_steps)` and reads the reward, then the observation. An action
//!   of the wrong length or with a NaN is an error before anything moves.
//! - Episodes last `ceil(time_limit / control_timestep)` = 1000 steps for every task:
//!   [`Env::max_episode_steps`] says so and the registry's `TimeLimit` sets `truncated` on the
//!   last one (dm_control's `LAST` step with discount 1). `terminated` is always false.
//! - A MuJoCo warning during a step (dm_control's `PhysicsError`) is an [`EnvError::BadState`]
//!   from that step; one during a reset is reported by the next `step`.

use super::physics::{Data, Physics, PhysicsError};
use super::rewards::{Sigmoid, Tolerance};
use super::rng::RandomState;
use crate::mujoco::MujocoError;
use mujoco_rs::prelude::*;
use sa_core::{BoxSpace, Env, EnvError, Space, Step, check_action, check_physical_state};
use serde::{Deserialize, Serialize};

/// Only this crate's domains implement [`DmcTask`]: its methods get `&mut MjModel`, which safe
/// code outside could swap for a model of another size.
pub(crate) mod sealed {
    pub trait Sealed {}
}

/// One dm_control suite domain and its tasks (`Task` subclass plus its factory's arguments).
pub trait DmcTask: sealed::Sealed + Send + Sized + 'static {
    /// Which task of the domain (e.g. cartpole's `balance` or `balance_sparse`).
    type Variant: Copy + Send + 'static;
    /// The suite file `<DOMAIN>.xml` and the dm_control domain name.
    const DOMAIN: &'static str;
    /// `_DEFAULT_TIME_LIMIT`, seconds.
    const TIME_LIMIT: f64;
    /// `_CONTROL_TIMESTEP` when the factory passes one (fish, walker); else one physics step per
    /// control step.
    const CONTROL_TIMESTEP: Option<f64> = None;
    /// The length of the flattened observation.
    const OBS_DIM: usize;
    /// Our registry id of `variant`, `dmc/<domain>-<task>`.
    fn id(variant: Self::Variant) -> &'static str;
    /// The task on this domain's compiled model (names resolved to ids once).
    fn new(model: &MjModel, variant: Self::Variant) -> Result<Self, String>;
    /// `initialize_episode`: every draw, in dm_control's order, and the writes into the data (and
    /// model). Runs between the reset's two forwards.
    fn initialize_episode(
        &self,
        physics: &mut Physics,
        rng: &mut RandomState,
    ) -> Result<(), PhysicsError>;
    /// `get_observation`, flattened in the key order of its `OrderedDict`.
    fn observe(&self, d: &Data) -> Vec<f64>;
    /// `get_reward`.
    fn reward(&self, d: &Data) -> f64;
    /// Model values the reset writes and `mj_resetData` does not restore, which a saved state
    /// must therefore carry (reacher's target position); none by default.
    fn model_record(&self, m: &MjModel) -> Vec<f64> {
        let _ = m;
        Vec::new()
    }
    /// Write back a [`DmcTask::model_record`].
    fn restore_model(&self, m: &mut MjModel, record: &[f64]) -> Result<(), String> {
        let _ = m;
        if record.is_empty() {
            Ok(())
        } else {
            Err(format!(
                "this task saves no model values, got {}",
                record.len()
            ))
        }
    }
}

/// `rewards.tolerance` with a task's constant parameters (valid by construction).
pub(crate) fn tolerance(bounds: (f64, f64), margin: f64, sigmoid: Sigmoid, v: f64) -> Tolerance {
    Tolerance::new(bounds, margin, sigmoid, v).expect("the suite's tolerance parameters are valid")
}

/// `dm_control.rl.control.Environment` of one suite task, with flat observations.
pub struct DmcEnv<T: DmcTask> {
    physics: Physics,
    task: T,
    id: &'static str,
    n_sub_steps: usize,
    max_steps: usize,
    rng: RandomState,
    ready: bool,
    /// A `PhysicsError` of the last reset, reported by the next step.
    invalid: Option<String>,
    obs_space: BoxSpace,
    act_space: Space,
}

/// `control.compute_n_steps`: how many physics steps make one control step.
fn n_sub_steps(control: Option<f64>, timestep: f64) -> Result<usize, String> {
    let Some(c) = control else { return Ok(1) };
    let ratio = c / timestep;
    if c < timestep || (ratio - ratio.round()).abs() > 1e-8 {
        return Err(format!(
            "control timestep {c} is not a whole multiple of the physics timestep {timestep}"
        ));
    }
    Ok(ratio.round() as usize)
}

impl<T: DmcTask> DmcEnv<T> {
    /// Load the domain's model from the installed dm_control package and build the task.
    pub fn new(variant: T::Variant) -> Result<Self, MujocoError> {
        let physics = Physics::load(T::DOMAIN)?;
        let id = T::id(variant);
        let m = physics.model();
        let bad = |reason: String| MujocoError::Load {
            path: format!("dm_control/suite/{}.xml", T::DOMAIN).into(),
            reason,
        };
        let task = T::new(m, variant).map_err(bad)?;
        let timestep = m.opt().timestep;
        let n_sub_steps = n_sub_steps(T::CONTROL_TIMESTEP, timestep).map_err(bad)?;
        // dm_control's float `step_limit`; an episode ends at the first count >= it.
        let step_limit = T::TIME_LIMIT / (timestep * n_sub_steps as f64);
        let (low, high): (Vec<f64>, Vec<f64>) = m
            .actuator_ctrlrange()
            .iter()
            .zip(m.actuator_ctrllimited())
            .map(|(r, &limited)| {
                if limited {
                    (r[0], r[1])
                } else {
                    (
                        -mujoco_rs::mujoco_c::mjMAXVAL,
                        mujoco_rs::mujoco_c::mjMAXVAL,
                    )
                }
            })
            .unzip();
        let d = T::OBS_DIM;
        Ok(DmcEnv {
            physics,
            task,
            id,
            n_sub_steps,
            max_steps: step_limit.ceil() as usize,
            rng: RandomState::new(0),
            ready: false,
            invalid: None,
            obs_space: BoxSpace::new(vec![f64::NEG_INFINITY; d], vec![f64::INFINITY; d]),
            act_space: Space::Box(BoxSpace::new(low, high)),
        })
    }

    pub fn data(&self) -> &Data {
        self.physics.data()
    }

    pub fn task(&self) -> &T {
        &self.task
    }

    /// Physics steps per control step (`n_sub_steps`).
    pub fn n_sub_steps(&self) -> usize {
        self.n_sub_steps
    }

    /// The task's generator (to compare with numpy's).
    pub fn random_state(&self) -> &RandomState {
        &self.rng
    }

    /// Env-steps/s of the physics alone (the ceiling of a step of this task on this libmujoco):
    /// first `steps` uniformly random actions from `reset(Some(seed))` through the env, reset
    /// at the time limit, recording each episode's initial `(qpos, qvel)` and actions; then each
    /// episode is set up again (a timed `reset`, the task's own physics, for example cheetah's
    /// 200 settling steps; then `set_physical_state` to the recorded start) and its actions
    /// replayed as `ctrl` + the legacy `Physics.step(n_sub_steps)` alone, timed. Same
    /// trajectories, no reward, observation or checks.
    pub fn physics_rate(&mut self, steps: u64, seed: u64) -> Result<f64, EnvError> {
        let Space::Box(b) = &self.act_space else {
            unreachable!("suite tasks have box actions")
        };
        let (low, high) = (b.low.clone(), b.high.clone());
        let mut rng = sa_core::rng::seeded(seed, 99);
        let start_of = |env: &Self| env.physical_state().expect("the env was reset");
        let mut episodes = Vec::new();
        self.reset(Some(seed));
        let mut current = (start_of(self), Vec::new());
        let mut action = vec![0.0; low.len()];
        for _ in 0..steps {
            for (i, a) in action.iter_mut().enumerate() {
                *a = sa_core::rng::uniform(&mut rng, low[i], high[i]);
            }
            current.1.extend_from_slice(&action);
            self.step(&action)?;
            if current.1.len() / low.len() >= self.max_steps {
                self.reset(None);
                episodes.push(std::mem::replace(
                    &mut current,
                    (start_of(self), Vec::new()),
                ));
            }
        }
        episodes.push(current);
        let mut seconds = 0.0;
        for ((qpos, qvel), actions) in &episodes {
            // The reset is the task's own physics (cheetah's 200 settling steps): timed.
            let start = std::time::Instant::now();
            self.reset(None);
            seconds += start.elapsed().as_secs_f64();
            self.set_physical_state(qpos, qvel)?;
            let start = std::time::Instant::now();
            for a in actions.chunks_exact(low.len()) {
                self.physics.data_mut().ctrl_mut().copy_from_slice(a);
                self.physics
                    .step(self.n_sub_steps)
                    .map_err(|e| self.bad_state(e.to_string()))?;
            }
            seconds += start.elapsed().as_secs_f64();
        }
        Ok(steps as f64 / seconds.max(1e-12))
    }

    fn bad_state(&self, reason: impl Into<String>) -> EnvError {
        EnvError::BadState {
            env: self.id.into(),
            reason: reason.into(),
        }
    }
}

impl<T: DmcTask> Env for DmcEnv<T> {
    fn id(&self) -> &str {
        self.id
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        if let Some(s) = seed {
            self.rng = RandomState::new(s as u32);
        }
        self.physics.reset();
        let init = self
            .task
            .initialize_episode(&mut self.physics, &mut self.rng)
            .and_then(|()| self.physics.after_reset());
        self.invalid = init.err().map(|e| format!("{e} (during reset)"));
        self.ready = true;
        self.task.observe(self.physics.data())
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        if !self.ready {
            return Err(EnvError::NotReset(self.id.into()));
        }
        if let Some(e) = &self.invalid {
            return Err(self.bad_state(e.clone()));
        }
        // Length and NaN only: dm_control writes the raw action, MuJoCo clamps internally.
        check_action(self.id, &self.act_space, action)?;
        self.physics.data_mut().ctrl_mut().copy_from_slice(action);
        self.physics
            .step(self.n_sub_steps)
            .map_err(|e| self.bad_state(e.to_string()))?;
        let d = self.physics.data();
        let reward = self.task.reward(d);
        Ok(Step {
            obs: self.task.observe(d),
            reward,
            terminated: false,
            truncated: false,
            info: Vec::new(),
        })
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.max_steps)
    }
    /// MuJoCo's integration state (`mj_getState(mjSTATE_INTEGRATION)`) and the model values the
    /// reset wrote, as exact f64 bits in hex; numpy's generator state (key, position, cached
    /// Gaussian); the reset flag and a pending reset error.
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        let m = self.physics.model();
        serde_json::to_value(State {
            id: self.id.to_string(),
            mj_state_hex: crate::hex::encode_f64(&self.physics.data().state(STATE_SPEC)),
            model_hex: crate::hex::encode_f64(&self.task.model_record(m)),
            rng: self.rng.clone(),
            ready: self.ready,
            invalid: self.invalid.clone(),
        })
        .map_err(|e| self.bad_state(e.to_string()))
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: State =
            serde_json::from_value(state.clone()).map_err(|e| self.bad_state(e.to_string()))?;
        if s.id != self.id {
            return Err(self.bad_state(format!("the saved state is one of {}", s.id)));
        }
        let mj = crate::hex::decode_f64(&s.mj_state_hex).map_err(|e| self.bad_state(e))?;
        let record = crate::hex::decode_f64(&s.model_hex).map_err(|e| self.bad_state(e))?;
        let want = self.physics.model().state_size(STATE_SPEC);
        if mj.len() != want {
            return Err(self.bad_state(format!(
                "the saved MuJoCo state has {} numbers, this model's has {want}",
                mj.len()
            )));
        }
        let task = &self.task;
        task.restore_model(self.physics.model_mut(), &record)
            .map_err(|e| self.bad_state(e))?;
        self.physics
            .data_mut()
            .set_state(&mj, STATE_SPEC)
            .map_err(|e| self.bad_state(e.to_string()))?;
        // The next legacy Euler step reuses the position/velocity stage of the last mj_step1.
        self.physics.refresh();
        self.rng = s.rng;
        self.ready = s.ready;
        self.invalid = s.invalid;
        Ok(())
    }
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let d = self.physics.data();
        self.ready.then(|| (d.qpos().to_vec(), d.qvel().to_vec()))
    }
    /// `with physics.reset_context(): data.qpos[:] = qpos; data.qvel[:] = qvel`: `mj_resetData`
    /// (time, ctrl and act back to zero), the state written, the `after_reset` forward. The
    /// model values of the episode (reacher's target) stay, and no random number is drawn.
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        let (nq, nv) = (
            self.physics.data().qpos().len(),
            self.physics.data().qvel().len(),
        );
        check_physical_state(self.id, qpos, qvel, nq, nv)?;
        self.physics.reset();
        let d = self.physics.data_mut();
        d.qpos_mut().copy_from_slice(qpos);
        d.qvel_mut().copy_from_slice(qvel);
        self.invalid = self
            .physics
            .after_reset()
            .err()
            .map(|e| format!("{e} (after set_physical_state)"));
        self.ready = true;
        Ok(self.task.observe(self.physics.data()))
    }
}

/// What [`DmcEnv::save_state`] keeps of MuJoCo's data.
const STATE_SPEC: u32 = MjtState::mjSTATE_INTEGRATION as u32;

#[derive(Serialize, Deserialize)]
struct State {
    id: String,
    mj_state_hex: String,
    model_hex: String,
    rng: RandomState,
    ready: bool,
    invalid: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::n_sub_steps;

    #[test]
    fn control_timesteps_become_whole_numbers_of_physics_steps() {
        assert_eq!(n_sub_steps(None, 0.01), Ok(1));
        assert_eq!(n_sub_steps(Some(0.04), 0.004), Ok(10));
        assert_eq!(n_sub_steps(Some(0.025), 0.0025), Ok(10));
        assert!(n_sub_steps(Some(0.001), 0.004).is_err());
        assert!(n_sub_steps(Some(0.01), 0.004).is_err());
    }
}
