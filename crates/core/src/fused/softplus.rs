//! `softplus` (burn's, threshold 20), the critic's loss `1/2 mean((v - R)^2)` and a loss's
//! `a +- c x`, each recorded as one autodiff node, with burn-flex's values and gradients bit for
//! bit.
//!
//! burn builds `softplus(x, beta)` from six recorded ops (`x beta`, the threshold's mask fill,
//! `exp`, `log1p`, `/ beta`, and the mask-where that keeps `x` above the threshold); every
//! Gaussian policy here takes its std from it. The value loss is four (the difference, the
//! square as a product, the mean, `x 1/2`). Both forwards do the same IEEE operations element
//! by element (`exp` and `log1p` the C library's, as burn-flex calls them; the mean by
//! burn-flex's kernel), and both backwards walk the unfused chains' gradients in order.

use super::{AdFloat, default_autodiff, f32_tensor, record, values};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, unary};
use burn::backend::ops::FloatTensorOps;
use burn::backend::{Autodiff, Flex};
use burn::tensor::activation::DEFAULT_SOFTPLUS_THRESHOLD;
use burn::tensor::{Shape, Tensor};

/// `burn::tensor::activation::softplus(x, beta)`: `ln(1 + e^(beta x)) / beta`, and `x` itself
/// where `beta x > 20`; one recorded node on the autodiff flex device, burn's function
/// anywhere else (`fused_softplus_equals_burns_bit_for_bit`).
pub fn softplus<const D: usize>(x: Tensor<D>, beta: f64) -> Tensor<D> {
    match softplus_recorded(&x, beta) {
        Some(out) => Tensor::from_primitive::<Autodiff<Flex>>(out),
        None => burn::tensor::activation::softplus(x, beta),
    }
}

fn softplus_recorded<const D: usize>(x: &Tensor<D>, beta: f64) -> Option<AdFloat> {
    if !default_autodiff(x) {
        return None;
    }
    let (x_p, node) = x
        .clone()
        .try_into_primitive::<Autodiff<Flex>>()
        .ok()?
        .into_parts();
    let xs = x_p.as_slice::<f32>()?;
    // burn lowers the threshold to the dtype's largest finite `exp` argument (88 for f32),
    // above 20: the threshold stays 20.
    let (b, threshold) = (beta as f32, DEFAULT_SOFTPLUS_THRESHOLD as f32);
    let mut above = Vec::with_capacity(xs.len());
    let mut e = Vec::with_capacity(xs.len());
    let out: Vec<f32> = xs
        .iter()
        .map(|&x| {
            let scaled = x * b;
            let mask = scaled > threshold;
            let exp = (if mask { threshold } else { scaled }).exp();
            above.push(mask);
            e.push(exp);
            if mask { x } else { exp.ln_1p() / b }
        })
        .collect();
    let shape = x_p.layout().shape().clone();
    let state = SoftplusState {
        above,
        e,
        beta: b,
        shape: shape.clone(),
    };
    let out = f32_tensor(out, shape);
    Some(record(Softplus, [node], state, out))
}

#[derive(Debug, Clone)]
struct SoftplusState {
    /// Where `beta x` was above the threshold (the output is `x` there).
    above: Vec<bool>,
    /// `exp(beta x)` (of the threshold where above), the `exp`'s output.
    e: Vec<f32>,
    beta: f32,
    shape: Shape,
}

#[derive(Debug)]
struct Softplus;

impl Backward<Flex, 1> for Softplus {
    type State = SoftplusState;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let SoftplusState {
            above,
            e,
            beta,
            shape,
        } = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            let g = values(grad);
            // `1 / beta` as burn's `div_scalar` backward forms it, in f32.
            let inv_beta = 1.0 / beta;
            let out: Vec<f32> = g
                .iter()
                .zip(&above)
                .zip(&e)
                .map(|((&g, &mask), &e)| {
                    // The mask-where: `x` gets the gradient where above, the nonlinear branch
                    // elsewhere (a `+0` on the other side).
                    let (g_x, g_nl) = if mask { (g, 0.0) } else { (0.0, g) };
                    // `/ beta`, `log1p`'s `g (1 / (e + 1))`, `exp`'s `g e`, the mask fill's
                    // zero, `x beta`'s `g beta`.
                    let g = g_nl * inv_beta;
                    let g = g * (1.0 / (e + 1.0));
                    let g = g * e;
                    let g = if mask { 0.0 } else { g };
                    // The two gradients of `x`, the mask-where's first, summed.
                    g * beta + g_x
                })
                .collect();
            f32_tensor(out, shape)
        });
    }
}

/// The critic's loss `1/2 mean((v - target)^2)` for `v [B]` and `target [B]` (no gradient):
/// `[1]`, one recorded node instead of four (`fused_value_loss_equals_the_formula_bit_for_bit`).
/// `None` where it does not apply (another device or backend, `target` carrying a gradient).
pub fn value_loss(v: &Tensor<1>, target: &Tensor<1>) -> Option<Tensor<1>> {
    if !default_autodiff(v) {
        return None;
    }
    let t = target.clone().try_into_primitive::<Autodiff<Flex>>().ok()?;
    if t.is_tracked() {
        return None;
    }
    let (v_p, node) = v
        .clone()
        .try_into_primitive::<Autodiff<Flex>>()
        .ok()?
        .into_parts();
    let (vs, ts) = (v_p.as_slice::<f32>()?, t.primitive().as_slice::<f32>()?);
    let n = vs.len();
    if ts.len() != n || n == 0 {
        return None;
    }
    let diff: Vec<f32> = vs.iter().zip(ts).map(|(v, t)| v - t).collect();
    let sq: Vec<f32> = diff.iter().map(|d| d * d).collect();
    let mean = values(Flex::float_mean(f32_tensor(sq, Shape::new([n]))));
    let loss = f32_tensor(vec![mean[0] * 0.5], Shape::new([1]));
    let out = record(ValueLoss, [node], diff, loss);
    Some(Tensor::from_primitive::<Autodiff<Flex>>(out))
}

#[derive(Debug)]
struct ValueLoss;

impl Backward<Flex, 1> for ValueLoss {
    /// `v - target`.
    type State = Vec<f32>;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let diff = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            let g = values(grad)[0];
            // `x 1/2`, then the mean's `(1 / n) g`, then the square's two halves `g d` added,
            // then the difference passes it to `v`.
            let g = g * 0.5;
            let share = (1.0 / diff.len() as f64) as f32;
            let g = share * g;
            let out = diff
                .iter()
                .map(|d| {
                    let half = g * d;
                    half + half
                })
                .collect();
            f32_tensor(out, Shape::new([diff.len()]))
        });
    }
}

/// `a + c x` (`sign` = 1) or `a - c x` (`sign` = -1) for tensors `[n]` of the same shape, as
/// burn computes `a + x.mul_scalar(c)` and `a - x.mul_scalar(c)` (the product rounded first),
/// one recorded node instead of two: how a loss's terms are summed with their coefficients
/// (`fused_add_scaled_equals_the_two_ops_bit_for_bit`). `None` off the autodiff flex device.
pub fn add_scaled(a: &Tensor<1>, x: &Tensor<1>, c: f64, sign: Sign) -> Option<Tensor<1>> {
    if !default_autodiff(a) || a.dims() != x.dims() {
        return None;
    }
    let prim = |t: &Tensor<1>| t.clone().try_into_primitive::<Autodiff<Flex>>().ok();
    let ((a_p, a_node), (x_p, x_node)) = (prim(a)?.into_parts(), prim(x)?.into_parts());
    let (av, xv) = (a_p.as_slice::<f32>()?, x_p.as_slice::<f32>()?);
    let c = c as f32;
    let out: Vec<f32> = av
        .iter()
        .zip(xv)
        .map(|(a, x)| match sign {
            Sign::Plus => a + x * c,
            Sign::Minus => a - x * c,
        })
        .collect();
    let n = out.len();
    let out = f32_tensor(out, Shape::new([n]));
    let out = record(AddScaled, [a_node, x_node], (c, sign), out);
    Some(Tensor::from_primitive::<Autodiff<Flex>>(out))
}

/// The sign of [`add_scaled`]'s second term.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sign {
    Plus,
    Minus,
}

#[derive(Debug)]
struct AddScaled;

impl Backward<Flex, 2> for AddScaled {
    type State = (f32, Sign);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (c, sign) = ops.state;
        let g = values(grads.consume::<Flex>(&ops.node));
        let n = g.len();
        let [a_parent, x_parent] = ops.parents;
        // The sum passes `g` to `a`, and `g` (`-g` for a difference) to the product, whose
        // backward is `g c`.
        let g_x: Vec<f32> = g
            .iter()
            .map(|g| match sign {
                Sign::Plus => g * c,
                Sign::Minus => -g * c,
            })
            .collect();
        if let Some(node) = a_parent {
            grads.register::<Flex>(node.id, f32_tensor(g, Shape::new([n])));
        }
        if let Some(node) = x_parent {
            grads.register::<Flex>(node.id, f32_tensor(g_x, Shape::new([n])));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::bits;
    use super::*;
    use crate::rng::{seeded, standard_normal};
    use burn::tensor::{Device, TensorData};

    /// Guards every Gaussian policy's std: the fused softplus is burn's bit for bit, in its
    /// values and in the gradient into its input, for a state-independent `[A]` parameter and a
    /// `[B, A]` head, with inputs on both sides of the threshold and at it, and the input used
    /// once more elsewhere.
    #[test]
    fn fused_softplus_equals_burns_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(23, 0);
        let mut x: Vec<f32> = (0..64 * 6)
            .map(|_| standard_normal(&mut rng) as f32 * 4.0)
            .collect();
        x[..6].copy_from_slice(&[20.0, 20.000002, 25.0, -30.0, 0.0, -0.0]);
        let up: Vec<f32> = (0..64 * 6)
            .map(|_| standard_normal(&mut rng) as f32)
            .collect();
        for (rows, beta) in [(1, 1.0), (64, 1.0), (64, 2.5)] {
            let run = |fused: bool| {
                let p = Tensor::<2>::from_data(
                    TensorData::new(x[..rows * 6].to_vec(), [rows, 6]),
                    &device,
                )
                .require_grad();
                let h = p.clone() * 1.5;
                let s = if fused {
                    softplus(h.clone(), beta)
                } else {
                    burn::tensor::activation::softplus(h.clone(), beta)
                };
                let w = Tensor::<2>::from_data(
                    TensorData::new(up[..rows * 6].to_vec(), [rows, 6]),
                    &device,
                );
                let grads = ((s.clone() * w).sum() + h.sum()).backward();
                (
                    bits(s.inner()),
                    bits(p.grad(&grads).expect("p has a gradient")),
                )
            };
            let (fused, burn) = (run(true), run(false));
            assert_eq!(fused.0, burn.0, "values, {rows} rows, beta {beta}");
            assert_eq!(fused.1, burn.1, "gradient, {rows} rows, beta {beta}");
        }
    }

    /// Guards every critic's loss: the fused value loss and its gradient are the four-op
    /// formula's bit for bit, with `v` used again elsewhere.
    #[test]
    fn fused_value_loss_equals_the_formula_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(29, 0);
        let mut draw = |n: usize| -> Vec<f32> {
            (0..n)
                .map(|_| standard_normal(&mut rng) as f32 * 3.0)
                .collect()
        };
        let (x, t) = (draw(203), draw(203));
        let run = |fused: bool| {
            let x =
                Tensor::<1>::from_data(TensorData::new(x.clone(), [203]), &device).require_grad();
            let target = Tensor::<1>::from_data(TensorData::new(t.clone(), [203]), &device);
            let v = x.clone() * 0.7;
            let loss = if fused {
                value_loss(&v, &target).expect("applies on the autodiff flex device")
            } else {
                (v.clone() - target).square().mean().mul_scalar(0.5)
            };
            let grads = (loss.clone() * 2.0 + v.sum()).backward();
            (
                bits(loss.inner()),
                bits(x.grad(&grads).expect("x has a gradient")),
            )
        };
        let (fused, formula) = (run(true), run(false));
        assert_eq!(fused, formula);
    }

    /// Guards how every loss sums its terms: `a + c x` and `a - c x` as one node are burn's two
    /// ops bit for bit, in the value and in both gradients.
    #[test]
    fn fused_add_scaled_equals_the_two_ops_bit_for_bit() {
        let device = Device::flex().autodiff();
        let t =
            |v: f32| Tensor::<1>::from_data(TensorData::new(vec![v], [1]), &device).require_grad();
        for sign in [Sign::Plus, Sign::Minus] {
            for c in [0.5, 0.01, 1e-3, 3.7] {
                let run = |fused: bool| {
                    let (p, q) = (t(0.123_456_7), t(-2.718_281_8));
                    let (a, x) = (p.clone() * 1.3, q.clone() * 0.7);
                    let y = if fused {
                        add_scaled(&a, &x, c, sign).expect("applies")
                    } else if sign == Sign::Plus {
                        a + x.mul_scalar(c)
                    } else {
                        a - x.mul_scalar(c)
                    };
                    let grads = (y.clone() * 3.0).backward();
                    let g = |t: &Tensor<1>| crate::nn::to_vec(t.grad(&grads).expect("a gradient"));
                    let b = |v: Vec<f32>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    (b(crate::nn::to_vec(y.inner())), b(g(&p)), b(g(&q)))
                };
                assert_eq!(run(true), run(false), "{sign:?} {c}");
            }
        }
    }
}
