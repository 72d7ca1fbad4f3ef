//! SA's hyperparameters (paper A.8; docs/decisions.md §4.3 and §0.1).

use sa_critic::CriticHead;
use sa_ppo::{ConfigError, PpoConfig};
use sa_skill_policy::{AttentionBlock, EpisodeStart, SkillQuery, TransferFreeze};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaConfig {
    /// Number of skills `M`.
    pub num_skills: usize,
    /// Skill embedding size `E`.
    pub embed_dim: usize,
    /// Hidden sizes of the skill-policy FFN, the action decoder and the critic.
    pub hidden: Vec<usize>,
    /// Entropy bonus of the skill policy.
    pub skill_entropy_coef: f64,
    /// Entropy bonus of the action policy.
    pub action_entropy_coef: f64,
    /// Initial std parameter (before softplus) of a Gaussian action head.
    pub std_init: f64,
    // The SA authors' released code's choices (docs/decisions.md §0.1), each off by default: the
    // paper's form is the default.
    /// `W_S` is detached where it enters the action decoder and the critic, so that it learns
    /// through the skill policy alone (released code; the paper detaches nothing).
    pub detach_context: bool,
    /// The action decoder's std is `softplus(Linear(h))`, a function of the state and the
    /// skill (released code), not a parameter (the paper, and every baseline).
    pub state_dependent_std: bool,
    /// `joint`: one loss per minibatch (Algorithm 1, lines 24-27). `two_phase`: a skill phase
    /// and an action phase, `ppo.epochs` epochs each, in random order (released code).
    pub update: SaUpdate,
    /// `concat`: one query token `Linear(concat[s_t, o_hat_{t-1}])` (Eq. 10). `two_tokens`: a
    /// state token and `o_hat_{t-1}` (detached), outputs concatenated (released code).
    pub query: SkillQuery,
    /// `paper`: `LayerNorm(s_hat + attention)` then the FFN 40-64-64 (A.8). `transformer`: the
    /// FFN 40-50-40 with residual + LayerNorm, a final LayerNorm, and dropout (released code).
    pub attention_block: AttentionBlock,
    /// Dropout rate of `attention_block = "transformer"`, in updates only (released code: 0.2).
    pub dropout: f64,
    /// `per_skill`: `Q_O(s, o_hat)` evaluated for each skill (Eq. 15). `vector`: one pass at the
    /// sampled skill gives all `M` values (released code).
    pub critic_head: CriticHead,
    /// `start_vector`: a learnable `o_hat_start` is the previous skill at an episode start.
    /// `ffn`: a separate FFN on `s` chooses the first skill (released code).
    pub episode_start: EpisodeStart,
    /// What a switch to a second task freezes (`--then-env`): `context` (`W_S`, the paper),
    /// `skill_policy` (all of it, the authors' transfer code) or `none`.
    pub transfer_freeze: TransferFreeze,
    // Two behaviours of the SA authors' code that are bugs, not choices (docs/decisions.md
    // §0.1), each off by default and in every variant.
    /// The transformer block's dropout is active when acting, too: its code never calls
    /// `.eval()`, so the rollout picks skills through a fresh dropout mask at every step, and
    /// the PPO ratio's old skill probability is the one it acted with.
    pub rollout_dropout_bug: bool,
    /// The action term (the action phase with `update = "two_phase"`) decodes, and the critic
    /// there values, a skill drawn afresh from the current skill policy at every minibatch,
    /// not the skill that acted (its forward pass samples one): the old log-probability stays
    /// the acted skill's.
    pub action_redraw_bug: bool,
}

/// Every switch at once: `sa.variant = "paper" | "released"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SaVariant {
    /// The paper's form (the defaults).
    Paper,
    /// The SA authors' released code's choices, all of them (not its bugs).
    Released,
}

impl SaVariant {
    /// The config keys (under `sa.`) a variant sets, with their values as TOML.
    pub const SWITCHES: [&'static str; 7] = [
        "detach_context",
        "state_dependent_std",
        "update",
        "query",
        "attention_block",
        "critic_head",
        "episode_start",
    ];
}

/// How an SA update steps the networks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SaUpdate {
    /// One loss per minibatch: both policies and the critic (Algorithm 1).
    #[default]
    Joint,
    /// The skill phase (skill PPO-clip with `A^O`, its entropy, `1/2 (V - R^O)^2`), then the
    /// action phase (action PPO-clip with `A^A`, `1/2 (Q_O - R^A)^2`), or the other way round.
    TwoPhase,
}

impl Default for SaConfig {
    fn default() -> Self {
        Self {
            num_skills: 4,
            embed_dim: 40,
            hidden: vec![64, 64],
            skill_entropy_coef: 0.01,
            action_entropy_coef: 0.0,
            std_init: 0.0,
            detach_context: false,
            state_dependent_std: false,
            update: SaUpdate::Joint,
            query: SkillQuery::Concat,
            attention_block: AttentionBlock::Paper,
            dropout: 0.2,
            critic_head: CriticHead::PerSkill,
            episode_start: EpisodeStart::StartVector,
            transfer_freeze: TransferFreeze::Context,
            rollout_dropout_bug: false,
            action_redraw_bug: false,
        }
    }
}

impl SaConfig {
    /// `self` with every switch of `variant` set (the sizes and coefficients are kept).
    pub fn with_variant(self, variant: SaVariant) -> Self {
        let paper = SaConfig::default();
        match variant {
            SaVariant::Paper => Self {
                detach_context: paper.detach_context,
                state_dependent_std: paper.state_dependent_std,
                update: paper.update,
                query: paper.query,
                attention_block: paper.attention_block,
                critic_head: paper.critic_head,
                episode_start: paper.episode_start,
                ..self
            },
            SaVariant::Released => Self {
                detach_context: true,
                state_dependent_std: true,
                update: SaUpdate::TwoPhase,
                query: SkillQuery::TwoTokens,
                attention_block: AttentionBlock::Transformer,
                critic_head: CriticHead::Vector,
                episode_start: EpisodeStart::Ffn,
                ..self
            },
        }
    }
}

impl SaConfig {
    pub fn validate(&self, prefix: &str, ppo: &PpoConfig) -> Result<(), ConfigError> {
        let _ = ppo;
        let k = |s: &str| format!("{prefix}{s}");
        if self.num_skills == 0 {
            return Err(ConfigError::new(
                &k("num_skills"),
                0,
                "SA needs at least one skill",
            ));
        }
        if self.embed_dim == 0 {
            return Err(ConfigError::new(&k("embed_dim"), 0, "must be at least 1"));
        }
        if self.hidden.iter().any(|h| *h == 0) {
            return Err(ConfigError::new(
                &k("hidden"),
                format!("{:?}", self.hidden),
                "layer sizes must be at least 1",
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(ConfigError::new(
                &k("dropout"),
                self.dropout,
                "must be in [0, 1)",
            ));
        }
        if self.rollout_dropout_bug
            && (self.attention_block != AttentionBlock::Transformer || self.dropout == 0.0)
        {
            return Err(ConfigError::new(
                &k("rollout_dropout_bug"),
                true,
                &format!(
                    "keeps the transformer block's dropout active when acting, and this form has \
                     no dropout; set {p}attention_block = \"transformer\" (or {p}variant = \
                     \"released\") with {p}dropout > 0, or leave it out",
                    p = prefix
                ),
            ));
        }
        for (name, v) in [
            ("skill_entropy_coef", self.skill_entropy_coef),
            ("action_entropy_coef", self.action_entropy_coef),
        ] {
            if !(v >= 0.0) {
                return Err(ConfigError::new(&k(name), v, "must not be negative"));
            }
        }
        Ok(())
    }
}
