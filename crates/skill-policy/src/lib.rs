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
//! Three of the SA authors' released code's choices are options, each off by default
//! (docs/decisions.md §0.1): [`SkillQuery::TwoTokens`] (a state token and the previous skill's
//! row as two queries, outputs concatenated), [`AttentionBlock::Transformer`] (FFN `E -> 50 -> E`
//! with residual + LayerNorm and dropout, [`block`]) and [`EpisodeStart::Ffn`] (a separate FFN on
//! `s` chooses an episode's first skill). [`SkillPolicy::logits_at`] applies all of them.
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
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::nn::{Activation, Init, Mlp, constant, linear, orthogonal};
use sa_core::rng::{Rng, seeded, standard_normal};
use serde::{Deserialize, Serialize};

pub mod block;
pub mod plain;
use block::{TransformerFfn, dropout};

/// What queries the skill context matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkillQuery {
    /// One token, `s_hat = Linear(concat[s_t, o_hat_{t-1}])` (Eq. 10; the paper).
    #[default]
    Concat,
    /// Two tokens, the state token `LayerNorm(ReLU(Linear(s_t)))` and `o_hat_{t-1}` (detached),
    /// each attending over `W_S`; their outputs are concatenated before the logits layer (the
    /// released code's `DoeContiOneOptionNet`).
    TwoTokens,
}

/// What follows the attention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttentionBlock {
    /// `LayerNorm(s_hat + attention)`, then the FFN 40-64-64 (ReLU) (A.8; the paper).
    #[default]
    Paper,
    /// A post-norm transformer layer: residual + LayerNorm, FFN `E -> 50 -> E` with residual +
    /// LayerNorm and dropout, a final LayerNorm (the released code's `SkillMhaLayer`).
    Transformer,
}

/// How the first skill of an episode is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeStart {
    /// The previous skill is a learnable start vector `o_hat_start` (ours, docs/decisions.md).
    #[default]
    StartVector,
    /// A separate FFN on `s`, `ReLU(Linear(ReLU(Linear(s))))`, gives the first skill's logits
    /// (the released code's `init_lin`, ReLU on the logits included).
    Ffn,
}

/// What a transfer to a second task freezes (`sa.transfer_freeze`; paper §4.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransferFreeze {
    /// `W_S` alone (the paper: "the skill context matrix is frozen").
    #[default]
    Context,
    /// The whole skill policy, `W_S` included (the SA authors' transfer code of Nov 2020).
    SkillPolicy,
    /// Nothing: every network keeps learning.
    None,
}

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
    /// Hidden sizes of the FFN after attention (`AttentionBlock::Paper`); the first is also the
    /// hidden size of the episode-start FFN.
    #[config(default = "vec![64, 64]")]
    pub hidden: Vec<usize>,
    #[config(default = "SkillQuery::Concat")]
    pub query: SkillQuery,
    #[config(default = "AttentionBlock::Paper")]
    pub attention_block: AttentionBlock,
    /// Hidden size of the transformer block's FFN (released code: 50).
    #[config(default = 50)]
    pub transformer_hidden: usize,
    /// Dropout rate of the transformer block, in updates only (released code: 0.2).
    #[config(default = 0.2)]
    pub dropout: f64,
    #[config(default = "EpisodeStart::StartVector")]
    pub episode_start: EpisodeStart,
    /// Seed of the weight initialisation (used by `init`).
    #[config(default = 0)]
    pub seed: u64,
}

/// The state token of `SkillQuery::TwoTokens`.
#[derive(Module, Debug)]
pub struct StateToken {
    pub linear: Linear,
    pub norm: LayerNorm,
}

/// `P(o_t | s_t, o_hat_{t-1})` with the skill context matrix it attends over.
#[derive(Module, Debug)]
pub struct SkillPolicy {
    /// The skill context matrix `W_S`, `[M, E]`.
    pub w_s: Param<Tensor<2>>,
    /// The start vector `o_hat_start`, `[E]`.
    pub start: Param<Tensor<1>>,
    /// Eq. 10: `concat[s, o_hat_prev] -> E` (`SkillQuery::Concat`).
    pub query: Option<Linear>,
    /// The single attention head's projections (PyTorch `MultiheadAttention`, 1 head).
    pub attn_q: Linear,
    pub attn_k: Linear,
    pub attn_v: Linear,
    pub attn_out: Linear,
    pub norm: LayerNorm,
    /// The FFN 40-64-64 (`AttentionBlock::Paper`).
    pub ffn: Option<Mlp>,
    pub logits: Linear,
    /// `SkillQuery::TwoTokens`.
    pub state_token: Option<StateToken>,
    /// `AttentionBlock::Transformer`.
    pub transformer: Option<TransformerFfn>,
    /// `EpisodeStart::Ffn`.
    pub start_ffn: Option<StartFfn>,
    /// Set after a transfer's switch: what no gradient reaches any more (the optimiser must
    /// also leave those parameters alone, see `sa_ppo::Learner::freeze`).
    #[module(skip)]
    pub frozen: Option<TransferFreeze>,
}

/// The released code's first-skill network: `ReLU(Linear(ReLU(Linear(s))))`, its output layer
/// scaled by 1e-3 as every output layer here (a near-uniform first skill at the start).
#[derive(Module, Debug)]
pub struct StartFfn {
    pub hidden: Mlp,
    pub logits: Linear,
}

impl StartFfn {
    /// The first skill's logits for `obs [B, S]`: `[B, M]`, never negative.
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        sa_core::fused::linear_act(&self.logits, self.hidden.forward(obs), Activation::Relu)
    }
}

/// What one forward pass computes, for rollouts and analysis.
pub struct SkillPolicyOutput {
    /// `[B, M]` unnormalised log-probabilities of the next skill.
    pub logits: Tensor<2>,
    /// `[B, M]` attention weights of the (first) query token over the skills, for analysis (a
    /// constant: no gradient reaches the skill policy through them).
    pub attention: Tensor<2>,
}

impl SkillPolicyConfig {
    pub fn init(&self, device: &Device) -> SkillPolicy {
        self.init_with(&mut seeded(self.seed, 0x5c11), device)
    }

    /// Initialise from an explicit generator, with the workspace's convention (docs/decisions.md
    /// §0.1): orthogonal linear layers, the logits layer scaled by 1e-3 (uniform skill
    /// probabilities at the start), `W_S` with orthonormal rows and a unit-norm start vector.
    /// The optional parts are drawn after the paper's, so that the paper's form draws the same
    /// weights whatever the options' code.
    pub fn init_with(&self, rng: &mut Rng, device: &Device) -> SkillPolicy {
        let (m, e, s) = (self.num_skills, self.embed_dim, self.obs_dim);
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
        let query = (self.query == SkillQuery::Concat).then(|| linear(s + e, e, init, rng, device));
        let attn_q = linear(e, e, init, rng, device);
        let attn_k = linear(e, e, init, rng, device);
        let attn_v = linear(e, e, init, rng, device);
        let attn_out = linear(e, e, init, rng, device);
        let paper_block = self.attention_block == AttentionBlock::Paper;
        let mut sizes = vec![e];
        sizes.extend(&self.hidden);
        let ffn = paper_block.then(|| Mlp::new(&sizes, Activation::Relu, init, rng, device));
        let width = if paper_block {
            *sizes.last().unwrap_or(&e)
        } else {
            e
        };
        let tokens = match self.query {
            SkillQuery::Concat => 1,
            SkillQuery::TwoTokens => 2,
        };
        let logits = linear(
            tokens * width,
            m,
            Init::Orthogonal { gain: 1e-3 },
            rng,
            device,
        );
        let state_token = (self.query == SkillQuery::TwoTokens).then(|| StateToken {
            linear: linear(s, e, init, rng, device),
            norm: LayerNormConfig::new(e).init(device),
        });
        let transformer = (!paper_block)
            .then(|| TransformerFfn::new(e, self.transformer_hidden, self.dropout, rng, device));
        let start_ffn = (self.episode_start == EpisodeStart::Ffn).then(|| {
            let h = self.hidden.first().copied().unwrap_or(64);
            StartFfn {
                hidden: Mlp::new(&[s, h], Activation::Relu, init, rng, device),
                logits: linear(h, m, Init::Orthogonal { gain: 1e-3 }, rng, device),
            }
        });
        SkillPolicy {
            w_s,
            start,
            query,
            attn_q,
            attn_k,
            attn_v,
            attn_out,
            norm: LayerNormConfig::new(e).init(device),
            ffn,
            logits,
            state_token,
            transformer,
            start_ffn,
            frozen: None,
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

    /// `W_S`, detached once a transfer has frozen it.
    pub fn w_s_val(&self) -> Tensor<2> {
        match self.frozen {
            Some(TransferFreeze::Context | TransferFreeze::SkillPolicy) => self.w_s.val().detach(),
            Some(TransferFreeze::None) | None => self.w_s.val(),
        }
    }

    /// `[M + 1, E]`: the rows of `W_S`, then the start vector (index `M`); a constant once a
    /// transfer has frozen the whole skill policy (nothing in it trains then).
    pub fn context_table(&self) -> Tensor<2> {
        let e = self.embed_dim();
        match self.frozen {
            // The values taken before any op: an op recorded on a live parameter and never
            // differentiated (the start vector's reshape) stays registered, and every later
            // backward sweeps it (the updates after a switch grew from 7 s to minutes).
            Some(TransferFreeze::SkillPolicy) => {
                let start = constant(self.start.val()).reshape([1, e]);
                Tensor::cat(vec![constant(self.w_s.val()), start], 0)
            }
            _ => Tensor::cat(vec![self.w_s_val(), self.start.val().reshape([1, e])], 0),
        }
    }

    /// The context vectors `o_hat` of skill indices `[B]` (index `M` = the start vector): `[B, E]`.
    pub fn contexts(&self, skills: Tensor<1, Int>) -> Tensor<2> {
        self.context_table().select(0, skills)
    }

    /// Eq. 10-12 for `obs [B, S]` and previous contexts `[B, E]`, without dropout.
    pub fn forward(&self, obs: Tensor<2>, prev_context: Tensor<2>) -> SkillPolicyOutput {
        self.forward_with(obs, prev_context, None)
    }

    /// [`SkillPolicy::forward`] with the transformer block's dropout masks drawn from `noise`
    /// (an update); `None` is a rollout or an evaluation (no dropout).
    pub fn forward_with(
        &self,
        obs: Tensor<2>,
        prev_context: Tensor<2>,
        mut noise: Option<&mut Rng>,
    ) -> SkillPolicyOutput {
        let [b, _] = obs.dims();
        // The query tokens, stacked as rows: [B, E] (one token) or [2B, E] (two tokens).
        let q_in = match (&self.query, &self.state_token) {
            (Some(query), _) => {
                sa_core::fused::linear(query, Tensor::cat(vec![obs, prev_context], 1))
            } // Eq. 10
            (None, Some(t)) => {
                let state = block::layer_norm(
                    &t.norm,
                    sa_core::fused::linear_act(&t.linear, obs, Activation::Relu),
                );
                Tensor::cat(vec![state, prev_context.detach()], 0)
            }
            (None, None) => unreachable!("SkillPolicy: a query is always built"),
        };
        let p = self.transformer.as_ref().map_or(0.0, |t| t.dropout);
        // Eq. 11: softmax(q K^T / sqrt(E)) V, K and V the key and value projections of W_S.
        // They depend only on parameters: computed once per call ([M, E]), not per sample.
        let e = self.embed_dim() as f64;
        let w_s = self.w_s_val();
        let k = sa_core::fused::linear(&self.attn_k, w_s.clone());
        let v = sa_core::fused::linear(&self.attn_v, w_s);
        // Without dropout, the query, the attention, the output and the residual are one
        // recorded node on the autodiff device (the same bits).
        let fused = (!block::dropout_active(p, noise.is_some()))
            .then(|| {
                sa_core::fused::attention(&q_in, &k, &v, &self.attn_q, &self.attn_out, e.sqrt())
            })
            .flatten();
        let (residual, attention) = match fused {
            Some(fused) => fused,
            None => {
                let q = sa_core::fused::linear(&self.attn_q, q_in.clone());
                let attention =
                    sa_core::fused::softmax(q.matmul(k.transpose()).div_scalar(e.sqrt()));
                let weights = dropout(attention.clone(), p, noise.as_deref_mut());
                let d = dropout(
                    sa_core::fused::linear(&self.attn_out, weights.matmul(v)),
                    p,
                    noise.as_deref_mut(),
                );
                (q_in + d, attention)
            }
        };
        let h = block::layer_norm(&self.norm, residual);
        // Eq. 12: the skill logits, after the FFN (one recorded node with it for one token).
        let logits = match (&self.ffn, &self.transformer, &self.state_token) {
            (Some(ffn), _, None) => ffn.forward_head(h, &self.logits),
            (ffn, transformer, state_token) => {
                let h = match (ffn, transformer) {
                    (Some(ffn), _) => ffn.forward(h),
                    (None, Some(t)) => t.forward(h, noise),
                    (None, None) => unreachable!("SkillPolicy: a block is always built"),
                };
                let h = match state_token {
                    None => h,
                    // The two tokens' outputs side by side: [B, 2W].
                    Some(_) => Tensor::cat(vec![h.clone().narrow(0, 0, b), h.narrow(0, b, b)], 1),
                };
                sa_core::fused::linear(&self.logits, h)
            }
        };
        SkillPolicyOutput {
            logits,
            attention: constant(attention.narrow(0, 0, b)),
        }
    }

    /// The skill logits for previous skills `prev [B]` (index `M` = an episode start) with
    /// their contexts `prev_context = contexts(prev)` (passed in, so that a caller holding the
    /// context table reuses it), every option applied: at an episode start the start FFN's
    /// logits replace the attention's (`EpisodeStart::Ffn`). `noise` as in
    /// [`SkillPolicy::forward_with`].
    ///
    /// A frozen skill policy (`TransferFreeze::SkillPolicy`) on an autodiff device computes its
    /// logits on a plain copy (`valid()`) and returns them as a constant: no graph is recorded
    /// against its parameters. (A detached output would leave each forward's graph registered
    /// against the live parameters, which burn-autodiff 0.22.1 sweeps at every `backward`, at a
    /// cost that grows without bound: an update then took minutes instead of a second.)
    pub fn logits_at(
        &self,
        obs: Tensor<2>,
        prev: Tensor<1, Int>,
        prev_context: Tensor<2>,
        noise: Option<&mut Rng>,
    ) -> Tensor<2> {
        match self.frozen {
            Some(TransferFreeze::SkillPolicy) if obs.is_autodiff() => {
                let plain = self.valid();
                let logits =
                    plain.logits_of(obs.inner(), prev.inner(), prev_context.inner(), noise);
                Tensor::from_inner(logits)
            }
            _ => self.logits_of(obs, prev, prev_context, noise),
        }
    }

    /// [`SkillPolicy::logits_at`] as the networks compute it.
    fn logits_of(
        &self,
        obs: Tensor<2>,
        prev: Tensor<1, Int>,
        prev_context: Tensor<2>,
        noise: Option<&mut Rng>,
    ) -> Tensor<2> {
        let logits = self.forward_with(obs.clone(), prev_context, noise).logits;
        let logits = match &self.start_ffn {
            None => logits,
            Some(ffn) => {
                let [b, m] = logits.dims();
                let start = prev.equal_elem(m as i64).reshape([b, 1]).expand([b, m]);
                logits.mask_where(start, ffn.forward(obs))
            }
        };
        logits
    }

    /// `P(o_t | s_t, o_hat_{t-1})`, `[B, M]`, from the attention (Eq. 10-12); with
    /// `EpisodeStart::Ffn` the start rows' are [`SkillPolicy::logits_at`]'s.
    pub fn probs(&self, obs: Tensor<2>, prev_context: Tensor<2>) -> Tensor<2> {
        softmax(self.forward(obs, prev_context).logits, 1)
    }

    /// `log P(o_t | s_t, o_hat_{t-1})`, `[B, M]`, from the attention (as [`SkillPolicy::probs`]).
    pub fn log_probs(&self, obs: Tensor<2>, prev_context: Tensor<2>) -> Tensor<2> {
        sa_core::fused::log_softmax(self.forward(obs, prev_context).logits)
    }
}
