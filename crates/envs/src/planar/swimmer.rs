//! `rapier/Swimmer-v0`: Gymnasium's `Swimmer-v5` (swimmer.xml) on rapier2d, with MuJoCo's
//! inertia-box fluid forces computed here (rapier has no fluid).

use super::env::{PlanarTask, TaskOutcome, sum_sq, uniform_noise};
use super::model::{Actuator, Fluid, Hinge, Link, Material, PlanarModel, capsule};
use super::sim::PlanarSim;
use sa_core::rng::Rng;
use serde::{Deserialize, Serialize};

/// Swim forward (+x) in a viscous fluid, seen from above. Observation (8): the root angle and
/// the two joint angles, then qvel (x, y, angle, joints). Action (2): torques in [-1, 1] x 150.
/// Reward: forward velocity minus 1e-4 |a|^2. Never terminates; 1000-step limit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Swimmer;

const CTRL_COST: f64 = 1e-4;
const RESET_NOISE: f64 = 0.1;

fn hinge(anchor: [f64; 2]) -> Option<Hinge> {
    let limit = 100f64.to_radians();
    Some(Hinge {
        anchor,
        sign: 1.0,
        range: Some([-limit, limit]),
        stiffness: 0.0,
        damping: 0.0,
        armature: 0.1,
    })
}

impl PlanarTask for Swimmer {
    const ID: &'static str = "rapier/Swimmer-v0";
    const MAX_EPISODE_STEPS: usize = 1000;

    fn model() -> PlanarModel {
        let mat = Material {
            density: 1000.0,
            friction: 1.0,
            collides: false,
        };
        let r = 0.1;
        PlanarModel {
            links: vec![
                Link {
                    name: "torso",
                    parent: None,
                    origin: [0.0, 0.0],
                    geoms: vec![capsule([1.5, 0.0], [0.5, 0.0], r, mat)],
                    hinge: None,
                },
                Link {
                    name: "mid",
                    parent: Some(0),
                    origin: [0.5, 0.0],
                    geoms: vec![capsule([0.5, 0.0], [-0.5, 0.0], r, mat)],
                    hinge: hinge([0.5, 0.0]),
                },
                Link {
                    name: "back",
                    parent: Some(1),
                    origin: [-0.5, 0.0],
                    geoms: vec![capsule([-0.5, 0.0], [-1.5, 0.0], r, mat)],
                    hinge: hinge([-0.5, 0.0]),
                },
            ],
            actuators: vec![
                Actuator {
                    link: 1,
                    gear: 150.0,
                },
                Actuator {
                    link: 2,
                    gear: 150.0,
                },
            ],
            total_mass: None,
            gravity: 0.0,
            ground_friction: None,
            timestep: 0.01,
            frame_skip: 4,
            root_z_ref: 0.0,
            root_sign: 1.0,
            fluid: Some(Fluid {
                density: 4000.0,
                viscosity: 0.1,
            }),
            // `<default><joint armature='0.1'/>` reaches the root's slides and hinge too.
            root_armature: [0.1, 0.1],
        }
    }

    fn obs_dim() -> usize {
        8
    }

    fn initial_state(&mut self, init_qpos: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(init_qpos, RESET_NOISE, rng)
    }

    fn observe(&self, sim: &PlanarSim) -> Vec<f64> {
        let mut obs = sim.qpos()[2..].to_vec();
        obs.extend(sim.qvel());
        obs
    }

    fn outcome(&self, before: &[f64], sim: &PlanarSim, action: &[f64]) -> TaskOutcome {
        let q = sim.qpos();
        let dt = sim.model().timestep * sim.model().frame_skip as f64;
        let x_velocity = (q[0] - before[0]) / dt;
        let y_velocity = (q[1] - before[1]) / dt;
        let ctrl_cost = CTRL_COST * sum_sq(action);
        TaskOutcome {
            reward: x_velocity - ctrl_cost,
            terminated: false,
            info: vec![
                ("x_position", q[0]),
                ("y_position", q[1]),
                ("distance_from_origin", q[0].hypot(q[1])),
                ("x_velocity", x_velocity),
                ("y_velocity", y_velocity),
                ("reward_forward", x_velocity),
                ("reward_ctrl", -ctrl_cost),
            ],
        }
    }
}
