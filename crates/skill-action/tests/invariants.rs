use burn::optim::GradientsParams;
use burn::tensor::Device;
use sa_core::nn::to_vec;
use sa_core::rng::seeded;
use sa_core::{BoxSpace, Space};
use sa_critic::v_arrival;
use sa_ppo::PpoConfig;
use skill_action::loss::{action_phase_loss, sa_loss, skill_phase_loss};
use skill_action::{SaConfig, SaNet, SaUpdate};

mod common;
use common::*;

#[test]
fn skill_probabilities_sum_to_one_and_v_is_the_expectation_of_q() {
    let d = Device::flex();
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    let n = net(&d, &space);
    let obs = randn(B, S, 1, &d);
    let prev = ints(vec![4, 0, 1, 2, 3, 4, 0, 1], &d); // index 4 = the start vector
    let ctx = n.skill_policy.contexts(prev);
    assert_eq!(ctx.dims(), [B, 40]);
    let probs = n.skill_policy.probs(obs.clone(), ctx);
    assert_eq!(probs.dims(), [B, 4]);
    for s in to_vec(probs.clone().sum_dim(1)) {
        assert!((s - 1.0).abs() < 1e-5);
    }
    let q = n.critic.q_all(obs.clone(), n.skill_policy.w_s.val());
    assert_eq!(q.dims(), [B, 4]);
    // q_all's column k equals Q_O(s, W_S[k]) evaluated one skill at a time.
    for k in 0..4 {
        let ctx_k = n.skill_policy.contexts(ints(vec![k; B], &d));
        let qk = to_vec(n.critic.forward(obs.clone(), ctx_k));
        let col = to_vec(q.clone().slice([0..B, k as usize..k as usize + 1]));
        for (a, b) in qk.iter().zip(&col) {
            assert!((a - b).abs() < 1e-5);
        }
    }
    let v = to_vec(v_arrival(probs.clone(), q.clone()));
    let (p, q) = (to_vec(probs), to_vec(q));
    for b in 0..B {
        let manual: f32 = (0..4).map(|k| p[b * 4 + k] * q[b * 4 + k]).sum();
        assert!((v[b] - manual).abs() < 1e-5);
    }
}

#[test]
fn gradients_reach_every_parameter_w_s_included() {
    for space in [Space::Box(BoxSpace::symmetric(2, 1.0)), Space::Discrete(3)] {
        let d = Device::flex().autodiff();
        let n = net(&d, &space);
        let loss = sa_loss(
            &n,
            minibatch(&d, &space),
            &SaConfig::default(),
            &PpoConfig::default(),
            None,
            None,
        );
        let grads = GradientsParams::from_grads(loss.total.backward(), &n);
        let (missing, count) = gradients_missing(&grads, &n);
        assert!(count >= 20, "{} parameter tensors", count);
        assert!(
            missing.is_empty(),
            "no gradient for {:?} ({space:?})",
            missing
        );
    }
}

#[test]
fn same_seed_same_network_and_loss() {
    let d = Device::flex();
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    let a = sa_ppo::snapshot(&net(&d, &space));
    let b = sa_ppo::snapshot(&net(&d, &space));
    assert_eq!(a, b);
    let other = sa_ppo::snapshot(&SaNet::new(
        S,
        &space,
        &SaConfig::default(),
        &mut seeded(1, 0),
        &d,
    ));
    assert_ne!(a, other);
}

#[test]
fn detach_context_stops_the_decoder_and_critic_gradients_into_w_s() {
    let d = Device::flex().autodiff();
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    let ppo = PpoConfig::default();
    for detach in [false, true] {
        let sa = SaConfig {
            detach_context: detach,
            ..SaConfig::default()
        };
        let n = net(&d, &space);
        // The action policy's and the critic's terms alone: W_S learns from them only when the
        // context is not detached (the paper).
        let l = sa_loss(&n, minibatch(&d, &space), &sa, &ppo, None, None);
        assert_eq!(
            reaches_w_s(&n, l.action_policy + l.value),
            !detach,
            "detach {detach}"
        );
        // The skill policy's term reaches W_S either way (its keys and values are W_S).
        let l = sa_loss(&n, minibatch(&d, &space), &sa, &ppo, None, None);
        assert!(reaches_w_s(&n, l.skill_policy), "detach {detach}");
        // The action phase of the two-phase update (decoder and critic only) likewise.
        let l = action_phase_loss(&n, minibatch(&d, &space), &sa, &ppo, None);
        assert_eq!(
            reaches_w_s(&n, l.total),
            !detach,
            "action phase, detach {detach}"
        );
    }
}

#[test]
fn state_dependent_std_is_a_function_of_the_state_and_starts_at_softplus_std_init() {
    let d = Device::flex().autodiff();
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    let sa = SaConfig {
        state_dependent_std: true,
        ..SaConfig::default()
    };
    let n = SaNet::new(S, &space, &sa, &mut seeded(0, 0), &d);
    assert!(n.decoder.std_param.is_none() && n.decoder.std_out.is_some());
    let obs = randn(B, S, 3, &d).mul_scalar(3.0);
    let ctx = n
        .skill_policy
        .contexts(ints(vec![0, 1, 2, 3, 0, 1, 2, 3], &d));
    let skill_action::action_decoder::ActionDist::Gaussian(g) = n.decoder.forward(obs, ctx) else {
        panic!("a Box action space gives a Gaussian");
    };
    assert_eq!(g.std.dims(), [B, 2]);
    let std = to_vec(g.std);
    let softplus0 = 2f32.ln();
    assert!(std.iter().all(|v| (v - softplus0).abs() < 0.05), "{std:?}");
    assert!(
        std.windows(2).any(|w| w[0] != w[1]),
        "std does not vary: {std:?}"
    );
    // The paper's form: one std per action dimension, shared by every state.
    let paper = net(&d, &space);
    assert!(paper.decoder.std_param.is_some() && paper.decoder.std_out.is_none());
    // The std layer learns: the action loss reaches it.
    let l = sa_loss(
        &n,
        minibatch(&d, &space),
        &sa,
        &PpoConfig::default(),
        None,
        None,
    );
    let grads = GradientsParams::from_grads(l.action_policy.backward(), &n);
    let std_out = n.decoder.std_out.as_ref().unwrap();
    assert!(grads.get::<2>(std_out.weight.id).is_some());
}

#[test]
fn the_skill_phase_value_is_eq_5_and_moves_the_skill_policy() {
    let d = Device::flex().autodiff();
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    let sa = SaConfig {
        update: SaUpdate::TwoPhase,
        skill_entropy_coef: 0.0,
        ..SaConfig::default()
    };
    let ppo = PpoConfig::default();
    let n = net(&d, &space);
    let l = skill_phase_loss(&n, minibatch(&d, &space), &sa, &ppo, None);
    let value = l
        .parts
        .iter()
        .find(|(k, _)| *k == "losses/skill_value_loss")
        .unwrap();
    // 1/2 mean (V - R^O)^2 with V = sum_o P(o | s, o_hat_prev) Q_O(s, W_S[o]).
    let mb = minibatch(&d, &space);
    let probs = n
        .skill_policy
        .probs(mb.obs.clone(), n.skill_policy.contexts(mb.prev_skill));
    let v = to_vec(v_arrival(
        probs,
        n.critic.q_all(mb.obs, n.skill_policy.w_s.val()),
    ));
    let r = to_vec(mb.returns_skill.unwrap());
    let manual = v.iter().zip(&r).map(|(v, r)| (v - r).powi(2)).sum::<f32>() / (2.0 * B as f32);
    let got = to_vec(value.1.clone())[0];
    assert!(
        (got - manual).abs() < 1e-5 * manual.abs().max(1.0),
        "{got} vs {manual}"
    );
    // The value term alone reaches the skill policy (P is not detached) and the critic.
    let grads = GradientsParams::from_grads(value.1.clone().backward(), &n);
    let (missing, count) = gradients_missing(&grads, &n.skill_policy);
    assert!(missing.len() < count, "no gradient into the skill policy");
    assert!(grads.get::<2>(n.critic.head.weight.id).is_some());
}
