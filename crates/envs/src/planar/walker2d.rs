//! `rapier/Walker2d-v0`: Gymnasium's `Walker2d-v5` (walker2d_v5.xml) on rapier2d.

use super::env::{PlanarTask, TaskOutcome, uniform_noise};
use super::hopper::{clipped_obs, leg_hinge, legged_outcome};
use super::model::{Actuator, Link, Material, PlanarModel, capsule_xz};
use super::sim::PlanarSim;
use sa_core::rng::Rng;
use serde::{Deserialize, Serialize};

/// Walk forward on two legs without falling. Observation (17): qpos without rootx, then qvel
/// clipped to [-10, 10]. Action (6): torques in [-1, 1] x 100 (right thigh, leg, foot, then
/// left). Reward: forward velocity + 1 while healthy - 1e-3 |a|^2. Terminates when the torso
/// height leaves (0.8, 2.0) or |rooty| >= 1.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Walker2d;

const RESET_NOISE: f64 = 5e-3;

impl Walker2d {
    /// Gymnasium's `is_healthy` for Walker2d-v5.
    pub fn is_healthy(sim: &PlanarSim) -> bool {
        let q = sim.qpos();
        0.8 < q[1] && q[1] < 2.0 && -1.0 < q[2] && q[2] < 1.0
    }
}

impl PlanarTask for Walker2d {
    const ID: &'static str = "rapier/Walker2d-v0";
    const MAX_EPISODE_STEPS: usize = 1000;

    fn model() -> PlanarModel {
        let mat = Material {
            density: 1000.0,
            friction: 0.9,
            collides: true,
        };
        let (up, flat) = (0.0, -std::f64::consts::FRAC_PI_2);
        let mut links = vec![Link {
            name: "torso",
            parent: None,
            origin: [0.0, 1.25],
            geoms: vec![capsule_xz([0.0, 1.25], up, 0.2, 0.05, mat)],
            hinge: None,
        }];
        for (thigh, leg, foot) in [
            ("thigh", "leg", "foot"),
            ("thigh_left", "leg_left", "foot_left"),
        ] {
            let base = links.len();
            links.push(Link {
                name: thigh,
                parent: Some(0),
                origin: [0.0, 1.05],
                geoms: vec![capsule_xz([0.0, 0.825], up, 0.225, 0.05, mat)],
                hinge: leg_hinge([0.0, 1.05], [-150.0, 0.0], 0.01, 0.1),
            });
            links.push(Link {
                name: leg,
                parent: Some(base),
                origin: [0.0, 0.35],
                geoms: vec![capsule_xz([0.0, 0.35], up, 0.25, 0.04, mat)],
                hinge: leg_hinge([0.0, 0.6], [-150.0, 0.0], 0.01, 0.1),
            });
            links.push(Link {
                name: foot,
                parent: Some(base + 1),
                origin: [0.2, 0.0],
                geoms: vec![capsule_xz([0.1, 0.1], flat, 0.1, 0.06, mat.friction(1.9))],
                hinge: leg_hinge([0.0, 0.1], [-45.0, 45.0], 0.01, 0.1),
            });
        }
        PlanarModel {
            links,
            actuators: (1..=6).map(|link| Actuator { link, gear: 100.0 }).collect(),
            total_mass: None,
            gravity: 9.81,
            ground_friction: Some(0.7),
            timestep: 0.002,
            frame_skip: 4,
            root_z_ref: 0.0,
            root_sign: -1.0,
            fluid: None,
            root_armature: [0.0, 0.0],
        }
    }

    fn obs_dim() -> usize {
        17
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
