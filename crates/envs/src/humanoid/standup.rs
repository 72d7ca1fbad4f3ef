//! The task: stand up from lying on the floor (humanoidstandup_v5.py).

use super::sim::HumanoidSim;
use sa_core::rng::{Rng, seeded, uniform};
use sa_core::{BoxSpace, Env, EnvError, Space, Step, check_action, check_physical_state};
use serde::{Deserialize, Serialize};

const CTRL_COST: f64 = 0.1;
const IMPACT_COST: f64 = 0.5e-6;
const IMPACT_MAX: f64 = 10.0;
const RESET_NOISE: f64 = 1e-2;
/// `model.opt.timestep`, by which Gymnasium divides the torso height.
const TIMESTEP: f64 = 0.003;
/// Observation, as Gymnasium v5's default: qpos without x, y (22), qvel (23), cinert (13 x 10),
/// cvel (13 x 6), qfrc_actuator without the root (17), cfrc_ext (13 x 6).
pub const OBS_DIM: usize = 348;

/// Stand up. Observation (348, Gymnasium v5's layout): qpos[2:] (torso height, orientation
/// quaternion, 17 hinge angles), qvel (23), the 13 bodies' com-based inertia (`cinert`, 130) and
/// velocity (`cvel`, 78), the actuator forces on the hinges (`qfrc_actuator[6:]`, 17), the
/// bodies' contact wrenches (`cfrc_ext`, 78). Action (17): controls in [-0.4, 0.4] x gears.
/// Reward: torso height / 0.003 - 0.1 |ctrl|^2 - min(0.5e-6 |cfrc_ext|^2, 10) + 1. Never
/// terminates; 1000-step limit.
pub struct HumanoidStandup {
    sim: HumanoidSim,
    rng: Rng,
    init_qpos: Vec<f64>,
    last_ctrl: Vec<f64>,
    /// Per hinge (qpos order): the index of its actuator (actuator order) and its gear.
    hinge_actuator: Vec<Option<(usize, f64)>>,
    ready: bool,
    obs_space: BoxSpace,
    act_space: Space,
}

#[derive(Serialize, Deserialize)]
struct State {
    sim: serde_json::Value,
    rng: Rng,
    last_ctrl: Vec<f64>,
    ready: bool,
}

impl Default for HumanoidStandup {
    fn default() -> Self {
        Self::new()
    }
}

impl HumanoidStandup {
    pub const ID: &'static str = "rapier/HumanoidStandup-v0";

    pub fn new() -> Self {
        let sim = HumanoidSim::new();
        let init_qpos = sim.qpos();
        let n = sim.num_hinges();
        let hinge_actuator = sim
            .hinge_names()
            .iter()
            .map(|name| {
                super::model::ACTUATORS
                    .iter()
                    .position(|(n, _)| n == name)
                    .map(|i| (i, super::model::ACTUATORS[i].1 as f64))
            })
            .collect();
        Self {
            hinge_actuator,
            sim,
            rng: seeded(0, 0),
            init_qpos,
            last_ctrl: vec![0.0; n],
            ready: false,
            obs_space: BoxSpace::new(
                vec![f64::NEG_INFINITY; OBS_DIM],
                vec![f64::INFINITY; OBS_DIM],
            ),
            act_space: Space::Box(BoxSpace::symmetric(n, 0.4)),
        }
    }

    pub fn sim(&self) -> &HumanoidSim {
        &self.sim
    }

    /// Put the robot in a given state (tests, replays).
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
        self.sim.set_state(qpos, qvel);
        self.last_ctrl.iter_mut().for_each(|c| *c = 0.0);
        self.ready = true;
        self.observe()
    }

    fn observe(&self) -> Vec<f64> {
        let mut obs = self.sim.qpos()[2..].to_vec();
        obs.extend(self.sim.qvel());
        let (cinert, cvel, cfrc_ext) = self.sim.com_based();
        obs.extend(cinert);
        obs.extend(cvel);
        obs.extend(self.qfrc_actuator());
        obs.extend(cfrc_ext);
        obs
    }

    /// The motors' generalised forces, per hinge in qpos order (not actuator order).
    fn qfrc_actuator(&self) -> impl Iterator<Item = f64> + '_ {
        self.hinge_actuator
            .iter()
            .map(|a| a.map_or(0.0, |(i, gear)| gear * self.last_ctrl[i]))
    }

    fn bad_state(&self, reason: String) -> EnvError {
        EnvError::BadState {
            env: Self::ID.into(),
            reason,
        }
    }
}

impl Env for HumanoidStandup {
    fn id(&self) -> &str {
        Self::ID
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
        let qpos: Vec<f64> = self
            .init_qpos
            .iter()
            .map(|q| q + uniform(&mut self.rng, -RESET_NOISE, RESET_NOISE))
            .collect();
        let qvel: Vec<f64> = (0..self.init_qpos.len() - 1)
            .map(|_| uniform(&mut self.rng, -RESET_NOISE, RESET_NOISE))
            .collect();
        self.set_state(&qpos, &qvel)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        if !self.ready {
            return Err(EnvError::NotReset(Self::ID.into()));
        }
        let ctrl = check_action(Self::ID, &self.act_space, action)?;
        self.sim.step(&ctrl);
        self.last_ctrl.copy_from_slice(&ctrl);
        let q = self.sim.qpos();
        let uph = q[2] / TIMESTEP;
        // Gymnasium's `data.ctrl` holds the action as given; MuJoCo clamps it where it applies it.
        let ctrl_cost = CTRL_COST * action.iter().map(|u| u * u).sum::<f64>();
        let impact = (IMPACT_COST * self.sim.contact_sq()).min(IMPACT_MAX);
        Ok(Step {
            obs: self.observe(),
            reward: uph - ctrl_cost - impact + 1.0,
            terminated: false,
            truncated: false,
            info: vec![
                ("x_position", q[0]),
                ("y_position", q[1]),
                ("z_distance_from_origin", q[2] - self.init_qpos[2]),
                ("reward_linup", uph),
                ("reward_quadctrl", -ctrl_cost),
                ("reward_impact", -impact),
            ],
        })
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(1000)
    }
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        let sim = self.sim.save().map_err(|e| self.bad_state(e))?;
        serde_json::to_value(State {
            sim,
            rng: self.rng.clone(),
            last_ctrl: self.last_ctrl.clone(),
            ready: self.ready,
        })
        .map_err(|e| self.bad_state(e.to_string()))
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: State =
            serde_json::from_value(state.clone()).map_err(|e| self.bad_state(e.to_string()))?;
        self.sim.load(&s.sim).map_err(|e| self.bad_state(e))?;
        self.rng = s.rng;
        self.last_ctrl = s.last_ctrl;
        self.ready = s.ready;
        Ok(())
    }
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.ready.then(|| (self.sim.qpos(), self.sim.qvel()))
    }
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        let (nq, nv) = (self.sim.qpos().len(), self.sim.qvel().len());
        check_physical_state(Self::ID, qpos, qvel, nq, nv)?;
        Ok(self.set_state(qpos, qvel))
    }
}
