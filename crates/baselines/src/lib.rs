//! The baselines of the Skill-Action paper, each as the DAC code base runs it
//! (docs/decisions.md §2): flat [`PpoAgent`] (§2.1), and on the shared option network (§2.0)
//! [`DacAgent`] (DAC+PPO, §2.2), [`AhpAgent`] (AHP+PPO, §2.3), [`PpocAgent`] (PPOC, §2.4) and
//! [`OcAgent`] (OC, §2.5). Each algorithm reads top to bottom in its own file.
//!
//! ```
//! use burn::tensor::Device;
//! use sa_baselines::{FlatPpoConfig, PpoAgent};
//! use sa_core::{BoxSpace, Space, rng::seeded};
//! use sa_ppo::{Agent, PpoConfig};
//!
//! let space = Space::Box(BoxSpace::symmetric(2, 1.0));
//! let mut agent = PpoAgent::new(5, space, FlatPpoConfig::default(), PpoConfig::default(),
//!                               &mut seeded(0, 0), &Device::flex());
//! let actions = agent.act(&[0.0; 5], &mut seeded(0, 1));
//! assert_eq!(actions.len(), 2);
//! ```

mod ahp;
mod dac;
mod oc;
pub mod options;
mod ppo;
mod ppoc;

pub use ahp::{AhpAgent, ahp_log_joint};
pub use dac::{DacAgent, DacTargets, dac_targets};
pub use oc::{OcAgent, copies_target, epsilon_greedy};
pub use options::{OptionNet, OptionsConfig};
pub use ppo::{ActorCritic, FlatPpoConfig, PpoAgent};
pub use ppoc::PpocAgent;
