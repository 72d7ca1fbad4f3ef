//! OC, the option-critic (docs/decisions.md §2.5; DAC's `OC_agent.py`): an A2C-style n-step
//! learner, 4 workers x 5-step rollouts and one gradient step per rollout. Options are chosen
//! epsilon-greedily over `Q_Omega(s, .)` and continued with `pi_hat` over that epsilon-greedy
//! policy; the n-step targets bootstrap from a target network copied every `oc_target_every`
//! iterations (env steps per worker).

use crate::options::{
    Core, OptionNet, OptionOut, OptionRollout, OptionsConfig, PlainOptionNet, pick, prev_or_zero,
    sample_actions, sample_options,
};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::Space;
use sa_core::fused::Groups;
use sa_core::nn::to_vec;
use sa_core::rng::Rng;
use sa_ppo::util::{float1, float2, int1};
use sa_ppo::{
    Agent, AgentState, GaeInput, Loss, Metrics, NamedTensor, Outcome, PpoConfig, UpdateError, gae,
    load_snapshot, next_values, snapshot, value_loss,
};
use serde::{Deserialize, Serialize};
use std::cell::OnceCell;

/// `pi_eps(. | s)`: `eps / M` everywhere plus `1 - eps` on `argmax_o Q(s, o)`, `[B, M]`.
pub fn epsilon_greedy(q: &[f32], m: usize, eps: f64) -> Vec<f32> {
    let mut out = vec![(eps / m as f64) as f32; q.len()];
    for (row, o) in q.chunks(m).zip(out.chunks_mut(m)) {
        let best = row
            .iter()
            .enumerate()
            .fold(0, |b, (i, v)| if *v > row[b] { i } else { b });
        o[best] += (1.0 - eps) as f32;
    }
    out
}

/// Whether iteration `iteration` (env steps per worker, counted from 1) copies the target.
pub fn copies_target(iteration: u64, every: u64) -> bool {
    iteration % every == 0
}

/// Per-env state plus the target-network schedule, saved in checkpoints.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct OcState {
    track: crate::options::Track,
    /// Env steps per worker so far (the reference's `total_steps / num_workers`).
    iterations: u64,
    /// Target copies made so far.
    target_copies: u64,
    /// The target network's parameters: `(name, shape, f32 bits in hex)`.
    target: Vec<(String, Vec<usize>, String)>,
}

/// The OC agent.
pub struct OcAgent {
    core: Core,
    /// `Q^-`: the target network (inference copy).
    target: OptionNet,
    /// Its plain copy for the bootstraps, made at the first use after each copy (holding `None`
    /// off burn-flex, where the bootstraps go through burn).
    target_plain: OnceCell<Option<PlainOptionNet>>,
    iterations: u64,
    target_copies: u64,
}

impl OcAgent {
    pub fn new(
        obs_dim: usize,
        action_space: Space,
        opt: OptionsConfig,
        ppo: PpoConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let core = Core::new(obs_dim, action_space, opt, ppo, rng, device);
        let target = core.net().valid();
        Self {
            core,
            target,
            target_plain: OnceCell::new(),
            iterations: 0,
            target_copies: 0,
        }
    }

    pub fn net(&self) -> &OptionNet {
        self.core.net()
    }

    fn set_target(&mut self, net: OptionNet) {
        self.target = net;
        self.target_plain = OnceCell::new();
    }

    /// The target network's forward over `obs [rows, S]`: on its plain copy on burn-flex (the
    /// same values, `plain_option_net_equals_burn_bit_for_bit`), else through burn.
    fn target_forward(&self, obs: Vec<f32>, rows: usize) -> OptionOut {
        let plain = self
            .target_plain
            .get_or_init(|| PlainOptionNet::new(&self.target));
        match plain {
            Some(p) => p.forward(&obs, rows),
            None => {
                let dev = self.target.q_out.weight.val().device();
                self.target.forward(float2(obs, self.core.obs_dim, &dev))
            }
        }
    }

    /// The target network's copies so far (tests: the schedule).
    pub fn target_copies(&self) -> u64 {
        self.target_copies
    }

    pub fn target(&self) -> &OptionNet {
        &self.target
    }

    fn policy_step(
        &mut self,
        obs: &[f32],
        rng: &mut Rng,
        deterministic: bool,
    ) -> (Vec<usize>, Vec<f32>) {
        let (s, m) = (self.core.obs_dim, self.core.m());
        let n = obs.len() / s;
        self.core.track.ensure(m, n);
        let prev = self.core.track.prev_i64();
        let (eps, compat) = (self.core.opt.oc_epsilon, self.core.opt.dac_compat);
        let out = self.core.acting(obs);
        let dev = out.device();
        let pi_eps = epsilon_greedy(&to_vec(out.q()), m, eps);
        let pi_eps: Tensor<2> = Tensor::from_data(TensorData::new(pi_eps, [n, m]), &dev);
        let pi_hat = out.continuation(pi_eps, &prev, compat);
        let options = sample_options(&to_vec(pi_hat), m, rng, deterministic);
        let mean = to_vec(out.mean_at(&options));
        let raw = sample_actions(&mean, &to_vec(out.std()), &options, rng, deterministic);
        (options, raw)
    }
}

impl Agent for OcAgent {
    fn algo(&self) -> &'static str {
        "oc"
    }

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64> {
        let (options, raw) = self.policy_step(obs, rng, false);
        self.core.push_step(obs, &options, &raw)
    }

    fn record(&mut self, o: &Outcome) {
        self.core.record(o);
        // One iteration per env step of every worker; the target copy follows the network as it
        // is at this step (the reference checks after each step).
        self.iterations += 1;
        if copies_target(self.iterations, self.core.opt.oc_target_every) {
            self.set_target(self.core.net().valid());
            self.target_copies += 1;
        }
    }

    fn rollout_full(&self) -> bool {
        self.core.rollout_full()
    }

    fn update(&mut self, next_obs: &[f32], _rng: &mut Rng) -> Result<Metrics, UpdateError> {
        let OptionRollout {
            base: buf,
            prev,
            option,
        } = std::mem::take(&mut self.core.buf);
        let action_std = self.core.acted_std(&option);
        let (s, m) = (self.core.obs_dim, self.core.m());
        let n = self.core.track.prev.len();
        let len = buf.len();
        let aw = buf.action.len() / len.max(1);
        let (ppo, opt) = (self.core.ppo.clone(), self.core.opt.clone());

        // Bootstrap with the target net: U(s', o) = (1 - beta_o(s')) Q^-(s', o) + beta_o(s') max Q^-(s', .),
        // o the option in force (o_t).
        let (boot_obs, boot_at) = buf.bootstrap_states(next_obs, n, s);
        let boot = if boot_at.is_empty() {
            Vec::new()
        } else {
            let out = self.target_forward(boot_obs, boot_at.len());
            let dev = out.q.device();
            let o = int1(boot_at.iter().map(|i| option[*i]).collect(), &dev);
            let b = boot_at.len();
            let beta = pick(out.beta, o.clone());
            let q_max = out.q.clone().max_dim(1).reshape([b]);
            to_vec((beta.clone().neg() + 1.0) * pick(out.q, o) + beta * q_max)
        };
        // G_t = r_t + gamma m_t G_{t+1} (no GAE): the discounted returns with those bootstraps.
        let (terminated, done) = buf.flags(ppo.truncation_as_termination);
        let zeros = vec![0f32; len];
        let g = gae(&GaeInput {
            num_envs: n,
            rewards: &buf.reward,
            values: &zeros,
            next_values: &next_values(&zeros, n, &boot_at, &boot),
            terminated: &terminated,
            done: &done,
            gamma: ppo.gamma as f32,
            lambda: 0.0,
        })
        .discounted_returns;

        let d = &self.core.device();
        let not_start: Vec<f32> = prev
            .iter()
            .map(|p| if (*p as usize) < m { 1.0 } else { 0.0 })
            .collect();
        let prev_at = prev_or_zero(&prev, m);
        let o_prev = int1(prev_at.clone(), d);
        let update = self.core.track.updates;
        // One gradient step on the whole rollout.
        let phase = self.core.learner.step_once(update, |net| {
            let obs = float2(buf.obs, s, d);
            let q = net.q(obs.clone());
            let o_t = int1(option.clone(), d);
            let g_t = float1(g, d);
            let q_o = pick(q.clone(), o_t.clone());
            // adv_t = G_t - Q(s_t, o_t); A^beta_t = Q(s_t, o_{t-1}) - V_eps(s_t) + xi,
            // V_eps = (1 - eps) max_o Q + eps mean_o Q; both detached.
            let adv = (g_t.clone() - q_o.clone()).detach();
            let eps = opt.oc_epsilon;
            let q_d = q.detach();
            let v_eps = q_d.clone().max_dim(1).reshape([len]).mul_scalar(1.0 - eps)
                + q_d.clone().mean_dim(1).reshape([len]).mul_scalar(eps);
            let adv_beta = pick(q_d, o_prev.clone()) - v_eps + opt.xi;
            let value = value_loss(q_o, g_t);
            // Each row's policy and termination at its own option alone.
            let (o_g, prev_g) = (Groups::from_i64(&option, m), Groups::from_i64(&prev_at, m));
            let actions = float2(buf.action, aw, d);
            let log_pi = net.log_pi_at(obs.clone(), actions, &o_g);
            let entropy = net.entropy_per_option().select(0, o_t);
            let policy = (log_pi * adv).neg().mean();
            let policy_entropy = entropy.mean();
            let termination = (net.beta_at(obs, &prev_g) * adv_beta * float1(not_start, d)).mean();
            let total = value.clone().mul_scalar(ppo.value_coef) + policy.clone()
                - policy_entropy.clone().mul_scalar(opt.oc_entropy_coef)
                + termination.clone();
            Loss::new(total)
                .part("losses/policy_loss", policy)
                .part("losses/value_loss", value)
                .part("losses/entropy", policy_entropy)
                .part("losses/termination_loss", termination)
        })?;
        Ok(self.core.finish_update(
            phase.metrics,
            &phase.grad_norms,
            (&prev, &option),
            action_std,
        ))
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let (options, raw) = self.policy_step(obs, rng, deterministic);
        self.core.eval_step(&options, &raw)
    }

    fn episode_end(&mut self, env_index: usize) {
        self.core.episode_end(env_index);
    }

    fn state(&self) -> AgentState {
        let mut st = self.core.state();
        let target = snapshot(&self.target)
            .into_iter()
            .map(|t| {
                let bytes: Vec<u8> = t.values.iter().flat_map(|v| v.to_le_bytes()).collect();
                (t.name, t.shape, hex(&bytes))
            })
            .collect();
        st.extra = serde_json::to_value(OcState {
            track: self.core.track.clone(),
            iterations: self.iterations,
            target_copies: self.target_copies,
            target,
        })
        .unwrap_or_default();
        st
    }

    fn load_state(&mut self, state: &AgentState) -> Result<(), String> {
        let oc: OcState = serde_json::from_value(state.extra.clone())
            .map_err(|e| format!("oc agent state: {e}"))?;
        let target: Vec<NamedTensor> = oc
            .target
            .iter()
            .map(|(name, shape, h)| {
                let bytes = unhex(h)
                    .ok_or_else(|| format!("oc agent state: target `{name}` is not hex"))?;
                let values = bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                Ok(NamedTensor {
                    name: name.clone(),
                    shape: shape.clone(),
                    values,
                })
            })
            .collect::<Result<_, String>>()?;
        sa_ppo::check_snapshot(&self.target, &target)
            .map_err(|e| format!("oc target network: {e}"))?;
        let mut core_state = state.clone();
        core_state.extra = serde_json::to_value(&oc.track).map_err(|e| e.to_string())?;
        self.core.load_state(&core_state, "oc")?;
        let target = load_snapshot(self.target.clone(), &target).map_err(|e| e.to_string())?;
        self.set_target(target);
        self.iterations = oc.iterations;
        self.target_copies = oc.target_copies;
        Ok(())
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<Vec<u8>> {
    if s.len() % 2 != 0 {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok())
        .collect()
}
