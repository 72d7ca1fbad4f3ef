//! `status.json`: what state a run is in, written by `sa train` (atomically, at every
//! checkpoint and on every exit), read by the grid runners and the report.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// The state `status.json` reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    /// Training (or killed with `kill -9`: check [`Status::pid`]).
    Running,
    Finished,
    /// Stopped by an error, named in [`Status::message`].
    Failed,
    /// Stopped by a signal, with a checkpoint at [`Status::global_step`].
    Interrupted,
}

impl RunState {
    pub fn as_str(self) -> &'static str {
        match self {
            RunState::Running => "running",
            RunState::Finished => "finished",
            RunState::Failed => "failed",
            RunState::Interrupted => "interrupted",
        }
    }
}

impl std::fmt::Display for RunState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `status.json`. The fields are in the order `sa train` has always written them (sorted), and
/// all but `state` may be missing when read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Status {
    /// Environment steps so far (of the last checkpoint, once the run has ended).
    #[serde(default)]
    pub global_step: u64,
    /// The error of a failed run, the signal of an interrupted one; empty otherwise.
    #[serde(default)]
    pub message: String,
    /// Metrics rows a resume went on without (`--allow-metrics-gap`): which file, which steps.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub metrics_gap: String,
    /// The process that wrote the file, to tell a dead run from a live one.
    #[serde(default)]
    pub pid: u32,
    pub state: RunState,
    /// The run's step budget.
    #[serde(default)]
    pub total_steps: u64,
    /// When the file was written, in seconds since the Unix epoch.
    #[serde(default)]
    pub updated_unix: u64,
}

/// Why a `status.json` cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum StatusError {
    #[error("cannot read {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path} is not a run's status file: {error}")]
    Malformed {
        path: String,
        error: serde_json::Error,
    },
}

impl Status {
    /// The JSON text `sa train` writes.
    pub fn to_json(&self) -> String {
        // Plain fields only: serialising cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Reads `path` (a run's `status.json`).
    pub fn read(path: &Path) -> Result<Status, StatusError> {
        let text = std::fs::read_to_string(path).map_err(|error| StatusError::Io {
            path: path.display().to_string(),
            error,
        })?;
        serde_json::from_str(&text).map_err(|error| StatusError::Malformed {
            path: path.display().to_string(),
            error,
        })
    }

    /// The status of the run in `run_dir`, or `None` when there is none that can be read.
    pub fn of_run(run_dir: &Path) -> Option<Status> {
        Status::read(&crate::RunPaths::new(run_dir).status()).ok()
    }
}

/// Whether the run in `run_dir` is finished (a missing or unreadable status is "not finished").
pub fn is_finished(run_dir: &Path) -> bool {
    Status::of_run(run_dir).is_some_and(|s| s.state == RunState::Finished)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_json_keeps_its_format_and_reads_partial_files() {
        let s = Status {
            global_step: 2048,
            message: String::new(),
            metrics_gap: String::new(),
            pid: 7,
            state: RunState::Finished,
            total_steps: 4096,
            updated_unix: 1,
        };
        // The bytes `sa train` wrote before this type existed (serde_json::json!, keys sorted).
        let old = serde_json::json!({
            "state": "finished", "global_step": 2048, "total_steps": 4096,
            "message": "", "pid": 7, "updated_unix": 1,
        })
        .to_string();
        assert_eq!(s.to_json(), old);
        let back: Status = serde_json::from_str(&old).unwrap();
        assert_eq!(back, s);
        let partial: Status = serde_json::from_str(r#"{"state":"running"}"#).unwrap();
        assert_eq!((partial.state, partial.global_step), (RunState::Running, 0));
        assert!(serde_json::from_str::<Status>(r#"{"state":"done"}"#).is_err());
        for st in [RunState::Running, RunState::Failed, RunState::Interrupted] {
            assert_eq!(serde_json::to_string(&st).unwrap(), format!("\"{st}\""));
        }
    }
}
