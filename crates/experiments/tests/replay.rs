//! `sa env replay` end to end: real files in, the real `sa` binary, real envs; with the
//! `mujoco` feature, against Gymnasium's own Python env.

mod common;

use common::Tmp;
use sa_core::Env;
use serde_json::{Value, json};
use std::path::Path;
use std::process::{Command, Output};

/// A directory removed when the test ends.
fn tmp(name: &str) -> Tmp {
    Tmp::new(&format!("replay-{name}"))
}

fn replay(env: &str, init: Option<&Path>, actions: &Path, out: &Path) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sa"));
    cmd.args(["env", "replay", "--env", env, "--actions"])
        .arg(actions)
        .arg("--out")
        .arg(out);
    if let Some(i) = init {
        cmd.arg("--init-state").arg(i);
    }
    // MuJoCo writes its warnings to MUJOCO_LOG.TXT in the working directory: the temp dir.
    if let Some(dir) = out.parent() {
        cmd.current_dir(dir);
    }
    cmd.output().expect("run sa")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "sa env replay failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn err(o: &Output) -> String {
    assert!(!o.status.success(), "sa env replay should have failed");
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn replay_of_pendulum_from_a_given_state_equals_stepping_the_env_directly() {
    let d = tmp("pendulum");
    write(&d.join("init.json"), r#"{"qpos": [0.5], "qvel": [-1.25]}"#);
    let actions: Vec<Vec<f64>> = (0..30)
        .map(|t| vec![(t as f64 * 0.37).sin() * 3.0])
        .collect();
    write(&d.join("a.json"), &json!(actions).to_string());
    ok(&replay(
        "Pendulum-v1",
        Some(&d.join("init.json")),
        &d.join("a.json"),
        &d.join("out.json"),
    ));
    let out = read_json(&d.join("out.json"));

    let mut env = sa_envs::make("Pendulum-v1").unwrap();
    env.reset(Some(0));
    let obs0 = env.set_physical_state(&[0.5], &[-1.25]).unwrap();
    assert_eq!(f64s(&out["obs0"]), obs0);
    assert_eq!(f64s(&out["qpos0"]), vec![0.5]);
    let steps = out["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 30);
    for (a, got) in actions.iter().zip(steps) {
        let s = env.step(a).unwrap();
        assert_eq!(f64s(&got["obs"]), s.obs);
        assert_eq!(got["reward"].as_f64().unwrap(), s.reward);
        assert_eq!(got["terminated"].as_bool().unwrap(), s.terminated);
        assert_eq!(got["truncated"].as_bool().unwrap(), s.truncated);
    }
}

/// The same replay of the rapier cheetah with CSV in and CSV out, and with JSON in and JSON
/// out: every number agrees exactly (both print f64s so that they read back bit for bit).
#[test]
fn csv_and_json_replays_agree_exactly() {
    let d = tmp("csv");
    let mut env = sa_envs::make("rapier/HalfCheetah-v0").unwrap();
    env.reset(Some(3));
    let (qpos, qvel) = env.physical_state().unwrap();
    let actions: Vec<Vec<f64>> = (0..40)
        .map(|t| {
            (0..6)
                .map(|j| ((t * 7 + j) as f64 * 0.61).sin() * 1.4)
                .collect()
        })
        .collect();
    write(
        &d.join("init.json"),
        &json!({"seed": 3, "qpos": qpos, "qvel": qvel}).to_string(),
    );
    write(
        &d.join("a.json"),
        &json!({ "actions": actions }).to_string(),
    );
    let row = |name: &str, v: &[f64]| {
        let cells: Vec<String> = v.iter().map(|x| x.to_string()).collect();
        format!("{name},{}\n", cells.join(","))
    };
    write(
        &d.join("init.csv"),
        &format!("seed,3\n{}{}", row("qpos", &qpos), row("qvel", &qvel)),
    );
    let mut csv = String::from("a0,a1,a2,a3,a4,a5\n");
    for a in &actions {
        let cells: Vec<String> = a.iter().map(|x| x.to_string()).collect();
        csv.push_str(&(cells.join(",") + "\n"));
    }
    write(&d.join("a.csv"), &csv);
    let env_id = "rapier/HalfCheetah-v0";
    ok(&replay(
        env_id,
        Some(&d.join("init.json")),
        &d.join("a.json"),
        &d.join("out.json"),
    ));
    ok(&replay(
        env_id,
        Some(&d.join("init.csv")),
        &d.join("a.csv"),
        &d.join("out.csv"),
    ));

    let json_out = read_json(&d.join("out.json"));
    let text = std::fs::read_to_string(d.join("out.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..5],
        ["step", "reward", "terminated", "truncated", "obs_0"]
    );
    assert!(header.contains(&"reward_forward"), "{header:?}");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 41);
    let obs_of =
        |r: &[&str]| -> Vec<f64> { r[4..4 + 17].iter().map(|x| x.parse().unwrap()).collect() };
    assert_eq!(obs_of(&rows[0]), f64s(&json_out["obs0"]));
    for (r, s) in rows[1..].iter().zip(json_out["steps"].as_array().unwrap()) {
        assert_eq!(obs_of(r), f64s(&s["obs"]));
        assert_eq!(r[1].parse::<f64>().unwrap(), s["reward"].as_f64().unwrap());
        assert_eq!(r[2], s["terminated"].to_string());
        let col = header.iter().position(|h| *h == "reward_forward").unwrap();
        assert_eq!(
            r[col].parse::<f64>().unwrap(),
            s["info"]["reward_forward"].as_f64().unwrap()
        );
    }
}

#[test]
fn bad_replay_inputs_are_errors_that_name_the_problem() {
    let d = tmp("bad");
    write(&d.join("a.json"), "[[0.0], [0.1, 0.2]]");
    write(
        &d.join("init.json"),
        r#"{"qpos": [0.0, 1.0], "qvel": [0.0, 0.0]}"#,
    );
    write(&d.join("half.json"), r#"{"qpos": [0.0]}"#);
    write(&d.join("typo.json"), r#"{"qpso": [0.0]}"#);
    write(&d.join("a.csv"), "a0\n0.5\nfast\n");
    let out = d.join("out.json");
    let e = err(&replay("Pendulum-v9", None, &d.join("a.json"), &out));
    assert!(
        e.contains("Pendulum-v9") && e.contains("Pendulum-v1"),
        "{e}"
    );
    let e = err(&replay("Pendulum-v1", None, &d.join("a.json"), &out));
    assert!(e.contains("action 1") && e.contains("needs 1"), "{e}");
    let e = err(&replay(
        "Pendulum-v1",
        Some(&d.join("init.json")),
        &d.join("a.json"),
        &out,
    ));
    assert!(e.contains("nq = 1"), "{e}");
    let e = err(&replay(
        "Pendulum-v1",
        Some(&d.join("half.json")),
        &d.join("a.json"),
        &out,
    ));
    assert!(e.contains("qvel"), "{e}");
    let e = err(&replay(
        "Pendulum-v1",
        Some(&d.join("typo.json")),
        &d.join("a.json"),
        &out,
    ));
    assert!(e.contains("qpso"), "{e}");
    let e = err(&replay("Pendulum-v1", None, &d.join("a.csv"), &out));
    assert!(e.contains("line 3") && e.contains("fast"), "{e}");
    let e = err(&replay("Pendulum-v1", None, &d.join("missing.json"), &out));
    assert!(e.contains("missing.json"), "{e}");
    assert!(!out.exists(), "nothing is written on error");
}

/// A temp dir removed when dropped (also when the test fails).

/// A failed replay that ended cleanly (no panic) and wrote nothing.
fn refused(o: &Output, out: &Path) -> String {
    let e = err(o);
    assert!(!e.contains("panicked"), "sa panicked: {e}");
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(!out.exists(), "nothing is written on error");
    e
}

#[test]
fn non_finite_initial_states_and_actions_are_refused_before_stepping() {
    let d = tmp("nonfinite");
    let p = |name: &str| d.0.join(name);
    write(&p("a.json"), "[[0.0], [0.5]]");
    write(&p("nan.csv"), "a0\n0.5\nNaN\n");
    write(&p("inf.csv"), "a0\n0.5\n0.1\n-inf\n");
    write(&p("init.csv"), "qpos,inf\nqvel,0\n");
    write(&p("init2.csv"), "qpos,0.5\nqvel,NaN\n");
    let out = p("out.json");
    let e = refused(
        &replay("Pendulum-v1", Some(&p("init.csv")), &p("a.json"), &out),
        &out,
    );
    assert!(e.contains("qpos[0] is not finite (inf)"), "{e}");
    let e = refused(
        &replay("Pendulum-v1", Some(&p("init2.csv")), &p("a.json"), &out),
        &out,
    );
    assert!(e.contains("qvel[0] is not finite (NaN)"), "{e}");
    let e = refused(&replay("Pendulum-v1", None, &p("nan.csv"), &out), &out);
    assert!(
        e.contains("action 1") && e.contains("index 0") && e.contains("NaN"),
        "{e}"
    );
    let e = refused(&replay("rapier/Hopper-v0", None, &p("inf.csv"), &out), &out);
    assert!(e.contains("action 2") && e.contains("-inf"), "{e}");
}

/// Finite but huge: Pendulum's observation (float32, as Gymnasium's) of a velocity of 1e308 is
/// infinite as soon as the state is set; the rapier cheetah at x = 1e308 has a NaN reward
/// (its forward velocity) at step 1.
#[test]
fn a_finite_state_that_drives_the_env_to_non_finite_numbers_is_an_error() {
    let d = tmp("overflow");
    let p = |name: &str| d.0.join(name);
    write(&p("a.json"), "[[0.0], [0.5], [1.0]]");
    write(&p("init.json"), r#"{"qpos": [0.5], "qvel": [1e308]}"#);
    let out = p("out.json");
    let e = refused(
        &replay("Pendulum-v1", Some(&p("init.json")), &p("a.json"), &out),
        &out,
    );
    assert!(
        e.contains("the initial observation[2] is not finite (inf)") && e.contains("out of range"),
        "{e}"
    );

    let id = "rapier/HalfCheetah-v0";
    let mut env = sa_envs::make(id).unwrap();
    env.reset(Some(0));
    let (mut qpos, qvel) = env.physical_state().unwrap();
    qpos[0] = 1e308;
    write(
        &p("cheetah.json"),
        &json!({"qpos": qpos, "qvel": qvel}).to_string(),
    );
    write(&p("a6.json"), &json!(vec![vec![0.1; 6]; 5]).to_string());
    let e = refused(
        &replay(id, Some(&p("cheetah.json")), &p("a6.json"), &out),
        &out,
    );
    assert!(
        e.contains("step 1: the reward is not finite") && e.contains("out of range"),
        "{e}"
    );
}

/// MuJoCo at qpos 1e308: the replay stops with an error at step 1 instead of exiting 0 with
/// infinite returns.
#[cfg(feature = "mujoco")]
#[test]
fn a_mujoco_state_of_1e308_stops_the_replay_with_an_error() {
    let d = tmp("mujoco-overflow");
    let p = |name: &str| d.0.join(name);
    let id = "HalfCheetah-v5";
    let mut env = sa_envs::make(id).unwrap();
    env.reset(Some(0));
    let (mut qpos, qvel) = env.physical_state().unwrap();
    qpos[0] = 1e308;
    write(
        &p("init.json"),
        &json!({"qpos": qpos, "qvel": qvel}).to_string(),
    );
    write(&p("a.json"), &json!(vec![vec![0.1; 6]; 5]).to_string());
    let out = p("out.json");
    let e = refused(&replay(id, Some(&p("init.json")), &p("a.json"), &out), &out);
    assert!(
        e.contains("step 1: ") && e.contains("not finite") && e.contains("out of range"),
        "{e}"
    );
}

/// The replay command against Gymnasium's Python env (the parity harness's script), with the
/// registered time limits on both sides: Reacher-v5 is truncated at step 50 by both.
/// Runs one of the parity harness's Python scripts (`crates/envs/tests/python/`) on `req`.
#[cfg(feature = "mujoco")]
fn python(script: &str, req: &Value) -> Value {
    use std::io::Write;
    let script = format!(
        "{}/../envs/tests/python/{script}",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut child = Command::new("python3")
        .arg(&script)
        .env("PYTHONPATH", sa_envs::mujoco::mujoco_dir().join("python"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3 runs (cargo xtask setup-mujoco installs its packages)");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(req.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{script} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Equal within 1e-9, absolute or relative (the parity harness's tolerance).
#[cfg(feature = "mujoco")]
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9_f64.max(1e-9 * a.abs().max(b.abs()))
}

#[cfg(feature = "mujoco")]
fn same(a: &Value, b: &Value) -> bool {
    let (a, b) = (f64s(a), f64s(b));
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| close(*x, y))
}

#[cfg(feature = "mujoco")]
#[test]
fn replay_of_mujoco_envs_matches_gymnasium() {
    use sa_core::rng::{seeded, uniform};
    for (id, steps) in [
        ("HalfCheetah-v5", 200),
        ("Reacher-v5", 60),
        ("Hopper-v5", 100),
    ] {
        let d = tmp(id);
        let mut env = sa_envs::make(id).unwrap();
        env.reset(Some(11));
        let (qpos, qvel) = env.physical_state().unwrap();
        let n = env.action_space().action_len();
        let mut rng = seeded(11, 1);
        let actions: Vec<Vec<f64>> = (0..steps)
            .map(|_| (0..n).map(|_| uniform(&mut rng, -1.5, 1.5)).collect())
            .collect();
        write(
            &d.join("init.json"),
            &json!({"qpos": qpos, "qvel": qvel}).to_string(),
        );
        write(&d.join("a.json"), &json!(actions).to_string());
        ok(&replay(
            id,
            Some(&d.join("init.json")),
            &d.join("a.json"),
            &d.join("out.json"),
        ));
        let ours = read_json(&d.join("out.json"));

        let req =
            json!({"env": id, "qpos": qpos, "qvel": qvel, "actions": actions, "wrapped": true});
        let py = python("gym_replay.py", &req);
        assert!(same(&ours["obs0"], &py["obs0"]), "{id} obs0");
        let (o, p) = (
            ours["steps"].as_array().unwrap(),
            py["steps"].as_array().unwrap(),
        );
        assert_eq!(o.len(), p.len());
        for (t, (a, b)) in o.iter().zip(p).enumerate() {
            assert!(same(&a["obs"], &b["obs"]), "{id} step {t} obs");
            assert!(
                close(a["reward"].as_f64().unwrap(), b["reward"].as_f64().unwrap()),
                "{id} step {t}"
            );
            assert_eq!(a["terminated"], b["terminated"], "{id} step {t}");
            assert_eq!(a["truncated"], b["truncated"], "{id} step {t}");
            for (k, v) in a["info"].as_object().unwrap() {
                assert!(
                    close(v.as_f64().unwrap(), b["info"][k].as_f64().unwrap()),
                    "{id} {k}"
                );
            }
        }
        if id == "Reacher-v5" {
            assert!(!o[48]["truncated"].as_bool().unwrap());
            assert!(o[49]["truncated"].as_bool().unwrap());
        }
    }
}

/// The replay command on DeepMind Control Suite ids against dm_control's own task (the parity
/// harness's script): from `{"seed": S}` alone (dm_control's reset with that seed), and from that
/// reset with a `qpos`/`qvel` set after it. One custom task of the DAC code (`cheetah-backward`),
/// and cartpole to the time limit (step 1000 is the last, truncated, in both).
#[cfg(feature = "mujoco")]
#[test]
fn replay_of_dmc_tasks_from_a_seed_and_from_a_state_matches_dm_control() {
    use sa_core::rng::{seeded, uniform};
    for (id, steps) in [
        ("dmc/cheetah-backward", 150),
        ("dmc/reacher-hard", 150),
        ("dmc/cartpole-balance_sparse", 1000),
    ] {
        let d = tmp(&id.replace('/', "-"));
        let seed = 5u64;
        let mut env = sa_envs::make(id).unwrap();
        env.reset(Some(seed));
        let (qpos, qvel) = env.physical_state().unwrap();
        // A state of our choosing: the seeded reset's, moved.
        let qpos: Vec<f64> = qpos
            .iter()
            .enumerate()
            .map(|(i, q)| q + 0.01 * i as f64)
            .collect();
        let qvel: Vec<f64> = qvel.iter().map(|v| v - 0.2).collect();
        let n = env.action_space().action_len();
        let mut rng = seeded(seed, 3);
        let actions: Vec<Vec<f64>> = (0..steps)
            .map(|_| (0..n).map(|_| uniform(&mut rng, -1.3, 1.3)).collect())
            .collect();
        write(&d.join("a.json"), &json!(actions).to_string());
        let (domain, task) = id["dmc/".len()..].split_once('-').unwrap();
        for state in [None, Some(json!({"qpos": qpos, "qvel": qvel}))] {
            let mut init = json!({"seed": seed});
            if let Some(s) = &state {
                init["qpos"] = s["qpos"].clone();
                init["qvel"] = s["qvel"].clone();
            }
            write(&d.join("init.json"), &init.to_string());
            ok(&replay(
                id,
                Some(&d.join("init.json")),
                &d.join("a.json"),
                &d.join("out.json"),
            ));
            let ours = read_json(&d.join("out.json"));
            let req = json!({"domain": domain, "task": task, "runs": [
                {"seed": seed, "episodes": [{"actions": actions, "state": state}]}
            ]});
            let theirs = &python("dmc_replay.py", &req)["runs"][0]["episodes"][0];
            let what = format!("{id} from {init}");
            assert!(same(&ours["obs0"], &theirs["obs0"]), "{what}: obs0");
            let (o, p) = (
                ours["steps"].as_array().unwrap(),
                theirs["steps"].as_array().unwrap(),
            );
            assert_eq!(o.len(), p.len(), "{what}");
            for (t, (a, b)) in o.iter().zip(p).enumerate() {
                assert!(same(&a["obs"], &b["obs"]), "{what}: step {t} obs");
                let (ra, rb) = (a["reward"].as_f64().unwrap(), b["reward"].as_f64().unwrap());
                assert!(close(ra, rb), "{what}: step {t} reward {ra} vs {rb}");
                assert_eq!(a["terminated"], false, "{what}: step {t}");
                assert_eq!(a["truncated"], b["last"], "{what}: step {t}");
            }
            if steps == 1000 {
                assert_eq!(o[999]["truncated"], true, "{what}");
            }
        }
    }
}
