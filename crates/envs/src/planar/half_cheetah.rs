//! `rapier/HalfCheetah-v0`: Gymnasium's `HalfCheetah-v5` (half_cheetah.xml) on rapier2d.

use super::env::{PlanarTask, TaskOutcome, sum_sq};
use super::model::{Actuator, Hinge, Link, Material, PlanarModel, add, capsule, capsule_xz};
use super::sim::PlanarSim;
use sa_core::rng::{Rng, standard_normal, uniform};
use serde::{Deserialize, Serialize};

/// Run forward. Observation (17): qpos without rootx (rootz, rooty, 6 joint angles), then qvel
/// (9). Action (6): torques in [-1, 1] x gears 120/90/60/120/60/30. Reward: forward velocity of
/// the torso minus 0.1 |a|^2. Never terminates; 1000-step limit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct HalfCheetah;

const CTRL_COST: f64 = 0.1;
const RESET_NOISE: f64 = 0.1;

/// A leg joint of the cheetah: MJCF axis `0 1 0`, spring to 0, damper, armature 0.1.
fn hinge(anchor: [f64; 2], range: [f64; 2], stiffness: f64, damping: f64) -> Option<Hinge> {
    Some(Hinge {
        anchor,
        sign: -1.0,
        range: Some(range),
        stiffness,
        damping,
        armature: 0.1,
    })
}

impl PlanarTask for HalfCheetah {
    const ID: &'static str = "rapier/HalfCheetah-v0";
    const MAX_EPISODE_STEPS: usize = 1000;

    fn model() -> PlanarModel {
        let mat = Material {
            density: 1000.0,
            friction: 0.4,
            collides: true,
        };
        let r = 0.046;
        let torso = [0.0, 0.7];
        let bthigh = add(torso, [-0.5, 0.0]);
        let bshin = add(bthigh, [0.16, -0.25]);
        let bfoot = add(bshin, [-0.28, -0.14]);
        let fthigh = add(torso, [0.5, 0.0]);
        let fshin = add(fthigh, [-0.14, -0.24]);
        let ffoot = add(fshin, [0.13, -0.18]);
        let link = |name, parent, origin, geom, hinge| Link {
            name,
            parent,
            origin,
            geoms: vec![geom],
            hinge,
        };
        PlanarModel {
            links: vec![
                Link {
                    name: "torso",
                    parent: None,
                    origin: torso,
                    geoms: vec![
                        capsule(add(torso, [-0.5, 0.0]), add(torso, [0.5, 0.0]), r, mat),
                        capsule_xz(add(torso, [0.6, 0.1]), 0.87, 0.15, r, mat),
                    ],
                    hinge: None,
                },
                link(
                    "bthigh",
                    Some(0),
                    bthigh,
                    capsule_xz(add(bthigh, [0.1, -0.13]), -3.8, 0.145, r, mat),
                    hinge(bthigh, [-0.52, 1.05], 240.0, 6.0),
                ),
                link(
                    "bshin",
                    Some(1),
                    bshin,
                    capsule_xz(add(bshin, [-0.14, -0.07]), -2.03, 0.15, r, mat),
                    hinge(bshin, [-0.785, 0.785], 180.0, 4.5),
                ),
                link(
                    "bfoot",
                    Some(2),
                    bfoot,
                    capsule_xz(add(bfoot, [0.03, -0.097]), -0.27, 0.094, r, mat),
                    hinge(bfoot, [-0.4, 0.785], 120.0, 3.0),
                ),
                link(
                    "fthigh",
                    Some(0),
                    fthigh,
                    capsule_xz(add(fthigh, [-0.07, -0.12]), 0.52, 0.133, r, mat),
                    hinge(fthigh, [-1.0, 0.7], 180.0, 4.5),
                ),
                link(
                    "fshin",
                    Some(4),
                    fshin,
                    capsule_xz(add(fshin, [0.065, -0.09]), -0.6, 0.106, r, mat),
                    hinge(fshin, [-1.2, 0.87], 120.0, 3.0),
                ),
                link(
                    "ffoot",
                    Some(5),
                    ffoot,
                    capsule_xz(add(ffoot, [0.045, -0.07]), -0.6, 0.07, r, mat),
                    hinge(ffoot, [-0.5, 0.5], 60.0, 1.5),
                ),
            ],
            actuators: [120.0, 90.0, 60.0, 120.0, 60.0, 30.0]
                .iter()
                .enumerate()
                .map(|(i, &gear)| Actuator { link: i + 1, gear })
                .collect(),
            total_mass: Some(14.0),
            gravity: 9.81,
            ground_friction: Some(0.4),
            timestep: 0.01,
            frame_skip: 5,
            root_z_ref: 0.7,
            root_sign: -1.0,
            fluid: None,
            root_armature: [0.0, 0.0],
        }
    }

    fn obs_dim() -> usize {
        17
    }

    fn initial_state(&mut self, init_qpos: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        let qpos = init_qpos
            .iter()
            .map(|q| q + uniform(rng, -RESET_NOISE, RESET_NOISE))
            .collect();
        let qvel = (0..init_qpos.len())
            .map(|_| RESET_NOISE * standard_normal(rng))
            .collect();
        (qpos, qvel)
    }

    fn observe(&self, sim: &PlanarSim) -> Vec<f64> {
        let mut obs = sim.qpos()[1..].to_vec();
        obs.extend(sim.qvel());
        obs
    }

    fn outcome(&self, before: &[f64], sim: &PlanarSim, action: &[f64]) -> TaskOutcome {
        let x = sim.qpos()[0];
        let dt = sim.model().timestep * sim.model().frame_skip as f64;
        let x_velocity = (x - before[0]) / dt;
        let ctrl_cost = CTRL_COST * sum_sq(action);
        TaskOutcome {
            reward: x_velocity - ctrl_cost,
            terminated: false,
            info: vec![
                ("x_position", x),
                ("x_velocity", x_velocity),
                ("reward_forward", x_velocity),
                ("reward_ctrl", -ctrl_cost),
            ],
        }
    }
}

/// `rapier/HalfCheetahBackward-v0`: the same cheetah rewarded for running backward, the mirror of
/// the forward reward: `-x_velocity - 0.1 |a|^2` (`reward_forward` is `-x_velocity`). With
/// `rapier/HalfCheetah-v0` it is a transfer pair that needs no MuJoCo (`--then-env`), as
/// dm_control's `cheetah-run -> cheetah-backward` is with it.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct HalfCheetahBackward;

impl PlanarTask for HalfCheetahBackward {
    const ID: &'static str = "rapier/HalfCheetahBackward-v0";
    const MAX_EPISODE_STEPS: usize = HalfCheetah::MAX_EPISODE_STEPS;

    fn model() -> PlanarModel {
        HalfCheetah::model()
    }

    fn obs_dim() -> usize {
        HalfCheetah::obs_dim()
    }

    fn initial_state(&mut self, init_qpos: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        HalfCheetah.initial_state(init_qpos, rng)
    }

    fn observe(&self, sim: &PlanarSim) -> Vec<f64> {
        HalfCheetah.observe(sim)
    }

    fn outcome(&self, before: &[f64], sim: &PlanarSim, action: &[f64]) -> TaskOutcome {
        let mut out = HalfCheetah.outcome(before, sim, action);
        let x_velocity = out.info[1].1;
        let ctrl_cost = CTRL_COST * sum_sq(action);
        out.reward = -x_velocity - ctrl_cost;
        out.info[2].1 = -x_velocity; // reward_forward
        out
    }
}
