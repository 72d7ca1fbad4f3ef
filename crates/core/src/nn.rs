//! Small network building blocks on burn with explicit, seeded initialisation.
//!
//! Weights are drawn on the CPU from our own [`Rng`], so the same seed gives the same network
//! whatever the backend.

use crate::rng::{Rng, standard_normal, uniform};
use burn::backend::Flex;
use burn::backend::tensor::FloatTensor;
use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{DType, Device, Tensor, TensorData};

/// How a linear layer's weights are initialised.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Init {
    /// PyTorch's `nn.Linear` default: weight and bias `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`.
    TorchDefault,
    /// Orthogonal weights times `gain`, zero bias (DAC's `layer_init(w_scale)`).
    Orthogonal { gain: f64 },
}

/// A `d_in -> d_out` linear layer (burn stores the weight as `[d_in, d_out]`).
pub fn linear(d_in: usize, d_out: usize, init: Init, rng: &mut Rng, device: &Device) -> Linear {
    let (w, b): (Vec<f32>, Vec<f32>) = match init {
        Init::TorchDefault => {
            let k = 1.0 / (d_in as f64).sqrt();
            let w = (0..d_in * d_out)
                .map(|_| uniform(rng, -k, k) as f32)
                .collect();
            let b = (0..d_out).map(|_| uniform(rng, -k, k) as f32).collect();
            (w, b)
        }
        Init::Orthogonal { gain } => {
            // PyTorch's orthogonal_ on the [out, in] weight, then transposed to burn's [in, out].
            let w_torch = orthogonal(d_out, d_in, rng);
            let mut w = vec![0f32; d_in * d_out];
            for o in 0..d_out {
                for i in 0..d_in {
                    w[i * d_out + o] = (gain * w_torch[o * d_in + i]) as f32;
                }
            }
            (w, vec![0.0; d_out])
        }
    };
    Linear {
        weight: Param::from_data(TensorData::new(w, [d_in, d_out]), device),
        bias: Some(Param::from_data(TensorData::new(b, [d_out]), device)),
    }
}

/// A `rows x cols` matrix (row-major) with orthonormal rows or columns, whichever are fewer:
/// QR of a Gaussian matrix with the signs of `diag(R)` folded in (PyTorch's `orthogonal_`).
pub fn orthogonal(rows: usize, cols: usize, rng: &mut Rng) -> Vec<f64> {
    let (n, m) = (rows.max(cols), rows.min(cols));
    // a: n x m, column-major for Gram-Schmidt on columns.
    let mut a: Vec<Vec<f64>> = (0..m)
        .map(|_| (0..n).map(|_| standard_normal(rng)).collect())
        .collect();
    for j in 0..m {
        for k in 0..j {
            let dot: f64 = (0..n).map(|i| a[j][i] * a[k][i]).sum();
            for i in 0..n {
                a[j][i] -= dot * a[k][i];
            }
        }
        let norm = a[j].iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
        // Modified Gram-Schmidt gives R's diagonal positive: the sign fix is the identity.
        for x in a[j].iter_mut() {
            *x /= norm;
        }
    }
    let mut out = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            // Q is n x m; if rows >= cols the matrix is Q, else Q^T.
            out[r * cols + c] = if rows >= cols { a[c][r] } else { a[r][c] };
        }
    }
    out
}

/// Hidden-layer nonlinearity of an [`Mlp`] (config values `relu`, `tanh`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    Relu,
    Tanh,
}

impl Activation {
    pub fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Activation::Relu => burn::tensor::activation::relu(x),
            Activation::Tanh => tanh(x),
        }
    }
}

/// `Linear -> act -> Linear -> act ...`: the activation follows every layer, the last one
/// included (DAC's `FCBody`; the paper's FFN 64-64 with ReLU). Output heads are separate.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    #[module(skip)]
    pub activation: Activation,
}

impl Mlp {
    /// `sizes = [d_in, h1, h2, ...]`.
    pub fn new(
        sizes: &[usize],
        activation: Activation,
        init: Init,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let layers = sizes
            .windows(2)
            .map(|w| linear(w[0], w[1], init, rng, device))
            .collect();
        Self { layers, activation }
    }

    pub fn output_dim(&self) -> usize {
        self.layers.last().map(|l| l.weight.shape()[1]).unwrap_or(0)
    }

    /// The layers, one recorded node for all of them on the autodiff flex device
    /// ([`crate::fused::chain`]).
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        crate::fused::chain(x, &self.chain_from(0, None))
    }

    /// The layers, then `head` (no activation): `fused::linear(head, self.forward(x))`, as one
    /// recorded node with the layers.
    pub fn forward_head(&self, x: Tensor<2>, head: &Linear) -> Tensor<2> {
        crate::fused::chain(x, &self.chain_from(0, Some(head)))
    }

    /// The layers from index `first` on, each with the activation, then `head` without one: the
    /// argument of [`crate::fused::chain`] (the critic's `q_all` computes its first layer apart).
    pub fn chain_from<'a>(
        &'a self,
        first: usize,
        head: Option<&'a Linear>,
    ) -> Vec<(&'a Linear, Option<Activation>)> {
        let body = self.layers.iter().skip(first);
        let body = body.map(|l| (l, Some(self.activation)));
        body.chain(head.map(|h| (h, None))).collect()
    }
}

/// `tanh(x) = 2 sigmoid(2x) - 1`. On flex, `Tensor::tanh` calls libm's scalar `tanhf` (through
/// `expm1f`) per element: in a profile of an AHP+PPO run it took 55 % of the time. The fused
/// sigmoid uses `expf` and is several times faster; the result differs from `tanhf` by about
/// 1e-7 (absolute). On the autodiff flex device it is recorded as one op (`fused::tanh`, the same
/// values and gradients bit for bit).
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    crate::fused::tanh(x)
}

/// A `[rows, cols]` float tensor from row-major `f32` data.
pub fn tensor2(data: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, [rows, cols]), device)
}

/// `x`'s values as a constant: on an autodiff device, a tensor with no graph behind it.
///
/// Prefer it to `detach` for values that no loss differentiates: apply it to the *inputs* of a
/// computation (a parameter's `val()`, a table built from them), so that the computation records
/// nothing. Whatever burn-autodiff 0.22.1 records and no `backward` consumes stays registered
/// against the live parameters, and every later `backward` sweeps it, at a cost that grows
/// without bound (an update of SA's released variant after a transfer ran for minutes).
pub fn constant<const D: usize, K: burn::tensor::kind::Autodiff>(x: Tensor<D, K>) -> Tensor<D, K> {
    if x.is_autodiff() {
        Tensor::from_inner(x.inner())
    } else {
        x
    }
}

/// A tensor's values, as `f32` in its logical order. A contiguous burn-flex `f32` tensor that
/// shares its buffer is copied once, straight from it; burn's `into_data` copies a shared buffer
/// up to three times (out of the `Arc`, to its own alignment, to `Vec<f32>`'s), and the rollouts and the
/// plain-Rust actors read many small tensors.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    // A buffer held alone goes through `into_data`, which hands a `Vec<f32>`-born one back
    // without a copy.
    read_flex(t, false, <[f32]>::to_vec).unwrap_or_else(|t| {
        t.into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap_or_default()
    })
}

/// Appends a tensor's values, as `f32` in its logical order, to `out` (one copy from a
/// burn-flex buffer, as [`to_vec`]).
pub fn extend_values<const D: usize>(out: &mut Vec<f32>, t: Tensor<D>) {
    if let Err(t) = read_flex(t, true, |v| out.extend_from_slice(v)) {
        out.extend(to_vec(t));
    }
}

/// `read` on the values of a contiguous `f32` burn-flex tensor (an autodiff one's inner), or
/// the tensor back; a tensor that holds its buffer alone only where `unique_too`.
fn read_flex<const D: usize, R>(
    t: Tensor<D>,
    unique_too: bool,
    read: impl FnOnce(&[f32]) -> R,
) -> Result<R, Tensor<D>> {
    let t = if t.is_autodiff() { t.inner() } else { t };
    if !crate::plain::is_flex(&t.device()) {
        return Err(t);
    }
    match t.try_into_primitive::<Flex>() {
        Ok(p) => match p.as_slice::<f32>() {
            Some(v) if unique_too || !p.is_unique() => Ok(read(v)),
            _ => Err(Tensor::from_primitive::<Flex>(p)),
        },
        // A float tensor on burn-flex's device is burn-flex's.
        Err(e) => unreachable!("a tensor on burn-flex's device: {e:?}"),
    }
}

/// `t - u` element by element, `u` in `t`'s logical order (one IEEE subtraction each, as
/// burn's `sub` does it). A contiguous burn-flex `f32` tensor that holds its buffer alone is
/// changed in place; a shared one is read once into a new tensor; elsewhere it takes the data
/// round trip. The optimiser's step runs this on every parameter.
///
/// # Panics
/// If `u` does not have one value per element of `t`.
pub fn minus_values<const D: usize>(t: Tensor<D>, u: &[f32]) -> Tensor<D> {
    let shape = t.shape();
    assert_eq!(
        shape.num_elements(),
        u.len(),
        "minus_values: one value per element"
    );
    let device = t.device();
    let t = if crate::plain::is_flex(&device) {
        match t.try_into_primitive::<Flex>() {
            Ok(p) => match minus_in_flex(p, u) {
                Ok(out) => return Tensor::from_primitive::<Flex>(out),
                Err(p) => Tensor::from_primitive::<Flex>(p),
            },
            // A float tensor on burn-flex's device is burn-flex's.
            Err(e) => unreachable!("a tensor on burn-flex's device: {e:?}"),
        }
    } else {
        t
    };
    let mut values = to_vec(t);
    values.iter_mut().zip(u).for_each(|(p, u)| *p -= u);
    Tensor::from_data(TensorData::new(values, shape), &device)
}

/// [`minus_values`] on a contiguous `f32` burn-flex tensor: in its own buffer when it holds it
/// alone, else into a new one. Gives the tensor back unchanged otherwise.
fn minus_in_flex(
    mut p: FloatTensor<Flex>,
    u: &[f32],
) -> Result<FloatTensor<Flex>, FloatTensor<Flex>> {
    let Some((start, end)) = p.layout().contiguous_offsets() else {
        return Err(p);
    };
    if p.dtype() != DType::F32 || end - start != u.len() {
        return Err(p);
    }
    if let Some(storage) = p.try_storage_mut::<f32>() {
        let own = &mut storage[start..end];
        own.iter_mut().zip(u).for_each(|(p, u)| *p -= u);
        return Ok(p);
    }
    let values = &p.storage::<f32>()[start..end];
    let out: Vec<f32> = values.iter().zip(u).map(|(p, u)| p - u).collect();
    Ok(FloatTensor::<Flex>::from_data(TensorData::new(
        out,
        p.layout().shape().clone(),
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|v| v.to_bits()).collect()
    }

    /// Guards the optimiser's step: a parameter's buffer is changed in place only when nothing
    /// else holds it (a rollout's `valid()` copy shares it), and every path gives `t - u`.
    #[test]
    fn minus_values_changes_only_a_buffer_nothing_else_holds() {
        let p: Vec<f32> = (0..12).map(|i| i as f32 * 0.37 - 2.0).collect();
        let u: Vec<f32> = (0..12).map(|i| (i as f32 - 5.5) * 1e-3).collect();
        let want: Vec<f32> = p.iter().zip(&u).map(|(p, u)| p - u).collect();
        #[allow(deprecated)] // Device::ndarray: the other backend `sa train --backend` offers
        for device in [Device::flex(), Device::ndarray()] {
            let t = || Tensor::<2>::from_data(TensorData::new(p.clone(), [3, 4]), &device);
            // Alone: in place (on burn-flex, the same buffer comes back).
            let ptr = |t: &Tensor<2>| match t.clone().try_into_primitive::<Flex>() {
                Ok(p) => Some(p.bytes().as_ptr()),
                Err(_) => None,
            };
            let alone = t();
            let before = ptr(&alone);
            let out = minus_values(alone, &u);
            assert!(before.is_none() || ptr(&out) == before, "not in place");
            assert_eq!(bits(&to_vec(out)), bits(&want));
            // Shared: the other holder keeps its values.
            let (a, b) = (t(), t());
            let kept = a.clone();
            assert_eq!(bits(&to_vec(minus_values(a, &u))), bits(&want));
            assert_eq!(
                bits(&to_vec(kept)),
                bits(&p),
                "{device:?}: a shared buffer changed"
            );
            // A transposed view: logical order.
            let tt = b.transpose();
            let ut: Vec<f32> = to_vec(
                Tensor::<2>::from_data(TensorData::new(u.clone(), [3, 4]), &device).transpose(),
            );
            let wt = to_vec(t().transpose());
            let wt: Vec<f32> = wt.iter().zip(&ut).map(|(p, u)| p - u).collect();
            assert_eq!(bits(&to_vec(minus_values(tt, &ut))), bits(&wt));
            let mut out = vec![1.0];
            extend_values(&mut out, t().transpose());
            assert_eq!(bits(&out[1..]), bits(&to_vec(t().transpose())));
        }
    }

    /// Guards every read of a tensor's values: the one-copy read gives `into_data`'s values,
    /// in logical order, for a shared, a transposed and an autodiff tensor, on both backends.
    #[test]
    fn to_vec_reads_the_values_into_data_gives() {
        let p: Vec<f32> = (0..12).map(|i| i as f32 * -0.61 + 1e-30).collect();
        #[allow(deprecated)] // Device::ndarray: the other backend `sa train --backend` offers
        for device in [Device::flex(), Device::ndarray()] {
            for device in [device.clone(), device.autodiff()] {
                let t = Tensor::<2>::from_data(TensorData::new(p.clone(), [3, 4]), &device);
                let data = |t: Tensor<2>| t.into_data().to_vec::<f32>().unwrap_or_default();
                let kept = t.clone();
                assert_eq!(bits(&to_vec(t.clone())), bits(&p), "{device:?}");
                assert_eq!(
                    bits(&to_vec(t.clone().transpose())),
                    bits(&data(t.transpose()))
                );
                if kept.is_autodiff() {
                    let tracked = kept.require_grad().mul_scalar(2.0);
                    assert_eq!(bits(&to_vec(tracked.clone())), bits(&data(tracked)));
                }
            }
        }
    }
}
