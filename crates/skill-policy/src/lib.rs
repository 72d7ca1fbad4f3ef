//! The skill policy of the Skill-Action architecture, `P(o_t | s_t, o_hat_{t-1})`
//! (paper §3.3, Eq. 10-12; A.8).
//!
//! It owns the skill context matrix `W_S` (`M x E`, default 4 x 40) and the learnable start
//! vector `o_hat_start` (the "previous skill" at the first step of an episode; never sampled).
//! The query is `s_hat = Linear(concat[s_t, o_hat_{t-1}])` (Eq. 10), single-head attention
//! over `W_S` as keys and values (Eq. 11), a residual + LayerNorm, the FFN 40-64-64 (ReLU) and
//! a linear layer to `M` skill logits (Eq. 12).
//!
//! Previous skills are passed as indices: `0..M` are the rows of `W_S`, `M` is the start vector.
//!
//! ```
//! use burn::tensor::{Device, Int, Tensor};
//! use sa_skill_policy::SkillPolicyConfig;
//!
//! let device = Device::flex();
//! let policy = SkillPolicyConfig::new(3).init(&device); // 3-D observations, M = 4, E = 40
//! let obs = Tensor::<2>::zeros([2, 3], &device);
//! let prev = Tensor::<1, Int>::from_ints([4, 1], &device); // start vector, skill 1
//! let probs = policy.probs(obs, policy.contexts(prev));
//! assert_eq!(probs.dims(), [2, 4]);
//! let row_sums = probs.sum_dim(1).into_data().try_into_vec::<f32>().unwrap();
//! assert!(row_sums.iter().all(|s| (s - 1.0).abs() < 1e-5));
//! ```

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::{LayerNorm, LayerNormConfig, Linear};
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::nn::{Activation, Init, Mlp, linear, orthogonal};
use sa_core::rng::{Rng, seeded, standard_normal};

/// Sizes of the skill policy (defaults: paper A.8).
#[derive(Config, Debug)]
pub struct SkillPolicyConfig {
    /// Observation size `|s|`.
    pub obs_dim: usize,
    /// Number of skills `M`.
    #[config(default = 4)]
    pub num_skills: usize,
    /// Skill embedding size `E`.
    #[config(default = 40)]
    pub embed_dim: usize,
    /// Hidden sizes of the FFN after attention.
    #[config(default = "vec![64, 64]")]
    pub hidden: Vec<usize>,
    /// Seed of the weight initialisation (used by `init`).
    #[config(default = 0)]
    pub seed: u64,
}

/// `P(o_t | s_t, o_hat_{t-1})` with the skill context matrix it attends over.
#[derive(Module, Debug)]
pub struct SkillPolicy {
    /// The skill context matrix `W_S`, `[M, E]`.
    pub w_s: Param<Tensor<2>>,
    /// The start vector `o_hat_start`, `[E]`.
    pub start: Param<Tensor<1>>,
    /// Eq. 10: `concat[s, o_hat_prev] -> E`.
    pub query: Linear,
    /// The single attention head's projections (PyTorch `MultiheadAttention`, 1 head).
    pub attn_q: Linear,
    pub attn_k: Linear,
    pub attn_v: Linear,
    pub attn_out: Linear,
    pub norm: LayerNorm,
    pub ffn: Mlp,
    pub logits: Linear,
}

/// What one forward pass computes, for rollouts and analysis.
pub struct SkillPolicyOutput {
    /// `[B, M]` unnormalised log-probabilities of the next skill.
    pub logits: Tensor<2>,
    /// `[B, M]` attention weights of the query over the skills.
    pub attention: Tensor<2>,
}

impl SkillPolicyConfig {
    pub fn init(&self, device: &Device) -> SkillPolicy {
        self.init_with(&mut seeded(self.seed, 0x5c11), device)
    }

    /// Initialise from an explicit generator, with the workspace's convention (docs/decisions.md
    /// §0.1): orthogonal linear layers, the logits layer scaled by 1e-3 (uniform skill
    /// probabilities at the start), `W_S` with orthonormal rows and a unit-norm start vector.
    pub fn init_with(&self, rng: &mut Rng, device: &Device) -> SkillPolicy {
        let (m, e) = (self.num_skills, self.embed_dim);
        let w: Vec<f32> = orthogonal(m, e, rng)
            .into_iter()
            .map(|x| x as f32)
            .collect();
        let w_s = Param::from_data(TensorData::new(w, [m, e]), device);
        let g: Vec<f64> = (0..e).map(|_| standard_normal(rng)).collect();
        let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
        let g: Vec<f32> = g.iter().map(|x| (x / norm) as f32).collect();
        let start = Param::from_data(TensorData::new(g, [e]), device);
        let init = Init::Orthogonal { gain: 1.0 };
        let mut sizes = vec![e];
        sizes.extend(&self.hidden);
        let last = *sizes.last().unwrap_or(&e);
        SkillPolicy {
            w_s,
            start,
            query: linear(self.obs_dim + e, e, init, rng, device),
            attn_q: linear(e, e, init, rng, device),
            attn_k: linear(e, e, init, rng, device),
            attn_v: linear(e, e, init, rng, device),
            attn_out: linear(e, e, init, rng, device),
            norm: LayerNormConfig::new(e).init(device),
            ffn: Mlp::new(&sizes, Activation::Relu, init, rng, device),
            logits: linear(last, m, Init::Orthogonal { gain: 1e-3 }, rng, device),
        }
    }
}

impl SkillPolicy {
    pub fn num_skills(&self) -> usize {
        self.w_s.shape()[0]
    }

    pub fn embed_dim(&self) -> usize {
        self.w_s.shape()[1]
    }

    /// `[M + 1, E]`: the rows of `W_S`, then the start vector (index `M`).
    pub fn context_table(&self) -> Tensor<2> {
        let e = self.embed_dim();
        Tensor::cat(vec![self.w_s.val(), self.start.val().reshape([1, e])], 0)
    }

    /// The context vectors `o_hat` of skill indices `[B]` (index `M` = the start vector): `[B, E]`.
    pub fn contexts(&self, skills: Tensor<1, Int>) -> Tensor<2> {
        self.context_table().select(0, skills)
    }

    /// Eq. 10-12 for `obs [B, S]` and previous contexts `[B, E]`.
    pub fn forward(&self, obs: Tensor<2>, prev_context: Tensor<2>) -> SkillPolicyOutput {
        let e = self.embed_dim() as f64;
        let s_hat = self.query.forward(Tensor::cat(vec![obs, prev_context], 1)); // Eq. 10
        // Eq. 11: softmax(q K^T / sqrt(E)) V, K and V the key and value projections of W_S.
        // They depend only on parameters: computed once per call ([M, E]), not per sample.
        let w_s = self.w_s.val();
        let k = self.attn_k.forward(w_s.clone());
        let v = self.attn_v.forward(w_s);
        let q = self.attn_q.forward(s_hat.clone());
        let attention = softmax(q.matmul(k.transpose()).div_scalar(e.sqrt()), 1);
        let d = self.attn_out.forward(attention.clone().matmul(v));
        let h = self.norm.forward(s_hat + d);
        let logits = self.logits.forward(self.ffn.forward(h)); // Eq. 12: skill logits
        SkillPolicyOutput { logits, attention }
    }

    /// `P(o_t | s_t, o_hat_{t-1})`, `[B, M]`.
    pub fn probs(&self, obs: Tensor<2>, prev_context: Tensor<2>) -> Tensor<2> {
        softmax(self.forward(obs, prev_context).logits, 1)
    }

    /// `log P(o_t | s_t, o_hat_{t-1})`, `[B, M]`.
    pub fn log_probs(&self, obs: Tensor<2>, prev_context: Tensor<2>) -> Tensor<2> {
        log_softmax(self.forward(obs, prev_context).logits, 1)
    }
}
