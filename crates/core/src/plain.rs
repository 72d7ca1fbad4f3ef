//! Inference without burn for the rollout's batch-of-one steps, bit for bit equal to burn-flex.
//!
//! Acting runs a few small layers on one row per env, and through burn each op pays its
//! dispatch, allocation and bookkeeping, several times the arithmetic at these sizes. Here a
//! layer is its weights as `Vec<f32>` and a call of the same `gemm` kernel burn-flex calls
//! (the same arguments: the same sums in the same order), and the element-wise steps are
//! burn-flex's scalar formulas. So the values equal burn-flex's exactly, and results stay bit
//! for bit; `tests` in the crates that use it compare them on every layer. On another backend
//! (ndarray) the plain path is not used: its matrix kernel sums in another order.

use burn::nn::Linear;
use burn::tensor::{Device, Tensor};

use crate::nn::{Activation, Mlp, to_vec};

/// Whether `device` is burn-flex's (the only backend the plain path reproduces).
pub fn is_flex(device: &Device) -> bool {
    *device == Device::flex()
}

/// `[m, k] x [k, n]`, both row-major and contiguous: burn-flex's `matmul_2d_strided` call of
/// `gemm` for these operands (no parallelism: the sizes here are far below its threshold).
pub fn matmul(x: &[f32], m: usize, k: usize, w: &[f32], n: usize) -> Vec<f32> {
    matmul_strided(x, m, k, (k as isize, 1), w, n, (n as isize, 1))
}

/// `x [m, k]` times a `[k, n]` matrix read with `(row, col)` strides `w_strides` (a transposed
/// view, as burn-flex passes one).
#[allow(clippy::too_many_arguments)]
pub fn matmul_strided(
    x: &[f32],
    m: usize,
    k: usize,
    x_strides: (isize, isize),
    w: &[f32],
    n: usize,
    w_strides: (isize, isize),
) -> Vec<f32> {
    assert!(x.len() >= m * k && w.len() >= k * n, "plain::matmul: sizes");
    let mut out = vec![0f32; m * n];
    if m == 0 || n == 0 {
        return out;
    }
    // SAFETY: the pointers cover `m x k`, `k x n` and `m x n` elements at the given strides
    // (checked above for the contiguous reads; the strided ones are permutations of them).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            false,
            x.as_ptr(),
            x_strides.1,
            x_strides.0,
            w.as_ptr(),
            w_strides.1,
            w_strides.0,
            0.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
    out
}

/// A linear layer's weights (`[d_in, d_out]`, burn's layout) and bias.
#[derive(Debug, Clone)]
pub struct PlainLinear {
    pub weight: Vec<f32>,
    pub bias: Option<Vec<f32>>,
    pub d_in: usize,
    pub d_out: usize,
}

impl PlainLinear {
    pub fn new(l: &Linear) -> Self {
        let [d_in, d_out] = l.weight.shape().dims();
        Self {
            weight: to_vec(l.weight.val()),
            bias: l.bias.as_ref().map(|b| to_vec(b.val())),
            d_in,
            d_out,
        }
    }

    /// `x W + b` for `rows` rows of `x`.
    pub fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = matmul(x, rows, self.d_in, &self.weight, self.d_out);
        if let Some(b) = &self.bias {
            for row in y.chunks_mut(self.d_out) {
                for (v, b) in row.iter_mut().zip(b) {
                    *v += b;
                }
            }
        }
        y
    }
}

/// An [`Mlp`]: every layer followed by its activation.
#[derive(Debug, Clone)]
pub struct PlainMlp {
    pub layers: Vec<PlainLinear>,
    pub activation: Activation,
}

impl PlainMlp {
    pub fn new(mlp: &Mlp) -> Self {
        Self {
            layers: mlp.layers.iter().map(PlainLinear::new).collect(),
            activation: mlp.activation,
        }
    }

    pub fn forward(&self, mut x: Vec<f32>, rows: usize) -> Vec<f32> {
        for l in &self.layers {
            x = l.forward(&x, rows);
            activate(&mut x, self.activation);
        }
        x
    }
}

/// A Gaussian policy head on an [`Mlp`] body: mean `tanh(Linear(body(x)))`, a
/// state-independent std (the baselines' actor, SA's action decoder).
#[derive(Debug, Clone)]
pub struct PlainGaussian {
    pub body: PlainMlp,
    pub out: PlainLinear,
    /// `softplus(std_param)`, computed once through burn: `[A]`.
    pub std: Vec<f32>,
}

impl PlainGaussian {
    /// From the body, the mean layer and the std values, or `None` off burn-flex.
    pub fn new(body: &Mlp, out: &Linear, std: Tensor<1>) -> Option<Self> {
        if !is_flex(&std.device()) {
            return None;
        }
        Some(Self {
            body: PlainMlp::new(body),
            out: PlainLinear::new(out),
            std: to_vec(std),
        })
    }

    /// The mean actions `[rows, A]` (in -1..1) for inputs `x [rows, d_in]`.
    pub fn mean(&self, x: Vec<f32>, rows: usize) -> Vec<f32> {
        let mut mean = self.out.forward(&self.body.forward(x, rows), rows);
        activate(&mut mean, Activation::Tanh);
        mean
    }
}

/// burn-flex's `relu` (NaN passes through).
pub fn relu(x: f32) -> f32 {
    if x.is_nan() || x > 0.0 { x } else { 0.0 }
}

/// burn-flex's `sigmoid` (its `expf` from [`crate::expf`], the same bits).
pub fn sigmoid(x: f32) -> f32 {
    crate::expf::sigmoid(x)
}

/// The activation in place; `Tanh` is [`crate::nn::tanh`]'s formula, `2 sigmoid(2x) - 1`.
pub fn activate(x: &mut [f32], activation: Activation) {
    match activation {
        Activation::Relu => x.iter_mut().for_each(|v| *v = relu(*v)),
        Activation::Tanh => {
            x.iter_mut().for_each(|v| *v *= 2.0);
            crate::expf::sigmoid_in_place(x);
            x.iter_mut().for_each(|v| *v = *v * 2.0 - 1.0);
        }
    }
}

/// burn-flex's row softmax: the row's maximum (exact in any order), `exp(x - max)` summed left
/// to right, then each value times `1 / sum`.
pub fn softmax_rows(x: &mut [f32], row_len: usize) {
    for row in x.chunks_mut(row_len.max(1)) {
        let max = row
            .iter()
            .fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m });
        let mut sum = 0f32;
        for v in row.iter_mut() {
            *v = (*v - max).exp();
            sum += *v;
        }
        let inv = 1.0f32 / sum;
        for v in row.iter_mut() {
            *v *= inv;
        }
    }
}

/// Rows side by side: `[rows, a] ++ [rows, b] -> [rows, a + b]` (burn's `cat` on dim 1).
pub fn cat_cols(a: &[f32], a_cols: usize, b: &[f32], b_cols: usize) -> Vec<f32> {
    let rows = a.len() / a_cols.max(1);
    let mut out = Vec::with_capacity(rows * (a_cols + b_cols));
    for r in 0..rows {
        out.extend_from_slice(&a[r * a_cols..(r + 1) * a_cols]);
        out.extend_from_slice(&b[r * b_cols..(r + 1) * b_cols]);
    }
    out
}

/// A `[rows, cols]` tensor of `x` on `device` and its values back after `f` (for the one op
/// whose reduction order the plain path does not reproduce: LayerNorm's SIMD sums).
pub fn through_burn(
    x: Vec<f32>,
    rows: usize,
    cols: usize,
    device: &Device,
    f: impl FnOnce(Tensor<2>) -> Tensor<2>,
) -> Vec<f32> {
    to_vec(f(crate::nn::tensor2(x, rows, cols, device)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Init, linear, tensor2};
    use crate::rng::{seeded, uniform};

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut rng = seeded(seed, 7);
        (0..n)
            .map(|_| uniform(&mut rng, -3.0, 3.0) as f32)
            .collect()
    }

    /// Guards the claim the rollout's speed rests on: the plain layers are burn-flex's, bit
    /// for bit, at the sizes and row counts acting uses.
    #[test]
    fn plain_layers_equal_burn_flex_bit_for_bit() {
        let dev = Device::flex();
        let mut rng = seeded(3, 1);
        for (d_in, d_out) in [(57, 64), (64, 64), (64, 6), (40, 40), (17, 4), (348, 64)] {
            let l = linear(d_in, d_out, Init::TorchDefault, &mut rng, &dev);
            for rows in [1, 2, 4, 7] {
                let x = values(rows * d_in, (d_in * rows) as u64);
                let burn = to_vec(l.forward(tensor2(x.clone(), rows, d_in, &dev)));
                assert_eq!(
                    PlainLinear::new(&l).forward(&x, rows),
                    burn,
                    "{d_in}x{d_out}"
                );
            }
        }
        for act in [Activation::Relu, Activation::Tanh] {
            let mlp = Mlp::new(
                &[23, 64, 64],
                act,
                Init::Orthogonal { gain: 1.0 },
                &mut rng,
                &dev,
            );
            let x = values(3 * 23, 5);
            let burn = to_vec(mlp.forward(tensor2(x.clone(), 3, 23, &dev)));
            assert_eq!(PlainMlp::new(&mlp).forward(x, 3), burn, "{act:?}");
        }
        for cols in [4, 16, 64, 5] {
            let x = values(3 * cols, cols as u64);
            let burn = to_vec(burn::tensor::activation::softmax(
                tensor2(x.clone(), 3, cols, &dev),
                1,
            ));
            let mut plain = x;
            softmax_rows(&mut plain, cols);
            assert_eq!(plain, burn, "softmax over {cols}");
        }
    }
}
