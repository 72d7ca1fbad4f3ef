//! dm_control's reacher domain (`suite/reacher.py`, docs/dmc-spec.md §4): `easy` (target radius
//! 0.05) and `hard` (0.015).
//!
//! Reset: the target's size is written into the model, the joints are randomised (the shoulder
//! over `[-pi, pi]`, the wrist over its range), then the target is placed at
//! `(r sin a, r cos a)` with `a = uniform(0, 2 pi)` and `r = uniform(0.05, 0.2)`, by moving its
//! geom in the model (which `mj_resetData` does not restore, so a saved state carries it).
//! Observation `position` (qpos), `to_target` (target minus finger, x and y), `velocity` (qvel),
//! 6 values. Euler at 0.02 s, one physics step per control step, 20 s. The reward is 1 while the
//! finger is within the two radii of the target, else 0.

use super::env::DmcTask;
use super::physics::{Data, JointRandomizer, Physics, PhysicsError, id_of};
use super::rng::RandomState;
use mujoco_rs::prelude::*;
use std::f64::consts::PI;

/// Which reacher task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReacherTask {
    Easy,
    Hard,
}

/// The reacher domain's `Reacher` task.
pub struct Reacher {
    target_size: f64,
    target: usize,
    finger: usize,
    randomizer: JointRandomizer,
}

impl Reacher {
    fn to_target(&self, d: &Data) -> [f64; 2] {
        let (t, f) = (d.geom_xpos()[self.target], d.geom_xpos()[self.finger]);
        [t[0] - f[0], t[1] - f[1]]
    }
}

impl super::env::sealed::Sealed for Reacher {}

impl DmcTask for Reacher {
    type Variant = ReacherTask;
    const DOMAIN: &'static str = "reacher";
    const TIME_LIMIT: f64 = 20.0;
    const OBS_DIM: usize = 6;
    fn id(v: ReacherTask) -> &'static str {
        match v {
            ReacherTask::Easy => "dmc/reacher-easy",
            ReacherTask::Hard => "dmc/reacher-hard",
        }
    }
    fn new(m: &MjModel, v: ReacherTask) -> Result<Self, String> {
        Ok(Reacher {
            target_size: match v {
                ReacherTask::Easy => 0.05,
                ReacherTask::Hard => 0.015,
            },
            target: id_of(m, MjtObjBase::mjOBJ_GEOM, "target")?,
            finger: id_of(m, MjtObjBase::mjOBJ_GEOM, "finger")?,
            randomizer: JointRandomizer::new(m)?,
        })
    }
    fn initialize_episode(
        &self,
        p: &mut Physics,
        rng: &mut RandomState,
    ) -> Result<(), PhysicsError> {
        p.model_mut().geom_size_mut()[self.target][0] = self.target_size;
        self.randomizer.apply(p.data_mut().qpos_mut(), rng);
        let angle = rng.uniform(0.0, 2.0 * PI);
        let radius = rng.uniform(0.05, 0.20);
        let pos = &mut p.model_mut().geom_pos_mut()[self.target];
        pos[0] = radius * angle.sin();
        pos[1] = radius * angle.cos();
        Ok(())
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        let (q, v, t) = (d.qpos(), d.qvel(), self.to_target(d));
        vec![q[0], q[1], t[0], t[1], v[0], v[1]]
    }
    fn reward(&self, d: &Data) -> f64 {
        let m = d.model();
        let radii = m.geom_size()[self.target][0] + m.geom_size()[self.finger][0];
        let t = self.to_target(d);
        let dist = (t[0] * t[0] + t[1] * t[1]).sqrt();
        // tolerance(dist, (0, radii)) with margin 0: the indicator of the closed interval.
        if (0.0..=radii).contains(&dist) {
            1.0
        } else {
            0.0
        }
    }
    fn model_record(&self, m: &MjModel) -> Vec<f64> {
        let (size, pos) = (m.geom_size()[self.target], m.geom_pos()[self.target]);
        vec![size[0], pos[0], pos[1]]
    }
    fn restore_model(&self, m: &mut MjModel, record: &[f64]) -> Result<(), String> {
        let &[size, x, y] = record else {
            return Err(format!(
                "reacher saves 3 model values (target size, x, y), got {}",
                record.len()
            ));
        };
        m.geom_size_mut()[self.target][0] = size;
        let pos = &mut m.geom_pos_mut()[self.target];
        pos[0] = x;
        pos[1] = y;
        Ok(())
    }
}
