//! The option-continuation distribution `pi_hat(o | s, o_prev)` (docs/decisions.md §2.0
//! and §0.3): keep the previous option unless it terminates, then pick from a master policy.

use burn::tensor::{Device, Tensor, TensorData};

/// `pi_hat(. | s, o_prev)`, `[B, M]`, from the master policy's probabilities `master [B, M]` and
/// the terminations `beta [B, M]` (`beta[b, o] = beta_o(s_b)`); `prev[b] = M` marks an episode
/// start, where `pi_hat = master`. Otherwise, by default (exact, sums to 1):
///
/// `pi_hat(o) = (1 - beta_{o_prev}(s)) 1[o = o_prev] + beta_{o_prev}(s) master(o)`
///
/// `dac_compat` reproduces the DAC code's element-wise form `(1 - beta_o) 1[o = o_prev] +
/// beta_o master(o)`, which does not sum to 1.
pub fn continuation(
    master: Tensor<2>,
    beta: Tensor<2>,
    prev: &[i64],
    dac_compat: bool,
    device: &Device,
) -> Tensor<2> {
    let beta = if dac_compat {
        Beta::PerOption(beta)
    } else {
        Beta::AtPrev(prev_beta(beta, prev))
    };
    build(master, beta, prev, false, device)
}

/// [`continuation`]'s exact form from `beta_prev [B]`, each row's `beta_{o_prev}(s)` (any
/// value at an episode start, where it is not read).
pub fn continuation_at(
    master: Tensor<2>,
    beta_prev: Tensor<1>,
    prev: &[i64],
    device: &Device,
) -> Tensor<2> {
    build(master, Beta::AtPrev(beta_prev), prev, false, device)
}

/// The terminations the continuation reads.
enum Beta {
    /// `beta [B, M]`, element-wise (the DAC code's form).
    PerOption(Tensor<2>),
    /// `beta_{o_prev}(s)`, `[B]`.
    AtPrev(Tensor<1>),
}

/// `beta [B, M]` at each row's previous option (at column 0 at a start): `[B]`.
fn prev_beta(beta: Tensor<2>, prev: &[i64]) -> Tensor<1> {
    let [b, m] = beta.dims();
    let idx = super::prev_or_zero(prev, m);
    let idx = Tensor::from_data(TensorData::new(idx, [b, 1]), &beta.device());
    beta.gather(1, idx).reshape([b])
}

/// `pi_hat` as the DAC code's update recomputes it on a minibatch (`ASquaredC_PPO_agent.py`,
/// `compute_pi_hat` called from `learn`): the element-wise form of `dac_compat`, but its
/// one-hot `mask[worker_index, prev_option] = 1` is indexed with the rollout's worker index,
/// `[0]` with one worker, which broadcasts against the minibatch's `o_{t-1}`: row 0 gets a one
/// at every `o_{t-1}` of the minibatch, every other row none (`pi_hat = beta * master` there).
/// Episode starts still use the master policy. `options.dac_pi_hat_row0_bug`; the starts' own
/// `o_{t-1}` (the DAC code keeps the last episode's option there, we keep `M`) add nothing to
/// row 0 here.
pub fn continuation_dac_code_update(
    master: Tensor<2>,
    beta: Tensor<2>,
    prev: &[i64],
    device: &Device,
) -> Tensor<2> {
    build(master, Beta::PerOption(beta), prev, true, device)
}

fn build(
    master: Tensor<2>,
    beta: Beta,
    prev: &[i64],
    row0_bug: bool,
    device: &Device,
) -> Tensor<2> {
    let [b, m] = master.dims();
    let mut onehot = vec![0f32; b * m];
    let mut start = vec![0f32; b];
    for (i, &p) in prev.iter().enumerate() {
        if p as usize >= m {
            start[i] = 1.0;
        } else {
            let row = if row0_bug { 0 } else { i };
            onehot[row * m + p as usize] = 1.0;
        }
    }
    let onehot: Tensor<2> = Tensor::from_data(TensorData::new(onehot, [b, m]), device);
    let start: Tensor<2> = Tensor::from_data(TensorData::new(start, [b, 1]), device);
    let beta_used = match beta {
        Beta::PerOption(beta) => beta,
        // beta_{o_prev}(s) in every column
        Beta::AtPrev(beta) => beta.reshape([b, 1]).expand([b, m]),
    };
    let keep = (beta_used.clone().neg() + 1.0) * onehot + beta_used * master.clone();
    start.clone() * master + (start.neg() + 1.0) * keep
}
