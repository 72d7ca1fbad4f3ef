//! PPOC (docs/decisions.md §2.4; DAC's `PPOC_agent.py`): option-critic with PPO inside the
//! options. Options come from `pi_hat(. | s, o_prev)`; the critic is `Q_Omega(s, o)`. Per
//! minibatch the loss is the sum of the intra-option PPO clip objective, the termination
//! gradient with the regulariser xi, the critic's squared error, and the master policy's plain
//! policy gradient with an entropy bonus.

use crate::options::{
    Core, OptionNet, OptionRollout, OptionsConfig, continuation, delegate_to_core, groups_at,
    mean_entropy, pick, prev_or_zero, sample_actions, sample_options, stored_log,
};
use burn::tensor::Device;
use sa_core::Space;
use sa_core::nn::to_vec;
use sa_core::rng::Rng;
use sa_ppo::util::{float1, float2, int1};
use sa_ppo::{
    Agent, Epochs, Loss, Metrics, PpoConfig, UpdateError, advantages_and_returns,
    clipped_surrogate, next_values, value_loss,
};
use sa_run::metrics::SKILL_ENTROPY;

/// What PPOC stores per step besides the shared rollout.
#[derive(Default)]
struct Stored {
    /// `log pi_{o_t}(a_t | s_t)` (`log(p + 1e-5)` under `dac_compat`).
    log_pi: Vec<f32>,
    /// `Q_Omega(s_t, o_t)`.
    q_o: Vec<f32>,
    /// The entropy of each step's option distribution (`policy/skill_entropy`).
    skill_entropy: Vec<f64>,
}

/// The PPOC agent.
pub struct PpocAgent {
    core: Core,
    stored: Stored,
}

impl PpocAgent {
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

    /// Returns (options, raw actions, `log pi_o(a)`, `Q(s, o)`).
    fn policy_step(
        &mut self,
        obs: &[f32],
        rng: &mut Rng,
        deterministic: bool,
    ) -> (Vec<usize>, Vec<f32>, Vec<f32>, Vec<f32>, f64) {
        let (s, m) = (self.core.obs_dim, self.core.m());
        let n = obs.len() / s;
        self.core.track.ensure(m, n);
        let prev = self.core.track.prev_i64();
        let compat = self.core.opt.dac_compat;
        let out = self.core.acting(obs);
        let dev = out.device();
        let pi_hat = out.continuation(out.log_master().exp(), &prev, compat);
        let pi_hat = to_vec(pi_hat);
        let entropy = mean_entropy(&pi_hat, m);
        let options = sample_options(&pi_hat, m, rng, deterministic);
        let mean = out.mean_at(&options);
        let std = to_vec(out.std());
        let raw = sample_actions(&to_vec(mean.clone()), &std, &options, rng, deterministic);
        let aw = raw.len() / n.max(1);
        let log_pi = to_vec(out.log_pi_at(float2(raw.clone(), aw, &dev), &options, mean));
        let o_t = int1(options.iter().map(|o| *o as i64).collect(), &dev);
        let q_o = to_vec(pick(out.q(), o_t));
        (options, raw, log_pi, q_o, entropy)
    }
}

impl Agent for PpocAgent {
    delegate_to_core!("ppoc");

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64> {
        let compat = self.core.opt.dac_compat;
        let (options, raw, log_pi, q_o, entropy) = self.policy_step(obs, rng, false);
        self.stored.skill_entropy.push(entropy);
        self.stored
            .log_pi
            .extend(log_pi.into_iter().map(|l| stored_log(l, compat)));
        self.stored.q_o.extend(q_o);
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
        let (ppo, opt) = (self.core.ppo.clone(), self.core.opt.clone());

        // Bootstrap Q(s', o') with a fresh o' ~ pi_hat(. | s', o_t); GAE (§1.4) on Q(s_t, o_t).
        let (boot_obs, boot_at) = buf.bootstrap_states(next_obs, n, s);
        let boot = if boot_at.is_empty() {
            Vec::new()
        } else {
            let dev = actor.q_out.weight.val().device();
            let out = actor.forward(float2(boot_obs, s, &dev));
            let prev: Vec<i64> = boot_at.iter().map(|i| option[*i]).collect();
            let pi_hat = continuation(out.log_master.exp(), out.beta, &prev, opt.dac_compat, &dev);
            let fresh = sample_options(&to_vec(pi_hat), m, rng, false);
            to_vec(pick(
                out.q,
                int1(fresh.iter().map(|o| *o as i64).collect(), &dev),
            ))
        };
        let (terminated, done) = buf.flags(ppo.truncation_as_termination);
        let (adv, returns) = advantages_and_returns(
            n,
            &buf.reward,
            (&st.q_o, &next_values(&st.q_o, n, &boot_at, &boot)),
            (&terminated, &done),
            &ppo,
        );

        let d = &self.core.device();
        let obs_t = float2(buf.obs, s, d);
        let act_t = float2(buf.action, aw, d);
        let opt_t = int1(option.clone(), d);
        // o_{t-1} as an index (0 at starts, where the termination term is masked out).
        let not_start: Vec<f32> = prev
            .iter()
            .map(|p| if (*p as usize) < m { 1.0 } else { 0.0 })
            .collect();
        let prev_at = prev_or_zero(&prev, m);
        let prev_t = int1(prev_at.clone(), d);
        let not_start_t = float1(not_start, d);
        let (old_t, adv_t, ret_t) = (float1(st.log_pi, d), float1(adv, d), float1(returns, d));
        let plan = Epochs::of(&ppo, len, self.core.track.updates);
        let phase = self.core.learner.epochs(rng, plan, |net, mb| {
            let o_t = mb.take(&opt_t);
            let o_prev = mb.take(&prev_t);
            let obs = mb.take(&obs_t);
            let (log_master, q, _) = net.master_critic(obs.clone());
            let adv = mb.take(&adv_t);

            // 1. Intra-option PPO clip on pi_{o_t}(a_t | s_t) (each row's option alone).
            let o_g = groups_at(&option, mb, m);
            let log_pi = net.log_pi_at(obs.clone(), mb.take(&act_t), &o_g);
            let log_pi = if opt.dac_compat {
                (log_pi.exp() + 1e-5).log()
            } else {
                log_pi
            };
            let pg = clipped_surrogate(log_pi, mb.take(&old_t), adv.clone(), ppo.clip_ratio);
            // 2. Termination: beta_{o_{t-1}}(s_t) [Q(s_t, o_{t-1}) - V(s_t) + xi], bracket detached,
            //    V(s_t) = sum_o pi_Omega(o | s_t) Q(s_t, o).
            let master = log_master.clone().exp();
            let v = (master.clone() * q.clone()).sum_dim(1).reshape([mb.len()]);
            let adv_beta = (pick(q.clone(), o_prev) - v + opt.xi).detach();
            let beta = net.beta_at(obs, &groups_at(&prev_at, mb, m));
            let termination = (beta * adv_beta * mb.take(&not_start_t)).mean();
            // 3. Critic 1/2 (Q(s_t, o_t) - R_t)^2.
            let value = value_loss(pick(q, o_t.clone()), mb.take(&ret_t));
            // 4. Master policy: plain policy gradient with A_t on every step, entropy bonus.
            let master_pg = (pick(log_master.clone(), o_t) * adv).mean().neg();
            let master_entropy = (master * log_master).sum_dim(1).neg().mean();
            let total = pg.loss.clone()
                + termination.clone()
                + value.clone().mul_scalar(ppo.value_coef)
                + master_pg.clone()
                - master_entropy.clone().mul_scalar(opt.ppoc_entropy_coef);
            Loss::new(total)
                .part("losses/policy_loss", pg.loss)
                .part("losses/termination_loss", termination)
                .part("losses/value_loss", value)
                .part("losses/master_policy_loss", master_pg)
                .part("losses/option_entropy", master_entropy)
                .part("losses/approx_kl", pg.approx_kl)
                .part("losses/clipfrac", pg.clipfrac)
        })?;
        let mut metrics = phase.metrics;
        let steps = st.skill_entropy.len().max(1) as f64;
        metrics.push((
            SKILL_ENTROPY.into(),
            st.skill_entropy.iter().sum::<f64>() / steps,
        ));
        Ok(self
            .core
            .finish_update(metrics, &phase.grad_norms, (&prev, &option), action_std))
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let (options, raw, ..) = self.policy_step(obs, rng, deterministic);
        self.core.eval_step(&options, &raw)
    }
}
