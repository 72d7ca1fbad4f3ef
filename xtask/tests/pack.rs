//! `cargo xtask pack-runs` on a real grid's runs: the archive holds the finished runs only,
//! is the same bytes when packed twice, and unpacks with the system's `tar` into run
//! directories that a re-run of the grid counts finished and the report reads.

mod common;

use common::{pendulum_grid, read, sa_bin, text, tmp, xtask};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The grid of this test: SA and PPO on Pendulum, 2,048 steps each.
fn grid(out: &Path, dry_run: bool) -> Command {
    let mut cmd = pendulum_grid(out, "2048");
    if dry_run {
        cmd.arg("--dry-run");
    }
    cmd
}

fn pack(runs: &Path, out: &Path) -> String {
    let o = xtask()
        .arg("pack-runs")
        .arg("--runs")
        .arg(runs)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    text(&o)
}

/// A run killed with SIGKILL after its first checkpoint: its status stays `running`.
fn killed_run(run_dir: &Path) {
    let mut child = Command::new(sa_bin())
        .args(["train", "--algo", "ppo", "--env", "Pendulum-v1"])
        .args(["--steps", "1e6", "--seed", "7", "--out"])
        .arg(run_dir)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    while !past_first_checkpoint(run_dir) {
        assert!(Instant::now() < deadline, "no first checkpoint");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
}

fn past_first_checkpoint(run_dir: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(run_dir.join("status.json")) else {
        return false;
    };
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    v["state"] == "running" && v["global_step"].as_u64().is_some_and(|s| s > 0)
}

#[test]
fn packed_runs_unpack_into_runs_the_grid_counts_finished_and_the_report_reads() {
    let out = tmp("pack-grid");
    let o = grid(&out, false).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let runs = out.join("runs");
    killed_run(&runs.join("ppo-long"));

    let first = out.join("a.tar.gz");
    let said = pack(&runs, &first);
    assert!(said.contains("packed 2 finished run(s)"), "{said}");
    assert!(
        said.contains("left out 1 unfinished run(s): ppo-long"),
        "{said}"
    );
    let second = out.join("b.tar.gz");
    pack(&runs, &second);
    assert_eq!(
        std::fs::read(&first).unwrap(),
        std::fs::read(&second).unwrap(),
        "the same runs must pack to the same bytes"
    );

    let unpacked = out.join("unpacked");
    std::fs::create_dir_all(unpacked.join("runs")).unwrap();
    let o = Command::new("tar")
        .arg("xzf")
        .arg(&first)
        .arg("-C")
        .arg(unpacked.join("runs"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let o = Command::new("tar").arg("tzf").arg(&first).output().unwrap();
    let mut listed: Vec<String> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(str::to_owned)
        .collect();
    listed.sort();
    let mut expected = Vec::new();
    for run in ["ppo__Pendulum-v1__s1", "sa__Pendulum-v1__s1"] {
        expected.push(format!("{run}/"));
        for file in ["config.toml", "metrics.csv", "status.json"] {
            expected.push(format!("{run}/{file}"));
        }
        let (orig, back) = (runs.join(run), unpacked.join("runs").join(run));
        for file in ["config.toml", "status.json"] {
            assert_eq!(
                read(&back.join(file)),
                read(&orig.join(file)),
                "{run}/{file}"
            );
        }
        let charts: Vec<String> = read(&orig.join("metrics.csv"))
            .lines()
            .enumerate()
            .filter(|(i, l)| *i == 0 || l.split(',').nth(1).unwrap().starts_with("charts/"))
            .map(|(_, l)| format!("{l}\n"))
            .collect();
        assert!(
            charts
                .iter()
                .any(|l| l.contains(",charts/episodic_return,"))
        );
        assert_eq!(read(&back.join("metrics.csv")), charts.concat(), "{run}");
    }
    expected.sort();
    assert_eq!(listed, expected);

    let o = grid(&unpacked, true).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("0 runs to do (2 already finished)"),
        "{}",
        text(&o)
    );
    let o = xtask()
        .args(["report", "--out"])
        .arg(&unpacked)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let report = read(&unpacked.join("report.md"));
    assert!(report.contains("Pendulum-v1"), "{report}");
}

#[test]
fn packing_a_directory_without_finished_runs_is_refused() {
    let out = tmp("pack-empty");
    std::fs::create_dir_all(out.join("runs")).unwrap();
    let o = xtask()
        .arg("pack-runs")
        .arg("--runs")
        .arg(out.join("runs"))
        .arg("--out")
        .arg(out.join("a.tar.gz"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("no finished run under"), "{}", text(&o));
    assert!(!out.join("a.tar.gz").exists());
}
