//! Flat PPO as the DAC code base runs it (`ppo_continuous`, `GaussianActorCriticNet`;
//! docs/decisions.md §2.1): separate actor and critic, `FCBody(S -> 64 -> 64, tanh)`, orthogonal
//! init with output layers scaled by 1e-3, mean `tanh(Linear)`, state-independent std
//! `softplus(param)`, entropy weight 0, `1/2 (R - V)^2` without value clipping.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::Space;
use sa_core::distributions::{CategoricalTensor, DiagGaussianTensor};
use sa_core::fused::softplus;
use sa_core::nn::{Activation, Init, Mlp, linear, tensor2, to_vec};
use sa_core::plain::PlainGaussian;
use sa_core::rng::Rng;
use sa_ppo::util::{float1, float2, sample_classes, sample_gaussian};
use sa_ppo::{
    Agent, AgentState, Derived, Epochs, Learner, Loss, Metrics, Outcome, PPO_NAMES, PpoConfig,
    Rollout, UpdateError, advantages_and_returns, clipped_surrogate, env_actions, mean_grad_norm,
    next_values, value_loss,
};
use sa_run::metrics::ACTION_STD;
use serde::{Deserialize, Serialize};

/// Flat PPO's own settings (the shared ones are in [`PpoConfig`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlatPpoConfig {
    pub hidden: Vec<usize>,
    /// The gate of both bodies: `tanh` (DAC on MuJoCo) or `relu` (DAC on the DeepMind Control
    /// Suite).
    pub activation: Activation,
    pub entropy_coef: f64,
}

impl Default for FlatPpoConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            activation: Activation::Tanh,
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
    fn mean_std(&self) -> Option<f64> {
        match self {
            Dist::Gaussian(g) => Some(g.mean_std()),
            Dist::Categorical(_) => None,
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
        let actor_body = Mlp::new(&sizes, cfg.activation, hidden_init, rng, device);
        let actor_out = linear(last, out_dim, out_init, rng, device);
        let critic_body = Mlp::new(&sizes, cfg.activation, hidden_init, rng, device);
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
        let out = self.actor_body.forward_head(obs, &self.actor_out);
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
        self.critic_body
            .forward_head(obs, &self.critic_out)
            .reshape([b])
    }
}

/// The flat PPO agent.
pub struct PpoAgent {
    learner: Learner<ActorCritic>,
    pub cfg: FlatPpoConfig,
    pub ppo: PpoConfig,
    obs_dim: usize,
    action_space: Space,
    updates: u64,
    buf: Rollout,
    /// The rollout's plain copy of the Gaussian actor (`sa_core::plain`, bit for bit).
    plain: Derived<PlainGaussian>,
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
            learner: Learner::new(net, ppo.adam(), device),
            cfg,
            ppo,
            obs_dim,
            action_space,
            updates: 0,
            buf: Rollout::default(),
            plain: Derived::default(),
        }
    }

    pub fn net(&self) -> &ActorCritic {
        self.learner.net()
    }

    fn sample(&mut self, obs: &[f32], rng: &mut Rng, deterministic: bool) -> Vec<f32> {
        let s = self.obs_dim;
        let n = obs.len() / s;
        let plain = self.plain.get(&mut self.learner, |actor| {
            let std = softplus(actor.std_param.as_ref()?.val(), 1.0);
            PlainGaussian::new(&actor.actor_body, &actor.actor_out, std)
        });
        if let Some(p) = plain {
            let mean = p.mean(obs.to_vec(), n);
            return sample_gaussian(&mean, &p.std, p.std.len(), rng, deterministic);
        }
        let actor = self.learner.actor();
        let dev = actor.actor_out.weight.val().device();
        match actor.dist(tensor2(obs.to_vec(), n, s, &dev)) {
            Dist::Gaussian(g) => {
                let a = g.mean.dims()[1];
                sample_gaussian(&to_vec(g.mean), &to_vec(g.std), a, rng, deterministic)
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
        self.buf.push(obs, &raw);
        env_actions(&raw, &self.action_space, self.ppo.action_scaling)
    }

    fn record(&mut self, o: &Outcome) {
        self.buf.record(o, self.ppo.truncation_as_termination);
    }

    fn rollout_full(&self) -> bool {
        self.buf.steps >= self.ppo.rollout_length
    }

    fn update(&mut self, next_obs: &[f32], rng: &mut Rng) -> Result<Metrics, UpdateError> {
        let buf = std::mem::take(&mut self.buf);
        let len = buf.len();
        let n = len / buf.steps.max(1);
        let (s, aw) = (self.obs_dim, self.action_space.action_len());
        let actor = self.learner.actor().clone();
        let dev = actor.actor_out.weight.val().device();

        // V(s_t) and log pi_old(a_t | s_t), one batched pass over the rollout.
        let obs_all = float2(buf.obs.clone(), s, &dev);
        let values = to_vec(actor.value(obs_all.clone()));
        let acted = actor.dist(obs_all);
        let old_logp = to_vec(acted.log_prob(float2(buf.action.clone(), aw, &dev)));
        let action_std = acted.mean_std();
        // V of truncated episodes' final observations and of the observations after the rollout.
        let (boot_obs, boot_at) = buf.bootstrap_states(next_obs, n, s);
        let boot = if boot_at.is_empty() {
            Vec::new()
        } else {
            to_vec(actor.value(float2(boot_obs, s, &dev)))
        };
        let (terminated, done) = buf.flags(self.ppo.truncation_as_termination);
        let (adv, returns) = advantages_and_returns(
            n,
            &buf.reward,
            (&values, &next_values(&values, n, &boot_at, &boot)),
            (&terminated, &done),
            &self.ppo,
        );

        let d = &self.learner.device().clone();
        let obs_t = float2(buf.obs, s, d);
        let act_t = float2(buf.action, aw, d);
        let (old_t, adv_t, ret_t) = (float1(old_logp, d), float1(adv, d), float1(returns, d));
        let (ppo, entropy_coef) = (&self.ppo, self.cfg.entropy_coef);
        let plan = Epochs::of(&ppo, len, self.updates);
        let phase = self.learner.epochs(rng, plan, |net, mb| {
            let obs = mb.take(&obs_t);
            let dist = net.dist(obs.clone());
            let pg = clipped_surrogate(
                dist.log_prob(mb.take(&act_t)),
                mb.take(&old_t),
                mb.take(&adv_t),
                ppo.clip_ratio,
            );
            // 1/2 (V(s_t) - R_t)^2, no value clipping.
            let value = value_loss(net.value(obs), mb.take(&ret_t));
            let entropy = dist.entropy().mean();
            Loss::actor_critic(pg, value, ppo.value_coef, PPO_NAMES).minus_bonus(
                "losses/entropy",
                entropy,
                entropy_coef,
            )
        })?;
        let mut metrics = phase.metrics;
        metrics.push(("losses/grad_norm".into(), mean_grad_norm(&phase.grad_norms)));
        metrics.extend(action_std.map(|v| (ACTION_STD.to_string(), v)));
        self.updates += 1;
        Ok(metrics)
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let raw = self.sample(obs, rng, deterministic);
        env_actions(&raw, &self.action_space, self.ppo.action_scaling)
    }

    fn episode_end(&mut self, _env_index: usize) {}

    fn state(&self) -> AgentState {
        self.learner
            .state(serde_json::json!({ "updates": self.updates }))
    }

    fn load_state(&mut self, state: &AgentState) -> Result<(), String> {
        let updates = state
            .extra
            .get("updates")
            .and_then(|v| v.as_u64())
            .ok_or("PPO agent state: missing `updates`")?;
        self.learner.load_state(state)?;
        self.updates = updates;
        Ok(())
    }
}
