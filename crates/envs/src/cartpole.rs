//! Gymnasium's `CartPole-v1` (classic_control/cartpole.py): the discrete-action check env.

use sa_core::rng::{Rng, seeded, uniform};
use sa_core::{BoxSpace, Env, EnvError, Space, Step, check_action, check_physical_state};
use serde::{Deserialize, Serialize};

const GRAVITY: f64 = 9.8;
const MASS_CART: f64 = 1.0;
const MASS_POLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASS_CART + MASS_POLE;
const LENGTH: f64 = 0.5;
const POLE_MASS_LENGTH: f64 = MASS_POLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const X_THRESHOLD: f64 = 2.4;

/// Balance a pole on a cart; actions 0 (push left) and 1 (push right); reward 1 per step;
/// terminates when the pole leans more than 12 degrees or the cart leaves `[-2.4, 2.4]`.
/// Registered with a 500-step limit.
pub struct CartPole {
    state: Option<[f64; 4]>,
    rng: Rng,
    obs_space: BoxSpace,
    act_space: Space,
}

#[derive(Serialize, Deserialize)]
struct CartPoleState {
    state: Option<[f64; 4]>,
    rng: Rng,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    pub fn new() -> Self {
        let high = vec![
            X_THRESHOLD * 2.0,
            f64::INFINITY,
            THETA_THRESHOLD * 2.0,
            f64::INFINITY,
        ];
        Self {
            state: None,
            rng: seeded(0, 0),
            obs_space: BoxSpace::new(high.iter().map(|h| -h).collect(), high),
            act_space: Space::Discrete(2),
        }
    }

    fn obs(s: [f64; 4]) -> Vec<f64> {
        s.iter().map(|v| *v as f32 as f64).collect()
    }
}

impl Env for CartPole {
    fn id(&self) -> &str {
        "CartPole-v1"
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
        let s = std::array::from_fn(|_| uniform(&mut self.rng, -0.05, 0.05));
        self.state = Some(s);
        Self::obs(s)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let [x, x_dot, theta, theta_dot] = self
            .state
            .ok_or_else(|| EnvError::NotReset(self.id().into()))?;
        let a = check_action(self.id(), &self.act_space, action)?[0];
        let force = if a == 1.0 { FORCE_MAG } else { -FORCE_MAG };
        let (sin, cos) = theta.sin_cos();
        let temp = (force + POLE_MASS_LENGTH * theta_dot * theta_dot * sin) / TOTAL_MASS;
        let theta_acc = (GRAVITY * sin - cos * temp)
            / (LENGTH * (4.0 / 3.0 - MASS_POLE * cos * cos / TOTAL_MASS));
        let x_acc = temp - POLE_MASS_LENGTH * theta_acc * cos / TOTAL_MASS;
        let s = [
            x + TAU * x_dot,
            x_dot + TAU * x_acc,
            theta + TAU * theta_dot,
            theta_dot + TAU * theta_acc,
        ];
        self.state = Some(s);
        let terminated = s[0].abs() > X_THRESHOLD || s[2].abs() > THETA_THRESHOLD;
        Ok(Step {
            obs: Self::obs(s),
            reward: 1.0,
            terminated,
            truncated: false,
            info: Vec::new(),
        })
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(500)
    }
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        serde_json::to_value(CartPoleState {
            state: self.state,
            rng: self.rng.clone(),
        })
        .map_err(|e| EnvError::BadState {
            env: self.id().into(),
            reason: e.to_string(),
        })
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: CartPoleState =
            serde_json::from_value(state.clone()).map_err(|e| EnvError::BadState {
                env: self.id().into(),
                reason: e.to_string(),
            })?;
        self.state = s.state;
        self.rng = s.rng;
        Ok(())
    }
    /// `qpos = [x, theta]`, `qvel = [x_dot, theta_dot]` (Gymnasium's state is
    /// `[x, x_dot, theta, theta_dot]`).
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.state.map(|s| (vec![s[0], s[2]], vec![s[1], s[3]]))
    }
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        check_physical_state(self.id(), qpos, qvel, 2, 2)?;
        let s = [qpos[0], qvel[0], qpos[1], qvel[1]];
        self.state = Some(s);
        Ok(Self::obs(s))
    }
}
