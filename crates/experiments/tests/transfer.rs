//! Two tasks in one run (`sa train --then-env B --switch-at N`, paper §4.4): the switch, what
//! each episode's task was, resuming before, at and after it, and the refusals.

mod common;
use common::{Tmp, deterministic_metrics, sa, stderr};

/// SA on Pendulum, then Pendulum again from fresh episodes (a pair with equal sizes that needs
/// no MuJoCo; what changes at the switch is the machinery under test, not the task).
fn args<'a>(out: &'a str, steps: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--env",
        "Pendulum-v1",
        "--then-env",
        "Pendulum-v1",
        "--switch-at",
        "512",
        "--steps",
        steps,
        "--set",
        "ppo.rollout_length=256",
        "--set",
        "checkpoint_every=1",
        "--no-tensorboard",
        "--out",
        out,
    ]
}

fn tasks(dir: &std::path::Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| l.contains(",charts/episodic_task,"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect()
}

#[test]
fn the_switch_records_each_episodes_task_and_resumes_identically_across_it() {
    let tmp = Tmp::new("transfer");
    let whole = tmp.join("whole");
    let o = sa(&args(whole.to_str().unwrap(), "1280"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("switched from Pendulum-v1 to Pendulum-v1"));
    // Pendulum episodes are 200 steps: before the switch (at 512) they are task 0, after it 1;
    // the episode running at the switch is abandoned (none ends between 400 and 712).
    let t = tasks(&whole);
    assert!(t.iter().all(|&(s, k)| (s <= 512) == (k == 0.0)), "{t:?}");
    assert_eq!(t.iter().filter(|(_, k)| *k == 0.0).count(), 2);
    assert!(!t.iter().any(|&(s, _)| s > 400 && s < 712), "{t:?}");
    // Stopped before, exactly at, and after the switch, then resumed: the same run.
    for stop in ["256", "512", "768"] {
        let dir = tmp.join(&format!("stop-{stop}"));
        let d = dir.to_str().unwrap();
        let o = sa(&args(d, stop));
        assert!(o.status.success(), "{}", stderr(&o));
        let mut resume = args(d, "1280");
        resume.push("--resume");
        let o = sa(&resume);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(
            deterministic_metrics(&dir),
            deterministic_metrics(&whole),
            "stopped at {stop}"
        );
    }
}

#[test]
fn a_second_task_of_other_sizes_or_a_switch_outside_the_run_is_refused() {
    let tmp = Tmp::new("transfer-bad");
    let out = tmp.join("run");
    let out = out.to_str().unwrap();
    let cases: [(&[&str], &[&str]); 3] = [
        (
            &["--then-env", "rapier/Reacher-v0", "--switch-at", "512"],
            &["then_env", "rapier/Reacher-v0", "sizes of Pendulum-v1"],
        ),
        (
            &["--then-env", "Pendulum-v1", "--switch-at", "0"],
            &["--switch-at 0", "whole number from 1"],
        ),
        (&["--switch-at", "512"], &["switch_at", "--then-env"]),
    ];
    for (extra, needles) in cases {
        let mut a = vec![
            "train",
            "--env",
            "Pendulum-v1",
            "--steps",
            "1024",
            "--out",
            out,
        ];
        a.extend_from_slice(extra);
        let o = sa(&a);
        assert!(!o.status.success(), "{extra:?} was accepted");
        let e = stderr(&o);
        for n in needles {
            assert!(e.contains(n), "{extra:?}: {n:?} not in {e}");
        }
        assert!(!std::path::Path::new(out).join("metrics.csv").exists());
    }
}

fn w_s(ckpt: &std::path::Path) -> Vec<f32> {
    let ck = sa_experiments::checkpoint::Checkpoint::load(ckpt).unwrap();
    let p = ck
        .agent
        .params
        .iter()
        .find(|p| p.name == "skill_policy.w_s");
    p.expect("SA's checkpoint holds W_S").values.clone()
}

#[test]
fn init_from_starts_from_another_runs_networks_with_w_s_frozen() {
    let tmp = Tmp::new("init-from");
    let train = |out: &std::path::Path, extra: &[&str]| {
        let mut a = vec![
            "train",
            "--env",
            "Pendulum-v1",
            "--steps",
            "512",
            "--no-tensorboard",
        ];
        a.extend_from_slice(&["--set", "ppo.rollout_length=256", "--out"]);
        a.push(out.to_str().unwrap());
        a.extend_from_slice(extra);
        sa(&a)
    };
    let first = tmp.join("first");
    assert!(train(&first, &[]).status.success());
    let ckpt = first.join("checkpoints/latest.ckpt");
    let ck = ckpt.to_str().unwrap();
    let second = tmp.join("second");
    let o = train(&second, &["--init-from", ck, "--seed", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // W_S is the first run's, bit for bit, after two more updates; the run learned otherwise.
    let end = second.join("checkpoints/latest.ckpt");
    assert_eq!(w_s(&end), w_s(&ckpt));
    let all = |p: &std::path::Path| {
        let c = sa_experiments::checkpoint::Checkpoint::load(p).unwrap();
        c.agent
            .params
            .into_iter()
            .flat_map(|p| p.values)
            .collect::<Vec<f32>>()
    };
    assert_ne!(all(&end), all(&ckpt));
    // Without the freeze W_S moves on.
    let loose = tmp.join("loose");
    let o = train(
        &loose,
        &["--init-from", ck, "--set", "sa.transfer_freeze=none"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_ne!(w_s(&loose.join("checkpoints/latest.ckpt")), w_s(&ckpt));
    // Another algorithm's checkpoint, or none, is refused before training.
    let ppo = tmp.join("ppo");
    let o = train(&ppo, &["--algo", "ppo", "--init-from", ck]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("a sa checkpoint cannot start a ppo run"),
        "{}",
        stderr(&o)
    );
    assert!(!ppo.join("metrics.csv").exists());
    let o = train(&tmp.join("none"), &["--init-from", "/nonexistent.ckpt"]);
    assert!(stderr(&o).contains("init_from") && stderr(&o).contains("no such checkpoint"));
    // Networks of other sizes are refused before the run directory exists.
    let small = tmp.join("small");
    let o = train(&small, &["--init-from", ck, "--set", "sa.hidden=[32]"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("parameter tensors"), "{}", stderr(&o));
    assert!(!small.exists(), "{small:?} was created");
}

/// A checkpoint taken after the switch is one of the second task: `sa eval` and `sa analyze`
/// run it there (the rapier cheetah, forward then backward: same sizes, different ids).
#[test]
fn eval_and_analyze_of_a_checkpoint_after_the_switch_run_on_the_second_task() {
    let tmp = Tmp::new("transfer-eval");
    let run = tmp.join("run");
    let o = sa(&[
        "train",
        "--env",
        "rapier/HalfCheetah-v0",
        "--then-env",
        "rapier/HalfCheetahBackward-v0",
        "--switch-at",
        "256",
        "--steps",
        "512",
        "--set",
        "ppo.rollout_length=256",
        "--no-tensorboard",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ckpt = run.join("checkpoints/latest.ckpt");
    let o = sa(&[
        "eval",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("1 episodes on rapier/HalfCheetahBackward-v0 "),
        "{out}"
    );
    let dir = tmp.join("analysis");
    let o = sa(&[
        "analyze",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let skills: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("skills.json")).unwrap()).unwrap();
    assert_eq!(skills["env"], "rapier/HalfCheetahBackward-v0");
}

/// The released form with its whole skill policy frozen (what the SA authors' transfer code
/// froze) trains after the switch at the speed of any run (its frozen policy computes on
/// values), so the first SIGTERM stops it cleanly with a checkpoint, as it stops every run.
#[test]
fn the_released_form_with_its_skill_policy_frozen_stops_at_the_first_sigterm() {
    use std::time::{Duration, Instant};
    let tmp = Tmp::new("transfer-sigterm");
    let out = tmp.join("run");
    let mut a = args(out.to_str().unwrap(), "1000000");
    a.extend([
        "--set",
        "sa.variant=\"released\"",
        "--set",
        "sa.transfer_freeze=\"skill_policy\"",
    ]);
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_sa"))
        .args(&a)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for two iterations after the switch (at 512; 256 steps each).
    let t = Instant::now();
    while std::fs::read_to_string(out.join("metrics.csv"))
        .map_or(0, |t| t.matches("charts/iteration").count())
        < 4
    {
        assert!(t.elapsed() < Duration::from_secs(300), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    let ok = std::process::Command::new("kill")
        .args(["-s", "TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(143), "{}", stderr(&o));
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("status.json")).unwrap()).unwrap();
    assert_eq!(status["state"], "interrupted", "{status}");
    assert!(status["global_step"].as_u64().unwrap() > 512, "{status}");
}
