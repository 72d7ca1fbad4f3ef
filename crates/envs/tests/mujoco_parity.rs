//! Our MuJoCo envs against Gymnasium's Python envs on the same libmujoco: the same initial state,
//! the same actions (out-of-bound ones included), every observation, reward, reward term and flag
//! within 1e-9 (absolute or relative, whichever is looser). Needs `--features mujoco` and
//! `cargo xtask setup-mujoco`.
#![cfg(feature = "mujoco")]

use sa_core::rng::{seeded, uniform};
use sa_core::{Env, TimeLimit};
use sa_envs::mujoco::{
    Ant, HalfCheetah, Hopper, Humanoid, HumanoidStandup, InvertedDoublePendulum, InvertedPendulum,
    MjEnv, MjTask, Reacher, Swimmer, Walker2d, mujoco_dir,
};
use serde_json::{Value, json};
use std::io::Write;
use std::process::{Command, Stdio};

fn close(a: f64, b: f64) -> bool {
    let d = (a - b).abs();
    d <= 1e-9 || d <= 1e-9 * a.abs().max(b.abs())
}

fn python_replay(req: &Value) -> Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/gym_replay.py");
    let mut child = Command::new("python3")
        .arg(script)
        .env("PYTHONPATH", mujoco_dir().join("python"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs (cargo xtask setup-mujoco installs its packages)");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(req.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "the Gymnasium replay failed");
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `steps` random actions in 1.5x the control range (so some are out of bounds).
fn random_actions(env: &impl Env, seed: u64, steps: usize) -> Vec<Vec<f64>> {
    let (lo, hi) = match env.action_space() {
        sa_core::Space::Box(b) => (b.low.clone(), b.high.clone()),
        sa_core::Space::Discrete(_) => unreachable!(),
    };
    let mut rng = seeded(seed, 3);
    (0..steps)
        .map(|_| {
            lo.iter()
                .zip(&hi)
                .map(|(l, h)| uniform(&mut rng, 1.5 * l, 1.5 * h))
                .collect()
        })
        .collect()
}

/// Our env and Gymnasium's from our reset state, `steps` random actions, for several seeds.
/// `wrapped`: both sides with their time limit (ours `TimeLimit`, Gymnasium's `gym.make`
/// stack), so that `truncated` is compared too.
fn matches_gymnasium<T: MjTask>(seeds: u64, steps: usize) {
    compare::<T>(seeds, steps, false);
}

fn compare<T: MjTask>(seeds: u64, steps: usize, wrapped: bool) {
    for seed in 0..seeds {
        let mut env = TimeLimit::new(
            MjEnv::<T>::new().unwrap(),
            if wrapped {
                T::MAX_EPISODE_STEPS
            } else {
                usize::MAX
            },
        );
        env.reset(Some(seed));
        let inner = env.inner();
        let (qpos, qvel) = (inner.data().qpos().to_vec(), inner.data().qvel().to_vec());
        let actions = random_actions(&env, seed, steps);
        let py = python_replay(&json!({
            "env": T::ID, "qpos": qpos, "qvel": qvel, "actions": actions, "wrapped": wrapped,
        }));
        assert_eq!(py["steps"].as_array().unwrap().len(), actions.len());
        let id = T::ID;
        let obs0 = env.inner_mut().set_state(&qpos, &qvel);
        assert_eq!(obs0.len(), py["obs0"].as_array().unwrap().len(), "{id}");
        for (a, b) in obs0.iter().zip(py["obs0"].as_array().unwrap()) {
            assert!(
                close(*a, b.as_f64().unwrap()),
                "{id} seed {seed}: obs0 {a} vs {b}"
            );
        }
        for (t, (a, want)) in actions
            .iter()
            .zip(py["steps"].as_array().unwrap())
            .enumerate()
        {
            let s = env.step(a).unwrap();
            let want_obs = want["obs"].as_array().unwrap();
            assert_eq!(s.obs.len(), want_obs.len(), "{id}");
            for (i, (x, y)) in s.obs.iter().zip(want_obs).enumerate() {
                let y = y.as_f64().unwrap();
                assert!(
                    close(*x, y),
                    "{id} seed {seed} step {t} obs[{i}]: {x} vs {y}"
                );
            }
            let r = want["reward"].as_f64().unwrap();
            assert!(
                close(s.reward, r),
                "{id} seed {seed} step {t}: reward {} vs {r}",
                s.reward
            );
            assert_eq!(
                s.terminated,
                want["terminated"].as_bool().unwrap(),
                "{id} step {t}"
            );
            assert_eq!(
                s.truncated,
                want["truncated"].as_bool().unwrap(),
                "{id} step {t}"
            );
            for (k, v) in &s.info {
                let y = want["info"][*k]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{id}: info {k} missing in Gymnasium's"));
                assert!(
                    close(*v, y),
                    "{id} seed {seed} step {t} info {k}: {v} vs {y}"
                );
            }
        }
    }
}

#[test]
fn half_cheetah_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<HalfCheetah>(3, 300);
}

#[test]
fn swimmer_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<Swimmer>(3, 300);
}

#[test]
fn reacher_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<Reacher>(3, 300);
}

#[test]
fn hopper_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<Hopper>(3, 300);
}

#[test]
fn walker2d_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<Walker2d>(3, 300);
}

#[test]
fn inverted_pendulum_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<InvertedPendulum>(3, 300);
}

#[test]
fn inverted_double_pendulum_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<InvertedDoublePendulum>(3, 300);
}

#[test]
fn ant_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<Ant>(3, 300);
}

#[test]
fn humanoid_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<Humanoid>(3, 300);
}

#[test]
fn humanoid_standup_v5_matches_gymnasium_step_for_step() {
    matches_gymnasium::<HumanoidStandup>(3, 300);
}

#[test]
fn reacher_v5_truncates_at_50_steps_like_gymnasium() {
    compare::<Reacher>(2, 50, true);
}

#[test]
fn half_cheetah_v5_truncates_at_1000_steps_like_gymnasium() {
    compare::<HalfCheetah>(1, 1000, true);
}

/// Save mid-episode, keep stepping; load the state into a fresh env and step the same actions:
/// the two trajectories agree bit for bit (after a JSON text round trip of the state).
fn resumes_bit_for_bit<T: MjTask>() {
    let mut env = MjEnv::<T>::new().unwrap();
    env.reset(Some(7));
    let actions = random_actions(&env, 7, 60);
    for a in &actions[..30] {
        env.step(a).unwrap();
    }
    let text = env.save_state().unwrap().to_string();
    let tail: Vec<_> = actions[30..].iter().map(|a| env.step(a).unwrap()).collect();
    let mut fresh = MjEnv::<T>::new().unwrap();
    fresh
        .load_state(&serde_json::from_str(&text).unwrap())
        .unwrap();
    for (t, (a, want)) in actions[30..].iter().zip(&tail).enumerate() {
        let s = fresh.step(a).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&s.obs), bits(&want.obs), "{} step {t}", T::ID);
        assert_eq!(
            s.reward.to_bits(),
            want.reward.to_bits(),
            "{} step {t}",
            T::ID
        );
        assert_eq!(s.info, want.info, "{} step {t}", T::ID);
    }
}

#[test]
fn every_mujoco_env_resumes_from_a_saved_state_bit_for_bit() {
    resumes_bit_for_bit::<HalfCheetah>();
    resumes_bit_for_bit::<Swimmer>();
    resumes_bit_for_bit::<Reacher>();
    resumes_bit_for_bit::<Hopper>();
    resumes_bit_for_bit::<Walker2d>();
    resumes_bit_for_bit::<InvertedPendulum>();
    resumes_bit_for_bit::<InvertedDoublePendulum>();
    resumes_bit_for_bit::<Ant>();
    resumes_bit_for_bit::<Humanoid>();
    resumes_bit_for_bit::<HumanoidStandup>();
}

#[test]
fn a_state_of_another_env_or_a_corrupt_state_is_a_bad_state_error() {
    let mut cheetah = MjEnv::<HalfCheetah>::new().unwrap();
    cheetah.reset(Some(0));
    let state = cheetah.save_state().unwrap();
    let mut ant = MjEnv::<Ant>::new().unwrap();
    let err = ant.load_state(&state).unwrap_err().to_string();
    assert!(err.contains("Ant-v5"), "{err}");
    let mut bad = state.clone();
    bad["mj_state_hex"] = json!("zz");
    let err = cheetah.load_state(&bad).unwrap_err().to_string();
    assert!(err.contains("hex"), "{err}");
    let err = cheetah
        .load_state(&json!({"x": 1}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("HalfCheetah-v5"), "{err}");
}
