//! DAC+PPO (docs/decisions.md §2.2; DAC's `ASquaredC_PPO_agent.py`): the option framework as two
//! augmented MDPs on one option network, each learned with PPO.
//!
//! - high MDP: state `(s_t, o_{t-1})`, action `o_t ~ pi_hat(. | s_t, o_{t-1})`, value
//!   `v_hat_t = sum_o pi_hat(o) Q_Omega(s_t, o)`;
//! - low MDP: state `(s_t, o_t)`, action `a_t ~ pi_{o_t}(. | s_t)`, value `v_bar_t = Q_Omega(s_t, o_t)`.
//!
//! Each iteration optimises the two, one after the other in random order, `dac_epochs` (5)
//! epochs each, with their own advantages. The value targets are as after the reference's fix
//! `a32cecf`: the high MDP regresses on returns bootstrapped from `v_hat`, the low MDP on returns
//! bootstrapped from `v_bar` (before it, the two were swapped; [`dac_targets`] guards this).

use crate::options::{
    Core, OptionNet, OptionRollout, OptionsConfig, continuation, continuation_at,
    continuation_dac_code_update, delegate_to_core, groups_at, mean_entropy, pick, prev_or_zero,
    sample_actions, sample_options, stored_log,
};
use burn::tensor::{Device, Tensor};
use sa_core::Space;
use sa_core::nn::to_vec;
use sa_core::rng::{Rng, uniform};
use sa_ppo::util::{float1, float2, int1};
use sa_ppo::{
    Agent, Epochs, Loss, Metrics, PpoConfig, UpdateError, advantages_and_returns,
    clipped_surrogate, next_values, normalize, value_loss,
};
use sa_run::metrics::SKILL_ENTROPY;

/// Advantages and value targets of both augmented MDPs.
#[derive(Debug, Clone, PartialEq)]
pub struct DacTargets {
    /// High MDP (the option is the action): `A^hat`, from `v_hat`.
    pub adv_hat: Vec<f32>,
    pub ret_hat: Vec<f32>,
    /// Low MDP (the primitive action is the action): `A^bar`, from `v_bar`.
    pub adv_bar: Vec<f32>,
    pub ret_bar: Vec<f32>,
}

/// GAE (§1.4) twice: with `v_hat` for the high MDP and with `v_bar` for the low MDP.
#[allow(clippy::too_many_arguments)]
pub fn dac_targets(
    num_envs: usize,
    rewards: &[f32],
    (v_hat, next_hat): (&[f32], &[f32]),
    (v_bar, next_bar): (&[f32], &[f32]),
    terminated: &[bool],
    done: &[bool],
    ppo: &PpoConfig,
) -> DacTargets {
    // Normalisation is the caller's (the update normalises, the regression test reads raw values).
    let raw = PpoConfig {
        normalize_advantages: false,
        ..ppo.clone()
    };
    let run = |values: &[f32], next: &[f32]| {
        advantages_and_returns(num_envs, rewards, (values, next), (terminated, done), &raw)
    };
    let (adv_hat, ret_hat) = run(v_hat, next_hat);
    let (adv_bar, ret_bar) = run(v_bar, next_bar);
    DacTargets {
        adv_hat,
        ret_hat,
        adv_bar,
        ret_bar,
    }
}

/// The metric names of the two augmented MDPs' losses.
const HIGH_NAMES: [&str; 4] = [
    "losses/high_policy_loss",
    "losses/high_value_loss",
    "losses/high_approx_kl",
    "losses/high_clipfrac",
];
const LOW_NAMES: [&str; 4] = [
    "losses/low_policy_loss",
    "losses/low_value_loss",
    "losses/approx_kl",
    "losses/clipfrac",
];

/// `log(p + 1e-5)` under `dac_compat` (the DAC code's form), else `log p`.
fn log_of<const D: usize>(p: Tensor<D>, dac_compat: bool) -> Tensor<D> {
    if dac_compat {
        (p + 1e-5).log()
    } else {
        p.clamp_min(1e-30).log()
    }
}

/// What DAC stores per step besides the shared rollout.
#[derive(Default)]
struct Stored {
    /// `log pi_hat(o_t | s_t, o_{t-1})` (`log(p + 1e-5)` under `dac_compat`).
    log_pi_hat: Vec<f32>,
    /// `log pi_{o_t}(a_t | s_t)`.
    log_pi: Vec<f32>,
    /// The whole `pi_hat` vector, `[len, M]` (the high MDP's value weights).
    pi_hat: Vec<f32>,
    v_hat: Vec<f32>,
    v_bar: Vec<f32>,
}

/// The DAC+PPO agent.
pub struct DacAgent {
    core: Core,
    stored: Stored,
}

impl DacAgent {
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

    /// Options from `pi_hat`, actions from the chosen options; returns (options, raw actions,
    /// `pi_hat` rows, `Q` rows, `log pi_{o}(a)`).
    #[allow(clippy::type_complexity)]
    fn policy_step(
        &mut self,
        obs: &[f32],
        rng: &mut Rng,
        deterministic: bool,
    ) -> (Vec<usize>, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let (s, m) = (self.core.obs_dim, self.core.m());
        let n = obs.len() / s;
        self.core.track.ensure(m, n);
        let prev = self.core.track.prev_i64();
        let compat = self.core.opt.dac_compat;
        let out = self.core.acting(obs);
        let dev = out.device();
        let pi_hat = to_vec(out.continuation(out.log_master().exp(), &prev, compat));
        let options = sample_options(&pi_hat, m, rng, deterministic);
        let mean = out.mean_at(&options);
        let std = to_vec(out.std());
        let raw = sample_actions(&to_vec(mean.clone()), &std, &options, rng, deterministic);
        let aw = raw.len() / n.max(1);
        let log_pi = to_vec(out.log_pi_at(float2(raw.clone(), aw, &dev), &options, mean));
        (options, raw, pi_hat, to_vec(out.q()), log_pi)
    }

    /// `v_hat` at states `obs` after options `prev`, and `v_bar` at a fresh `o ~ pi_hat` there.
    fn bootstrap(
        &self,
        actor: &OptionNet,
        obs: Vec<f32>,
        prev: &[i64],
        rng: &mut Rng,
    ) -> (Vec<f32>, Vec<f32>) {
        if prev.is_empty() {
            return (Vec::new(), Vec::new());
        }
        let m = self.core.m();
        let dev = actor.q_out.weight.val().device();
        let out = actor.forward(float2(obs, self.core.obs_dim, &dev));
        let pi_hat = continuation(
            out.log_master.exp(),
            out.beta,
            prev,
            self.core.opt.dac_compat,
            &dev,
        );
        let v_hat = to_vec(
            (pi_hat.clone() * out.q.clone())
                .sum_dim(1)
                .reshape([prev.len()]),
        );
        let fresh = sample_options(&to_vec(pi_hat), m, rng, false);
        let q = to_vec(out.q);
        let v_bar = fresh
            .iter()
            .enumerate()
            .map(|(i, o)| q[i * m + o])
            .collect();
        (v_hat, v_bar)
    }
}

impl Agent for DacAgent {
    delegate_to_core!("dac");

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64> {
        let (m, compat) = (self.core.m(), self.core.opt.dac_compat);
        let (options, raw, pi_hat, q, log_pi) = self.policy_step(obs, rng, false);
        for (i, &o) in options.iter().enumerate() {
            let row = &pi_hat[i * m..(i + 1) * m];
            let qrow = &q[i * m..(i + 1) * m];
            self.stored
                .log_pi_hat
                .push(stored_log(row[o].max(1e-30).ln(), compat));
            self.stored.log_pi.push(stored_log(log_pi[i], compat));
            self.stored.pi_hat.extend_from_slice(row);
            self.stored
                .v_hat
                .push(row.iter().zip(qrow).map(|(p, q)| p * q).sum());
            self.stored.v_bar.push(qrow[o]);
        }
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
        let skill_entropy = mean_entropy(&st.pi_hat, m);
        let n = self.core.track.prev.len();
        let len = buf.len();
        let aw = buf.action.len() / len.max(1);
        let actor = self.core.actor();
        let ppo = self.core.ppo.clone();
        let opt = self.core.opt.clone();

        // Bootstrap: v_hat(s', o_t) and v_bar(s', o' ~ pi_hat(. | s', o_t)).
        let (boot_obs, boot_at) = buf.bootstrap_states(next_obs, n, s);
        let boot_prev: Vec<i64> = boot_at.iter().map(|i| option[*i]).collect();
        let (boot_hat, boot_bar) = self.bootstrap(&actor, boot_obs, &boot_prev, rng);
        let (terminated, done) = buf.flags(ppo.truncation_as_termination);
        let mut t = dac_targets(
            n,
            &buf.reward,
            (&st.v_hat, &next_values(&st.v_hat, n, &boot_at, &boot_hat)),
            (&st.v_bar, &next_values(&st.v_bar, n, &boot_at, &boot_bar)),
            &terminated,
            &done,
            &ppo,
        );
        if ppo.normalize_advantages {
            normalize(&mut t.adv_hat);
            normalize(&mut t.adv_bar);
        }

        let d = &self.core.device();
        let obs_t = float2(buf.obs, s, d);
        let act_t = float2(buf.action, aw, d);
        let opt_t = int1(option.clone(), d);
        let pi_hat_old = float2(st.pi_hat, m, d);
        let (log_hat_old, log_pi_old) = (float1(st.log_pi_hat, d), float1(st.log_pi, d));
        let (adv_hat, ret_hat) = (float1(t.adv_hat, d), float1(t.ret_hat, d));
        let (adv_bar, ret_bar) = (float1(t.adv_bar, d), float1(t.ret_bar, d));
        let compat = opt.dac_compat;
        // o_{t-1} as an option (0 at starts, where the continuation reads the master alone).
        let prev_at = prev_or_zero(&prev, m);

        // High MDP: PPO on pi_hat(o_t | s_t, o_{t-1}) with A^hat, entropy of pi_hat, value
        // sum_o pi_hat_old(o) Q(s_t, o) against R^hat. Each MDP evaluates only the parts of the
        // network its loss reads.
        let mut high = |net: &OptionNet, mb: &sa_ppo::Minibatch| {
            let prev_mb: Vec<i64> = mb.indices.iter().map(|i| prev[*i]).collect();
            let obs = mb.take(&obs_t);
            let q = net.q(obs.clone());
            let master = net.log_master(obs.clone()).exp();
            let pi_hat = if opt.dac_pi_hat_row0_bug {
                continuation_dac_code_update(master, net.betas(obs), &prev_mb, d)
            } else if compat {
                continuation(master, net.betas(obs), &prev_mb, true, d)
            } else {
                // The exact form reads one termination per row: beta_{o_prev}(s) alone.
                let beta = net.beta_at(obs, &groups_at(&prev_at, mb, m));
                continuation_at(master, beta, &prev_mb, d)
            };
            let pg = clipped_surrogate(
                log_of(pick(pi_hat.clone(), mb.take(&opt_t)), compat),
                mb.take(&log_hat_old),
                mb.take(&adv_hat),
                ppo.clip_ratio,
            );
            let logs = log_of(pi_hat.clone(), compat);
            let entropy = (pi_hat * logs).sum_dim(1).neg().mean();
            let v_hat = (mb.take(&pi_hat_old) * q).sum_dim(1).reshape([mb.len()]);
            let value = value_loss(v_hat, mb.take(&ret_hat));
            Loss::actor_critic(pg, value, ppo.value_coef, HIGH_NAMES).minus_bonus(
                "losses/option_entropy",
                entropy,
                opt.dac_entropy_coef,
            )
        };
        // Low MDP: PPO on pi_{o_t}(a_t | s_t) with A^bar, no entropy, value Q(s_t, o_t) against
        // R^bar.
        let mut low = |net: &OptionNet, mb: &sa_ppo::Minibatch| {
            let obs = mb.take(&obs_t);
            let o_t = mb.take(&opt_t);
            let o_g = groups_at(&option, mb, m);
            let log_pi = net.log_pi_at(obs.clone(), mb.take(&act_t), &o_g);
            let log_pi = if compat {
                (log_pi.exp() + 1e-5).log()
            } else {
                log_pi
            };
            let pg = clipped_surrogate(
                log_pi,
                mb.take(&log_pi_old),
                mb.take(&adv_bar),
                ppo.clip_ratio,
            );
            let v_bar = pick(net.q(obs), o_t);
            let value = value_loss(v_bar, mb.take(&ret_bar));
            Loss::actor_critic(pg, value, ppo.value_coef, LOW_NAMES)
        };
        let plan = Epochs {
            epochs: opt.dac_epochs,
            ..Epochs::of(&ppo, len, self.core.track.updates)
        };
        // The two MDPs, one after the other in random order.
        let high_first = uniform(rng, 0.0, 1.0) < 0.5;
        let learner = &mut self.core.learner;
        let (mh, ml, grad_norms) = if high_first {
            let h = learner.epochs(rng, plan, &mut high)?;
            let l = learner.epochs(rng, plan, &mut low)?;
            (h.metrics, l.metrics, [h.grad_norms, l.grad_norms].concat())
        } else {
            let l = learner.epochs(rng, plan, &mut low)?;
            let h = learner.epochs(rng, plan, &mut high)?;
            (h.metrics, l.metrics, [l.grad_norms, h.grad_norms].concat())
        };
        let get = |ms: &Metrics, k: &str| {
            ms.iter()
                .find(|(n, _)| n == k)
                .map(|(_, v)| *v)
                .unwrap_or(0.0)
        };
        let mut metrics = vec![
            (
                "losses/loss".to_string(),
                get(&mh, "losses/loss") + get(&ml, "losses/loss"),
            ),
            (
                "losses/policy_loss".into(),
                get(&mh, "losses/high_policy_loss") + get(&ml, "losses/low_policy_loss"),
            ),
            (
                "losses/value_loss".into(),
                get(&mh, "losses/high_value_loss") + get(&ml, "losses/low_value_loss"),
            ),
        ];
        metrics.extend(mh.into_iter().filter(|(k, _)| k != "losses/loss"));
        metrics.extend(ml.into_iter().filter(|(k, _)| k != "losses/loss"));
        metrics.push((SKILL_ENTROPY.into(), skill_entropy));
        Ok(self
            .core
            .finish_update(metrics, &grad_norms, (&prev, &option), action_std))
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let (options, raw, ..) = self.policy_step(obs, rng, deterministic);
        self.core.eval_step(&options, &raw)
    }
}
