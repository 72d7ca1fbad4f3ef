//! The Skill-Action (SA) agent (Algorithm 1 of the paper, A.7), trained by PPO.
//!
//! This crate is all a user needs to depend on to get SA: it re-exports the skill policy
//! ([`skill_policy`]), the action decoder ([`action_decoder`]), the critic ([`critic`]) and the
//! PPO machinery ([`ppo`]), and composes them into [`SaAgent`]:
//!
//! * rollouts sample `o_t ~ P(o_t | s_t, o_hat_{t-1})` (Eq. 10-12), then
//!   `a_t ~ P(a_t | s_t, o_hat_t)` (Eq. 13-14) on the `valid()` copy of the networks;
//! * two advantages by GAE: `A^O` from the skill value upon arrival `V[s_t, o_hat_{t-1}]`
//!   (Eq. 5) and `A^A` from `Q_O[s_t, o_hat_t]` (Eq. 15) (Algorithm 1, lines 19-20;
//!   [`targets::sa_targets`]);
//! * one loss per minibatch: PPO-clip on the skill policy with `A^O`, PPO-clip on the action
//!   policy with `A^A` at the stored skill, `1/2 (Q_O - R)^2`, skill entropy 0.01
//!   ([`loss::sa_loss`]).
//!
//! ```
//! use burn::tensor::Device;
//! use sa_core::{VecEnv, VecNormalize, rng::seeded};
//! use sa_ppo::{PpoConfig, Trainer};
//! use skill_action::{SaAgent, SaConfig};
//!
//! let envs = VecNormalize::new(VecEnv::new(vec![sa_envs::make("Pendulum-v1").unwrap()]));
//! let ppo = PpoConfig { rollout_length: 64, minibatch_size: 32, epochs: 1, ..Default::default() };
//! let space = envs.action_space().clone();
//! let agent = SaAgent::new(3, space, SaConfig::default(), ppo, &mut seeded(1, 3), &Device::flex());
//! // One iteration of the loop `sa train` runs: a rollout of 64 steps, then the update.
//! let mut trainer = Trainer::new(agent, envs, 1);
//! let metrics = trainer.iteration(|_step, _episodes| {}).unwrap();
//! assert!(metrics.iter().any(|(k, _)| k == "losses/value_loss"));
//! ```

mod agent;
mod config;
pub mod loss;
mod net;
pub mod targets;

pub use agent::SaAgent;
pub use config::{SaConfig, SaUpdate, SaVariant};
pub use net::SaNet;
pub use sa_critic::CriticHead;
pub use sa_skill_policy::{AttentionBlock, EpisodeStart, SkillQuery, TransferFreeze};

pub use sa_action_decoder as action_decoder;
pub use sa_critic as critic;
pub use sa_ppo as ppo;
pub use sa_skill_policy as skill_policy;
