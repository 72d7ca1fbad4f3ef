//! One [`Env`] implementation for every planar task: a [`PlanarTask`] supplies the model, the
//! reset distribution, the observation and the reward; [`PlanarEnv`] does the rest (seeding,
//! action checks, the physics, exact save and restore).

use super::model::PlanarModel;
use super::sim::PlanarSim;
pub(crate) use crate::TaskOutcome;
use sa_core::rng::{Rng, seeded, uniform};
use sa_core::{BoxSpace, Env, EnvError, Space, Step, check_action, check_physical_state};
use serde::{Serialize, de::DeserializeOwned};

/// A task on a planar robot, written after Gymnasium's v5 class of the same name.
pub trait PlanarTask: Send + Default + Clone + Serialize + DeserializeOwned + 'static {
    /// Registered id, e.g. `rapier/HalfCheetah-v0`.
    const ID: &'static str;
    /// The time limit.
    const MAX_EPISODE_STEPS: usize;
    fn model() -> PlanarModel;
    fn obs_dim() -> usize;
    /// Sample the initial `(qpos, qvel)` around the rest state `init_qpos` (zero velocity),
    /// drawing from `rng` in Gymnasium's order; the task may keep per-episode state (a goal).
    fn initial_state(&mut self, init_qpos: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>);
    fn observe(&self, sim: &PlanarSim) -> Vec<f64>;
    /// Reward and termination of a step from `qpos_before` with `action` as the policy gave it
    /// (the physics got it clipped; Gymnasium's control costs use it unclipped).
    fn outcome(&self, qpos_before: &[f64], sim: &PlanarSim, action: &[f64]) -> TaskOutcome;
}

/// A planar locomotion env; see [`crate::planar`] for the registered tasks.
pub struct PlanarEnv<T: PlanarTask> {
    sim: PlanarSim,
    task: T,
    rng: Rng,
    init_qpos: Vec<f64>,
    ready: bool,
    obs_space: BoxSpace,
    act_space: Space,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct State<T> {
    sim: serde_json::Value,
    task: T,
    rng: Rng,
    ready: bool,
}

impl<T: PlanarTask> Default for PlanarEnv<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: PlanarTask> PlanarEnv<T> {
    pub fn new() -> Self {
        let model = T::model();
        let n_act = model.actuators.len();
        let sim = PlanarSim::new(model);
        let init_qpos = sim.qpos();
        let d = T::obs_dim();
        Self {
            sim,
            task: T::default(),
            rng: seeded(0, 0),
            init_qpos,
            ready: false,
            obs_space: BoxSpace::new(vec![f64::NEG_INFINITY; d], vec![f64::INFINITY; d]),
            act_space: Space::Box(BoxSpace::symmetric(n_act, 1.0)),
        }
    }

    /// The simulation (for tests and analysis).
    pub fn sim(&self) -> &PlanarSim {
        &self.sim
    }

    /// Put the robot in a given state (tests, replays); the task's own state is kept.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
        self.sim.set_state(qpos, qvel);
        self.ready = true;
        self.task.observe(&self.sim)
    }

    /// The task's per-episode state (e.g. Reacher's goal).
    pub fn task(&self) -> &T {
        &self.task
    }

    pub fn task_mut(&mut self) -> &mut T {
        &mut self.task
    }

    /// The rest configuration's qpos (MuJoCo's `init_qpos`).
    pub fn init_qpos(&self) -> &[f64] {
        &self.init_qpos
    }

    /// The control time step (`timestep x frame_skip`).
    pub fn dt(&self) -> f64 {
        self.sim.model().timestep * self.sim.model().frame_skip as f64
    }

    fn bad_state(&self, reason: String) -> EnvError {
        EnvError::BadState {
            env: T::ID.into(),
            reason,
        }
    }
}

impl<T: PlanarTask> Env for PlanarEnv<T> {
    fn id(&self) -> &str {
        T::ID
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        if let Some(s) = seed {
            self.rng = seeded(s, 0);
        }
        let (qpos, qvel) = self.task.initial_state(&self.init_qpos, &mut self.rng);
        self.set_state(&qpos, &qvel)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        if !self.ready {
            return Err(EnvError::NotReset(T::ID.into()));
        }
        let a = check_action(T::ID, &self.act_space, action)?;
        let before = self.sim.qpos();
        self.sim.step(&a);
        // The motors see the clipped action; the control cost, as in Gymnasium, the raw one
        // (MuJoCo clamps `ctrl` to `ctrlrange` only where it applies it).
        let out = self.task.outcome(&before, &self.sim, action);
        Ok(Step {
            obs: self.task.observe(&self.sim),
            reward: out.reward,
            terminated: out.terminated,
            truncated: false,
            info: out.info,
        })
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(T::MAX_EPISODE_STEPS)
    }
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        let sim = self.sim.save().map_err(|e| self.bad_state(e))?;
        serde_json::to_value(State {
            sim,
            task: self.task.clone(),
            rng: self.rng.clone(),
            ready: self.ready,
        })
        .map_err(|e| self.bad_state(e.to_string()))
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: State<T> =
            serde_json::from_value(state.clone()).map_err(|e| self.bad_state(e.to_string()))?;
        self.sim.load(&s.sim).map_err(|e| self.bad_state(e))?;
        self.task = s.task;
        self.rng = s.rng;
        self.ready = s.ready;
        Ok(())
    }
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.ready.then(|| (self.sim.qpos(), self.sim.qvel()))
    }
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        let n = self.sim.model().nq();
        check_physical_state(T::ID, qpos, qvel, n, n)?;
        Ok(self.set_state(qpos, qvel))
    }
}

/// Sum of squares (the control costs).
pub fn sum_sq(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum()
}

/// Uniform reset noise of +-`scale` on every qpos and qvel entry (Swimmer, Hopper, Walker2d).
pub fn uniform_noise(init_qpos: &[f64], scale: f64, rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
    let qpos = init_qpos
        .iter()
        .map(|q| q + uniform(rng, -scale, scale))
        .collect();
    let qvel = (0..init_qpos.len())
        .map(|_| uniform(rng, -scale, scale))
        .collect();
    (qpos, qvel)
}
