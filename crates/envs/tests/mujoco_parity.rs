//! Our MuJoCo envs against Gymnasium's Python envs on the same libmujoco: the same initial state,
//! the same actions (out-of-bound ones included), every observation, reward, reward term and flag
//! within 1e-9 (absolute or relative, whichever is looser). Needs `--features mujoco` and
//! `cargo xtask setup-mujoco`.
#![cfg(feature = "mujoco")]

use sa_core::Env;
use sa_core::rng::{seeded, uniform};
use sa_envs::mujoco::{HalfCheetahV5, mujoco_dir};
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

#[test]
fn half_cheetah_v5_matches_gymnasium_step_for_step() {
    for seed in 0..3u64 {
        let mut env = HalfCheetahV5::new().unwrap();
        env.reset(Some(seed));
        let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
        let mut rng = seeded(seed, 3);
        let actions: Vec<Vec<f64>> = (0..300)
            .map(|_| (0..6).map(|_| uniform(&mut rng, -1.5, 1.5)).collect())
            .collect();
        let py = python_replay(&json!({
            "env": "HalfCheetah-v5", "qpos": qpos, "qvel": qvel, "actions": actions,
        }));
        assert_eq!(py["steps"].as_array().unwrap().len(), actions.len());
        let obs0 = env.set_state(&qpos, &qvel);
        for (a, b) in obs0.iter().zip(py["obs0"].as_array().unwrap()) {
            assert!(close(*a, b.as_f64().unwrap()), "seed {seed}: obs0 {a} vs {b}");
        }
        for (t, (a, want)) in actions.iter().zip(py["steps"].as_array().unwrap()).enumerate() {
            let s = env.step(a).unwrap();
            for (i, (x, y)) in s.obs.iter().zip(want["obs"].as_array().unwrap()).enumerate() {
                let y = y.as_f64().unwrap();
                assert!(close(*x, y), "seed {seed} step {t} obs[{i}]: {x} vs {y}");
            }
            let r = want["reward"].as_f64().unwrap();
            assert!(close(s.reward, r), "seed {seed} step {t}: reward {} vs {r}", s.reward);
            assert_eq!(s.terminated, want["terminated"].as_bool().unwrap());
            assert_eq!(s.truncated, want["truncated"].as_bool().unwrap());
            for (k, v) in &s.info {
                let y = want["info"][*k].as_f64().unwrap_or_else(|| panic!("info {k} missing"));
                assert!(close(*v, y), "seed {seed} step {t} info {k}: {v} vs {y}");
            }
        }
    }
}
