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

/// Build the suite task `id` (one of [`crate::DMC_IDS`], `dmc/<domain>-<task>`), without its
/// time limit; `None` for an id that is not one.
#[cfg(feature = "mujoco")]
pub fn make_task(id: &str) -> Option<Result<Box<dyn sa_core::Env>, crate::mujoco::MujocoError>> {
    fn boxed<T: DmcTask>(
        v: T::Variant,
    ) -> Result<Box<dyn sa_core::Env>, crate::mujoco::MujocoError> {
        DmcEnv::<T>::new(v).map(|e| Box::new(e) as Box<dyn sa_core::Env>)
    }
    Some(match id {
        "dmc/cartpole-balance" => boxed::<Cartpole>(CartpoleTask::Balance),
        "dmc/cartpole-balance_sparse" => boxed::<Cartpole>(CartpoleTask::BalanceSparse),
        "dmc/reacher-easy" => boxed::<Reacher>(ReacherTask::Easy),
        "dmc/reacher-hard" => boxed::<Reacher>(ReacherTask::Hard),
        "dmc/cheetah-run" => boxed::<Cheetah>(CheetahTask::Run),
        "dmc/cheetah-backward" => boxed::<Cheetah>(CheetahTask::Backward),
        "dmc/walker-stand" => boxed::<Walker>(WalkerTask::Stand),
        "dmc/walker-walk" => boxed::<Walker>(WalkerTask::Walk),
        "dmc/walker-squat" => boxed::<Walker>(WalkerTask::Squat),
        "dmc/walker-backward" => boxed::<Walker>(WalkerTask::Backward),
        "dmc/fish-upright" => boxed::<Fish>(FishTask::Upright),
        "dmc/fish-downleft" => boxed::<Fish>(FishTask::Downleft),
        _ => return None,
    })
}
