//! The three SA networks as one module (one optimiser, one checkpoint).

use crate::config::SaConfig;
use burn::module::Module;
use burn::tensor::Device;
use sa_action_decoder::{ActionDecoder, ActionDecoderConfig, ActionHead};
use sa_core::Space;
use sa_core::rng::Rng;
use sa_critic::{SkillCritic, SkillCriticConfig};
use sa_skill_policy::{SkillPolicy, SkillPolicyConfig};

/// Skill policy (with `W_S`), action decoder and skill critic.
#[derive(Module, Debug)]
pub struct SaNet {
    pub skill_policy: SkillPolicy,
    pub decoder: ActionDecoder,
    pub critic: SkillCritic,
}

impl SaNet {
    pub fn new(
        obs_dim: usize,
        action_space: &Space,
        cfg: &SaConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let head = match action_space {
            Space::Box(b) => ActionHead::Gaussian { dim: b.dim() },
            Space::Discrete(n) => ActionHead::Categorical { n: *n },
        };
        let skill_policy = SkillPolicyConfig::new(obs_dim)
            .with_num_skills(cfg.num_skills)
            .with_embed_dim(cfg.embed_dim)
            .with_hidden(cfg.hidden.clone())
            .init_with(rng, device);
        let decoder = ActionDecoderConfig::new(obs_dim, cfg.embed_dim, head)
            .with_hidden(cfg.hidden.clone())
            .with_std_init(cfg.std_init)
            .with_state_dependent_std(cfg.state_dependent_std)
            .init_with(rng, device);
        let critic = SkillCriticConfig::new(obs_dim, cfg.embed_dim)
            .with_hidden(cfg.hidden.clone())
            .init_with(rng, device);
        Self {
            skill_policy,
            decoder,
            critic,
        }
    }
}
