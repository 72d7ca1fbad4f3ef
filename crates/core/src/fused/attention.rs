//! Single-head attention of queries over a few keys, with the output projection and the
//! residual, recorded as one autodiff node instead of eight:
//!
//! `x + out(softmax((x W_q + b_q) K^T / c) V)`
//!
//! (SA's skill policy, Eq. 11, with `c = sqrt(E)`: the query tokens `x [B, E]` attend over the
//! key and value projections `K, V [M, E]` of the skill context matrix `W_S`.) burn records the query's
//! linear node, the transpose of `K`, the product, the division by `c`, the softmax, the
//! product with `V`, the output's linear node and the residual sum. Here the forward runs the
//! same burn-flex kernels on the same operands ([`super::softmax`]'s values for the softmax),
//! and the backward runs each of those nodes' backward, last first, as burn-autodiff does:
//!
//! - the sum passes `g` to `x` (registered first) and to the output projection;
//! - the output's linear backward (input, weight, bias);
//! - the product `A V`: `g V^T` into `A`, `A^T g` into `V`;
//! - the softmax's backward ([`super::log_softmax`]'s chain);
//! - the division: `g (1 / c)` (burn-autodiff multiplies by the reciprocal);
//! - the product `Q K^T`: `g K` into `Q` (`(K^T)^T`), `Q^T g` into `K^T`, transposed back into
//!   `K`;
//! - the query's linear backward, its input's gradient registered second into `x`.
//!
//! Every intermediate has one consumer, and `x` takes its two gradients in the separate ops'
//! order (the residual's, then the query's). Values and gradients are the separate ops' bit for
//! bit (`fused_attention_equals_the_separate_ops_bit_for_bit`) on one condition: that no tensor
//! outside the node sums three or more gradients from consumers on both sides of it. burn runs
//! the backward by depth, and one node instead of eight makes everything after it shallower,
//! so such a sum could be taken in another order (an ULP apart). In SA's skill policy the
//! query tokens `x` have no other consumer, and `W_S`'s three consumers (the key and value
//! projections, and the context table) all come before the node.

use super::log_softmax::{LogSoftmaxState, softmax_backward, softmax_forward};
use super::{default_autodiff, record};
use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::ops::{FloatTensorOps, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex, Scalar};
use burn::nn::Linear;
use burn::tensor::Tensor;

/// `x + out(softmax(query(x) k^T / scale) v)` for `x [B, E]`, `k, v [M, E]`, and the attention
/// weights `softmax(...)` `[B, M]` as a constant (they take no gradient): one recorded node on
/// the autodiff flex device, bit for bit the separate ops where `x` has no other consumer (see
/// the module). `None` where it does not apply (another device, a layer without a bias, data
/// not `f32`); the caller then runs the separate ops.
pub fn attention(
    x: &Tensor<2>,
    k: &Tensor<2>,
    v: &Tensor<2>,
    query: &Linear,
    out: &Linear,
    scale: f64,
) -> Option<(Tensor<2>, Tensor<2>)> {
    if !default_autodiff(x) {
        return None;
    }
    let prim = |t: Tensor<2>| t.try_into_primitive::<Autodiff<Flex>>().ok();
    let prim1 = |t: Tensor<1>| t.try_into_primitive::<Autodiff<Flex>>().ok();
    let (x, k, v) = (prim(x.clone())?, prim(k.clone())?, prim(v.clone())?);
    let (w_q, b_q) = (
        prim(query.weight.val())?,
        prim1(query.bias.as_ref()?.val())?,
    );
    let (w_o, b_o) = (prim(out.weight.val())?, prim1(out.bias.as_ref()?.val())?);
    let ((x, x_node), (k, k_node), (v, v_node)) = (x.into_parts(), k.into_parts(), v.into_parts());
    let ((w_q, w_q_node), (b_q, b_q_node)) = (w_q.into_parts(), b_q.into_parts());
    let ((w_o, w_o_node), (b_o, b_o_node)) = (w_o.into_parts(), b_o.into_parts());
    let q = <Flex as ModuleOps<Flex>>::linear(x.clone(), w_q.clone(), Some(b_q));
    // `k.transpose()`: burn-autodiff's transpose is its `swap_dims(0, 1)`.
    let k_t = Flex::float_swap_dims(k, 0, 1);
    let scale = Scalar::new(scale, &q.dtype());
    let scores = Flex::float_div_scalar(Flex::float_matmul(q.clone(), k_t.clone()), scale);
    let (a, softmax) = softmax_forward(scores)?;
    let u = Flex::float_matmul(a.clone(), v.clone());
    let o = <Flex as ModuleOps<Flex>>::linear(u.clone(), w_o.clone(), Some(b_o));
    let y = Flex::float_add(x.clone(), o);
    // The weights on the autodiff device without a node: the same buffer, no copy.
    let weights = Tensor::from_inner(Tensor::<2>::from_primitive::<Flex>(a.clone()));
    let state = AttentionState {
        x,
        w_q,
        q,
        k_t,
        scale,
        softmax,
        a,
        v,
        u,
        w_o,
    };
    let parents = [
        x_node, k_node, v_node, w_q_node, b_q_node, w_o_node, b_o_node,
    ];
    let y = record(Attention, parents, state, y);
    Some((Tensor::from_primitive::<Autodiff<Flex>>(y), weights))
}

#[derive(Debug)]
struct Attention;

/// The forward's operands that the backward reads.
#[derive(Debug, Clone)]
struct AttentionState {
    x: FloatTensor<Flex>,
    w_q: FloatTensor<Flex>,
    q: FloatTensor<Flex>,
    k_t: FloatTensor<Flex>,
    scale: Scalar,
    softmax: LogSoftmaxState,
    a: FloatTensor<Flex>,
    v: FloatTensor<Flex>,
    u: FloatTensor<Flex>,
    w_o: FloatTensor<Flex>,
}

impl Backward<Flex, 7> for Attention {
    type State = AttentionState;

    fn backward(self, ops: Ops<Self::State, 7>, grads: &mut Gradients, _: &mut Checkpointer) {
        let s = ops.state;
        let g = grads.consume::<Flex>(&ops.node);
        let [x_p, k_p, v_p, w_q_p, b_q_p, w_o_p, b_o_p] = ops.parents.map(|p| p.map(|p| p.id));
        let mut register = |node: Option<NodeId>, g: FloatTensor<Flex>| {
            if let Some(id) = node {
                grads.register::<Flex>(id, g);
            }
        };
        // The residual sum: `g` into `x` and into the output projection.
        register(x_p, g.clone());
        // Whether anything before the softmax takes a gradient, and anything before the
        // output projection (that, or `V`).
        let before_softmax = [x_p, k_p, w_q_p, b_q_p].iter().any(Option::is_some);
        let before_out = before_softmax || v_p.is_some();
        // The output's linear node: input, weight, bias.
        let g_u =
            before_out.then(|| <Flex as ModuleOps<Flex>>::linear_x_backward(s.w_o, g.clone()));
        if w_o_p.is_some() {
            let g_w_o = <Flex as ModuleOps<Flex>>::linear_weight_backward(s.u, g.clone());
            register(w_o_p, g_w_o);
        }
        register(b_o_p, <Flex as ModuleOps<Flex>>::linear_bias_backward(g));
        let Some(g_u) = g_u else { return };
        // `u = A V`.
        let g_a =
            before_softmax.then(|| Flex::float_matmul(g_u.clone(), Flex::float_transpose(s.v)));
        if v_p.is_some() {
            register(v_p, Flex::float_matmul(Flex::float_transpose(s.a), g_u));
        }
        let Some(g_a) = g_a else { return };
        // The softmax, then the division by the scale.
        let g_scores = softmax_backward(s.softmax, g_a);
        let recip = 1.0 / s.scale.elem::<f32>();
        let g_s = Flex::float_mul_scalar(g_scores, recip.into());
        // `Q K^T`, then the transpose back into `K`.
        let g_q = Flex::float_matmul(g_s.clone(), Flex::float_transpose(s.k_t));
        if k_p.is_some() {
            let g_k_t = Flex::float_matmul(Flex::float_transpose(s.q), g_s);
            register(k_p, Flex::float_swap_dims(g_k_t, 1, 0));
        }
        // The query's linear node: input (into `x`, second), weight, bias.
        if x_p.is_some() {
            let g_x = <Flex as ModuleOps<Flex>>::linear_x_backward(s.w_q, g_q.clone());
            register(x_p, g_x);
        }
        if w_q_p.is_some() {
            let g_w_q = <Flex as ModuleOps<Flex>>::linear_weight_backward(s.x, g_q.clone());
            register(w_q_p, g_w_q);
        }
        register(b_q_p, <Flex as ModuleOps<Flex>>::linear_bias_backward(g_q));
    }
}

#[cfg(test)]
mod tests {
    use super::super::bits;
    use super::*;
    use crate::nn::{Init, linear};
    use crate::rng::{seeded, standard_normal};
    use burn::module::Module;
    use burn::tensor::{Device, TensorData};

    /// The separate ops, as SA's skill policy recorded them before this node: the output and
    /// the attention weights.
    fn separate(
        x: Tensor<2>,
        (k, v): (Tensor<2>, Tensor<2>),
        query: &Linear,
        out: &Linear,
        c: f64,
    ) -> (Tensor<2>, Tensor<2>) {
        let q = super::super::linear(query, x.clone());
        let a = super::super::softmax(q.matmul(k.transpose()).div_scalar(c));
        (x + super::super::linear(out, a.clone().matmul(v)), a)
    }

    /// Guards SA's skill policy (Eq. 11): the node's output, its attention weights, and the
    /// gradients of the queries, the keys, the values and both layers' weights and biases equal
    /// the separate ops' bit for bit, at one and at 64 rows, with 4 and 64 keys, with the keys
    /// and values from one tracked matrix (as `W_S` feeds both), with the keys or the values
    /// untracked, and with the layers frozen (their gradients stay absent).
    #[test]
    fn fused_attention_equals_the_separate_ops_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(29, 0);
        // (rows, M, E, W tracked, the keys tracked, the query and output layers tracked)
        for (rows, m, e, w_tracked, key_tracked, layers_tracked) in [
            (1, 4, 40, true, true, true),
            (64, 4, 40, true, true, true),
            (64, 64, 40, true, true, true),
            // The values tracked, the keys not.
            (7, 5, 6, true, false, true),
            // The keys tracked (through their layer), the values not.
            (7, 5, 6, false, true, true),
            (7, 5, 6, true, true, false),
            (3, 2, 5, false, false, false),
        ] {
            let mut randn = |n: usize, shape: [usize; 2]| {
                let v: Vec<f32> = (0..n).map(|_| standard_normal(&mut rng) as f32).collect();
                TensorData::new(v, shape)
            };
            let x_data = randn(rows * e, [rows, e]);
            let w_data = randn(m * e, [m, e]);
            let seed = 100 + rows as u64 + m as u64;
            let init = Init::Orthogonal { gain: 1.0 };
            let mut layer_rng = seeded(seed, 1);
            let mut query = linear(e, e, init, &mut layer_rng, &device);
            let mut out = linear(e, e, init, &mut layer_rng, &device);
            let mut key = linear(e, e, init, &mut layer_rng, &device);
            if !key_tracked {
                key = key.no_grad();
            }
            // Non-zero biases, so that a bias taken for another would show.
            let bias = |n: usize, s: f32| {
                let v: Vec<f32> = (0..n).map(|i| s * (i as f32 - 2.5)).collect();
                burn::module::Param::from_data(TensorData::new(v, [n]), &device)
            };
            query.bias = Some(bias(e, 0.01));
            out.bias = Some(bias(e, -0.02));
            if !layers_tracked {
                query = query.no_grad();
                out = out.no_grad();
            }
            let c = (e as f64).sqrt();
            let mut results = Vec::new();
            for fused in [false, true] {
                let x = Tensor::<2>::from_data(x_data.clone(), &device).require_grad();
                let w = Tensor::<2>::from_data(w_data.clone(), &device);
                let w = if w_tracked { w.require_grad() } else { w };
                // `W` feeds both the keys and the values, as `W_S` does; untracked keys take
                // a frozen layer of a detached `W`.
                let k = match key_tracked {
                    true => super::super::linear(&key, w.clone()),
                    false => super::super::linear(&key, w.clone().detach()),
                };
                let v = w.clone().mul_scalar(-1.5);
                let (y, weights) = match fused {
                    true => attention(&x, &k, &v, &query, &out, c).expect("applies here"),
                    false => separate(x.clone(), (k, v), &query, &out, c),
                };
                // A loss that weighs every element differently.
                let n = (rows * e) as f32;
                let loss_weight: Vec<f32> = (0..rows * e).map(|i| (i as f32 / n).sin()).collect();
                let loss_weight =
                    Tensor::<2>::from_data(TensorData::new(loss_weight, [rows, e]), &device);
                let grads = (y.clone() * loss_weight).sum().backward();
                let grad = |t: Option<Tensor<2>>| t.map(bits);
                let grad1 = |t: Option<Tensor<1>>| t.map(bits);
                let weight = |layer: &Linear| grad(layer.weight.val().grad(&grads));
                let bias = |layer: &Linear| grad1(layer.bias.as_ref()?.val().grad(&grads));
                // Each compared value by name, with whether it must be present.
                results.push([
                    ("output", Some(bits(y)), true),
                    ("attention weights", Some(bits(weights)), true),
                    ("gradient of x", grad(x.grad(&grads)), true),
                    ("gradient of W", grad(w.grad(&grads)), w_tracked),
                    (
                        "gradient of the query weight",
                        weight(&query),
                        layers_tracked,
                    ),
                    ("gradient of the query bias", bias(&query), layers_tracked),
                    (
                        "gradient of the output weight",
                        weight(&out),
                        layers_tracked,
                    ),
                    ("gradient of the output bias", bias(&out), layers_tracked),
                    ("gradient of the key weight", weight(&key), key_tracked),
                    ("gradient of the key bias", bias(&key), key_tracked),
                ]);
            }
            let case = format!(
                "rows {rows}, M {m}, E {e}, W {w_tracked}, key {key_tracked}, \
                 layers {layers_tracked}"
            );
            for ((name, separate, present), (_, fused, _)) in results[0].iter().zip(&results[1]) {
                assert_eq!(separate.is_some(), *present, "{case}: {name}: present");
                assert_eq!(separate, fused, "{case}: {name}");
            }
        }
    }
}
