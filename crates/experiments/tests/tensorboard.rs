//! The TensorBoard event file of a real run, read back by TensorBoard's own `EventAccumulator`
//! (the pinned `tensorboard` wheel that `cargo xtask setup-mujoco` installs into `.mujoco/`):
//! every scalar at every step equals `metrics.csv` (as f32), the config is a text summary, and a
//! run killed and resumed shows each step once. Needs the Python install, so it runs with the
//! `mujoco` feature, as CI does.
#![cfg(feature = "mujoco")]

mod common;

use common::{Tmp, stderr};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn train(out: &Path, steps: u64, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sa"));
    c.args([
        "train",
        "--algo",
        "sa",
        "--seed",
        "5",
        "--steps",
        &steps.to_string(),
    ])
    .args(["--set", "ppo.rollout_length=128", "--set", "ppo.epochs=2"])
    .args(["--set", "checkpoint_every=2", "--out"])
    .arg(out)
    .args(extra)
    .env("RAYON_NUM_THREADS", "1")
    .stdout(Stdio::null())
    .stderr(Stdio::piped());
    c
}

fn ok(o: Output) {
    assert!(o.status.success(), "{}", stderr(&o));
}

type Scalars = BTreeMap<String, Vec<(u64, f32)>>;

/// What TensorBoard reads from `dir`: scalars by tag, and the texts.
fn tensorboard_reads(dir: &Path) -> (Scalars, serde_json::Value) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/tb_read.py");
    let o = Command::new("python3")
        .arg(script)
        .arg(dir)
        .env("PYTHONPATH", sa_envs::mujoco::mujoco_dir().join("python"))
        .output()
        .expect("python3 runs (cargo xtask setup-mujoco installs tensorboard)");
    assert!(o.status.success(), "tb_read.py: {}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mut scalars = Scalars::new();
    for (tag, events) in v["scalars"].as_object().unwrap() {
        let points = events
            .as_array()
            .unwrap()
            .iter()
            .map(|e| (e[0].as_u64().unwrap(), e[1].as_f64().unwrap() as f32))
            .collect();
        scalars.insert(tag.clone(), points);
    }
    (scalars, v["texts"].clone())
}

/// `metrics.csv` as TensorBoard would show it: per tag, (step, value as f32) in file order.
fn csv_scalars(dir: &Path) -> Scalars {
    let mut out = Scalars::new();
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    for line in text.lines().skip(1) {
        let p: Vec<&str> = line.split(',').collect();
        let value = p[2].parse::<f64>().unwrap() as f32;
        out.entry(p[1].to_string())
            .or_default()
            .push((p[0].parse().unwrap(), value));
    }
    out
}

fn same(a: &Scalars, b: &Scalars) {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (tag, pa) in a {
        let pb = &b[tag];
        assert_eq!(
            pa.len(),
            pb.len(),
            "{tag}: {} points against {}",
            pa.len(),
            pb.len()
        );
        for (x, y) in pa.iter().zip(pb) {
            assert!(
                x.0 == y.0 && (x.1 == y.1 || (x.1.is_nan() && y.1.is_nan())),
                "{tag}: {x:?} against {y:?}"
            );
        }
    }
}

fn event_file(dir: &Path) -> std::path::PathBuf {
    let files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().contains("tfevents"))
        .collect();
    assert_eq!(files.len(), 1, "one event file per run: {files:?}");
    files[0].clone()
}

#[test]
fn tensorboard_reads_every_metric_of_a_killed_and_resumed_run_once() {
    let tmp = Tmp::new("tb");
    let out = tmp.join("run");
    // Killed (SIGKILL) after the 7th iteration's metrics, one iteration past its last
    // checkpoint (the 6th, at step 768); resumed to the end.
    let marker = tmp.join("marker");
    let mut child = train(&out, 2048, &[])
        .env("SA_FAULT_PAUSE_AT", "metrics.flushed:7")
        .env("SA_FAULT_MARKER", &marker)
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !marker.exists() {
        assert!(t.elapsed() < Duration::from_secs(120));
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    ok(train(&out, 2048, &["--resume"]).output().unwrap());

    let (scalars, texts) = tensorboard_reads(&out);
    let csv = csv_scalars(&out);
    for tag in [
        "charts/episodic_return",
        "losses/value_loss",
        "policy/skill_entropy",
    ] {
        assert!(
            scalars.contains_key(tag),
            "{tag} missing: {:?}",
            scalars.keys()
        );
    }
    // Each step once: the steps of every tag strictly increase or repeat only as in the CSV.
    same(&scalars, &csv);
    let iterations = &scalars["charts/iteration"];
    assert_eq!(iterations.len(), 16);
    assert!(iterations.windows(2).all(|w| w[0].0 < w[1].0));
    // The config: once, at the run's start, however often it was resumed.
    let config = texts["config"].as_array().unwrap();
    let steps: Vec<u64> = config.iter().map(|c| c[0].as_u64().unwrap()).collect();
    assert_eq!(steps, vec![0]);
    assert!(config[0][1].as_str().unwrap().contains("num_skills = 4"));

    // `--no-tensorboard` writes none.
    let quiet = tmp.join("quiet");
    ok(train(&quiet, 256, &["--no-tensorboard"]).output().unwrap());
    assert!(
        !std::fs::read_dir(&quiet).unwrap().any(|e| e
            .unwrap()
            .path()
            .to_string_lossy()
            .contains("tfevents"))
    );
}

#[test]
fn a_truncated_event_file_is_read_up_to_its_last_whole_record() {
    let tmp = Tmp::new("tb-cut");
    let out = tmp.join("run");
    ok(train(&out, 512, &[]).output().unwrap());
    let file = event_file(&out);
    let bytes = std::fs::read(&file).unwrap();
    let whole = sa_experiments::tensorboard::records(&bytes);
    let (last, lost) = whole.last().unwrap().clone();
    // Cut in the middle of the last record, as a kill mid-write would.
    std::fs::write(&file, &bytes[..last.start + (last.end - last.start) / 2]).unwrap();
    let (scalars, _) = tensorboard_reads(&out);
    let n: usize = scalars.values().map(Vec::len).sum();
    let kept = sa_experiments::tensorboard::records(&bytes[..last.start]);
    let expected: usize = kept
        .iter()
        .filter_map(|(_, e)| e.summary.as_ref())
        .flat_map(|s| &s.value)
        .filter(|v| v.simple_value.is_some())
        .count();
    assert!(expected > 0);
    assert_eq!(
        n, expected,
        "TensorBoard reads every whole record and stops at the cut"
    );
    // A resume cuts the file back to whole records before it appends: TensorBoard then reads
    // everything metrics.csv has but the values of the record that was cut. (The cut record is
    // before the checkpoint's step, a gap `--resume` names and goes on with only when asked;
    // a kill mid-write cuts a record after it, which the resume drops anyway.)
    let o = train(&out, 768, &["--resume"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--allow-metrics-gap"));
    ok(train(&out, 768, &["--resume", "--allow-metrics-gap"])
        .output()
        .unwrap());
    let (scalars, _) = tensorboard_reads(&out);
    let mut csv = csv_scalars(&out);
    for v in &lost.summary.as_ref().unwrap().value {
        let points = csv.get_mut(&v.tag).unwrap();
        let at = points.iter().position(|p| p.0 == lost.step as u64).unwrap();
        points.remove(at);
    }
    same(&scalars, &csv);
}
