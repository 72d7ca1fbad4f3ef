use burn::tensor::Device;
use sa_core::rng::seeded;
use sa_core::{Env, VecEnv, VecNormalize};
use sa_ppo::{Agent, Metrics, PpoConfig, Trainer};
use skill_action::{SaAgent, SaConfig, SaUpdate, SaVariant, TransferFreeze};

fn get(m: &Metrics, k: &str) -> f64 {
    m.iter()
        .find(|(n, _)| n == k)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

/// One rollout on Pendulum (episodes of 200 steps, so one ends inside it), then the update,
/// by the library's training loop.
fn rollout_and_update(agent: &mut SaAgent, seed: u64) -> Metrics {
    let envs = VecNormalize::new(VecEnv::new(vec![sa_envs::make("Pendulum-v1").unwrap()]));
    let mut t = Trainer::new(agent, envs, seed);
    t.rollout(|_, _| {}).unwrap();
    assert!(t.agent.rollout_full());
    t.update().unwrap()
}

/// One rollout of 256 steps and the update with lr ~ 0.
fn first_update(sa: SaConfig, seed: u64) -> Metrics {
    let ppo = PpoConfig {
        rollout_length: 256,
        epochs: 1,
        lr: 1e-12,
        ..PpoConfig::default()
    };
    let space = sa_envs::make("Pendulum-v1").unwrap().action_space().clone();
    let mut agent = SaAgent::new(3, space, sa, ppo, &mut seeded(0, 0), &Device::flex());
    rollout_and_update(&mut agent, seed)
}

#[test]
fn ratios_are_one_in_the_first_update_step() {
    // lr ~ 0: every minibatch sees the rollout's own parameters, so both ratios must be 1
    // (the batched old log-probs on `valid()` equal the minibatch log-probs on autodiff).
    let m = first_update(SaConfig::default(), 1);
    for k in ["losses/approx_kl", "losses/skill_approx_kl"] {
        assert!(get(&m, k).abs() < 1e-5, "{k} = {}", get(&m, k));
    }
    for k in ["losses/clipfrac", "losses/skill_clipfrac"] {
        assert_eq!(get(&m, k), 0.0, "{k}");
    }
    let usage: f64 = (0..4).map(|k| get(&m, &format!("skill/usage_{k}"))).sum();
    assert!((usage - 1.0).abs() < 1e-9);
    assert!(get(&m, "skill/mean_duration") >= 1.0);
    assert!(
        get(&m, "policy/skill_entropy") > 0.0
            && get(&m, "policy/skill_entropy") <= 4f64.ln() + 1e-6
    );
}

#[test]
fn an_update_changes_the_policy_and_its_state_round_trips() {
    let ppo = PpoConfig {
        rollout_length: 256,
        epochs: 2,
        ..PpoConfig::default()
    };
    let space = sa_envs::make("Pendulum-v1").unwrap().action_space().clone();
    let mk = || {
        SaAgent::new(
            3,
            space.clone(),
            SaConfig::default(),
            ppo.clone(),
            &mut seeded(0, 0),
            &Device::flex(),
        )
    };
    let mut a = mk();
    let before = a.state();
    let m = rollout_and_update(&mut a, 2);
    assert!(get(&m, "losses/approx_kl") > 0.0);
    let after = a.state();
    assert_ne!(before.params, after.params);
    assert_eq!(after.adam.step, 8);
    let mut b = mk();
    b.load_state(&after).unwrap();
    assert_eq!(b.state(), after);
    // Both continue identically.
    let (ma, mb) = (rollout_and_update(&mut a, 3), rollout_and_update(&mut b, 3));
    assert_eq!(ma, mb);
}

#[test]
fn two_phase_update_steps_both_phases_and_reports_both_value_losses() {
    let ppo = PpoConfig {
        rollout_length: 256,
        epochs: 2,
        ..PpoConfig::default()
    };
    let sa = SaConfig {
        update: SaUpdate::TwoPhase,
        ..SaConfig::default()
    };
    let space = sa_envs::make("Pendulum-v1").unwrap().action_space().clone();
    let mut a = SaAgent::new(3, space, sa, ppo, &mut seeded(0, 0), &Device::flex());
    let m = rollout_and_update(&mut a, 1);
    // Each phase: 2 epochs x 256 / 64 minibatches (the joint update takes half as many steps).
    assert_eq!(a.state().adam.step, 2 * 2 * 4);
    for k in [
        "losses/loss",
        "losses/skill_value_loss",
        "losses/value_loss",
        "losses/skill_approx_kl",
        "losses/approx_kl",
        "losses/policy_loss",
        "losses/grad_norm",
    ] {
        assert!(get(&m, k).is_finite(), "{k} missing from {m:?}");
    }
}

#[test]
fn released_variant_rollout_and_update_agree_on_every_log_probability() {
    // Without dropout, the update must see exactly the probabilities the rollout acted with:
    // the stored skill (not a fresh one) in the action term, the start FFN at the right steps
    // (not the released code's shifted start flag). Both approximate KLs are then ~0.
    let sa = SaConfig {
        dropout: 0.0,
        ..SaConfig::default().with_variant(SaVariant::Released)
    };
    let m = first_update(sa, 1);
    for k in ["losses/approx_kl", "losses/skill_approx_kl"] {
        assert!(get(&m, k).abs() < 1e-5, "{k} = {}", get(&m, k));
    }
    let without = m;
    // With dropout (0.2) the update's skill probabilities carry its masks (at this
    // initialisation the logits are near zero, so the masks move them only slightly); the
    // rollout, and so the action term, is untouched.
    let m = first_update(SaConfig::default().with_variant(SaVariant::Released), 1);
    assert_ne!(m, without);
    assert!(get(&m, "losses/approx_kl").abs() < 1e-5);
    // Same seed, same update, dropout masks included.
    assert_eq!(
        m,
        first_update(SaConfig::default().with_variant(SaVariant::Released), 1)
    );
}

#[test]
fn a_task_switch_freezes_w_s_bit_for_bit_or_the_skill_policy_or_nothing() {
    let ppo = PpoConfig {
        rollout_length: 256,
        epochs: 2,
        lr: 1e-3,
        ..PpoConfig::default()
    };
    let space = sa_envs::make("Pendulum-v1").unwrap().action_space().clone();
    // Parameter values by name, after one update, then after a switch and two more.
    let run = |freeze: TransferFreeze| {
        let sa = SaConfig {
            transfer_freeze: freeze,
            ..SaConfig::default()
        };
        let mut a = SaAgent::new(
            3,
            space.clone(),
            sa,
            ppo.clone(),
            &mut seeded(0, 0),
            &Device::flex(),
        );
        rollout_and_update(&mut a, 1);
        let at_switch = a.state();
        a.switch_task();
        rollout_and_update(&mut a, 2);
        // The freeze survives a checkpoint round trip (load_state keeps it).
        let mut b = SaAgent::new(
            3,
            space.clone(),
            SaConfig {
                transfer_freeze: freeze,
                ..SaConfig::default()
            },
            ppo.clone(),
            &mut seeded(9, 0),
            &Device::flex(),
        );
        b.switch_task();
        b.load_state(&a.state()).unwrap();
        rollout_and_update(&mut b, 3);
        (at_switch, b.state())
    };
    let moved = |before: &sa_ppo::AgentState, after: &sa_ppo::AgentState, prefix: &str| {
        before
            .params
            .iter()
            .zip(&after.params)
            .filter(|(p, _)| p.name.starts_with(prefix))
            .any(|(p, q)| p.values != q.values)
    };
    let (s, e) = run(TransferFreeze::Context);
    assert!(!moved(&s, &e, "skill_policy.w_s"), "W_S moved");
    assert!(moved(&s, &e, "skill_policy.attn_q"));
    assert!(moved(&s, &e, "decoder") && moved(&s, &e, "critic"));
    let (s, e) = run(TransferFreeze::SkillPolicy);
    assert!(!moved(&s, &e, "skill_policy"), "the skill policy moved");
    assert!(moved(&s, &e, "decoder") && moved(&s, &e, "critic"));
    let (s, e) = run(TransferFreeze::None);
    assert!(moved(&s, &e, "skill_policy.w_s"));
}
