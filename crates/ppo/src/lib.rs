//! The PPO learner's pieces, shared by Skill-Action and the baselines: the update engine
//! [`Learner`] (minibatch epochs, [`Adam`] with a global gradient-norm clip, the non-finite
//! stop, metric means), the training iteration [`Trainer`], the shared [`Rollout`] buffer, [`gae`] with both value targets and
//! [`advantages_and_returns`], the [`clipped_surrogate`], seeded [`minibatches`], and parameter
//! [`snapshot`]s for checkpoints.
//!
//! ```
//! use sa_ppo::{GaeInput, gae};
//!
//! // One env, three steps, the episode truncated after the second.
//! let out = gae(&GaeInput {
//!     num_envs: 1,
//!     rewards: &[1.0, 1.0, 1.0],
//!     values: &[0.5, 0.5, 0.5],
//!     next_values: &[0.5, 2.0, 0.5], // 2.0: the value of the truncated episode's final obs
//!     terminated: &[false, false, false],
//!     done: &[false, true, false],
//!     gamma: 0.9,
//!     lambda: 1.0,
//! });
//! assert!((out.discounted_returns[1] - (1.0 + 0.9 * 2.0)).abs() < 1e-6);
//! assert!((out.discounted_returns[0] - (1.0 + 0.9 * 2.8)).abs() < 1e-6);
//! ```

mod adam;
mod agent;
mod config;
mod gae;
mod learner;
mod loss;
mod minibatch;
mod params;
mod rollout;
mod trainer;
pub mod util;

pub use adam::{Adam, AdamConfig, AdamState};
pub use agent::{Agent, AgentState, Metrics, Outcome, UpdateError, env_actions};
pub use config::{ActionScaling, ConfigError, PpoConfig, ValueTarget};
pub use gae::{GaeInput, GaeOutput, advantages_and_returns, gae, next_values, normalize};
pub use learner::{Derived, Epochs, Learner, Loss, Minibatch, PPO_NAMES, Phase, mean_grad_norm};
pub use loss::{Surrogate, clipped_surrogate, plus_scaled, value_loss};
pub use minibatch::minibatches;
pub use params::{NamedTensor, SnapshotError, check_snapshot, load_snapshot, param_ids, snapshot};
pub use rollout::Rollout;
pub use sa_core::fused::Sign;
pub use trainer::{TrainError, Trainer};
