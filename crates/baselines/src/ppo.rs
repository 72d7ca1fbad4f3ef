//! Flat PPO as the DAC code base runs it (`ppo_continuous`, `GaussianActorCriticNet`;
//! docs/decisions.md §2.1): separate actor and critic, `FCBody(S -> 64 -> 64, tanh)`, orthogonal
//! init with output layers scaled by 1e-3, mean `tanh(Linear)`, state-independent std
//! `softplus(param)`, entropy weight 0, `1/2 (R - V)^2` without value clipping.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::activation::softplus;
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::Space;
use sa_core::distributions::{CategoricalTensor, DiagGaussianTensor};
use sa_core::nn::{Activation, Init, Mlp, linear, tensor2, to_vec};
use sa_core::rng::Rng;
use sa_ppo::util::{
    MeanMetrics, bootstrap_states, float1, float2, sample_classes, sample_gaussian,
};
use sa_ppo::{
    Adam, Agent, AgentState, GaeInput, Metrics, Outcome, PpoConfig, UpdateError, ValueTarget,
    check_snapshot, clipped_surrogate, env_actions, gae, load_snapshot, minibatches, normalize,
    snapshot,
};
use serde::{Deserialize, Serialize};

/// Flat PPO's own settings (the shared ones are in [`PpoConfig`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlatPpoConfig {
    pub hidden: Vec<usize>,
    pub entropy_coef: f64,
}

impl Default for FlatPpoConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            entropy_coef: 0.0,
        }
    }
}

/// Actor and critic of flat PPO.
#[derive(Module, Debug)]
pub struct ActorCritic {
    pub actor_body: Mlp,
    pub actor_out: Linear,
    /// Gaussian only: `std = softplus(std_param)`.
    pub std_param: Option<Param<Tensor<1>>>,
    pub critic_body: Mlp,
    pub critic_out: Linear,
}

enum Dist {
    Gaussian(DiagGaussianTensor),
    Categorical(CategoricalTensor),
}

impl Dist {
    fn log_prob(&self, actions: Tensor<2>) -> Tensor<1> {
        match self {
            Dist::Gaussian(g) => g.log_prob(actions),
            Dist::Categorical(c) => {
                let [b, _] = actions.dims();
                c.log_prob(actions.reshape([b]).int())
            }
        }
    }
    fn entropy(&self) -> Tensor<1> {
        match self {
            Dist::Gaussian(g) => g.entropy(),
            Dist::Categorical(c) => c.entropy(),
        }
    }
}

impl ActorCritic {
    pub fn new(
        obs_dim: usize,
        action_space: &Space,
        cfg: &FlatPpoConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let hidden_init = Init::Orthogonal { gain: 1.0 };
        let out_init = Init::Orthogonal { gain: 1e-3 };
        let mut sizes = vec![obs_dim];
        sizes.extend(&cfg.hidden);
        let last = *sizes.last().unwrap_or(&obs_dim);
        let out_dim = action_space.policy_dim();
        let actor_body = Mlp::new(&sizes, Activation::Tanh, hidden_init, rng, device);
        let actor_out = linear(last, out_dim, out_init, rng, device);
        let critic_body = Mlp::new(&sizes, Activation::Tanh, hidden_init, rng, device);
        let critic_out = linear(last, 1, out_init, rng, device);
        let std_param = (!action_space.is_discrete())
            .then(|| Param::from_data(TensorData::new(vec![0f32; out_dim], [out_dim]), device));
        Self {
            actor_body,
            actor_out,
            std_param,
            critic_body,
            critic_out,
        }
    }

    fn dist(&self, obs: Tensor<2>) -> Dist {
        let out = self.actor_out.forward(self.actor_body.forward(obs));
        match &self.std_param {
            Some(p) => {
                let a = p.shape()[0];
                let std = softplus(p.val(), 1.0).reshape([1, a]);
                Dist::Gaussian(DiagGaussianTensor::new(sa_core::nn::tanh(out), std))
            }
            None => Dist::Categorical(CategoricalTensor::from_logits(out)),
        }
    }

    /// `V(s)`, `[B]`.
    pub fn value(&self, obs: Tensor<2>) -> Tensor<1> {
        let [b, _] = obs.dims();
        self.critic_out
            .forward(self.critic_body.forward(obs))
            .reshape([b])
    }
}

#[derive(Default)]
struct Rollout {
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    final_obs: Vec<(usize, Vec<f32>)>,
    steps: usize,
}

/// The flat PPO agent.
pub struct PpoAgent {
    net: Option<ActorCritic>,
    actor: Option<ActorCritic>,
    adam: Adam,
    pub cfg: FlatPpoConfig,
    pub ppo: PpoConfig,
    obs_dim: usize,
    action_space: Space,
    device: Device,
    updates: u64,
    buf: Rollout,
}

impl PpoAgent {
    pub fn new(
        obs_dim: usize,
        action_space: Space,
        cfg: FlatPpoConfig,
        ppo: PpoConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let device = device.clone().autodiff();
        let net = ActorCritic::new(obs_dim, &action_space, &cfg, rng, &device);
        Self {
            net: Some(net),
            actor: None,
            adam: Adam::new(ppo.adam()),
            cfg,
            ppo,
            obs_dim,
            action_space,
            device,
            updates: 0,
            buf: Rollout::default(),
        }
    }

    pub fn net(&self) -> &ActorCritic {
        self.net
            .as_ref()
            .expect("PpoAgent: network present between updates")
    }

    fn actor(&mut self) -> &ActorCritic {
        if self.actor.is_none() {
            self.actor = Some(self.net().valid());
        }
        self.actor.as_ref().expect("actor just set")
    }

    fn action_width(&self) -> usize {
        self.action_space.action_len()
    }

    fn sample(&mut self, obs: &[f32], rng: &mut Rng, deterministic: bool) -> Vec<f32> {
        let s = self.obs_dim;
        let n = obs.len() / s;
        let actor = self.actor();
        let dev = actor.actor_out.weight.val().device();
        match actor.dist(tensor2(obs.to_vec(), n, s, &dev)) {
            Dist::Gaussian(g) => {
                sample_gaussian(&to_vec(g.mean), &to_vec(g.std), rng, deterministic)
            }
            Dist::Categorical(c) => {
                let lp = to_vec(c.log_probs);
                let k = lp.len() / n;
                sample_classes(&lp, k, rng, deterministic)
                    .into_iter()
                    .map(|a| a as f32)
                    .collect()
            }
        }
    }
}

impl Agent for PpoAgent {
    fn algo(&self) -> &'static str {
        "ppo"
    }

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f64> {
        let raw = self.sample(obs, rng, false);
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
            }
        }
        self.buf.steps += 1;
    }

    fn rollout_full(&self) -> bool {
        self.buf.steps >= self.ppo.rollout_length
    }

    fn update(&mut self, next_obs: &[f32], rng: &mut Rng) -> Result<Metrics, UpdateError> {
        let buf = std::mem::take(&mut self.buf);
        let len = buf.reward.len();
        let n = len / buf.steps.max(1);
        let (s, aw) = (self.obs_dim, self.action_width());
        let actor = self.actor().clone();
        let dev = actor.actor_out.weight.val().device();

        let obs_all = float2(buf.obs.clone(), s, &dev);
        let values = to_vec(actor.value(obs_all.clone()));
        let old_logp = to_vec(
            actor
                .dist(obs_all)
                .log_prob(float2(buf.action.clone(), aw, &dev)),
        );
        // V of truncated episodes' final observations and of the observations after the rollout.
        let (boot_obs, boot_at) = bootstrap_states(
            &buf.final_obs,
            &buf.terminated,
            &buf.truncated,
            next_obs,
            n,
            s,
        );
        let boot = if boot_at.is_empty() {
            Vec::new()
        } else {
            to_vec(actor.value(float2(boot_obs, s, &dev)))
        };
        let mut next_values = vec![0f32; len];
        next_values[..len - n].copy_from_slice(&values[n..]);
        for (i, v) in boot_at.iter().zip(&boot) {
            next_values[*i] = *v;
        }
        let tat = self.ppo.truncation_as_termination;
        let terminated: Vec<bool> = (0..len)
            .map(|i| buf.terminated[i] || (tat && buf.truncated[i]))
            .collect();
        let done: Vec<bool> = (0..len)
            .map(|i| buf.terminated[i] || buf.truncated[i])
            .collect();
        let out = gae(&GaeInput {
            num_envs: n,
            rewards: &buf.reward,
            values: &values,
            next_values: &next_values,
            terminated: &terminated,
            done: &done,
            gamma: self.ppo.gamma as f32,
            lambda: self.ppo.gae_lambda as f32,
        });
        let mut adv = out.advantages;
        if self.ppo.normalize_advantages {
            normalize(&mut adv);
        }
        let returns = match self.ppo.value_target {
            ValueTarget::LambdaReturn => out.lambda_returns,
            ValueTarget::DiscountedReturn => out.discounted_returns,
        };

        let d = &self.device;
        let obs_t = float2(buf.obs, s, d);
        let act_t = float2(buf.action, aw, d);
        let old_t = float1(old_logp, d);
        let adv_t = float1(adv, d);
        let ret_t = float1(returns, d);
        let mut net = self.net.take().expect("network present");
        let mut stats = MeanMetrics::default();
        let mut grad_norms = Vec::new();
        let mut failure = None;
        'epochs: for epoch in 0..self.ppo.epochs {
            for idx in minibatches(rng, len, self.ppo.minibatch_size) {
                let idx = sa_ppo::util::int1(idx.into_iter().map(|i| i as i64).collect(), d);
                let obs = obs_t.clone().select(0, idx.clone());
                let dist = net.dist(obs.clone());
                let pg = clipped_surrogate(
                    dist.log_prob(act_t.clone().select(0, idx.clone())),
                    old_t.clone().select(0, idx.clone()),
                    adv_t.clone().select(0, idx.clone()),
                    self.ppo.clip,
                );
                let v = net.value(obs);
                let value_loss = (v - ret_t.clone().select(0, idx))
                    .square()
                    .mean()
                    .mul_scalar(0.5);
                let entropy = dist.entropy().mean();
                let loss = pg.loss.clone() + value_loss.clone().mul_scalar(self.ppo.value_coef)
                    - entropy.clone().mul_scalar(self.cfg.entropy_coef);
                let (next, grad_norm) = self.adam.step(net, loss.backward());
                net = next;
                let parts = vec![
                    ("losses/loss", loss.detach()),
                    ("losses/policy_loss", pg.loss.detach()),
                    ("losses/value_loss", value_loss.detach()),
                    ("losses/entropy", entropy.detach()),
                    ("losses/approx_kl", pg.approx_kl),
                    ("losses/clipfrac", pg.clipfrac),
                ];
                stats.add(parts);
                grad_norms.push(grad_norm);
                if !grad_norm.is_finite() {
                    failure = Some(UpdateError::NonFinite {
                        update: self.updates,
                        epoch,
                        value: grad_norm,
                    });
                    break 'epochs;
                }
            }
            if let Err(e) = stats.check(self.updates, epoch) {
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
        let mut metrics = stats.into_metrics(self.updates, self.ppo.epochs)?;
        let gn = grad_norms.iter().sum::<f64>() / grad_norms.len().max(1) as f64;
        metrics.push(("losses/grad_norm".into(), gn));
        self.updates += 1;
        Ok(metrics)
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let raw = self.sample(obs, rng, deterministic);
        env_actions(&raw, &self.action_space, self.ppo.action_scaling)
    }

    fn episode_end(&mut self, _env_index: usize) {}

    fn state(&self) -> AgentState {
        AgentState {
            params: snapshot(self.net()),
            adam: self.adam.state(),
            extra: serde_json::json!({ "updates": self.updates }),
        }
    }

    fn load_state(&mut self, state: &AgentState) -> Result<(), String> {
        // Check first, so that a mismatched state leaves the agent as it was.
        check_snapshot(self.net(), &state.params).map_err(|e| e.to_string())?;
        let net = self.net.take().expect("network present");
        self.net = Some(load_snapshot(net, &state.params).map_err(|e| e.to_string())?);
        self.updates = state
            .extra
            .get("updates")
            .and_then(|v| v.as_u64())
            .ok_or("PPO agent state: missing `updates`")?;
        self.adam = Adam::from_state(self.ppo.adam(), state.adam.clone());
        self.actor = None;
        Ok(())
    }
}
