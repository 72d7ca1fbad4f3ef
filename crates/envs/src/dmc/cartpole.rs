//! dm_control's cartpole domain (`suite/cartpole.py`, docs/dmc-spec.md §3): `balance` and
//! `balance_sparse`, the `Balance` task with one pole and `swing_up=False`.
//!
//! Reset: the cart at `uniform(-0.1, 0.1)`, the pole at `uniform(-0.034, 0.034)`, both velocities
//! `0.01 * randn`. Observation `position` (cart x, then the pole's `xmat` zz and xz: cos and sin
//! of its angle) and `velocity` (qvel), 5 values. RK4 at 0.01 s, one physics step per control
//! step, 10 s. The smooth reward multiplies upright, small control (of the raw, unclamped
//! `ctrl`), small angular velocity and centred terms; the sparse one is 1 while the cart is
//! within 0.25 of the centre and the pole's cosine at least 0.995.

use super::env::{DmcTask, tolerance};
use super::physics::{Data, Physics, PhysicsError};
use super::rewards::Sigmoid;
use super::rng::RandomState;
use mujoco_rs::prelude::*;

/// Which cartpole task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CartpoleTask {
    Balance,
    BalanceSparse,
}

/// The cartpole domain's `Balance` task.
pub struct Cartpole {
    sparse: bool,
    /// `pole_1`, the body whose `xmat` gives the pole angle.
    pole: usize,
}

impl super::env::sealed::Sealed for Cartpole {}

impl DmcTask for Cartpole {
    type Variant = CartpoleTask;
    const DOMAIN: &'static str = "cartpole";
    const TIME_LIMIT: f64 = 10.0;
    const OBS_DIM: usize = 5;
    fn id(v: CartpoleTask) -> &'static str {
        match v {
            CartpoleTask::Balance => "dmc/cartpole-balance",
            CartpoleTask::BalanceSparse => "dmc/cartpole-balance_sparse",
        }
    }
    fn new(m: &MjModel, v: CartpoleTask) -> Result<Self, String> {
        if (m.nq(), m.nv()) != (2, 2) {
            return Err(format!(
                "cartpole with one pole has nq = nv = 2, not {} and {}",
                m.nq(),
                m.nv()
            ));
        }
        Ok(Cartpole {
            sparse: v == CartpoleTask::BalanceSparse,
            pole: super::physics::id_of(m, MjtObjBase::mjOBJ_BODY, "pole_1")?,
        })
    }
    fn initialize_episode(
        &self,
        p: &mut Physics,
        rng: &mut RandomState,
    ) -> Result<(), PhysicsError> {
        let slider = rng.uniform(-0.1, 0.1);
        let hinge = rng.uniform(-0.034, 0.034);
        let g = [rng.standard_normal(), rng.standard_normal()];
        let d = p.data_mut();
        d.qpos_mut().copy_from_slice(&[slider, hinge]);
        d.qvel_mut().copy_from_slice(&[0.01 * g[0], 0.01 * g[1]]);
        Ok(())
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        let x = d.xmat()[self.pole];
        vec![d.qpos()[0], x[8], x[2], d.qvel()[0], d.qvel()[1]]
    }
    fn reward(&self, d: &Data) -> f64 {
        // The cart position is a numpy scalar; the control, the angular velocity and the pole's
        // cosine are one-element arrays (which matters for how numpy squares, see `Tolerance`).
        let cart = d.qpos()[0];
        let cos = d.xmat()[self.pole][8];
        if self.sparse {
            let cart_in = tolerance((-0.25, 0.25), 0.0, Sigmoid::Gaussian, 0.1).eval(cart);
            let angle_in = tolerance((0.995, 1.0), 0.0, Sigmoid::Gaussian, 0.1).eval(cos);
            return cart_in * angle_in;
        }
        let upright = (cos + 1.0) / 2.0;
        let centered = tolerance((0.0, 0.0), 2.0, Sigmoid::Gaussian, 0.1).eval(cart);
        let centered = (1.0 + centered) / 2.0;
        let control = tolerance((0.0, 0.0), 1.0, Sigmoid::Quadratic, 0.0).eval_array(d.ctrl()[0]);
        let small_control = (4.0 + control) / 5.0;
        let velocity = tolerance((0.0, 0.0), 5.0, Sigmoid::Gaussian, 0.1).eval_array(d.qvel()[1]);
        let small_velocity = (1.0 + velocity) / 2.0;
        upright * small_control * small_velocity * centered
    }
}
