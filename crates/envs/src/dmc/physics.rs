//! dm_control's `mujoco.Physics` (`dm_control/mujoco/engine.py`) as the suite drives it, on
//! libmujoco through `mujoco-rs` (docs/dmc-spec.md §1.3, §1.5, §1.6).
//!
//! - [`Physics::step`] is the legacy `Physics.step(nstep)`: with the Euler integrator it finishes
//!   the step the last `mj_step1` (or forward) began with `mj_step2`, takes `nstep - 1` plain
//!   `mj_step`s and ends with `mj_step1`; with RK4 it takes `nstep` `mj_step`s and then `mj_step1`.
//!   Either way the position- and velocity-dependent fields (`xpos`, `xmat`, `geom_xpos`,
//!   `sensordata`) agree with `qpos`/`qvel` when a task reads them.
//! - [`Physics::reset`] and [`Physics::after_reset`] are `Physics.reset` and `after_reset`:
//!   `mj_resetData`, and `mj_forward` with the actuation stage disabled.
//! - Every call dm_control wraps in `check_invalid_state` compares MuJoCo's warning counters before
//!   and after; a counter that went up is a [`PhysicsError`] naming the warnings, as dm_control's.
//!
//! The model is the suite's MJCF file from the installed dm_control package
//! (`<mujoco_dir>/python/dm_control/suite/<domain>.xml`, which includes `./common/*.xml`).

use super::rng::RandomState;
use crate::mujoco::{MujocoError, mujoco_dir};
use mujoco_rs::prelude::*;
use std::path::PathBuf;

/// The simulation state the tasks read (the model is owned, so that reacher can move its target).
pub type Data = MjData<Box<MjModel>>;

/// dm_control's `PhysicsError`: a MuJoCo warning was raised during a checked call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("Physics state is invalid. Warning(s) raised: {0}")]
pub struct PhysicsError(pub String);

/// MuJoCo's warning names, in `mjtWarning` order.
const WARNING_NAMES: [&str; MjtWarning::mjNWARNING as usize] = [
    "mjWARN_INERTIA",
    "mjWARN_CONTACTFULL",
    "mjWARN_CNSTRFULL",
    "mjWARN_BADQPOS",
    "mjWARN_BADQVEL",
    "mjWARN_BADQACC",
    "mjWARN_BADCTRL",
];

/// The suite's MJCF file of `domain` from the installed dm_control package.
pub fn suite_xml(domain: &str) -> Result<PathBuf, MujocoError> {
    let p = mujoco_dir()
        .join("python/dm_control/suite")
        .join(format!("{domain}.xml"));
    if p.is_file() {
        Ok(p)
    } else {
        Err(MujocoError::MissingAsset(p))
    }
}

/// One domain's model and data.
pub struct Physics {
    data: Data,
}

impl Physics {
    /// `Physics.from_xml_string(*get_model_and_assets())` of the suite `domain` (loading the file
    /// from disk gives the same model, §1.1). The throw-away forward dm_control runs at
    /// construction is not needed: every reset starts with `mj_resetData`.
    pub fn load(domain: &str) -> Result<Self, MujocoError> {
        let path = suite_xml(domain)?;
        let model = crate::mujoco::load_model(path)?;
        Ok(Physics {
            data: MjData::new(Box::new(model)),
        })
    }

    pub fn data(&self) -> &Data {
        &self.data
    }

    pub fn data_mut(&mut self) -> &mut Data {
        &mut self.data
    }

    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The model, to change values of its arrays (reacher's `geom_size` and `geom_pos`, fish's
    /// `geom_rgba`), as dm_control's `physics.named.model.<array>[...] = ...` does. Crate-only:
    /// safe code could replace the whole model through it.
    pub(crate) fn model_mut(&mut self) -> &mut MjModel {
        // SAFETY: callers only write element values of the model's fixed-size arrays; no size,
        // count, address or plugin changes, so the data stays compatible with its model.
        unsafe { self.data.model_mut() }
    }

    /// Whether the model integrates with RK4 (cartpole) rather than Euler (the other domains).
    pub fn is_rk4(&self) -> bool {
        self.model().opt().integrator == MjtIntegrator::mjINT_RK4 as i32
    }

    fn warning_counts(&self) -> [i32; MjtWarning::mjNWARNING as usize] {
        let mut n = [0; MjtWarning::mjNWARNING as usize];
        for (c, w) in n.iter_mut().zip(self.data.warning()) {
            *c = w.number;
        }
        n
    }

    /// dm_control's `check_invalid_state` around `f`.
    fn checked(&mut self, f: impl FnOnce(&mut Data)) -> Result<(), PhysicsError> {
        let before = self.warning_counts();
        f(&mut self.data);
        let after = self.warning_counts();
        let raised: Vec<&str> = WARNING_NAMES
            .iter()
            .zip(before.iter().zip(&after))
            .filter(|(_, (b, a))| a > b)
            .map(|(name, _)| *name)
            .collect();
        if raised.is_empty() {
            Ok(())
        } else {
            Err(PhysicsError(raised.join(", ")))
        }
    }

    /// `with model.disable('actuation'): physics.forward()`: `mj_forward` with
    /// `mjDSBL_ACTUATION` set, the old flags restored afterwards.
    fn forward_without_actuation(&mut self) -> Result<(), PhysicsError> {
        let flags = self.data.model_opt().disableflags;
        self.data.model_opt_mut().disableflags = flags | MjtDisableBit::mjDSBL_ACTUATION as i32;
        let r = self.checked(|d| d.forward());
        self.data.model_opt_mut().disableflags = flags;
        r
    }

    /// `Physics.reset()` inside `reset_context`: `mj_resetData` (qpos0, zero qvel, ctrl, act and
    /// time, warnings cleared), then the forward without actuation, whose error dm_control
    /// ignores.
    pub fn reset(&mut self) {
        self.data.reset();
        let _ignored_as_dm_control_does = self.forward_without_actuation();
    }

    /// `Physics.after_reset()`: the forward without actuation, checked.
    pub fn after_reset(&mut self) -> Result<(), PhysicsError> {
        self.forward_without_actuation()
    }

    /// The legacy `Physics.step(nstep)` (see the module doc), checked.
    pub fn step(&mut self, nstep: usize) -> Result<(), PhysicsError> {
        let rk4 = self.is_rk4();
        self.checked(|d| {
            if rk4 {
                for _ in 0..nstep {
                    d.step();
                }
            } else {
                d.step2();
                for _ in 1..nstep {
                    d.step();
                }
            }
            d.step1();
        })
    }

    /// Recompute the position- and velocity-dependent fields that the next legacy Euler step
    /// reuses (`mj_step1`), after a state was written into the data (a loaded save).
    pub fn refresh(&mut self) {
        self.data.step1();
    }
}

/// dm_control's `randomizers.randomize_limited_and_rotational_joints` (§4.5) for one model, its
/// joints read once: joint by joint in id order, a limited hinge or slide draws `uniform(lo, hi)`
/// over its compiled range, an unlimited hinge `uniform(-pi, pi)`, an unlimited slide nothing.
/// Ball and free joints (which no ported domain randomises this way) are refused when it is
/// built rather than guessed.
#[derive(Debug, Clone)]
pub struct JointRandomizer {
    /// `(qpos address, range)` of every joint that draws, in joint id order.
    draws: Vec<(usize, [f64; 2])>,
}

impl JointRandomizer {
    pub fn new(m: &MjModel) -> Result<Self, String> {
        let pi = std::f64::consts::PI;
        let mut draws = Vec::new();
        for j in 0..m.jnt_type().len() {
            let adr = m.jnt_qposadr()[j] as usize;
            match (m.jnt_type()[j], m.jnt_limited()[j]) {
                (MjtJoint::mjJNT_HINGE | MjtJoint::mjJNT_SLIDE, true) => {
                    draws.push((adr, m.jnt_range()[j]))
                }
                (MjtJoint::mjJNT_HINGE, false) => draws.push((adr, [-pi, pi])),
                (MjtJoint::mjJNT_SLIDE, false) => {}
                (kind, _) => {
                    return Err(format!(
                        "the joint randomizer has no port for {kind:?} joints"
                    ));
                }
            }
        }
        Ok(JointRandomizer { draws })
    }

    /// Draw every randomised joint's position into `qpos`, in joint order.
    pub fn apply(&self, qpos: &mut [f64], rng: &mut RandomState) {
        for &(adr, [lo, hi]) in &self.draws {
            qpos[adr] = rng.uniform(lo, hi);
        }
    }
}

/// The id of the named object, or an error naming it (a model that is not the suite's).
pub fn id_of(m: &MjModel, kind: MjtObjBase, name: &str) -> Result<usize, String> {
    m.name_to_id(kind, name)
        .ok_or_else(|| format!("the model has no {kind:?} named `{name}`"))
}

/// The `qpos` address of the named joint.
pub fn qpos_of(m: &MjModel, joint: &str) -> Result<usize, String> {
    let j = id_of(m, MjtObjBase::mjOBJ_JOINT, joint)?;
    Ok(m.jnt_qposadr()[j] as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_suite_file_names_the_setup_command() {
        let err = Physics::load("no_such_domain").err().map(|e| e.to_string());
        let err = err.unwrap_or_default();
        assert!(err.contains("no_such_domain.xml"), "{err}");
        assert!(err.contains("cargo xtask setup-mujoco"), "{err}");
    }
}
