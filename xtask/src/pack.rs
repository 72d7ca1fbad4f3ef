//! `cargo xtask pack-runs`: a grid's finished runs as one small `.tar.gz` that a later session,
//! a colleague or a repository can keep, and that unpacks into run directories the grid and the
//! report read as they are.
//!
//! Each finished run keeps its `config.toml` and `status.json` whole (so a grid re-run over the
//! unpacked directory counts it finished: `grid::finished_at`, `runs::config_mismatch`) and its
//! `metrics.csv` cut to the metrics asked for (by default `charts/`: the episodes' returns,
//! lengths and tasks, SPS and the iteration; the losses are most of a run's rows). Checkpoints and
//! TensorBoard files stay behind. Unfinished runs are left out and named. The same runs give
//! the same bytes (sorted entries, fixed owner and mode, each file's time the run's last status
//! update, gzip without a name or time), like `gzip -9 -n`.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use flate2::Compression;
use flate2::write::GzEncoder;
use sa_run::metrics::CSV_HEADER;
use sa_run::paths::{CONFIG_TOML, METRICS_CSV, STATUS_JSON};
use sa_run::{RunPaths, Status, is_finished, write_atomic};

#[derive(Args)]
pub(crate) struct PackArgs {
    /// Directory holding run directories (a grid's OUT/runs).
    #[arg(long, value_name = "DIR")]
    pub(crate) runs: PathBuf,
    /// The archive to write, e.g. ablation-runs.tar.gz (unpack with `tar xzf FILE -C OUT/runs`).
    #[arg(long, value_name = "FILE.tar.gz")]
    pub(crate) out: PathBuf,
    /// The metrics each metrics.csv keeps, comma-separated: full names, or prefixes ending in
    /// `/` (`charts/,skill/`).
    #[arg(
        long,
        value_name = "M,P/",
        value_delimiter = ',',
        default_value = "charts/"
    )]
    pub(crate) keep: Vec<String>,
}

/// What `pack` put in the archive and what it left out.
#[derive(Debug)]
pub(crate) struct Packed {
    pub(crate) finished: Vec<String>,
    pub(crate) unfinished: Vec<String>,
    pub(crate) bytes: usize,
}

pub(crate) fn run(args: PackArgs) -> Result<()> {
    let packed = pack(&args.runs, &args.out, &args.keep)?;
    println!(
        "packed {} finished run(s) into {} ({:.1} KiB)",
        packed.finished.len(),
        args.out.display(),
        packed.bytes as f64 / 1024.0
    );
    if !packed.unfinished.is_empty() {
        println!(
            "left out {} unfinished run(s): {}",
            packed.unfinished.len(),
            packed.unfinished.join(", ")
        );
    }
    Ok(())
}

/// Packs the finished runs under `runs_dir` into `out` (written atomically).
pub(crate) fn pack(runs_dir: &Path, out: &Path, keep: &[String]) -> Result<Packed> {
    if keep.iter().any(|k| k.trim().is_empty()) {
        bail!("--keep has an empty name: give metric names or prefixes such as `charts/`");
    }
    let entries = fs::read_dir(runs_dir).with_context(|| {
        format!(
            "cannot read {}: pass a grid's runs directory (OUT/runs)",
            runs_dir.display()
        )
    })?;
    let mut names: Vec<String> = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot read {}", runs_dir.display()))?;
        if entry.path().join(STATUS_JSON).is_file() {
            names.push(entry.file_name().to_string_lossy().into_owned());
        }
    }
    names.sort();
    let (finished, unfinished): (Vec<String>, Vec<String>) = names
        .into_iter()
        .partition(|name| is_finished(&runs_dir.join(name)));
    if finished.is_empty() {
        bail!(
            "no finished run under {} ({} unfinished): nothing to pack",
            runs_dir.display(),
            unfinished.len()
        );
    }
    let mut tar = tar::Builder::new(GzEncoder::new(Vec::new(), Compression::best()));
    for name in &finished {
        let paths = RunPaths::new(runs_dir.join(name));
        let status = Status::of_run(paths.root())
            .with_context(|| format!("cannot read {}", paths.status().display()))?;
        let time = status.updated_unix;
        append_dir(&mut tar, name, time)?;
        for (file, bytes) in [
            (CONFIG_TOML, read(&paths.config())?),
            (STATUS_JSON, read(&paths.status())?),
            (METRICS_CSV, kept_metrics(&paths.metrics_csv(), keep)?),
        ] {
            append_file(&mut tar, &format!("{name}/{file}"), &bytes, time)?;
        }
    }
    let bytes = tar
        .into_inner()
        .and_then(GzEncoder::finish)
        .context("cannot finish the archive")?;
    write_atomic(out, &bytes)?;
    Ok(Packed {
        finished,
        unfinished,
        bytes: bytes.len(),
    })
}

fn read(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

/// `metrics.csv` with only the rows whose metric `keep` names (a name, or a prefix ending in `/`).
fn kept_metrics(path: &Path, keep: &[String]) -> Result<Vec<u8>> {
    let text =
        fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(CSV_HEADER) {
        bail!(
            "{} does not start with `{CSV_HEADER}`: not a run's metrics file",
            path.display()
        );
    }
    let kept = |metric: &str| {
        keep.iter().any(|k| {
            let k = k.trim();
            if k.ends_with('/') {
                metric.starts_with(k)
            } else {
                metric == k
            }
        })
    };
    let mut out = format!("{CSV_HEADER}\n");
    for line in lines {
        let metric = line.split(',').nth(1).unwrap_or("");
        if kept(metric) {
            out.push_str(line);
            out.push('\n');
        }
    }
    Ok(out.into_bytes())
}

fn header(kind: tar::EntryType, size: u64, mode: u32, time: u64) -> tar::Header {
    let mut h = tar::Header::new_ustar();
    h.set_entry_type(kind);
    h.set_size(size);
    h.set_mode(mode);
    h.set_mtime(time);
    h.set_uid(0);
    h.set_gid(0);
    h
}

fn append_dir<W: Write>(tar: &mut tar::Builder<W>, name: &str, time: u64) -> Result<()> {
    let mut h = header(tar::EntryType::Directory, 0, 0o755, time);
    tar.append_data(&mut h, format!("{name}/"), std::io::empty())
        .with_context(|| format!("cannot add {name}/ to the archive"))
}

fn append_file<W: Write>(
    tar: &mut tar::Builder<W>,
    path: &str,
    bytes: &[u8],
    time: u64,
) -> Result<()> {
    let mut h = header(tar::EntryType::Regular, bytes.len() as u64, 0o644, time);
    tar.append_data(&mut h, path, bytes)
        .with_context(|| format!("cannot add {path} to the archive"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kept_metrics_takes_names_and_prefixes() {
        let dir = std::env::temp_dir().join(format!("xtask-pack-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join(METRICS_CSV);
        fs::write(
            &path,
            format!(
                "{CSV_HEADER}\n1,charts/episodic_return,3.5\n1,losses/loss,1\n2,charts/SPS,10\n2,skill/entropy,0.5\n"
            ),
        )
        .unwrap();
        let charts = String::from_utf8(kept_metrics(&path, &["charts/".into()]).unwrap()).unwrap();
        assert_eq!(
            charts,
            format!("{CSV_HEADER}\n1,charts/episodic_return,3.5\n2,charts/SPS,10\n")
        );
        let named =
            String::from_utf8(kept_metrics(&path, &["skill/entropy".into()]).unwrap()).unwrap();
        assert_eq!(named, format!("{CSV_HEADER}\n2,skill/entropy,0.5\n"));
        fs::write(&path, "step,value\n").unwrap();
        let err = kept_metrics(&path, &["charts/".into()]).unwrap_err();
        assert!(format!("{err:#}").contains("not a run's metrics file"));
        let _ = fs::remove_dir_all(&dir);
    }
}
