//! `sa.action_redraw_bug`: the action term decodes (and its critic values) a skill drawn afresh
//! from the current skill policy, as the SA authors' forward pass samples one in every minibatch;
//! the skill term is untouched, and the same generator gives the same draw.

use burn::tensor::{Device, Tensor};
use sa_core::nn::to_vec;
use sa_core::rng::seeded;
use sa_core::{BoxSpace, Space};
use sa_ppo::PpoConfig;
use skill_action::loss::{action_phase_loss, sa_loss};
use skill_action::{SaConfig, SaNet, SaVariant};

mod common;
use common::*;

fn box2() -> Space {
    Space::Box(BoxSpace::symmetric(2, 1.0))
}

fn bits(t: Tensor<1>) -> Vec<u32> {
    to_vec(t).iter().map(|v| v.to_bits()).collect()
}

#[test]
fn the_joint_loss_decodes_a_fresh_skill_and_leaves_the_skill_term_alone() {
    let d = Device::flex().autodiff();
    let sa = SaConfig::default();
    let ppo = PpoConfig::default();
    let n = SaNet::new(S, &box2(), &sa, &mut seeded(0, 0), &d);
    let stored = sa_loss(&n, minibatch(&d, &box2()), &sa, &ppo, None, None);
    let drawn = |seed| {
        sa_loss(
            &n,
            minibatch(&d, &box2()),
            &sa,
            &ppo,
            None,
            Some(&mut seeded(seed, 0)),
        )
    };
    let (a, b) = (drawn(3), drawn(3));
    // The skill term and its entropy: the stored skills, bit for bit.
    assert_eq!(bits(a.skill_policy.clone()), bits(stored.skill_policy));
    assert_eq!(bits(a.skill_entropy.clone()), bits(stored.skill_entropy));
    // The action term and the critic see other skills (8 rows, 4 skills, near-uniform policy).
    assert_ne!(
        bits(a.action_policy.clone()),
        bits(stored.action_policy.clone())
    );
    assert_ne!(bits(a.value.clone()), bits(stored.value));
    // The same generator, the same draw; another, another.
    assert_eq!(bits(a.total.clone()), bits(b.total));
    assert_ne!(bits(drawn(4).action_policy), bits(a.action_policy));
}

#[test]
fn the_action_phase_decodes_a_fresh_skill_in_the_released_form() {
    let d = Device::flex().autodiff();
    let sa = SaConfig::default().with_variant(SaVariant::Released);
    let ppo = PpoConfig::default();
    let n = SaNet::new(S, &box2(), &sa, &mut seeded(0, 0), &d);
    let stored = action_phase_loss(&n, minibatch(&d, &box2()), &sa, &ppo, None);
    let drawn = |seed| {
        action_phase_loss(
            &n,
            minibatch(&d, &box2()),
            &sa,
            &ppo,
            Some(&mut seeded(seed, 0)),
        )
    };
    let (a, b) = (drawn(3), drawn(3));
    assert_ne!(bits(a.total.clone()), bits(stored.total));
    assert_eq!(bits(a.total), bits(b.total));
}
