//! What the `sa` process tests share: temp directories that clean up, the binary, and metrics
//! without their timing rows.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Output;

/// A temp directory removed when the test ends (a full disk once broke CI).
pub struct Tmp(pub PathBuf);

impl Tmp {
    pub fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("sa-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }

    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl std::ops::Deref for Tmp {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Tmp {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Run `sa` with `args` (one thread, as the grids run it).
pub fn sa(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_sa"))
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("run sa")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// metrics.csv without the timing rows (charts/SPS, perf/*), which differ run to run.
pub fn deterministic_metrics(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.contains(",charts/SPS,") && !l.contains(",perf/"))
        .collect::<Vec<_>>()
        .join("\n")
}
