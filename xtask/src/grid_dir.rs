//! One grid per output directory: a grid's report describes its own runs, so another grid into
//! the same `--out` is refused unless asked for (`--add-to-grid`).

use std::fs;
use std::path::Path;

use anyhow::{Result, bail};
use sa_report::runs::RunSpec;
use serde::Deserialize;

/// What an output directory's `manifest.json` says of the grid it holds.
#[derive(Deserialize)]
struct HeldGrid {
    scale: String,
    runs: Vec<HeldRun>,
}

#[derive(Deserialize)]
struct HeldRun {
    name: String,
}

/// A grid's report describes its own runs: a grid of another `scale`, or one that lacks some of
/// the runs of the grid `out_dir` holds, would replace that grid's report. Refused before any
/// work starts, unless `add` (`--add-to-grid`). The same grid with more runs (more seeds, a
/// larger budget) continues it.
pub fn check_same_grid(out_dir: &Path, scale: &str, specs: &[RunSpec], add: bool) -> Result<()> {
    let path = out_dir.join("manifest.json");
    let Some(held) = fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<HeldGrid>(&t).ok())
    else {
        return Ok(());
    };
    let names: std::collections::BTreeSet<String> = specs.iter().map(RunSpec::name).collect();
    let missing = held
        .runs
        .iter()
        .filter(|r| !names.contains(&r.name))
        .count();
    if add || (held.scale == scale && missing == 0) {
        return Ok(());
    }
    let what = if held.scale == scale {
        format!("{missing} of its runs are not in this one")
    } else {
        format!("this is --scale {scale}")
    };
    bail!(
        "{} holds the grid of --scale {} ({} runs), and {what}: this grid's report, summary and \
         manifest would replace that grid's. Pick another --out, or pass --add-to-grid to train \
         these runs beside those (the report then describes this grid alone)",
        out_dir.display(),
        held.scale,
        held.runs.len()
    )
}
