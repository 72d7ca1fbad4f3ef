//! Tests of `cargo xtask bench`: metrics parsing, aggregation, rendering, quoting.

use super::*;
use crate::machine::utc_timestamp;
use std::time::{SystemTime, UNIX_EPOCH};

fn temp_dir(tag: &str) -> PathBuf {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let dir = std::env::temp_dir().join(format!(
        "xtask-bench-test-{tag}-{}-{nanos}",
        std::process::id()
    ));
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// A metrics.csv like `sa train` writes: 2 iterations of 1024 steps.
const METRICS: &str = "global_step,metric,value
512,charts/episodic_return,-1200.5
512,charts/episodic_length,200
1024,losses/value_loss,3.5
1024,charts/SPS,800
1024,perf/rollout_seconds,0.75
1024,perf/update_seconds,0.5
1024,charts/iteration,1
1800,charts/episodic_return,NaN
2048,charts/SPS,1000
2048,perf/rollout_seconds,1.25
2048,perf/update_seconds,0.5
2048,charts/iteration,2
";

#[test]
fn perf_from_synthetic_metrics() {
    let dir = temp_dir("perf");
    let csv = dir.join("metrics.csv");
    fs::write(&csv, METRICS).unwrap();
    let perf = read_perf(&csv).unwrap();
    assert_eq!(
        perf,
        Perf {
            env_steps: 2048,
            iterations: 2,
            rollout_s: 2.0,
            update_s: 1.0,
            last_sps: 1000.0,
        }
    );

    let run = |repeat, wall_s| RunResult {
        algo: "sa".into(),
        backend: "flex".into(),
        build: "current".into(),
        repeat,
        run_dir: String::new(),
        wall_s,
        perf: perf.clone(),
    };
    let row = aggregate("sa", "flex", "current", &[run(1, 4.0)]).unwrap();
    assert_eq!(row.runs, 1);
    assert_eq!(row.env_steps, 2048.0);
    assert_eq!(row.wall_env_steps_per_s, Some(512.0));
    assert_eq!(row.last_sps, 1000.0);
    assert_eq!(row.rollout_env_steps_per_s, Some(1024.0));
    assert_eq!(row.update_ms_per_iter, Some(500.0));
    let share = row.update_share_pct.unwrap();
    assert!((share - 100.0 / 3.0).abs() < 1e-9, "{share}");
    assert!(aggregate("ppo", "flex", "current", &[run(1, 4.0)]).is_none());

    // Two repeats: means of seconds, ratios of sums for rates.
    let results = [run(1, 4.0), run(2, 12.0)];
    let row = aggregate("sa", "flex", "current", &results).unwrap();
    assert_eq!(row.runs, 2);
    assert_eq!(row.wall_s, 8.0);
    assert_eq!(row.wall_env_steps_per_s, Some(256.0));

    let machine = Machine {
        cpu: "Test CPU".into(),
        logical_cpus: 2,
        rustc: "rustc 1.95.0".into(),
        date_utc: utc_timestamp(0),
    };
    let md = render_markdown(
        &machine,
        "cargo xtask bench",
        "sa train",
        "built",
        &[row],
        &results,
    );
    assert!(
        md.contains("| sa | flex | current | 2 | 2048 | 8.00 | 256 | 1000 |"),
        "{md}"
    );
    assert!(
        md.contains("| sa | flex | current | r2 | 2048 | 12.00 |"),
        "{md}"
    );
    assert!(md.contains("Test CPU, 2 logical CPUs"));
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn perf_needs_timing_rows() {
    let dir = temp_dir("missing");
    let csv = dir.join("metrics.csv");
    fs::write(&csv, "global_step,metric,value\n100,charts/SPS,5\n").unwrap();
    let err = format!("{:#}", read_perf(&csv).unwrap_err());
    assert!(
        err.contains("perf/rollout_seconds, perf/update_seconds"),
        "{err}"
    );
    assert!(read_perf(&dir.join("absent.csv")).is_err());
    fs::write(&csv, "step,name,value\n").unwrap();
    assert!(read_perf(&csv).is_err());
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn timestamps() {
    assert_eq!(utc_timestamp(0), "1970-01-01T00:00:00Z");
    assert_eq!(utc_timestamp(951_782_400), "2000-02-29T00:00:00Z");
    assert_eq!(utc_timestamp(1_767_225_599), "2025-12-31T23:59:59Z");
}

#[test]
fn quoting() {
    assert_eq!(shell_quote("Pendulum-v1"), "Pendulum-v1");
    assert_eq!(shell_quote("a b"), "'a b'");
    assert_eq!(shell_quote("it's"), r"'it'\''s'");
}
