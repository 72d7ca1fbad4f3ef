//! `--reference paper` and the shipped curves (`crates/report/data/reference/`), through real `xtask`
//! processes: `plot` of a tiny fake runs directory, and `paper-table` with its default input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn xtask() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_xtask"));
    // The workspace this test belongs to (as `cargo xtask` sets it).
    cmd.env("CARGO_MANIFEST_DIR", env!("CARGO_MANIFEST_DIR"));
    cmd
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xtask-refcurves-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// One finished fake run of `algo` on HalfCheetah-v5: 30 episodes over 300k steps.
fn fake_run(runs: &Path, algo: &str) {
    let dir = runs.join(format!("{algo}__HalfCheetah-v5__s1"));
    std::fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from("global_step,metric,value\n");
    for ep in 1..=30u64 {
        csv.push_str(&format!(
            "{},charts/episodic_return,{}\n",
            ep * 10_000,
            10.0 * ep as f64
        ));
    }
    std::fs::write(dir.join("metrics.csv"), csv).unwrap();
    std::fs::write(dir.join("status.json"), r#"{"state":"finished"}"#).unwrap();
}

#[test]
fn plot_accepts_reference_paper_and_draws_the_shipped_curves() {
    let dir = tmp("plot");
    let runs = dir.join("runs");
    fake_run(&runs, "sa");
    fake_run(&runs, "ppo");
    let out = dir.join("report");
    let o = xtask()
        .args(["plot", "--runs"])
        .arg(&runs)
        .arg("--out")
        .arg(&out)
        .args(["--reference", "paper"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let shipped = "crates/report/data/reference/sa_paper_mujoco_curves.csv.gz";
    assert!(
        md.contains(&format!(
            "Dashed curves: the published runs from `{shipped}`"
        )),
        "{md}"
    );
    assert!(!md.contains("shared/"), "{md}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["reference_curves"], shipped, "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn paper_table_defaults_to_the_shipped_curves_and_reproduces_paper_1m_csv() {
    let dir = tmp("table");
    let out = dir.join("paper_1m.csv");
    let o = xtask()
        .args(["paper-table", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let ours = std::fs::read_to_string(&out).unwrap();
    let committed = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../crates/report/data/paper_1m.csv"),
    )
    .unwrap();
    assert_eq!(ours, committed, "the shipped curves give another table");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_or_malformed_reference_file_is_refused() {
    let dir = tmp("bad");
    let gz = dir.join("ref.csv.gz");
    // A gzip header and nothing else: not a readable gzip stream.
    std::fs::write(&gz, [0x1f, 0x8b, 0x08, 0x00]).unwrap();
    for (file, needle) in [
        (
            dir.join("missing.csv.gz"),
            "cannot open the reference curves",
        ),
        (gz.clone(), "ref.csv.gz"),
    ] {
        let o = xtask()
            .args(["paper-table", "--out"])
            .arg(dir.join("out.csv"))
            .arg("--reference")
            .arg(&file)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{} was accepted", file.display());
        assert!(text(&o).contains(needle), "{needle:?} not in {}", text(&o));
    }
    assert!(!dir.join("out.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
