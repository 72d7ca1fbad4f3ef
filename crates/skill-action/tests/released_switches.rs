//! The released code's choices as switches (docs/decisions.md §0.1): shapes, where gradients go,
//! dropout only in updates, and the released variant's rollout and update agreeing with each
//! other (`tests/agent.rs`).

use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use sa_core::nn::to_vec;
use sa_core::rng::seeded;
use sa_core::{BoxSpace, Space};
use sa_ppo::PpoConfig;
use skill_action::loss::{sa_loss, skill_phase_loss};
use skill_action::{
    AttentionBlock, CriticHead, EpisodeStart, SaConfig, SaNet, SaVariant, SkillQuery,
};

mod common;
use common::*;

fn box2() -> Space {
    Space::Box(BoxSpace::symmetric(2, 1.0))
}

fn net_with(sa: &SaConfig, d: &Device) -> SaNet {
    SaNet::new(S, &box2(), sa, &mut seeded(0, 0), d)
}

fn released() -> SaConfig {
    SaConfig::default().with_variant(SaVariant::Released)
}

fn max_abs_diff(a: Tensor<2>, b: Tensor<2>) -> f32 {
    to_vec(a.sub(b).abs().max())[0]
}

#[test]
fn two_token_query_concatenates_both_tokens_and_detaches_the_previous_skill() {
    let d = Device::flex().autodiff();
    for block in [AttentionBlock::Paper, AttentionBlock::Transformer] {
        let sa = SaConfig {
            query: SkillQuery::TwoTokens,
            attention_block: block,
            ..SaConfig::default()
        };
        let n = net_with(&sa, &d);
        let p = &n.skill_policy;
        assert!(p.query.is_none() && p.state_token.is_some());
        // Two tokens of width 64 (the paper's FFN) or E = 40 (the transformer block) side by side.
        let width = if block == AttentionBlock::Paper {
            64
        } else {
            40
        };
        assert_eq!(p.logits.weight.dims(), [2 * width, 4]);
        let mb = minibatch(&d, &box2());
        let ctx = p.contexts(mb.prev_skill.clone());
        let logits = p.logits_at(mb.obs.clone(), mb.prev_skill.clone(), ctx.clone(), None);
        assert_eq!(logits.dims(), [B, 4]);
        // The previous skill changes the logits (its token is a query) ...
        let other = p.contexts(mb.skill.clone());
        let moved = p.logits_at(mb.obs.clone(), mb.prev_skill.clone(), other, None);
        assert!(max_abs_diff(logits.clone(), moved) > 1e-7, "{block:?}");
        // ... but no gradient flows back through that token: the start vector (which enters
        // only as a previous skill) gets none, W_S gets its gradient through the keys and values.
        let grads = GradientsParams::from_grads(logits.sum().backward(), &n);
        assert!(grads.get::<1>(p.start.id).is_none(), "{block:?}");
        assert!(grads.get::<2>(p.w_s.id).is_some(), "{block:?}");
    }
}

#[test]
fn transformer_block_has_the_50_wide_ffn_and_dropout_only_with_a_generator() {
    let d = Device::flex().autodiff();
    let sa = SaConfig {
        attention_block: AttentionBlock::Transformer,
        ..SaConfig::default()
    };
    let n = net_with(&sa, &d);
    let p = &n.skill_policy;
    let t = p.transformer.as_ref().expect("transformer block");
    assert!(p.ffn.is_none());
    assert_eq!(t.linear1.weight.dims(), [40, 50]);
    assert_eq!(t.linear2.weight.dims(), [50, 40]);
    assert_eq!(t.dropout, 0.2);
    let mb = minibatch(&d, &box2());
    let ctx = p.contexts(mb.prev_skill.clone());
    let at = |noise: Option<&mut sa_core::rng::Rng>| {
        p.logits_at(mb.obs.clone(), mb.prev_skill.clone(), ctx.clone(), noise)
    };
    // No generator (a rollout, an evaluation): deterministic, the same as `forward`.
    let plain = at(None);
    assert_eq!(max_abs_diff(plain.clone(), at(None)), 0.0);
    let fwd = p.forward(mb.obs.clone(), ctx.clone()).logits;
    assert_eq!(max_abs_diff(plain.clone(), fwd), 0.0);
    // With a generator (an update): masked, and the same masks from the same seed.
    let a = at(Some(&mut seeded(5, 0)));
    let b = at(Some(&mut seeded(5, 0)));
    let c = at(Some(&mut seeded(6, 0)));
    assert_eq!(max_abs_diff(a.clone(), b), 0.0);
    assert!(max_abs_diff(a.clone(), plain.clone()) > 0.0);
    assert!(max_abs_diff(a, c) > 0.0);
    // Rate 0: a generator changes nothing.
    let sa0 = SaConfig { dropout: 0.0, ..sa };
    let n0 = net_with(&sa0, &d);
    let p0 = &n0.skill_policy;
    let ctx0 = p0.contexts(mb.prev_skill.clone());
    let with = p0.logits_at(
        mb.obs.clone(),
        mb.prev_skill.clone(),
        ctx0.clone(),
        Some(&mut seeded(5, 0)),
    );
    let without = p0.logits_at(mb.obs.clone(), mb.prev_skill.clone(), ctx0, None);
    assert_eq!(max_abs_diff(with, without), 0.0);
}

#[test]
fn episode_start_ffn_chooses_the_first_skill_and_learns_only_from_episode_starts() {
    let d = Device::flex().autodiff();
    let sa = SaConfig {
        episode_start: EpisodeStart::Ffn,
        ..SaConfig::default()
    };
    let n = net_with(&sa, &d);
    let p = &n.skill_policy;
    let ffn = p.start_ffn.as_ref().expect("start FFN");
    let mb = minibatch(&d, &box2()); // rows 0 and 5 start an episode (previous skill = M = 4)
    let ctx = p.contexts(mb.prev_skill.clone());
    let logits = p.logits_at(mb.obs.clone(), mb.prev_skill.clone(), ctx.clone(), None);
    let attention = p.forward(mb.obs.clone(), ctx).logits;
    let start = ffn.forward(mb.obs.clone());
    let (l, a, s) = (to_vec(logits.clone()), to_vec(attention), to_vec(start));
    for row in 0..B {
        let want = if row == 0 || row == 5 { &s } else { &a };
        for k in 0..4 {
            assert_eq!(l[row * 4 + k], want[row * 4 + k], "row {row}");
        }
    }
    // ReLU on the start logits, as in the released code.
    assert!(s.iter().all(|v| *v >= 0.0));
    // Rows that do not start an episode send no gradient into the start FFN.
    let fresh = || {
        let ctx = p.contexts(mb.prev_skill.clone());
        p.logits_at(mb.obs.clone(), mb.prev_skill.clone(), ctx, None)
    };
    let grad = |loss: Tensor<1>| {
        let grads = GradientsParams::from_grads(loss.backward(), &n);
        let g = grads.get::<2>(ffn.hidden.layers[0].weight.id);
        g.map_or(0.0, |g| to_vec(g.abs().sum())[0])
    };
    assert_eq!(grad(fresh().narrow(0, 1, 4).sum()), 0.0);
    assert!(grad(fresh().narrow(0, 0, 1).sum()) > 0.0);
}

#[test]
fn vector_critic_head_reads_m_values_from_one_pass_at_the_sampled_skill() {
    let d = Device::flex().autodiff();
    let sa = SaConfig {
        critic_head: CriticHead::Vector,
        ..SaConfig::default()
    };
    let n = net_with(&sa, &d);
    assert!(n.critic.is_vector() && n.critic.input_norm.is_some());
    assert_eq!(n.critic.head.weight.dims(), [64, 4]);
    let mb = minibatch(&d, &box2());
    let taken = n.skill_policy.contexts(mb.skill.clone());
    let q = n.critic.q_vector(mb.obs.clone(), taken.clone());
    assert_eq!(q.dims(), [B, 4]);
    // All M values come from the taken skill's pass: W_S's other rows do not matter.
    let w_s = n.skill_policy.w_s.val();
    let q_all = n.q_all(mb.obs.clone(), w_s.clone().mul_scalar(0.0), taken.clone());
    assert_eq!(max_abs_diff(q.clone(), q_all), 0.0);
    // Q_O(s_t, o_hat_t) is the vector read at o_t.
    let q_o = to_vec(n.q_taken(mb.obs.clone(), taken, mb.skill.clone()));
    let (qv, skills) = (to_vec(q), to_vec(mb.skill.clone().float()));
    for row in 0..B {
        assert_eq!(q_o[row], qv[row * 4 + skills[row] as usize]);
    }
    // With the context detached, the critic's losses (joint and the skill phase's value) do
    // not reach W_S through the critic.
    let sa = SaConfig {
        detach_context: true,
        ..sa
    };
    let ppo = PpoConfig::default();
    let n = net_with(&sa, &d);
    let l = sa_loss(&n, minibatch(&d, &box2()), &sa, &ppo, None, None);
    assert!(!reaches_w_s(&n, l.value));
}

#[test]
fn released_variant_sets_every_switch_and_paper_resets_them() {
    let r = released();
    assert!(r.detach_context && r.state_dependent_std);
    assert_eq!(r.update, skill_action::SaUpdate::TwoPhase);
    assert_eq!(r.query, SkillQuery::TwoTokens);
    assert_eq!(r.attention_block, AttentionBlock::Transformer);
    assert_eq!(r.critic_head, CriticHead::Vector);
    assert_eq!(r.episode_start, EpisodeStart::Ffn);
    let sizes = SaConfig {
        embed_dim: 20,
        ..r.clone()
    };
    let back = sizes.with_variant(SaVariant::Paper);
    assert_eq!(
        back,
        SaConfig {
            embed_dim: 20,
            ..SaConfig::default()
        }
    );
    // The whole released network trains: every one of its parameters but the start vector
    // (only ever a detached previous-skill token) gets a gradient from the two phases.
    let d = Device::flex().autodiff();
    let n = net_with(&r, &d);
    let ppo = PpoConfig::default();
    let skill = skill_phase_loss(
        &n,
        minibatch(&d, &box2()),
        &r,
        &ppo,
        Some(&mut seeded(1, 0)),
    );
    let action = skill_action::loss::action_phase_loss(&n, minibatch(&d, &box2()), &r, &ppo, None);
    let grads = GradientsParams::from_grads((skill.total + action.total).backward(), &n);
    let (missing, _) = gradients_missing(&grads, &n);
    assert_eq!(missing, vec!["skill_policy.start".to_string()]);
}
