//! The released code's attention block (`sa.attention_block = "transformer"`): a post-norm
//! transformer layer without self-attention, and the seeded dropout it trains with.
//!
//! `x = LN(q + drop(out(drop(A) V)))`, `x = LN(x + drop(W_2 drop(relu(W_1 x))))`, then a final
//! LayerNorm (the SA authors' `SkillMhaLayer`, FFN `E -> 50 -> E`, dropout 0.2, inside a
//! `TransformerDecoder` with its final norm). Dropout is only ever applied in an update, with
//! masks from the update's own generator, never in a rollout (the released code left it on
//! during rollouts; we do not copy that).

use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear};
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::nn::{Activation, Init, linear};
use sa_core::rng::{Rng, uniform};

/// The block after attention: FFN `E -> hidden -> E` with residual + LayerNorm, final LayerNorm.
#[derive(Module, Debug)]
pub struct TransformerFfn {
    pub linear1: Linear,
    pub linear2: Linear,
    pub norm_ffn: LayerNorm,
    pub norm_final: LayerNorm,
    /// Dropout rate of the FFN and of the attention sublayer (`sa.dropout`).
    #[module(skip)]
    pub dropout: f64,
}

impl TransformerFfn {
    pub fn new(e: usize, hidden: usize, dropout: f64, rng: &mut Rng, device: &Device) -> Self {
        let init = Init::Orthogonal { gain: 1.0 };
        Self {
            linear1: linear(e, hidden, init, rng, device),
            linear2: linear(hidden, e, init, rng, device),
            norm_ffn: LayerNormConfig::new(e).init(device),
            norm_final: LayerNormConfig::new(e).init(device),
            dropout,
        }
    }

    /// `x` is the attention sublayer's output (already `LN(q + attention)`), `[B, E]`.
    pub fn forward(&self, x: Tensor<2>, mut noise: Option<&mut Rng>) -> Tensor<2> {
        let p = self.dropout;
        let h = dropout(
            sa_core::fused::linear_act(&self.linear1, x.clone(), Activation::Relu),
            p,
            noise.as_deref_mut(),
        );
        let f = dropout(sa_core::fused::linear(&self.linear2, h), p, noise);
        layer_norm(&self.norm_final, layer_norm(&self.norm_ffn, x + f))
    }
}

/// `norm.forward(x)`, recorded as one autodiff op on the autodiff flex device
/// (`sa_core::fused::layer_norm`, the same bits). Every LayerNorm here is built by
/// `LayerNormConfig::new(E)`, so its epsilon is that config's default (burn keeps a module's
/// own epsilon private).
pub fn layer_norm(norm: &LayerNorm, x: Tensor<2>) -> Tensor<2> {
    let [e] = norm.gamma.dims();
    sa_core::fused::layer_norm(norm, x, LayerNormConfig::new(e).epsilon)
}

/// Whether [`dropout`] with rate `p` draws a mask (and so changes its input): only with a
/// generator (`has_noise`, an update) and `p > 0`. Where it does not, the skill policy may take
/// its attention as one node (`sa_core::fused::attention`).
pub fn dropout_active(p: f64, has_noise: bool) -> bool {
    has_noise && p > 0.0
}

/// Inverted dropout with rate `p` on `x`, the mask drawn from `noise` (no-op when `None` or
/// `p == 0`): kept entries are scaled by `1 / (1 - p)`, as `torch.nn.Dropout` in training mode.
pub fn dropout(x: Tensor<2>, p: f64, noise: Option<&mut Rng>) -> Tensor<2> {
    let Some(rng) = noise.filter(|_| dropout_active(p, true)) else {
        return x;
    };
    let [b, c] = x.dims();
    let scale = (1.0 / (1.0 - p)) as f32;
    let mask: Vec<f32> = (0..b * c)
        .map(|_| {
            if uniform(rng, 0.0, 1.0) < p {
                0.0
            } else {
                scale
            }
        })
        .collect();
    let mask = Tensor::<2>::from_data(TensorData::new(mask, [b, c]), &x.device());
    x * mask
}
