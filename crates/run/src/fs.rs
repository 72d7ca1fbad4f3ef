//! Writing files so that a reader never sees half of one.

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A file that could not be written (the message names the file).
#[derive(Debug, thiserror::Error)]
#[error("cannot {what}: {error}")]
pub struct WriteError {
    /// What failed: `write PATH` or `rename TMP to PATH`.
    pub what: String,
    pub error: std::io::Error,
}

impl WriteError {
    /// The error's kind (a full disk, a missing directory, ...).
    pub fn kind(&self) -> std::io::ErrorKind {
        self.error.kind()
    }
}

impl From<WriteError> for std::io::Error {
    fn from(e: WriteError) -> Self {
        std::io::Error::new(e.kind(), e.to_string())
    }
}

/// `PATH.tmp` for `PATH`: the temporary sibling [`write_atomic`] writes first.
pub fn tmp_path(path: &Path) -> PathBuf {
    let mut tmp: OsString = path.as_os_str().to_owned();
    tmp.push(".tmp");
    PathBuf::from(tmp)
}

/// Writes `bytes` to `path` and fsyncs it; a failed write removes the partial file.
pub fn write_durable(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let result = (|| {
        let mut f = std::fs::File::create(path)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    result.map_err(|error| {
        let _ = std::fs::remove_file(path);
        WriteError {
            what: format!("write {}", path.display()),
            error,
        }
    })
}

/// Writes `bytes` to `PATH.tmp` (fsynced), then renames it onto `path`, so a reader sees the
/// old file or the new one, never a partial one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let tmp = tmp_path(path);
    write_durable(&tmp, bytes)?;
    std::fs::rename(&tmp, path).map_err(|error| {
        let _ = std::fs::remove_file(&tmp);
        WriteError {
            what: format!("rename {} to {}", tmp.display(), path.display()),
            error,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_writes_replace_the_file_and_leave_no_temporary() {
        let dir = std::env::temp_dir().join(format!("sa-run-fs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("status.json");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert_eq!(tmp_path(&path), dir.join("status.json.tmp"));
        assert!(!tmp_path(&path).exists());
        let err = write_atomic(&dir.join("missing/x.json"), b"").unwrap_err();
        assert!(err.to_string().contains("missing/x.json.tmp"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
