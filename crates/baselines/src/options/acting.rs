//! The acting step's outputs, evaluated as the algorithm reads them.
//!
//! An option agent acts in two stages: the continuation distribution needs the master policy
//! (or `Q`) and one termination per row, `beta_{o_{t-1}}(s_t)`; only after the option is
//! sampled does it read that option's policy. On the plain copy ([`PlainOptionNet`]) each
//! option MLP runs only where a row reads it, on all the step's rows as in the full forward, so
//! every value is the full forward's bit for bit (`acting_reads_equal_the_full_forward`). Off
//! burn-flex the inference copy's full forward is read instead.

use super::{OptionOut, PlainOptionNet, continuation, continuation_at, pick, prev_or_zero};
use burn::tensor::{Device, Tensor};
use sa_core::distributions::DiagGaussianTensor;
use sa_ppo::util::int1;

/// One acting step's forward over `n` rows of observations.
pub enum Acting<'a> {
    /// Every output of the inference copy's forward pass.
    Full(OptionOut),
    /// The plain copy: the master policy and the critic now, each option's MLPs when read.
    Plain {
        net: &'a PlainOptionNet,
        obs: &'a [f32],
        n: usize,
        log_master: Tensor<2>,
        q: Tensor<2>,
        u: Tensor<2>,
    },
}

impl<'a> Acting<'a> {
    /// The plain copy's shared outputs for `obs [n, S]`.
    pub fn plain(net: &'a PlainOptionNet, obs: &'a [f32], n: usize) -> Self {
        let (log_master, q, u) = net.master_critic(obs, n);
        Acting::Plain {
            net,
            obs,
            n,
            log_master,
            q,
            u,
        }
    }

    /// `log pi_Omega(. | s)`, `[n, M]`.
    pub fn log_master(&self) -> Tensor<2> {
        match self {
            Acting::Full(out) => out.log_master.clone(),
            Acting::Plain { log_master, .. } => log_master.clone(),
        }
    }

    /// `Q_Omega(s, .)`, `[n, M]`.
    pub fn q(&self) -> Tensor<2> {
        match self {
            Acting::Full(out) => out.q.clone(),
            Acting::Plain { q, .. } => q.clone(),
        }
    }

    /// `U(s, .)`, `[n, M + 1]`.
    pub fn u(&self) -> Tensor<2> {
        match self {
            Acting::Full(out) => out.u.clone(),
            Acting::Plain { u, .. } => u.clone(),
        }
    }

    /// The option stds, `[M, A]`.
    pub fn std(&self) -> Tensor<2> {
        match self {
            Acting::Full(out) => out.std.clone(),
            Acting::Plain { net, .. } => net.std(),
        }
    }

    pub fn device(&self) -> Device {
        self.q().device()
    }

    /// `beta_{o_i}(s_i)` at `options [n]`: `[n]`.
    pub fn beta_at(&self, options: &[usize]) -> Tensor<1> {
        match self {
            Acting::Full(out) => pick(out.beta.clone(), index(options, &out.q.device())),
            Acting::Plain { net, obs, n, .. } => net.beta_rows(obs, *n, options),
        }
    }

    /// Every option's `beta_o(s)`, `[n, M]`.
    pub fn betas(&self, m: usize) -> Tensor<2> {
        match self {
            Acting::Full(out) => out.beta.clone(),
            Acting::Plain { n, .. } => {
                Tensor::stack((0..m).map(|o| self.beta_at(&vec![o; *n])).collect(), 1)
            }
        }
    }

    /// The means `[n, A]` of `options [n]`.
    pub fn mean_at(&self, options: &[usize]) -> Tensor<2> {
        match self {
            Acting::Full(out) => out.mean_of(index(options, &out.q.device())),
            Acting::Plain { net, obs, n, .. } => net.mean_rows(obs, *n, options),
        }
    }

    /// `log pi_{o_i}(a_i | s_i)` of `actions [n, A]` at `options [n]`, whose means
    /// [`Self::mean_at`] returned as `mean`: `[n]` (the full forward reads its own means).
    pub fn log_pi_at(&self, actions: Tensor<2>, options: &[usize], mean: Tensor<2>) -> Tensor<1> {
        let idx = index(options, &self.device());
        match self {
            Acting::Full(out) => out.log_pi(actions, idx),
            Acting::Plain { .. } => {
                let std = self.std().select(0, idx);
                DiagGaussianTensor::new(mean, std).log_prob(actions)
            }
        }
    }

    /// `pi_hat(. | s, o_prev)` from `master [n, M]` (the master policy's probabilities, or OC's
    /// epsilon-greedy ones): the exact form reads `beta_{o_prev}(s)` alone, `dac_compat`'s
    /// element-wise form every option's.
    pub fn continuation(&self, master: Tensor<2>, prev: &[i64], dac_compat: bool) -> Tensor<2> {
        let dev = self.device();
        let [_, m] = master.dims();
        if dac_compat {
            return continuation(master, self.betas(m), prev, true, &dev);
        }
        let at: Vec<usize> = prev_or_zero(prev, m).iter().map(|p| *p as usize).collect();
        continuation_at(master, self.beta_at(&at), prev, &dev)
    }
}

fn index(options: &[usize], device: &Device) -> Tensor<1, burn::tensor::Int> {
    int1(options.iter().map(|o| *o as i64).collect(), device)
}

#[cfg(test)]
mod tests {
    use super::super::OptionNet;
    use super::*;
    use sa_core::nn::{Activation, tensor2, to_vec};
    use sa_core::rng::{seeded, uniform};

    /// Guards the option baselines' bit-for-bit rollouts: what an acting step reads of the plain
    /// copy, option by option, is the full forward's (and the burn network's) exactly: the
    /// terminations and means at per-row options, the log-densities, every beta, and both forms
    /// of the continuation, for M = 4 and 16 and one row or several.
    #[test]
    fn acting_reads_equal_the_full_forward() {
        let dev = Device::flex();
        for (m, gate) in [(4, Activation::Tanh), (16, Activation::Relu)] {
            let mut rng = seeded(m as u64, 5);
            let net = OptionNet::new(11, 3, m, (&[64, 64], gate), &mut rng, &dev);
            let plain = PlainOptionNet::new(&net).expect("flex");
            for n in [1, 3] {
                let obs: Vec<f32> = (0..n * 11)
                    .map(|_| uniform(&mut rng, -2.0, 2.0) as f32)
                    .collect();
                let options: Vec<usize> = (0..n).map(|i| (i * 5 + 1) % m).collect();
                let prev: Vec<i64> = (0..n).map(|i| if i == 1 { m as i64 } else { 2 }).collect();
                let raw: Vec<f32> = (0..n * 3)
                    .map(|_| uniform(&mut rng, -1.0, 1.0) as f32)
                    .collect();
                let full = Acting::Full(net.forward(tensor2(obs.clone(), n, 11, &dev)));
                let lazy = Acting::plain(&plain, &obs, n);
                let what = |w: &str| format!("{w}, M = {m}, n = {n}");
                let same = |a: Vec<f32>, b: Vec<f32>, w: &str| {
                    let bits = |v: Vec<f32>| v.into_iter().map(f32::to_bits).collect::<Vec<_>>();
                    assert_eq!(bits(a), bits(b), "{}", what(w))
                };
                same(
                    to_vec(lazy.log_master()),
                    to_vec(full.log_master()),
                    "log_master",
                );
                same(to_vec(lazy.q()), to_vec(full.q()), "q");
                same(to_vec(lazy.u()), to_vec(full.u()), "u");
                same(
                    to_vec(lazy.beta_at(&options)),
                    to_vec(full.beta_at(&options)),
                    "beta_at",
                );
                same(to_vec(lazy.betas(m)), to_vec(full.betas(m)), "betas");
                let (mean_l, mean_f) = (lazy.mean_at(&options), full.mean_at(&options));
                same(to_vec(mean_l.clone()), to_vec(mean_f.clone()), "mean_at");
                let acts = tensor2(raw, n, 3, &dev);
                same(
                    to_vec(lazy.log_pi_at(acts.clone(), &options, mean_l)),
                    to_vec(full.log_pi_at(acts, &options, mean_f)),
                    "log_pi_at",
                );
                for compat in [false, true] {
                    same(
                        to_vec(lazy.continuation(lazy.log_master().exp(), &prev, compat)),
                        to_vec(full.continuation(full.log_master().exp(), &prev, compat)),
                        "continuation",
                    );
                }
            }
        }
    }
}
