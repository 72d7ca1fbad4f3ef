//! dm_control's fish domain (`suite/fish.py`, docs/dmc-spec.md §6): `upright`, and the DAC code
//! base's `downleft` (§8), rewarded for the torso's z axis pointing down instead of up.
//!
//! Reset: the root's orientation is `randn(4)` normalised (the position stays at qpos0), the
//! seven fin and tail joints draw `uniform(-0.2, 0.2)` in the order `tail1, tail_twist, tail2,
//! finright_roll, finright_pitch, finleft_roll, finleft_pitch`, and the target is hidden (its alpha
//! set to 0, which changes no physics). Observation `joint_angles` (those seven), `upright` (the
//! torso's `xmat` zz) and `velocity` (qvel), 21 values. Euler at 0.004 s, 10 physics steps per
//! control step, 40 s. The reward is `tolerance(u, (1, 1), margin 1)` of `u = ` zz, of `-u` for
//! `downleft`.

use super::env::{DmcTask, tolerance};
use super::physics::{Data, Physics, PhysicsError, id_of, qpos_of};
use super::rewards::Sigmoid;
use super::rng::RandomState;
use mujoco_rs::prelude::*;

/// Which fish task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FishTask {
    Upright,
    /// DAC's `Downleft`.
    Downleft,
}

/// The fish's actuated joints, in the order the task reads and draws them (`_JOINTS`).
const JOINTS: [&str; 7] = [
    "tail1",
    "tail_twist",
    "tail2",
    "finright_roll",
    "finright_pitch",
    "finleft_roll",
    "finleft_pitch",
];

/// The fish domain's `Upright` task (and DAC's subclass).
pub struct Fish {
    downleft: bool,
    torso: usize,
    target: usize,
    /// qpos address of the free root joint (position, then the quaternion at +3).
    root: usize,
    joints: [usize; 7],
}

impl super::env::sealed::Sealed for Fish {}

impl DmcTask for Fish {
    type Variant = FishTask;
    const DOMAIN: &'static str = "fish";
    const TIME_LIMIT: f64 = 40.0;
    const CONTROL_TIMESTEP: Option<f64> = Some(0.04);
    const OBS_DIM: usize = 21;
    fn id(v: FishTask) -> &'static str {
        match v {
            FishTask::Upright => "dmc/fish-upright",
            FishTask::Downleft => "dmc/fish-downleft",
        }
    }
    fn new(m: &MjModel, v: FishTask) -> Result<Self, String> {
        let mut joints = [0; 7];
        for (a, name) in joints.iter_mut().zip(JOINTS) {
            *a = qpos_of(m, name)?;
        }
        Ok(Fish {
            downleft: v == FishTask::Downleft,
            torso: id_of(m, MjtObjBase::mjOBJ_BODY, "torso")?,
            target: id_of(m, MjtObjBase::mjOBJ_GEOM, "target")?,
            root: qpos_of(m, "root")?,
            joints,
        })
    }
    fn initialize_episode(
        &self,
        p: &mut Physics,
        rng: &mut RandomState,
    ) -> Result<(), PhysicsError> {
        let q = [
            rng.standard_normal(),
            rng.standard_normal(),
            rng.standard_normal(),
            rng.standard_normal(),
        ];
        // np.linalg.norm of a 4-vector: the sequential sum of squares (§1.11).
        let n = (((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]).sqrt();
        let qpos = p.data_mut().qpos_mut();
        for (k, x) in q.iter().enumerate() {
            qpos[self.root + 3 + k] = x / n;
        }
        for &a in &self.joints {
            qpos[a] = rng.uniform(-0.2, 0.2);
        }
        p.model_mut().geom_rgba_mut()[self.target][3] = 0.0;
        Ok(())
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        let q = d.qpos();
        let mut o: Vec<f64> = self.joints.iter().map(|&a| q[a]).collect();
        o.push(d.xmat()[self.torso][8]);
        o.extend_from_slice(d.qvel());
        o
    }
    fn reward(&self, d: &Data) -> f64 {
        let u = d.xmat()[self.torso][8];
        let x = if self.downleft { -u } else { u };
        tolerance((1.0, 1.0), 1.0, Sigmoid::Gaussian, 0.1).eval(x)
    }
}
