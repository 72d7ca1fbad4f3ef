//! Algorithm 1, lines 19-20: the two advantages and the critic's target of one rollout
//! (docs/decisions.md §4.2).

use sa_ppo::{PpoConfig, advantages_and_returns};

/// Per sample of the rollout (time-major).
#[derive(Debug, Clone, PartialEq)]
pub struct SaTargets {
    /// `A^O`: GAE on the skill value upon arrival `V[s_t, o_hat_{t-1}]` (Eq. 5; line 19).
    pub adv_skill: Vec<f32>,
    /// `A^A`: GAE on `Q_O[s_t, o_hat_t]` (Eq. 15; line 20).
    pub adv_action: Vec<f32>,
    /// The target of `Q_O(s_t, o_hat_t)`, from the `A^A` chain (`ppo.value_target`).
    pub returns: Vec<f32>,
    /// `R^O`, from the `A^O` chain: the target of `V[s_t, o_hat_{t-1}]` in the released code's
    /// skill phase (`sa.update = "two_phase"`).
    pub returns_skill: Vec<f32>,
}

/// `v_arrival = (V[s_t, o_hat_{t-1}], its next-state values V[s_{t+1}, o_hat_t])` and
/// `q_o = (Q_O[s_t, o_hat_t], its next-state values Q_O[s_{t+1}, o_hat_{t+1}])`; both chains
/// bootstrap truncations and the rollout's end with `V[s', o_hat_t]`. Each advantage is
/// normalised on its own if `ppo.normalize_advantages`.
pub fn sa_targets(
    num_envs: usize,
    rewards: &[f32],
    v_arrival: (&[f32], &[f32]),
    q_o: (&[f32], &[f32]),
    flags: (&[bool], &[bool]),
    ppo: &PpoConfig,
) -> SaTargets {
    let (adv_skill, returns_skill) =
        advantages_and_returns(num_envs, rewards, v_arrival, flags, ppo);
    let (adv_action, returns) = advantages_and_returns(num_envs, rewards, q_o, flags, ppo);
    SaTargets {
        adv_skill,
        adv_action,
        returns,
        returns_skill,
    }
}
