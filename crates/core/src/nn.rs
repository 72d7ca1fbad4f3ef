//! Small network building blocks on burn with explicit, seeded initialisation.
//!
//! Weights are drawn on the CPU from our own [`Rng`], so the same seed gives the same network
//! whatever the backend.

use crate::rng::{Rng, standard_normal, uniform};
use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};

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

    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        for l in &self.layers {
            x = self.activation.apply(crate::fused::linear(l, x));
        }
        x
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

/// A tensor's values, as `f32`.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap_or_default()
}
