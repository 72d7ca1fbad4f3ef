//! The three SA networks as one module (one optimiser, one checkpoint).

use crate::config::SaConfig;
use burn::module::Module;
use burn::tensor::{Device, Int, Tensor};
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
            .with_query(cfg.query)
            .with_attention_block(cfg.attention_block)
            .with_dropout(cfg.dropout)
            .with_episode_start(cfg.episode_start)
            .init_with(rng, device);
        let decoder = ActionDecoderConfig::new(obs_dim, cfg.embed_dim, head)
            .with_hidden(cfg.hidden.clone())
            .with_std_init(cfg.std_init)
            .with_state_dependent_std(cfg.state_dependent_std)
            .init_with(rng, device);
        let critic = SkillCriticConfig::new(obs_dim, cfg.embed_dim)
            .with_hidden(cfg.hidden.clone())
            .with_head(cfg.critic_head)
            .with_num_skills(cfg.num_skills)
            .init_with(rng, device);
        Self {
            skill_policy,
            decoder,
            critic,
        }
    }
}

impl SaNet {
    /// `Q_O(s, W_S[o])` for every skill `o`: `[B, M]`. Per skill (Eq. 15) at the rows `w_s`, or
    /// the vector head's one pass at `taken`, the context of the skill sampled at `s`
    /// (`sa.critic_head = "vector"`).
    pub fn q_all(&self, obs: Tensor<2>, w_s: Tensor<2>, taken: Tensor<2>) -> Tensor<2> {
        if self.critic.is_vector() {
            self.critic.q_vector(obs, taken)
        } else {
            self.critic.q_all(obs, w_s)
        }
    }

    /// `Q_O(s_t, o_hat_t)` at the contexts `taken [B, E]` of the skills `skill [B]`: `[B]`.
    pub fn q_taken(&self, obs: Tensor<2>, taken: Tensor<2>, skill: Tensor<1, Int>) -> Tensor<1> {
        if self.critic.is_vector() {
            let [b, _] = obs.dims();
            let q = self.critic.q_vector(obs, taken);
            q.gather(1, skill.reshape([b, 1])).reshape([b])
        } else {
            self.critic.forward(obs, taken)
        }
    }
}
