//! Gymnasium's `Pendulum-v1` (classic_control/pendulum.py), same dynamics, bounds and reward.

use sa_core::rng::{Rng, seeded, uniform};
use sa_core::{BoxSpace, Env, EnvError, Space, Step, check_action, check_physical_state};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;

/// Swing a pendulum up and keep it upright. Observation `[cos theta, sin theta, theta_dot]`,
/// action: torque in `[-2, 2]`, reward `-(theta^2 + 0.1 theta_dot^2 + 0.001 u^2)` with theta
/// normalised to `[-pi, pi)`. Never terminates; `Pendulum-v1` is registered with a 200-step
/// time limit.
pub struct Pendulum {
    state: Option<[f64; 2]>,
    rng: Rng,
    obs_space: BoxSpace,
    act_space: Space,
}

#[derive(Serialize, Deserialize)]
struct PendulumState {
    state: Option<[f64; 2]>,
    rng: Rng,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    pub fn new() -> Self {
        Self {
            state: None,
            rng: seeded(0, 0),
            obs_space: BoxSpace::new(vec![-1.0, -1.0, -MAX_SPEED], vec![1.0, 1.0, MAX_SPEED]),
            act_space: Space::Box(BoxSpace::symmetric(1, MAX_TORQUE)),
        }
    }

    /// `(theta, theta_dot)`, once reset.
    pub fn state(&self) -> Option<[f64; 2]> {
        self.state
    }

    /// Put the pendulum in a given state (tests, replays).
    pub fn set_state(&mut self, theta: f64, theta_dot: f64) {
        self.state = Some([theta, theta_dot]);
    }

    fn obs(&self, [th, thdot]: [f64; 2]) -> Vec<f64> {
        // Gymnasium returns float32 observations.
        vec![
            th.cos() as f32 as f64,
            th.sin() as f32 as f64,
            thdot as f32 as f64,
        ]
    }
}

/// Python's `((x + pi) % (2 pi)) - pi`.
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Env for Pendulum {
    fn id(&self) -> &str {
        "Pendulum-v1"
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
        let th = uniform(&mut self.rng, -PI, PI);
        let thdot = uniform(&mut self.rng, -1.0, 1.0);
        self.state = Some([th, thdot]);
        self.obs([th, thdot])
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let [th, thdot] = self
            .state
            .ok_or_else(|| EnvError::NotReset(self.id().into()))?;
        let u = check_action(self.id(), &self.act_space, action)?[0];
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
        let new_thdot = (thdot + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * L * L) * u) * DT)
            .clamp(-MAX_SPEED, MAX_SPEED);
        let new_th = th + new_thdot * DT;
        self.state = Some([new_th, new_thdot]);
        Ok(Step {
            obs: self.obs([new_th, new_thdot]),
            reward: -cost,
            terminated: false,
            truncated: false,
            info: Vec::new(),
        })
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(200)
    }
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        serde_json::to_value(PendulumState {
            state: self.state,
            rng: self.rng.clone(),
        })
        .map_err(|e| EnvError::BadState {
            env: self.id().into(),
            reason: e.to_string(),
        })
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: PendulumState =
            serde_json::from_value(state.clone()).map_err(|e| EnvError::BadState {
                env: self.id().into(),
                reason: e.to_string(),
            })?;
        self.state = s.state;
        self.rng = s.rng;
        Ok(())
    }
    /// `qpos = [theta]`, `qvel = [theta_dot]`.
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.state.map(|[th, thdot]| (vec![th], vec![thdot]))
    }
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        check_physical_state(self.id(), qpos, qvel, 1, 1)?;
        self.set_state(qpos[0], qvel[0]);
        Ok(self.obs([qpos[0], qvel[0]]))
    }
}
