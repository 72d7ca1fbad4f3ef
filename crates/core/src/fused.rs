//! Ops recorded for autodiff as one node instead of several, with burn-flex's values and
//! gradients bit for bit, through burn 0.22's public extension API (`Tensor::try_into_primitive`
//! to `Autodiff<Flex>`, burn-autodiff's `Backward`).
//!
//! [`tanh`] is `2 sigmoid(2x) - 1` (`nn::tanh`'s formula): unfused, autodiff records four ops
//! and, in the backward, computes the sigmoid a second time from its input (burn-autodiff's
//! sigmoid is "memory bound": it keeps the input, not the output). Here the forward runs the
//! same four burn-flex kernels, the node keeps the sigmoid's output, and the backward runs the
//! unfused chain's backward kernels in the same order on the same values (`x 2`, then
//! `sigmoid_backward`, then `x 2`), so every gradient is the unfused one bit for bit, with one
//! graph node and one `expf` pass fewer per call. On `f32` data each direction is one pass over
//! the elements, the sigmoid's `expf` on vector lanes ([`crate::expf`], the same bits).
//!
//! [`linear`] is burn-autodiff's own linear op (one node) instead of burn-dispatch's
//! decomposition into three recorded ops. [`clipped_surrogate`] is PPO's policy loss as one node
//! instead of nine. [`gaussian_log_prob`], [`gaussian_log_prob_per_group`] and
//! [`gaussian_entropy`] are the diagonal Gaussian's log-density (ten or twelve ops) and entropy
//! (five) as one node each; [`layer_norm`] is burn's LayerNorm (eleven ops) as one;
//! [`softplus`] (six), the critic's [`value_loss`] (four), [`log_softmax`] (five), [`softmax`]
//! (four), [`categorical_entropy`] (five) and a loss's [`add_scaled`] (two) are one each.
//!
//! Tensors on another backend, not on an autodiff device, or under another checkpointing
//! strategy than burn's default take the unfused formula.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, NodeGuard, Ops, OpsKind, unary};
use burn::backend::ops::{ActivationOps, FloatTensorOps, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{
    Autodiff, DispatchAutodiffContext, Flex, GradientCheckpointingStrategy, Scalar,
};
use burn::nn::Linear;
use burn::tensor::{Shape, Tensor, TensorData};

mod attention;
mod chain;
mod gaussian;
mod grouped;
mod layer_norm;
mod linear_act;
mod log_softmax;
mod softplus;
mod stacked;
pub use attention::attention;
pub use chain::chain;
pub use gaussian::{gaussian_entropy, gaussian_log_prob, gaussian_log_prob_per_group};
pub use grouped::{Groups, grouped_linear, grouped_linear_formula};
pub use layer_norm::layer_norm;
pub use linear_act::linear_act;
pub use log_softmax::{categorical_entropy, log_softmax, softmax};
pub use softplus::{Sign, add_scaled, softplus, value_loss};
pub use stacked::stacked_linear;

/// `tanh(x) = 2 sigmoid(2x) - 1`, one recorded op on the autodiff flex device (see the module).
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !default_autodiff(&x) {
        return unfused_tanh(x);
    }
    match x.clone().try_into_primitive::<Autodiff<Flex>>() {
        Ok(t) => Tensor::from_primitive::<Autodiff<Flex>>(tanh_recorded(t)),
        Err(_) => unfused_tanh(x),
    }
}

/// `x W + b` (burn's `Linear::forward`), recorded as one autodiff node on the autodiff flex
/// device.
///
/// `Linear::forward` reaches the backend through burn-dispatch, whose `linear` is the backend
/// trait's default decomposition: on the autodiff device a matrix product, a reshape of the bias
/// and a broadcast add, each a recorded op (and each a backward step). burn-autodiff's own
/// `linear` records one node whose backward runs the same burn-flex kernels (`grad W^T`,
/// `x^T grad`, the bias gradient summed over the rows), so values and gradients are the same bit
/// for bit (`fused_linear_equals_burn_linear_bit_for_bit`). Anywhere else it is
/// `Linear::forward`.
///
/// Only 2-D inputs `[rows, d_in]`: with more dimensions burn-dispatch may run a batched product
/// whose weight gradient sums the batches in another order than burn-autodiff's one product
/// over all rows (a few ULPs apart), so those take `Linear::forward`.
pub fn linear(layer: &Linear, x: Tensor<2>) -> Tensor<2> {
    if !default_autodiff(&x) {
        return layer.forward(x);
    }
    let weight = layer.weight.val().try_into_primitive::<Autodiff<Flex>>();
    let bias = layer
        .bias
        .as_ref()
        .map(|b| b.val().try_into_primitive::<Autodiff<Flex>>())
        .transpose();
    match (
        x.clone().try_into_primitive::<Autodiff<Flex>>(),
        weight,
        bias,
    ) {
        (Ok(x), Ok(w), Ok(b)) => Tensor::from_primitive::<Autodiff<Flex>>(
            <Autodiff<Flex> as ModuleOps<_>>::linear(x, w, b),
        ),
        _ => layer.forward(x),
    }
}

/// PPO's clipped surrogate loss `-mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A))` with
/// `rho = exp(new_logp - old_logp)`, recorded as one autodiff node on the autodiff flex device.
///
/// burn records nine ops here (the difference, `exp`, two products, the clamp's two mask fills,
/// the `min` as a mask-where, the mean and the negation). This node computes the same values
/// element by element (`exp` by [`crate::expf`], the mean by burn-flex's kernel) and its backward
/// the same chain of gradients, zeros of the masks and their signs included, so both are the
/// unfused formula's bit for bit (`fused_surrogate_equals_the_unfused_formula_bit_for_bit`).
/// Returns the loss `[1]` and the diagnostics `approx_kl` and `clipfrac` (constants, `[1]`).
/// `None` where it does not apply: another device or backend, `f32` missing, or `old_logp` or
/// `adv` carrying a gradient.
pub fn clipped_surrogate(
    new_logp: &Tensor<1>,
    old_logp: &Tensor<1>,
    adv: &Tensor<1>,
    clip: f64,
) -> Option<(Tensor<1>, Tensor<1>, Tensor<1>)> {
    if !default_autodiff(new_logp) {
        return None;
    }
    let prim = |t: &Tensor<1>| t.clone().try_into_primitive::<Autodiff<Flex>>().ok();
    let (new, old, adv) = (prim(new_logp)?, prim(old_logp)?, prim(adv)?);
    if old.is_tracked() || adv.is_tracked() {
        return None;
    }
    let (new, node) = new.into_parts();
    let values = |t: &FloatTensor<Flex>| t.as_slice::<f32>().map(<[f32]>::to_vec);
    let (new_v, old_v, adv_v) = (
        values(&new)?,
        values(old.primitive())?,
        values(adv.primitive())?,
    );
    let n = new_v.len();
    if old_v.len() != n || adv_v.len() != n || n == 0 {
        return None;
    }
    let (lo, hi) = ((1.0 - clip) as f32, (1.0 + clip) as f32);
    let log_ratio: Vec<f32> = new_v.iter().zip(&old_v).map(|(a, b)| a - b).collect();
    let mut ratio = log_ratio.clone();
    crate::expf::exp_in_place(&mut ratio);
    let mut masks = Vec::with_capacity(n);
    let objective: Vec<f32> = (0..n)
        .map(|i| {
            let unclipped = ratio[i] * adv_v[i];
            // burn's clamp: clamp_max (mask `> hi`, fill), then clamp_min (mask `< lo`, fill).
            let above = ratio[i] > hi;
            let r = if above { hi } else { ratio[i] };
            let below = r < lo;
            let clipped = (if below { lo } else { r }) * adv_v[i];
            // burn's min_pair: `clipped` where `clipped < unclipped`.
            let take_clipped = clipped < unclipped;
            masks.push(Masks {
                above,
                below,
                take_clipped,
            });
            if take_clipped { clipped } else { unclipped }
        })
        .collect();
    let mean = Flex::float_mean(f32_tensor(objective, Shape::new([n])));
    let loss = Flex::float_neg(mean);
    let state = SurrogateState {
        ratio: ratio.clone(),
        adv: adv_v,
        masks,
    };
    let loss = record(ClippedSurrogate, [node], state, loss);
    // The diagnostics as `sa_ppo::clipped_surrogate` forms them on constants,
    // `mean((rho - 1) - ln rho)` and `mean(|rho - 1| > eps)`, element by element, the means by
    // burn-flex's kernel.
    let clip32 = clip as f32;
    let kl: Vec<f32> = ratio
        .iter()
        .zip(&log_ratio)
        .map(|(r, l)| (r - 1.0) - l)
        .collect();
    let clipped: Vec<f32> = ratio
        .iter()
        .map(|r| if (r - 1.0).abs() > clip32 { 1.0 } else { 0.0 })
        .collect();
    let device = new_logp.device();
    let mean = |v: Vec<f32>| {
        let m = crate::fused::values(Flex::float_mean(f32_tensor(v, Shape::new([n]))));
        crate::nn::constant(Tensor::<1>::from_data(TensorData::new(m, [1]), &device))
    };
    Some((
        Tensor::from_primitive::<Autodiff<Flex>>(loss),
        mean(kl),
        mean(clipped),
    ))
}

/// Which way each sample went through the clamp and the `min`.
#[derive(Debug, Clone, Copy)]
struct Masks {
    above: bool,
    below: bool,
    take_clipped: bool,
}

#[derive(Debug, Clone)]
struct SurrogateState {
    ratio: Vec<f32>,
    adv: Vec<f32>,
    masks: Vec<Masks>,
}

#[derive(Debug)]
struct ClippedSurrogate;

impl Backward<Flex, 1> for ClippedSurrogate {
    type State = SurrogateState;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let SurrogateState { ratio, adv, masks } = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            // The unfused chain's backward, last op first. `neg`, then the mean's
            // `ones * (1 / n)` times the gradient.
            let g = -grad.as_slice::<f32>().map_or(f32::NAN, |g| g[0]);
            let share = 1.0f32 * (1.0 / ratio.len() as f64) as f32;
            let out: Vec<f32> = (0..ratio.len())
                .map(|i| {
                    let m = masks[i];
                    let g_min = share * g;
                    // The mask-where: the taken side gets the gradient, the other a zero.
                    let (g_unclipped, g_clipped) = if m.take_clipped {
                        (0.0, g_min)
                    } else {
                        (g_min, 0.0)
                    };
                    // The clipped product, then the two mask fills (zero where filled).
                    let g = g_clipped * adv[i];
                    let g = if m.below { 0.0 } else { g };
                    let g_from_clip = if m.above { 0.0 } else { g };
                    // rho's two gradients summed, then `exp`'s (times rho), then the difference's
                    // (the gradient itself, into `new_logp`).
                    (g_from_clip + g_unclipped * adv[i]) * ratio[i]
                })
                .collect();
            f32_tensor(out, Shape::new([ratio.len()]))
        });
    }
}

/// Records `out` as one autodiff node of kind `op` over `parents` (burn-autodiff's
/// `prepare ... finish`, as every op here does it), keeping `state` for the backward where a
/// parent takes a gradient.
fn record<Op: Backward<Flex, N>, const N: usize>(
    op: Op,
    parents: [NodeGuard; N],
    state: Op::State,
    out: FloatTensor<Flex>,
) -> AdFloat {
    match op
        .prepare::<NoCheckpointing>(parents)
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(state, out),
        OpsKind::UnTracked(prep) => prep.finish(out),
    }
}

/// On an autodiff device with burn's default strategy (no gradient checkpointing), the one the
/// ops here are recorded under.
fn default_autodiff<const D: usize>(x: &Tensor<D>) -> bool {
    x.clone().into_dispatch().autodiff
        == DispatchAutodiffContext::Enabled(GradientCheckpointingStrategy::Disabled)
}

/// The formula as separate ops (the reference the fused op is tested against).
pub fn unfused_tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    burn::tensor::activation::sigmoid(x.mul_scalar(2.0))
        .mul_scalar(2.0)
        .sub_scalar(1.0)
}

#[derive(Debug)]
struct TanhViaSigmoid;

impl Backward<Flex, 1> for TanhViaSigmoid {
    /// `sigmoid(2x)`, the forward's value.
    type State = FloatTensor<Flex>;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let s = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| tanh_backward(grad, s));
    }
}

/// The tanh's gradient from `grad` and the forward's `s = sigmoid(2x)`: the unfused chain's
/// backward, last op first: `- 1` passes the gradient on, `x 2`, the sigmoid's `g s (1 - s)`
/// (burn-flex's `sigmoid_backward`), `x 2`; on `f32` data one pass.
fn tanh_backward(grad: FloatTensor<Flex>, s: FloatTensor<Flex>) -> FloatTensor<Flex> {
    let same_shape = grad.layout().shape() == s.layout().shape();
    match (same_shape, grad.as_slice::<f32>(), s.as_slice::<f32>()) {
        (true, Some(g), Some(sv)) => {
            let out = g.iter().zip(sv).map(|(g, s)| g * 2.0 * s * (1.0 - s) * 2.0);
            f32_tensor(out.collect(), grad.layout().shape().clone())
        }
        _ => {
            let two = Scalar::new(2.0, &grad.dtype());
            let g = Flex::float_mul_scalar(grad, two);
            let g = Flex::sigmoid_backward(s, g);
            Flex::float_mul_scalar(g, two)
        }
    }
}

type AdFloat = FloatTensor<Autodiff<Flex>>;

fn tanh_recorded(x: AdFloat) -> AdFloat {
    let (x, node) = x.into_parts();
    let (s, out) = tanh_kernels(x);
    record(TanhViaSigmoid, [node], s, out)
}

/// `(sigmoid(2x), 2 sigmoid(2x) - 1)`: on `f32` data one pass each, the sigmoid by
/// [`crate::expf`] (glibc's `expf` bit for bit, on vector lanes); burn-flex's four kernels
/// otherwise. Doubling is exact, and the rest are the same IEEE operations in the same order.
fn tanh_kernels(x: FloatTensor<Flex>) -> (FloatTensor<Flex>, FloatTensor<Flex>) {
    if let Some(v) = x.as_slice::<f32>() {
        let mut s: Vec<f32> = v.iter().map(|v| v * 2.0).collect();
        crate::expf::sigmoid_in_place(&mut s);
        let out = s.iter().map(|s| s * 2.0 - 1.0).collect();
        let shape = x.layout().shape().clone();
        return (f32_tensor(s, shape.clone()), f32_tensor(out, shape));
    }
    let dtype = x.dtype();
    let (two, one) = (Scalar::new(2.0, &dtype), Scalar::new(1.0, &dtype));
    let s = Flex::sigmoid(Flex::float_mul_scalar(x, two));
    let out = Flex::float_sub_scalar(Flex::float_mul_scalar(s.clone(), two), one);
    (s, out)
}

/// A burn-flex tensor's `f32` values (copied out in its logical order).
fn values(t: FloatTensor<Flex>) -> Vec<f32> {
    match t.as_slice::<f32>() {
        Some(v) => v.to_vec(),
        None => t
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap_or_default(),
    }
}

/// burn's `sum_dim` over a kept size-1 column, as the backward of a row sum or row mean runs
/// it on `[rows, 1]`: the same kernel call, so that even the sign of a zero is burn's.
fn sum_kept_column(v: Vec<f32>) -> Vec<f32> {
    let rows = v.len();
    values(Flex::float_sum_dim(f32_tensor(v, Shape::new([rows, 1])), 1))
}

/// The backward of a row-wise quotient `x / d` (`x [B, K]`, one `d` per row) from its
/// gradient `g`, as burn-autodiff's division runs it: `g (1 / d)` into `x`, and
/// `g (-x / (d d))` summed over each row (burn-flex's kernel) into `d`.
fn row_quotient_backward(g: Vec<f32>, x: &[f32], d: &[f32], shape: &Shape) -> (Vec<f32>, Vec<f32>) {
    let k = shape[1];
    let mut g_x = g.clone();
    let mut g_d_full = g;
    for (i, d) in d.iter().enumerate() {
        let (recip, d2) = (1.0 / d, d * d);
        let rows = i * k..(i + 1) * k;
        g_x[rows.clone()].iter_mut().for_each(|g| *g *= recip);
        g_d_full[rows.clone()]
            .iter_mut()
            .zip(&x[rows])
            .for_each(|(g, x)| *g *= -x / d2);
    }
    let g_d = values(Flex::float_sum_dim(f32_tensor(g_d_full, shape.clone()), 1));
    (g_x, g_d)
}

/// A contiguous burn-flex tensor of `values`.
fn f32_tensor(values: Vec<f32>, shape: Shape) -> FloatTensor<Flex> {
    FloatTensor::<Flex>::from_data(TensorData::new(values, shape))
}

/// A tensor's values as bits, for the tests' bit-for-bit comparisons.
#[cfg(test)]
fn bits<const D: usize>(t: Tensor<D>) -> Vec<u32> {
    crate::nn::to_vec(t).iter().map(|x| x.to_bits()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{seeded, standard_normal};
    use burn::tensor::{Device, TensorData};

    fn values(t: &Tensor<2>) -> Vec<f32> {
        crate::nn::to_vec(t.clone())
    }

    /// Guards `nn::tanh`'s speed-up: the fused op must be the four-op formula bit for bit, in
    /// its values and in every gradient that flows through it (here into a weight and an input
    /// used twice, so that gradients accumulate).
    #[test]
    fn fused_tanh_equals_the_unfused_formula_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(7, 0);
        let mut normal = |n: usize, scale: f32| -> Vec<f32> {
            (0..n)
                .map(|_| standard_normal(&mut rng) as f32 * scale)
                .collect()
        };
        let (x_data, w_data) = (normal(64 * 17, 3.0), normal(17 * 64, 0.5));
        let run = |f: fn(Tensor<2>) -> Tensor<2>| {
            let x = Tensor::<2>::from_data(TensorData::new(x_data.clone(), [64, 17]), &device)
                .require_grad();
            let w = Tensor::<2>::from_data(TensorData::new(w_data.clone(), [17, 64]), &device)
                .require_grad();
            assert!(
                default_autodiff(&x) && x.clone().try_into_primitive::<Autodiff<Flex>>().is_ok()
            );
            let h = f(x.clone().matmul(w.clone()));
            let y = f(h.clone() * 1.5) + h.clone();
            let loss = (y.clone() * y.clone()).sum() + f(x.clone()).sum();
            let grads = loss.backward();
            let gx = x.grad(&grads).unwrap();
            let gw = w.grad(&grads).unwrap();
            (values(&y.inner()), values(&gx), values(&gw))
        };
        let (fused, unfused) = (run(tanh), run(unfused_tanh));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fused.0), bits(&unfused.0), "values");
        assert_eq!(bits(&fused.1), bits(&unfused.1), "input gradient");
        assert_eq!(bits(&fused.2), bits(&unfused.2), "weight gradient");
        assert!(fused.1.iter().any(|g| *g != 0.0));
    }

    /// Guards every network's layers: one recorded node instead of burn-dispatch's three, with
    /// the same output and the same gradients into the input, the weight and the bias, bit for
    /// bit (the input used twice, so that its gradients accumulate; one row and many).
    #[test]
    fn fused_linear_equals_burn_linear_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(11, 0);
        let layer = crate::nn::linear(17, 64, crate::nn::Init::TorchDefault, &mut rng, &device);
        let x_data: Vec<f32> = (0..192 * 17)
            .map(|_| standard_normal(&mut rng) as f32)
            .collect();
        let run = |fused: bool, rows: usize| {
            let data = x_data[..rows * 17].to_vec();
            let x =
                Tensor::<2>::from_data(TensorData::new(data, [rows, 17]), &device).require_grad();
            let f = |x: Tensor<2>| {
                if fused {
                    linear(&layer, x)
                } else {
                    layer.forward(x)
                }
            };
            let y = f(x.clone()) * f(x.clone() * 0.5);
            let grads = (y.clone() * y.clone()).sum().backward();
            let gx = x.grad(&grads).unwrap();
            let gw = layer.weight.grad(&grads).unwrap();
            let gb = layer.bias.as_ref().unwrap().grad(&grads).unwrap();
            let v = |t: Tensor<2>| crate::nn::to_vec(t.inner());
            let (gx, gw, gb) = (
                crate::nn::to_vec(gx),
                crate::nn::to_vec(gw),
                crate::nn::to_vec(gb),
            );
            [v(y), gx, gw, gb]
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for rows in [1, 64, 192] {
            let (fused, burn) = (run(true, rows), run(false, rows));
            for (i, name) in ["values", "input", "weight", "bias"].iter().enumerate() {
                assert_eq!(bits(&fused[i]), bits(&burn[i]), "{name} with {rows} rows");
                assert!(
                    fused[i].iter().any(|v| *v != 0.0),
                    "{name} with {rows} rows"
                );
            }
        }
    }

    /// Guards every algorithm's policy loss: the fused surrogate's loss, its diagnostics
    /// (`approx_kl`, `clipfrac`) and its gradient into the new log-probabilities are the
    /// unfused formula's bit for bit, on samples on both sides
    /// of the clip range, at its edges, with both signs of the advantage and zero advantages
    /// (the masks' zeros and their signs), and with `new_logp` used again elsewhere.
    #[test]
    fn fused_surrogate_equals_the_unfused_formula_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(5, 0);
        let n = 203;
        let mut draw = |scale: f32| -> Vec<f32> {
            (0..n)
                .map(|_| standard_normal(&mut rng) as f32 * scale)
                .collect()
        };
        let (x, old) = (draw(0.3), draw(0.5));
        let mut adv = draw(1.0);
        adv[3] = 0.0;
        adv[4] = -0.0;
        let clip = 0.2;
        let run = |fused: bool| {
            let x = Tensor::<1>::from_data(TensorData::new(x.clone(), [n]), &device).require_grad();
            let mut old_v = old.clone();
            // Samples exactly at 1 - eps and 1 + eps, and one exactly at 1.
            let new_v = crate::nn::to_vec(x.clone().inner().mul_scalar(1.5));
            old_v[0] = new_v[0] - ((1.0f64 - clip) as f32).ln();
            old_v[1] = new_v[1] - ((1.0f64 + clip) as f32).ln();
            old_v[2] = new_v[2];
            let old_t = Tensor::<1>::from_data(TensorData::new(old_v, [n]), &device);
            let adv_t = Tensor::<1>::from_data(TensorData::new(adv.clone(), [n]), &device);
            let new_logp = x.clone() * 1.5;
            let (loss, kl, clipfrac) = if fused {
                clipped_surrogate(&new_logp, &old_t, &adv_t, clip)
                    .expect("applies on the autodiff flex device")
            } else {
                let log_ratio = new_logp.clone() - old_t;
                let ratio = log_ratio.clone().exp();
                let clipped = ratio.clone().clamp(1.0 - clip, 1.0 + clip) * adv_t.clone();
                let loss = (ratio.clone() * adv_t).min_pair(clipped).mean().neg();
                let (r, l) = (ratio.detach(), log_ratio.detach());
                let kl = ((r.clone() - 1.0) - l).mean();
                let clipfrac = (r - 1.0).abs().greater_elem(clip).float().mean();
                (loss, kl, clipfrac)
            };
            let total = loss.clone() * 3.0 + (new_logp.clone() * new_logp).sum() * 0.25;
            let grads = total.backward();
            let gx = crate::nn::to_vec(x.grad(&grads).unwrap());
            let v = |t: Tensor<1>| crate::nn::to_vec(t.inner());
            ([v(loss), v(kl), v(clipfrac)].concat(), gx)
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (fused, unfused) = (run(true), run(false));
        assert_eq!(
            bits(&fused.0),
            bits(&unfused.0),
            "loss, approx_kl, clipfrac"
        );
        assert!(
            fused.0[2] > 0.0 && fused.0[2] < 1.0,
            "some samples clipped, some not"
        );
        assert_eq!(bits(&fused.1), bits(&unfused.1), "gradient");
    }

    #[test]
    fn fused_tanh_falls_back_off_the_autodiff_device() {
        let device = Device::flex();
        let x = Tensor::<2>::from_data(
            TensorData::new(vec![-2.0f32, 0.0, 0.5, 9.0], [2, 2]),
            &device,
        );
        assert_eq!(values(&tanh(x.clone())), values(&unfused_tanh(x)));
    }
}
