//! Our DeepMind Control Suite tasks against dm_control 1.0.50's own Python tasks on the same
//! libmujoco (`tests/python/dmc_replay.py`; the DAC code base's four custom tasks are subclassed
//! there as docs/dmc-spec.md §8 says). For every task, one Python process replays:
//! - three seeds (one of them `2^32 - 1`, numpy's largest) x 300 actions drawn uniformly from
//!   `[-1.3, 1.3]` (so some are out of bounds, which MuJoCo clamps and cartpole's reward sees raw);
//! - seed 0 for a whole 1000-step episode and 50 steps into a second one (`reset()` again, the
//!   task's generator carrying on): the episode ends exactly where dm_control's `LAST` step is;
//! - an explicit `(qpos, qvel)` set after a reset (dm_control: inside `physics.reset_context()`).
//!
//! Every initial observation, observation and reward must agree within 1e-9 (absolute, or
//! relative for large values). Needs `--features mujoco` and `cargo xtask setup-mujoco`.
#![cfg(feature = "mujoco")]

use sa_core::rng::{seeded, uniform};
use sa_core::{Env, EnvError, Space};
use sa_envs::mujoco::mujoco_dir;
use sa_envs::{DMC_IDS, make};
use serde_json::{Value, json};
use std::io::Write;
use std::process::{Command, Stdio};

fn close(a: f64, b: f64) -> bool {
    let d = (a - b).abs();
    d <= 1e-9 || d <= 1e-9 * a.abs().max(b.abs())
}

/// dm_control's domain and task of our id `dmc/<domain>-<task>`.
fn domain_task(id: &str) -> (&str, &str) {
    id.strip_prefix("dmc/")
        .and_then(|s| s.split_once('-'))
        .unwrap_or_else(|| panic!("{id} is not dmc/<domain>-<task>"))
}

fn dm_control(id: &str, runs: &Value) -> Value {
    let (domain, task) = domain_task(id);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/dmc_replay.py");
    let mut child = Command::new("python3")
        .arg(script)
        .env("PYTHONPATH", mujoco_dir().join("python"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs (cargo xtask setup-mujoco installs dm_control)");
    let req = json!({"domain": domain, "task": task, "runs": runs});
    child
        .stdin
        .take()
        .expect("piped stdin")
        .write_all(req.to_string().as_bytes())
        .expect("the request is written");
    let out = child.wait_with_output().expect("python3 finishes");
    assert!(
        out.status.success(),
        "dm_control's replay of {id} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the replay prints JSON")
}

fn action_len(env: &dyn Env) -> usize {
    match env.action_space() {
        Space::Box(b) => b.dim(),
        Space::Discrete(_) => unreachable!("suite tasks have box actions"),
    }
}

/// `steps` actions drawn uniformly from [-1.3, 1.3] in every dimension.
fn random_actions(nu: usize, seed: u64, steps: usize) -> Vec<Vec<f64>> {
    let mut rng = seeded(seed, 14);
    (0..steps)
        .map(|_| (0..nu).map(|_| uniform(&mut rng, -1.3, 1.3)).collect())
        .collect()
}

/// How many values were compared, how many of them differ in any bit, and the largest absolute
/// difference.
#[derive(Default)]
struct Tally {
    values: usize,
    not_bitwise: usize,
    max_diff: f64,
}

impl Tally {
    fn check(&mut self, what: &str, ours: &[f64], theirs: &Value) {
        let theirs: Vec<f64> = theirs
            .as_array()
            .unwrap_or_else(|| panic!("{what}: not an array"))
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect();
        assert_eq!(ours.len(), theirs.len(), "{what}: length");
        for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
            assert!(close(*a, *b), "{what}[{i}]: ours {a} vs dm_control {b}");
            self.values += 1;
            self.not_bitwise += usize::from(a.to_bits() != b.to_bits());
            self.max_diff = self.max_diff.max((a - b).abs());
        }
    }
}

/// One episode on our side: `obs0` (after the reset and, with a state, `set_physical_state`)
/// and every step against dm_control's.
fn compare_episode(
    env: &mut dyn Env,
    what: &str,
    obs0: Vec<f64>,
    actions: &[Vec<f64>],
    theirs: &Value,
    tally: &mut Tally,
) {
    tally.check(&format!("{what} obs0"), &obs0, &theirs["obs0"]);
    let steps = theirs["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), actions.len(), "{what}");
    for (t, (a, want)) in actions.iter().zip(steps).enumerate() {
        let s = env
            .step(a)
            .unwrap_or_else(|e| panic!("{what} step {t}: {e}"));
        tally.check(&format!("{what} step {t} obs"), &s.obs, &want["obs"]);
        tally.check(
            &format!("{what} step {t} reward"),
            &[s.reward],
            &json!([want["reward"]]),
        );
        assert!(!s.terminated, "{what} step {t}: no suite task terminates");
        assert_eq!(
            s.truncated,
            want["last"].as_bool().expect("last"),
            "{what} step {t}: our truncation vs dm_control's LAST"
        );
    }
}

fn matches_dm_control(id: &str) {
    let start = std::time::Instant::now();
    let nu = action_len(&*make(id).expect("the task builds"));
    // Seeds x 300 steps; then seed 0 over a whole episode and into the next.
    let short: Vec<(u64, Vec<Vec<f64>>)> = [1u64, 2, u64::from(u32::MAX)]
        .iter()
        .map(|&s| (s, random_actions(nu, s, 300)))
        .collect();
    let long = [random_actions(nu, 100, 1000), random_actions(nu, 101, 50)];
    // An explicit state: the reset state of seed 4, moved a little, with made-up velocities.
    let mut probe = make(id).expect("the task builds");
    probe.reset(Some(4));
    let (mut qpos, qvel0) = probe.physical_state().expect("reset");
    for (i, q) in qpos.iter_mut().enumerate() {
        *q += 0.01 * (i as f64 + 1.0).sin();
    }
    let qvel: Vec<f64> = (0..qvel0.len())
        .map(|i| 0.2 * (i as f64 + 0.5).cos())
        .collect();
    let explicit = random_actions(nu, 4, 100);
    let mut runs: Vec<Value> = short
        .iter()
        .map(|(s, a)| json!({"seed": s, "episodes": [{"actions": a}]}))
        .collect();
    runs.push(json!({"seed": 0, "episodes": [{"actions": long[0]}, {"actions": long[1]}]}));
    runs.push(json!({"seed": 4, "episodes": [
        {"actions": explicit, "state": {"qpos": qpos, "qvel": qvel}}
    ]}));
    let py = dm_control(id, &Value::Array(runs));
    let python_s = start.elapsed().as_secs_f64();
    let theirs = |run: usize, ep: usize| &py["runs"][run]["episodes"][ep];
    let mut tally = Tally::default();
    for (k, (seed, actions)) in short.iter().enumerate() {
        let mut env = make(id).expect("the task builds");
        let obs0 = env.reset(Some(*seed));
        let what = format!("{id} seed {seed}");
        compare_episode(&mut *env, &what, obs0, actions, theirs(k, 0), &mut tally);
    }
    let mut env = make(id).expect("the task builds");
    for (ep, actions) in long.iter().enumerate() {
        let obs0 = env.reset(if ep == 0 { Some(0) } else { None });
        let what = format!("{id} seed 0 episode {ep}");
        compare_episode(&mut *env, &what, obs0, actions, theirs(3, ep), &mut tally);
    }
    let mut env = make(id).expect("the task builds");
    env.reset(Some(4));
    let obs0 = env.set_physical_state(&qpos, &qvel).expect("a valid state");
    let what = format!("{id} from an explicit state");
    compare_episode(&mut *env, &what, obs0, &explicit, theirs(4, 0), &mut tally);
    eprintln!(
        "{id}: {} values equal to dm_control's ({} not bit for bit), largest difference {:e} \
         ({:.1} s, of it python {python_s:.1} s)",
        tally.values,
        tally.not_bitwise,
        tally.max_diff,
        start.elapsed().as_secs_f64()
    );
}

#[test]
fn cartpole_balance_matches_dm_control() {
    matches_dm_control("dmc/cartpole-balance");
}

#[test]
fn cartpole_balance_sparse_matches_dm_control() {
    matches_dm_control("dmc/cartpole-balance_sparse");
}

#[test]
fn reacher_easy_matches_dm_control() {
    matches_dm_control("dmc/reacher-easy");
}

#[test]
fn reacher_hard_matches_dm_control() {
    matches_dm_control("dmc/reacher-hard");
}

#[test]
fn cheetah_run_matches_dm_control() {
    matches_dm_control("dmc/cheetah-run");
}

#[test]
fn cheetah_backward_matches_dm_control() {
    matches_dm_control("dmc/cheetah-backward");
}

#[test]
fn walker_stand_matches_dm_control() {
    matches_dm_control("dmc/walker-stand");
}

#[test]
fn walker_walk_matches_dm_control() {
    matches_dm_control("dmc/walker-walk");
}

#[test]
fn walker_squat_matches_dm_control() {
    matches_dm_control("dmc/walker-squat");
}

#[test]
fn walker_backward_matches_dm_control() {
    matches_dm_control("dmc/walker-backward");
}

#[test]
fn fish_upright_matches_dm_control() {
    matches_dm_control("dmc/fish-upright");
}

#[test]
fn fish_downleft_matches_dm_control() {
    matches_dm_control("dmc/fish-downleft");
}

/// Save mid-episode, keep stepping (into the next episode's reset); load the state into a fresh
/// env and do the same: bit for bit equal, after a JSON text round trip of the state.
#[test]
fn every_task_resumes_from_a_saved_state_bit_for_bit() {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for id in DMC_IDS {
        let mut env = make(id).expect("the task builds");
        env.reset(Some(9));
        let actions = random_actions(action_len(&*env), 9, 60);
        for a in &actions[..30] {
            env.step(a).expect("steps");
        }
        let text = env.save_state().expect("saves").to_string();
        let run = |env: &mut dyn Env| {
            let mut out: Vec<Vec<u64>> = Vec::new();
            for a in &actions[30..] {
                let s = env.step(a).expect("steps");
                out.push(bits(&s.obs));
                out.push(vec![s.reward.to_bits(), u64::from(s.truncated)]);
            }
            // The generator's state was saved too: the next reset draws the same.
            out.push(bits(&env.reset(None)));
            out
        };
        let want = run(&mut *env);
        let mut fresh = make(id).expect("the task builds");
        let state: Value = serde_json::from_str(&text).expect("JSON");
        fresh.load_state(&state).expect("loads");
        assert_eq!(run(&mut *fresh), want, "{id}");
    }
}

#[test]
fn bad_actions_states_and_seeds() {
    let mut env = make("dmc/reacher-easy").expect("builds");
    assert!(matches!(env.step(&[0.0, 0.0]), Err(EnvError::NotReset(_))));
    env.reset(Some(3));
    assert!(matches!(
        env.step(&[0.0]),
        Err(EnvError::ActionLength { .. })
    ));
    assert!(matches!(
        env.step(&[f64::NAN, 0.0]),
        Err(EnvError::NonFiniteAction { .. })
    ));
    assert!(env.set_physical_state(&[0.0], &[0.0, 0.0]).is_err());
    // A state of another task (or a corrupt one) is refused and names the env.
    let mut cheetah = make("dmc/cheetah-run").expect("builds");
    cheetah.reset(Some(0));
    let err = env
        .load_state(&cheetah.save_state().expect("saves"))
        .expect_err("another task's state");
    assert!(err.to_string().contains("dmc/reacher-easy"), "{err}");
    let mut bad = env.save_state().expect("saves");
    bad["inner"]["mj_state_hex"] = json!("zz");
    assert!(env.load_state(&bad).is_err());
    // A huge velocity makes MuJoCo warn (and reset its data) during the step: dm_control raises
    // `PhysicsError: Physics state is invalid. Warning(s) raised: mjWARN_BADQACC` there.
    env.reset(Some(3));
    env.set_physical_state(&[0.0, 0.0], &[1e11, 0.0])
        .expect("a finite state");
    let err = env.step(&[0.0, 0.0]).expect_err("an invalid physics state");
    assert!(
        err.to_string()
            .contains("Physics state is invalid. Warning(s) raised: mjWARN_BADQACC"),
        "{err}"
    );
    // Seeds are numpy's 32-bit ones: 2^32 + s starts as s does.
    let a = env.reset(Some((1u64 << 32) + 5));
    let b = env.reset(Some(5));
    assert_eq!(a, b);
}
