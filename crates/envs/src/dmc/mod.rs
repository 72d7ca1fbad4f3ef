//! The DeepMind Control Suite (`dm_control` 1.0.50) on MuJoCo, step for step as dm_control runs it
//! (docs/dmc-spec.md).
//!
//! dm_control seeds a task with `task_kwargs={'random': seed}`, which becomes
//! `numpy.random.RandomState(seed)`; every initial state it draws comes from that generator.
//! [`rng::RandomState`] reproduces it bit for bit, so that a port starts from exactly the states
//! dm_control starts from. [`rewards::Tolerance`] is dm_control's `rewards.tolerance`, from which
//! every suite reward is built. Both are pure Rust and in every build.
//!
//! With the `mujoco` feature: [`DmcEnv`] (`env.rs`) is `control.Environment` for any
//! [`DmcTask`], on dm_control's legacy `Physics` (`physics.rs`), and each domain file is one suite
//! domain with its tasks: [`Cartpole`] (`balance`, `balance_sparse`), [`Reacher`] (`easy`,
//! `hard`), [`Cheetah`] (`run`, DAC's `backward`), [`Walker`] (`stand`, `walk`, DAC's `squat`
//! and `backward`) and [`Fish`] (`upright`, DAC's `downleft`). The MJCF files are read from the
//! installed dm_control package (`cargo xtask setup-mujoco`).

pub mod rewards;
pub mod rng;

#[cfg(feature = "mujoco")]
mod cartpole;
#[cfg(feature = "mujoco")]
mod cheetah;
#[cfg(feature = "mujoco")]
mod env;
#[cfg(feature = "mujoco")]
mod fish;
#[cfg(feature = "mujoco")]
pub mod physics;
#[cfg(feature = "mujoco")]
mod reacher;
#[cfg(feature = "mujoco")]
mod walker;

#[cfg(feature = "mujoco")]
pub use cartpole::{Cartpole, CartpoleTask};
#[cfg(feature = "mujoco")]
pub use cheetah::{Cheetah, CheetahTask};
#[cfg(feature = "mujoco")]
pub use env::{DmcEnv, DmcTask};
#[cfg(feature = "mujoco")]
pub use fish::{Fish, FishTask};
#[cfg(feature = "mujoco")]
pub use reacher::{Reacher, ReacherTask};
#[cfg(feature = "mujoco")]
pub use walker::{Walker, WalkerTask};

/// `f::<Domain>(variant, args...)` for the suite task `id` (one of [`crate::DMC_IDS`]); `return
/// None` from the calling function for any other id. The one table of ids and their domains.
#[cfg(feature = "mujoco")]
macro_rules! by_id {
    ($id:expr, $f:ident $(, $arg:expr)*) => {
        match $id {
            "dmc/cartpole-balance" => $f::<Cartpole>(CartpoleTask::Balance $(, $arg)*),
            "dmc/cartpole-balance_sparse" => $f::<Cartpole>(CartpoleTask::BalanceSparse $(, $arg)*),
            "dmc/reacher-easy" => $f::<Reacher>(ReacherTask::Easy $(, $arg)*),
            "dmc/reacher-hard" => $f::<Reacher>(ReacherTask::Hard $(, $arg)*),
            "dmc/cheetah-run" => $f::<Cheetah>(CheetahTask::Run $(, $arg)*),
            "dmc/cheetah-backward" => $f::<Cheetah>(CheetahTask::Backward $(, $arg)*),
            "dmc/walker-stand" => $f::<Walker>(WalkerTask::Stand $(, $arg)*),
            "dmc/walker-walk" => $f::<Walker>(WalkerTask::Walk $(, $arg)*),
            "dmc/walker-squat" => $f::<Walker>(WalkerTask::Squat $(, $arg)*),
            "dmc/walker-backward" => $f::<Walker>(WalkerTask::Backward $(, $arg)*),
            "dmc/fish-upright" => $f::<Fish>(FishTask::Upright $(, $arg)*),
            "dmc/fish-downleft" => $f::<Fish>(FishTask::Downleft $(, $arg)*),
            _ => return None,
        }
    };
}

/// The physics-only rate of the suite task `id` ([`DmcEnv::physics_rate`]); `None` for an id
/// that is not one of [`crate::DMC_IDS`].
#[cfg(feature = "mujoco")]
pub fn physics_rate(
    id: &str,
    steps: u64,
    seed: u64,
) -> Option<Result<f64, crate::mujoco::MujocoError>> {
    fn rate<T: DmcTask>(
        v: T::Variant,
        steps: u64,
        seed: u64,
    ) -> Result<f64, crate::mujoco::MujocoError> {
        let mut env = DmcEnv::<T>::new(v)?;
        env.physics_rate(steps, seed)
            .map_err(|e| crate::mujoco::MujocoError::Load {
                path: format!("dm_control/suite/{}.xml", T::DOMAIN).into(),
                reason: e.to_string(),
            })
    }
    Some(by_id!(id, rate, steps, seed))
}

/// Build the suite task `id` (one of [`crate::DMC_IDS`], `dmc/<domain>-<task>`), without its
/// time limit; `None` for an id that is not one.
#[cfg(feature = "mujoco")]
pub fn make_task(id: &str) -> Option<Result<Box<dyn sa_core::Env>, crate::mujoco::MujocoError>> {
    fn boxed<T: DmcTask>(
        v: T::Variant,
    ) -> Result<Box<dyn sa_core::Env>, crate::mujoco::MujocoError> {
        DmcEnv::<T>::new(v).map(|e| Box::new(e) as Box<dyn sa_core::Env>)
    }
    Some(by_id!(id, boxed))
}
