//! `metrics.csv` (long format: `global_step,metric,value`), `metrics.jsonl` (one object per
//! event) and a TensorBoard event file (`events.out.tfevents.*.sa`, see `tensorboard.rs`), with
//! CleanRL's metric names, at the same steps.
//!
//! The files only ever hold whole lines (records): a failed write (a full disk) cuts them back to the
//! last flush, and a resumed run drops a half-written last line (a kill mid-write).

use crate::tensorboard as tb;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

pub const CSV_HEADER: &str = "global_step,metric,value";

/// One metrics file: lines are buffered here and written on `flush`, so the file only ever
/// grows by whole flushes; a failed write is cut back to the last one.
struct Sink {
    path: PathBuf,
    file: File,
    buf: Vec<u8>,
    /// The file's length after the last successful flush: whole lines only.
    committed: u64,
}

impl Sink {
    fn open(path: PathBuf) -> std::io::Result<Self> {
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| named(&path, "open", e))?;
        let committed = file.metadata().map_err(|e| named(&path, "read", e))?.len();
        Ok(Self {
            file,
            buf: Vec::new(),
            path,
            committed,
        })
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        match self.file.write_all(&self.buf) {
            Ok(()) => {
                self.committed += self.buf.len() as u64;
                self.buf.clear();
                Ok(())
            }
            Err(e) => {
                // Cut the partial write off, so the file stays parseable.
                let _ = self.file.set_len(self.committed);
                self.buf.clear();
                Err(named(&self.path, "write", e))
            }
        }
    }
}

impl Drop for Sink {
    fn drop(&mut self) {
        let _ = self.flush();
    }
}

fn named(path: &Path, what: &str, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("cannot {what} {}: {e}", path.display()))
}

pub struct MetricsWriter {
    csv: Sink,
    jsonl: Sink,
    events: Option<Sink>,
}

impl MetricsWriter {
    /// Open (create or append to) the files in `dir`, the event file only with `tensorboard`;
    /// an empty `metrics.csv` gets its header at once, a new event file its version record.
    pub fn open(dir: &Path, tensorboard: bool) -> std::io::Result<Self> {
        let mut csv = Sink::open(dir.join("metrics.csv"))?;
        if csv.committed == 0 {
            writeln!(csv.buf, "{CSV_HEADER}")?;
            csv.flush()?;
        }
        let jsonl = Sink::open(dir.join("metrics.jsonl"))?;
        let events = if tensorboard {
            let path = tb::existing(dir).unwrap_or_else(|| tb::new_path(dir));
            let mut sink = Sink::open(path)?;
            if sink.committed == 0 {
                tb::frame(&tb::file_version(), &mut sink.buf);
                sink.flush()?;
            }
            Some(sink)
        } else {
            None
        };
        Ok(Self { csv, jsonl, events })
    }

    /// A text at `step` (TensorBoard's Text tab only: the CSV and JSONL hold numbers).
    pub fn text(&mut self, global_step: u64, tag: &str, text: &str) {
        if let Some(ev) = &mut self.events {
            tb::frame(&tb::text(global_step, tag, text), &mut ev.buf);
        }
    }

    /// One event: several named values at one global step.
    pub fn write(&mut self, global_step: u64, values: &[(String, f64)]) -> std::io::Result<()> {
        let mut obj = serde_json::Map::new();
        obj.insert("global_step".into(), global_step.into());
        for (k, v) in values {
            writeln!(self.csv.buf, "{global_step},{k},{v}")?;
            obj.insert(
                k.clone(),
                serde_json::Number::from_f64(*v).map_or(serde_json::Value::Null, Into::into),
            );
        }
        writeln!(self.jsonl.buf, "{}", serde_json::Value::Object(obj))?;
        if let Some(ev) = &mut self.events {
            tb::frame(&tb::scalars(global_step, values), &mut ev.buf);
        }
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.csv.flush()?;
        self.jsonl.flush()?;
        self.events.as_mut().map_or(Ok(()), Sink::flush)
    }

    /// Flush and fsync both files: what a checkpoint counts on is on disk before it is written.
    pub fn sync(&mut self) -> std::io::Result<()> {
        self.flush()?;
        for s in [Some(&self.csv), Some(&self.jsonl), self.events.as_ref()]
            .into_iter()
            .flatten()
        {
            s.file.sync_data().map_err(|e| named(&s.path, "sync", e))?;
        }
        Ok(())
    }
}

/// Keep the whole lines of `text` that `keep` accepts (a last line without its newline was cut
/// by a kill mid-write and is dropped).
fn whole_lines<'a>(
    text: &'a str,
    keep: impl Fn(&str) -> bool + 'a,
) -> impl Iterator<Item = &'a str> {
    let complete = match text.rfind('\n') {
        Some(end) => &text[..end],
        None => "",
    };
    complete.lines().filter(move |l| keep(l))
}

/// The step of a `metrics.csv` row, if it is a whole row (`step,name,value`).
fn csv_step(line: &str) -> Option<u64> {
    let mut parts = line.splitn(3, ',');
    let step = parts.next()?.parse().ok()?;
    let _name = parts.next().filter(|n| !n.is_empty())?;
    parts.next()?.parse::<f64>().ok()?;
    Some(step)
}

/// The step of a `metrics.jsonl` line, if it is a whole JSON object.
fn jsonl_step(line: &str) -> Option<u64> {
    serde_json::from_str::<serde_json::Value>(line)
        .ok()?
        .get("global_step")?
        .as_u64()
}

/// Each metrics file of `dir` (the event file only with `tensorboard`) and the last step it
/// holds at or before `global_step` among its whole lines (records); `None` for a file that is
/// missing or holds none. What `--resume` checks against its checkpoint's step.
pub fn last_steps(
    dir: &Path,
    global_step: u64,
    tensorboard: bool,
) -> std::io::Result<Vec<(PathBuf, Option<u64>)>> {
    let read = |path: &Path| -> std::io::Result<Option<Vec<u8>>> {
        match std::fs::read(path) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(named(path, "read", e)),
        }
    };
    let mut out = Vec::new();
    let files: [(&str, fn(&str) -> Option<u64>); 2] =
        [("metrics.csv", csv_step), ("metrics.jsonl", jsonl_step)];
    for (name, step_of) in files {
        let path = dir.join(name);
        let last = read(&path)?.and_then(|bytes| {
            let text = String::from_utf8_lossy(&bytes).into_owned();
            whole_lines(&text, |_| true)
                .filter_map(step_of)
                .filter(|s| *s <= global_step)
                .max()
        });
        out.push((path, last));
    }
    if tensorboard {
        let path = tb::existing(dir).unwrap_or_else(|| dir.join("events.out.tfevents.*.sa"));
        let last = read(&path)?.and_then(|bytes| {
            tb::records(&bytes)
                .into_iter()
                .filter(|(_, e)| e.file_version.is_none() && !tb::is_text(e))
                .map(|(_, e)| e.step.max(0) as u64)
                .filter(|s| *s <= global_step)
                .max()
        });
        out.push((path, last));
    }
    Ok(out)
}

/// Drop every line (event) logged after `global_step` (a resumed run re-does that work), and any
/// that is not whole. `metrics.csv` always starts with its header afterwards.
pub fn truncate_after(dir: &Path, global_step: u64) -> std::io::Result<()> {
    let read = |path: &Path| -> std::io::Result<Option<String>> {
        match std::fs::read(path) {
            Ok(b) => Ok(Some(String::from_utf8_lossy(&b).into_owned())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(named(path, "read", e)),
        }
    };
    // Each file: its header (if any), then the whole lines its step reader accepts.
    let files: [(&str, &str, fn(&str) -> Option<u64>); 2] = [
        ("metrics.csv", CSV_HEADER, csv_step),
        ("metrics.jsonl", "", jsonl_step),
    ];
    for (name, header, step_of) in files {
        let path = dir.join(name);
        let Some(text) = read(&path)? else { continue };
        let mut out = if header.is_empty() {
            String::new()
        } else {
            format!("{header}\n")
        };
        for l in whole_lines(&text, |l| step_of(l).is_some_and(|s| s <= global_step)) {
            out.push_str(l);
            out.push('\n');
        }
        crate::checkpoint::write_atomic(&path, out.as_bytes())?;
    }
    if let Some(events) = tb::existing(dir) {
        let bytes = std::fs::read(&events).map_err(|e| named(&events, "read", e))?;
        crate::checkpoint::write_atomic(&events, &tb::truncated(&bytes, global_step))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("sa-metrics-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn truncation_drops_later_and_half_written_rows_of_both_files() {
        let d = dir("half");
        std::fs::write(
            d.join("metrics.csv"),
            "global_step,metric,value\n10,a,1\n20,a,2\n30,a,3\n40,a,4",
        )
        .unwrap();
        std::fs::write(
            d.join("metrics.jsonl"),
            "{\"global_step\":10,\"a\":1}\n{\"global_step\":20,\"a\":2}\n{\"global_step\":25,\"a\"",
        )
        .unwrap();
        truncate_after(&d, 30).unwrap();
        let csv = std::fs::read_to_string(d.join("metrics.csv")).unwrap();
        assert_eq!(csv, "global_step,metric,value\n10,a,1\n20,a,2\n30,a,3\n");
        let jsonl = std::fs::read_to_string(d.join("metrics.jsonl")).unwrap();
        assert_eq!(
            jsonl,
            "{\"global_step\":10,\"a\":1}\n{\"global_step\":20,\"a\":2}\n"
        );
        // A row cut inside its value is not whole either.
        std::fs::write(
            d.join("metrics.csv"),
            "global_step,metric,value\n10,a,1\n20,a,\n",
        )
        .unwrap();
        truncate_after(&d, 30).unwrap();
        let csv = std::fs::read_to_string(d.join("metrics.csv")).unwrap();
        assert_eq!(csv, "global_step,metric,value\n10,a,1\n");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_empty_or_headerless_metrics_csv_gets_its_header() {
        let d = dir("empty");
        std::fs::write(d.join("metrics.csv"), "").unwrap();
        truncate_after(&d, 0).unwrap();
        drop(MetricsWriter::open(&d, false).unwrap());
        assert_eq!(
            std::fs::read_to_string(d.join("metrics.csv")).unwrap(),
            "global_step,metric,value\n"
        );
        std::fs::write(d.join("metrics.csv"), "").unwrap();
        let mut w = MetricsWriter::open(&d, false).unwrap();
        w.write(5, &[("x".into(), 1.0)]).unwrap();
        w.flush().unwrap();
        assert_eq!(
            std::fs::read_to_string(d.join("metrics.csv")).unwrap(),
            "global_step,metric,value\n5,x,1\n"
        );
        std::fs::write(d.join("metrics.csv"), "5,x,1\n").unwrap();
        truncate_after(&d, 10).unwrap();
        assert_eq!(
            std::fs::read_to_string(d.join("metrics.csv")).unwrap(),
            "global_step,metric,value\n5,x,1\n"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
