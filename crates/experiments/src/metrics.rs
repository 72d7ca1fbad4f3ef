//! `metrics.csv` (long format: `global_step,metric,value`) and `metrics.jsonl` (one object per
//! event), with CleanRL's metric names.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

pub struct MetricsWriter {
    csv: BufWriter<File>,
    jsonl: BufWriter<File>,
}

impl MetricsWriter {
    /// Open (create or append to) the two files in `dir`.
    pub fn open(dir: &Path) -> std::io::Result<Self> {
        let csv_path = dir.join("metrics.csv");
        let fresh = !csv_path.exists();
        let open = |p: PathBuf| OpenOptions::new().create(true).append(true).open(p);
        let mut csv = BufWriter::new(open(csv_path)?);
        if fresh {
            writeln!(csv, "global_step,metric,value")?;
        }
        let jsonl = BufWriter::new(open(dir.join("metrics.jsonl"))?);
        Ok(Self { csv, jsonl })
    }

    /// One event: several named values at one global step.
    pub fn write(&mut self, global_step: u64, values: &[(String, f64)]) -> std::io::Result<()> {
        let mut obj = serde_json::Map::new();
        obj.insert("global_step".into(), global_step.into());
        for (k, v) in values {
            writeln!(self.csv, "{global_step},{k},{v}")?;
            obj.insert(
                k.clone(),
                serde_json::Number::from_f64(*v).map_or(serde_json::Value::Null, Into::into),
            );
        }
        writeln!(self.jsonl, "{}", serde_json::Value::Object(obj))?;
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.csv.flush()?;
        self.jsonl.flush()
    }
}

/// Drop every line logged after `global_step` (a resumed run re-does that work).
pub fn truncate_after(dir: &Path, global_step: u64) -> std::io::Result<()> {
    let keep = |path: &Path, step_of: &dyn Fn(&str) -> Option<u64>| -> std::io::Result<()> {
        if !path.exists() {
            return Ok(());
        }
        let mut out = String::new();
        for (i, line) in BufReader::new(File::open(path)?).lines().enumerate() {
            let line = line?;
            let is_header = i == 0 && line.starts_with("global_step,");
            if is_header || step_of(&line).is_some_and(|s| s <= global_step) {
                out.push_str(&line);
                out.push('\n');
            }
        }
        crate::checkpoint::write_atomic(path, out.as_bytes())
    };
    keep(&dir.join("metrics.csv"), &|l| {
        l.split(',').next().and_then(|s| s.parse().ok())
    })?;
    keep(&dir.join("metrics.jsonl"), &|l| {
        serde_json::from_str::<serde_json::Value>(l)
            .ok()
            .and_then(|v| v.get("global_step").and_then(|s| s.as_u64()))
    })
}
