//! The skill policy's rollout forward without burn's per-op overhead (`sa_core::plain`), bit
//! for bit equal to [`SkillPolicy::logits_at`] on burn-flex.
//!
//! Only the paper's form is covered (one query token, the paper's block, the start vector):
//! [`PlainSkillPolicy::new`] returns `None` for the released code's options, which then act
//! through burn as before. What depends only on parameters is computed once, through burn
//! itself: the context table `[W_S; o_hat_start]`, and the keys and values of Eq. 11.

use crate::SkillPolicy;
use burn::nn::LayerNorm;
use burn::tensor::Device;
use sa_core::nn::to_vec;
use sa_core::plain::{
    PlainLinear, PlainMlp, cat_cols, is_flex, matmul_strided, softmax_rows, through_burn,
};

/// Eq. 10-12 on plain numbers, for the rollout.
pub struct PlainSkillPolicy {
    m: usize,
    e: usize,
    /// `[M + 1, E]`: the rows of `W_S`, then the start vector.
    table: Vec<f32>,
    query: PlainLinear,
    attn_q: PlainLinear,
    /// The keys `attn_k(W_S)`, `[M, E]` (read transposed, as burn-flex reads `k.transpose()`).
    keys: Vec<f32>,
    /// The values `attn_v(W_S)`, `[M, E]`.
    values: Vec<f32>,
    attn_out: PlainLinear,
    /// LayerNorm runs through burn: its SIMD sums are not reproduced here.
    norm: LayerNorm,
    ffn: PlainMlp,
    logits: PlainLinear,
    device: Device,
}

impl PlainSkillPolicy {
    /// The plain copy of `policy` (a `valid()` copy on burn-flex), or `None` where only burn
    /// computes it: another backend, or a form other than the paper's.
    pub fn new(policy: &SkillPolicy) -> Option<Self> {
        let device = policy.w_s.val().device();
        let paper = policy.query.is_some()
            && policy.state_token.is_none()
            && policy.transformer.is_none()
            && policy.start_ffn.is_none();
        if !is_flex(&device) || !paper {
            return None;
        }
        let w_s = policy.w_s_val();
        Some(Self {
            m: policy.num_skills(),
            e: policy.embed_dim(),
            table: to_vec(policy.context_table()),
            query: PlainLinear::new(policy.query.as_ref()?),
            attn_q: PlainLinear::new(&policy.attn_q),
            keys: to_vec(policy.attn_k.forward(w_s.clone())),
            values: to_vec(policy.attn_v.forward(w_s)),
            attn_out: PlainLinear::new(&policy.attn_out),
            norm: policy.norm.clone(),
            ffn: PlainMlp::new(policy.ffn.as_ref()?),
            logits: PlainLinear::new(&policy.logits),
            device,
        })
    }

    /// The context vector of skill index `k` (`M` = the start vector): `[E]`.
    pub fn context(&self, k: usize) -> &[f32] {
        &self.table[k * self.e..(k + 1) * self.e]
    }

    /// The contexts of `skills`, row after row: `[B, E]`.
    pub fn contexts(&self, skills: &[usize]) -> Vec<f32> {
        skills
            .iter()
            .flat_map(|k| self.context(*k))
            .copied()
            .collect()
    }

    /// The skill logits `[B, M]` for `obs [B, S]` (row-major) and previous skill indices `[B]`.
    pub fn logits(&self, obs: &[f32], prev: &[usize]) -> Vec<f32> {
        let (b, e, m) = (prev.len(), self.e, self.m);
        let s = obs.len() / b.max(1);
        let q_in = self
            .query
            .forward(&cat_cols(obs, s, &self.contexts(prev), e), b); // Eq. 10
        // Eq. 11: softmax(q K^T / sqrt(E)) V.
        let q = self.attn_q.forward(&q_in, b);
        let mut att = matmul_strided(&q, b, e, (e as isize, 1), &self.keys, m, (1, e as isize));
        let scale = (e as f64).sqrt() as f32;
        att.iter_mut().for_each(|a| *a /= scale);
        softmax_rows(&mut att, m);
        let mixed = matmul_strided(
            &att,
            b,
            m,
            (m as isize, 1),
            &self.values,
            e,
            (e as isize, 1),
        );
        let d = self.attn_out.forward(&mixed, b);
        let residual: Vec<f32> = q_in.iter().zip(&d).map(|(q, d)| q + d).collect();
        let h = through_burn(residual, b, e, &self.device, |x| self.norm.forward(x));
        let h = self.ffn.forward(h, b);
        self.logits.forward(&h, b) // Eq. 12
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SkillPolicyConfig;
    use burn::module::Module;
    use burn::tensor::{Int, Tensor};
    use sa_core::nn::tensor2;
    use sa_core::rng::{seeded, uniform};

    /// Guards the rollout's bit-for-bit claim: the plain logits are `logits_at`'s exactly, at
    /// M = 4 and 64, on one row and several, episode starts included.
    #[test]
    fn plain_skill_logits_equal_burn_bit_for_bit() {
        let dev = Device::flex();
        for (m, s) in [(4, 17), (64, 17), (4, 348), (8, 3)] {
            let policy = SkillPolicyConfig::new(s)
                .with_num_skills(m)
                .with_seed(m as u64)
                .init(&dev);
            // Trained-looking weights: the logits layer's 1e-3 scale would hide differences.
            let policy = policy.map(&mut Scale(37.0)).valid();
            let plain = PlainSkillPolicy::new(&policy).expect("the paper's form on flex");
            let mut rng = seeded(m as u64, 2);
            for rows in [1, 3, 4] {
                let obs: Vec<f32> = (0..rows * s)
                    .map(|_| uniform(&mut rng, -2.0, 2.0) as f32)
                    .collect();
                let prev: Vec<usize> = (0..rows).map(|i| (i * 3) % (m + 1)).collect();
                let prev_t = Tensor::<1, Int>::from_data(
                    burn::tensor::TensorData::new(prev.iter().map(|k| *k as i64).collect(), [rows]),
                    &dev,
                );
                let ctx = policy.contexts(prev_t.clone());
                let burn = to_vec(policy.logits_at(
                    tensor2(obs.clone(), rows, s, &dev),
                    prev_t,
                    ctx,
                    None,
                ));
                assert_eq!(plain.logits(&obs, &prev), burn, "M={m}, S={s}, rows={rows}");
            }
        }
    }

    /// The released code's options and other backends act through burn.
    #[test]
    #[allow(deprecated)] // Device::ndarray: the other backend `sa train --backend` offers
    fn plain_skill_policy_covers_only_the_papers_form_on_flex() {
        let dev = Device::flex();
        let cfg = || SkillPolicyConfig::new(5);
        assert!(PlainSkillPolicy::new(&cfg().init(&dev)).is_some());
        let two = cfg().with_query(crate::SkillQuery::TwoTokens).init(&dev);
        let block = cfg()
            .with_attention_block(crate::AttentionBlock::Transformer)
            .init(&dev);
        let start = cfg()
            .with_episode_start(crate::EpisodeStart::Ffn)
            .init(&dev);
        for other in [two, block, start] {
            assert!(PlainSkillPolicy::new(&other).is_none());
        }
        assert!(PlainSkillPolicy::new(&cfg().init(&Device::ndarray())).is_none());
    }

    /// Multiplies every parameter by a constant.
    struct Scale(f32);
    impl burn::module::ModuleMapper for Scale {
        fn map_float<const D: usize>(
            &mut self,
            param: burn::module::Param<Tensor<D>>,
        ) -> burn::module::Param<Tensor<D>> {
            param.map(|t| t.mul_scalar(self.0))
        }
    }
}
