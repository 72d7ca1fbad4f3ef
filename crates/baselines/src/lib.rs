//! The baselines of the Skill-Action paper, each as the DAC code base runs it
//! (reference.md §2). For now: flat [`PpoAgent`] (§2.1), the first baseline.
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

mod ppo;

pub use ppo::{ActorCritic, FlatPpoConfig, PpoAgent};
