//! What one training run is, and how to read the files it leaves behind:
//! `status.json` (is it finished?) and `metrics.csv` (episode returns).

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// The metric name of episode returns in `metrics.csv`.
pub const EPISODIC_RETURN: &str = "charts/episodic_return";

/// One cell of the grid: an algorithm trained on an environment with a seed.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct RunSpec {
    pub algo: String,
    pub env: String,
    pub seed: u64,
}

impl RunSpec {
    /// Directory name of the run: `ALGO__ENV__sSEED`.
    pub fn name(&self) -> String {
        format!(
            "{}__{}__s{}",
            file_safe(&self.algo),
            file_safe(&self.env),
            self.seed
        )
    }

    /// Inverse of [`RunSpec::name`] (for names whose parts needed no escaping).
    pub fn parse_name(name: &str) -> Option<RunSpec> {
        let mut parts = name.split("__");
        let (algo, env, seed) = (parts.next()?, parts.next()?, parts.next()?);
        if parts.next().is_some() || algo.is_empty() || env.is_empty() {
            return None;
        }
        let seed = seed.strip_prefix('s')?.parse().ok()?;
        Some(RunSpec {
            algo: algo.to_owned(),
            env: env.to_owned(),
            seed,
        })
    }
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
    let text = fs::read_to_string(run_dir.join("config.toml")).ok()?;
    let value: toml::Value = toml::from_str(&text).ok()?;
    Some(RunSpec {
        algo: value.get("algo")?.as_str()?.to_owned(),
        env: value.get("env")?.as_str()?.to_owned(),
        seed: u64::try_from(value.get("seed")?.as_integer()?).ok()?,
    })
}

/// The first `KEY=VALUE` of `sets` that the run's `config.toml` contradicts, as
/// `"KEY = <the run's value>"`. None when all agree (or the run has no config yet).
pub fn config_mismatch(run_dir: &Path, sets: &[String]) -> Option<String> {
    let text = fs::read_to_string(run_dir.join("config.toml")).ok()?;
    let config: toml::Value = toml::from_str(&text).ok()?;
    for set in sets {
        let (key, value) = set.split_once('=')?;
        let (key, value) = (key.trim(), value.trim());
        let wanted = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_owned()));
        let have = key.split('.').try_fold(&config, |v, part| v.get(part));
        let same = match (have, &wanted) {
            (Some(h), w) => match (as_number(h), as_number(w)) {
                (Some(a), Some(b)) => a == b,
                _ => h == w,
            },
            (None, _) => false,
        };
        if !same {
            let have = have.map_or("(missing)".to_owned(), |h| h.to_string());
            return Some(format!("{key} = {have}"));
        }
    }
    None
}

fn as_number(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

pub fn status_path(run_dir: &Path) -> PathBuf {
    run_dir.join("status.json")
}

pub fn metrics_path(run_dir: &Path) -> PathBuf {
    run_dir.join("metrics.csv")
}

/// A run is finished when `status.json` exists and its `"state"` is `"finished"`.
/// A missing or unreadable status file means "not finished".
pub fn is_finished(run_dir: &Path) -> bool {
    let Ok(text) = fs::read_to_string(status_path(run_dir)) else {
        return false;
    };
    let Ok(json) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    json.get("state").and_then(|s| s.as_str()) == Some("finished")
}

/// The `state` recorded in a run's `status.json` (running, finished, failed, interrupted).
pub fn status_state(run_dir: &Path) -> Option<String> {
    let text = fs::read_to_string(status_path(run_dir)).ok()?;
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(json.get("state")?.as_str()?.to_string())
}

/// The `global_step` recorded in a run's `status.json`, if it can be read.
pub fn status_step(run_dir: &Path) -> Option<u64> {
    status_field(run_dir, "global_step")
}

/// The `total_steps` (the run's budget) recorded in a run's `status.json`.
pub fn status_total(run_dir: &Path) -> Option<u64> {
    status_field(run_dir, "total_steps")
}

fn status_field(run_dir: &Path, field: &str) -> Option<u64> {
    let text = fs::read_to_string(status_path(run_dir)).ok()?;
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    json.get(field)?.as_u64()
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
    for column in ["global_step", "metric", "value"] {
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
    let mut episodes: Vec<(f64, f64)> = read_metric_rows(metrics_csv)?
        .into_iter()
        .filter(|r| r.metric == EPISODIC_RETURN && r.value.is_finite() && r.global_step.is_finite())
        .map(|r| (r.global_step, r.value))
        .collect();
    // Stable: episodes finishing at the same step keep their logged order.
    episodes.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(episodes)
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
    fn names_round_trip() {
        let spec = RunSpec {
            algo: "sa".into(),
            env: "Pendulum-v1".into(),
            seed: 2,
        };
        assert_eq!(spec.name(), "sa__Pendulum-v1__s2");
        assert_eq!(RunSpec::parse_name(&spec.name()), Some(spec));
        assert_eq!(RunSpec::parse_name("sa__Pendulum-v1"), None);
        assert_eq!(RunSpec::parse_name("sa__Pendulum-v1__2"), None);
        assert_eq!(file_safe("ALE/Pong-v5"), "ALE-Pong-v5");
    }

    #[test]
    fn config_mismatch_names_the_setting() {
        let dir = std::env::temp_dir().join(format!("xtask-runs-cfg-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        fs::write(
            dir.join("config.toml"),
            "algo = \"sa\"\n[ppo]\ngamma = 0.9\nnum_envs = 4\nvalue_target = \"lambda_return\"\n",
        )
        .unwrap();
        let sets = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            config_mismatch(&dir, &sets(&["ppo.gamma=0.9", "ppo.num_envs=4"])),
            None
        );
        assert_eq!(config_mismatch(&dir, &sets(&["ppo.num_envs=4.0"])), None);
        assert_eq!(
            config_mismatch(&dir, &sets(&["ppo.value_target=lambda_return"])),
            None
        );
        assert_eq!(
            config_mismatch(&dir, &sets(&["ppo.gamma=0.99"])),
            Some("ppo.gamma = 0.9".into())
        );
        assert!(config_mismatch(&dir, &sets(&["ppo.nope=1"])).is_some());
        let _ = fs::remove_dir_all(&dir);
    }
}
