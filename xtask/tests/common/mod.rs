//! What the xtask end-to-end tests share: the binaries, temporary grid directories removed at
//! the end, and readers of what a grid writes.
#![allow(dead_code)] // each test crate uses its own share of these

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn xtask() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_xtask"));
    cmd.env("RAYON_NUM_THREADS", "1");
    // No rates from the user's own results/: the grids' order must not depend on them.
    cmd.env("XTASK_RATES_FROM", "/nonexistent/xtask-test-rates");
    cmd
}

/// `target/<profile>/sa`, built by the same `cargo test --workspace`.
pub fn sa_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/<test>");
    let sa = profile_dir.join(format!("sa{}", std::env::consts::EXE_SUFFIX));
    assert!(
        sa.is_file(),
        "{} is missing: run these tests with `cargo test --workspace` (it builds `sa`)",
        sa.display()
    );
    sa
}

/// A grid's output directory, removed when the test ends (a full disk once broke CI).
pub struct Tmp(PathBuf);

impl std::ops::Deref for Tmp {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Tmp {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Tmp {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub fn tmp(name: &str) -> Tmp {
    let d = std::env::temp_dir().join(format!("xtask-reproduce-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    Tmp(d)
}

pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

pub fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&read(path)).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// metrics.csv without the timing rows (charts/SPS, perf/*), which differ run to run.
pub fn deterministic_metrics(run_dir: &Path) -> String {
    read(&run_dir.join("metrics.csv"))
        .lines()
        .filter(|l| !l.contains(",charts/SPS,") && !l.contains(",perf/"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A grid of two runs on Pendulum (SA and PPO, seed 1), one after the other.
pub fn pendulum_grid(out: &Path, steps: &str) -> Command {
    let mut cmd = xtask();
    cmd.args([
        "reproduce-paper",
        "--scale",
        "pendulum",
        "--algos",
        "sa,ppo",
        "--seeds",
        "1",
        "--steps",
        steps,
        "--jobs",
        "1",
        "--no-skill-analysis",
        "--out",
    ])
    .arg(out)
    .arg("--sa-bin")
    .arg(sa_bin());
    cmd
}
