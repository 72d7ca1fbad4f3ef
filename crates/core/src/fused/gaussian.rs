//! The diagonal Gaussian's log-density and entropy, each recorded as one autodiff node.
//!
//! `log N(a; mu, sigma) = sum_j -((a_j - mu_j) / sigma_j)^2 / 2 - ln sigma_j - ln sqrt(2 pi)`
//! is ten recorded ops as burn builds it from [`DiagGaussianTensor::log_prob`]'s formula (the
//! std's `expand`, the difference, the quotient, the square as a product of the quotient with
//! itself, the `x -1/2`, the `ln`, two subtractions, the sum over the action dimensions and a
//! reshape), the entropy five. Each op pays its graph registration and its own backward step,
//! which at a minibatch's sizes costs several times its arithmetic.
//!
//! Here the forward computes the same IEEE operations element by element, the sums by
//! burn-flex's own `sum_dim` kernel, and the backward walks the unfused chain's gradients in
//! order: the sum's `ones * sum_dim(g)`, the subtraction's negation, `x -1/2`, the product's two
//! halves `g z + g z`, the quotient's `g (1 / sigma)` and `g (-(a - mu) / (sigma sigma))`, the
//! logarithm's `g (1 / sigma)`, the std's two gradients summed, and the `expand`'s sum over the
//! rows by burn-flex's kernel. So values and gradients are the unfused formula's bit for bit
//! (`fused_gaussian_equals_the_unfused_formula_bit_for_bit`).
//!
//! [`DiagGaussianTensor::log_prob`]: crate::distributions::DiagGaussianTensor::log_prob

use super::{AdFloat, default_autodiff, f32_tensor, record, sum_kept_column, values};
use crate::distributions::LN_SQRT_2PI;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::tensor::{Shape, Tensor};

/// `log N(actions; mean, diag(std^2))` summed over the last dimension, for `mean [B, A]`,
/// `std [1, A]` or `[B, A]` and `actions [B, A]` (no gradient): `[B]`, one recorded node.
/// `None` where it does not apply (another device or backend, data that is not contiguous
/// `f32`, `actions` carrying a gradient, shapes other than these).
pub fn gaussian_log_prob(
    mean: &Tensor<2>,
    std: &Tensor<2>,
    actions: &Tensor<2>,
) -> Option<Tensor<1>> {
    let [b, a] = mean.dims();
    let [sb, sa] = std.dims();
    if actions.dims() != [b, a] || sa != a || !(sb == 1 || sb == b) {
        return None;
    }
    let dims = Dims {
        lead: b,
        groups: 1,
        a,
        std_per_row: sb == b && b != 1,
        three_d: false,
        std_shape: Shape::new([sb, a]),
    };
    let out = log_prob_recorded(mean, std, actions, dims)?;
    Some(Tensor::from_primitive::<Autodiff<Flex>>(out))
}

/// [`gaussian_log_prob`] under each of M Gaussians: `mean [B, M, A]`, `std [M, A]` (the same for
/// every row), `actions [B, A]` (no gradient): `[B, M]`, one recorded node instead of the option
/// baselines' twelve (the formula of `log_pi_all`, with the std unsqueezed and both it and the
/// actions expanded to `[B, M, A]`).
pub fn gaussian_log_prob_per_group(
    mean: &Tensor<3>,
    std: &Tensor<2>,
    actions: &Tensor<2>,
) -> Option<Tensor<2>> {
    let [b, m, a] = mean.dims();
    if std.dims() != [m, a] || actions.dims() != [b, a] {
        return None;
    }
    let dims = Dims {
        lead: b,
        groups: m,
        a,
        std_per_row: false,
        three_d: true,
        std_shape: Shape::new([m, a]),
    };
    let out = log_prob_recorded(mean, std, actions, dims)?;
    Some(Tensor::from_primitive::<Autodiff<Flex>>(out))
}

/// The entropy `sum_j 1/2 + ln sqrt(2 pi) + ln sigma_j` of each row's Gaussian, for `std`
/// `[1, A]` or `[B, A]` broadcast to `rows` rows: `[rows]`, one recorded node instead of five.
pub fn gaussian_entropy(std: &Tensor<2>, rows: usize) -> Option<Tensor<1>> {
    let [sb, a] = std.dims();
    if !default_autodiff(std) || !(sb == 1 || sb == rows) || rows == 0 || a == 0 {
        return None;
    }
    let (std_p, node) = std
        .clone()
        .try_into_primitive::<Autodiff<Flex>>()
        .ok()?
        .into_parts();
    let sigma = std_p.as_slice::<f32>()?.to_vec();
    let per_row = sb == rows && rows != 1;
    let c = (0.5 + LN_SQRT_2PI) as f32;
    let ln_sigma: Vec<f32> = sigma.iter().map(|s| s.ln()).collect();
    let h: Vec<f32> = (0..rows)
        .flat_map(|i| {
            let row = if per_row {
                &ln_sigma[i * a..(i + 1) * a]
            } else {
                &ln_sigma[..]
            };
            row.iter().map(|l| l + c)
        })
        .collect();
    let shape = Shape::new([rows, a]);
    let sums = Flex::float_sum_dim(f32_tensor(h, shape.clone()), 1);
    let out = Flex::float_reshape(sums, Shape::new([rows]));
    let state = EntropyState {
        sigma,
        shape,
        per_row,
        std_shape: Shape::new([sb, a]),
    };
    let out = record(Entropy, [node], state, out);
    Some(Tensor::from_primitive::<Autodiff<Flex>>(out))
}

/// The shapes of one call: `lead` rows (B) of `groups` Gaussians (M, 1 for the 2-D form) over
/// `a` action dimensions.
#[derive(Debug, Clone)]
struct Dims {
    lead: usize,
    groups: usize,
    a: usize,
    /// The std has one row per Gaussian (`[B, A]`) rather than one broadcast over the rows.
    std_per_row: bool,
    /// `[B, M, A]` (the per-group form), so that the kernels reduce the shapes burn reduces.
    three_d: bool,
    std_shape: Shape,
}

impl Dims {
    fn full(&self) -> Shape {
        if self.three_d {
            Shape::new([self.lead, self.groups, self.a])
        } else {
            Shape::new([self.lead, self.a])
        }
    }
    fn out(&self) -> Shape {
        if self.three_d {
            Shape::new([self.lead, self.groups])
        } else {
            Shape::new([self.lead])
        }
    }
    /// For each row of the `[B, M, A]` (or `[B, A]`) grid (one Gaussian): where its std row
    /// and its action row start (the actions are broadcast over the groups).
    fn rows(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.lead * self.groups).map(|r| {
            let std = if self.std_per_row { r } else { r % self.groups };
            (std * self.a, (r / self.groups) * self.a)
        })
    }
}

fn log_prob_recorded<const D: usize>(
    mean: &Tensor<D>,
    std: &Tensor<2>,
    actions: &Tensor<2>,
    dims: Dims,
) -> Option<AdFloat> {
    if !default_autodiff(mean) || dims.lead == 0 || dims.groups == 0 || dims.a == 0 {
        return None;
    }
    let mean_p = mean.clone().try_into_primitive::<Autodiff<Flex>>().ok()?;
    let std_p = std.clone().try_into_primitive::<Autodiff<Flex>>().ok()?;
    let act_p = actions
        .clone()
        .try_into_primitive::<Autodiff<Flex>>()
        .ok()?;
    if act_p.is_tracked() {
        return None;
    }
    let (mean_p, mean_node) = mean_p.into_parts();
    let (std_p, std_node) = std_p.into_parts();
    let mu = mean_p.as_slice::<f32>()?;
    let sigma = std_p.as_slice::<f32>()?.to_vec();
    let act = act_p.primitive().as_slice::<f32>()?;
    let n = dims.lead * dims.groups * dims.a;
    if mu.len() != n
        || act.len() != dims.lead * dims.a
        || sigma.len() != dims.std_shape.num_elements()
    {
        return None;
    }
    // `ln sigma` of each element of the expanded std is `ln` of the std's own element.
    let ln_sigma: Vec<f32> = sigma.iter().map(|s| s.ln()).collect();
    let c = LN_SQRT_2PI as f32;
    let mut diff = Vec::with_capacity(n);
    let mut z = Vec::with_capacity(n);
    let a = dims.a;
    let mut lp = Vec::with_capacity(n);
    for ((si, ai), mu) in dims.rows().zip(mu.chunks_exact(a)) {
        let (sigma, ln_sigma, act) = (&sigma[si..si + a], &ln_sigma[si..si + a], &act[ai..ai + a]);
        for j in 0..a {
            let d = act[j] - mu[j];
            let q = d / sigma[j];
            diff.push(d);
            z.push(q);
            lp.push((q * q) * -0.5 - ln_sigma[j] - c);
        }
    }
    let last = if dims.three_d { 2 } else { 1 };
    let sums = Flex::float_sum_dim(f32_tensor(lp, dims.full()), last);
    let out = Flex::float_reshape(sums, dims.out());
    let state = LogProbState {
        diff,
        z,
        sigma,
        dims,
    };
    Some(record(LogProb, [mean_node, std_node], state, out))
}

#[derive(Debug, Clone)]
struct LogProbState {
    /// `a - mu` and `z = (a - mu) / sigma`, per element of the `[B, (M,) A]` grid.
    diff: Vec<f32>,
    z: Vec<f32>,
    /// The std as given (`[1, A]`, `[B, A]` or `[M, A]`).
    sigma: Vec<f32>,
    dims: Dims,
}

#[derive(Debug)]
struct LogProb;

impl Backward<Flex, 2> for LogProb {
    type State = LogProbState;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let LogProbState {
            diff,
            z,
            sigma,
            dims,
        } = ops.state;
        let grad = grads.consume::<Flex>(&ops.node);
        let g = row_gradient(grad);
        // burn-flex's `recip` is the exact quotient `1 / sigma`.
        let recip: Vec<f32> = sigma.iter().map(|s| 1.0 / s).collect();
        let mut g_mean = Vec::with_capacity(z.len());
        let mut g_sigma = Vec::with_capacity(z.len());
        let a = dims.a;
        for (row, (si, _)) in dims.rows().enumerate() {
            let gx = g[row];
            let (sigma, recip) = (&sigma[si..si + a], &recip[si..si + a]);
            let (z, diff) = (&z[row * a..(row + 1) * a], &diff[row * a..(row + 1) * a]);
            for j in 0..a {
                let (s, r) = (sigma[j], recip[j]);
                // `M - ln sigma - c`: `- c` passes it on, the subtraction negates it for
                // `ln sigma`.
                let g_log = -gx;
                // `(z z) x -1/2`, then the product's two halves, each `g z`, registered in turn.
                let g_sq = gx * -0.5;
                let half = g_sq * z[j];
                let g_z = half + half;
                // The quotient `diff / sigma`: `g (1 / sigma)` and `g (-diff / (sigma sigma))`.
                let g_diff = g_z * r;
                let g_sigma_div = g_z * (-diff[j] / (s * s));
                // `ln sigma`: `g (1 / sigma)`; the two gradients of the expanded std summed.
                let g_sigma_log = g_log * r;
                g_sigma.push(g_sigma_div + g_sigma_log);
                // `a - mu`: the negation, into the mean.
                g_mean.push(-g_diff);
            }
        }
        let [mean_parent, std_parent] = ops.parents;
        if let Some(node) = mean_parent {
            grads.register::<Flex>(node.id, f32_tensor(g_mean, dims.full()));
        }
        if let Some(node) = std_parent {
            let g = expand_backward(g_sigma, &dims.full(), !dims.std_per_row, &dims.std_shape);
            grads.register::<Flex>(node.id, g);
        }
    }
}

#[derive(Debug, Clone)]
struct EntropyState {
    sigma: Vec<f32>,
    shape: Shape,
    per_row: bool,
    std_shape: Shape,
}

#[derive(Debug)]
struct Entropy;

impl Backward<Flex, 1> for Entropy {
    type State = EntropyState;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let EntropyState {
            sigma,
            shape,
            per_row,
            std_shape,
        } = ops.state;
        let grad = grads.consume::<Flex>(&ops.node);
        let a = shape[1];
        let g = row_gradient(grad);
        // `+ c` passes it on; `ln sigma`: `g (1 / sigma)`.
        let g_sigma: Vec<f32> = g
            .iter()
            .enumerate()
            .flat_map(|(i, g)| {
                let row = if per_row {
                    &sigma[i * a..(i + 1) * a]
                } else {
                    &sigma[..]
                };
                row.iter().map(move |s| g * (1.0 / s))
            })
            .collect();
        let [parent] = ops.parents;
        if let Some(node) = parent {
            let g = expand_backward(g_sigma, &shape, !per_row, &std_shape);
            grads.register::<Flex>(node.id, g);
        }
    }
}

/// The gradient of each row's sum: the reshape's, then `sum_dim`'s `ones * sum_dim(g, last)`
/// over the kept size-1 dimension; `1 x` is exact, so one value per row.
fn row_gradient(grad: FloatTensor<Flex>) -> Vec<f32> {
    sum_kept_column(values(grad))
}

/// The `expand`'s backward: the sum over the broadcast rows (burn-flex's kernel over dimension
/// 0 of `full`) where the std was broadcast, then the std's own shape.
fn expand_backward(
    g: Vec<f32>,
    full: &Shape,
    broadcast: bool,
    std_shape: &Shape,
) -> FloatTensor<Flex> {
    let g = f32_tensor(g, full.clone());
    let g = if broadcast && full[0] != 1 {
        Flex::float_sum_dim(g, 0)
    } else {
        g
    };
    Flex::float_reshape(g, std_shape.clone())
}

#[cfg(test)]
mod tests {
    use super::super::bits;
    use super::*;
    use crate::distributions::{entropy_formula, log_prob_formula, log_prob_per_group_formula};
    use crate::rng::{seeded, standard_normal};
    use burn::tensor::activation::softplus;
    use burn::tensor::{Device, TensorData};

    /// Guards every Gaussian policy's loss (PPO, SA's decoder, the option baselines): the fused
    /// log-density and entropy are the unfused formulas bit for bit, in their values and in the
    /// gradients into the mean's and the std's parameters, with the std broadcast over the rows
    /// or one per row, one row and many, under M Gaussians, and with the std and the layer
    /// before the mean used again elsewhere, so that gradients accumulate. (The mean itself has
    /// no other consumer, as in every policy here: a node's depth in the backward is its deepest
    /// parent's plus one, so where a parent has more than two consumers, fusing can change the
    /// order in which their gradients are added, which moves the sum by an ULP. The first
    /// version of this test reused the mean and showed exactly that.)
    #[test]
    fn fused_gaussian_equals_the_unfused_formula_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(13, 0);
        let mut draw = |n: usize, scale: f32| -> Vec<f32> {
            (0..n)
                .map(|_| standard_normal(&mut rng) as f32 * scale)
                .collect()
        };
        let (a, m) = (6, 4);
        let (x, w, p, act, up) = (
            draw(64 * 5, 1.0),
            draw(5 * a * m, 0.7),
            draw(64 * a, 0.8),
            draw(64 * a, 1.2),
            draw(64 * m, 1.0),
        );
        let t2 = |v: &[f32], shape: [usize; 2]| {
            Tensor::<2>::from_data(TensorData::new(v.to_vec(), shape), &device)
        };
        // `groups == 0`: the 2-D form with a `[1, A]` std; `rows`: the std's rows in the 2-D form.
        let run = |fused: bool, b: usize, std_rows: usize, groups: usize| {
            let x = t2(&x[..b * 5], [b, 5]).require_grad();
            let w = t2(&w[..5 * a * groups.max(1)], [5, a * groups.max(1)]).require_grad();
            let p_rows = if groups > 0 { groups } else { std_rows };
            let p = t2(&p[..p_rows * a], [p_rows, a]).require_grad();
            let actions = t2(&act[..b * a], [b, a]);
            let pre = x.clone().matmul(w.clone());
            let mean = crate::nn::tanh(pre.clone());
            let std = softplus(p.clone(), 1.0);
            let (lp, extra) = if groups > 0 {
                let mean3 = mean.clone().reshape([b, groups, a]);
                let lp = if fused {
                    gaussian_log_prob_per_group(&mean3, &std, &actions).expect("applies")
                } else {
                    log_prob_per_group_formula(mean3, std.clone(), actions)
                };
                let weights = t2(&up[..b * groups], [b, groups]);
                ((lp.clone() * weights).sum(), lp)
            } else {
                let lp = if fused {
                    gaussian_log_prob(&mean, &std, &actions).expect("applies")
                } else {
                    log_prob_formula(mean.clone(), std.clone(), actions)
                };
                let h = if fused {
                    gaussian_entropy(&std, b).expect("applies")
                } else {
                    entropy_formula(std.clone(), b)
                };
                let weights =
                    Tensor::<1>::from_data(TensorData::new(up[..b].to_vec(), [b]), &device);
                let loss = (lp.clone() * weights).sum() - h.clone().mean().mul_scalar(0.01);
                (loss, Tensor::stack::<2>(vec![lp, h], 0))
            };
            let loss = lp + (pre.clone() * pre).sum().mul_scalar(0.1) + std.sum().mul_scalar(0.2);
            let grads = loss.backward();
            let gx = x.grad(&grads).expect("x has a gradient");
            let gw = w.grad(&grads).expect("w has a gradient");
            let gp = p.grad(&grads).expect("p has a gradient");
            [bits(extra.inner()), bits(gx), bits(gw), bits(gp)]
        };
        for (b, std_rows, groups) in [
            (64, 1, 0),
            (1, 1, 0),
            (64, 64, 0),
            (7, 7, 0),
            (64, 1, m),
            (1, 1, m),
        ] {
            let (fused, unfused) = (
                run(true, b, std_rows, groups),
                run(false, b, std_rows, groups),
            );
            for (i, name) in ["values", "input", "mean weights", "std parameter"]
                .iter()
                .enumerate()
            {
                assert_eq!(
                    fused[i], unfused[i],
                    "{name}, b {b}, std rows {std_rows}, groups {groups}"
                );
                assert!(fused[i].iter().any(|v| *v != 0), "{name} all zero");
            }
        }
    }

    #[test]
    fn fused_gaussian_falls_back_off_the_autodiff_device() {
        let device = Device::flex();
        let t = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [1, 2]), &device);
        let (mean, std, act) = (t(vec![0.1, -0.2]), t(vec![0.5, 2.0]), t(vec![0.0, 1.0]));
        assert!(gaussian_log_prob(&mean, &std, &act).is_none());
        assert!(gaussian_entropy(&std, 1).is_none());
    }
}
