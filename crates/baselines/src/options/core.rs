//! The state every option agent carries: the learner (network, inference copy, Adam), the
//! settings, the per-env previous option and the rollout buffer, with the `Agent` methods that
//! do not depend on the algorithm.

use super::{
    Acting, OptionNet, OptionRollout, OptionsConfig, PlainOptionNet, Track, box_space,
    option_metrics,
};
use burn::tensor::Device;
use sa_core::Space;
use sa_core::nn::{tensor2, to_vec};
use sa_core::rng::Rng;
use sa_ppo::{
    AgentState, Derived, Learner, Metrics, Outcome, PpoConfig, env_actions, mean_grad_norm,
};
use sa_run::metrics::ACTION_STD;

pub struct Core {
    pub learner: Learner<OptionNet>,
    pub opt: OptionsConfig,
    pub ppo: PpoConfig,
    pub obs_dim: usize,
    pub action_space: Space,
    pub track: Track,
    pub buf: OptionRollout,
    /// The rollout's plain copy of the network (`sa_core::plain`, bit for bit).
    plain: Derived<PlainOptionNet>,
}

impl Core {
    pub fn new(
        obs_dim: usize,
        action_space: Space,
        opt: OptionsConfig,
        ppo: PpoConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let device = device.clone().autodiff();
        let a = box_space(&action_space).dim();
        let body = (opt.hidden.as_slice(), opt.activation);
        let net = OptionNet::new(obs_dim, a, opt.num_options, body, rng, &device);
        Self {
            learner: Learner::new(net, ppo.adam(), device),
            track: Track::new(opt.num_options, ppo.num_envs),
            opt,
            ppo,
            obs_dim,
            action_space,
            buf: OptionRollout::default(),
            plain: Derived::default(),
        }
    }

    pub fn m(&self) -> usize {
        self.opt.num_options
    }

    pub fn net(&self) -> &OptionNet {
        self.learner.net()
    }

    /// The inference (`valid()`) copy the rollout acts with, made once per update.
    pub fn actor(&mut self) -> OptionNet {
        self.learner.actor().clone()
    }

    /// The acting step's forward pass over `obs [n, S]`: on the plain copy where it covers the
    /// network (burn-flex), each option's MLPs only where read, else the inference copy's full
    /// forward; the same values either way.
    pub fn acting<'a>(&'a mut self, obs: &'a [f32]) -> Acting<'a> {
        let n = obs.len() / self.obs_dim.max(1);
        match self.plain.get(&mut self.learner, PlainOptionNet::new) {
            Some(p) => Acting::plain(p, obs, n),
            None => {
                let actor = self.learner.actor();
                let dev = actor.q_out.weight.val().device();
                Acting::Full(actor.forward(tensor2(obs.to_vec(), n, self.obs_dim, &dev)))
            }
        }
    }

    /// The autodiff training device.
    pub fn device(&self) -> Device {
        self.learner.device().clone()
    }

    /// Store one step's observations, options and raw actions (the previous options too) and
    /// make the options current; returns the env actions.
    pub fn push_step(&mut self, obs: &[f32], options: &[usize], raw: &[f32]) -> Vec<f64> {
        for (i, &o) in options.iter().enumerate() {
            self.buf.prev.push(self.track.prev[i] as i64);
            self.buf.option.push(o as i64);
            self.track.prev[i] = o;
        }
        self.buf.base.push(obs, raw);
        env_actions(raw, &self.action_space, self.ppo.action_scaling)
    }

    /// Evaluation: make the options current (nothing stored); returns the env actions.
    pub fn eval_step(&mut self, options: &[usize], raw: &[f32]) -> Vec<f64> {
        for (i, &o) in options.iter().enumerate() {
            self.track.prev[i] = o;
        }
        env_actions(raw, &self.action_space, self.ppo.action_scaling)
    }

    pub fn rollout_full(&self) -> bool {
        self.buf.base.steps >= self.ppo.rollout_length
    }

    /// The mean std of the Gaussians the rollout's actions were drawn from (each step's option's
    /// `softplus(std_param)` row, over steps and action dimensions): call it before the update
    /// steps the network.
    pub fn acted_std(&self, option: &[i64]) -> f64 {
        let std = to_vec(self.net().std());
        let a = std.len() / self.m().max(1);
        let sum: f64 = option
            .iter()
            .map(|&o| o as usize * a)
            .map(|at| std[at..at + a].iter().map(|v| f64::from(*v)).sum::<f64>())
            .sum();
        sum / (option.len() * a).max(1) as f64
    }

    /// The end of a successful update: the mean gradient norm, the option usage and the
    /// rollout's action std ([`Core::acted_std`]) join the loss metrics, the update is counted.
    pub fn finish_update(
        &mut self,
        mut metrics: Metrics,
        grad_norms: &[f64],
        (prev, option): (&[i64], &[i64]),
        action_std: f64,
    ) -> Metrics {
        metrics.push(("losses/grad_norm".into(), mean_grad_norm(grad_norms)));
        metrics.push((ACTION_STD.into(), action_std));
        metrics.extend(option_metrics(prev, option, self.m()));
        self.track.updates += 1;
        metrics
    }

    /// Store an outcome; an ended episode's previous option becomes "start".
    pub fn record(&mut self, o: &Outcome) {
        for i in self.buf.base.record(o, self.ppo.truncation_as_termination) {
            self.episode_end(i);
        }
    }

    pub fn episode_end(&mut self, env_index: usize) {
        let m = self.m();
        if let Some(p) = self.track.prev.get_mut(env_index) {
            *p = m;
        }
    }

    pub fn state(&self) -> AgentState {
        self.learner
            .state(serde_json::to_value(&self.track).unwrap_or_default())
    }

    /// Both checked first, so that a mismatched state leaves the agent as it was.
    pub fn load_state(&mut self, state: &AgentState, algo: &str) -> Result<(), String> {
        let track: Track = serde_json::from_value(state.extra.clone())
            .map_err(|e| format!("{algo} agent state: {e}"))?;
        self.learner.load_state(state)?;
        self.track = track;
        Ok(())
    }
}

/// The `Agent` methods an option agent hands to its [`Core`] unchanged.
macro_rules! delegate_to_core {
    ($algo:literal) => {
        fn algo(&self) -> &'static str {
            $algo
        }
        fn record(&mut self, o: &sa_ppo::Outcome) {
            self.core.record(o);
        }
        fn rollout_full(&self) -> bool {
            self.core.rollout_full()
        }
        fn episode_end(&mut self, env_index: usize) {
            self.core.episode_end(env_index);
        }
        fn state(&self) -> sa_ppo::AgentState {
            self.core.state()
        }
        fn load_state(&mut self, state: &sa_ppo::AgentState) -> Result<(), String> {
            self.core.load_state(state, $algo)
        }
    };
}
pub(crate) use delegate_to_core;
