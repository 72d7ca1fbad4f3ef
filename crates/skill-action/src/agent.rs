//! The SA agent: rollouts on the `valid()` networks, Algorithm 1's two advantages, PPO updates.

use crate::config::{SaConfig, SaUpdate};
use crate::loss::{Batch, action_phase_loss, sa_loss, skill_phase_loss};
use crate::net::SaNet;
use crate::targets::sa_targets;
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Tensor};
use sa_action_decoder::ActionDist;
use sa_core::Space;
use sa_core::nn::{tensor2, to_vec};
use sa_core::plain::{PlainGaussian, cat_cols};
use sa_core::rng::{Rng, seeded, uniform};
use sa_critic::v_arrival;
use sa_ppo::util::{float1, float2, int1, sample_classes, sample_gaussian};
use sa_ppo::{
    Agent, AgentState, Derived, Epochs, Learner, Loss, Metrics, Minibatch, Outcome, PpoConfig,
    Rollout, UpdateError, env_actions, mean_grad_norm, next_values, param_ids,
};
use sa_run::metrics::{ACTION_STD, SKILL_ENTROPY, skill_duration, skill_usage};
use sa_skill_policy::plain::PlainSkillPolicy;
use sa_skill_policy::{AttentionBlock, TransferFreeze};
use serde::{Deserialize, Serialize};

/// One rollout: the shared part and each step's previous and chosen skill, in the same order.
#[derive(Default)]
struct SaRollout {
    base: Rollout,
    /// `o_{t-1}` (`M` at an episode start).
    prev_skill: Vec<i64>,
    /// `o_t`.
    skill: Vec<i64>,
    /// `log P(o_t | s_t, o_hat_{t-1})` as the rollout chose it, through its dropout mask
    /// (`sa.rollout_dropout_bug` only; empty otherwise).
    acted_logp_skill: Vec<f32>,
}

/// Per-env bookkeeping that survives across rollouts (and checkpoints).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct EnvTrack {
    /// Previous skill index (`M` = start of an episode).
    prev: Vec<usize>,
    /// Length of the current run of one skill, per env.
    run: Vec<usize>,
    updates: u64,
    /// Finished skill runs since the last update: `(skill, length)` (kept in the checkpoint:
    /// a transfer's switch ends episodes between an update and its checkpoint).
    #[serde(default)]
    durations: Vec<(usize, usize)>,
}

/// The Skill-Action agent (Algorithm 1, A.7).
pub struct SaAgent {
    learner: Learner<SaNet>,
    pub sa: SaConfig,
    pub ppo: PpoConfig,
    obs_dim: usize,
    action_space: Space,
    track: EnvTrack,
    buf: SaRollout,
    /// The rollout's plain copy of the actor.
    plain: Derived<PlainActor>,
}

/// The skill policy and the action decoder without burn (`sa_core::plain`), bit for bit the
/// `valid()` networks' values: the paper's form with a Gaussian head on burn-flex. The rollout's
/// batch-of-one steps are bound by burn's per-op overhead, not by their arithmetic.
struct PlainActor {
    policy: PlainSkillPolicy,
    decoder: PlainGaussian,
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
            learner: Learner::new(net, ppo.adam(), device),
            track: EnvTrack {
                prev: vec![m; n],
                run: vec![0; n],
                updates: 0,
                durations: Vec::new(),
            },
            sa,
            ppo,
            obs_dim,
            action_space,
            buf: SaRollout::default(),
            plain: Derived::default(),
        }
    }

    /// The networks (on the autodiff device).
    pub fn net(&self) -> &SaNet {
        self.learner.net()
    }

    /// The inference copy of the networks the rollout uses.
    pub fn actor(&mut self) -> &SaNet {
        self.learner.actor()
    }

    fn ensure_envs(&mut self, n: usize) {
        if self.track.prev.len() != n {
            self.track.prev = vec![self.sa.num_skills; n];
            self.track.run = vec![0; n];
        }
    }

    /// Sample (or pick the mode of) a skill and an action for every env. `masks`: the
    /// generator of the skill policy's dropout masks (`sa.rollout_dropout_bug`), which also
    /// returns each chosen skill's log-probability; `None` acts without dropout.
    fn policy_step(
        &mut self,
        obs: &[f32],
        rng: &mut Rng,
        deterministic: bool,
        mut masks: Option<&mut Rng>,
    ) -> (Vec<usize>, Vec<f32>, Vec<f32>) {
        let (s, e, m) = (self.obs_dim, self.sa.embed_dim, self.sa.num_skills);
        let n = obs.len() / s;
        self.ensure_envs(n);
        let plain = self.plain.get(&mut self.learner, |actor| {
            let policy = PlainSkillPolicy::new(&actor.skill_policy)?;
            let decoder = actor.decoder.plain()?;
            Some(PlainActor { policy, decoder })
        });
        if let Some(p) = plain.filter(|_| masks.is_none()) {
            let logits = p.policy.logits(obs, &self.track.prev);
            let skills = sample_classes(&logits, m, rng, deterministic);
            let input = cat_cols(obs, s, &p.policy.contexts(&skills), e);
            let mean = p.decoder.mean(input, n);
            let a = p.decoder.std.len();
            let raw = sample_gaussian(&mean, &p.decoder.std, a, rng, deterministic);
            return (skills, raw, Vec::new());
        }
        let prev: Vec<i64> = self.track.prev.iter().map(|p| *p as i64).collect();
        let actor = self.actor();
        let dev = actor.skill_policy.w_s.val().device();
        let obs_t = tensor2(obs.to_vec(), n, s, &dev);
        let table = actor.skill_policy.context_table();
        let prev = int1(prev, &dev);
        let prev_ctx = table.clone().select(0, prev.clone());
        let logits =
            actor
                .skill_policy
                .logits_at(obs_t.clone(), prev, prev_ctx, masks.as_deref_mut());
        let logits = to_vec(logits);
        let m = logits.len() / n;
        let skills = sample_classes(&logits, m, rng, deterministic);
        let acted_logp = match masks {
            Some(_) => log_prob_of(&logits, m, &skills),
            None => Vec::new(),
        };
        let ctx = table.select(0, int1(skills.iter().map(|k| *k as i64).collect(), &dev));
        let raw = match actor.decoder.forward(obs_t, ctx) {
            ActionDist::Gaussian(g) => {
                let a = g.mean.dims()[1];
                sample_gaussian(&to_vec(g.mean), &to_vec(g.std), a, rng, deterministic)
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
        (skills, raw, acted_logp)
    }

    /// One evaluation step that also returns the chosen skills (for the skill analysis):
    /// like [`Agent::act_eval`], skills first, then env actions.
    pub fn act_with_skills(
        &mut self,
        obs: &[f32],
        deterministic: bool,
        rng: &mut Rng,
    ) -> (Vec<usize>, Vec<f64>) {
        let (skills, raw, _) = self.policy_step(obs, rng, deterministic, None);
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
    /// The vector critic head needs a skill at `s`: it is drawn from `P(. | s, o_hat_prev)`
    /// with `rng` (the released code samples it in its forward pass); the paper's form draws
    /// nothing.
    fn v_arrival_of(
        &self,
        actor: &SaNet,
        obs: Vec<f32>,
        prev: Vec<i64>,
        rng: &mut Rng,
    ) -> Vec<f32> {
        if prev.is_empty() {
            return Vec::new();
        }
        let dev = actor.skill_policy.w_s.val().device();
        let obs = float2(obs, self.obs_dim, &dev);
        let table = actor.skill_policy.context_table();
        let prev = int1(prev, &dev);
        let ctx = table.clone().select(0, prev.clone());
        let logits = actor.skill_policy.logits_at(obs.clone(), prev, ctx, None);
        let taken = if actor.critic.is_vector() {
            let m = self.sa.num_skills;
            let drawn = sample_classes(&to_vec(logits.clone()), m, rng, false);
            table.select(0, int1(drawn.iter().map(|k| *k as i64).collect(), &dev))
        } else {
            table.narrow(0, 0, 1) // unused by the per-skill head
        };
        let probs = softmax(logits, 1);
        let q = actor.q_all(obs, actor.skill_policy.w_s.val(), taken);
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
        // The step's dropout masks from their own generator, seeded from the rollout's (so
        // that without the switch the rollout draws nothing more).
        let mut masks = self
            .sa
            .rollout_dropout_bug
            .then(|| seeded((uniform(rng, 0.0, 1.0) * 2f64.powi(53)) as u64, 0xd20a));
        let (skills, raw, acted_logp) = self.policy_step(obs, rng, false, masks.as_mut());
        self.buf.acted_logp_skill.extend(acted_logp);
        let m = self.sa.num_skills;
        for (i, &k) in skills.iter().enumerate() {
            let prev = self.track.prev[i];
            if prev == k {
                self.track.run[i] += 1;
            } else {
                if prev != m && self.track.run[i] > 0 {
                    self.track.durations.push((prev, self.track.run[i]));
                }
                self.track.run[i] = 1;
            }
            self.buf.prev_skill.push(prev as i64);
            self.buf.skill.push(k as i64);
            self.track.prev[i] = k;
        }
        self.buf.base.push(obs, &raw);
        env_actions(&raw, &self.action_space, self.ppo.action_scaling)
    }

    fn record(&mut self, o: &Outcome) {
        let tat = self.ppo.truncation_as_termination;
        for i in self.buf.base.record(o, tat) {
            self.episode_end(i);
        }
    }

    fn rollout_full(&self) -> bool {
        self.buf.base.steps >= self.ppo.rollout_length
    }

    fn update(&mut self, next_obs: &[f32], rng: &mut Rng) -> Result<Metrics, UpdateError> {
        let SaRollout {
            base: buf,
            prev_skill,
            skill,
            acted_logp_skill,
        } = std::mem::take(&mut self.buf);
        let n = self.track.prev.len();
        let len = buf.len();
        let (s, m, aw) = (self.obs_dim, self.sa.num_skills, self.action_width());
        let actor = self.actor().clone();
        let dev = actor.skill_policy.w_s.val().device();

        // Old log-probabilities and values, one batched pass over the rollout.
        let obs_all = float2(buf.obs.clone(), s, &dev);
        let table = actor.skill_policy.context_table();
        let prev_all = int1(prev_skill.clone(), &dev);
        let skill_all = int1(skill.clone(), &dev);
        let prev_ctx = table.clone().select(0, prev_all.clone());
        let log_p = log_softmax(
            actor
                .skill_policy
                .logits_at(obs_all.clone(), prev_all, prev_ctx, None),
            1,
        );
        let taken = table.clone().select(0, skill_all.clone());
        let w_s = actor.skill_policy.w_s.val();
        let q_all = q_all_in_chunks(&actor, obs_all.clone(), w_s, taken.clone());
        let v_o = to_vec(v_arrival(log_p.clone().exp(), q_all.clone())); // V[s_t, o_hat_{t-1}]
        let skill_idx2 = skill_all.clone().reshape([len, 1]);
        let q_taken = to_vec(q_all.gather(1, skill_idx2.clone()).reshape([len])); // Q_O[s_t, o_hat_t]
        let old_logp_skill = if self.sa.rollout_dropout_bug {
            acted_logp_skill
        } else {
            to_vec(log_p.clone().gather(1, skill_idx2).reshape([len]))
        };
        let skill_entropy = to_vec((log_p.clone().exp() * log_p).sum_dim(1).neg().mean())[0];
        let actions_t = float2(buf.action.clone(), aw, &dev);
        let acted = actor.decoder.forward(obs_all, taken);
        let old_logp_action = to_vec(acted.log_prob(actions_t));
        let action_std = acted.mean_std();

        // Bootstrap values V[s', o_t] for truncated episodes' final observations and for the
        // observations after the rollout; V[s_{t+1}, o_hat_t] and Q_O[s_{t+1}, o_hat_{t+1}]
        // inside it.
        let (boot_obs, boot_at) = buf.bootstrap_states(next_obs, n, s);
        let boot_prev: Vec<i64> = boot_at.iter().map(|i| skill[*i]).collect();
        let boot = self.v_arrival_of(&actor, boot_obs, boot_prev, rng);
        let (terminated, done) = buf.flags(self.ppo.truncation_as_termination);
        let t = sa_targets(
            n,
            &buf.reward,
            (&v_o, &next_values(&v_o, n, &boot_at, &boot)),
            (&q_taken, &next_values(&q_taken, n, &boot_at, &boot)),
            (&terminated, &done),
            &self.ppo,
        );

        // The rollout, uploaded once to the training device; minibatches are `select`s of it.
        let d = &self.learner.device().clone();
        let all = Batch {
            obs: float2(buf.obs, s, d),
            prev_skill: int1(prev_skill, d),
            skill: int1(skill.clone(), d),
            action: float2(buf.action, aw, d),
            old_logp_skill: float1(old_logp_skill, d),
            old_logp_action: float1(old_logp_action, d),
            adv_skill: float1(t.adv_skill, d),
            adv_action: float1(t.adv_action, d),
            returns: float1(t.returns, d),
            returns_skill: (self.sa.update == SaUpdate::TwoPhase)
                .then(|| float1(t.returns_skill, d)),
        };
        let plan = Epochs::of(&self.ppo, len, self.track.updates);
        let (sa, ppo) = (&self.sa, &self.ppo);
        // The dropout masks of the transformer block, from their own generator (seeded from the
        // update's, so that the paper's form draws nothing more).
        let mut noise = (sa.attention_block == AttentionBlock::Transformer)
            .then(|| seeded((uniform(rng, 0.0, 1.0) * 2f64.powi(53)) as u64, 0xd209));
        // `sa.action_redraw_bug`'s skills (and their masks), likewise from their own generator.
        let mut redraw = sa
            .action_redraw_bug
            .then(|| seeded((uniform(rng, 0.0, 1.0) * 2f64.powi(53)) as u64, 0xd20b));
        let (mut metrics, grad_norms) = match sa.update {
            SaUpdate::Joint => {
                let phase = self.learner.epochs(rng, plan, |net, mb| {
                    let l = sa_loss(net, all.take(mb), sa, ppo, noise.as_mut(), redraw.as_mut());
                    Loss::new(l.total)
                        .part("losses/skill_policy_loss", l.skill_policy)
                        .part("losses/action_policy_loss", l.action_policy)
                        .part("losses/value_loss", l.value)
                        .part("losses/entropy", l.action_entropy)
                        .part("losses/skill_entropy", l.skill_entropy)
                        .part("losses/approx_kl", l.action_approx_kl)
                        .part("losses/skill_approx_kl", l.skill_approx_kl)
                        .part("losses/clipfrac", l.action_clipfrac)
                        .part("losses/skill_clipfrac", l.skill_clipfrac)
                })?;
                (phase.metrics, phase.grad_norms)
            }
            SaUpdate::TwoPhase => {
                // The released code: the skill phase and the action phase, `ppo.epochs` epochs
                // each, in random order.
                let mut skill = |net: &SaNet, mb: &Minibatch| {
                    skill_phase_loss(net, all.take(mb), sa, ppo, noise.as_mut())
                };
                let mut action = |net: &SaNet, mb: &Minibatch| {
                    action_phase_loss(net, all.take(mb), sa, ppo, redraw.as_mut())
                };
                let learner = &mut self.learner;
                // The skill phase's metrics come first whichever phase ran first; the gradient
                // norms stay in the order the steps were taken.
                let (skill_p, action_p, grad_norms) = if uniform(rng, 0.0, 1.0) < 0.5 {
                    let s = learner.epochs(rng, plan, &mut skill)?;
                    let a = learner.epochs(rng, plan, &mut action)?;
                    let norms = [s.grad_norms.as_slice(), &a.grad_norms].concat();
                    (s.metrics, a.metrics, norms)
                } else {
                    let a = learner.epochs(rng, plan, &mut action)?;
                    let s = learner.epochs(rng, plan, &mut skill)?;
                    let norms = [a.grad_norms.as_slice(), &s.grad_norms].concat();
                    (s.metrics, a.metrics, norms)
                };
                let total: f64 = skill_p
                    .iter()
                    .chain(&action_p)
                    .filter(|(k, _)| k == "losses/loss")
                    .map(|(_, v)| v)
                    .sum();
                let mut metrics = vec![("losses/loss".to_string(), total)];
                let parts = skill_p.into_iter().chain(action_p);
                metrics.extend(parts.filter(|(k, _)| k != "losses/loss"));
                (metrics, grad_norms)
            }
        };
        metrics.push(("losses/grad_norm".into(), mean_grad_norm(&grad_norms)));
        self.track.updates += 1;
        let pl = metrics
            .iter()
            .filter(|(k, _)| k.ends_with("_policy_loss"))
            .map(|(_, v)| v)
            .sum::<f64>();
        metrics.push(("losses/policy_loss".into(), pl));
        metrics.push((SKILL_ENTROPY.into(), skill_entropy as f64));
        metrics.extend(action_std.map(|v| (ACTION_STD.to_string(), v)));
        let durations = std::mem::take(&mut self.track.durations);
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
                metrics.push((skill_duration(k), mean));
            }
        }
        for k in 0..m {
            let used = skill.iter().filter(|s| **s == k as i64).count();
            metrics.push((skill_usage(k), used as f64 / len.max(1) as f64));
        }
        Ok(metrics)
    }

    fn act_eval(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Vec<f64> {
        let (skills, raw, _) = self.policy_step(obs, rng, deterministic, None);
        for (i, k) in skills.into_iter().enumerate() {
            self.track.prev[i] = k;
        }
        env_actions(&raw, &self.action_space, self.ppo.action_scaling)
    }

    fn episode_end(&mut self, env_index: usize) {
        let m = self.sa.num_skills;
        if let Some(prev) = self.track.prev.get_mut(env_index) {
            if *prev != m && self.track.run[env_index] > 0 {
                self.track
                    .durations
                    .push((*prev, self.track.run[env_index]));
            }
            *prev = m;
            self.track.run[env_index] = 0;
        }
    }

    fn state(&self) -> AgentState {
        self.learner
            .state(serde_json::to_value(&self.track).unwrap_or_default())
    }

    /// The paper's transfer (§4.4): `W_S` frozen (`sa.transfer_freeze = "context"`), or the
    /// whole skill policy, or nothing. Frozen parameters get no gradient (detached) and no
    /// optimiser step, so their values stay bit for bit.
    fn switch_task(&mut self) {
        let freeze = self.sa.transfer_freeze;
        if freeze == TransferFreeze::None {
            return;
        }
        self.learner.freeze(|net: &SaNet| match freeze {
            TransferFreeze::SkillPolicy => param_ids(&net.skill_policy),
            _ => vec![net.skill_policy.w_s.id],
        });
        self.learner.map_net(|mut net: SaNet| {
            net.skill_policy.frozen = Some(freeze);
            net
        });
    }

    fn load_state(&mut self, state: &AgentState) -> Result<(), String> {
        // Both checked before anything changes, so a mismatched state leaves the agent as it was.
        let track = serde_json::from_value(state.extra.clone())
            .map_err(|e| format!("SA agent state: {e}"))?;
        self.learner.load_state(state)?;
        self.track = track;
        Ok(())
    }
}

/// `log softmax(logits)[k]` of each row's chosen class `k` (`logits [n, m]`, host-side).
fn log_prob_of(logits: &[f32], m: usize, chosen: &[usize]) -> Vec<f32> {
    logits
        .chunks(m.max(1))
        .zip(chosen)
        .map(|(row, &k)| {
            let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let sum: f32 = row.iter().map(|l| (l - max).exp()).sum();
            row[k] - max - sum.ln()
        })
        .collect()
}

/// Rows of the rollout per `q_all` call in the targets.
const Q_ALL_CHUNK: usize = 256;

/// `Q_O[s, o]` for every skill `o` of every row, as `actor.q_all`, `Q_ALL_CHUNK` rows at a time
/// (no row depends on another): over a whole rollout at M = 64, the critic's `[2048 M, H]`
/// activations would be tens of MB, allocated and zeroed afresh every iteration.
fn q_all_in_chunks(actor: &SaNet, obs: Tensor<2>, w_s: Tensor<2>, taken: Tensor<2>) -> Tensor<2> {
    let [len, _] = obs.dims();
    let chunks: Vec<Tensor<2>> = (0..len)
        .step_by(Q_ALL_CHUNK)
        .map(|i| {
            let n = Q_ALL_CHUNK.min(len - i);
            actor.q_all(
                obs.clone().narrow(0, i, n),
                w_s.clone(),
                taken.clone().narrow(0, i, n),
            )
        })
        .collect();
    Tensor::cat(chunks, 0)
}

#[cfg(test)]
#[path = "agent_tests.rs"]
mod tests;
