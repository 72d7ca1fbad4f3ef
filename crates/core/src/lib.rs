//! Core pieces shared by every crate of the skill-action workspace: the [`Env`] trait with
//! Gymnasium semantics, [`TimeLimit`], the vector env [`VecEnv`] with auto-reset and episode
//! statistics, the running observation normaliser [`ObsNormalizer`] and the vector env that
//! applies it [`VecNormalize`], the seeded generator
//! [`rng::Rng`] and the policy [`distributions`].
//!
//! This crate does not depend on burn unless its `tensor` feature is on (the tensor forms of
//! the distributions).
//!
//! ```
//! use sa_core::{BoxSpace, Env, EnvError, Space, Step, TimeLimit};
//!
//! /// A one-dimensional random walk the agent pushes around.
//! struct Walk { x: f64, obs_space: BoxSpace, act_space: Space }
//!
//! impl Env for Walk {
//!     fn id(&self) -> &str { "Walk-v0" }
//!     fn observation_space(&self) -> &BoxSpace { &self.obs_space }
//!     fn action_space(&self) -> &Space { &self.act_space }
//!     fn reset(&mut self, _seed: Option<u64>) -> Vec<f64> { self.x = 0.0; vec![self.x] }
//!     fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
//!         let a = sa_core::check_action(self.id(), &self.act_space, action)?;
//!         self.x += a[0];
//!         Ok(Step { obs: vec![self.x], reward: -self.x.abs(), terminated: false,
//!                   truncated: false, info: vec![] })
//!     }
//! }
//!
//! let walk = Walk { x: 0.0, obs_space: BoxSpace::symmetric(1, f64::INFINITY),
//!                   act_space: Space::Box(BoxSpace::symmetric(1, 1.0)) };
//! let mut env = TimeLimit::new(walk, 3);
//! env.reset(Some(0));
//! let s = env.step(&[5.0]).unwrap();          // clipped to 1.0
//! assert_eq!(s.obs, vec![1.0]);
//! env.step(&[0.0]).unwrap();
//! assert!(env.step(&[0.0]).unwrap().truncated); // the third step hits the limit
//! assert!(env.step(&[f64::NAN]).is_err());      // NaN is an error, not a crash
//! ```

pub mod distributions;
mod env;
pub mod expf;
mod normalizer;
pub mod rng;
mod space;
mod time_limit;
mod vec_env;
mod vec_normalize;

pub use env::{Env, EnvError, Step, check_action, check_physical_state};
pub use normalizer::ObsNormalizer;
pub use space::{BoxSpace, Space};
pub use time_limit::TimeLimit;
pub use vec_env::{EpisodeInfo, EpisodeTracker, VecEnv, VecStep};
pub use vec_normalize::{NormalizedStep, VecNormalize};
#[cfg(feature = "tensor")]
pub mod fused;
#[cfg(feature = "tensor")]
pub mod nn;
#[cfg(feature = "tensor")]
pub mod plain;
