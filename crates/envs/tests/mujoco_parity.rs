//! Our MuJoCo envs against Gymnasium's Python envs on the same libmujoco: the same initial state,
//! the same actions (out-of-bound ones included), every observation, reward, reward term and flag
//! within 1e-9 (absolute or relative, whichever is looser). Needs `--features mujoco` and
//! `cargo xtask setup-mujoco`.
#![cfg(feature = "mujoco")]

use sa_core::Env;
use sa_core::rng::{seeded, uniform};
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

/// Our env and Gymnasium's from our reset state, `steps` random actions in 1.5x the control
/// range (so some are out of bounds), for several seeds.
fn matches_gymnasium<T: MjTask>(seeds: u64, steps: usize) {
    for seed in 0..seeds {
        let mut env = MjEnv::<T>::new().unwrap();
        env.reset(Some(seed));
        let (qpos, qvel) = (env.data().qpos().to_vec(), env.data().qvel().to_vec());
        let (lo, hi) = match env.action_space() {
            sa_core::Space::Box(b) => (b.low.clone(), b.high.clone()),
            sa_core::Space::Discrete(_) => unreachable!(),
        };
        let mut rng = seeded(seed, 3);
        let actions: Vec<Vec<f64>> = (0..steps)
            .map(|_| {
                lo.iter()
                    .zip(&hi)
                    .map(|(l, h)| uniform(&mut rng, 1.5 * l, 1.5 * h))
                    .collect()
            })
            .collect();
        let py = python_replay(&json!({
            "env": T::ID, "qpos": qpos, "qvel": qvel, "actions": actions,
        }));
        assert_eq!(py["steps"].as_array().unwrap().len(), actions.len());
        let id = T::ID;
        let obs0 = env.set_state(&qpos, &qvel);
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
