//! `rapier/Reacher-v0`: Gymnasium's `Reacher-v5` (reacher.xml) on rapier2d.

use super::env::{PlanarTask, TaskOutcome, sum_sq};
use super::model::{Actuator, Hinge, Link, Material, PlanarModel, capsule, sphere};
use super::sim::PlanarSim;
use sa_core::rng::{Rng, uniform};
use serde::{Deserialize, Serialize};

/// Move the fingertip of a two-link arm to a random target, seen from above. Observation (10):
/// cos and sin of both joint angles, the target (x, y), both joint velocities, fingertip minus
/// target (x, y). Action (2): torques in [-1, 1] x 200. Reward: -|fingertip - target| - |a|^2.
/// Never terminates; 50-step limit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Reacher {
    /// This episode's target.
    pub goal: [f64; 2],
}

/// The fingertip's centre on link 1, in the rest configuration.
pub const FINGERTIP: [f64; 2] = [0.21, 0.0];

fn hinge(anchor: [f64; 2], range: Option<[f64; 2]>) -> Option<Hinge> {
    Some(Hinge {
        anchor,
        sign: 1.0,
        range,
        stiffness: 0.0,
        damping: 1.0,
        armature: 1.0,
    })
}

impl Reacher {
    /// Fingertip position in the world.
    pub fn fingertip(sim: &PlanarSim) -> [f64; 2] {
        sim.point(1, FINGERTIP)
    }
}

impl PlanarTask for Reacher {
    const ID: &'static str = "rapier/Reacher-v0";
    const MAX_EPISODE_STEPS: usize = 50;

    fn model() -> PlanarModel {
        let mat = Material {
            density: 1000.0,
            friction: 1.0,
            collides: false,
        };
        PlanarModel {
            links: vec![
                Link {
                    name: "body0",
                    parent: None,
                    origin: [0.0, 0.0],
                    geoms: vec![capsule([0.0, 0.0], [0.1, 0.0], 0.01, mat)],
                    hinge: hinge([0.0, 0.0], None),
                },
                Link {
                    name: "body1",
                    parent: Some(0),
                    origin: [0.1, 0.0],
                    // The fingertip body is welded to body1: one rigid link.
                    geoms: vec![
                        capsule([0.1, 0.0], [0.2, 0.0], 0.01, mat),
                        sphere(FINGERTIP, 0.01, mat),
                    ],
                    hinge: hinge([0.1, 0.0], Some([-3.0, 3.0])),
                },
            ],
            actuators: vec![
                Actuator {
                    link: 0,
                    gear: 200.0,
                },
                Actuator {
                    link: 1,
                    gear: 200.0,
                },
            ],
            total_mass: None,
            gravity: 0.0,
            ground_friction: None,
            timestep: 0.01,
            frame_skip: 2,
            root_z_ref: 0.0,
            root_sign: 1.0,
            fluid: None,
            root_armature: [0.0, 0.0],
        }
    }

    fn obs_dim() -> usize {
        10
    }

    fn initial_state(&mut self, init_qpos: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        // Gymnasium draws noise for all 4 qpos (arm + target slides), then the goal by
        // rejection, then 4 qvel; the target's entries are overwritten.
        let noise: Vec<f64> = (0..4).map(|_| uniform(rng, -0.1, 0.1)).collect();
        let qpos = init_qpos.iter().zip(&noise).map(|(q, n)| q + n).collect();
        self.goal = loop {
            let g = [uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2)];
            if g[0].hypot(g[1]) < 0.2 {
                break g;
            }
        };
        let qvel: Vec<f64> = (0..4).map(|_| uniform(rng, -0.005, 0.005)).collect();
        (qpos, qvel[..2].to_vec())
    }

    fn observe(&self, sim: &PlanarSim) -> Vec<f64> {
        let q = sim.qpos();
        let qd = sim.qvel();
        let tip = Self::fingertip(sim);
        vec![
            q[0].cos(),
            q[1].cos(),
            q[0].sin(),
            q[1].sin(),
            self.goal[0],
            self.goal[1],
            qd[0],
            qd[1],
            tip[0] - self.goal[0],
            tip[1] - self.goal[1],
        ]
    }

    fn outcome(&self, _before: &[f64], sim: &PlanarSim, action: &[f64]) -> TaskOutcome {
        let tip = Self::fingertip(sim);
        let reward_dist = -(tip[0] - self.goal[0]).hypot(tip[1] - self.goal[1]);
        let reward_ctrl = -sum_sq(action);
        TaskOutcome {
            reward: reward_dist + reward_ctrl,
            terminated: false,
            info: vec![("reward_dist", reward_dist), ("reward_ctrl", reward_ctrl)],
        }
    }
}
