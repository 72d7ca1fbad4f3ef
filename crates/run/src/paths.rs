//! The files of a run directory, one name each.
//!
//! ```text
//! RUN/.lock                    held (flock) by the process writing RUN; holds its pid
//! RUN/config.toml              the resolved config, after a comment header (CONFIG_HEADER)
//! RUN/status.json              state (running | finished | failed | interrupted), step, message, pid
//! RUN/metrics.csv              long format: global_step,metric,value
//! RUN/metrics.jsonl            one JSON object per event
//! RUN/checkpoints/latest.ckpt  the newest checkpoint; previous.ckpt the one before, then
//!                              previous-2.ckpt, ...
//! OUT/skills.json              the skill analysis `sa analyze --out OUT` writes
//! ```

use std::path::{Path, PathBuf};

/// The lock file of a run directory.
pub const LOCK: &str = ".lock";
/// The resolved config.
pub const CONFIG_TOML: &str = "config.toml";
/// The run's state ([`crate::Status`]).
pub const STATUS_JSON: &str = "status.json";
/// The metrics, long format.
pub const METRICS_CSV: &str = "metrics.csv";
/// The metrics, one JSON object per event.
pub const METRICS_JSONL: &str = "metrics.jsonl";
/// The checkpoints' directory.
pub const CHECKPOINTS: &str = "checkpoints";
/// The newest checkpoint, in [`CHECKPOINTS`].
pub const LATEST_CKPT: &str = "latest.ckpt";
/// The skill analysis ([`crate::SkillAnalysis`]).
pub const SKILLS_JSON: &str = "skills.json";

/// The paths of one run directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunPaths {
    root: PathBuf,
}

impl RunPaths {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn lock(&self) -> PathBuf {
        self.root.join(LOCK)
    }

    pub fn config(&self) -> PathBuf {
        self.root.join(CONFIG_TOML)
    }

    pub fn status(&self) -> PathBuf {
        self.root.join(STATUS_JSON)
    }

    pub fn metrics_csv(&self) -> PathBuf {
        self.root.join(METRICS_CSV)
    }

    pub fn metrics_jsonl(&self) -> PathBuf {
        self.root.join(METRICS_JSONL)
    }

    pub fn checkpoints(&self) -> PathBuf {
        self.root.join(CHECKPOINTS)
    }

    /// `checkpoints/latest.ckpt`.
    pub fn latest(&self) -> PathBuf {
        self.checkpoints().join(LATEST_CKPT)
    }

    /// The `k`-th older checkpoint: `previous.ckpt` for 1, `previous-K.ckpt` above.
    pub fn previous(&self, k: u64) -> PathBuf {
        self.checkpoints().join(previous_name(k))
    }
}

/// The file name of the `k`-th older checkpoint: `previous.ckpt` for 1, `previous-K.ckpt` above.
pub fn previous_name(k: u64) -> String {
    if k == 1 {
        "previous.ckpt".to_string()
    } else {
        format!("previous-{k}.ckpt")
    }
}

/// The `K` of a `previous-K.ckpt` file name.
pub fn parse_previous_name(name: &str) -> Option<u64> {
    name.strip_prefix("previous-")?
        .strip_suffix(".ckpt")?
        .parse()
        .ok()
}

/// A run directory's `RUN/checkpoints/latest.ckpt` -> `RUN`.
pub fn run_of_checkpoint(checkpoint: &Path) -> Option<&Path> {
    checkpoint.parent().and_then(Path::parent)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_names_of_a_run_directory() {
        let run = RunPaths::new("/r");
        assert_eq!(run.latest(), Path::new("/r/checkpoints/latest.ckpt"));
        assert_eq!(run.previous(1), Path::new("/r/checkpoints/previous.ckpt"));
        assert_eq!(run.previous(3), Path::new("/r/checkpoints/previous-3.ckpt"));
        assert_eq!(parse_previous_name("previous-3.ckpt"), Some(3));
        assert_eq!(parse_previous_name("previous.ckpt"), None);
        assert_eq!(run_of_checkpoint(&run.latest()), Some(Path::new("/r")));
        assert_eq!(run.status(), Path::new("/r/status.json"));
    }
}
