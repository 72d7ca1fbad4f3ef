//! The PPO learner's pieces, shared by Skill-Action and the baselines: [`gae`] with both value
//! targets, advantage [`normalize`], the [`clipped_surrogate`], seeded [`minibatches`], [`Adam`]
//! with a global gradient-norm clip, and parameter [`snapshot`]s for checkpoints.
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
mod loss;
mod minibatch;
mod params;
pub mod util;

pub use adam::{Adam, AdamConfig, AdamState};
pub use agent::{Agent, AgentState, Metrics, Outcome, UpdateError, env_actions};
pub use config::{ActionScaling, ConfigError, PpoConfig, ValueTarget};
pub use gae::{GaeInput, GaeOutput, gae, normalize};
pub use loss::{Surrogate, clipped_surrogate};
pub use minibatch::minibatches;
pub use params::{NamedTensor, SnapshotError, check_snapshot, load_snapshot, snapshot};
