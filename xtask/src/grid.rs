//! Running the grid of training runs as child processes, `jobs` at a time,
//! and keeping `manifest.json` up to date.

use std::collections::VecDeque;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::estimate;
use crate::fsutil::tail;
pub use crate::progress::Progress;
use crate::runs::{self, RunSpec};
use crate::supervise::{RunEnd, Stop, run_one};
use sa_run::write_atomic;

/// Lines of a failed run's log shown on the terminal.
pub const LOG_TAIL_LINES: usize = 20;
/// How often the progress is refreshed.
pub const TICK: Duration = Duration::from_millis(1000);
/// How often a progress line is printed when stderr is not a terminal (logs, CI).
pub const LINE_EVERY: Duration = Duration::from_secs(60);

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    Pending,
    Running,
    Finished,
    Failed,
}

#[derive(Debug, Serialize)]
pub struct ManifestEntry {
    pub name: String,
    pub algo: String,
    /// The variant's label (absent for a plain run).
    #[serde(skip_serializing_if = "String::is_empty")]
    pub label: String,
    pub env: String,
    pub seed: u64,
    pub state: RunState,
    /// Environment steps of the run so far (from its `status.json`, updated while it runs).
    pub global_step: u64,
}

#[derive(Debug, Serialize)]
struct Manifest<'a> {
    scale: &'a str,
    steps: u64,
    runs: &'a [ManifestEntry],
}

/// What the grid needs to know.
pub struct GridConfig<'a> {
    pub sa_bin: &'a Path,
    pub scale: &'a str,
    pub steps: u64,
    pub jobs: usize,
    pub out_dir: &'a Path,
    /// `--set KEY=VALUE` for every run (from the preset).
    pub sets: &'a [String],
    /// More `--set`s for some runs (their variant's), by run name.
    pub run_sets: &'a std::collections::BTreeMap<String, Vec<String>>,
    /// Env-steps/s measured on this machine: the order of the runs and the dry run's estimate.
    pub rates: &'a estimate::Rates,
}

impl GridConfig<'_> {
    /// Every `--set` of the run `name`: the grid's, then its variant's.
    pub fn sets_of(&self, name: &str) -> Vec<String> {
        let mut sets = self.sets.to_vec();
        sets.extend(self.run_sets.get(name).into_iter().flatten().cloned());
        sets
    }
}

/// The result of running the grid.
#[derive(Debug)]
pub struct GridOutcome {
    pub wall_time: Duration,
    /// Environment steps this invocation trained: each run's progress up to its last
    /// checkpoint, less what it had before.
    pub env_steps: u64,
    /// Runs that were finished before this invocation.
    pub skipped: usize,
    /// Names of runs that failed.
    pub failed: Vec<String>,
    /// Runs whose state is finished now.
    pub finished: Vec<RunSpec>,
    /// Wall time and env steps of every invocation on this output directory together.
    pub total: GridTiming,
}

/// `DIR/timing.json`: the grid's wall time and the env steps its invocations trained, summed over
/// the invocations that ran something (a grid interrupted and resumed counts both parts, each
/// step once), updated as runs reach checkpoints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GridTiming {
    pub wall_time_s: f64,
    pub env_steps: u64,
    pub invocations: u64,
}

pub fn timing_path(out_dir: &Path) -> PathBuf {
    out_dir.join("timing.json")
}

/// The recorded timing of the grid in `out_dir`, if any.
pub fn read_timing(out_dir: &Path) -> Option<GridTiming> {
    serde_json::from_str(&fs::read_to_string(timing_path(out_dir)).ok()?).ok()
}

pub fn write_timing(out_dir: &Path, timing: &GridTiming) -> Result<()> {
    let json = serde_json::to_string_pretty(timing).context("cannot serialise the timing")?;
    Ok(write_atomic(&timing_path(out_dir), json.as_bytes())?)
}

pub fn runs_dir(out_dir: &Path) -> PathBuf {
    out_dir.join("runs")
}

enum Event {
    Started(usize),
    Done(usize, Result<RunEnd>, Duration),
}

/// An exclusive claim on an output directory: `DIR/.reproduce.lock` holding our pid, removed
/// when dropped. A lock left by a process that no longer runs (killed) is taken over.
struct OutLock(PathBuf);

impl OutLock {
    fn take(out_dir: &Path) -> Result<OutLock> {
        let path = out_dir.join(".reproduce.lock");
        if let Ok(text) = fs::read_to_string(&path)
            && let Ok(pid) = text.trim().parse::<u32>()
            && pid != std::process::id()
        {
            let cmdline = fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            if String::from_utf8_lossy(&cmdline).contains("xtask") {
                bail!(
                    "another reproduce-paper (pid {pid}) is using {}; wait for it to finish, or \
                     pass another --out",
                    out_dir.display()
                );
            }
        }
        write_atomic(&path, std::process::id().to_string().as_bytes())?;
        Ok(OutLock(path))
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.0);
    }
}

/// A grid ready to run: its output directory's lock, the runs' states, and what is left to do.
pub struct Prepared {
    _lock: OutLock,
    pub runs_dir: PathBuf,
    pub entries: Vec<ManifestEntry>,
    /// Indices of the runs that are not finished.
    pub todo: VecDeque<usize>,
    pub skipped: usize,
    /// Each run's step before this invocation.
    pub start_steps: Vec<u64>,
    pub manifest_path: PathBuf,
}

/// Lock the output directory, refuse runs whose settings contradict the grid's (before anything
/// runs or is submitted), and find the runs that are not finished.
pub fn prepare(cfg: &GridConfig, specs: &[RunSpec]) -> Result<Prepared> {
    let runs_dir = runs_dir(cfg.out_dir);
    fs::create_dir_all(&runs_dir)
        .with_context(|| format!("cannot create {}", runs_dir.display()))?;
    let lock = OutLock::take(cfg.out_dir)?;

    for s in specs {
        let dir = runs_dir.join(s.name());
        // A run is resumed with its own config: refuse a grid whose settings contradict it.
        let sets = cfg.sets_of(&s.name());
        if let Some(have) = runs::config_mismatch(&dir, &sets) {
            bail!(
                "{} was trained with {have}, which this grid's settings ({}) contradict; \
                 pass another --out, or run it with the settings it was started with",
                dir.display(),
                sets.join(" ")
            );
        }
        if let Some(total) = sa_run::Status::of_run(&dir).map(|s| s.total_steps)
            && total > cfg.steps
        {
            bail!(
                "{} was trained for {total} steps, more than the {} asked for now; \
                 re-run with --steps {total}, or pass another --out",
                dir.display(),
                cfg.steps
            );
        }
    }
    let entries: Vec<ManifestEntry> = specs
        .iter()
        .map(|s| {
            let name = s.name();
            let dir = runs_dir.join(&name);
            // A run finished with a smaller budget is continued to the new one (`--resume`).
            let state = if finished_at(&dir, cfg.steps) {
                RunState::Finished
            } else {
                RunState::Pending
            };
            let global_step = sa_run::Status::of_run(&runs_dir.join(&name))
                .map(|s| s.global_step)
                .unwrap_or(0);
            ManifestEntry {
                name,
                algo: s.algo.clone(),
                label: s.label.clone(),
                env: s.env.clone(),
                seed: s.seed,
                state,
                global_step,
            }
        })
        .collect();
    let mut todo: Vec<usize> = (0..specs.len())
        .filter(|&i| entries[i].state == RunState::Pending)
        .collect();
    // The longest runs first (by the rates measured here), so that the last hour is not one
    // lone long run.
    let left: Vec<u64> = entries
        .iter()
        .map(|e| cfg.steps.saturating_sub(e.global_step))
        .collect();
    estimate::longest_first(&mut todo, &estimate::seconds(specs, &left, cfg.rates));
    let todo = VecDeque::from(todo);
    let skipped = specs.len() - todo.len();
    if skipped > 0 {
        eprintln!(
            "{skipped} of {} runs already finished; skipping them",
            specs.len()
        );
    }
    let manifest_path = cfg.out_dir.join("manifest.json");
    write_manifest(&manifest_path, cfg, &entries)?;
    let start_steps = entries.iter().map(|e| e.global_step).collect();
    Ok(Prepared {
        _lock: lock,
        runs_dir,
        entries,
        todo,
        skipped,
        start_steps,
        manifest_path,
    })
}

/// Whether the run in `dir` finished with exactly `steps`.
pub fn finished_at(dir: &Path, steps: u64) -> bool {
    sa_run::is_finished(dir) && sa_run::Status::of_run(dir).map(|s| s.total_steps) == Some(steps)
}

/// The `sa train` arguments of one run of the grid. `--resume` is always passed: on a new run
/// directory it starts the run, on an existing one it continues it from its checkpoint.
pub fn train_args(cfg: &GridConfig, runs_dir: &Path, spec: &RunSpec) -> Vec<String> {
    let mut args: Vec<String> = ["train", "--algo", &spec.algo, "--env", &spec.env]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(["--steps".into(), cfg.steps.to_string()]);
    args.extend(["--seed".into(), spec.seed.to_string()]);
    args.extend([
        "--out".into(),
        runs_dir.join(spec.name()).display().to_string(),
    ]);
    for kv in cfg.sets_of(&spec.name()) {
        args.extend(["--set".into(), kv]);
    }
    args.push("--resume".into());
    args
}

/// Runs every run of `specs` that is not finished yet, `cfg.jobs` at a time.
pub fn run_grid(cfg: &GridConfig, specs: &[RunSpec]) -> Result<GridOutcome> {
    let Prepared {
        _lock,
        runs_dir,
        mut entries,
        todo,
        skipped,
        start_steps,
        manifest_path,
    } = prepare(cfg, specs)?;

    let total = todo.len();
    // Steps this invocation has to run: what each pending run lacks.
    let mut todo_steps: u64 = todo
        .iter()
        .map(|&i| cfg.steps.saturating_sub(start_steps[i]))
        .sum();
    let progress = Progress::new(total as u64);
    let start = Instant::now();
    let before = read_timing(cfg.out_dir).unwrap_or_default();
    let timing_now = |env_steps: u64| GridTiming {
        wall_time_s: before.wall_time_s + start.elapsed().as_secs_f64(),
        env_steps: before.env_steps + env_steps,
        invocations: before.invocations + 1,
    };
    // What this invocation trained: each run's progress from where it started, up to its last
    // checkpoint (a run stopped by a signal counts what its checkpoint holds; the invocation
    // that resumes it counts the rest, so every step is counted once).
    let trained = |entries: &[ManifestEntry]| -> u64 {
        entries
            .iter()
            .zip(&start_steps)
            .map(|(e, &s0)| e.global_step.saturating_sub(s0))
            .sum()
    };
    let mut failed = Vec::new();
    let mut manifest_error: Option<anyhow::Error> = None;
    let mut last_line = Instant::now();

    let stop = Stop::install()?;
    let mut stopping = false;
    let queue = Mutex::new(todo);
    let (tx, rx) = mpsc::channel::<Event>();
    std::thread::scope(|scope| {
        for _ in 0..cfg.jobs.min(total) {
            let tx = tx.clone();
            let queue = &queue;
            let runs_dir = &runs_dir;
            let (stop, progress) = (&stop, &progress);
            scope.spawn(move || {
                loop {
                    if stop.requested() {
                        break;
                    }
                    let next = queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front();
                    let Some(i) = next else { break };
                    if tx.send(Event::Started(i)).is_err() {
                        break;
                    }
                    let t0 = Instant::now();
                    let result = run_one(cfg, runs_dir, &specs[i], stop, progress);
                    if tx.send(Event::Done(i, result, t0.elapsed())).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);

        let mut done = 0;
        loop {
            let event = match rx.recv_timeout(TICK) {
                Ok(event) => Some(event),
                Err(mpsc::RecvTimeoutError::Timeout) => None,
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            };
            if stop.requested() && !stopping {
                stopping = true;
                progress.line(
                    "stopping: the signal goes on to the running runs, which checkpoint and exit; \
                     no new run starts (a second signal stops the grid at once)",
                );
            }
            match event {
                None => {}
                Some(Event::Started(i)) => {
                    entries[i].state = RunState::Running;
                    if let Err(e) = write_manifest(&manifest_path, cfg, &entries) {
                        manifest_error.get_or_insert(e);
                    }
                }
                Some(Event::Done(i, result, took)) => {
                    done += 1;
                    let name = entries[i].name.clone();
                    match result {
                        Ok(RunEnd::Stopped) => {
                            entries[i].state = RunState::Pending;
                            let at = sa_run::Status::of_run(&runs_dir.join(&name))
                                .map_or(0, |s| s.global_step);
                            entries[i].global_step = at;
                            progress.line(&format!(
                                "[{done}/{total}] stopped {name} at its checkpoint of step {at}"
                            ));
                        }
                        Ok(RunEnd::Finished(steps)) => {
                            entries[i].state = RunState::Finished;
                            entries[i].global_step = cfg.steps.max(entries[i].global_step);
                            let rate = steps as f64 / took.as_secs_f64().max(1e-9);
                            progress.line(&format!(
                                "[{done}/{total}] finished {name} in {:.1} s ({rate:.0} env-steps/s)",
                                took.as_secs_f64()
                            ));
                        }
                        Err(e) => {
                            entries[i].state = RunState::Failed;
                            // What the failed run did not do is no longer to do.
                            let reached = entries[i].global_step.max(start_steps[i]);
                            todo_steps -= cfg.steps.saturating_sub(reached).min(todo_steps);
                            let log = log_path(&runs_dir, &name);
                            progress.line(&format!(
                                "[{done}/{total}] FAILED {name}: {e:#}\n--- last {LOG_TAIL_LINES} lines of {} ---\n{}\n---",
                                log.display(),
                                tail(&log, LOG_TAIL_LINES)
                            ));
                            failed.push(name);
                        }
                    }
                    progress.inc();
                    if let Err(e) = write_manifest(&manifest_path, cfg, &entries)
                        .and_then(|()| write_timing(cfg.out_dir, &timing_now(trained(&entries))))
                    {
                        manifest_error.get_or_insert(e);
                    }
                }
            }
            // Live progress: the running runs' steps from their status files (and into the
            // manifest when they moved).
            let mut moved = false;
            for e in entries.iter_mut().filter(|e| e.state == RunState::Running) {
                if let Some(step) =
                    sa_run::Status::of_run(&runs_dir.join(&e.name)).map(|s| s.global_step)
                    && step != e.global_step
                {
                    e.global_step = step;
                    moved = true;
                }
            }
            if moved
                && let Err(e) = write_manifest(&manifest_path, cfg, &entries)
                    .and_then(|()| write_timing(cfg.out_dir, &timing_now(trained(&entries))))
            {
                manifest_error.get_or_insert(e);
            }
            let steps_now = trained(&entries);
            let running: Vec<&str> = entries
                .iter()
                .filter(|e| e.state == RunState::Running)
                .map(|e| e.name.as_str())
                .collect();
            let status = progress_text(steps_now, todo_steps, start.elapsed(), &running);
            progress.message(&status);
            if !progress.is_bar() && last_line.elapsed() >= LINE_EVERY {
                progress.line(&format!("[{done}/{total}] {status}"));
                last_line = Instant::now();
            }
        }
    });
    progress.finish();
    if let Some(e) = manifest_error {
        return Err(e);
    }
    let env_steps = trained(&entries);
    if stopping {
        write_manifest(&manifest_path, cfg, &entries)?;
        write_timing(cfg.out_dir, &timing_now(env_steps))?;
        let left = entries
            .iter()
            .filter(|e| e.state != RunState::Finished)
            .count();
        bail!(
            "stopped by a signal: {left} run(s) not finished, each at its last checkpoint; run the \
             same command again to resume"
        );
    }

    let total_timing = if total > 0 {
        let t = timing_now(env_steps);
        write_timing(cfg.out_dir, &t)?;
        t
    } else {
        before
    };
    Ok(GridOutcome {
        wall_time: start.elapsed(),
        env_steps,
        skipped,
        failed,
        finished: finished_specs(specs, &entries),
        total: total_timing,
    })
}

/// The runs whose entry is finished.
pub fn finished_specs(specs: &[RunSpec], entries: &[ManifestEntry]) -> Vec<RunSpec> {
    specs
        .iter()
        .zip(entries)
        .filter(|(_, e)| e.state == RunState::Finished)
        .map(|(s, _)| s.clone())
        .collect()
}

pub fn log_path(runs_dir: &Path, name: &str) -> PathBuf {
    runs_dir.join(format!("{name}.log"))
}

pub fn write_manifest(path: &Path, cfg: &GridConfig, entries: &[ManifestEntry]) -> Result<()> {
    let manifest = Manifest {
        scale: cfg.scale,
        steps: cfg.steps,
        runs: entries,
    };
    let json = serde_json::to_string_pretty(&manifest).context("cannot serialise the manifest")?;
    Ok(write_atomic(path, json.as_bytes())?)
}

/// "12,345 env-steps/s, ETA 3m 20s, running: a, b".
pub fn progress_text(done: u64, todo: u64, elapsed: Duration, running: &[&str]) -> String {
    let secs = elapsed.as_secs_f64();
    let rate = if secs > 0.0 { done as f64 / secs } else { 0.0 };
    let eta = if rate > 0.0 && done > 0 {
        sa_report::report::format_duration(todo.saturating_sub(done) as f64 / rate)
    } else {
        "?".to_owned()
    };
    format!(
        "{rate:.0} env-steps/s, {done}/{todo} steps, ETA {eta}; running: {}",
        if running.is_empty() {
            "-".to_owned()
        } else {
            running.join(", ")
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

    #[cfg(target_os = "linux")]
    #[test]
    fn out_lock_refuses_a_live_grid_and_takes_over_a_dead_one() {
        let dir = std::env::temp_dir().join(format!("xtask-lock-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let lock = dir.join(".reproduce.lock");
        // A live process that looks like another xtask.
        let mut other = Command::new("sh")
            .args(["-c", "sleep 30; true", "xtask-reproduce-paper"])
            .spawn()
            .unwrap();
        // Wait until the child has exec'd (its cmdline is empty or the parent's until then).
        let cmdline = format!("/proc/{}/cmdline", other.id());
        let deadline = Instant::now() + Duration::from_secs(10);
        while !String::from_utf8_lossy(&fs::read(&cmdline).unwrap_or_default())
            .contains("xtask-reproduce-paper")
        {
            assert!(Instant::now() < deadline, "the child never started");
            std::thread::sleep(Duration::from_millis(5));
        }
        fs::write(&lock, other.id().to_string()).unwrap();
        let err = OutLock::take(&dir).err().expect("a live lock is refused");
        assert!(err.to_string().contains("another reproduce-paper"), "{err}");
        let _ = other.kill();
        let _ = other.wait();
        // Its process is gone now: the lock is stale and taken over, then released.
        let taken = OutLock::take(&dir).unwrap();
        assert_eq!(
            fs::read_to_string(&lock).unwrap(),
            std::process::id().to_string()
        );
        drop(taken);
        assert!(!lock.exists());
        let _ = fs::remove_dir_all(&dir);
    }
}
