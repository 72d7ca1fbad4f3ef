//! `rapier/Hopper-v0`: Gymnasium's `Hopper-v5` (hopper.xml) on rapier2d.

use super::env::{PlanarTask, TaskOutcome, sum_sq, uniform_noise};
use super::model::{Actuator, Hinge, Link, Material, PlanarModel, capsule_xz};
use super::sim::PlanarSim;
use sa_core::rng::Rng;
use serde::{Deserialize, Serialize};

/// Hop forward on one leg without falling. Observation (11): qpos without rootx (rootz, rooty,
/// thigh, leg, foot), then qvel clipped to [-10, 10]. Action (3): torques in [-1, 1] x 200.
/// Reward: forward velocity + 1 while healthy - 1e-3 |a|^2. Terminates when unhealthy: torso
/// height <= 0.7, |rooty| >= 0.2, or any of qpos[2:], qvel leaves (-100, 100).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Hopper;

const CTRL_COST: f64 = 1e-3;
const RESET_NOISE: f64 = 5e-3;

/// A leg joint: MJCF axis `0 -1 0` (so sign +1), armature 1, damping 1.
pub(crate) fn leg_hinge(
    anchor: [f64; 2],
    range_deg: [f64; 2],
    armature: f64,
    damping: f64,
) -> Option<Hinge> {
    Some(Hinge {
        anchor,
        sign: 1.0,
        range: Some([range_deg[0].to_radians(), range_deg[1].to_radians()]),
        stiffness: 0.0,
        damping,
        armature,
    })
}

/// Observation of Hopper and Walker2d: qpos[1:], then qvel clipped to [-10, 10].
pub(crate) fn clipped_obs(sim: &PlanarSim) -> Vec<f64> {
    let mut obs = sim.qpos()[1..].to_vec();
    obs.extend(sim.qvel().into_iter().map(|v| v.clamp(-10.0, 10.0)));
    obs
}

/// Forward + healthy - control reward of Hopper and Walker2d.
pub(crate) fn legged_outcome(
    before: &[f64],
    sim: &PlanarSim,
    action: &[f64],
    healthy: bool,
) -> TaskOutcome {
    let x = sim.qpos()[0];
    let dt = sim.model().timestep * sim.model().frame_skip as f64;
    let x_velocity = (x - before[0]) / dt;
    let ctrl_cost = CTRL_COST * sum_sq(action);
    let survive = if healthy { 1.0 } else { 0.0 };
    TaskOutcome {
        reward: x_velocity + survive - ctrl_cost,
        terminated: !healthy,
        info: vec![
            ("x_position", x),
            ("z_distance_from_origin", sim.qpos()[1] - 1.25),
            ("x_velocity", x_velocity),
            ("reward_forward", x_velocity),
            ("reward_ctrl", -ctrl_cost),
            ("reward_survive", survive),
        ],
    }
}

impl Hopper {
    /// Gymnasium's `is_healthy` for Hopper-v5.
    pub fn is_healthy(sim: &PlanarSim) -> bool {
        let q = sim.qpos();
        let state_ok = q[2..]
            .iter()
            .chain(sim.qvel().iter())
            .all(|&s| -100.0 < s && s < 100.0);
        state_ok && q[1] > 0.7 && -0.2 < q[2] && q[2] < 0.2
    }
}

impl PlanarTask for Hopper {
    const ID: &'static str = "rapier/Hopper-v0";
    const MAX_EPISODE_STEPS: usize = 1000;

    fn model() -> PlanarModel {
        let mat = Material {
            density: 1000.0,
            friction: 0.9,
            collides: true,
        };
        let up = 0.0;
        PlanarModel {
            links: vec![
                Link {
                    name: "torso",
                    parent: None,
                    origin: [0.0, 1.25],
                    geoms: vec![capsule_xz([0.0, 1.25], up, 0.2, 0.05, mat)],
                    hinge: None,
                },
                Link {
                    name: "thigh",
                    parent: Some(0),
                    origin: [0.0, 1.05],
                    geoms: vec![capsule_xz([0.0, 0.825], up, 0.225, 0.05, mat)],
                    hinge: leg_hinge([0.0, 1.05], [-150.0, 0.0], 1.0, 1.0),
                },
                Link {
                    name: "leg",
                    parent: Some(1),
                    origin: [0.0, 0.35],
                    geoms: vec![capsule_xz([0.0, 0.35], up, 0.25, 0.04, mat)],
                    hinge: leg_hinge([0.0, 0.6], [-150.0, 0.0], 1.0, 1.0),
                },
                Link {
                    name: "foot",
                    parent: Some(2),
                    origin: [0.13, 0.0],
                    geoms: vec![capsule_xz(
                        [0.065, 0.1],
                        -std::f64::consts::FRAC_PI_2,
                        0.195,
                        0.06,
                        mat.friction(2.0),
                    )],
                    hinge: leg_hinge([0.0, 0.1], [-45.0, 45.0], 1.0, 1.0),
                },
            ],
            actuators: (1..=3).map(|link| Actuator { link, gear: 200.0 }).collect(),
            total_mass: None,
            gravity: 9.81,
            ground_friction: Some(1.0),
            timestep: 0.002,
            frame_skip: 4,
            root_z_ref: 0.0,
            root_sign: -1.0,
            fluid: None,
            root_armature: [0.0, 0.0],
        }
    }

    fn obs_dim() -> usize {
        11
    }

    fn initial_state(&mut self, init_qpos: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(init_qpos, RESET_NOISE, rng)
    }

    fn observe(&self, sim: &PlanarSim) -> Vec<f64> {
        clipped_obs(sim)
    }

    fn outcome(&self, before: &[f64], sim: &PlanarSim, action: &[f64]) -> TaskOutcome {
        legged_outcome(before, sim, action, Self::is_healthy(sim))
    }
}
