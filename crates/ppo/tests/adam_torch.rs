//! Our Adam against PyTorch's numbers, step for step (12 steps, so bias correction and the moment
//! decay are exercised, not just step 1's `lr * sign(g)`).
//!
//! The fixture `tests/data/adam_torch.json` is written by `tests/data/adam_reference.py`
//! (`torch.optim.Adam` after `torch.nn.utils.clip_grad_norm_`, the PyTorch version recorded in the
//! file). Each scenario gives two parameters of different shapes (`w [2, 3]`, `b [4]`), their
//! initial values and the gradient of every step; the gradient is fed to our Adam through the loss
//! `sum(w * G_w) + sum(b * G_b)`, whose gradient is exactly `(G_w, G_b)`. A parameter that gets
//! no gradient in a step is simply left out of that loss (burn then has no gradient for it, which
//! our Adam treats as a zero gradient; the reference fed PyTorch a zero gradient there).
//!
//! Tolerances (f32 on both sides, the same rule in a different order of operations): a parameter
//! is stored in f32 after every step, so each step can differ by about one rounding of `|p|`
//! (2^-24 |p|) plus a few roundings of the update (|update| <= lr for Adam, up to the bias
//! correction ratio); over 12 steps that is below `12 * (6e-8 |p| + 4e-7 lr)`. We allow
//! `1e-6 * max(|p|, 1) + 1e-5 * lr`, about twice that bound. A wrong beta, eps or clip moves the
//! parameters by a sizeable fraction of `lr` (1e-2..5e-2 here) and fails it by orders of
//! magnitude. The global norm is one f32 reduction of the same numbers: relative 1e-6. The moments
//! compare relative to their own scale (1e-5 of the largest entry, plus 1e-6 relative).

use burn::module::{Module, Param};
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::nn::to_vec;
use sa_ppo::{Adam, AdamConfig};
use serde::Deserialize;
use std::collections::BTreeMap;

const FIXTURE: &str = include_str!("data/adam_torch.json");

#[derive(Deserialize)]
struct Doc {
    torch_version: String,
    scenarios: Vec<Scenario>,
}

#[derive(Deserialize)]
struct Config {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    max_grad_norm: Option<f64>,
}

#[derive(Deserialize)]
struct Scenario {
    name: String,
    config: Config,
    init: BTreeMap<String, Vec<f64>>,
    grads: Vec<BTreeMap<String, Option<Vec<f64>>>>,
    steps: Vec<Step>,
    #[serde(default)]
    params_if_none_grad: Option<Vec<BTreeMap<String, Vec<f64>>>>,
}

#[derive(Deserialize)]
struct Step {
    total_norm: f64,
    w: Vec<f64>,
    b: Vec<f64>,
    w_exp_avg: Vec<f64>,
    w_exp_avg_sq: Vec<f64>,
    b_exp_avg: Vec<f64>,
    b_exp_avg_sq: Vec<f64>,
}

#[derive(Module, Debug)]
struct Net {
    w: Param<Tensor<2>>,
    b: Param<Tensor<1>>,
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|x| *x as f32).collect()
}

fn doc() -> Doc {
    serde_json::from_str(FIXTURE).expect("adam_torch.json parses")
}

fn config(c: &Config) -> AdamConfig {
    AdamConfig {
        lr: c.lr,
        beta1: c.beta1,
        beta2: c.beta2,
        eps: c.eps,
        max_grad_norm: c.max_grad_norm,
    }
}

fn net(sc: &Scenario, d: &Device) -> Net {
    Net {
        w: Param::from_data(TensorData::new(f32s(&sc.init["w"]), [2, 3]), d),
        b: Param::from_data(TensorData::new(f32s(&sc.init["b"]), [4]), d),
    }
}

/// One step of our Adam with the scenario's gradients of step `t`.
fn step(adam: &mut Adam, n: Net, sc: &Scenario, t: usize, d: &Device) -> (Net, f64) {
    let g = &sc.grads[t];
    let gw = g["w"]
        .as_ref()
        .map(|v| Tensor::<2>::from_data(TensorData::new(f32s(v), [2, 3]), d));
    let gb = g["b"]
        .as_ref()
        .map(|v| Tensor::<1>::from_data(TensorData::new(f32s(v), [4]), d));
    let loss = match (gw, gb) {
        (Some(gw), Some(gb)) => (n.w.val() * gw).sum() + (n.b.val() * gb).sum(),
        (Some(gw), None) => (n.w.val() * gw).sum(),
        (None, Some(gb)) => (n.b.val() * gb).sum(),
        (None, None) => panic!("{}: step {t} has no gradient at all", sc.name),
    };
    adam.step(n, loss.backward())
}

fn close(what: &str, ours: &[f32], torch: &[f64], tol: impl Fn(f64) -> f64) -> f64 {
    assert_eq!(ours.len(), torch.len(), "{what}: length");
    let mut worst = 0.0f64;
    for (i, (o, t)) in ours.iter().zip(torch).enumerate() {
        let err = (*o as f64 - t).abs();
        assert!(
            err <= tol(*t),
            "{what}[{i}]: ours {o} vs torch {t} (error {err:e}, tolerance {:e})",
            tol(*t)
        );
        worst = worst.max(err / tol(*t));
    }
    worst
}

fn moment_tol(torch: &[f64]) -> impl Fn(f64) -> f64 {
    let scale = torch.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    move |t| 1e-5 * scale + 1e-6 * t.abs()
}

/// Runs a scenario through our Adam; optionally rebuilds the optimiser from its saved state after
/// `restore_after` steps (a checkpoint resume). Returns the worst error / tolerance ratio.
fn check_scenario(sc: &Scenario, restore_after: Option<usize>) -> f64 {
    let d = Device::flex().autodiff();
    let cfg = config(&sc.config);
    let mut adam = Adam::new(cfg);
    let mut n = net(sc, &d);
    let lr = sc.config.lr;
    let p_tol = move |t: f64| 1e-6 * t.abs().max(1.0) + 1e-5 * lr;
    let mut worst = 0.0f64;
    for (t, want) in sc.steps.iter().enumerate() {
        if restore_after == Some(t) {
            adam = Adam::from_state(cfg, adam.state());
        }
        let (next, norm) = step(&mut adam, n, sc, t, &d);
        n = next;
        let at = format!("{} step {}", sc.name, t + 1);
        assert_eq!(adam.steps(), t as u64 + 1, "{at}: step count");
        assert!(
            (norm - want.total_norm).abs() <= 1e-6 * want.total_norm,
            "{at}: total norm {norm} vs torch {}",
            want.total_norm
        );
        worst = worst.max(close(
            &format!("{at} w"),
            &to_vec(n.w.val()),
            &want.w,
            p_tol,
        ));
        worst = worst.max(close(
            &format!("{at} b"),
            &to_vec(n.b.val()),
            &want.b,
            p_tol,
        ));
        let state = adam.state();
        assert_eq!(
            state.moments.len(),
            2,
            "{at}: one moment pair per parameter"
        );
        let (mw, vw) = state.moments[0].as_ref().expect("moments of w");
        let (mb, vb) = state.moments[1].as_ref().expect("moments of b");
        for (what, ours, torch) in [
            ("w exp_avg", mw, &want.w_exp_avg),
            ("w exp_avg_sq", vw, &want.w_exp_avg_sq),
            ("b exp_avg", mb, &want.b_exp_avg),
            ("b exp_avg_sq", vb, &want.b_exp_avg_sq),
        ] {
            close(&format!("{at} {what}"), ours, torch, moment_tol(torch));
        }
    }
    eprintln!("{}: worst parameter error / tolerance {worst:.3}", sc.name);
    worst
}

fn scenario<'a>(doc: &'a Doc, name: &str) -> &'a Scenario {
    doc.scenarios
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("scenario {name} missing from adam_torch.json"))
}

#[test]
fn fixture_was_made_by_pytorch_and_covers_the_cases() {
    let doc = doc();
    assert!(!doc.torch_version.is_empty());
    for sc in &doc.scenarios {
        assert!(sc.steps.len() >= 10, "{}: at least 10 steps", sc.name);
        assert_eq!(sc.grads.len(), sc.steps.len());
    }
    // (a) the clip never acts.
    let a = scenario(&doc, "clip_inactive");
    let max = a.config.max_grad_norm.unwrap();
    assert!(a.steps.iter().all(|s| s.total_norm < max));
    // (b) it acts on some steps, not on others.
    let b = scenario(&doc, "clip_active_some_steps");
    let max = b.config.max_grad_norm.unwrap();
    let clipped = b.steps.iter().filter(|s| s.total_norm > max).count();
    assert!(
        clipped >= 3 && clipped <= b.steps.len() - 3,
        "{clipped} clipped steps"
    );
    // (c) some parameter misses its gradient on some steps, never on step 1 (PyTorch would not
    // have created its state yet).
    let c = scenario(&doc, "missing_gradients");
    let missing = c
        .grads
        .iter()
        .flat_map(|g| g.values())
        .filter(|g| g.is_none());
    assert!(missing.count() >= 3);
    assert!(c.grads[0].values().all(|g| g.is_some()));
}

#[test]
fn adam_matches_pytorch_over_12_steps_without_clipping() {
    let doc = doc();
    check_scenario(scenario(&doc, "clip_inactive"), None);
    check_scenario(scenario(&doc, "no_clip_other_betas"), None);
}

#[test]
fn adam_matches_pytorch_over_12_steps_with_the_global_norm_clip_acting_on_some_steps() {
    let doc = doc();
    check_scenario(scenario(&doc, "clip_active_some_steps"), None);
}

#[test]
fn adam_treats_a_missing_gradient_as_pytorchs_zero_gradient() {
    let doc = doc();
    let sc = scenario(&doc, "missing_gradients");
    check_scenario(sc, None);
    // PyTorch's other rule (grad None: the parameter is skipped, its moments and step count
    // frozen) gives different numbers on these inputs, so the check above does tell them apart.
    let d = Device::flex().autodiff();
    let mut adam = Adam::new(config(&sc.config));
    let mut n = net(sc, &d);
    let none = sc
        .params_if_none_grad
        .as_ref()
        .expect("params_if_none_grad");
    let mut differs = false;
    for (t, want) in none.iter().enumerate() {
        n = step(&mut adam, n, sc, t, &d).0;
        let b = to_vec(n.b.val());
        differs |= b
            .iter()
            .zip(&want["b"])
            .any(|(o, t)| (*o as f64 - t).abs() > 1e-4);
    }
    assert!(
        differs,
        "the zero-grad and None-grad rules agree here: the fixture proves nothing"
    );
}

#[test]
fn adam_restored_from_its_state_mid_run_continues_on_pytorchs_trajectory() {
    let doc = doc();
    for name in ["clip_active_some_steps", "missing_gradients"] {
        check_scenario(scenario(&doc, name), Some(5));
    }
}
