//! The embedded locomotion suite: Gymnasium's MuJoCo tasks rebuilt on rapier2d.
//!
//! Each task is [`PlanarEnv`] over a [`PlanarTask`]: the morphology, joint ranges, gears,
//! control step, observation layout, reward terms, termination rules and reset noise of the
//! Gymnasium v5 env of the same name (see `docs/envs.md` for what matches and what cannot).

pub mod env;
pub mod half_cheetah;
pub mod hopper;
pub mod model;
pub mod reacher;
pub mod sim;
pub mod swimmer;
pub mod walker2d;

pub use env::{PlanarEnv, PlanarTask};
pub use half_cheetah::{HalfCheetah, HalfCheetahBackward};
pub use hopper::Hopper;
pub use reacher::Reacher;
pub use sim::PlanarSim;
pub use swimmer::Swimmer;
pub use walker2d::Walker2d;
