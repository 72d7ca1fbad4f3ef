//! The SA agent: rollouts on the `valid()` networks, Algorithm 1's two advantages, PPO updates.

use crate::config::SaConfig;
use crate::loss::{Minibatch, sa_loss};
use crate::net::SaNet;
use burn::module::Module;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor};
use sa_action_decoder::ActionDist;
use sa_core::Space;
use sa_core::nn::{tensor2, to_vec};
use sa_core::rng::Rng;
use sa_critic::v_arrival;
use sa_ppo::util::{
    MeanMetrics, bootstrap_states, float1, float2, int1, sample_classes, sample_gaussian,
};
use sa_ppo::{
    Adam, Agent, AgentState, GaeInput, Metrics, Outcome, PpoConfig, UpdateError, ValueTarget,
    check_snapshot, env_actions, gae, load_snapshot, minibatches, normalize, snapshot,
};
use serde::{Deserialize, Serialize};

/// One rollout, time-major (`index = t * n_envs + env`).
#[derive(Default)]
struct Rollout {
    obs: Vec<f32>,
    prev_skill: Vec<i64>,
    skill: Vec<i64>,
    action: Vec<f32>,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// `(flat index, normalised final observation)` of episodes that ended there.
    final_obs: Vec<(usize, Vec<f32>)>,
    steps: usize,
}

/// Per-env bookkeeping that survives across rollouts (and checkpoints).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct EnvTrack {
    /// Previous skill index (`M` = start of an episode).
    prev: Vec<usize>,
    /// Length of the current run of one skill, per env.
    run: Vec<usize>,
    updates: u64,
}

/// The Skill-Action agent (Algorithm 1, A.7).
pub struct SaAgent {
    net: Option<SaNet>,
    actor: Option<SaNet>,
    adam: Adam,
    pub sa: SaConfig,
    pub ppo: PpoConfig,
    obs_dim: usize,
    action_space: Space,
    device: Device,
    track: EnvTrack,
    /// Finished skill runs in the current rollout: `(skill, length)`.
    durations: Vec<(usize, usize)>,
    buf: Rollout,
}

impl SaAgent {
    /// A fresh agent; `device` is the plain backend device (`Device::flex()` or
    /// `Device::ndarray()`), training runs on its autodiff version.
    pub fn new(
        obs_dim: usize,
        action_space: Space,
        sa: SaConfig,
        ppo: PpoConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let device = device.clone().autodiff();
        let net = SaNet::new(obs_dim, &action_space, &sa, rng, &device);
        let m = sa.num_skills;
        let n = ppo.num_envs;
        Self {
            net: Some(net),
            actor: None,
            adam: Adam::new(ppo.adam()),
            track: EnvTrack {
                prev: vec![m; n],
                run: vec![0; n],
                updates: 0,
            },
            sa,
            ppo,
            obs_dim,
            action_space,
            device,
            durations: Vec::new(),
            buf: Rollout::default(),
        }
    }

    /// The networks (on the autodiff device).
    pub fn net(&self) -> &SaNet {
        self.net
            .as_ref()
            .expect("SaAgent: network present between updates")
    }

    /// The inference copy of the networks the rollout uses.
    pub fn actor(&mut self) -> &SaNet {
        if self.actor.is_none() {
            self.actor = Some(self.net().valid());
        }
        self.actor.as_ref().expect("actor just set")
    }

    fn ensure_envs(&mut self, n: usize) {
        if self.track.prev.len() != n {
            self.track.prev = vec![self.sa.num_skills; n];
            self.track.run = vec![0; n];
        }
    }

    /// Sample (or pick the mode of) a skill and an action for every env.
    fn policy_step(
        &mut self,
        obs: &[f32],
        rng: &mut Rng,
        deterministic: bool,
    ) -> (Vec<usize>, Vec<f32>) {
        let s = self.obs_dim;
        let n = obs.len() / s;
        self.ensure_envs(n);
        let prev: Vec<i64> = self.track.prev.iter().map(|p| *p as i64).collect();
        let actor = self.actor();
        let dev = actor.skill_policy.w_s.val().device();
        let obs_t = tensor2(obs.to_vec(), n, s, &dev);
        let table = actor.skill_policy.context_table();
        let prev_ctx = table.clone().select(0, int1(prev, &dev));
        let logits = to_vec(actor.skill_policy.forward(obs_t.clone(), prev_ctx).logits);
        let m = logits.len() / n;
        let skills = sample_classes(&logits, m, rng, deterministic);
        let ctx = table.select(0, int1(skills.iter().map(|k| *k as i64).collect(), &dev));
        let raw = match actor.decoder.forward(obs_t, ctx) {
            ActionDist::Gaussian(g) => {
                sample_gaussian(&to_vec(g.mean), &to_vec(g.std), rng, deterministic)
            }
            ActionDist::Categorical(c) => {
                let lp = to_vec(c.log_probs);
                let k = lp.len() / n;
                sample_classes(&lp, k, rng, deterministic)
                    .into_iter()
                    .map(|a| a as f32)
                    .collect()
            }
        };
        (skills, raw)
    }

    /// One evaluation step that also returns the chosen skills (for the skill analysis):
    /// like [`Agent::act_eval`], skills first, then env actions.
    pub fn act_with_skills(
        &mut self,
        obs: &[f32],
        deterministic: bool,
        rng: &mut Rng,
    ) -> (Vec<usize>, Vec<f64>) {
        let (skills, raw) = self.policy_step(obs, rng, deterministic);
        for (i, &k) in skills.iter().enumerate() {
            self.track.prev[i] = k;
        }
        let actions = env_actions(&raw, &self.action_space, self.ppo.action_scaling);
        (skills, actions)
    }

    /// The skill context matrix `W_S` as `M` rows of `E` values.
    pub fn context_matrix(&self) -> Vec<Vec<f32>> {
        let e = self.sa.embed_dim;
        to_vec(self.net().skill_policy.w_s.val())
            .chunks(e.max(1))
            .map(<[f32]>::to_vec)
            .collect()
    }

    /// The action decoder's mean action (Eq. 13-14, in the policy's units: tanh, -1..1) for
    /// each row pair of normalised observations `[n, S]` and skill contexts `[n, E]`.
    /// `None` for a discrete action space (no mean).
    pub fn decode_means(&mut self, obs: &[f32], contexts: &[f32]) -> Option<Vec<f32>> {
        let (s, e) = (self.obs_dim, self.sa.embed_dim);
        let n = obs.len() / s.max(1);
        assert_eq!(
            contexts.len(),
            n * e,
            "decode_means: one context per observation"
        );
        let actor = self.actor();
        let dev = actor.skill_policy.w_s.val().device();
        let obs_t = tensor2(obs.to_vec(), n, s, &dev);
        let ctx_t = tensor2(contexts.to_vec(), n, e, &dev);
        match actor.decoder.forward(obs_t, ctx_t) {
            ActionDist::Gaussian(g) => Some(to_vec(g.mean)),
            ActionDist::Categorical(_) => None,
        }
    }

    /// `V[s, o_hat_prev]` (Eq. 5) for normalised observations `[n, S]` and previous skills.
    fn v_arrival_of(&self, actor: &SaNet, obs: Vec<f32>, prev: Vec<i64>) -> Vec<f32> {
        if prev.is_empty() {
            return Vec::new();
        }
        let dev = actor.skill_policy.w_s.val().device();
        let obs = float2(obs, self.obs_dim, &dev);
        let ctx = actor
            .skill_policy
            .context_table()
            .select(0, int1(prev, &dev));
        let probs = actor.skill_policy.probs(obs.clone(), ctx);
        let q = actor.critic.q_all(obs, actor.skill_policy.w_s.val());
        to_vec(v_arrival(probs, q))
    }

    fn action_width(&self) -> usize {
        match &self.action_space {
            Space::Box(b) => b.dim(),
            Space::Discrete(_) => 1,
        }
    }
}

impl Agent for SaAgent {
    fn algo(&self) -> &'static str {
        "sa"
    }

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64> {
        let (skills, raw) = self.policy_step(obs, rng, false);
        let m = self.sa.num_skills;
        for (i, &k) in skills.iter().enumerate() {
            let prev = self.track.prev[i];
            if prev == k {
                self.track.run[i] += 1;
            } else {
                if prev != m && self.track.run[i] > 0 {
                    self.durations.push((prev, self.track.run[i]));
                }
                self.track.run[i] = 1;
            }
            self.buf.prev_skill.push(prev as i64);
            self.buf.skill.push(k as i64);
            self.track.prev[i] = k;
        }
        self.buf.obs.extend_from_slice(obs);
        self.buf.action.extend_from_slice(&raw);
        env_actions(&raw, &self.action_space, self.ppo.action_scaling)
    }

    fn record(&mut self, o: &Outcome) {
        let base = self.buf.reward.len();
        for i in 0..o.rewards.len() {
            self.buf.reward.push(o.rewards[i] as f32);
            self.buf.terminated.push(o.terminated[i]);
            self.buf.truncated.push(o.truncated[i]);
            if o.terminated[i] || o.truncated[i] {
                assert!(
                    o.final_obs[i].is_some()
                        || !o.truncated[i]
                        || self.ppo.truncation_as_termination,
                    "Outcome: env {i} was truncated but its final observation is missing (needed to bootstrap)"
                );
                if let Some(f) = &o.final_obs[i] {
                    self.buf.final_obs.push((base + i, f.clone()));
                }
                self.episode_end(i);
            }
        }
        self.buf.steps += 1;
    }

    fn rollout_full(&self) -> bool {
        self.buf.steps >= self.ppo.rollout_length
    }

    fn update(&mut self, next_obs: &[f32], rng: &mut Rng) -> Result<Metrics, UpdateError> {
        let buf = std::mem::take(&mut self.buf);
        let n = self.track.prev.len();
        let len = buf.reward.len();
        let (s, m, aw) = (self.obs_dim, self.sa.num_skills, self.action_width());
        let actor = self.actor().clone();
        let dev = actor.skill_policy.w_s.val().device();

        // Old log-probabilities and values, one batched pass over the rollout.
        let obs_all = float2(buf.obs.clone(), s, &dev);
        let table = actor.skill_policy.context_table();
        let prev_all = int1(buf.prev_skill.clone(), &dev);
        let skill_all = int1(buf.skill.clone(), &dev);
        let log_p = log_softmax(
            actor
                .skill_policy
                .forward(obs_all.clone(), table.clone().select(0, prev_all))
                .logits,
            1,
        );
        let q_all = actor
            .critic
            .q_all(obs_all.clone(), actor.skill_policy.w_s.val());
        let v_o = to_vec(v_arrival(log_p.clone().exp(), q_all.clone())); // V[s_t, o_hat_{t-1}]
        let skill_idx2 = skill_all.clone().reshape([len, 1]);
        let q_taken = to_vec(q_all.gather(1, skill_idx2.clone()).reshape([len])); // Q_O[s_t, o_hat_t]
        let old_logp_skill = to_vec(log_p.clone().gather(1, skill_idx2).reshape([len]));
        let skill_entropy = to_vec((log_p.clone().exp() * log_p).sum_dim(1).neg().mean())[0];
        let actions_t = float2(buf.action.clone(), aw, &dev);
        let old_logp_action = to_vec(
            actor
                .decoder
                .forward(obs_all, table.select(0, skill_all))
                .log_prob(actions_t),
        );

        // Bootstrap values V[s', o_t] for truncated episodes' final observations and for the
        // observations after the rollout.
        let (boot_obs, boot_at) = bootstrap_states(
            &buf.final_obs,
            &buf.terminated,
            &buf.truncated,
            next_obs,
            n,
            s,
        );
        let boot_prev: Vec<i64> = boot_at.iter().map(|i| buf.skill[*i]).collect();
        let boot = self.v_arrival_of(&actor, boot_obs, boot_prev);
        let mut next_v_skill = vec![0f32; len];
        let mut next_q_action = vec![0f32; len];
        for i in 0..len.saturating_sub(n) {
            next_v_skill[i] = v_o[i + n]; // V[s_{t+1}, o_hat_t]
            next_q_action[i] = q_taken[i + n]; // Q_O[s_{t+1}, o_hat_{t+1}]
        }
        for (i, v) in boot_at.iter().zip(&boot) {
            next_v_skill[*i] = *v;
            next_q_action[*i] = *v;
        }
        let tat = self.ppo.truncation_as_termination;
        let terminated: Vec<bool> = (0..len)
            .map(|i| buf.terminated[i] || (tat && buf.truncated[i]))
            .collect();
        let done: Vec<bool> = (0..len)
            .map(|i| buf.terminated[i] || buf.truncated[i])
            .collect();
        let (gamma, lambda) = (self.ppo.gamma as f32, self.ppo.gae_lambda as f32);
        let chain = |values: &[f32], next: &[f32]| {
            gae(&GaeInput {
                num_envs: n,
                rewards: &buf.reward,
                values,
                next_values: next,
                terminated: &terminated,
                done: &done,
                gamma,
                lambda,
            })
        };
        let skill_chain = chain(&v_o, &next_v_skill); // A^O (Algorithm 1, line 19)
        let action_chain = chain(&q_taken, &next_q_action); // A^A (line 20)
        let mut adv_skill = skill_chain.advantages;
        let mut adv_action = action_chain.advantages;
        if self.ppo.normalize_advantages {
            normalize(&mut adv_skill);
            normalize(&mut adv_action);
        }
        let returns = match self.ppo.value_target {
            ValueTarget::LambdaReturn => action_chain.lambda_returns,
            ValueTarget::DiscountedReturn => action_chain.discounted_returns,
        };

        // The rollout, uploaded once to the training device; minibatches are `select`s of it.
        let d = &self.device;
        let all = Minibatch {
            obs: float2(buf.obs, s, d),
            prev_skill: int1(buf.prev_skill, d),
            skill: int1(buf.skill.clone(), d),
            action: float2(buf.action, aw, d),
            old_logp_skill: float1(old_logp_skill, d),
            old_logp_action: float1(old_logp_action, d),
            adv_skill: float1(adv_skill, d),
            adv_action: float1(adv_action, d),
            returns: float1(returns, d),
        };
        let mut net = self.net.take().expect("network present");
        let mut stats = MeanMetrics::default();
        let mut grad_norms = Vec::new();
        let mut failure = None;
        let update = self.track.updates;
        'epochs: for epoch in 0..self.ppo.epochs {
            for idx in minibatches(rng, len, self.ppo.minibatch_size) {
                let idx: Tensor<1, Int> = int1(idx.into_iter().map(|i| i as i64).collect(), d);
                let mb = Minibatch {
                    obs: all.obs.clone().select(0, idx.clone()),
                    prev_skill: all.prev_skill.clone().select(0, idx.clone()),
                    skill: all.skill.clone().select(0, idx.clone()),
                    action: all.action.clone().select(0, idx.clone()),
                    old_logp_skill: all.old_logp_skill.clone().select(0, idx.clone()),
                    old_logp_action: all.old_logp_action.clone().select(0, idx.clone()),
                    adv_skill: all.adv_skill.clone().select(0, idx.clone()),
                    adv_action: all.adv_action.clone().select(0, idx.clone()),
                    returns: all.returns.clone().select(0, idx),
                };
                let l = sa_loss(&net, mb, &self.sa, &self.ppo);
                let grads = l.total.backward();
                let (next, grad_norm) = self.adam.step(net, grads);
                net = next;
                let parts = vec![
                    ("losses/loss", l.total.detach()),
                    ("losses/skill_policy_loss", l.skill_policy.detach()),
                    ("losses/action_policy_loss", l.action_policy.detach()),
                    ("losses/value_loss", l.value.detach()),
                    ("losses/entropy", l.action_entropy.detach()),
                    ("losses/skill_entropy", l.skill_entropy.detach()),
                    ("losses/approx_kl", l.action_approx_kl.detach()),
                    ("losses/skill_approx_kl", l.skill_approx_kl.detach()),
                    ("losses/clipfrac", l.action_clipfrac.detach()),
                    ("losses/skill_clipfrac", l.skill_clipfrac.detach()),
                ];
                stats.add(parts);
                grad_norms.push(grad_norm);
                if !grad_norm.is_finite() {
                    failure = Some(UpdateError::NonFinite {
                        update: update,
                        epoch,
                        value: grad_norm,
                    });
                    break 'epochs;
                }
            }
            if let Err(e) = stats.check(update, epoch) {
                failure = Some(e);
                break;
            }
        }
        if let Some(e) = failure {
            self.net = Some(net);
            return Err(e);
        }
        self.net = Some(net);
        self.actor = None;

        let mut metrics = stats.into_metrics(self.track.updates, self.ppo.epochs)?;
        let gn = grad_norms.iter().sum::<f64>() / grad_norms.len().max(1) as f64;
        metrics.push(("losses/grad_norm".into(), gn));
        self.track.updates += 1;
        let pl = metrics
            .iter()
            .filter(|(k, _)| k.ends_with("_policy_loss"))
            .map(|(_, v)| v)
            .sum::<f64>();
        metrics.push(("losses/policy_loss".into(), pl));
        metrics.push(("skill/entropy".into(), skill_entropy as f64));
        let durations = std::mem::take(&mut self.durations);
        if !durations.is_empty() {
            let mean =
                durations.iter().map(|(_, l)| *l as f64).sum::<f64>() / durations.len() as f64;
            metrics.push(("skill/mean_duration".into(), mean));
        }
        // Per skill: mean length of its finished runs in this rollout (paper Figure 3a/7).
        for k in 0..m {
            let runs: Vec<f64> = durations
                .iter()
                .filter(|(s, _)| *s == k)
                .map(|(_, l)| *l as f64)
                .collect();
            if !runs.is_empty() {
                let mean = runs.iter().sum::<f64>() / runs.len() as f64;
                metrics.push((format!("skill/duration_{k}"), mean));
            }
        }
        for k in 0..m {
            let used = buf.skill.iter().filter(|s| **s == k as i64).count();
            metrics.push((format!("skill/usage_{k}"), used as f64 / len.max(1) as f64));
        }
        Ok(metrics)
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let (skills, raw) = self.policy_step(obs, rng, deterministic);
        for (i, k) in skills.into_iter().enumerate() {
            self.track.prev[i] = k;
        }
        env_actions(&raw, &self.action_space, self.ppo.action_scaling)
    }

    fn episode_end(&mut self, env_index: usize) {
        let m = self.sa.num_skills;
        if let Some(prev) = self.track.prev.get_mut(env_index) {
            if *prev != m && self.track.run[env_index] > 0 {
                self.durations.push((*prev, self.track.run[env_index]));
            }
            *prev = m;
            self.track.run[env_index] = 0;
        }
    }

    fn state(&self) -> AgentState {
        AgentState {
            params: snapshot(self.net()),
            adam: self.adam.state(),
            extra: serde_json::to_value(&self.track).unwrap_or_default(),
        }
    }

    fn load_state(&mut self, state: &AgentState) -> Result<(), String> {
        // Check first, so that a mismatched state leaves the agent as it was.
        check_snapshot(self.net(), &state.params).map_err(|e| e.to_string())?;
        let net = self.net.take().expect("network present");
        self.net = Some(load_snapshot(net, &state.params).map_err(|e| e.to_string())?);
        self.track = serde_json::from_value(state.extra.clone())
            .map_err(|e| format!("SA agent state: {e}"))?;
        self.adam = Adam::from_state(self.ppo.adam(), state.adam.clone());
        self.actor = None;
        Ok(())
    }
}
