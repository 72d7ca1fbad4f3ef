//! The update engine every PPO-style algorithm shares: the network and its inference copy,
//! Adam with the global gradient-norm clip, seeded minibatch epochs, gradient norms, the stop on
//! a non-finite loss or gradient, and the metric means. An algorithm brings only its loss:
//!
//! ```text
//! let phase = learner.epochs(rng, plan, |net, mb| {
//!     let pg = clipped_surrogate(net.log_prob(mb.take(&obs), ..), mb.take(&old), ..);
//!     Loss::new(pg.loss.clone()).part("losses/policy_loss", pg.loss)
//! })?;
//! ```

use crate::adam::{Adam, AdamConfig};
use crate::agent::{AgentState, Metrics, UpdateError};
use crate::config::PpoConfig;
use crate::loss::{Surrogate, plus_scaled};
use crate::minibatch::minibatches;
use crate::params::{check_snapshot, load_snapshot, snapshot};
use crate::util::{MeanMetrics, int1};
use burn::module::Module;
use burn::tensor::kind::Basic;
use burn::tensor::{Device, Int, Tensor};
use sa_core::fused::Sign;
use sa_core::rng::Rng;

/// One minibatch: its rollout indices, and the same as an index tensor on the training device.
pub struct Minibatch {
    pub indices: Vec<usize>,
    pub ix: Tensor<1, Int>,
}

impl Minibatch {
    fn new(indices: Vec<usize>, device: &Device) -> Self {
        let ix = int1(indices.iter().map(|i| *i as i64).collect(), device);
        Self { indices, ix }
    }

    /// The rows of `t` (a whole-rollout tensor) that belong to this minibatch.
    pub fn take<const D: usize, K: Basic>(&self, t: &Tensor<D, K>) -> Tensor<D, K> {
        t.clone().select(0, self.ix.clone())
    }

    pub fn len(&self) -> usize {
        self.indices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// A minibatch's loss (`[1]`, with gradients) and the named parts it reports (CleanRL names).
/// `losses/loss` (the total) is reported first without being listed.
pub struct Loss {
    pub total: Tensor<1>,
    pub parts: Vec<(&'static str, Tensor<1>)>,
}

impl Loss {
    pub fn new(total: Tensor<1>) -> Self {
        Self {
            total,
            parts: Vec::new(),
        }
    }

    /// PPO's actor-critic loss `L^CLIP + value_coef L^V`, reported under `names`: the policy
    /// loss, the value loss, `approx_kl`, `clipfrac` ([`PPO_NAMES`] for the usual ones).
    pub fn actor_critic(
        pg: Surrogate,
        value: Tensor<1>,
        value_coef: f64,
        names: [&'static str; 4],
    ) -> Self {
        let total = plus_scaled(&pg.loss, &value, value_coef, Sign::Plus);
        let [policy_name, value_name, kl_name, clipfrac_name] = names;
        Self {
            total,
            parts: vec![
                (policy_name, pg.loss),
                (value_name, value),
                (kl_name, pg.approx_kl),
                (clipfrac_name, pg.clipfrac),
            ],
        }
    }

    /// Subtract `coef * bonus` (an entropy bonus) from an [`Loss::actor_critic`] total; reported
    /// as `name`, after the value loss.
    pub fn minus_bonus(mut self, name: &'static str, bonus: Tensor<1>, coef: f64) -> Self {
        self.total = plus_scaled(&self.total, &bonus, coef, Sign::Minus);
        self.parts.insert(2.min(self.parts.len()), (name, bonus));
        self
    }

    /// Report `value` (`[1]`, detached here) as `name`.
    pub fn part(mut self, name: &'static str, value: Tensor<1>) -> Self {
        self.parts.push((name, value));
        self
    }
}

/// CleanRL's names of [`Loss::actor_critic`]'s parts.
pub const PPO_NAMES: [&str; 4] = [
    "losses/policy_loss",
    "losses/value_loss",
    "losses/approx_kl",
    "losses/clipfrac",
];

/// How many minibatch steps one phase of an update takes.
#[derive(Debug, Clone, Copy)]
pub struct Epochs {
    /// Samples in the rollout (minibatches are drawn from `0..samples`).
    pub samples: usize,
    pub epochs: usize,
    pub minibatch_size: usize,
    /// The update's number (for error messages).
    pub update: u64,
}

impl Epochs {
    /// `ppo.epochs` epochs of `ppo.minibatch_size` over `samples`.
    pub fn of(ppo: &PpoConfig, samples: usize, update: u64) -> Self {
        Self {
            samples,
            epochs: ppo.epochs,
            minibatch_size: ppo.minibatch_size,
            update,
        }
    }
}

/// What one phase of an update reports: the mean of each loss part over its minibatches, and
/// the gradient norm (before clipping) of every step, in order.
pub struct Phase {
    pub metrics: Metrics,
    pub grad_norms: Vec<f64>,
}

/// The mean of `grad_norms` (0 for none), reported as `losses/grad_norm`.
pub fn mean_grad_norm(grad_norms: &[f64]) -> f64 {
    grad_norms.iter().sum::<f64>() / grad_norms.len().max(1) as f64
}

/// What an agent derives from the learner's inference copy (the rollout's plain-Rust actor,
/// `sa_core::plain`), rebuilt at the first use after the network changed; `None` where the
/// builder does not cover the network.
pub struct Derived<T> {
    at: Option<(u64, Option<T>)>,
}

impl<T> Default for Derived<T> {
    fn default() -> Self {
        Self { at: None }
    }
}

impl<T> Derived<T> {
    pub fn get<M: Module>(
        &mut self,
        learner: &mut Learner<M>,
        build: impl FnOnce(&M) -> Option<T>,
    ) -> Option<&T> {
        let generation = learner.generation();
        if self.at.as_ref().map(|(g, _)| *g) != Some(generation) {
            self.at = Some((generation, build(learner.actor())));
        }
        self.at.as_ref().and_then(|(_, v)| v.as_ref())
    }
}

/// The network being trained, its `valid()` copy for rollouts, and its optimiser.
pub struct Learner<M: Module> {
    net: Option<M>,
    actor: Option<M>,
    adam: Adam,
    /// The autodiff training device.
    device: Device,
    /// Counts the changes of the network's values (an update, a load, `map_net`): a copy an
    /// agent derives from [`Learner::actor`] is current while this is unchanged.
    generation: u64,
}

impl<M: Module> Learner<M> {
    /// `net` lives on `device` (an autodiff device).
    pub fn new(net: M, adam: AdamConfig, device: Device) -> Self {
        Self {
            net: Some(net),
            actor: None,
            adam: Adam::new(adam),
            device,
            generation: 0,
        }
    }

    /// The network (on the autodiff device).
    pub fn net(&self) -> &M {
        self.net
            .as_ref()
            .expect("Learner: the network is back after every update")
    }

    /// The inference copy the rollout acts with, made once per update.
    pub fn actor(&mut self) -> &M {
        if self.actor.is_none() {
            self.actor = Some(self.net().valid());
        }
        self.actor.as_ref().expect("actor just set")
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Changes whenever the network's values may have changed (see the field).
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The network changed: the inference copy is stale.
    fn changed(&mut self) {
        self.actor = None;
        self.generation += 1;
    }

    /// `epochs` passes over fresh seeded minibatches of the rollout, one Adam step each on
    /// `loss(net, minibatch)`. Stops at the first non-finite gradient norm or (checked once
    /// per epoch) loss part, keeping the network as it was before that step.
    pub fn epochs(
        &mut self,
        rng: &mut Rng,
        plan: Epochs,
        mut loss: impl FnMut(&M, &Minibatch) -> Loss,
    ) -> Result<Phase, UpdateError> {
        let mut stats = MeanMetrics::default();
        let mut grad_norms = Vec::new();
        for epoch in 0..plan.epochs {
            for indices in minibatches(rng, plan.samples, plan.minibatch_size) {
                let mb = Minibatch::new(indices, &self.device);
                let grad_norm = self.step(|net| loss(net, &mb), &mut stats);
                grad_norms.push(grad_norm);
                if !grad_norm.is_finite() {
                    return Err(UpdateError::NonFinite {
                        update: plan.update,
                        epoch,
                        value: grad_norm,
                    });
                }
            }
            stats.check(plan.update, epoch)?;
        }
        self.changed();
        Ok(Phase {
            metrics: stats.into_metrics(plan.update, plan.epochs)?,
            grad_norms,
        })
    }

    /// One Adam step on the whole rollout's loss (OC's n-step update).
    pub fn step_once(
        &mut self,
        update: u64,
        loss: impl FnOnce(&M) -> Loss,
    ) -> Result<Phase, UpdateError> {
        let mut stats = MeanMetrics::default();
        let grad_norm = self.step(loss, &mut stats);
        if !grad_norm.is_finite() {
            return Err(UpdateError::NonFinite {
                update,
                epoch: 0,
                value: grad_norm,
            });
        }
        self.changed();
        Ok(Phase {
            metrics: stats.into_metrics(update, 0)?,
            grad_norms: vec![grad_norm],
        })
    }

    /// Backward, Adam step (a non-finite gradient leaves the parameters as they were), the loss
    /// parts added to `stats`; returns the gradient norm.
    fn step(&mut self, loss: impl FnOnce(&M) -> Loss, stats: &mut MeanMetrics) -> f64 {
        let net = self.net.take().expect("Learner: network present");
        let Loss { total, parts } = loss(&net);
        let grads = total.backward();
        // The inference copy shares the parameters' buffers; it is stale after this step, and
        // without it Adam updates each buffer in place instead of copying it.
        self.actor = None;
        let (net, grad_norm) = self.adam.step(net, grads);
        self.net = Some(net);
        let mut reported = vec![("losses/loss", total.detach())];
        reported.extend(parts.into_iter().map(|(k, v)| (k, v.detach())));
        stats.add(reported);
        grad_norm
    }

    /// The parameters and Adam's moments, with the algorithm's own `extra` state.
    pub fn state(&self, extra: serde_json::Value) -> AgentState {
        AgentState {
            params: snapshot(self.net()),
            adam: self.adam.state(),
            extra,
        }
    }

    /// Change the network in place (e.g. a flag of a frozen part); the inference copy follows.
    pub fn map_net(&mut self, f: impl FnOnce(M) -> M) {
        let net = self.net.take().expect("Learner: network present");
        self.net = Some(f(net));
        self.changed();
    }

    /// From now on no optimiser step moves the parameters of `net` that `pick` returns (a
    /// transfer's frozen parts): their values stay bit for bit. A later `load_state` keeps it.
    pub fn freeze(&mut self, pick: impl FnOnce(&M) -> Vec<burn::module::ParamId>) {
        let ids = pick(self.net());
        self.adam.freeze(ids);
    }

    /// Load parameters and Adam's moments; a state of other shapes is refused and leaves the
    /// learner as it was.
    pub fn load_state(&mut self, state: &AgentState) -> Result<(), String> {
        check_snapshot(self.net(), &state.params).map_err(|e| e.to_string())?;
        let net = self.net.take().expect("Learner: network present");
        self.net = Some(load_snapshot(net, &state.params).map_err(|e| e.to_string())?);
        let frozen = self.adam.frozen().to_vec();
        self.adam = Adam::from_state(self.adam.config, state.adam.clone());
        self.adam.freeze(frozen);
        self.changed();
        Ok(())
    }
}
