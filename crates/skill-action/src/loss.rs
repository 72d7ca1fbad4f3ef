//! The SA loss of one minibatch (Algorithm 1, lines 24-27; docs/decisions.md §4.2 and §0.1), and
//! the two phase losses of the released code (`sa.update = "two_phase"`, §4.5).

use crate::config::SaConfig;
use crate::net::SaNet;
use burn::module::Module;
use burn::tensor::{Int, Tensor};
use sa_action_decoder::ActionDist;
use sa_core::distributions::CategoricalTensor;
use sa_core::nn::{constant, to_vec};
use sa_core::rng::Rng;
use sa_critic::v_arrival;
use sa_ppo::util::{int1, sample_classes};
use sa_ppo::{
    Loss, Minibatch, PpoConfig, Sign, Surrogate, clipped_surrogate, plus_scaled, value_loss,
};

/// Samples of the rollout on the training device: all of it, or a minibatch taken from it.
pub struct Batch {
    pub obs: Tensor<2>,
    /// `o_{t-1}` as an index (`M` = the start vector).
    pub prev_skill: Tensor<1, Int>,
    /// The stored `o_t`.
    pub skill: Tensor<1, Int>,
    pub action: Tensor<2>,
    pub old_logp_skill: Tensor<1>,
    pub old_logp_action: Tensor<1>,
    /// `A^O`, from `V[s, o_hat_prev]` (Algorithm 1, line 19).
    pub adv_skill: Tensor<1>,
    /// `A^A`, from `Q_O[s, o_hat]` (Algorithm 1, line 20).
    pub adv_action: Tensor<1>,
    /// Target of `Q_O(s_t, o_hat_t)`.
    pub returns: Tensor<1>,
    /// `R^O`, the target of `V[s_t, o_hat_{t-1}]` (only for `sa.update = "two_phase"`).
    pub returns_skill: Option<Tensor<1>>,
}

impl Batch {
    /// The rows of minibatch `mb`.
    pub fn take(&self, mb: &Minibatch) -> Batch {
        Batch {
            obs: mb.take(&self.obs),
            prev_skill: mb.take(&self.prev_skill),
            skill: mb.take(&self.skill),
            action: mb.take(&self.action),
            old_logp_skill: mb.take(&self.old_logp_skill),
            old_logp_action: mb.take(&self.old_logp_action),
            adv_skill: mb.take(&self.adv_skill),
            adv_action: mb.take(&self.adv_action),
            returns: mb.take(&self.returns),
            returns_skill: self.returns_skill.as_ref().map(|r| mb.take(r)),
        }
    }
}

/// The loss and its parts, each a `[1]` tensor.
pub struct SaLoss {
    pub total: Tensor<1>,
    pub skill_policy: Tensor<1>,
    pub action_policy: Tensor<1>,
    pub value: Tensor<1>,
    pub skill_entropy: Tensor<1>,
    pub action_entropy: Tensor<1>,
    pub skill_approx_kl: Tensor<1>,
    pub action_approx_kl: Tensor<1>,
    pub skill_clipfrac: Tensor<1>,
    pub action_clipfrac: Tensor<1>,
}

/// `noise`: the dropout masks' generator (`sa.attention_block = "transformer"`), else `None`.
/// `redraw`: the generator of `sa.action_redraw_bug`'s skills, else `None`.
pub fn sa_loss(
    net: &SaNet,
    mb: Batch,
    sa: &SaConfig,
    ppo: &PpoConfig,
    noise: Option<&mut Rng>,
    redraw: Option<&mut Rng>,
) -> SaLoss {
    let table = net.skill_policy.context_table(); // [W_S; o_hat_start], [M + 1, E]
    let o_hat_prev = table.clone().select(0, mb.prev_skill.clone());
    // The skill the decoder and the critic see: o_t (or, with the bug, one drawn afresh).
    let decoded = match redraw {
        Some(rng) => redraw_skills(net, &mb.obs, &mb.prev_skill, rng),
        None => mb.skill.clone(),
    };
    let o_hat = context_rows(&table, decoded.clone(), sa); // W_S^T o_t

    let adv = (mb.old_logp_skill, mb.adv_skill);
    let prev = (mb.prev_skill, o_hat_prev);
    let (p_skill, skill) = skill_term(net, mb.obs.clone(), prev, mb.skill, adv, ppo, noise);
    let adv = (mb.old_logp_action, mb.adv_action);
    let (p_action, action) = action_term(net, mb.obs.clone(), o_hat.clone(), mb.action, adv, ppo);

    // Critic Q_O(s_t, o_hat_t) (Eq. 15), 1/2 (Q_O - R)^2.
    let q_o = net.q_taken(mb.obs, o_hat, decoded);
    let value = value_loss(q_o, mb.returns);

    let skill_entropy = p_skill.entropy().mean();
    let action_entropy = p_action.entropy().mean();
    // skill + action + c_v value - c_o H^O - c_a H^A, each `+ c x` one recorded op.
    let total = skill.loss.clone() + action.loss.clone();
    let total = plus_scaled(&total, &value, ppo.value_coef, Sign::Plus);
    let total = plus_scaled(&total, &skill_entropy, sa.skill_entropy_coef, Sign::Minus);
    let total = plus_scaled(&total, &action_entropy, sa.action_entropy_coef, Sign::Minus);
    SaLoss {
        total,
        skill_policy: skill.loss,
        action_policy: action.loss,
        value,
        skill_entropy,
        action_entropy,
        skill_approx_kl: skill.approx_kl,
        action_approx_kl: action.approx_kl,
        skill_clipfrac: skill.clipfrac,
        action_clipfrac: action.clipfrac,
    }
}

/// Skill policy `P(o_t | s_t, o_hat_{t-1})` (Eq. 10-12), PPO-clip with `A^O` (Theorem 3.6,
/// Eq. 8); `prev` are `o_{t-1}` and their contexts, `(old, adv)` the stored log-probabilities
/// and the advantages.
fn skill_term(
    net: &SaNet,
    obs: Tensor<2>,
    (prev, o_hat_prev): (Tensor<1, Int>, Tensor<2>),
    skill: Tensor<1, Int>,
    (old, adv): (Tensor<1>, Tensor<1>),
    ppo: &PpoConfig,
    noise: Option<&mut Rng>,
) -> (CategoricalTensor, Surrogate) {
    let logits = net.skill_policy.logits_at(obs, prev, o_hat_prev, noise);
    let p_skill = CategoricalTensor::from_logits(logits);
    let surrogate = clipped_surrogate(p_skill.log_prob(skill), old, adv, ppo.clip_ratio);
    (p_skill, surrogate)
}

/// Action policy `P(a_t | s_t, o_hat_t)` (Eq. 13-14) at the stored `o_t`, PPO-clip with `A^A`
/// (Theorem 3.7, Eq. 9).
fn action_term(
    net: &SaNet,
    obs: Tensor<2>,
    o_hat: Tensor<2>,
    action: Tensor<2>,
    (old, adv): (Tensor<1>, Tensor<1>),
    ppo: &PpoConfig,
) -> (ActionDist, Surrogate) {
    let p_action = net.decoder.forward(obs, o_hat);
    let surrogate = clipped_surrogate(p_action.log_prob(action), old, adv, ppo.clip_ratio);
    (p_action, surrogate)
}

/// `sa.action_redraw_bug`: one skill per row drawn from the current skill policy
/// `P(. | s_t, o_hat_{t-1})`, its dropout masks (transformer block) and the draw from `rng`, as
/// the SA authors' forward pass samples one in every minibatch. Computed on the policy's
/// values (`valid()`), so that nothing is recorded against its parameters; the index carries
/// no gradient.
fn redraw_skills(
    net: &SaNet,
    obs: &Tensor<2>,
    prev: &Tensor<1, Int>,
    rng: &mut Rng,
) -> Tensor<1, Int> {
    let policy = net.skill_policy.valid();
    let prev_v = prev.clone().inner();
    let prev_context = policy.context_table().select(0, prev_v.clone());
    let logits = policy.logits_at(obs.clone().inner(), prev_v, prev_context, Some(rng));
    let m = policy.num_skills();
    let drawn = sample_classes(&to_vec(logits), m, rng, false);
    let drawn = drawn.into_iter().map(|k| k as i64).collect();
    int1(drawn, &obs.device())
}

/// The context the action decoder and the critic see: `W_S^T o_t` (or `W_S` itself) with
/// gradients into `W_S` (the paper), or detached (`sa.detach_context`, the released code).
fn context(o_hat: Tensor<2>, sa: &SaConfig) -> Tensor<2> {
    if sa.detach_context {
        constant(o_hat)
    } else {
        o_hat
    }
}

/// The rows `skills` of the context `table` for the decoder and the critic: with
/// `sa.detach_context`, taken from its values, so that no graph is recorded (`constant`).
fn context_rows(table: &Tensor<2>, skills: Tensor<1, Int>, sa: &SaConfig) -> Tensor<2> {
    if sa.detach_context {
        constant(constant(table.clone()).select(0, constant(skills)))
    } else {
        table.clone().select(0, skills)
    }
}

/// The metric names of the two phases' losses.
const SKILL_PHASE: [&str; 4] = [
    "losses/skill_policy_loss",
    "losses/skill_value_loss",
    "losses/skill_approx_kl",
    "losses/skill_clipfrac",
];
const ACTION_PHASE: [&str; 4] = [
    "losses/action_policy_loss",
    "losses/value_loss",
    "losses/approx_kl",
    "losses/clipfrac",
];

/// The released code's skill phase: skill PPO-clip with `A^O`, minus the skill entropy bonus,
/// plus `1/2 (V[s_t, o_hat_{t-1}] - R^O)^2` with `V` from Eq. 5 at the current networks (`P` not
/// detached, so that this value loss moves the skill policy too, as it does in that code).
pub fn skill_phase_loss(
    net: &SaNet,
    mb: Batch,
    sa: &SaConfig,
    ppo: &PpoConfig,
    noise: Option<&mut Rng>,
) -> Loss {
    let table = net.skill_policy.context_table();
    let o_hat_prev = table.clone().select(0, mb.prev_skill.clone());
    let adv = (mb.old_logp_skill, mb.adv_skill);
    let prev = (mb.prev_skill, o_hat_prev);
    let (p_skill, skill) = skill_term(net, mb.obs.clone(), prev, mb.skill.clone(), adv, ppo, noise);
    let w_s = context(net.skill_policy.w_s_val(), sa);
    let o_hat = context_rows(&table, mb.skill, sa);
    let v = v_arrival(
        p_skill.log_probs.clone().exp(),
        net.q_all(mb.obs, w_s, o_hat),
    );
    let returns_skill = mb.returns_skill.expect("two_phase: the batch holds R^O");
    let value = value_loss(v, returns_skill);
    let entropy = p_skill.entropy().mean();
    Loss::actor_critic(skill, value, ppo.value_coef, SKILL_PHASE).minus_bonus(
        "losses/skill_entropy",
        entropy,
        sa.skill_entropy_coef,
    )
}

/// The released code's action phase: action PPO-clip with `A^A` at the stored skill,
/// `1/2 (Q_O - R^A)^2`, minus the action entropy bonus. `redraw`: `sa.action_redraw_bug`'s
/// generator (the skill decoded and valued is drawn afresh), else `None`.
pub fn action_phase_loss(
    net: &SaNet,
    mb: Batch,
    sa: &SaConfig,
    ppo: &PpoConfig,
    redraw: Option<&mut Rng>,
) -> Loss {
    let decoded = match redraw {
        Some(rng) => redraw_skills(net, &mb.obs, &mb.prev_skill, rng),
        None => mb.skill,
    };
    let o_hat = context_rows(&net.skill_policy.context_table(), decoded.clone(), sa);
    let adv = (mb.old_logp_action, mb.adv_action);
    let (p_action, action) = action_term(net, mb.obs.clone(), o_hat.clone(), mb.action, adv, ppo);
    let value = value_loss(net.q_taken(mb.obs, o_hat, decoded), mb.returns);
    let entropy = p_action.entropy().mean();
    Loss::actor_critic(action, value, ppo.value_coef, ACTION_PHASE).minus_bonus(
        "losses/entropy",
        entropy,
        sa.action_entropy_coef,
    )
}
