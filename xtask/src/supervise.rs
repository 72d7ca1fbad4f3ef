//! A local grid's `sa train` children, stopped cleanly with the grid.
//!
//! Each child runs in its own process group, so a terminal's Ctrl-C reaches the grid alone, and
//! the grid passes exactly one SIGTERM on to every running child (`sa` checkpoints at the end of
//! its iteration and exits `interrupted`; a second signal would make it exit at once). On Linux
//! a child also gets SIGTERM when the grid dies without cleaning up (`kill -9`), so no run is
//! left training unsupervised. A run directory still locked by an earlier child that is
//! stopping is waited for before the run starts again.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, anyhow, bail};

use crate::grid::{GridConfig, Progress, log_path, train_args};
use crate::runs::RunSpec;

/// How often a supervised child is polled.
const POLL: Duration = Duration::from_millis(100);

/// How one run of the grid ended.
pub(crate) enum RunEnd {
    /// Finished, after this many env steps in this invocation.
    Finished(u64),
    /// Stopped by the grid's signal, at its last checkpoint (resumable).
    Stopped,
}

/// SIGINT, SIGTERM or SIGHUP (a closed terminal or ssh connection) received by the grid (the
/// first one; a second one is the default action:
/// the grid exits at once and its children get SIGTERM from the kernel, see above).
pub struct Stop {
    flag: Arc<AtomicBool>,
}

impl Stop {
    /// Install the handlers.
    pub fn install() -> Result<Stop> {
        let flag = Arc::new(AtomicBool::new(false));
        let signals = [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ];
        for sig in signals {
            signal_hook::flag::register_conditional_default(sig, Arc::clone(&flag))
                .context("installing the grid's signal handlers")?;
            signal_hook::flag::register(sig, Arc::clone(&flag))
                .context("installing the grid's signal handlers")?;
        }
        Ok(Stop { flag })
    }

    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }
}

/// How a supervised child ended.
enum Ended {
    /// On its own.
    Exited(ExitStatus),
    /// After the grid passed a stop on to it.
    Stopped,
}

/// Start `cmd` in its own process group (and, on Linux, with SIGTERM as its parent-death
/// signal). The death signal follows the spawning *thread*: the caller waits for the child
/// ([`wait`]) before its thread ends, as the grid's workers do.
fn spawn(cmd: &mut Command) -> std::io::Result<Child> {
    use std::os::unix::process::CommandExt;
    cmd.process_group(0);
    #[cfg(target_os = "linux")]
    // SAFETY: `prctl` is async-signal-safe and touches only the new process.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.spawn()
}

/// Wait for `child`, passing one SIGTERM on to it once `stop` is requested.
fn wait(mut child: Child, stop: &Stop) -> std::io::Result<Ended> {
    let mut passed = false;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(if passed {
                Ended::Stopped
            } else {
                Ended::Exited(status)
            });
        }
        if stop.requested() && !passed {
            // SAFETY: kill(2) with a pid this process spawned and has not yet reaped.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
            }
            passed = true;
        }
        std::thread::sleep(POLL);
    }
}

/// Wait until no process holds `lock` (an `sa train` run directory's `.lock`): a child of an
/// earlier grid may still be writing its last checkpoint. `say` is called once if it waits.
/// `false` if the grid was asked to stop while waiting.
fn wait_for_lock(lock: &Path, stop: &Stop, say: impl FnOnce(&str)) -> Result<bool> {
    let Ok(file) = File::open(lock) else {
        return Ok(true); // a new run: nothing holds it
    };
    let mut say = Some(say);
    loop {
        match file.try_lock_shared() {
            Ok(()) => return Ok(true),
            Err(std::fs::TryLockError::WouldBlock) => {}
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("checking {}", lock.display()));
            }
        }
        if stop.requested() {
            return Ok(false);
        }
        if let Some(say) = say.take() {
            let holder = std::fs::read_to_string(lock).unwrap_or_default();
            say(&format!(
                "waiting for the `sa train` still holding {} (pid {}) to stop",
                lock.display(),
                holder.trim()
            ));
        }
        std::thread::sleep(POLL);
    }
}

/// Runs one training run of the grid to its end, or to its last checkpoint when the grid is
/// asked to stop.
pub(crate) fn run_one(
    cfg: &GridConfig,
    runs_dir: &Path,
    spec: &RunSpec,
    stop: &Stop,
    progress: &Progress,
) -> Result<RunEnd> {
    let name = spec.name();
    let run_dir = runs_dir.join(&name);
    // The step it resumes from: the last checkpoint's, which status.json records.
    let already = sa_run::Status::of_run(&run_dir)
        .map(|s| s.global_step)
        .unwrap_or(0);

    let lock = sa_run::RunPaths::new(&run_dir).lock();
    if !wait_for_lock(&lock, stop, |m| progress.line(m))? {
        return Ok(RunEnd::Stopped);
    }
    let mut cmd = Command::new(cfg.sa_bin);
    cmd.args(train_args(cfg, runs_dir, spec));
    cmd.env("RAYON_NUM_THREADS", "1").stdin(Stdio::null());

    let log = log_path(runs_dir, &name);
    let mut out = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log)
        .with_context(|| format!("cannot open the log {}", log.display()))?;
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    writeln!(out, "=== xtask: starting at unix time {now}: {cmd:?}")
        .with_context(|| format!("cannot write the log {}", log.display()))?;
    let err = out
        .try_clone()
        .with_context(|| format!("cannot reopen the log {}", log.display()))?;
    cmd.stdout(out).stderr(err);
    let child =
        spawn(&mut cmd).with_context(|| format!("cannot start {}", cfg.sa_bin.display()))?;
    let status = match wait(child, stop).context("waiting for `sa train`")? {
        Ended::Stopped => return Ok(RunEnd::Stopped),
        Ended::Exited(status) => status,
    };
    if !status.success() {
        bail!("`sa train` exited with {status}");
    }
    if !sa_run::is_finished(&run_dir) {
        return Err(anyhow!(
            "`sa train` exited successfully but {} does not say \"state\": \"finished\"",
            sa_run::RunPaths::new(&run_dir).status().display()
        ));
    }
    Ok(RunEnd::Finished(cfg.steps.saturating_sub(already)))
}
