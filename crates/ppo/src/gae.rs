//! Generalised advantage estimation and the two value targets.

use crate::config::{PpoConfig, ValueTarget};

/// One rollout of `T` steps of `N` envs, laid out time-major (`index = t * N + n`).
///
/// `next_values[i]` is the value of the state that followed step `i`: the next stored state
/// within an episode, the bootstrap state after the last step, and the *final* observation of an
/// episode that ended at step `i` (used only if it was truncated, not terminated).
pub struct GaeInput<'a> {
    pub num_envs: usize,
    pub rewards: &'a [f32],
    pub values: &'a [f32],
    pub next_values: &'a [f32],
    /// Terminal: the value after this step is 0.
    pub terminated: &'a [bool],
    /// Episode ended (terminated or truncated): advantages do not flow back across it.
    pub done: &'a [bool],
    pub gamma: f32,
    pub lambda: f32,
}

/// Advantages and both value targets.
#[derive(Debug, Clone, PartialEq)]
pub struct GaeOutput {
    /// `A_t = delta_t + gamma lambda (1 - done_t) A_{t+1}`,
    /// `delta_t = r_t + gamma (1 - term_t) V(s_{t+1}) - V(s_t)`.
    pub advantages: Vec<f32>,
    /// The lambda-return `A_t + V(s_t)` (CleanRL, SB3).
    pub lambda_returns: Vec<f32>,
    /// DAC's discounted bootstrapped return `R_t = r_t + gamma (1 - term_t) R_{t+1}`, with
    /// `R_{t+1}` replaced by `V(s_{t+1})` after the last step and after a truncation.
    pub discounted_returns: Vec<f32>,
}

/// Run GAE backwards over every env column.
pub fn gae(input: &GaeInput) -> GaeOutput {
    let len = input.rewards.len();
    let n = input.num_envs;
    assert!(
        n > 0 && len % n == 0,
        "gae: length {len} is not a multiple of {n} envs"
    );
    for (name, l) in [
        ("values", input.values.len()),
        ("next_values", input.next_values.len()),
        ("terminated", input.terminated.len()),
        ("done", input.done.len()),
    ] {
        assert_eq!(l, len, "gae: {name} has length {l}, rewards {len}");
    }
    let steps = len / n;
    let (g, lam) = (input.gamma, input.lambda);
    let mut adv = vec![0f32; len];
    let mut ret = vec![0f32; len];
    for e in 0..n {
        let mut next_adv = 0f32;
        let mut next_ret = 0f32;
        for t in (0..steps).rev() {
            let i = t * n + e;
            let not_term = if input.terminated[i] { 0.0 } else { 1.0 };
            let cont = if input.done[i] { 0.0 } else { 1.0 };
            let delta = input.rewards[i] + g * not_term * input.next_values[i] - input.values[i];
            next_adv = delta + g * lam * cont * next_adv;
            adv[i] = next_adv;
            let boot = if input.done[i] || t == steps - 1 {
                input.next_values[i]
            } else {
                next_ret
            };
            next_ret = input.rewards[i] + g * not_term * boot;
            ret[i] = next_ret;
        }
    }
    let lambda_returns = adv.iter().zip(input.values).map(|(a, v)| a + v).collect();
    GaeOutput {
        advantages: adv,
        lambda_returns,
        discounted_returns: ret,
    }
}

/// `(x - mean) / (std + 1e-8)` with the Bessel-corrected std (torch's `std`), in place.
pub fn normalize(x: &mut [f32]) {
    let n = x.len();
    if n < 2 {
        return;
    }
    let mean = x.iter().map(|v| *v as f64).sum::<f64>() / n as f64;
    let var = x.iter().map(|v| (*v as f64 - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
    let std = var.sqrt();
    for v in x.iter_mut() {
        *v = ((*v as f64 - mean) / (std + 1e-8)) as f32;
    }
}

/// The value of the next state for every step of a rollout (`len = steps x n`): `values[i + n]`
/// inside the rollout, and `boot` at the indices `boot_at` (truncated episodes' final states
/// and the states after the rollout).
pub fn next_values(values: &[f32], n: usize, boot_at: &[usize], boot: &[f32]) -> Vec<f32> {
    let len = values.len();
    let mut next = vec![0f32; len];
    next[..len.saturating_sub(n)].copy_from_slice(&values[n.min(len)..]);
    for (i, v) in boot_at.iter().zip(boot) {
        next[*i] = *v;
    }
    next
}

/// GAE (docs/decisions.md §1.4) over a rollout: the advantages (normalised if
/// `ppo.normalize_advantages`) and the value target `ppo.value_target` selects.
pub fn advantages_and_returns(
    num_envs: usize,
    rewards: &[f32],
    (values, next): (&[f32], &[f32]),
    (terminated, done): (&[bool], &[bool]),
    ppo: &PpoConfig,
) -> (Vec<f32>, Vec<f32>) {
    let out = gae(&GaeInput {
        num_envs,
        rewards,
        values,
        next_values: next,
        terminated,
        done,
        gamma: ppo.gamma as f32,
        lambda: ppo.gae_lambda as f32,
    });
    let mut adv = out.advantages;
    if ppo.normalize_advantages {
        normalize(&mut adv);
    }
    let ret = match ppo.value_target {
        ValueTarget::LambdaReturn => out.lambda_returns,
        ValueTarget::DiscountedReturn => out.discounted_returns,
    };
    (adv, ret)
}
