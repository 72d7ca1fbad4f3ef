//! A run directory owned by one `sa train` process: its lock, `status.json`, and the rotation
//! of checkpoints (`latest.ckpt`, then `previous.ckpt`, `previous-2.ckpt`, ...).
//!
//! ```text
//! RUN/.lock                    held (flock) by the process writing RUN; holds its pid
//! RUN/config.toml              the resolved config
//! RUN/status.json              state (running | finished | failed | interrupted), step, message, pid
//! RUN/metrics.csv, .jsonl      the metrics (see metrics.rs)
//! RUN/checkpoints/latest.ckpt  the newest checkpoint; previous.ckpt the one before, ...
//! ```
//!
//! The names and the `status.json` schema are `sa-run`'s ([`sa_run::paths`], [`sa_run::Status`]).

use crate::checkpoint::{Checkpoint, write_atomic};
use crate::fault;
use anyhow::{Context, Result, bail};
use std::cell::Cell;
use std::fs::{File, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use sa_run::{RunPaths, Status};

/// The state `status.json` reports (defined with the file's schema in `sa-run`).
pub use sa_run::RunState;

/// A run directory, locked for this process while the value lives.
pub struct RunDir {
    root: PathBuf,
    _lock: File,
    /// The latest `(global_step, total_steps)`, for the final state.
    last: Cell<(u64, u64)>,
    /// Whether this process has started training here (set by the first `running` status):
    /// only then does an error mark the run `failed`.
    started: Cell<bool>,
    /// [`RunDir::record_metrics_gap`]'s, empty for none.
    metrics_gap: std::cell::RefCell<String>,
}

/// The checkpoint a run resumes from, and the files skipped on the way to it.
pub struct Resumable {
    pub checkpoint: Checkpoint,
    pub path: PathBuf,
    pub skipped: Vec<String>,
}

impl RunDir {
    /// Create `dir` (and `dir/checkpoints`) and take its lock; another live process holding it
    /// is an error naming that process. The lock goes with the process, even on `kill -9`.
    pub fn lock(dir: &Path) -> Result<Self> {
        let paths = RunPaths::new(dir);
        if let Err(e) = std::fs::create_dir_all(paths.checkpoints()) {
            // A file where the run needs a directory: name it, not the run directory.
            let checkpoints = paths.checkpoints();
            let blocking = [dir, checkpoints.as_path()]
                .into_iter()
                .find(|p| p.exists() && !p.is_dir());
            return Err(match blocking {
                Some(p) => anyhow::anyhow!(
                    "{} is a file where the run needs a directory: move it away, or pick another --out",
                    p.display()
                ),
                None => anyhow::Error::new(e)
                    .context(format!("creating run directory {}", dir.display())),
            });
        }
        let path = paths.lock();
        let mut file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                bail!(
                    "{} is in use by another `sa train` (pid {}); wait for it to end, stop it, or pass another --out",
                    dir.display(),
                    if holder.is_empty() { "unknown" } else { holder }
                );
            }
            Err(TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| write!(file, "{}", std::process::id()))
            .with_context(|| format!("writing {}", path.display()))?;
        // Holding the lock, no process trains here: a `running` status is a dead process's
        // (kill -9, out of memory, a disk too full to write its end). Say so before anything
        // else reads or resumes it.
        if let Some(st) = Status::of_run(dir).filter(|s| s.state == RunState::Running) {
            let ended = Status {
                state: RunState::Failed,
                message: format!(
                    "the `sa train` that trained here (pid {}) ended without recording its end \
                     (killed, or out of memory or disk) after its checkpoint of step {}; \
                     `sa train --resume` continues from it",
                    st.pid, st.global_step
                ),
                ..st
            };
            write_atomic(&paths.status(), ended.to_json().as_bytes())
                .with_context(|| format!("writing {}", paths.status().display()))?;
        }
        // Temp files of a process that died mid-write are never read: remove them.
        for stale in [
            sa_run::fs::tmp_path(&paths.latest()),
            sa_run::fs::tmp_path(&paths.status()),
        ] {
            let _ = std::fs::remove_file(stale);
        }
        Ok(Self {
            root: dir.to_path_buf(),
            _lock: file,
            last: Cell::new((0, 0)),
            started: Cell::new(false),
            metrics_gap: std::cell::RefCell::new(String::new()),
        })
    }

    pub fn path(&self) -> &Path {
        &self.root
    }

    /// `checkpoints/latest.ckpt`.
    pub fn latest(&self) -> PathBuf {
        RunPaths::new(&self.root).latest()
    }

    /// The `k`-th older checkpoint: `previous.ckpt` for 1, `previous-K.ckpt` above.
    pub fn previous(&self, k: u64) -> PathBuf {
        RunPaths::new(&self.root).previous(k)
    }

    /// Metrics rows this run goes on without (`--allow-metrics-gap`), kept in every
    /// `status.json` it writes from now on.
    pub fn record_metrics_gap(&self, gap: String) {
        *self.metrics_gap.borrow_mut() = gap;
    }

    /// Record the loop's step for the final state.
    pub fn at(&self, global_step: u64, total: u64) {
        self.last.set((global_step, total));
    }

    /// Write `status.json` atomically; `pid` lets a reader tell a dead run from a live one.
    pub fn status(
        &self,
        state: RunState,
        global_step: u64,
        total: u64,
        message: &str,
    ) -> Result<()> {
        self.last.set((global_step, total));
        if state == RunState::Running {
            self.started.set(true);
        }
        let updated = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let s = Status {
            global_step,
            message: message.to_owned(),
            metrics_gap: self.metrics_gap.borrow().clone(),
            pid: std::process::id(),
            state,
            total_steps: total,
            updated_unix: updated,
        };
        let path = RunPaths::new(&self.root).status();
        write_atomic(&path, s.to_json().as_bytes())
            .with_context(|| format!("writing {}", path.display()))
    }

    /// The final state after an error: `failed` (or `interrupted`) with the message, at the
    /// last step written. Best effort: the error that got us here is the one reported.
    pub fn finish_with(&self, state: RunState, message: &str) {
        if !self.started.get() {
            // Refused before training (a bad --resume): the run's own status stays as it was.
            return;
        }
        let (step, total) = self.last.get();
        if let Err(e) = self.status(state, step, total, message) {
            tracing::error!("could not record the run's final state: {e:#}");
        }
    }

    /// Save `ck` as `latest.ckpt`, first moving the current one to `previous.ckpt` (and so on,
    /// keeping `keep` older ones). Every step is a rename, so a crash at any point leaves the
    /// old latest or the new one, or (between the renames) only the older ones, which `--resume`
    /// falls back to.
    pub fn save_checkpoint(&self, ck: &Checkpoint, keep: u64) -> Result<()> {
        let latest = self.latest();
        let bytes = ck
            .to_bytes()
            .with_context(|| format!("serialising checkpoint {}", latest.display()))?;
        let tmp = latest.with_extension("ckpt.tmp");
        crate::checkpoint::write_durable(&tmp, &bytes)?;
        fault::point("checkpoint.written");
        let rename = |from: &Path, to: &Path| {
            std::fs::rename(from, to)
                .with_context(|| format!("renaming {} to {}", from.display(), to.display()))
        };
        if keep > 0 && latest.exists() {
            for k in (1..keep).rev() {
                let from = self.previous(k);
                if from.exists() {
                    rename(&from, &self.previous(k + 1))?;
                }
            }
            rename(&latest, &self.previous(1))?;
            fault::point("checkpoint.rotated");
        }
        if let Err(e) = rename(&tmp, &latest) {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        // Make the renames durable (power loss); a kill alone cannot undo them.
        if let Ok(d) = File::open(RunPaths::new(&self.root).checkpoints()) {
            let _ = d.sync_all();
        }
        Ok(())
    }

    /// The newest checkpoint that loads: `latest.ckpt`, else `previous.ckpt`, `previous-2.ckpt`,
    /// ... (with a warning for each one skipped, and the corrupt ones renamed `*.corrupt` so
    /// they are not rotated as good ones). `None` if there is none at all.
    pub fn resumable(&self) -> Result<Option<Resumable>> {
        // latest, previous, then every previous-K there is (a crash mid-rotation leaves gaps).
        let mut older: Vec<u64> = std::fs::read_dir(RunPaths::new(&self.root).checkpoints())
            .map(|d| {
                d.filter_map(|e| {
                    let name = e.ok()?.file_name().into_string().ok()?;
                    sa_run::paths::parse_previous_name(&name)
                })
                .collect()
            })
            .unwrap_or_default();
        older.sort_unstable();
        let mut candidates = vec![self.latest(), self.previous(1)];
        candidates.extend(
            older
                .into_iter()
                .filter(|k| *k > 1)
                .map(|k| self.previous(k)),
        );
        let mut skipped = Vec::new();
        for path in candidates {
            if !path.exists() {
                skipped.push(format!("{}: missing", path.display()));
                continue;
            }
            match Checkpoint::load(&path) {
                Ok(checkpoint) => {
                    for s in &skipped {
                        tracing::warn!("--resume: skipped {s}");
                    }
                    if !skipped.is_empty() {
                        tracing::warn!("--resume: falling back to {}", path.display());
                    }
                    return Ok(Some(Resumable {
                        checkpoint,
                        path,
                        skipped,
                    }));
                }
                Err(e @ crate::checkpoint::CheckpointError::Io { .. }) => {
                    skipped.push(e.to_string());
                }
                Err(e) => {
                    let aside = path.with_extension("ckpt.corrupt");
                    let _ = std::fs::rename(&path, &aside);
                    skipped.push(format!("{e} (moved to {})", aside.display()));
                }
            }
        }
        if skipped.iter().all(|s| s.ends_with(": missing")) {
            // Never checkpointed: nothing to resume (the caller decides whether that is fine).
            return Ok(None);
        }
        bail!(
            "--resume: no usable checkpoint in {}: {}; retrain with another --out",
            self.root.display(),
            skipped.join("; ")
        )
    }
}
