//! The report of run directories that already exist (`cargo xtask plot`, or a user's own runs).

use std::collections::BTreeSet;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result};

use super::{Request, Settings, Summary, Timing, algo_rank, write_report};
use crate::reference::{self, Reference};
use crate::runs::{self, RunSpec};
use crate::skills;

/// Writes the report of every run in `runs_dir` ([`runs::discover`]) into `out`: `report.md`,
/// `summary.json`, `figures/`, and the skill analyses already under `out/skills/` redrawn.
/// `steps` is the grid's step budget (default: the largest step logged); `reference` the
/// published curves to draw beside ours; `timing` the grid's, when known.
pub fn report_existing(
    runs_dir: &Path,
    out: &Path,
    steps: Option<u64>,
    reference: Option<&Reference>,
    timing: Option<Timing>,
) -> Result<Summary> {
    let (paper, paper_source) = reference::paper_numbers(reference)?;
    let specs = runs::discover(runs_dir)?;
    let steps = match steps {
        Some(s) => s,
        None => specs
            .iter()
            .filter_map(|s| {
                runs::max_global_step(&sa_run::RunPaths::new(runs_dir.join(s.name())).metrics_csv())
            })
            .max()
            .unwrap_or(0)
            .max(1),
    };
    let uniq = |f: fn(&RunSpec) -> String| -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for s in &specs {
            let x = f(s);
            if !v.contains(&x) {
                v.push(x);
            }
        }
        v
    };
    let seeds: BTreeSet<u64> = specs.iter().map(|s| s.seed).collect();
    let mut algos = uniq(RunSpec::group);
    algos.sort_by_key(|a| algo_rank(a));
    let settings = Settings {
        scale: "plot (existing runs)".into(),
        suite: None,
        algos,
        envs: uniq(|s| s.env.clone()),
        seeds: seeds.into_iter().collect(),
        steps,
        jobs: None,
        runs_dir: runs_dir.display().to_string(),
        sets: Vec::new(),
    };
    fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_report(&Request {
        settings: &settings,
        runs_dir,
        runs: &specs,
        failed: &[],
        timing,
        out_dir: out,
        reference,
        paper: &paper,
        paper_source,
        skills: &skills::existing_skills(runs_dir, &specs, out),
    })
}
