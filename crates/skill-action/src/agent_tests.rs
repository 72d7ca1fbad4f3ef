//! The rollout's side of `sa.rollout_dropout_bug` (its update side is the loss's own).

use super::*;
use sa_core::BoxSpace;

fn agent(sa: SaConfig) -> SaAgent {
    let ppo = PpoConfig {
        num_envs: 1,
        ..PpoConfig::default()
    };
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    SaAgent::new(3, space, sa, ppo, &mut seeded(0, 0), &Device::flex())
}

/// The chosen skill's probability (the mode: the draw is not what is tested) at `obs`, through
/// the masks of `masks` (None: no dropout).
fn mode_logp(a: &mut SaAgent, obs: &[f32], masks: Option<u64>) -> (usize, Vec<f32>) {
    let mut generator = masks.map(|s| seeded(s, 0xd20a));
    let (skills, _, logp) = a.policy_step(obs, &mut seeded(1, 0), true, generator.as_mut());
    (skills[0], logp)
}

#[test]
fn rollout_dropout_bug_acts_through_a_fresh_mask_and_keeps_what_it_acted_with() {
    let sa = SaConfig {
        attention_block: AttentionBlock::Transformer,
        rollout_dropout_bug: true,
        ..SaConfig::default()
    };
    let obs = [0.3f32, -0.2, 0.5];
    let mut a = agent(sa.clone());
    // Without masks nothing is kept (the update recomputes the old log-probabilities).
    assert!(mode_logp(&mut a, &obs, None).1.is_empty());
    // Each mask gives the skills other probabilities (dropout 0.2 inside the block); the same
    // mask gives the same bits.
    let acted: Vec<f32> = (0..16)
        .map(|s| mode_logp(&mut a, &obs, Some(s)).1[0])
        .collect();
    assert!(acted.iter().all(|lp| lp.is_finite() && *lp <= 0.0));
    assert!(
        acted.iter().any(|lp| (lp - acted[0]).abs() > 1e-4),
        "{acted:?}"
    );
    assert_eq!(
        mode_logp(&mut a, &obs, Some(3)).1[0].to_bits(),
        acted[3].to_bits()
    );

    // With dropout 0 a mask changes nothing: what the rollout keeps is the log-probability of
    // the skill it chose under the unmasked policy.
    let mut b = agent(SaConfig { dropout: 0.0, ..sa });
    let (k, kept) = mode_logp(&mut b, &obs, Some(0));
    let actor = b.actor();
    let dev = actor.skill_policy.w_s.val().device();
    let m = actor.skill_policy.num_skills();
    let table = actor.skill_policy.context_table();
    let prev = int1(vec![m as i64], &dev);
    let ctx = table.select(0, prev.clone());
    let obs_t = tensor2(obs.to_vec(), 1, 3, &dev);
    let logits = actor.skill_policy.logits_at(obs_t, prev, ctx, None);
    let reference = to_vec(log_softmax(logits, 1))[k];
    assert!(
        (kept[0] - reference).abs() < 1e-6,
        "{} vs {reference}",
        kept[0]
    );
}
