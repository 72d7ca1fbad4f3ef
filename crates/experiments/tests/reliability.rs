//! A run never loses data: real `sa train` processes killed with real signals at chosen points
//! (`SA_FAULT_PAUSE_AT`) and at random moments, a full disk (`ulimit -f`), two processes on one
//! run directory, and settings a resumed run cannot take. `docs/reliability.md` lists what each
//! guarantees.

mod common;

use common::{Tmp, deterministic_metrics, stderr};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const SMALL: [&str; 10] = [
    "--algo",
    "ppo",
    "--seed",
    "3",
    "--set",
    "ppo.rollout_length=128",
    "--set",
    "ppo.epochs=2",
    "--set",
    "checkpoint_every=1",
];

fn sa_cmd(out: &Path, steps: u64, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sa"));
    c.arg("train")
        .args(SMALL)
        .args(["--steps", &steps.to_string(), "--out"])
        .arg(out)
        .args(extra)
        .env("RAYON_NUM_THREADS", "1")
        .env_remove("SA_FAULT_PAUSE_AT")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

fn run(out: &Path, steps: u64, extra: &[&str]) -> Output {
    sa_cmd(out, steps, extra).output().expect("run sa")
}

/// As the report reads metrics.csv: the header, then `step,name,value` rows; a half-written
/// last row (a kill mid-write) is skipped. Returns the number of rows.
fn readable_by_the_report(dir: &Path) -> usize {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines: Vec<&str> = text.split('\n').collect();
    if lines.last() == Some(&"") {
        lines.pop();
    } else {
        lines.pop(); // not ended by a newline: half-written
    }
    assert_eq!(lines.first(), Some(&"global_step,metric,value"), "{text}");
    for l in &lines[1..] {
        let p: Vec<&str> = l.split(',').collect();
        assert!(
            p.len() == 3 && p[0].parse::<u64>().is_ok() && p[2].parse::<f64>().is_ok(),
            "unreadable row `{l}`"
        );
    }
    lines.len() - 1
}

fn status(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("status.json")).unwrap()).unwrap()
}

/// Start `cmd` paused at fault point `point` and wait until it is there.
fn start_paused(mut cmd: Command, point: &str, marker: &Path) -> Child {
    let _ = std::fs::remove_file(marker);
    let mut child = cmd
        .env("SA_FAULT_PAUSE_AT", point)
        .env("SA_FAULT_MARKER", marker)
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !marker.exists() {
        if let Some(code) = child.try_wait().unwrap() {
            panic!("sa ended ({code}) before reaching fault point {point}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "never reached {point}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args(["-s", sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -s {sig}");
}

fn reference(steps: u64, tmp: &Tmp) -> String {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let full = tmp.join(&format!("full-{steps}-{n}"));
    let o = run(&full, steps, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    deterministic_metrics(&full)
}

#[test]
fn killed_in_the_first_iteration_the_resumed_run_keeps_its_header_and_matches() {
    let tmp = Tmp::new("first");
    let part = tmp.join("part");
    // Pause in the middle of the first rollout, before any metrics row, and kill -9 there.
    let mut child = start_paused(sa_cmd(&part, 512, &[]), "step:60", &tmp.join("m"));
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(readable_by_the_report(&part), 0);
    let o = run(&part, 512, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    readable_by_the_report(&part);
    assert_eq!(deterministic_metrics(&part), reference(512, &tmp));
}

#[test]
fn resume_without_a_checkpoint_is_refused_and_a_corrupt_one_falls_back_to_the_previous() {
    let tmp = Tmp::new("ckpts");
    let want = reference(768, &tmp);
    let part = tmp.join("part");
    assert!(run(&part, 384, &[]).status.success());
    let (latest, previous) = (
        part.join("checkpoints/latest.ckpt"),
        part.join("checkpoints/previous.ckpt"),
    );
    assert!(latest.exists() && previous.exists());

    // The latest corrupt: the previous one is used, with a warning, and the result is exact.
    let mut bytes = std::fs::read(&latest).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&latest, &bytes).unwrap();
    let o = run(&part, 768, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("falling back"), "{}", stderr(&o));
    assert!(part.join("checkpoints/latest.ckpt.corrupt").exists());
    assert_eq!(deterministic_metrics(&part), want);

    // The latest missing (a crash between the renames): the previous one again.
    let part2 = tmp.join("part2");
    assert!(run(&part2, 384, &[]).status.success());
    std::fs::remove_file(part2.join("checkpoints/latest.ckpt")).unwrap();
    let o = run(&part2, 768, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(deterministic_metrics(&part2), want);

    // None at all: refused, and the metrics are left as they were.
    let part3 = tmp.join("part3");
    assert!(run(&part3, 384, &[]).status.success());
    let before3 = std::fs::read(part3.join("metrics.csv")).unwrap();
    for f in ["latest.ckpt", "previous.ckpt"] {
        std::fs::remove_file(part3.join("checkpoints").join(f)).unwrap();
    }
    let o = run(&part3, 768, &["--resume"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no checkpoint"), "{}", stderr(&o));
    assert_eq!(std::fs::read(part3.join("metrics.csv")).unwrap(), before3);
    assert_eq!(status(&part3)["state"], "finished");
}

#[test]
fn a_second_process_on_the_same_run_directory_is_refused() {
    let tmp = Tmp::new("lock");
    let out = tmp.join("run");
    let mut first = start_paused(sa_cmd(&out, 512, &[]), "step:10", &tmp.join("m"));
    for extra in [&[][..], &["--resume"][..], &["--set", "seed=9"][..]] {
        let o = run(&out, 512, extra);
        assert!(!o.status.success());
        let e = stderr(&o);
        assert!(
            e.contains("in use by another `sa train`") && e.contains(&first.id().to_string()),
            "{e}"
        );
    }
    // The lock dies with its process, even by kill -9.
    first.kill().unwrap();
    first.wait().unwrap();
    let o = run(&out, 512, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn explicit_flags_win_over_the_config_file_and_set_wins_over_flags() {
    let tmp = Tmp::new("prec");
    let first = tmp.join("first");
    assert!(run(&first, 128, &["--set", "ppo.lr=1e-4"]).status.success());
    let file = first.join("config.toml");
    let second = tmp.join("second");
    let o = Command::new(env!("CARGO_BIN_EXE_sa"))
        .args([
            "train",
            "--algo",
            "sa",
            "--env",
            "CartPole-v1",
            "--steps",
            "256",
        ])
        .args(["--seed", "99", "--set", "seed=7", "--config"])
        .arg(&file)
        .arg("--out")
        .arg(&second)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let cfg = std::fs::read_to_string(second.join("config.toml")).unwrap();
    for line in [
        "algo = \"sa\"",
        "env = \"CartPole-v1\"",
        "total_steps = 256",
        "seed = 7",
        "lr = 0.0001",
    ] {
        assert!(cfg.lines().any(|l| l == line), "`{line}` not in:\n{cfg}");
    }
}

#[test]
fn resume_refuses_changed_settings_and_a_smaller_step_count() {
    let tmp = Tmp::new("resume-set");
    let out = tmp.join("run");
    assert!(run(&out, 256, &[]).status.success());
    for (extra, needle) in [
        (&["--set", "ppo.lr=1e-4"][..], "`ppo.lr` = 0.0001"),
        (&["--set", "seed=4"][..], "`seed` = 4"),
        (&["--backend", "ndarray"][..], "`backend`"),
    ] {
        let o = run(&out, 512, &[extra, &["--resume"]].concat());
        assert!(!o.status.success());
        assert!(stderr(&o).contains(needle), "{extra:?}: {}", stderr(&o));
        assert_eq!(status(&out)["state"], "finished");
    }
    let o = run(&out, 128, &["--resume"]);
    assert!(stderr(&o).contains("already at step 256"), "{}", stderr(&o));
    // A bare --resume after config.toml was edited by hand names the file and the key, not
    // flags that were never given; so does a checkpoint of another run put in its place.
    let toml_path = out.join("config.toml");
    let written = std::fs::read_to_string(&toml_path).unwrap();
    assert!(written.contains("\nlr = 0.0003\n"), "{written}");
    std::fs::write(
        &toml_path,
        written.replace("\nlr = 0.0003\n", "\nlr = 0.0001\n"),
    )
    .unwrap();
    let bare = ["train", "--resume", "--out", out.to_str().unwrap()];
    let e = stderr(&common::sa(&bare));
    assert!(e.contains("config.toml holds `ppo.lr` = 0.0001"), "{e}");
    assert!(
        e.contains("put those values back") && !e.contains("Drop those flags"),
        "{e}"
    );
    std::fs::write(&toml_path, &written).unwrap();
    let other = tmp.join("other");
    assert!(run(&other, 256, &["--set", "seed=5"]).status.success());
    let own = std::fs::read(out.join("checkpoints/latest.ckpt")).unwrap();
    std::fs::copy(
        other.join("checkpoints/latest.ckpt"),
        out.join("checkpoints/latest.ckpt"),
    )
    .unwrap();
    let e = stderr(&common::sa(&bare));
    assert!(e.contains("`seed` = 3 (the checkpoint's run has 5)"), "{e}");
    assert!(e.contains("the checkpoint is another run's"), "{e}");
    std::fs::write(out.join("checkpoints/latest.ckpt"), own).unwrap();
    // Keys that can change are applied and recorded.
    let o = run(&out, 512, &["--resume", "--set", "checkpoint_every=2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(cfg.contains("checkpoint_every = 2") && cfg.contains("total_steps = 512"));
    assert_eq!(status(&out)["global_step"], 512);
}

#[test]
fn sigint_sigterm_and_sighup_stop_cleanly_with_a_checkpoint_that_resumes_exactly() {
    let tmp = Tmp::new("signals");
    // SIGHUP: a closed terminal or ssh connection.
    for (sig, code) in [("INT", 130), ("TERM", 143), ("HUP", 129)] {
        let out = tmp.join(sig);
        let child = sa_cmd(&out, 1_000_000, &[]).spawn().unwrap();
        // Let it train a few iterations, then signal it in the middle of whatever it does.
        let t = Instant::now();
        while std::fs::read_to_string(out.join("metrics.csv"))
            .map_or(0, |t| t.matches("charts/iteration").count())
            < 3
        {
            assert!(t.elapsed() < Duration::from_secs(120));
            std::thread::sleep(Duration::from_millis(20));
        }
        signal(&child, sig);
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(code), "{}", stderr(&o));
        assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
        let s = status(&out);
        assert_eq!(s["state"], "interrupted", "{s}");
        let step = s["global_step"].as_u64().unwrap();
        let ck = sa_experiments::checkpoint::Checkpoint::load(&out.join("checkpoints/latest.ckpt"))
            .unwrap();
        assert_eq!(
            ck.state.global_step, step,
            "the checkpoint is the stop's step"
        );
        let o = run(&out, step + 256, &["--resume"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(deterministic_metrics(&out), reference(step + 256, &tmp));
    }
}

#[test]
fn a_second_signal_exits_at_once() {
    let tmp = Tmp::new("twice");
    let out = tmp.join("run");
    let marker = tmp.join("m");
    let _ = std::fs::remove_file(&marker);
    let mut child = sa_cmd(&out, 1_000_000, &[])
        .env("SA_FAULT_PAUSE_AT", "stopping")
        .env("SA_FAULT_MARKER", &marker)
        .spawn()
        .unwrap();
    // status.json is written once the handlers are in place.
    let t = Instant::now();
    while !out.join("status.json").exists() {
        assert!(t.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(10));
    }
    signal(&child, "INT");
    let t = Instant::now();
    while !marker.exists() {
        assert!(t.elapsed() < Duration::from_secs(60), "never began to stop");
        std::thread::sleep(Duration::from_millis(10));
    }
    // Stuck while stopping (the fault point): a second Ctrl-C ends it now.
    signal(&child, "INT");
    let t = Instant::now();
    let code = child.wait().unwrap().code();
    assert_eq!(code, Some(130));
    assert!(t.elapsed() < Duration::from_secs(5));
}

/// `sa train` under `ulimit -f KIB` (SIGXFSZ ignored, so writes past it fail with EFBIG, as
/// on a full disk).
fn run_with_file_limit(out: &Path, steps: u64, kib: u64, extra: &[&str]) -> Output {
    let sa = sa_cmd(out, steps, extra);
    let args: Vec<String> = std::iter::once(sa.get_program())
        .chain(sa.get_args())
        .map(|a| format!("'{}'", a.to_string_lossy()))
        .collect();
    Command::new("bash")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f {kib}; exec {}",
            args.join(" ")
        ))
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap()
}

#[test]
fn a_full_disk_names_the_file_leaves_no_temp_file_and_keeps_metrics_whole() {
    let tmp = Tmp::new("full");
    let probe = tmp.join("probe");
    assert!(run(&probe, 128, &[]).status.success());
    let ckpt_kib = std::fs::metadata(probe.join("checkpoints/latest.ckpt"))
        .unwrap()
        .len()
        / 1024;

    // Too small for a checkpoint: the first one fails.
    let out = tmp.join("tiny");
    let o = run_with_file_limit(&out, 512, ckpt_kib / 2, &[]);
    let e = stderr(&o);
    assert!(!o.status.success() && !e.contains("panicked"), "{e}");
    assert!(e.contains("latest.ckpt.tmp") && e.contains("large"), "{e}");
    assert!(!out.join("checkpoints/latest.ckpt.tmp").exists());
    let s = status(&out);
    assert_eq!(s["state"], "failed");
    assert!(
        s["message"].as_str().unwrap().contains("latest.ckpt.tmp"),
        "{s}"
    );

    // Room for checkpoints but not for all the metrics: they fail mid-run, whole lines only.
    let out = tmp.join("metrics");
    let o = run_with_file_limit(&out, 1_000_000, ckpt_kib + 8, &[]);
    let e = stderr(&o);
    assert!(!o.status.success() && !e.contains("panicked"), "{e}");
    assert!(e.contains("metrics.") && e.contains("large"), "{e}");
    assert_eq!(status(&out)["state"], "failed");
    for f in ["metrics.csv", "metrics.jsonl"] {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(text.ends_with('\n'), "{f} ends mid-line");
    }
    readable_by_the_report(&out);
    for l in std::fs::read_to_string(out.join("metrics.jsonl"))
        .unwrap()
        .lines()
    {
        serde_json::from_str::<serde_json::Value>(l).unwrap();
    }
    // With room again, --resume finishes it as if nothing had happened.
    let steps = status(&out)["global_step"].as_u64().unwrap() + 256;
    let o = run(&out, steps, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(deterministic_metrics(&out), reference(steps, &tmp));
}

/// xorshift64*, seeded from the clock (printed, so a failure can be replayed by hand).
struct Rand(u64);

impl Rand {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) % n
    }
}

#[test]
fn killed_at_random_moments_and_resumed_the_run_equals_an_uninterrupted_one() {
    let tmp = Tmp::new("random");
    // Long enough (400 iterations) that 24 kills, each after a few iterations, do not end it.
    let steps = 128 * 400;
    let want = reference(steps, &tmp);
    let out = tmp.join("run");
    let marker = tmp.join("m");
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
        | 1;
    eprintln!("fault-injection seed {seed}");
    let mut rng = Rand(seed);
    let points = [
        "checkpoint.written",
        "checkpoint.rotated",
        "metrics.flushed",
        "step",
    ];
    let mut kills = 0;
    let mut fallbacks = 0;
    let mut started = false;
    while kills < 24 {
        let extra: &[&str] = if started { &["--resume"] } else { &[] };
        started = true;
        let mut child = if kills % 5 == 4 {
            // A random moment: whatever the process is doing.
            let child = sa_cmd(&out, steps, extra).spawn().unwrap();
            std::thread::sleep(Duration::from_millis(20 + rng.below(150)));
            child
        } else {
            let p = points[(kills % 5) as usize];
            let nth = if p == "step" {
                1 + rng.below(500)
            } else {
                1 + rng.below(4)
            };
            let _ = std::fs::remove_file(&marker);
            let mut child = sa_cmd(&out, steps, extra)
                .env("SA_FAULT_PAUSE_AT", format!("{p}:{nth}"))
                .env("SA_FAULT_MARKER", &marker)
                .spawn()
                .unwrap();
            let t = Instant::now();
            while !marker.exists() && child.try_wait().unwrap().is_none() {
                assert!(t.elapsed() < Duration::from_secs(120));
                std::thread::sleep(Duration::from_millis(5));
            }
            child
        };
        let finished = child.try_wait().unwrap().is_some();
        let _ = child.kill();
        let o = child.wait_with_output().unwrap();
        if finished && o.status.success() {
            break; // it ran to the end before the chosen point
        }
        // A kill between the two renames leaves no latest.ckpt: the next run falls back.
        fallbacks += stderr(&o).matches("falling back").count();
        kills += 1;
        // (A kill in the first process's first milliseconds may come before metrics.csv.)
        if out.join("metrics.csv").exists() {
            readable_by_the_report(&out);
        }
    }
    assert!(
        kills >= 20,
        "only {kills} kills before the run finished (seed {seed})"
    );
    assert!(
        fallbacks >= 1,
        "no kill between the renames was resumed from previous.ckpt"
    );
    eprintln!("{kills} kills, {fallbacks} resumes from previous.ckpt");
    let o = run(&out, steps, &["--resume"]);
    assert!(o.status.success(), "seed {seed}: {}", stderr(&o));
    readable_by_the_report(&out);
    assert_eq!(deterministic_metrics(&out), want, "seed {seed}");
    assert_eq!(status(&out)["state"], "finished");
}

/// A metrics file cut or deleted before the checkpoint's step: `--resume` names the file and
/// the missing steps and refuses, unless `--allow-metrics-gap`, which resumes and keeps the gap
/// in `status.json`. An intact run resumes as ever.
#[test]
fn a_metrics_gap_before_the_checkpoint_is_refused_unless_allowed() {
    let tmp = Tmp::new("gap");
    let cases: [(&str, fn(&Path)); 4] = [
        ("cut-csv", |d| {
            let bytes = std::fs::read(d.join("metrics.csv")).unwrap();
            std::fs::write(d.join("metrics.csv"), &bytes[..5000]).unwrap();
        }),
        ("no-csv", |d| {
            std::fs::remove_file(d.join("metrics.csv")).unwrap()
        }),
        ("no-jsonl", |d| {
            std::fs::remove_file(d.join("metrics.jsonl")).unwrap()
        }),
        ("no-events", |d| {
            for e in std::fs::read_dir(d).unwrap() {
                let p = e.unwrap().path();
                if p.to_string_lossy().contains("tfevents") {
                    std::fs::remove_file(p).unwrap();
                }
            }
        }),
    ];
    for (name, damage) in cases {
        let out = tmp.join(name);
        assert!(run(&out, 2048, &[]).status.success());
        damage(&out);
        let o = run(&out, 2560, &["--resume"]);
        let e = stderr(&o);
        assert!(!o.status.success(), "{name}: {e}");
        assert!(
            e.contains("the checkpoint is at step 2048") && e.contains("--allow-metrics-gap"),
            "{name}: {e}"
        );
        assert_eq!(
            status(&out)["state"],
            "finished",
            "{name}: the refusal wrote status"
        );
        let o = run(&out, 2560, &["--resume", "--allow-metrics-gap"]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let s = status(&out);
        assert_eq!(s["state"], "finished", "{name}");
        let gap = s["metrics_gap"].as_str().unwrap_or_default().to_owned();
        assert!(gap.contains("missing"), "{name}: {s}");
        // The gap stays on record through a later resume, which checks again and passes.
        assert!(run(&out, 3072, &["--resume"]).status.success(), "{name}");
        assert_eq!(status(&out)["metrics_gap"], gap.as_str(), "{name}");
    }
    let whole = tmp.join("whole");
    assert!(run(&whole, 2048, &[]).status.success());
    assert!(run(&whole, 2560, &["--resume"]).status.success());
    assert!(status(&whole).get("metrics_gap").is_none());
}

/// A run killed with `kill -9` leaves `status.json` at `running`; the next `sa train` on the
/// directory (which takes its lock, so no process trains there) records it as failed, naming
/// the dead process and how to continue, and `--resume` then finishes it.
#[test]
fn a_stale_running_status_reads_as_failed_to_the_next_run() {
    let tmp = Tmp::new("stale");
    let out = tmp.join("run");
    let marker = tmp.join("m");
    let mut child = start_paused(sa_cmd(&out, 2048, &[]), "metrics.flushed:3", &marker);
    child.kill().unwrap();
    let _ = child.wait();
    assert_eq!(status(&out)["state"], "running");
    let o = run(&out, 2048, &[]);
    assert!(!o.status.success());
    let s = status(&out);
    assert_eq!(s["state"], "failed", "{s}");
    let msg = s["message"].as_str().unwrap();
    assert!(
        msg.contains("ended without recording its end") && msg.contains("--resume"),
        "{s}"
    );
    assert!(run(&out, 2048, &["--resume"]).status.success());
    assert_eq!(status(&out)["state"], "finished");
}
