//! The Skill-Action critic (paper §3.2-3.3).
//!
//! One network, the skill value `Q_O(s_t, o_hat_t) = FFN(concat[s_t, o_hat_t])` (Eq. 15). The
//! skill value upon arrival is the expectation of `Q_O` under the skill policy,
//! `V[s_t, o_hat_{t-1}] = sum_o P(o | s_t, o_hat_{t-1}) Q_O(s_t, W_S[o])` (Eq. 5), evaluated
//! for all `M` skills at once ([`SkillCritic::q_all`], [`v_arrival`]).
//!
//! [`CriticHead::Vector`] is the SA authors' released code's form instead: one pass on
//! `LayerNorm(concat[s_t, o_hat_t])` at the *sampled* skill gives a vector `q in R^M`, read at
//! `o_t` for `Q_O` and averaged under `P` for `V` ([`SkillCritic::q_vector`]).
//!
//! ```
//! use burn::tensor::{Device, Tensor};
//! use sa_critic::{SkillCriticConfig, v_arrival};
//!
//! let device = Device::flex();
//! let critic = SkillCriticConfig::new(3, 40).init(&device);
//! let obs = Tensor::<2>::zeros([2, 3], &device);
//! let w_s = Tensor::<2>::ones([4, 40], &device);
//! let q_o = critic.q_all(obs, w_s);          // [2, 4]: Q_O(s, W_S[o]) for every skill
//! let probs = Tensor::<2>::full([2, 4], 0.25, &device);
//! assert_eq!(v_arrival(probs, q_o).dims(), [2]);
//! ```

use burn::config::Config;
use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear};
use burn::tensor::{Device, Tensor};
use sa_core::nn::{Activation, Init, Mlp, linear};
use sa_core::rng::{Rng, seeded};
use serde::{Deserialize, Serialize};

/// The critic's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticHead {
    /// One value, `Q_O(s, o_hat)`, evaluated once per skill (Eq. 15; the paper).
    #[default]
    PerSkill,
    /// `M` values from one pass on `LayerNorm(concat[s, o_hat])` (the released code).
    Vector,
}

#[derive(Config, Debug)]
pub struct SkillCriticConfig {
    pub obs_dim: usize,
    pub embed_dim: usize,
    #[config(default = "vec![64, 64]")]
    pub hidden: Vec<usize>,
    #[config(default = "CriticHead::PerSkill")]
    pub head: CriticHead,
    /// Number of skills `M` (the width of `CriticHead::Vector`).
    #[config(default = 4)]
    pub num_skills: usize,
    #[config(default = 0)]
    pub seed: u64,
}

/// `Q_O(s, o_hat)`.
#[derive(Module, Debug)]
pub struct SkillCritic {
    pub body: Mlp,
    /// `[H, 1]`, or `[H, M]` for `CriticHead::Vector`.
    pub head: Linear,
    /// The input LayerNorm of `CriticHead::Vector`.
    pub input_norm: Option<LayerNorm>,
}

impl SkillCriticConfig {
    pub fn init(&self, device: &Device) -> SkillCritic {
        self.init_with(&mut seeded(self.seed, 0xc817), device)
    }

    pub fn init_with(&self, rng: &mut Rng, device: &Device) -> SkillCritic {
        // Orthogonal layers, the output layer scaled by 1e-3 (docs/decisions.md §0.4).
        let init = Init::Orthogonal { gain: 1.0 };
        let mut sizes = vec![self.obs_dim + self.embed_dim];
        sizes.extend(&self.hidden);
        let last = *sizes.last().unwrap_or(&0);
        let (width, input_norm) = match self.head {
            CriticHead::PerSkill => (1, None),
            CriticHead::Vector => {
                let norm = LayerNormConfig::new(self.obs_dim + self.embed_dim).init(device);
                (self.num_skills, Some(norm))
            }
        };
        SkillCritic {
            body: Mlp::new(&sizes, Activation::Relu, init, rng, device),
            head: linear(last, width, Init::Orthogonal { gain: 1e-3 }, rng, device),
            input_norm,
        }
    }
}

impl SkillCritic {
    /// Eq. 15: `Q_O(s, o_hat)` for `obs [B, S]`, `context [B, E]`: `[B]` (`CriticHead::PerSkill`).
    pub fn forward(&self, obs: Tensor<2>, context: Tensor<2>) -> Tensor<1> {
        let [b, _] = obs.dims();
        self.heads(obs, context).reshape([b])
    }

    /// `CriticHead::Vector`: the `M` values `q(s, o_hat) [B, M]` of one pass at `context [B, E]`.
    pub fn q_vector(&self, obs: Tensor<2>, context: Tensor<2>) -> Tensor<2> {
        self.heads(obs, context)
    }

    /// Whether this is the released code's `CriticHead::Vector`.
    pub fn is_vector(&self) -> bool {
        self.input_norm.is_some()
    }

    fn heads(&self, obs: Tensor<2>, context: Tensor<2>) -> Tensor<2> {
        let x = Tensor::cat(vec![obs, context], 1);
        let x = match &self.input_norm {
            Some(norm) => norm.forward(x),
            None => x,
        };
        self.body.forward_head(x, &self.head)
    }

    /// `Q_O(s_b, W_S[o])` for every sample and every skill: `[B, M]`, for the per-skill head
    /// (`CriticHead::Vector` gives its `M` values from one pass: [`Self::q_vector`]).
    ///
    /// The first layer's product is split along its input, `[s, o_hat] W = s W_s + o_hat W_e`:
    /// `s W_s` once per sample and `W_S W_e + b` once per skill, summed into the `[B M, H]`
    /// pre-activation. The other layers run on the `B M` rows. The same values as
    /// [`Self::forward`] on the `B M` concatenated rows, up to the order of the first layer's
    /// sums (`q_all_equals_the_critic_at_every_skill`), without that `[B M, S + E]` input.
    pub fn q_all(&self, obs: Tensor<2>, w_s: Tensor<2>) -> Tensor<2> {
        let [b, s] = obs.dims();
        let [m, e] = w_s.dims();
        assert!(
            !self.is_vector(),
            "SkillCritic::q_all is the per-skill head's; the vector head's M values come from q_vector"
        );
        let Some(first) = self.body.layers.first() else {
            // A critic without hidden layers: the head alone, on the concatenated rows.
            return self.q_all_concatenated(obs, w_s);
        };
        let w = first.weight.val(); // [S + E, H]
        let [d_in, h] = w.dims();
        assert_eq!(
            d_in,
            s + e,
            "SkillCritic::q_all: states of width {s} and skill rows of width {e} for a first layer of width {d_in}"
        );
        let per_sample = obs.matmul(w.clone().narrow(0, 0, s)); // s W_s: [B, H]
        let mut per_skill = w_s.matmul(w.narrow(0, s, e)); // W_S W_e: [M, H]
        if let Some(bias) = &first.bias {
            per_skill = per_skill + bias.val().reshape([1, h]);
        }
        let pre = per_sample.reshape([b, 1, h]) + per_skill.reshape([1, m, h]);
        let x = self.body.activation.apply(pre).reshape([b * m, h]);
        let rest = self.body.chain_from(1, Some(&self.head)); // the other layers, the head
        sa_core::fused::chain(x, &rest).reshape([b, m])
    }

    /// [`Self::q_all`] as Eq. 15 writes it: [`Self::forward`] on the `B M` concatenated rows
    /// `[s_b, W_S[o]]`, sample index major, skill index minor.
    pub fn q_all_concatenated(&self, obs: Tensor<2>, w_s: Tensor<2>) -> Tensor<2> {
        let ([b, s], [m, e]) = (obs.dims(), w_s.dims());
        let obs = obs.reshape([b, 1, s]).expand([b, m, s]).reshape([b * m, s]);
        let ctx = w_s.reshape([1, m, e]).expand([b, m, e]).reshape([b * m, e]);
        self.forward(obs, ctx).reshape([b, m])
    }
}

/// Eq. 5: the skill value upon arrival `V[s, o_hat_prev] = sum_o P(o | s, o_hat_prev) Q_O(s, o)`
/// from `probs [B, M]` and `q_o [B, M]`: `[B]`.
pub fn v_arrival(probs: Tensor<2>, q_o: Tensor<2>) -> Tensor<1> {
    let [b, _] = probs.dims();
    (probs * q_o).sum_dim(1).reshape([b])
}
