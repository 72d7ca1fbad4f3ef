//! How long a grid will take on this machine: env-steps/s measured by earlier runs here (the
//! last `charts/SPS` of every run directory under `results/`, `cargo xtask bench`'s included),
//! per (algorithm or variant, env). The grid runs its longest runs first, and `--dry-run` prints
//! the estimate.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use sa_report::runs::{RunSpec, algo_of, read_metric_rows, spec_from_config};
use sa_run::metrics::SPS;

use crate::grid::{self, GridConfig};
use anyhow::Result;

/// Measured env-steps/s by `(group, env)` (`group` = `ALGO` or `ALGO-LABEL`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rates {
    by_key: BTreeMap<(String, String), f64>,
    /// How many runs the rates come from.
    pub runs: usize,
}

/// Directories at most this deep under the root are searched for runs.
const MAX_DEPTH: usize = 4;

impl Rates {
    /// The rates of every run directory (a `config.toml` and a `metrics.csv`) under `roots` (a
    /// root inside another is searched once). Per key the median over the runs of at least
    /// half the longest run's steps (short runs' rates include the start-up).
    pub fn measured(roots: &[&Path]) -> Rates {
        let mut found: BTreeMap<(String, String), Vec<(u64, f64)>> = BTreeMap::new();
        let mut runs = 0;
        let mut seen = std::collections::BTreeSet::new();
        for root in roots {
            visit(root, MAX_DEPTH, &mut |dir| {
                // A run under two roots (the grid's output inside results/) counts once.
                if !seen.insert(fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf())) {
                    return;
                }
                if let (Some(spec), Some(steps_rate)) = (spec_from_config(dir), last_sps(dir)) {
                    runs += 1;
                    found
                        .entry((spec.group(), spec.env.clone()))
                        .or_default()
                        .push(steps_rate);
                }
            });
        }
        let by_key = found
            .into_iter()
            .map(|(key, mut v)| {
                let longest = v.iter().map(|(s, _)| *s).max().unwrap_or(0);
                v.retain(|(s, _)| *s * 2 >= longest);
                let mut rates: Vec<f64> = v.into_iter().map(|(_, r)| r).collect();
                rates.sort_by(f64::total_cmp);
                (key, rates[rates.len() / 2])
            })
            .collect();
        Rates { by_key, runs }
    }

    /// Whether `spec`'s own group has been measured on its env (what `--calibrate` asks).
    pub fn has_own(&self, spec: &RunSpec) -> bool {
        self.by_key.contains_key(&(spec.group(), spec.env.clone()))
    }

    /// The rate of `spec`: its own group's on its env, else its algorithm's there (a variant
    /// measured only plain), else `None`.
    pub fn of(&self, spec: &RunSpec) -> Option<f64> {
        let env = spec.env.clone();
        self.by_key
            .get(&(spec.group(), env.clone()))
            .or_else(|| self.by_key.get(&(algo_of(&spec.group()).to_owned(), env)))
            .copied()
    }
}

fn visit(dir: &Path, depth: usize, f: &mut impl FnMut(&Path)) {
    if dir.join("config.toml").is_file() && dir.join("metrics.csv").is_file() {
        f(dir);
        return;
    }
    if depth == 0 {
        return;
    }
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let mut dirs: Vec<_> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    for d in dirs {
        visit(&d, depth - 1, f);
    }
}

/// `(global step, env-steps/s)` of a run's last `charts/SPS` row.
fn last_sps(run_dir: &Path) -> Option<(u64, f64)> {
    let rows = read_metric_rows(&run_dir.join("metrics.csv")).ok()?;
    let row = rows.iter().rev().find(|r| r.metric == SPS)?;
    (row.value.is_finite() && row.value > 0.0).then_some((row.global_step as u64, row.value))
}

/// The seconds each run will take (`None` where no rate is known), from its steps to go.
pub fn seconds(specs: &[RunSpec], steps_left: &[u64], rates: &Rates) -> Vec<Option<f64>> {
    specs
        .iter()
        .zip(steps_left)
        .map(|(s, &left)| rates.of(s).map(|r| left as f64 / r))
        .collect()
}

/// `todo` (indices into `secs`), the longest first; runs of unknown length keep their order,
/// after the known ones.
pub fn longest_first(todo: &mut [usize], secs: &[Option<f64>]) {
    todo.sort_by(|&a, &b| match (secs[a], secs[b]) {
        (Some(x), Some(y)) => y.total_cmp(&x),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
}

/// The wall time of running `secs` in this order, `jobs` at a time, each run taken by the first
/// free worker (what the local executor does).
pub fn wall_seconds(secs: &[f64], jobs: usize) -> f64 {
    let mut free_at = vec![0.0f64; jobs.max(1)];
    for &s in secs {
        let first = free_at
            .iter_mut()
            .min_by(|a, b| a.total_cmp(b))
            .expect("at least one worker");
        *first += s;
    }
    free_at.into_iter().fold(0.0, f64::max)
}

/// `3 h 25 min`, `12 min`, `40 s`.
pub fn human(seconds: f64) -> String {
    let s = seconds.round() as u64;
    // Minutes to the nearest (105 s is "2 min", not "1 min").
    let min = (s + 30) / 60;
    match (s, min) {
        (0..60, _) => format!("{s} s"),
        (_, 0..60) => format!("{min} min"),
        _ => format!("{} h {:02} min", min / 60, min % 60),
    }
}

/// `--dry-run`: the runs that are not finished, in the order they would run, the env steps they
/// lack, and how long they would take here.
pub fn dry_run(cfg: &GridConfig, specs: &[RunSpec]) -> Result<()> {
    let p = grid::prepare(cfg, specs)?;
    let left: Vec<u64> = p
        .start_steps
        .iter()
        .map(|&s| cfg.steps.saturating_sub(s))
        .collect();
    let secs = seconds(specs, &left, cfg.rates);
    let mut steps = 0;
    for &i in &p.todo {
        steps += left[i];
        let took = match (secs[i], cfg.rates.of(&specs[i])) {
            (Some(t), Some(r)) => format!(", ~{} at {r:.0} env-steps/s", human(t)),
            _ => ", no rate measured here".into(),
        };
        println!("{}  ({} env steps to go{took})", specs[i].name(), left[i]);
    }
    println!(
        "{} runs to do ({} already finished), {steps} env steps, {} at a time",
        p.todo.len(),
        p.skipped,
        cfg.jobs
    );
    let known: Vec<f64> = p.todo.iter().filter_map(|&i| secs[i]).collect();
    let unknown = p.todo.len() - known.len();
    if !known.is_empty() {
        println!(
            "estimated wall time here: {} for the {} runs with a measured rate (rates from {} \
             earlier runs under results/, each rate as measured there, with however many runs \
             ran beside it){}",
            human(wall_seconds(&known, cfg.jobs)),
            known.len(),
            cfg.rates.runs,
            if unknown > 0 {
                format!("; {unknown} runs have no measured rate and are not counted")
            } else {
                String::new()
            }
        );
    } else {
        println!(
            "no estimate: no run of these algorithms on these envs has been measured here \
             (run `cargo xtask bench`, or a smaller grid, first)"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn longest_first_then_unknown_in_order_and_the_wall_time_of_greedy_workers() {
        let secs = [Some(10.0), None, Some(30.0), Some(20.0), None];
        let mut todo = vec![0, 1, 2, 3, 4];
        longest_first(&mut todo, &secs);
        assert_eq!(todo, [2, 3, 0, 1, 4]);
        // Longest first on 2 workers: 30 | 20 + 10.
        assert_eq!(wall_seconds(&[30.0, 20.0, 10.0], 2), 30.0);
        // Shortest first leaves the long one alone at the end: 10 + 30 | 20.
        assert_eq!(wall_seconds(&[10.0, 20.0, 30.0], 2), 40.0);
        assert_eq!(human(45.0), "45 s");
        assert_eq!(human(125.0), "2 min");
        assert_eq!(human(105.0), "2 min");
        assert_eq!(human(3599.0), "1 h 00 min");
        assert_eq!(human(3.5 * 3600.0), "3 h 30 min");
    }

    #[test]
    fn rates_come_from_the_last_sps_of_the_longest_runs_of_each_variant() {
        let root = std::env::temp_dir().join(format!("xtask-rates-{}", std::process::id()));
        let run = |name: &str, config: &str, rows: &[(u64, f64)]| {
            let dir = root.join("g/runs").join(name);
            fs::create_dir_all(&dir).unwrap();
            fs::write(dir.join("config.toml"), config).unwrap();
            let mut csv = String::from("global_step,metric,value\n");
            for (step, sps) in rows {
                csv.push_str(&format!("{step},charts/SPS,{sps}\n{step},losses/loss,1\n"));
            }
            fs::write(dir.join("metrics.csv"), csv).unwrap();
        };
        let cfg =
            |label: &str| format!("algo = \"sa\"\nenv = \"E\"\nseed = 1\nlabel = \"{label}\"\n");
        run("a", &cfg(""), &[(2048, 500.0), (1_000_000, 1000.0)]);
        run("b", &cfg(""), &[(1_000_000, 1200.0)]);
        run("c", &cfg(""), &[(4096, 100.0)]); // short: its rate is mostly start-up
        run("d", &cfg("two_phase"), &[(1_000_000, 600.0)]);
        let rates = Rates::measured(&[&root, &root.join("g")]); // g is inside root: counted once
        let _ = fs::remove_dir_all(&root);
        assert_eq!(rates.runs, 4);
        let spec = |label: &str, env: &str| RunSpec {
            label: label.into(),
            ..RunSpec::new("sa", env, 1)
        };
        // Median of the two long runs (the upper one of two).
        assert_eq!(rates.of(&spec("", "E")), Some(1200.0));
        assert_eq!(rates.of(&spec("two_phase", "E")), Some(600.0));
        // A variant never measured falls back to its algorithm's rate on that env.
        assert_eq!(rates.of(&spec("start_ffn", "E")), Some(1200.0));
        assert_eq!(rates.of(&spec("", "F")), None);
    }
}
