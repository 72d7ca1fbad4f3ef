//! AHP+PPO (docs/decisions.md §2.3; DAC's `AHP_PPO_agent.py`): the option framework as one
//! augmented MDP whose action is `(b, o, a)`: stop or continue, the option, the primitive
//! action, learned with one PPO objective on their joint probability. Its value is
//! `V(s_t, o_{t-1}) = U(s_t)[o_{t-1}]` (`U(s_t)[M]` at an episode start).

use crate::options::{
    Core, OptionNet, OptionRollout, OptionsConfig, delegate_to_core, groups_at, pick, prev_or_zero,
    sample_actions, sample_options,
};
use burn::tensor::{Device, Tensor};
use sa_core::Space;
use sa_core::nn::to_vec;
use sa_core::rng::{Rng, uniform};
use sa_ppo::util::{float1, float2, int1};
use sa_ppo::{
    Agent, Epochs, Loss, Metrics, PPO_NAMES, PpoConfig, UpdateError, advantages_and_returns,
    clipped_surrogate, next_values, value_loss,
};

/// `log p(b, o, a | s, o_prev)` of the augmented action, `[B]`:
///
/// `p = [b ? beta : 1 - beta] * [b ? pi_Omega(o | s) : 1[o = o_prev]] * pi_o(a | s)`
///
/// with `beta = beta_{o_prev}(s)`. `stop`, `start`: 1.0 or 0.0 per row. At an episode start
/// `b = 1` is forced, so by default the beta factor is left out there (probability 1); under
/// `dac_compat` it is multiplied in and the result is `log(p + 1e-5)`, as the DAC code does.
pub fn ahp_log_joint(
    stop: Tensor<1>,
    start: Tensor<1>,
    beta: Tensor<1>,
    log_master_o: Tensor<1>,
    log_pi_a: Tensor<1>,
    dac_compat: bool,
) -> Tensor<1> {
    let not_stop = stop.clone().neg() + 1.0;
    if dac_compat {
        let f_beta = stop.clone() * beta.clone() + not_stop.clone() * (beta.neg() + 1.0);
        let f_master = stop * log_master_o.exp() + not_stop;
        return (f_beta * f_master * log_pi_a.exp() + 1e-5).log();
    }
    let log_beta = stop.clone() * beta.clone().clamp_min(1e-30).log()
        + not_stop * (beta.neg() + 1.0).clamp_min(1e-30).log();
    (start.neg() + 1.0) * log_beta + stop * log_master_o + log_pi_a
}

/// What AHP stores per step besides the shared rollout.
#[derive(Default)]
struct Stored {
    /// `b_t` (1.0 = the previous option stopped; forced at starts).
    stop: Vec<f32>,
    log_p: Vec<f32>,
    /// `V(s_t, o_{t-1}) = U(s_t)[o_{t-1}]`.
    value: Vec<f32>,
}

/// The AHP+PPO agent.
pub struct AhpAgent {
    core: Core,
    stored: Stored,
}

/// Float 0/1 rows for `start` (previous option `M`).
fn starts(prev: &[i64], m: usize) -> Vec<f32> {
    prev.iter()
        .map(|p| if *p as usize >= m { 1.0 } else { 0.0 })
        .collect()
}

/// Where to read `beta`: the previous option (the current one under `dac_compat`, its quirk),
/// and the current one at starts (masked out there by default, multiplied in under
/// `dac_compat`).
fn beta_index(prev: &[i64], option: &[i64], m: usize, compat: bool) -> Vec<i64> {
    prev.iter()
        .zip(option)
        .map(|(p, o)| if compat || *p as usize >= m { *o } else { *p })
        .collect()
}

impl AhpAgent {
    pub fn new(
        obs_dim: usize,
        action_space: Space,
        opt: OptionsConfig,
        ppo: PpoConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        Self {
            core: Core::new(obs_dim, action_space, opt, ppo, rng, device),
            stored: Stored::default(),
        }
    }

    pub fn net(&self) -> &OptionNet {
        self.core.net()
    }

    /// Returns (stops, options, raw actions, joint log p, values).
    #[allow(clippy::type_complexity)]
    fn policy_step(
        &mut self,
        obs: &[f32],
        rng: &mut Rng,
        deterministic: bool,
    ) -> (Vec<f32>, Vec<usize>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let (s, m) = (self.core.obs_dim, self.core.m());
        let n = obs.len() / s;
        self.core.track.ensure(m, n);
        let prev = self.core.track.prev_i64();
        let compat = self.core.opt.dac_compat;
        let out = self.core.acting(obs);
        let dev = out.device();
        // beta_{o_{t-1}}(s_t) (read only where the previous option can stop).
        let at_prev: Vec<usize> = prev_or_zero(&prev, m).iter().map(|p| *p as usize).collect();
        let beta_prev = out.beta_at(&at_prev);
        let (beta, master) = (to_vec(beta_prev.clone()), to_vec(out.log_master().exp()));
        let candidates = sample_options(&master, m, rng, deterministic);
        let mut stops = Vec::with_capacity(n);
        let mut options = Vec::with_capacity(n);
        for i in 0..n {
            let p = prev[i] as usize;
            let stop = p >= m || {
                let b = beta[i];
                if deterministic {
                    b > 0.5
                } else {
                    uniform(rng, 0.0, 1.0) < b as f64
                }
            };
            stops.push(if stop { 1.0 } else { 0.0 });
            options.push(if stop { candidates[i] } else { p });
        }
        let o_i64: Vec<i64> = options.iter().map(|o| *o as i64).collect();
        let o_t = int1(o_i64.clone(), &dev);
        let mean = out.mean_at(&options);
        let std = to_vec(out.std());
        let raw = sample_actions(&to_vec(mean.clone()), &std, &options, rng, deterministic);
        let aw = raw.len() / n.max(1);
        let beta_idx: Vec<usize> = beta_index(&prev, &o_i64, m, compat)
            .iter()
            .map(|b| *b as usize)
            .collect();
        let beta = if beta_idx == at_prev {
            beta_prev
        } else {
            out.beta_at(&beta_idx)
        };
        let log_p = ahp_log_joint(
            float1(stops.clone(), &dev),
            float1(starts(&prev, m), &dev),
            beta,
            pick(out.log_master(), o_t.clone()),
            out.log_pi_at(float2(raw.clone(), aw, &dev), &options, mean),
            compat,
        );
        let u_idx = int1(prev.clone(), &dev); // M at starts: U's extra entry
        let value = to_vec(pick(out.u(), u_idx));
        (stops, options, raw, to_vec(log_p), value)
    }
}

impl Agent for AhpAgent {
    delegate_to_core!("ahp");

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64> {
        let (stops, options, raw, log_p, value) = self.policy_step(obs, rng, false);
        self.stored.stop.extend(stops);
        self.stored.log_p.extend(log_p);
        self.stored.value.extend(value);
        self.core.push_step(obs, &options, &raw)
    }

    fn update(&mut self, next_obs: &[f32], rng: &mut Rng) -> Result<Metrics, UpdateError> {
        let OptionRollout {
            base: buf,
            prev,
            option,
        } = std::mem::take(&mut self.core.buf);
        let action_std = self.core.acted_std(&option);
        let st = std::mem::take(&mut self.stored);
        let (s, m) = (self.core.obs_dim, self.core.m());
        let n = self.core.track.prev.len();
        let len = buf.len();
        let aw = buf.action.len() / len.max(1);
        let actor = self.core.actor();
        let (ppo, compat) = (self.core.ppo.clone(), self.core.opt.dac_compat);

        // Bootstrap V(s', o_t) = U(s')[o_t]; GAE (§1.4) on V(s_t, o_{t-1}).
        let (boot_obs, boot_at) = buf.bootstrap_states(next_obs, n, s);
        let boot = if boot_at.is_empty() {
            Vec::new()
        } else {
            let dev = actor.q_out.weight.val().device();
            let u = actor.forward(float2(boot_obs, s, &dev)).u;
            to_vec(pick(
                u,
                int1(boot_at.iter().map(|i| option[*i]).collect(), &dev),
            ))
        };
        let (terminated, done) = buf.flags(ppo.truncation_as_termination);
        let (adv, returns) = advantages_and_returns(
            n,
            &buf.reward,
            (&st.value, &next_values(&st.value, n, &boot_at, &boot)),
            (&terminated, &done),
            &ppo,
        );

        let d = &self.core.device();
        let obs_t = float2(buf.obs, s, d);
        let act_t = float2(buf.action, aw, d);
        let opt_t = int1(option.clone(), d);
        let u_idx_t = int1(prev.clone(), d);
        let beta_idx = beta_index(&prev, &option, m, compat);
        let (stop_t, start_t) = (float1(st.stop, d), float1(starts(&prev, m), d));
        let (old_t, adv_t, ret_t) = (float1(st.log_p, d), float1(adv, d), float1(returns, d));
        let plan = Epochs::of(&ppo, len, self.core.track.updates);
        let phase = self.core.learner.epochs(rng, plan, |net, mb| {
            let (obs, o_t) = (mb.take(&obs_t), mb.take(&opt_t));
            let (log_master, _, u) = net.master_critic(obs.clone());
            // One PPO objective on the joint (b, o, a) with the stored b_t, o_{t-1}, o_t, a_t;
            // each row's beta and policy at its own option only.
            let log_p = ahp_log_joint(
                mb.take(&stop_t),
                mb.take(&start_t),
                net.beta_at(obs.clone(), &groups_at(&beta_idx, mb, m)),
                pick(log_master, o_t.clone()),
                net.log_pi_at(obs, mb.take(&act_t), &groups_at(&option, mb, m)),
                compat,
            );
            let pg = clipped_surrogate(log_p, mb.take(&old_t), mb.take(&adv_t), ppo.clip_ratio);
            let v = pick(u, mb.take(&u_idx_t));
            let value = value_loss(v, mb.take(&ret_t));
            Loss::actor_critic(pg, value, ppo.value_coef, PPO_NAMES)
        })?;
        Ok(self.core.finish_update(
            phase.metrics,
            &phase.grad_norms,
            (&prev, &option),
            action_std,
        ))
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let (_, options, raw, ..) = self.policy_step(obs, rng, deterministic);
        self.core.eval_step(&options, &raw)
    }
}
