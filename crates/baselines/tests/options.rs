//! The option baselines: probability identities, DAC's value targets, OC's target schedule,
//! gradients into every option, determinism. Real burn modules, real Pendulum rollouts.

use burn::tensor::{Device, Tensor, TensorData};
use sa_baselines::options::{continuation, continuation_dac_code_update};
use sa_baselines::{
    AhpAgent, DacAgent, OcAgent, OptionsConfig, PpocAgent, ahp_log_joint, copies_target,
    dac_targets, epsilon_greedy,
};
use sa_core::nn::to_vec;
use sa_core::rng::{seeded, uniform};
use sa_core::{Env, VecEnv, VecNormalize};
use sa_ppo::{Agent, NamedTensor, PpoConfig, Trainer, snapshot};

fn dev() -> Device {
    Device::flex()
}

fn t2(v: Vec<f32>, rows: usize, cols: usize) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [rows, cols]), &dev())
}

fn t1(v: Vec<f32>) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), &dev())
}

/// Random master-policy rows (softmax) and terminations in (0, 1).
fn random_rows(b: usize, m: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut rng = seeded(seed, 0);
    let mut master = Vec::new();
    for _ in 0..b {
        let logits: Vec<f64> = (0..m).map(|_| uniform(&mut rng, -2.0, 2.0)).collect();
        let z: f64 = logits.iter().map(|l| l.exp()).sum();
        master.extend(logits.iter().map(|l| (l.exp() / z) as f32));
    }
    let beta = (0..b * m)
        .map(|_| uniform(&mut rng, 0.05, 0.95) as f32)
        .collect();
    (master, beta)
}

#[test]
fn continuation_sums_to_one_is_the_master_at_beta_one_and_keeps_the_option_at_beta_zero() {
    let (b, m) = (6, 4);
    let (master, beta) = random_rows(b, m, 1);
    let prev = [0, 1, 2, 3, 4, 2]; // 4 = M: an episode start
    let p = to_vec(continuation(
        t2(master.clone(), b, m),
        t2(beta.clone(), b, m),
        &prev,
        false,
        &dev(),
    ));
    for r in 0..b {
        let row = &p[r * m..(r + 1) * m];
        assert!(
            (row.iter().sum::<f32>() - 1.0).abs() < 1e-5,
            "row {r}: {row:?}"
        );
        if prev[r] == 4 {
            assert_eq!(
                row,
                &master[r * m..(r + 1) * m],
                "a start uses the master policy"
            );
        } else {
            let bp = beta[r * m + prev[r] as usize];
            for o in 0..m {
                let keep = if o == prev[r] as usize { 1.0 - bp } else { 0.0 };
                let want = keep + bp * master[r * m + o];
                assert!((row[o] - want).abs() < 1e-6, "row {r} option {o}");
            }
        }
    }
    let ones = to_vec(continuation(
        t2(master.clone(), b, m),
        t2(vec![1.0; b * m], b, m),
        &prev,
        false,
        &dev(),
    ));
    assert!(
        ones.iter().zip(&master).all(|(a, b)| (a - b).abs() < 1e-6),
        "beta = 1: the master policy"
    );
    let zeros = to_vec(continuation(
        t2(master.clone(), b, m),
        t2(vec![0.0; b * m], b, m),
        &prev,
        false,
        &dev(),
    ));
    for r in 0..b {
        for o in 0..m {
            let want = if prev[r] == 4 {
                master[r * m + o]
            } else if o == prev[r] as usize {
                1.0
            } else {
                0.0
            };
            assert!(
                (zeros[r * m + o] - want).abs() < 1e-6,
                "beta = 0 keeps the previous option"
            );
        }
    }
    // The DAC code's element-wise form does not sum to one in general.
    let compat = to_vec(continuation(
        t2(master, b, m),
        t2(beta, b, m),
        &prev,
        true,
        &dev(),
    ));
    assert!((0..b).any(|r| (compat[r * m..(r + 1) * m].iter().sum::<f32>() - 1.0).abs() > 1e-3));
}

#[test]
fn dac_code_update_bug_puts_every_previous_option_into_row_zero_and_none_elsewhere() {
    // `mask[worker_index, prev_option] = 1` with worker_index = [0] and a minibatch of o_prev:
    // row 0 gets a one at each o_prev of the minibatch, the other rows none; starts use master.
    let (b, m) = (5, 4);
    let (master, beta) = random_rows(b, m, 2);
    let prev = [1, 2, 4, 2, 0]; // 4 = M: an episode start
    let p = to_vec(continuation_dac_code_update(
        t2(master.clone(), b, m),
        t2(beta.clone(), b, m),
        &prev,
        &dev(),
    ));
    for r in 0..b {
        for o in 0..m {
            let (bo, mo) = (beta[r * m + o], master[r * m + o]);
            let want = if prev[r] == 4 {
                mo
            } else if r == 0 && [1, 2, 0].contains(&o) {
                (1.0 - bo) + bo * mo
            } else {
                bo * mo
            };
            assert!((p[r * m + o] - want).abs() < 1e-6, "row {r} option {o}");
        }
    }
    // With one row it is the DAC code's element-wise form, as in the rollout.
    let one = |f: &dyn Fn(Tensor<2>, Tensor<2>) -> Tensor<2>| {
        to_vec(f(
            t2(master[..m].to_vec(), 1, m),
            t2(beta[..m].to_vec(), 1, m),
        ))
    };
    assert_eq!(
        one(&|a, b| continuation_dac_code_update(a, b, &[3], &dev())),
        one(&|a, b| continuation(a, b, &[3], true, &dev()))
    );
}

#[test]
fn dac_pi_hat_row0_bug_needs_dac_compat_and_changes_dac_updates() {
    let bug_alone = OptionsConfig {
        dac_pi_hat_row0_bug: true,
        ..OptionsConfig::default()
    };
    let err = bug_alone.validate("options.").unwrap_err();
    assert!(
        err.contains("options.dac_pi_hat_row0_bug") && err.contains("dac_compat = true"),
        "{err}"
    );
    let compat = OptionsConfig {
        dac_compat: true,
        ..OptionsConfig::default()
    };
    let bug = OptionsConfig {
        dac_pi_hat_row0_bug: true,
        ..compat.clone()
    };
    assert_eq!(bug.validate("options."), Ok(()));
    assert!(
        !OptionsConfig::default().dac_pi_hat_row0_bug,
        "off by default"
    );
    let ppo = small_ppo(256, 1);
    let mut a = make("dac", compat, ppo.clone(), 3);
    let mut b = make("dac", bug, ppo, 3);
    let (ma, mb) = (one_update(&mut *a, 1, 1), one_update(&mut *b, 1, 1));
    assert_ne!(
        params(&a.state().params),
        params(&b.state().params),
        "the bug changed nothing"
    );
    assert_ne!(ma, mb);
}

#[test]
fn ahp_joint_probability_factorises_into_stop_option_and_action() {
    let (beta, log_master, log_pi) = (0.3f32, (0.2f32).ln(), -1.7f32);
    // rows: continue, stop, forced start
    let stop = t1(vec![0.0, 1.0, 1.0]);
    let start = t1(vec![0.0, 0.0, 1.0]);
    let lp = to_vec(ahp_log_joint(
        stop.clone(),
        start.clone(),
        t1(vec![beta; 3]),
        t1(vec![log_master; 3]),
        t1(vec![log_pi; 3]),
        false,
    ));
    let want = [
        (1.0 - beta).ln() + log_pi,      // (1 - beta) * 1[o = o_prev] * pi_o(a)
        beta.ln() + log_master + log_pi, // beta * pi_Omega(o) * pi_o(a)
        log_master + log_pi,             // forced start: pi_Omega(o) * pi_o(a)
    ];
    for (a, b) in lp.iter().zip(want) {
        assert!((a - b).abs() < 1e-5, "{lp:?} vs {want:?}");
    }
    let compat = to_vec(ahp_log_joint(
        stop,
        start,
        t1(vec![beta; 3]),
        t1(vec![log_master; 3]),
        t1(vec![log_pi; 3]),
        true,
    ));
    let p_start = beta * 0.2 * log_pi.exp(); // the quirk: beta multiplied in at a forced start
    assert!((compat[2] - (p_start + 1e-5).ln()).abs() < 1e-5);
}

/// The regression the reference once had (fixed in `a32cecf`): the high MDP's targets must
/// bootstrap from `v_hat` and the low MDP's from `v_bar`, not the other way round.
#[test]
fn dac_high_mdp_targets_use_v_hat_and_low_mdp_targets_use_v_bar() {
    let ppo = PpoConfig::default();
    let rewards = [1.0f32, 1.0];
    let (v_hat, next_hat) = ([10.0f32, 10.0], [10.0f32, 10.0]);
    let (v_bar, next_bar) = ([-5.0f32, -5.0], [-5.0f32, -5.0]);
    let t = dac_targets(
        1,
        &rewards,
        (&v_hat, &next_hat),
        (&v_bar, &next_bar),
        &[false; 2],
        &[false; 2],
        &ppo,
    );
    let g = ppo.gamma as f32;
    // Discounted returns bootstrapped from the last next value.
    assert!((t.ret_hat[1] - (1.0 + g * 10.0)).abs() < 1e-4, "{t:?}");
    assert!((t.ret_bar[1] - (1.0 + g * -5.0)).abs() < 1e-4, "{t:?}");
    assert!((t.adv_hat[1] - (1.0 + g * 10.0 - 10.0)).abs() < 1e-4);
    assert!((t.adv_bar[1] - (1.0 + g * -5.0 + 5.0)).abs() < 1e-4);
}

#[test]
fn epsilon_greedy_puts_one_minus_epsilon_on_the_best_option() {
    let p = epsilon_greedy(&[0.1, 0.5, -1.0, 0.2], 4, 0.1);
    assert!((p[1] - (0.9 + 0.025)).abs() < 1e-6 && (p[0] - 0.025).abs() < 1e-6);
    assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6);
}

fn small_ppo(rollout: usize, envs: usize) -> PpoConfig {
    PpoConfig {
        num_envs: envs,
        rollout_length: rollout,
        epochs: 2,
        ..PpoConfig::default()
    }
}

fn make(algo: &str, opt: OptionsConfig, ppo: PpoConfig, seed: u64) -> Box<dyn Agent> {
    let env = sa_envs::make("Pendulum-v1").unwrap();
    let (d, space) = (env.observation_space().dim(), env.action_space().clone());
    let mut rng = seeded(seed, 0);
    let device = dev();
    match algo {
        "dac" => Box::new(DacAgent::new(d, space, opt, ppo, &mut rng, &device)),
        "ahp" => Box::new(AhpAgent::new(d, space, opt, ppo, &mut rng, &device)),
        "ppoc" => Box::new(PpocAgent::new(d, space, opt, ppo, &mut rng, &device)),
        _ => Box::new(OcAgent::new(d, space, opt, ppo, &mut rng, &device)),
    }
}

/// Fill one rollout on Pendulum envs (one per worker), then update, by the library's training
/// loop; returns the metrics.
fn one_update(agent: &mut dyn Agent, envs: usize, seed: u64) -> sa_ppo::Metrics {
    let envs = (0..envs)
        .map(|_| sa_envs::make("Pendulum-v1").unwrap())
        .collect();
    let mut t = Trainer::new(agent, VecNormalize::new(VecEnv::new(envs)), seed);
    t.rollout(|_, _| {}).unwrap();
    t.update().unwrap()
}

/// `name` -> values, for comparing parameters per option.
fn params(s: &[NamedTensor]) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    s.iter()
        .map(|t| (t.name.clone(), t.shape.clone(), t.values.clone()))
        .collect()
}

/// Whether the slice of option `o` of a stacked `[M, ...]` parameter changed.
fn option_changed(before: &[f32], after: &[f32], m: usize, o: usize) -> bool {
    let k = before.len() / m;
    before[o * k..(o + 1) * k] != after[o * k..(o + 1) * k]
}

#[test]
fn gradients_reach_every_options_policy_and_termination_parameters() {
    for algo in ["dac", "ahp", "ppoc", "oc"] {
        let (envs, rollout) = if algo == "oc" { (4, 5) } else { (1, 512) };
        let mut agent = make(algo, OptionsConfig::default(), small_ppo(rollout, envs), 0);
        let before = params(&agent.state().params);
        let updates = if algo == "oc" { 40 } else { 1 };
        for u in 0..updates {
            one_update(agent.as_mut(), envs, u);
        }
        let after = params(&agent.state().params);
        for ((name, shape, b), (_, _, a)) in before.iter().zip(&after) {
            let per_option =
                name.starts_with("pi.") || name.starts_with("beta.") || name == "std_param";
            if per_option {
                for o in 0..shape[0] {
                    assert!(
                        option_changed(b, a, shape[0], o),
                        "{algo}: option {o} of `{name}` got no gradient"
                    );
                }
            }
        }
        assert!(
            before.iter().any(|(n, ..)| n.starts_with("beta.")),
            "{algo}: {:?}",
            before.iter().map(|p| &p.0).collect::<Vec<_>>()
        );
    }
}

#[test]
fn option_agents_are_deterministic_given_the_seed() {
    for algo in ["dac", "ahp", "ppoc", "oc"] {
        let (envs, rollout) = if algo == "oc" { (4, 5) } else { (1, 256) };
        let run = || {
            let mut agent = make(algo, OptionsConfig::default(), small_ppo(rollout, envs), 3);
            let m = one_update(agent.as_mut(), envs, 5);
            (params(&agent.state().params), format!("{m:?}"))
        };
        let (a, b) = (run(), run());
        assert_eq!(a, b, "{algo}: same seed, different result");
        let mut other = make(algo, OptionsConfig::default(), small_ppo(rollout, envs), 4);
        one_update(other.as_mut(), envs, 5);
        assert_ne!(
            params(&other.state().params),
            a.0,
            "{algo}: another seed, same network"
        );
    }
}

#[test]
fn oc_target_network_is_copied_on_schedule_and_not_between() {
    assert!(copies_target(1000, 1000) && !copies_target(999, 1000) && copies_target(2000, 1000));
    let opt = OptionsConfig {
        oc_target_every: 10,
        ..OptionsConfig::default()
    };
    let env = sa_envs::make("Pendulum-v1").unwrap();
    let mut agent = OcAgent::new(
        3,
        env.action_space().clone(),
        opt,
        small_ppo(5, 4),
        &mut seeded(0, 0),
        &dev(),
    );
    let same = |a: &OcAgent| {
        snapshot(a.net())
            .iter()
            .zip(snapshot(a.target()))
            .all(|(x, y)| x.values == y.values)
    };
    assert!(same(&agent), "the target starts as a copy");
    one_update(&mut agent, 4, 0); // iterations 1..=5: no copy; then one gradient step
    assert_eq!(agent.target_copies(), 0);
    assert!(
        !same(&agent),
        "the update changed the network, not the target"
    );
    one_update(&mut agent, 4, 1); // iterations 6..=10: the copy at iteration 10
    assert_eq!(agent.target_copies(), 1);
    // The copy happened at iteration 10, before this rollout's update changed the network.
    assert!(!same(&agent));
    for u in 2..4 {
        one_update(&mut agent, 4, u); // iterations 11..=20
    }
    assert_eq!(agent.target_copies(), 2);
}

#[test]
fn option_agent_state_round_trips_exactly() {
    for algo in ["dac", "ahp", "ppoc", "oc"] {
        let (envs, rollout) = if algo == "oc" { (4, 5) } else { (1, 128) };
        let mut a = make(algo, OptionsConfig::default(), small_ppo(rollout, envs), 1);
        one_update(a.as_mut(), envs, 2);
        let state = a.state();
        let text = serde_json::to_string(&state).unwrap();
        let mut b = make(algo, OptionsConfig::default(), small_ppo(rollout, envs), 9);
        b.load_state(&serde_json::from_str(&text).unwrap()).unwrap();
        let (ma, mb) = (
            one_update(a.as_mut(), envs, 3),
            one_update(b.as_mut(), envs, 3),
        );
        assert_eq!(format!("{ma:?}"), format!("{mb:?}"), "{algo}");
        assert_eq!(
            params(&a.state().params),
            params(&b.state().params),
            "{algo}"
        );
    }
}

#[test]
fn the_relu_gate_changes_every_option_agents_updates_and_tanh_stays_the_default() {
    // Same seed, same weights (the gate draws nothing): only the nonlinearity differs, so the
    // first update's losses differ; the default is DAC's MuJoCo gate, tanh.
    assert_eq!(
        OptionsConfig::default().activation,
        sa_core::nn::Activation::Tanh
    );
    for algo in ["dac", "ahp", "ppoc", "oc"] {
        let (ppo, envs) = if algo == "oc" {
            (small_ppo(5, 4), 4)
        } else {
            (small_ppo(256, 1), 1)
        };
        let relu = OptionsConfig {
            activation: sa_core::nn::Activation::Relu,
            ..OptionsConfig::default()
        };
        let mut a = make(algo, OptionsConfig::default(), ppo.clone(), 3);
        let mut b = make(algo, relu, ppo, 3);
        assert_eq!(
            params(&a.state().params),
            params(&b.state().params),
            "{algo}"
        );
        let (ma, mb) = (one_update(&mut *a, envs, 1), one_update(&mut *b, envs, 1));
        assert_ne!(ma, mb, "{algo}: the gate made no difference");
    }
}
