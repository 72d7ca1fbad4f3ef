//! The SA loss of one minibatch (Algorithm 1, lines 24-27; docs/decisions.md §4.2 and §0.1).

use crate::config::SaConfig;
use crate::net::SaNet;
use burn::tensor::{Int, Tensor};
use sa_core::distributions::CategoricalTensor;
use sa_ppo::{Minibatch, PpoConfig, clipped_surrogate, value_loss};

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

pub fn sa_loss(net: &SaNet, mb: Batch, sa: &SaConfig, ppo: &PpoConfig) -> SaLoss {
    let table = net.skill_policy.context_table(); // [W_S; o_hat_start], [M + 1, E]
    let o_hat_prev = table.clone().select(0, mb.prev_skill);
    let o_hat = table.select(0, mb.skill.clone()); // W_S^T o_t, gradients reach W_S (no detach)

    // Skill policy P(o_t | s_t, o_hat_{t-1}) (Eq. 10-12), PPO-clip with A^O (Theorem 3.6, Eq. 8).
    let p_skill =
        CategoricalTensor::from_logits(net.skill_policy.forward(mb.obs.clone(), o_hat_prev).logits);
    let skill = clipped_surrogate(
        p_skill.log_prob(mb.skill),
        mb.old_logp_skill,
        mb.adv_skill,
        ppo.clip,
    );

    // Action policy P(a_t | s_t, o_hat_t) (Eq. 13-14) at the stored o_t, PPO-clip with A^A
    // (Theorem 3.7, Eq. 9).
    let p_action = net.decoder.forward(mb.obs.clone(), o_hat.clone());
    let action = clipped_surrogate(
        p_action.log_prob(mb.action),
        mb.old_logp_action,
        mb.adv_action,
        ppo.clip,
    );

    // Critic Q_O(s_t, o_hat_t) (Eq. 15), 1/2 (Q_O - R)^2.
    let q_o = net.critic.forward(mb.obs, o_hat);
    let value = value_loss(q_o, mb.returns);

    let skill_entropy = p_skill.entropy().mean();
    let action_entropy = p_action.entropy().mean();
    let total = skill.loss.clone() + action.loss.clone() + value.clone().mul_scalar(ppo.value_coef)
        - skill_entropy.clone().mul_scalar(sa.skill_entropy_coef)
        - action_entropy.clone().mul_scalar(sa.action_entropy_coef);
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
