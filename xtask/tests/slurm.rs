//! `reproduce-paper --executor slurm` against a real single-node Slurm that the test starts
//! (`cargo xtask slurm-local up`, which installs Debian's slurm-wlm and munge with apt when they
//! are missing and the test runs as root) and stops again. Without Slurm and without a way to
//! install it, the test says so and how to run it, and passes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn xtask() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_xtask"));
    // No rates from the user's own results/ (they would reorder the grids).
    cmd.env("XTASK_RATES_FROM", "/nonexistent/xtask-test-rates");
    cmd
}

/// `sa`, built by the same `cargo test --workspace` next to the xtask binary.
fn sa_bin() -> PathBuf {
    let dir = Path::new(env!("CARGO_BIN_EXE_xtask"))
        .parent()
        .unwrap()
        .to_path_buf();
    dir.join("sa")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A temp dir and a cluster in it, both gone when the test ends.
struct Cluster {
    root: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start() -> Option<Cluster> {
        let root = std::env::temp_dir().join(format!("xtask-slurm-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let port = 20000 + (std::process::id() % 20000) as u16;
        let o = xtask()
            .args(["slurm-local", "up", "--port", &port.to_string(), "--dir"])
            .arg(root.join("cluster"))
            .output()
            .unwrap();
        if !o.status.success() {
            let why = text(&o);
            let _ = std::fs::remove_dir_all(&root);
            if why.contains("Slurm is not installed") || why.contains("slurm-local needs root") {
                eprintln!(
                    "SKIPPED: no Slurm here and no way to install it ({}); run the test as root \
                     on Debian, or start one with `cargo xtask slurm-local up`",
                    why.trim()
                );
                return None;
            }
            panic!("slurm-local up failed: {why}");
        }
        let conf = root.join("cluster/slurm.conf");
        Some(Cluster { root, conf })
    }

    fn grid(&self, out: &str, extra: &[&str]) -> Command {
        let mut c = xtask();
        c.args(["reproduce-paper", "--no-skill-analysis", "--out"])
            .arg(self.root.join(out))
            .arg("--sa-bin")
            .arg(sa_bin())
            .args(extra)
            .env("SLURM_CONF", &self.conf);
        c
    }

    fn squeue(&self) -> String {
        let o = Command::new("squeue")
            .arg("-h")
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("scancel")
            .args(["--user", "root"])
            .env("SLURM_CONF", &self.conf)
            .status();
        let _ = xtask()
            .args(["slurm-local", "down", "--dir"])
            .arg(self.root.join("cluster"))
            .status();
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

fn wait_until(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool, child: &mut Child) {
    let t = Instant::now();
    while !ok() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the grid ended before {what}"
        );
        assert!(t.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A run's `status.json`, if it is there and whole.
fn run_status(runs: &Path, run: &str) -> Option<serde_json::Value> {
    std::fs::read_to_string(runs.join(run).join("status.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
}

/// The job id of the array a grid's output directory submitted.
fn array_job(out: &Path) -> String {
    json(&out.join("slurm/array.json"))["job_id"]
        .as_str()
        .unwrap()
        .to_string()
}

fn metrics(run: &Path) -> String {
    std::fs::read_to_string(run.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.contains(",charts/SPS,") && !l.contains(",perf/"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn slurm_grids_match_local_ones_survive_scancel_and_requeue_and_refuse_bad_input() {
    let Some(cluster) = Cluster::start() else {
        return;
    };
    let smoke = ["--scale", "smoke", "--seeds", "1"];

    // 1. The smoke grid (one seed) through Slurm gives the local executor's results.
    let o = cluster.grid("local", &smoke).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let t = Instant::now();
    let o = cluster
        .grid(
            "slurm",
            &[&smoke[..], &["--executor", "slurm", "--max-parallel", "2"]].concat(),
        )
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    eprintln!(
        "smoke grid (one seed, 12 runs) through Slurm: {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert!(text(&o).contains("submitted Slurm array"), "{}", text(&o));
    let (a, b) = (
        json(&cluster.root.join("local/summary.json")),
        json(&cluster.root.join("slurm/summary.json")),
    );
    assert_eq!(
        a["envs"], b["envs"],
        "Slurm's results differ from the local ones"
    );
    let script = std::fs::read_to_string(cluster.root.join("slurm/slurm/array.sh")).unwrap();
    assert!(script.contains("#SBATCH --array=0-11%2"), "{script}");
    // The same command again: nothing left to do, nothing submitted.
    let o = cluster
        .grid("slurm", &[&smoke[..], &["--executor", "slurm"]].concat())
        .output()
        .unwrap();
    assert!(
        o.status.success() && !text(&o).contains("submitted"),
        "{}",
        text(&o)
    );

    // 2. scancel mid-grid, then the same command: the finished run is not resubmitted, the
    // other resumes from its checkpoint, and the results equal an uninterrupted grid's.
    let two = [
        "--scale",
        "smoke",
        "--algos",
        "sa,ppo",
        "--envs",
        "Pendulum-v1",
        "--seeds",
        "1",
        "--steps",
        "30720",
    ];
    let o = cluster.grid("two-local", &two).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let slurm_two = [&two[..], &["--executor", "slurm", "--max-parallel", "1"]].concat();
    let mut child = cluster
        .grid("two", &slurm_two)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let runs = cluster.root.join("two/runs");
    let status = |run: &str| run_status(&runs, run);
    wait_until(
        "the second run's first checkpoint",
        Duration::from_secs(300),
        || {
            status("sa__Pendulum-v1__s1").is_some_and(|s| s["state"] == "finished")
                && status("ppo__Pendulum-v1__s1")
                    .is_some_and(|s| s["state"] == "running" && s["global_step"].as_u64() > Some(0))
        },
        &mut child,
    );
    let job = array_job(&cluster.root.join("two"));
    assert!(
        Command::new("scancel")
            .arg(&job)
            .env("SLURM_CONF", &cluster.conf)
            .status()
            .unwrap()
            .success()
    );
    let code = child.wait().unwrap();
    assert!(!code.success(), "the follower reports the cancelled run");
    // scancel's SIGTERM: the run stopped cleanly at a checkpoint (the array script waits).
    let s = status("ppo__Pendulum-v1__s1").unwrap();
    assert_eq!(s["state"], "interrupted", "{s}");
    assert!(
        s["state"] == "interrupted" || s["state"] == "running",
        "{s}"
    );
    let o = cluster.grid("two", &slurm_two).output().unwrap();
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("1 of 2 runs already finished"), "{out}");
    assert!(
        out.contains("submitted Slurm array") && out.contains("(1 runs"),
        "{out}"
    );
    for run in ["sa__Pendulum-v1__s1", "ppo__Pendulum-v1__s1"] {
        assert_eq!(
            metrics(&cluster.root.join("two-local/runs").join(run)),
            metrics(&runs.join(run)),
            "{run}: the cancelled and resumed Slurm grid differs from the uninterrupted one"
        );
    }
    assert_eq!(
        json(&cluster.root.join("two-local/summary.json"))["envs"],
        json(&cluster.root.join("two/summary.json"))["envs"]
    );

    // 2b. With --requeue, a task requeued mid-run (as preemption does) runs again and its run
    // resumes from the checkpoint of its clean stop; the grid ends as an uninterrupted one.
    let requeued = [
        &two[..],
        &["--executor", "slurm", "--max-parallel", "1", "--requeue"],
    ]
    .concat();
    let mut child = cluster
        .grid("requeue", &requeued)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let runs = cluster.root.join("requeue/runs");
    let status = |run: &str| run_status(&runs, run);
    wait_until(
        "the requeued grid's second run's first checkpoint",
        Duration::from_secs(300),
        || {
            status("ppo__Pendulum-v1__s1")
                .is_some_and(|s| s["state"] == "running" && s["global_step"].as_u64() > Some(0))
        },
        &mut child,
    );
    let job = array_job(&cluster.root.join("requeue"));
    let task = format!("{job}_1");
    let scontrol = |args: &[&str]| {
        let ok = Command::new("scontrol")
            .args(args)
            .env("SLURM_CONF", &cluster.conf)
            .status()
            .unwrap()
            .success();
        assert!(ok, "scontrol {args:?}");
    };
    scontrol(&["requeue", &task]);
    wait_until(
        "the requeued run's clean stop",
        Duration::from_secs(60),
        || status("ppo__Pendulum-v1__s1").is_some_and(|s| s["state"] == "interrupted"),
        &mut child,
    );
    // Slurm holds a requeued job for two minutes once it is pending again; let it start now.
    wait_until(
        "the requeued task to be pending",
        Duration::from_secs(60),
        || {
            let o = Command::new("squeue")
                .args(["-h", "-j", &task, "-o", "%T"])
                .env("SLURM_CONF", &cluster.conf)
                .output()
                .unwrap();
            String::from_utf8_lossy(&o.stdout).trim() == "PENDING"
        },
        &mut child,
    );
    scontrol(&["update", &format!("JobId={task}"), "StartTime=now"]);
    assert!(child.wait().unwrap().success(), "the requeued grid failed");
    let log = std::fs::read_to_string(runs.join("ppo__Pendulum-v1__s1.log")).unwrap();
    assert_eq!(log.matches("=== xtask: starting").count(), 2, "{log}");
    for run in ["sa__Pendulum-v1__s1", "ppo__Pendulum-v1__s1"] {
        assert_eq!(
            metrics(&cluster.root.join("two-local/runs").join(run)),
            metrics(&runs.join(run)),
            "{run}: the requeued grid differs from the uninterrupted one"
        );
    }

    // 3. Bad input: a clear error, nothing submitted.
    let before = cluster.squeue();
    let no_slurm = std::env::temp_dir().join(format!("xtask-empty-path-{}", std::process::id()));
    std::fs::create_dir_all(&no_slurm).unwrap();
    let cases: Vec<(Command, &str)> = vec![
        (
            {
                let mut c = cluster.grid("bad1", &[&two[..], &["--executor", "slurm"]].concat());
                c.env("PATH", &no_slurm);
                c
            },
            "needs Slurm's `sbatch`",
        ),
        (
            cluster.grid(
                "bad2",
                &[&two[..], &["--executor", "slurm", "--partition", "nope"]].concat(),
            ),
            "no such partition on this cluster; its partitions: debug",
        ),
        (
            // The directory of grid 2 holds runs of 30720 steps.
            cluster.grid(
                "two",
                &[&two[..8], &["--steps", "2048", "--executor", "slurm"]].concat(),
            ),
            "was trained for 30720 steps",
        ),
    ];
    for (mut cmd, needle) in cases {
        let o = cmd.output().unwrap();
        assert!(!o.status.success(), "{needle}: succeeded");
        assert!(text(&o).contains(needle), "`{needle}` not in: {}", text(&o));
        assert!(!text(&o).contains("panicked"), "{}", text(&o));
    }
    let _ = std::fs::remove_dir_all(&no_slurm);
    assert_eq!(
        cluster.squeue(),
        before,
        "a bad command submitted something"
    );
    assert!(!cluster.root.join("bad2/slurm/array.json").exists());

    // --dry-run prints the script and submits nothing.
    let o = cluster
        .grid(
            "dry",
            &[&two[..], &["--executor", "slurm", "--dry-run"]].concat(),
        )
        .output()
        .unwrap();
    assert!(text(&o).contains("#SBATCH --array=0-1"), "{}", text(&o));
    assert!(text(&o).contains("nothing submitted"), "{}", text(&o));
    assert_eq!(cluster.squeue(), before);
}
