//! dm_control's cheetah domain (`suite/cheetah.py`, docs/dmc-spec.md §5): `run`, and the DAC code
//! base's `backward`, the same task rewarded for running the other way (§8).
//!
//! Reset: the six limited joints draw `uniform(lo, hi)` over their ranges (one vectorised draw,
//! in joint order), then the cheetah settles for 200 physics steps with zero control (a legacy
//! `Physics.step(200)`, whose first `mj_step2` still uses the kinematics of `qpos0` computed
//! before the draw, as dm_control's does), and the time is set back to 0. Observation `position`
//! (qpos without `rootx`) and `velocity` (qvel), 17 values. Euler at 0.01 s, one physics step
//! per control step, 10 s. The reward is `tolerance(speed, (10, inf), margin 10, linear, 0)` of
//! the torso subtree's x velocity, of its negation for `backward`.

use super::env::{DmcTask, tolerance};
use super::physics::{Data, Physics, PhysicsError};
use super::rewards::Sigmoid;
use super::rng::RandomState;
use mujoco_rs::prelude::*;

/// Which cheetah task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheetahTask {
    Run,
    /// DAC's `CheetahBackward`.
    Backward,
}

/// The cheetah domain's `Cheetah` task (and DAC's subclass).
pub struct Cheetah {
    backward: bool,
    /// `(qpos index, range)` of the limited joints, in joint order.
    limited: Vec<(usize, [f64; 2])>,
}

/// The speed above which the reward is 1 (`_RUN_SPEED`).
const RUN_SPEED: f64 = 10.0;

impl super::env::sealed::Sealed for Cheetah {}

impl DmcTask for Cheetah {
    type Variant = CheetahTask;
    const DOMAIN: &'static str = "cheetah";
    const TIME_LIMIT: f64 = 10.0;
    const OBS_DIM: usize = 17;
    fn id(v: CheetahTask) -> &'static str {
        match v {
            CheetahTask::Run => "dmc/cheetah-run",
            CheetahTask::Backward => "dmc/cheetah-backward",
        }
    }
    fn new(m: &MjModel, v: CheetahTask) -> Result<Self, String> {
        // dm_control asserts nq == njnt: every joint has one qpos, joint j is qpos[j].
        if m.nq() as usize != m.jnt_type().len() {
            return Err("the cheetah's joints are not one qpos each".into());
        }
        let limited = (0..m.jnt_type().len())
            .filter(|&j| m.jnt_limited()[j])
            .map(|j| (j, m.jnt_range()[j]))
            .collect();
        Ok(Cheetah {
            backward: v == CheetahTask::Backward,
            limited,
        })
    }
    fn initialize_episode(
        &self,
        p: &mut Physics,
        rng: &mut RandomState,
    ) -> Result<(), PhysicsError> {
        for &(j, [lo, hi]) in &self.limited {
            p.data_mut().qpos_mut()[j] = rng.uniform(lo, hi);
        }
        // Stabilise before the episode: the forward of the reset ran at qpos0, before the draw.
        p.step(200)?;
        p.data_mut().set_time(0.0);
        Ok(())
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        let mut o = d.qpos()[1..].to_vec();
        o.extend_from_slice(d.qvel());
        o
    }
    fn reward(&self, d: &Data) -> f64 {
        let speed = d.sensordata()[0];
        let x = if self.backward { -speed } else { speed };
        tolerance((RUN_SPEED, f64::INFINITY), RUN_SPEED, Sigmoid::Linear, 0.0).eval(x)
    }
}
