//! `log_softmax` and `softmax` over the rows of `[B, K]`, each recorded as one autodiff node.
//!
//! burn records the backend trait's default formulas after the detached row maximum:
//! log-softmax as five ops (the shift `x - max`, `exp`, the row sums, `ln`, and
//! `shifted - ln(sum)`), softmax as four (the shift, `exp`, the row sums, the quotient). Here the
//! forwards compute the same values (the maximum and the sums by burn-flex's kernels, `exp` and
//! `ln` the C library's, as burn-flex calls them) and the backwards walk the unfused chains'
//! gradients in order. Log-softmax: `sum_cols(-g)` into the log-sum, `g (1 / sum)` through `ln`,
//! the sum's broadcast, `g e` through `exp`, added to the shift's own gradient `g` as burn
//! registers them (`g e + g`). Softmax: the quotient's `g (1 / sum)` into `e` and
//! `sum_cols(g (-e / (sum sum)))` into the sum, the sum's broadcast added to the first
//! (`s + g / sum`), then `exp`'s `g e`. So values and gradients are the unfused formulas' bit for
//! bit (`fused_log_softmax_equals_burns_bit_for_bit`, `fused_softmax_equals_burns_bit_for_bit`).

use super::{
    AdFloat, default_autodiff, f32_tensor, record, row_quotient_backward, sum_kept_column, values,
};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, NodeGuard, Ops, unary};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::tensor::{Shape, Tensor};

/// `burn::tensor::activation::log_softmax(x, 1)` for `x [B, K]`: one recorded node on the
/// autodiff flex device, burn's function anywhere else.
pub fn log_softmax(x: Tensor<2>) -> Tensor<2> {
    match log_softmax_recorded(&x) {
        Some(out) => Tensor::from_primitive::<Autodiff<Flex>>(out),
        None => burn::tensor::activation::log_softmax(x, 1),
    }
}

fn log_softmax_recorded(x: &Tensor<2>) -> Option<AdFloat> {
    let (node, shifted, state) = shifted_exp(x)?;
    let k = state.shape[1];
    let mut out = shifted;
    for (row, s) in out.chunks_exact_mut(k).zip(&state.sums) {
        let lse = s.ln();
        row.iter_mut().for_each(|x| *x -= lse);
    }
    let out = f32_tensor(out, state.shape.clone());
    Some(record(LogSoftmax, [node], state, out))
}

/// Both formulas' first steps on the autodiff flex device: the shift `x - max` (the detached
/// row maximum by burn-flex's kernel), its `exp` and their row sums (burn-flex's kernel), with
/// `x`'s node. `None` off that device, for an empty `x` or one not `f32`.
fn shifted_exp(x: &Tensor<2>) -> Option<(NodeGuard, Vec<f32>, LogSoftmaxState)> {
    if !default_autodiff(x) {
        return None;
    }
    let (x_p, node) = x
        .clone()
        .try_into_primitive::<Autodiff<Flex>>()
        .ok()?
        .into_parts();
    let (shifted, state) = shifted_exp_values(x_p)?;
    Some((node, shifted, state))
}

/// [`shifted_exp`]'s values on a burn-flex tensor `[B, K]`: the shift, its `exp` and their row
/// sums. `None` for an empty `x` or one not `f32`.
fn shifted_exp_values(x_p: FloatTensor<Flex>) -> Option<(Vec<f32>, LogSoftmaxState)> {
    let shape = x_p.layout().shape().clone();
    if shape.num_dims() != 2 || shape[0] == 0 || shape[1] == 0 {
        return None;
    }
    let k = shape[1];
    let mut shifted = x_p.as_slice::<f32>()?.to_vec();
    let max = values(Flex::float_max_dim(x_p, 1));
    for (row, m) in shifted.chunks_exact_mut(k).zip(&max) {
        row.iter_mut().for_each(|x| *x -= m);
    }
    let mut e = shifted.clone();
    crate::expf::exp_in_place(&mut e); // f32::exp's values, on vector lanes
    let sums = values(Flex::float_sum_dim(f32_tensor(e.clone(), shape.clone()), 1));
    Some((shifted, LogSoftmaxState { e, sums, shape }))
}

#[derive(Debug, Clone)]
pub(super) struct LogSoftmaxState {
    /// `exp(x - max)`, `[B, K]`, and its row sums.
    e: Vec<f32>,
    sums: Vec<f32>,
    shape: Shape,
}

#[derive(Debug)]
struct LogSoftmax;

impl Backward<Flex, 1> for LogSoftmax {
    type State = LogSoftmaxState;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let LogSoftmaxState { e, sums, shape } = ops.state;
        let k = shape[1];
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            let g = values(grad);
            // `shifted - lse`: `g` into the shift, `sum_cols(-g)` into the log-sum.
            let neg: Vec<f32> = g.iter().map(|g| -g).collect();
            let g_lse = values(Flex::float_sum_dim(f32_tensor(neg, shape.clone()), 1));
            // `ln`: `g (1 / sum)`; the sum's backward: `ones * sum_dim(g)` over the kept column.
            let g_sum: Vec<f32> = g_lse
                .iter()
                .zip(&sums)
                .map(|(g, s)| g * (1.0 / s))
                .collect();
            let g_sum = sum_kept_column(g_sum);
            // `exp`: `g e`, added to the shift's gradient `g` (registered first), then the shift
            // passes it to `x`.
            let mut out = g;
            for ((row, e_row), g_sum) in out.chunks_exact_mut(k).zip(e.chunks_exact(k)).zip(&g_sum)
            {
                for (g, e) in row.iter_mut().zip(e_row) {
                    *g = g_sum * e + *g;
                }
            }
            f32_tensor(out, shape)
        });
    }
}

/// `burn::tensor::activation::softmax(x, 1)` for `x [B, K]`: one recorded node on the
/// autodiff flex device, burn's function anywhere else.
pub fn softmax(x: Tensor<2>) -> Tensor<2> {
    match softmax_recorded(&x) {
        Some(out) => Tensor::from_primitive::<Autodiff<Flex>>(out),
        None => burn::tensor::activation::softmax(x, 1),
    }
}

fn softmax_recorded(x: &Tensor<2>) -> Option<AdFloat> {
    let (node, _, state) = shifted_exp(x)?;
    let out = softmax_values(&state);
    Some(record(Softmax, [node], state, out))
}

/// Softmax over the rows of a burn-flex tensor `[B, K]`: its values and what
/// [`softmax_backward`] reads (for ops that run a softmax inside their own node).
pub(super) fn softmax_forward(
    x: FloatTensor<Flex>,
) -> Option<(FloatTensor<Flex>, LogSoftmaxState)> {
    let (_, state) = shifted_exp_values(x)?;
    Some((softmax_values(&state), state))
}

/// `e / sum`, row by row.
fn softmax_values(state: &LogSoftmaxState) -> FloatTensor<Flex> {
    let k = state.shape[1];
    let mut out = state.e.clone();
    for (row, s) in out.chunks_exact_mut(k).zip(&state.sums) {
        row.iter_mut().for_each(|e| *e /= s);
    }
    f32_tensor(out, state.shape.clone())
}

#[derive(Debug)]
struct Softmax;

impl Backward<Flex, 1> for Softmax {
    /// `exp(x - max)` and its row sums.
    type State = LogSoftmaxState;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let state = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            softmax_backward(state, grad)
        });
    }
}

/// The softmax's gradient from `grad` (see the module: the unfused chain's, in its order).
pub(super) fn softmax_backward(
    state: LogSoftmaxState,
    grad: FloatTensor<Flex>,
) -> FloatTensor<Flex> {
    let LogSoftmaxState { e, sums, shape } = state;
    let k = shape[1];
    let g = values(grad);
    // The quotient `e / sum`: `g (1 / sum)` into `e` (registered first), and
    // `g (-e / (sum sum))` summed over the row into the sum.
    let (mut g_e, g_sum) = row_quotient_backward(g, &e, &sums, &shape);
    // The sum's backward: `ones * sum_dim(g)` over the kept column, added to `e`'s first
    // gradient; then `exp`'s `g e`, and the shift passes it to `x`.
    let g_sum = sum_kept_column(g_sum);
    for ((row, e_row), s) in g_e.chunks_exact_mut(k).zip(e.chunks_exact(k)).zip(&g_sum) {
        for (g, e) in row.iter_mut().zip(e_row) {
            *g = (s + *g) * e;
        }
    }
    f32_tensor(g_e, shape)
}

/// The entropy `-sum_k p_k ln p_k` of each row of normalised log-probabilities `[B, K]`
/// (`CategoricalTensor::entropy`'s formula, five recorded ops: `exp`, the product, the row
/// sums, a reshape, the negation): `[B]`, one recorded node. Its backward registers the
/// gradient of `ln p` as burn adds its two parts (`g ln p p + g p`: the product's half first).
pub fn categorical_entropy(log_probs: &Tensor<2>) -> Option<Tensor<1>> {
    if !default_autodiff(log_probs) {
        return None;
    }
    let [b, k] = log_probs.dims();
    if b == 0 || k == 0 {
        return None;
    }
    let (lp_p, node) = log_probs
        .clone()
        .try_into_primitive::<Autodiff<Flex>>()
        .ok()?
        .into_parts();
    let lp = lp_p.as_slice::<f32>()?.to_vec();
    let shape = Shape::new([b, k]);
    let mut p = lp.clone();
    crate::expf::exp_in_place(&mut p); // f32::exp's values, on vector lanes
    let h: Vec<f32> = p.iter().zip(&lp).map(|(p, l)| p * l).collect();
    let sums = values(Flex::float_sum_dim(f32_tensor(h, shape.clone()), 1));
    let out = f32_tensor(sums.iter().map(|s| -s).collect(), Shape::new([b]));
    let state = EntropyState { lp, p, shape };
    let out = record(CategoricalEntropy, [node], state, out);
    Some(Tensor::from_primitive::<Autodiff<Flex>>(out))
}

#[derive(Debug, Clone)]
struct EntropyState {
    /// `ln p` and `p`, `[B, K]`.
    lp: Vec<f32>,
    p: Vec<f32>,
    shape: Shape,
}

#[derive(Debug)]
struct CategoricalEntropy;

impl Backward<Flex, 1> for CategoricalEntropy {
    type State = EntropyState;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let EntropyState { lp, p, shape } = ops.state;
        let k = shape[1];
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            // The negation, the reshape, then the row sum's `ones * sum_dim(g)` over the kept
            // column.
            let neg: Vec<f32> = values(grad).iter().map(|g| -g).collect();
            let g = sum_kept_column(neg);
            // The product `p ln p`: `g ln p` into `p`, then `exp`'s `g p`; `g p` into `ln p`
            // (registered first); the two added.
            let mut out = Vec::with_capacity(lp.len());
            for ((lp_row, p_row), g) in lp.chunks_exact(k).zip(p.chunks_exact(k)).zip(&g) {
                for (l, p) in lp_row.iter().zip(p_row) {
                    out.push((g * l) * p + g * p);
                }
            }
            f32_tensor(out, shape)
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::bits;
    use super::*;
    use crate::rng::{seeded, standard_normal};
    use burn::tensor::{Device, TensorData};

    /// Guards every categorical policy (SA's skill policy, a discrete PPO, the option
    /// baselines' masters): the fused log-softmax is burn's bit for bit, in its values and in
    /// the gradient into its input, with the output used three times (as a log-probability
    /// gathered, and twice in an entropy), rows with ties and large logits.
    #[test]
    fn fused_log_softmax_equals_burns_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(31, 0);
        let mut x: Vec<f32> = (0..64 * 5)
            .map(|_| standard_normal(&mut rng) as f32 * 3.0)
            .collect();
        x[..5].copy_from_slice(&[1.0, 1.0, 1.0, 1.0, 1.0]);
        x[5..10].copy_from_slice(&[90.0, -90.0, 0.0, 89.5, 90.0]);
        for rows in [1, 2, 64] {
            let run = |fused: bool| {
                let p = Tensor::<2>::from_data(
                    TensorData::new(x[..rows * 5].to_vec(), [rows, 5]),
                    &device,
                )
                .require_grad();
                let h = p.clone() * 1.5;
                let lp = if fused {
                    log_softmax(h)
                } else {
                    burn::tensor::activation::log_softmax(h, 1)
                };
                let idx = Tensor::<2, burn::tensor::Int>::from_data(
                    TensorData::new(
                        (0..rows as i64).map(|i| i % 5).collect::<Vec<_>>(),
                        [rows, 1],
                    ),
                    &device,
                );
                let picked = lp.clone().gather(1, idx).sum();
                let entropy = (lp.clone().exp() * lp.clone()).sum().neg();
                let grads = (picked * 0.7 + entropy * 0.01).backward();
                (
                    bits(lp.inner()),
                    bits(p.grad(&grads).expect("p has a gradient")),
                )
            };
            let (fused, burn) = (run(true), run(false));
            assert_eq!(fused.0, burn.0, "values, {rows} rows");
            assert_eq!(fused.1, burn.1, "gradient, {rows} rows");
        }
    }

    /// Guards the skill policy's attention (Eq. 11): the fused softmax is burn's bit for bit, in
    /// its values and in the gradient into its input, with ties and large logits, the output
    /// used twice.
    #[test]
    fn fused_softmax_equals_burns_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(37, 0);
        let mut x: Vec<f32> = (0..64 * 5)
            .map(|_| standard_normal(&mut rng) as f32 * 3.0)
            .collect();
        x[..5].copy_from_slice(&[1.0, 1.0, 1.0, 1.0, 1.0]);
        x[5..10].copy_from_slice(&[90.0, -90.0, 0.0, 89.5, 90.0]);
        let w: Vec<f32> = (0..5 * 7)
            .map(|_| standard_normal(&mut rng) as f32)
            .collect();
        for rows in [1, 2, 64] {
            let run = |fused: bool| {
                let p = Tensor::<2>::from_data(
                    TensorData::new(x[..rows * 5].to_vec(), [rows, 5]),
                    &device,
                )
                .require_grad();
                let h = p.clone() * 1.5;
                let a = if fused {
                    softmax(h)
                } else {
                    burn::tensor::activation::softmax(h, 1)
                };
                let v = Tensor::<2>::from_data(TensorData::new(w.clone(), [5, 7]), &device);
                let y = a.clone().matmul(v);
                let grads = ((y.clone() * y).sum() + a.clone().sum().mul_scalar(0.3)).backward();
                (
                    bits(a.inner()),
                    bits(p.grad(&grads).expect("p has a gradient")),
                )
            };
            let (fused, burn) = (run(true), run(false));
            assert_eq!(fused.0, burn.0, "values, {rows} rows");
            assert_eq!(fused.1, burn.1, "gradient, {rows} rows");
        }
    }

    /// Guards the categorical entropies (SA's skill entropy, a discrete PPO's): the fused
    /// entropy is the five-op formula bit for bit, with the log-probabilities also gathered as
    /// a policy's log-probability is.
    #[test]
    fn fused_categorical_entropy_equals_the_formula_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(41, 0);
        let x: Vec<f32> = (0..64 * 5)
            .map(|_| standard_normal(&mut rng) as f32 * 2.0)
            .collect();
        for rows in [1, 64] {
            let run = |fused: bool| {
                let p = Tensor::<2>::from_data(
                    TensorData::new(x[..rows * 5].to_vec(), [rows, 5]),
                    &device,
                )
                .require_grad();
                let lp = log_softmax(p.clone() * 1.5);
                let h = if fused {
                    categorical_entropy(&lp).expect("applies")
                } else {
                    (lp.clone().exp() * lp.clone())
                        .sum_dim(1)
                        .reshape([rows])
                        .neg()
                };
                let idx = Tensor::<2, burn::tensor::Int>::from_data(
                    TensorData::new(
                        (0..rows as i64).map(|i| i % 5).collect::<Vec<_>>(),
                        [rows, 1],
                    ),
                    &device,
                );
                let picked = lp.gather(1, idx).sum();
                let grads = (picked * 0.7 - h.clone().mean() * 0.01).backward();
                (
                    bits(h.reshape([1, rows]).inner()),
                    bits(p.grad(&grads).expect("p has a gradient")),
                )
            };
            let (fused, formula) = (run(true), run(false));
            assert_eq!(fused.0, formula.0, "values, {rows} rows");
            assert_eq!(fused.1, formula.1, "gradient, {rows} rows");
        }
    }
}
