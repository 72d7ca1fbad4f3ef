//! The option network's rollout forward without burn's per-op overhead (`sa_core::plain`): every
//! body, head and per-option MLP on plain numbers through burn-flex's own gemm call, bit for bit
//! [`OptionNet::forward`] on burn-flex. The outputs come back as the same [`OptionOut`] tensors,
//! so the algorithms' acting code is unchanged; the master policy's `log_softmax` runs through
//! burn on the plain logits (its SIMD sum is not reproduced here), and the stds are computed
//! once per update.

use super::net::{OptionNet, OptionOut, StackedMlp};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::nn::{Activation, to_vec};
use sa_core::plain::{PlainLinear, PlainMlp, activate, is_flex, matmul, sigmoid};

/// M MLPs of one shape, stacked as burn's `[M, in, out]` weights and `[M, 1, out]` biases.
struct PlainStacked {
    /// Per layer: `(weights, biases, d_in, d_out)`, all M options' in one buffer.
    layers: Vec<(Vec<f32>, Vec<f32>, usize, usize)>,
    m: usize,
    tanh_last: bool,
    activation: Activation,
}

impl PlainStacked {
    fn new(s: &StackedMlp) -> Self {
        let layers = s
            .weights
            .iter()
            .zip(&s.biases)
            .map(|(w, b)| {
                let [_, d_in, d_out] = w.shape().dims();
                (to_vec(w.val()), to_vec(b.val()), d_in, d_out)
            })
            .collect();
        Self {
            layers,
            m: s.weights.first().map_or(0, |w| w.shape()[0]),
            tanh_last: s.tanh_last,
            activation: s.activation,
        }
    }

    /// `[B, in] -> [M, B, out]`, as `StackedMlp::forward` (per option the gemm burn-flex's
    /// batched matmul calls for that batch entry).
    fn forward(&self, x: &[f32], b: usize) -> Vec<f32> {
        (0..self.m)
            .flat_map(|o| self.forward_one(x, b, o))
            .collect()
    }

    /// Option `o`'s MLP alone, `[B, in] -> [B, out]`: its block of [`Self::forward`].
    fn forward_one(&self, x: &[f32], b: usize, o: usize) -> Vec<f32> {
        let n = self.layers.len();
        let mut h = x.to_vec();
        for (l, (w, bias, d_in, d_out)) in self.layers.iter().enumerate() {
            let w_o = &w[o * d_in * d_out..(o + 1) * d_in * d_out];
            h = matmul(&h, b, *d_in, w_o, *d_out);
            let b_o = &bias[o * d_out..(o + 1) * d_out];
            for row in h.chunks_mut(*d_out) {
                row.iter_mut().zip(b_o).for_each(|(v, b)| *v += b);
            }
            if l + 1 < n || self.tanh_last {
                activate(&mut h, self.activation);
            }
        }
        h
    }

    /// Row `i`'s output under option `options[i]`, `[B, out]`: each option that a row reads
    /// runs on all B rows, as in [`Self::forward`], so the values are its, bit for bit.
    fn forward_rows(&self, x: &[f32], b: usize, options: &[usize]) -> Vec<f32> {
        let mut out = Vec::new();
        let mut done = vec![false; self.m];
        for &o in options {
            if std::mem::replace(&mut done[o], true) {
                continue;
            }
            let y = self.forward_one(x, b, o);
            let width = y.len() / b.max(1);
            out.resize(b * width, 0.0);
            for (i, _) in options.iter().enumerate().filter(|(_, p)| **p == o) {
                out[i * width..(i + 1) * width].copy_from_slice(&y[i * width..(i + 1) * width]);
            }
        }
        out
    }
}

/// [`OptionNet`] on plain numbers, for the rollout.
pub struct PlainOptionNet {
    master_body: PlainMlp,
    master_out: PlainLinear,
    critic_body: PlainMlp,
    q_out: PlainLinear,
    u_out: PlainLinear,
    pi: PlainStacked,
    beta: PlainStacked,
    /// `softplus(std_param)`, `[M, A]`, computed through burn once.
    std: Tensor<2>,
    device: Device,
}

impl PlainOptionNet {
    /// The plain copy of `net` (a `valid()` copy), or `None` off burn-flex.
    pub fn new(net: &OptionNet) -> Option<Self> {
        let device = net.q_out.weight.val().device();
        if !is_flex(&device) {
            return None;
        }
        Some(Self {
            master_body: PlainMlp::new(&net.master_body),
            master_out: PlainLinear::new(&net.master_out),
            critic_body: PlainMlp::new(&net.critic_body),
            q_out: PlainLinear::new(&net.q_out),
            u_out: PlainLinear::new(&net.u_out),
            pi: PlainStacked::new(&net.pi),
            beta: PlainStacked::new(&net.beta),
            std: net.std(),
            device,
        })
    }

    /// [`OptionNet::master_critic`] for `obs [B, S]` (row-major): `(log pi_Omega, Q, U)`.
    pub fn master_critic(&self, obs: &[f32], b: usize) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
        let (m, dev) = (self.pi.m, &self.device);
        let rows = |v: Vec<f32>, cols: usize| sa_core::nn::tensor2(v, b, cols, dev);
        let logits = self
            .master_out
            .forward(&self.master_body.forward(obs.to_vec(), b), b);
        let c = self.critic_body.forward(obs.to_vec(), b);
        let (q, u) = (self.q_out.forward(&c, b), self.u_out.forward(&c, b));
        (log_softmax(rows(logits, m), 1), rows(q, m), rows(u, m + 1))
    }

    /// `beta_{o_i}(s_i)` for `obs [B, S]` at `options [B]`: `[B]`, the values of
    /// [`Self::forward`]'s `beta` at those columns.
    pub fn beta_rows(&self, obs: &[f32], b: usize, options: &[usize]) -> Tensor<1> {
        let v: Vec<f32> = self.beta.forward_rows(obs, b, options);
        let v = v.into_iter().map(sigmoid).collect::<Vec<f32>>();
        Tensor::from_data(TensorData::new(v, [b]), &self.device)
    }

    /// The means `[B, A]` of `options [B]` for `obs [B, S]`: [`Self::forward`]'s at those
    /// options.
    pub fn mean_rows(&self, obs: &[f32], b: usize, options: &[usize]) -> Tensor<2> {
        let mut mean = self.pi.forward_rows(obs, b, options);
        activate(&mut mean, Activation::Tanh);
        let a = mean.len() / b.max(1);
        sa_core::nn::tensor2(mean, b, a, &self.device)
    }

    /// The stds `[M, A]`.
    pub fn std(&self) -> Tensor<2> {
        self.std.clone()
    }

    /// [`OptionNet::forward`] for `obs [B, S]` (row-major).
    pub fn forward(&self, obs: &[f32], b: usize) -> OptionOut {
        let (m, dev) = (self.pi.m, &self.device);
        let rows = |v: Vec<f32>, cols: usize| sa_core::nn::tensor2(v, b, cols, dev);
        let (log_master, q, u) = self.master_critic(obs, b);
        // Option means: tanh of each option's MLP, [M, B, A] as burn computes them, seen as
        // [B, M, A].
        let mut mean = self.pi.forward(obs, b);
        activate(&mut mean, Activation::Tanh);
        let a = mean.len() / (m * b).max(1);
        let mean = Tensor::<3>::from_data(TensorData::new(mean, [m, b, a]), dev).swap_dims(0, 1);
        // beta_o(s): [M, B, 1] before the sigmoid, read as [B, M].
        let beta_mb = self.beta.forward(obs, b);
        let beta: Vec<f32> = (0..b * m)
            .map(|i| sigmoid(beta_mb[(i % m) * b + i / m]))
            .collect();
        OptionOut {
            log_master,
            q,
            u,
            mean,
            std: self.std.clone(),
            beta: rows(beta, m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_core::rng::{seeded, uniform};

    /// Guards the option baselines' bit-for-bit rollouts: every output of the plain forward is
    /// `OptionNet::forward`'s exactly, for both gates, M = 4 and 16, one row and several.
    #[test]
    fn plain_option_net_equals_burn_bit_for_bit() {
        let dev = Device::flex();
        for (m, gate) in [
            (4, Activation::Tanh),
            (16, Activation::Relu),
            (4, Activation::Relu),
        ] {
            let mut rng = seeded(m as u64, 3);
            let net = OptionNet::new(17, 6, m, (&[64, 64], gate), &mut rng, &dev);
            let plain = PlainOptionNet::new(&net).expect("flex");
            for b in [1, 3] {
                let obs: Vec<f32> = (0..b * 17)
                    .map(|_| uniform(&mut rng, -2.0, 2.0) as f32)
                    .collect();
                let burn = net.forward(sa_core::nn::tensor2(obs.clone(), b, 17, &dev));
                let ours = plain.forward(&obs, b);
                let same = |x: Tensor<2>, y: Tensor<2>, what: &str| {
                    assert_eq!(to_vec(x), to_vec(y), "{what}, M={m}, B={b}, {gate:?}")
                };
                same(ours.log_master, burn.log_master, "log_master");
                same(ours.q, burn.q, "q");
                same(ours.u, burn.u, "u");
                same(ours.std, burn.std, "std");
                same(ours.beta, burn.beta, "beta");
                assert_eq!(to_vec(ours.mean), to_vec(burn.mean), "mean, M={m}, B={b}");
            }
        }
    }
}
