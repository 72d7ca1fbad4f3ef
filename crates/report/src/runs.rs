//! What one training run is, and how to read the files it leaves behind: `config.toml` (what
//! it is), `status.json` (is it finished?, [`sa_run::Status`]) and `metrics.csv` (episode
//! returns), and which run directories a folder holds ([`discover`]).

use std::fs;
use std::path::Path;

use anyhow::{Context, Result, bail};
use sa_run::RunPaths;
use sa_run::metrics::{CSV_COLUMNS, EPISODIC_RETURN};
use serde::{Deserialize, Serialize};

/// One cell of the grid: an algorithm (in one of its labelled variants, or plain) trained on an
/// environment with a seed.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct RunSpec {
    pub algo: String,
    pub env: String,
    pub seed: u64,
    /// The variant's label (the run's `label` setting, e.g. `two_phase`); empty for none.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub label: String,
}

impl RunSpec {
    /// A plain run (no label).
    pub fn new(algo: &str, env: &str, seed: u64) -> RunSpec {
        RunSpec {
            algo: algo.to_owned(),
            env: env.to_owned(),
            seed,
            label: String::new(),
        }
    }

    /// What the report compares: `ALGO`, or `ALGO-LABEL` for a labelled variant.
    pub fn group(&self) -> String {
        if self.label.is_empty() {
            self.algo.clone()
        } else {
            format!("{}-{}", self.algo, self.label)
        }
    }

    /// Directory name of the run: `ALGO__ENV__sSEED`, or `ALGO-LABEL__ENV__sSEED`.
    pub fn name(&self) -> String {
        format!(
            "{}__{}__s{}",
            file_safe(&self.group()),
            file_safe(&self.env),
            self.seed
        )
    }

    /// Inverse of [`RunSpec::name`] (for names whose parts needed no escaping; algorithm
    /// names have no `-`, so the first `-` starts the label).
    pub fn parse_name(name: &str) -> Option<RunSpec> {
        let mut parts = name.split("__");
        let (group, env, seed) = (parts.next()?, parts.next()?, parts.next()?);
        if parts.next().is_some() || group.is_empty() || env.is_empty() {
            return None;
        }
        let (algo, label) = group.split_once('-').unwrap_or((group, ""));
        if algo.is_empty() {
            return None;
        }
        let seed = seed.strip_prefix('s')?.parse().ok()?;
        Some(RunSpec {
            label: label.to_owned(),
            ..RunSpec::new(algo, env, seed)
        })
    }
}

/// The algorithm of a report group (`sa-two_phase` -> `sa`).
pub fn algo_of(group: &str) -> &str {
    group.split_once('-').map_or(group, |(algo, _)| algo)
}

/// Replaces characters that do not belong in a file name (e.g. `/` in
/// `ALE/Pong-v5`) with `-`.
pub fn file_safe(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// The run's algorithm, env and seed from its `config.toml` (the directory name replaces `/`
/// in env ids, so it cannot give `rapier/HalfCheetah-v0` back). None if unreadable.
pub fn spec_from_config(run_dir: &Path) -> Option<RunSpec> {
    let text = fs::read_to_string(RunPaths::new(run_dir).config()).ok()?;
    let (algo, env, seed) = sa_run::config::identity(&text)?;
    Some(RunSpec {
        label: sa_run::config::label(&text),
        ..RunSpec::new(&algo, &env, seed)
    })
}

/// The runs in `runs_dir`: every `ALGO__ENV__sSEED` directory with a `metrics.csv` (the others
/// are skipped with a warning), unfinished ones included (with a note), sorted.
pub fn discover(runs_dir: &Path) -> Result<Vec<RunSpec>> {
    let entries = fs::read_dir(runs_dir)
        .with_context(|| format!("cannot read the runs directory {}", runs_dir.display()))?;
    let mut specs = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot read {}", runs_dir.display()))?;
        let path = entry.path();
        if !path.is_dir() {
            continue;
        }
        let Some(dir_name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let Some(parsed) = RunSpec::parse_name(dir_name) else {
            // A hand-trained run (`sa train`'s default `runs/ALGO-ENV-sSEED`): say where it
            // would be read.
            match spec_from_config(&path) {
                Some(spec) => eprintln!(
                    "warning: {} is skipped: the report reads run directories named \
                     ALGO__ENV__sSEED; its config.toml says {} on {} seed {}: rename it {} \
                     to include it",
                    path.display(),
                    spec.group(),
                    spec.env,
                    spec.seed,
                    runs_dir.join(spec.name()).display()
                ),
                None => eprintln!(
                    "warning: {} is skipped: not a run directory (no readable config.toml, and \
                     not named ALGO__ENV__sSEED)",
                    path.display()
                ),
            }
            continue;
        };
        // The config has the env id as given (`rapier/HalfCheetah-v0`, not `rapier-...`).
        let spec = spec_from_config(&path)
            .filter(|s| s.name() == dir_name)
            .unwrap_or(parsed);
        if !RunPaths::new(&path).metrics_csv().is_file() {
            eprintln!("warning: {} has no metrics.csv; skipped", path.display());
            continue;
        }
        if !sa_run::is_finished(&path) {
            eprintln!(
                "note: {} is not finished; plotting what it has logged",
                path.display()
            );
        }
        specs.push(spec);
    }
    if specs.is_empty() {
        bail!(
            "no run directories (ALGO__ENV__sSEED with a metrics.csv) in {}",
            runs_dir.display()
        );
    }
    specs.sort();
    Ok(specs)
}

/// One row of the long-format `metrics.csv`.
#[derive(Debug, Deserialize)]
pub struct MetricRow {
    pub global_step: f64,
    pub metric: String,
    pub value: f64,
}

/// Opens a long-format `metrics.csv` and checks its header
/// (`global_step,metric,value`); deserialize the rows as [`MetricRow`].
pub fn open_metrics(metrics_csv: &Path) -> Result<csv::Reader<fs::File>> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(metrics_csv)
        .with_context(|| format!("cannot open {}", metrics_csv.display()))?;
    let headers = reader
        .headers()
        .with_context(|| format!("cannot read the header of {}", metrics_csv.display()))?;
    for column in CSV_COLUMNS {
        if !headers.iter().any(|h| h == column) {
            bail!(
                "{} has no {column:?} column (expected header global_step,metric,value)",
                metrics_csv.display()
            );
        }
    }
    Ok(reader)
}

/// Every row of a long-format `metrics.csv`. A malformed *last* row (a run that is still
/// writing, or was killed mid-line) is dropped with a warning; a malformed row before good ones
/// is an error.
pub fn read_metric_rows(metrics_csv: &Path) -> Result<Vec<MetricRow>> {
    let mut reader = open_metrics(metrics_csv)?;
    let mut rows = Vec::new();
    let mut bad: Option<(usize, csv::Error)> = None;
    for (i, row) in reader.deserialize::<MetricRow>().enumerate() {
        match row {
            Ok(row) => {
                if let Some((j, e)) = bad.take() {
                    return Err(e).with_context(|| {
                        format!("{}: malformed data row {}", metrics_csv.display(), j + 1)
                    });
                }
                rows.push(row);
            }
            Err(e) if bad.is_none() => bad = Some((i, e)),
            Err(_) => {}
        }
    }
    if let Some((j, _)) = bad {
        eprintln!(
            "warning: {}: the last data row ({}) is incomplete (a run still writing?); ignored",
            metrics_csv.display(),
            j + 1
        );
    }
    Ok(rows)
}

/// Episode returns of a run as `(global_step, return)`, sorted by step.
/// Non-finite returns are dropped.
pub fn read_episode_returns(metrics_csv: &Path) -> Result<Vec<(f64, f64)>> {
    Ok(episode_returns(&read_metric_rows(metrics_csv)?))
}

/// [`read_episode_returns`] of rows already read.
pub fn episode_returns(rows: &[MetricRow]) -> Vec<(f64, f64)> {
    let mut episodes: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.metric == EPISODIC_RETURN && r.value.is_finite() && r.global_step.is_finite())
        .map(|r| (r.global_step, r.value))
        .collect();
    // Stable: episodes finishing at the same step keep their logged order.
    episodes.sort_by(|a, b| a.0.total_cmp(&b.0));
    episodes
}

/// Largest `global_step` in a `metrics.csv`, if it can be read (best effort).
pub fn max_global_step(metrics_csv: &Path) -> Option<u64> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(metrics_csv)
        .ok()?;
    reader
        .deserialize::<MetricRow>()
        .filter_map(|r| r.ok())
        .map(|r| r.global_step)
        .filter(|s| s.is_finite() && *s >= 0.0)
        .map(|s| s as u64)
        .max()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discover_finds_run_directories_with_metrics() {
        let dir = std::env::temp_dir().join(format!("sa-report-discover-{}", std::process::id()));
        let run = dir.join("sa__rapier-Hopper-v0__s2");
        fs::create_dir_all(&run).unwrap();
        fs::create_dir_all(dir.join("ppo__Pendulum-v1__s1")).unwrap(); // no metrics: skipped
        fs::create_dir_all(dir.join("not-a-run")).unwrap();
        fs::write(run.join("metrics.csv"), "global_step,metric,value\n").unwrap();
        fs::write(
            run.join("config.toml"),
            "# skill-action training run\nalgo = \"sa\"\nenv = \"rapier/Hopper-v0\"\nseed = 2\n",
        )
        .unwrap();
        let specs = discover(&dir).unwrap();
        assert_eq!(specs, [RunSpec::new("sa", "rapier/Hopper-v0", 2)]);
        assert!(discover(&dir.join("not-a-run")).is_err());
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn names_round_trip() {
        let spec = RunSpec::new("sa", "Pendulum-v1", 2);
        assert_eq!(spec.name(), "sa__Pendulum-v1__s2");
        assert_eq!(RunSpec::parse_name(&spec.name()), Some(spec));
        let labelled = RunSpec {
            label: "two_phase".into(),
            ..RunSpec::new("sa", "HalfCheetah-v5", 3)
        };
        assert_eq!(labelled.name(), "sa-two_phase__HalfCheetah-v5__s3");
        assert_eq!(labelled.group(), "sa-two_phase");
        assert_eq!(algo_of(&labelled.group()), "sa");
        assert_eq!(RunSpec::parse_name(&labelled.name()), Some(labelled));
        assert_eq!(RunSpec::parse_name("sa__Pendulum-v1"), None);
        assert_eq!(RunSpec::parse_name("sa__Pendulum-v1__2"), None);
        assert_eq!(file_safe("ALE/Pong-v5"), "ALE-Pong-v5");
    }
}
