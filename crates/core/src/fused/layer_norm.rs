//! LayerNorm over the last dimension of `[B, E]`, recorded as one autodiff node.
//!
//! burn-autodiff has no `layer_norm` of its own, so on the autodiff device burn records the
//! backend trait's default formula, eleven ops: the mean over the row, the centring, its square,
//! the variance as a second mean, `+ eps`, the square root, the quotient, the reshape of
//! `gamma`, the product with it, the reshape of `beta` and the sum with it. Here the forward
//! computes the same values (the two means by burn-flex's `mean_dim` kernel, the rest element by
//! element) and the backward walks the unfused chain's gradients in its order:
//!
//! - the sum's: the gradient into the scaled values, and its sum over the rows into `beta`;
//! - the product's: `g gamma` into the normalised values, `sum_rows(g n)` into `gamma`;
//! - the quotient's: `g (1 / sigma)` into the centred values, and
//!   `sum_cols(g (-c / (sigma sigma)))` into `sigma`;
//! - the square root's `g (v^-1/2 / 2)` (`powf`, as burn-flex computes it), `+ eps`'s identity;
//! - the variance's `(1 / E) sum(g)`, then the square's two halves `g c`, each added in turn to
//!   the centred values' gradient (`m + (m + g_c)`, the order burn registers them);
//! - the centring's: the gradient into `x`, and `sum_cols(-g)` into the mean, whose own
//!   backward is `(1 / E) sum(g)` into `x` again.
//!
//! So the output and the gradients into `x`, `gamma` and `beta` are the unfused formula's bit
//! for bit (`fused_layer_norm_equals_burn_layer_norm_bit_for_bit`).

use super::{
    AdFloat, default_autodiff, f32_tensor, record, row_quotient_backward, sum_kept_column, values,
};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::ops::FloatTensorOps;
use burn::backend::{Autodiff, Flex};
use burn::nn::LayerNorm;
use burn::tensor::{Shape, Tensor};

/// `LayerNorm::forward` on `x [B, E]` with the module's `epsilon` (burn keeps it private, so the
/// caller passes the value it built the module with), one recorded node on the autodiff flex
/// device; `LayerNorm::forward` anywhere else, and for a norm without `beta`.
pub fn layer_norm(norm: &LayerNorm, x: Tensor<2>, epsilon: f64) -> Tensor<2> {
    match layer_norm_recorded(norm, &x, epsilon) {
        Some(out) => Tensor::from_primitive::<Autodiff<Flex>>(out),
        None => norm.forward(x),
    }
}

fn layer_norm_recorded(norm: &LayerNorm, x: &Tensor<2>, epsilon: f64) -> Option<AdFloat> {
    if !default_autodiff(x) {
        return None;
    }
    let [b, e] = x.dims();
    let gamma = norm.gamma.val();
    let beta = norm.beta.as_ref()?.val();
    if gamma.dims() != [e] || beta.dims() != [e] || b == 0 || e == 0 {
        return None;
    }
    let prim = |t: Tensor<1>| t.try_into_primitive::<Autodiff<Flex>>().ok();
    let (x_p, x_node) = x
        .clone()
        .try_into_primitive::<Autodiff<Flex>>()
        .ok()?
        .into_parts();
    let (gamma_p, gamma_node) = prim(gamma)?.into_parts();
    let (beta_p, beta_node) = prim(beta)?.into_parts();
    let gamma_v = gamma_p.as_slice::<f32>()?.to_vec();
    let beta_v = beta_p.as_slice::<f32>()?;
    let shape = Shape::new([b, e]);
    let xs = x_p.as_slice::<f32>()?;
    if xs.len() != b * e {
        return None;
    }
    let mean = values(Flex::float_mean_dim(x_p.clone(), 1));
    // Row by row (no index arithmetic per element: these loops are the node's whole cost).
    let mut c = xs.to_vec();
    for (row, m) in c.chunks_exact_mut(e).zip(&mean) {
        row.iter_mut().for_each(|x| *x -= m);
    }
    let sq: Vec<f32> = c.iter().map(|c| c * c).collect();
    let var = values(Flex::float_mean_dim(f32_tensor(sq, shape.clone()), 1));
    let eps = epsilon as f32;
    let v: Vec<f32> = var.iter().map(|var| var + eps).collect();
    let sigma: Vec<f32> = v.iter().map(|v| v.sqrt()).collect();
    let mut n = c.clone();
    for (row, s) in n.chunks_exact_mut(e).zip(&sigma) {
        row.iter_mut().for_each(|c| *c /= s);
    }
    let mut out = n.clone();
    for row in out.chunks_exact_mut(e) {
        for ((y, g), b) in row.iter_mut().zip(&gamma_v).zip(beta_v) {
            *y = *y * g + b;
        }
    }
    let state = LayerNormState {
        c,
        n,
        v,
        sigma,
        gamma: gamma_v,
        shape,
    };
    let out = f32_tensor(out, Shape::new([b, e]));
    Some(record(
        LayerNormNode,
        [x_node, gamma_node, beta_node],
        state,
        out,
    ))
}

#[derive(Debug, Clone)]
struct LayerNormState {
    /// The centred values `c = x - mean` and the normalised `n = c / sigma`, `[B, E]`.
    c: Vec<f32>,
    n: Vec<f32>,
    /// Per row: `v = var + eps` and `sigma = sqrt(v)`.
    v: Vec<f32>,
    sigma: Vec<f32>,
    gamma: Vec<f32>,
    shape: Shape,
}

#[derive(Debug)]
struct LayerNormNode;

impl Backward<Flex, 3> for LayerNormNode {
    type State = LayerNormState;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let LayerNormState {
            c,
            n,
            v,
            sigma,
            gamma,
            shape,
        } = ops.state;
        let (b, e) = (shape[0], shape[1]);
        let grad = grads.consume::<Flex>(&ops.node);
        let g = values(grad);
        // The sum with `beta`: `g` passes to the scaled values; `beta` gets its column sums.
        let g_beta = Flex::float_sum_dim(f32_tensor(g.clone(), shape.clone()), 0);
        // The product with `gamma`: `g gamma` into the normalised values, `g n` into `gamma`.
        let mut g_n = g.clone();
        for row in g_n.chunks_exact_mut(e) {
            row.iter_mut()
                .zip(&gamma)
                .for_each(|(g, gamma)| *g *= gamma);
        }
        let g_gamma_full: Vec<f32> = g.iter().zip(&n).map(|(g, n)| g * n).collect();
        let g_gamma = Flex::float_sum_dim(f32_tensor(g_gamma_full, shape.clone()), 0);
        // The quotient `c / sigma`: `g (1 / sigma)` into `c`, `g (-c / (sigma sigma))` into
        // `sigma`, summed over the row.
        let (mut g_c, g_sigma) = row_quotient_backward(g_n, &c, &sigma, &shape);
        // The square root: `g (v^-1/2 / 2)`, burn-flex's `powf` with the exponent at run time;
        // `+ eps` passes it on.
        let minus_half = std::hint::black_box(-0.5f32);
        let g_v: Vec<f32> = (0..b)
            .map(|i| g_sigma[i] * (v[i].powf(minus_half) / 2.0))
            .collect();
        // The variance, a mean over the row: `(1 / E) sum(g)` (the sum over the kept size-1
        // column by burn-flex's kernel).
        let share = (1.0 / e as f64) as f32;
        let g_var = sum_kept_column(g_v);
        // The square `c c`: two halves `g c`, each added to the centred values' gradient in
        // turn (`m + (m + g_c)`).
        for ((row, c_row), g_var) in g_c.chunks_exact_mut(e).zip(c.chunks_exact(e)).zip(&g_var) {
            let g_sq = share * g_var;
            for (g, c) in row.iter_mut().zip(c_row) {
                let m = g_sq * c;
                *g = m + (m + *g);
            }
        }
        // The centring `x - mean`: `g` into `x`, `sum_cols(-g)` into the mean, and the mean's
        // `(1 / E) sum(g)` into `x` again.
        let neg: Vec<f32> = g_c.iter().map(|g| -g).collect();
        let g_mean = values(Flex::float_sum_dim(f32_tensor(neg, shape.clone()), 1));
        let g_mean = sum_kept_column(g_mean);
        let mut g_x = g_c;
        for (row, g_mean) in g_x.chunks_exact_mut(e).zip(&g_mean) {
            let from_mean = share * g_mean;
            row.iter_mut().for_each(|g| *g = from_mean + *g);
        }
        let [x_parent, gamma_parent, beta_parent] = ops.parents;
        if let Some(node) = x_parent {
            grads.register::<Flex>(node.id, f32_tensor(g_x, shape.clone()));
        }
        if let Some(node) = gamma_parent {
            grads.register::<Flex>(node.id, Flex::float_reshape(g_gamma, Shape::new([e])));
        }
        if let Some(node) = beta_parent {
            grads.register::<Flex>(node.id, Flex::float_reshape(g_beta, Shape::new([e])));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::bits;
    use super::*;
    use crate::rng::{seeded, standard_normal};
    use burn::module::Param;
    use burn::nn::LayerNormConfig;
    use burn::tensor::{Device, TensorData};

    /// Guards SA's skill policy: the fused LayerNorm is burn's bit for bit, in its output and in
    /// the gradients into the input's weights, `gamma` and `beta`, for one row and many, with
    /// `gamma` and `beta` away from their initial ones and zeros, and a row of equal values
    /// (zero variance, where only `eps` keeps the root positive). The input has no other
    /// consumer, as at every LayerNorm in the skill policy: with one, the order in which burn
    /// adds the input's gradients changes with the graph's depths (a first version of this test
    /// used the input again and its gradient moved by an ULP).
    #[test]
    fn fused_layer_norm_equals_burn_layer_norm_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(17, 0);
        let mut draw = |n: usize, scale: f32| -> Vec<f32> {
            (0..n)
                .map(|_| standard_normal(&mut rng) as f32 * scale)
                .collect()
        };
        let (e, s) = (40, 9);
        let (x, w, gamma, beta, up) = (
            draw(64 * s, 1.0),
            draw(s * e, 0.6),
            draw(e, 0.5),
            draw(e, 0.3),
            draw(64 * e, 1.0),
        );
        let config = LayerNormConfig::new(e);
        let run = |fused: bool, b: usize| {
            let mut norm = config.init(&device);
            norm.gamma = Param::from_data(
                TensorData::new(gamma.iter().map(|g| 1.0 + g).collect::<Vec<_>>(), [e]),
                &device,
            );
            norm.beta = Some(Param::from_data(
                TensorData::new(beta.clone(), [e]),
                &device,
            ));
            let mut xs = x[..b * s].to_vec();
            if b > 3 {
                xs[2 * s..3 * s].iter_mut().for_each(|v| *v = 0.0);
            }
            let x = Tensor::<2>::from_data(TensorData::new(xs, [b, s]), &device).require_grad();
            let w =
                Tensor::<2>::from_data(TensorData::new(w.clone(), [s, e]), &device).require_grad();
            let pre = x.clone().matmul(w.clone());
            let y = if fused {
                layer_norm(&norm, pre.clone(), config.epsilon)
            } else {
                norm.forward(pre.clone())
            };
            let weights =
                Tensor::<2>::from_data(TensorData::new(up[..b * e].to_vec(), [b, e]), &device);
            let loss = (y.clone() * weights).sum() + (w.clone() * w.clone()).sum().mul_scalar(0.05);
            let grads = loss.backward();
            let gx = x.grad(&grads).expect("x has a gradient");
            let gw = w.grad(&grads).expect("w has a gradient");
            let gg = norm.gamma.grad(&grads).expect("gamma has a gradient");
            let gb = norm
                .beta
                .as_ref()
                .and_then(|p| p.grad(&grads))
                .expect("beta has a gradient");
            [
                bits(y.inner()),
                bits(gx),
                bits(gw),
                bits(gg.reshape([1, e])),
                bits(gb.reshape([1, e])),
            ]
        };
        for b in [64, 7, 1] {
            let (fused, burn) = (run(true, b), run(false, b));
            for (i, name) in ["values", "input", "weights", "gamma", "beta"]
                .iter()
                .enumerate()
            {
                assert_eq!(fused[i], burn[i], "{name} with {b} rows");
                assert!(fused[i].iter().any(|v| *v != 0), "{name} all zero");
            }
        }
    }
}
