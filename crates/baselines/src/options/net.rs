//! The shared option network of the DAC code base, `OptionGaussianActorCriticNet`
//! (docs/decisions.md §2.0): a master policy `pi_Omega(o|s)`, one critic body with a
//! `Q_Omega(s, .)` head and a `U(s, .)` head (M + 1 entries, AHP only), and per option its own
//! policy MLP with a `tanh` mean, its own state-independent `std = softplus(param)` and its own
//! termination MLP `beta_o(s) = sigmoid(.)`. All bodies are `FCBody(S -> 64 -> 64, tanh)`,
//! orthogonal init, output layers scaled by 1e-3.
//!
//! The M option MLPs are separate networks, stored stacked (`[M, in, out]` weights) so that all
//! M run in one batched matmul per layer instead of M small ones ([`OptionNet::forward`], for
//! the rollout). The losses read each option MLP at one option per row (the policy at `o_t`, a
//! termination at `o_{t-1}` or `o_t`), so they run each row through that option's MLP alone
//! ([`OptionNet::log_pi_at`], [`OptionNet::beta_at`]; `sa_core::fused::grouped_linear`): the
//! same values to float rounding, with 1/M of the option MLPs' products.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::distributions::DiagGaussianTensor;
use sa_core::fused::{Groups, softplus};
use sa_core::nn::{Activation, Init, Mlp, linear, orthogonal};
use sa_core::rng::Rng;
use sa_ppo::Minibatch;

/// `ln(sqrt(2 pi))`.
const LN_SQRT_2PI: f32 = 0.918_938_5;

/// M separate MLPs with the same shape, evaluated together: `[B, in] -> [M, B, out]`, tanh
/// after every layer (DAC's `FCBody`).
#[derive(Module, Debug)]
pub struct StackedMlp {
    pub weights: Vec<Param<Tensor<3>>>,
    pub biases: Vec<Param<Tensor<3>>>,
    /// Whether the activation also follows the last layer.
    #[module(skip)]
    pub tanh_last: bool,
    /// The gate of every layer (DAC: tanh on MuJoCo, ReLU on the DeepMind Control Suite).
    #[module(skip)]
    pub activation: Activation,
}

impl StackedMlp {
    /// `sizes = [d_in, h1, ...]`; every layer orthogonal with `gain` (the last with `last_gain`).
    #[allow(clippy::too_many_arguments)]
    fn new(
        m: usize,
        sizes: &[usize],
        gain: f64,
        last_gain: f64,
        (tanh_last, activation): (bool, Activation),
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let (mut weights, mut biases) = (Vec::new(), Vec::new());
        let layers = sizes.len() - 1;
        for (l, w) in sizes.windows(2).enumerate() {
            let (d_in, d_out) = (w[0], w[1]);
            let g = if l + 1 == layers { last_gain } else { gain };
            let mut data = vec![0f32; m * d_in * d_out];
            for o in 0..m {
                // PyTorch's orthogonal_ on the [out, in] weight, stored as [in, out].
                let wt = orthogonal(d_out, d_in, rng);
                for r in 0..d_out {
                    for c in 0..d_in {
                        data[o * d_in * d_out + c * d_out + r] = (g * wt[r * d_in + c]) as f32;
                    }
                }
            }
            weights.push(Param::from_data(
                TensorData::new(data, [m, d_in, d_out]),
                device,
            ));
            biases.push(Param::from_data(
                TensorData::new(vec![0f32; m * d_out], [m, 1, d_out]),
                device,
            ));
        }
        Self {
            weights,
            biases,
            tanh_last,
            activation,
        }
    }

    pub fn forward(&self, x: Tensor<2>) -> Tensor<3> {
        // [1, B, in] against [M, in, out]: burn broadcasts the batch dimension of size 1.
        let mut h: Tensor<3> = x.unsqueeze_dim::<3>(0);
        let n = self.weights.len();
        for (l, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            let gate = (l + 1 < n || self.tanh_last).then_some(self.activation);
            h = sa_core::fused::stacked_linear(h, &w.val(), &b.val(), gate);
        }
        h
    }

    /// `[B, in] -> [B, out]`: row `i` through option `groups[i]`'s MLP alone (the rows a loss
    /// reads of [`Self::forward`]'s `[M, B, out]`, without the other M - 1 options' products).
    pub fn forward_at(&self, x: Tensor<2>, groups: &Groups) -> Tensor<2> {
        let n = self.weights.len();
        let mut h = x;
        for (l, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            let gate = (l + 1 < n || self.tanh_last).then_some(self.activation);
            h = sa_core::fused::grouped_linear(h, &w.val(), &b.val(), groups, gate);
        }
        h
    }
}

/// The option network.
#[derive(Module, Debug)]
pub struct OptionNet {
    pub master_body: Mlp,
    pub master_out: Linear,
    pub critic_body: Mlp,
    pub q_out: Linear,
    pub u_out: Linear,
    /// Per option: body + mean head (`[M, B, A]` before tanh).
    pub pi: StackedMlp,
    /// Per option `std = softplus(std_param)`, `[M, A]`, zeros at init (std 0.693).
    pub std_param: Param<Tensor<2>>,
    /// Per option: body + termination head (`[M, B, 1]` before sigmoid).
    pub beta: StackedMlp,
}

/// Everything the algorithms read from one forward pass over `B` states.
pub struct OptionOut {
    /// `log pi_Omega(. | s)`, `[B, M]`.
    pub log_master: Tensor<2>,
    /// `Q_Omega(s, .)`, `[B, M]`.
    pub q: Tensor<2>,
    /// `U(s, .)`, `[B, M + 1]` (the last entry: the value at an episode start).
    pub u: Tensor<2>,
    /// Option means, `[B, M, A]`.
    pub mean: Tensor<3>,
    /// Option stds, `[M, A]`.
    pub std: Tensor<2>,
    /// `beta_o(s)`, `[B, M]`.
    pub beta: Tensor<2>,
}

impl OptionNet {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        num_options: usize,
        (hidden, gate): (&[usize], Activation),
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let (m, hidden_init, out_init) = (
            num_options,
            Init::Orthogonal { gain: 1.0 },
            Init::Orthogonal { gain: 1e-3 },
        );
        let mut sizes = vec![obs_dim];
        sizes.extend(hidden);
        let h = *sizes.last().unwrap_or(&obs_dim);
        let master_body = Mlp::new(&sizes, gate, hidden_init, rng, device);
        let master_out = linear(h, m, out_init, rng, device);
        let critic_body = Mlp::new(&sizes, gate, hidden_init, rng, device);
        let q_out = linear(h, m, out_init, rng, device);
        let u_out = linear(h, m + 1, out_init, rng, device);
        let mut head = sizes.clone();
        head.push(action_dim);
        let pi = StackedMlp::new(m, &head, 1.0, 1e-3, (false, gate), rng, device);
        let std_param = Param::from_data(
            TensorData::new(vec![0f32; m * action_dim], [m, action_dim]),
            device,
        );
        let mut beta_sizes = sizes;
        beta_sizes.push(1);
        let beta = StackedMlp::new(m, &beta_sizes, 1.0, 1e-3, (false, gate), rng, device);
        Self {
            master_body,
            master_out,
            critic_body,
            q_out,
            u_out,
            pi,
            std_param,
            beta,
        }
    }

    pub fn num_options(&self) -> usize {
        self.q_out.weight.shape()[1]
    }

    /// `log pi_Omega(. | s)`, `[B, M]`.
    pub fn log_master(&self, obs: Tensor<2>) -> Tensor<2> {
        sa_core::fused::log_softmax(self.master_body.forward_head(obs, &self.master_out))
    }

    /// `Q_Omega(s, .)`, `[B, M]`.
    pub fn q(&self, obs: Tensor<2>) -> Tensor<2> {
        self.critic_body.forward_head(obs, &self.q_out)
    }

    /// Option means `[B, M, A]`.
    pub fn means(&self, obs: Tensor<2>) -> Tensor<3> {
        sa_core::nn::tanh(self.pi.forward(obs)).swap_dims(0, 1)
    }

    /// Option stds `[M, A]`.
    pub fn std(&self) -> Tensor<2> {
        softplus(self.std_param.val(), 1.0)
    }

    /// `beta_o(s)`, `[B, M]`.
    pub fn betas(&self, obs: Tensor<2>) -> Tensor<2> {
        let [b, _] = obs.dims();
        sigmoid(self.beta.forward(obs))
            .reshape([self.num_options(), b])
            .swap_dims(0, 1)
    }

    /// The outputs shared by all options: `(log pi_Omega(. | s) [B, M], Q_Omega(s, .) [B, M],
    /// U(s, .) [B, M + 1])`, as [`Self::forward`] computes them.
    pub fn master_critic(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
        let log_master = self.log_master(obs.clone());
        let c = self.critic_body.forward(obs);
        let q = sa_core::fused::linear(&self.q_out, c.clone());
        let u = sa_core::fused::linear(&self.u_out, c);
        (log_master, q, u)
    }

    /// The mean `[B, A]` of option `options[i]` at row `i` (only those options' MLPs run).
    pub fn mean_at(&self, obs: Tensor<2>, options: &Groups) -> Tensor<2> {
        sa_core::nn::tanh(self.pi.forward_at(obs, options))
    }

    /// `log pi_{o_i}(a_i | s_i)` of `actions [B, A]` at `options`: `[B]`, with only those
    /// options' MLPs run.
    pub fn log_pi_at(&self, obs: Tensor<2>, actions: Tensor<2>, options: &Groups) -> Tensor<1> {
        let std = self.std().select(0, options.tensor(&obs.device()));
        DiagGaussianTensor::new(self.mean_at(obs, options), std).log_prob(actions)
    }

    /// Entropy of each option's Gaussian: `[M]` (see [`OptionOut::entropy_per_option`]).
    pub fn entropy_per_option(&self) -> Tensor<1> {
        entropy_per_option(self.std())
    }

    /// `beta_{o_i}(s_i)` at `options`: `[B]`, with only those options' MLPs run.
    pub fn beta_at(&self, obs: Tensor<2>, options: &Groups) -> Tensor<1> {
        let [b, _] = obs.dims();
        sigmoid(self.beta.forward_at(obs, options)).reshape([b])
    }

    /// Every output (rollouts, and the losses that read most of them).
    pub fn forward(&self, obs: Tensor<2>) -> OptionOut {
        let (log_master, q, u) = self.master_critic(obs.clone());
        let mean = self.means(obs.clone());
        let std = self.std();
        let beta = self.betas(obs);
        OptionOut {
            log_master,
            q,
            u,
            mean,
            std,
            beta,
        }
    }
}

impl OptionOut {
    pub fn batch(&self) -> usize {
        self.q.dims()[0]
    }

    /// `log pi_o(a | s)` of `actions [B, A]` under every option: `[B, M]` (exact densities,
    /// summed over action dimensions).
    pub fn log_pi_all(&self, actions: Tensor<2>) -> Tensor<2> {
        log_pi_all(self.mean.clone(), self.std.clone(), actions)
    }

    /// `log pi_{o_t}(a_t | s_t)` at the given options: `[B]`.
    pub fn log_pi(&self, actions: Tensor<2>, options: Tensor<1, Int>) -> Tensor<1> {
        pick(self.log_pi_all(actions), options)
    }

    /// Entropy of each option's Gaussian (state-independent std): `[M]`.
    pub fn entropy_per_option(&self) -> Tensor<1> {
        entropy_per_option(self.std.clone())
    }

    /// The mean `[B, A]` of the given options.
    pub fn mean_of(&self, options: Tensor<1, Int>) -> Tensor<2> {
        let [b, _, a] = self.mean.dims();
        self.mean
            .clone()
            .gather(1, options.reshape([b, 1, 1]).expand([b, 1, a]))
            .reshape([b, a])
    }
}

/// `log pi_o(a | s)` of `actions [B, A]` under every option, from the option means `[B, M, A]`
/// and stds `[M, A]`: `[B, M]`.
pub fn log_pi_all(mean: Tensor<3>, std: Tensor<2>, actions: Tensor<2>) -> Tensor<2> {
    sa_core::distributions::log_prob_per_group(mean, std, actions)
}

/// Entropy of each diagonal Gaussian of stds `std [M, A]`: `[M]`.
fn entropy_per_option(std: Tensor<2>) -> Tensor<1> {
    let [m, _] = std.dims();
    (std.log() + (0.5 + LN_SQRT_2PI)).sum_dim(1).reshape([m])
}

/// Rows of a `[B, K]` tensor at per-row column indices: `[B]`.
pub fn pick(t: Tensor<2>, idx: Tensor<1, Int>) -> Tensor<1> {
    let [b, _] = t.dims();
    t.gather(1, idx.reshape([b, 1])).reshape([b])
}

/// The groups of a minibatch's rows for [`OptionNet`]'s per-row options: row `j` takes
/// `per_row[mb.indices[j]]`, an option below `m`.
pub fn groups_at(per_row: &[i64], mb: &Minibatch, m: usize) -> Groups {
    let at: Vec<i64> = mb.indices.iter().map(|i| per_row[*i]).collect();
    Groups::from_i64(&at, m)
}
