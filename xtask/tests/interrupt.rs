//! A `cargo xtask reproduce-paper` grid stopped from outside, by real signals to real
//! processes, and resumed: nothing is lost and the results are the uninterrupted grid's.
//!
//! The training binary is the `sa` that `cargo test --workspace` builds next to this test.

mod common;

use common::{deterministic_metrics, json, pendulum_grid, read, text, tmp};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn status(run_dir: &Path) -> Option<(String, u64)> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("status.json")).ok()?).ok()?;
    Some((v["state"].as_str()?.to_owned(), v["global_step"].as_u64()?))
}

/// Both runs of the resume grid in `out` finished at `steps`.
fn assert_both_finished(out: &Path, steps: u64) {
    for run in ["sa__Pendulum-v1__s1", "ppo__Pendulum-v1__s1"] {
        assert_eq!(
            status(&out.join("runs").join(run)),
            Some(("finished".into(), steps))
        );
    }
}

/// Wait until `run_dir`'s run is running past its first checkpoint, while `grid` still runs.
fn wait_for_first_checkpoint(grid: &mut std::process::Child, run_dir: &Path) {
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        assert!(
            Instant::now() < deadline,
            "{run_dir:?} never reached its first checkpoint"
        );
        assert!(
            grid.try_wait().unwrap().is_none(),
            "the grid finished before it could be stopped"
        );
        if let Some((state, step)) = status(run_dir)
            && state == "running"
            && step > 0
        {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(unix)]
#[test]
fn killed_grid_resumes_to_identical_results() {
    use std::os::unix::process::CommandExt;

    let full = tmp("resume-full");
    let o = pendulum_grid(&full, "30720").output().unwrap();
    assert!(o.status.success(), "{}", text(&o));

    // Same grid, killed (the whole process group, as Ctrl-C does) while the second run is
    // between checkpoints; the first run is finished by then.
    let part = tmp("resume-part");
    let mut child = pendulum_grid(&part, "30720")
        .process_group(0)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_first_checkpoint(&mut child, &part.join("runs/ppo__Pendulum-v1__s1"));
    let pgid = child.id().to_string();
    let killed = Command::new("kill")
        .args(["-KILL", "--", &format!("-{pgid}")])
        .status()
        .unwrap();
    assert!(killed.success());
    let _ = child.wait();
    let manifest = json(&part.join("manifest.json"));
    assert_eq!(manifest["runs"][0]["state"], "finished");
    assert_ne!(manifest["runs"][1]["state"], "finished");

    // Re-running the same command skips the finished run and resumes the other.
    let o = pendulum_grid(&part, "30720").output().unwrap();
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("1 of 2 runs already finished"), "{out}");
    let log = read(&part.join("runs/ppo__Pendulum-v1__s1.log"));
    assert_eq!(log.matches("=== xtask: starting").count(), 2, "{log}");
    assert!(log.contains("--resume"), "{log}");

    for run in ["sa__Pendulum-v1__s1", "ppo__Pendulum-v1__s1"] {
        assert_eq!(
            deterministic_metrics(&full.join("runs").join(run)),
            deterministic_metrics(&part.join("runs").join(run)),
            "{run}: the resumed grid's metrics differ from the uninterrupted grid's"
        );
    }
    let (a, b) = (
        json(&full.join("summary.json")),
        json(&part.join("summary.json")),
    );
    assert_eq!(a["envs"], b["envs"], "the reports' results differ");
    // Each run's steps count once, whichever invocation trained them.
    assert_eq!(a["env_steps"], 2 * 30720, "{a}");
    assert_eq!(b["env_steps"], a["env_steps"], "{b}");
    // The wall time adds up both invocations.
    let timing = json(&part.join("timing.json"));
    assert_eq!(timing["invocations"], 2, "{timing}");
    assert!(read(&part.join("report.md")).contains("summed over the 2 invocations"));

    // A smaller budget than the runs already have is refused; a larger one continues them.
    let o = pendulum_grid(&part, "10240").output().unwrap();
    assert!(!o.status.success());
    assert!(
        text(&o).contains("was trained for 30720 steps"),
        "{}",
        text(&o)
    );
    let o = pendulum_grid(&part, "40960").output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_both_finished(&part, 40960);
    let _ = std::fs::remove_dir_all(&full);
    let _ = std::fs::remove_dir_all(&part);
}

/// Guards the local grid's clean stop: SIGTERM to the grid process alone reaches its running
/// `sa train` (which checkpoints and exits `interrupted` instead of training on, orphaned), no
/// new run starts, the grid says how to resume, and the same command then finishes every run.
#[cfg(unix)]
#[test]
fn sigterm_to_the_grid_alone_stops_its_run_at_a_checkpoint_and_the_grid_resumes() {
    for sig in ["TERM", "HUP"] {
        stopped_by(sig);
    }
}

/// The grid stopped by `sig` (SIGHUP: its terminal or ssh connection closed) as by SIGTERM.
fn stopped_by(sig: &str) {
    let out = tmp(&format!("sig{sig}-grid"));
    let mut grid = pendulum_grid(&out, "20480")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let first = out.join("runs/sa__Pendulum-v1__s1");
    wait_for_first_checkpoint(&mut grid, &first);
    // The grid's own pid, not its process group.
    let term = Command::new("kill")
        .args([&format!("-{sig}"), &grid.id().to_string()])
        .status()
        .unwrap();
    assert!(term.success());
    let o = grid.wait_with_output().unwrap();
    let err = text(&o);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("stopped by a signal"), "{err}");
    assert!(
        err.contains("run the same command again to resume"),
        "{err}"
    );
    let (state, step) = status(&first).expect("status.json");
    assert_eq!(state, "interrupted", "{err}");
    assert!(step > 0 && step < 20480, "{step}");
    // No process holds the run directory any more, and the second run never started.
    let lock = std::fs::File::open(first.join(".lock")).unwrap();
    assert!(
        lock.try_lock().is_ok(),
        "an `sa train` still holds {first:?}"
    );
    drop(lock); // (the grid below would wait for it)
    assert!(!out.join("runs/ppo__Pendulum-v1__s1.log").exists());
    assert_eq!(
        json(&out.join("manifest.json"))["runs"][0]["state"],
        "pending"
    );

    let o = pendulum_grid(&out, "20480").output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_both_finished(&out, 20480);
    // The stopped invocation counts what its run's checkpoint holds, the second the rest: the
    // two trained both runs' steps once, and the report says so.
    let timing = json(&out.join("timing.json"));
    assert_eq!(timing["invocations"], 2, "{timing}");
    assert_eq!(timing["env_steps"], 2 * 20480, "{timing}");
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["env_steps"], 2 * 20480, "{summary}");
    assert_eq!(summary["env_steps_trained"], 2 * 20480, "{summary}");
    let md = read(&out.join("report.md"));
    assert!(
        md.contains("- env steps: 40960 in the reported runs"),
        "{md}"
    );
}
