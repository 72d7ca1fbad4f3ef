//! dm_control's walker domain (`suite/walker.py`, docs/dmc-spec.md §7): `stand`, `walk`, and the
//! DAC code base's `squat` and `backward` (§8), which change the reward alone.
//!
//! Reset: the joints are randomised (the torso pitch over `[-pi, pi]`, the six leg joints over
//! their ranges, the two root slides not at all); no settling, the walker starts in the air.
//! Observation `orientations` (the xx and xz entries of `xmat` of the seven bodies, interleaved),
//! `height` (the torso's z) and `velocity` (qvel), 24 values. Euler at 0.0025 s, 10 physics steps
//! per control step, 25 s. The reward is the stand term `(3 standing + upright) / 4`, with
//! `standing = tolerance(height, (H, inf), margin H/2)`, and for a moving task that term times
//! `(5 move + 1) / 6`, `move = tolerance(v, (1, inf), margin 0.5, linear, 0.5)` of the walker's
//! x velocity (of its negation for `backward`). `H` is 1.2, for `squat` 0.6.

use super::env::{DmcTask, tolerance};
use super::physics::{Data, JointRandomizer, Physics, PhysicsError, id_of};
use super::rewards::Sigmoid;
use super::rng::RandomState;
use mujoco_rs::prelude::*;

/// Which walker task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WalkerTask {
    Stand,
    Walk,
    /// DAC's `PlanarWalkerSquat`.
    Squat,
    /// DAC's `PlanarWalkerBackward`.
    Backward,
}

/// The walker domain's `PlanarWalker` task (and DAC's subclasses).
pub struct Walker {
    stand_height: f64,
    move_speed: f64,
    backward: bool,
    torso: usize,
    randomizer: JointRandomizer,
}

impl super::env::sealed::Sealed for Walker {}

impl DmcTask for Walker {
    type Variant = WalkerTask;
    const DOMAIN: &'static str = "walker";
    const TIME_LIMIT: f64 = 25.0;
    const CONTROL_TIMESTEP: Option<f64> = Some(0.025);
    const OBS_DIM: usize = 24;
    fn id(v: WalkerTask) -> &'static str {
        match v {
            WalkerTask::Stand => "dmc/walker-stand",
            WalkerTask::Walk => "dmc/walker-walk",
            WalkerTask::Squat => "dmc/walker-squat",
            WalkerTask::Backward => "dmc/walker-backward",
        }
    }
    fn new(m: &MjModel, v: WalkerTask) -> Result<Self, String> {
        let (stand_height, move_speed) = match v {
            WalkerTask::Stand => (1.2, 0.0),
            WalkerTask::Walk | WalkerTask::Backward => (1.2, 1.0),
            WalkerTask::Squat => (0.6, 0.0),
        };
        if m.nbody() != 8 {
            return Err(format!("the walker has 8 bodies, not {}", m.nbody()));
        }
        Ok(Walker {
            stand_height,
            move_speed,
            backward: v == WalkerTask::Backward,
            torso: id_of(m, MjtObjBase::mjOBJ_BODY, "torso")?,
            randomizer: JointRandomizer::new(m)?,
        })
    }
    fn initialize_episode(
        &self,
        p: &mut Physics,
        rng: &mut RandomState,
    ) -> Result<(), PhysicsError> {
        self.randomizer.apply(p.data_mut().qpos_mut(), rng);
        Ok(())
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        let mut o: Vec<f64> = d.xmat()[1..].iter().flat_map(|x| [x[0], x[2]]).collect();
        o.push(d.xpos()[self.torso][2]);
        o.extend_from_slice(d.qvel());
        o
    }
    fn reward(&self, d: &Data) -> f64 {
        let h = self.stand_height;
        let height = d.xpos()[self.torso][2];
        let standing = tolerance((h, f64::INFINITY), h / 2.0, Sigmoid::Gaussian, 0.1).eval(height);
        let upright = (1.0 + d.xmat()[self.torso][8]) / 2.0;
        let stand_reward = (3.0 * standing + upright) / 4.0;
        if self.move_speed == 0.0 {
            return stand_reward;
        }
        let v = d.sensordata()[0];
        let v = if self.backward { -v } else { v };
        let s = self.move_speed;
        let move_reward = tolerance((s, f64::INFINITY), s / 2.0, Sigmoid::Linear, 0.5).eval(v);
        stand_reward * (5.0 * move_reward + 1.0) / 6.0
    }
}
