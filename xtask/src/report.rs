//! The report of a grid of runs: `report.md`, `summary.json` and one figure
//! per environment under `figures/`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::fsutil::write_atomic;
use crate::plot::{self, Series};
use crate::runs::{self, RunSpec, file_safe};
use crate::stats::{self, Band, WINDOW};

/// Settings of the grid, recorded verbatim in the report.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// Preset name, or a description when plotting existing runs.
    pub scale: String,
    pub algos: Vec<String>,
    pub envs: Vec<String>,
    pub seeds: Vec<u64>,
    /// Environment steps per run.
    pub steps: u64,
    /// Parallel runs (`None` when the runs were not executed by this command).
    pub jobs: Option<usize>,
    pub runs_dir: String,
    /// `--set KEY=VALUE` passed to every run (from the preset).
    pub sets: Vec<String>,
}

/// Timing of the grid execution.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Timing {
    pub wall_time_s: f64,
    /// Environment steps executed by this invocation (all runs together).
    pub env_steps: u64,
}

/// Everything needed to write a report.
pub struct Request<'a> {
    pub settings: &'a Settings,
    pub runs_dir: &'a Path,
    /// Runs to include; each must have a `metrics.csv`.
    pub runs: &'a [RunSpec],
    /// Names of runs that failed (listed in the report, not plotted).
    pub failed: &'a [String],
    pub timing: Option<Timing>,
    pub out_dir: &'a Path,
}

#[derive(Debug, Serialize)]
pub struct AlgoSummary {
    pub algo: String,
    pub n_runs: usize,
    pub runs: Vec<String>,
    /// Step of the last point of the curve.
    pub final_step: f64,
    pub final_mean: f64,
    pub final_stderr: f64,
    /// Mean curve and standard-error band on the common grid.
    pub curve: Band,
}

#[derive(Debug, Serialize)]
pub struct EnvSummary {
    pub env: String,
    pub best_algo: Option<String>,
    pub figure_png: String,
    pub figure_svg: String,
    pub algos: Vec<AlgoSummary>,
}

#[derive(Debug, Serialize)]
pub struct Statistic {
    pub description: &'static str,
    pub window_episodes: usize,
    pub grid_step: u64,
    pub band: &'static str,
}

#[derive(Debug, Serialize)]
pub struct Machine {
    pub uname: Option<String>,
    pub cpu_model: Option<String>,
    pub cores: usize,
}

#[derive(Debug, Serialize)]
pub struct Summary {
    pub settings: Settings,
    pub statistic: Statistic,
    pub wall_time_s: Option<f64>,
    pub env_steps: Option<u64>,
    pub env_steps_per_s: Option<f64>,
    pub machine: Machine,
    pub failed_runs: Vec<String>,
    pub envs: Vec<EnvSummary>,
}

const STATISTIC: &str = "per run: moving average of episode returns over the last 20 episodes \
(fewer at the start: mean of the episodes so far), at the step of the window's last episode; \
linearly interpolated onto a common grid from the first grid point at or after the latest first \
point of all runs to the earliest final point of all runs; mean over runs";

/// Reads the runs, computes the statistic, writes `report.md`,
/// `summary.json` and the figures. Returns the summary.
pub fn write_report(req: &Request) -> Result<Summary> {
    if req.runs.is_empty() {
        bail!("no runs to report on in {}", req.runs_dir.display());
    }
    let grid = stats::grid_step(req.settings.steps);
    let figures_dir = req.out_dir.join("figures");
    fs::create_dir_all(&figures_dir)
        .with_context(|| format!("cannot create {}", figures_dir.display()))?;

    // env -> algo -> runs, in the order given by the settings, then by name.
    let mut groups: BTreeMap<&str, BTreeMap<&str, Vec<&RunSpec>>> = BTreeMap::new();
    for run in req.runs {
        groups
            .entry(&run.env)
            .or_default()
            .entry(&run.algo)
            .or_default()
            .push(run);
    }
    let env_order = ordered(groups.keys().copied(), &req.settings.envs);

    let mut envs = Vec::new();
    for env in env_order {
        let by_algo = &groups[env];
        let mut algos = Vec::new();
        for algo in ordered(by_algo.keys().copied(), &req.settings.algos) {
            algos.push(summarise_algo(algo, &by_algo[algo], req.runs_dir, grid)?);
        }
        let best_algo = algos
            .iter()
            .filter(|a| a.final_mean.is_finite())
            .max_by(|a, b| a.final_mean.total_cmp(&b.final_mean))
            .map(|a| a.algo.clone());
        let stem = file_safe(env);
        let png = figures_dir.join(format!("{stem}.png"));
        let svg = figures_dir.join(format!("{stem}.svg"));
        let series: Vec<Series> = algos
            .iter()
            .map(|a| Series {
                label: &a.algo,
                band: &a.curve,
            })
            .collect();
        plot::plot_env(env, &series, &png, &svg)
            .with_context(|| format!("cannot draw the figure for {env}"))?;
        envs.push(EnvSummary {
            env: env.to_owned(),
            best_algo,
            figure_png: format!("figures/{stem}.png"),
            figure_svg: format!("figures/{stem}.svg"),
            algos,
        });
    }

    let summary = Summary {
        settings: req.settings.clone(),
        statistic: Statistic {
            description: STATISTIC,
            window_episodes: WINDOW,
            grid_step: grid,
            band: "standard error of the mean over runs (sample std with n-1, / sqrt(n); 0 for n=1)",
        },
        wall_time_s: req.timing.map(|t| t.wall_time_s),
        env_steps: req.timing.map(|t| t.env_steps),
        env_steps_per_s: req
            .timing
            .filter(|t| t.wall_time_s > 0.0 && t.env_steps > 0)
            .map(|t| t.env_steps as f64 / t.wall_time_s),
        machine: machine(),
        failed_runs: req.failed.to_vec(),
        envs,
    };

    let json = serde_json::to_string_pretty(&summary).context("cannot serialise the summary")?;
    write_atomic(&req.out_dir.join("summary.json"), json.as_bytes())?;
    write_atomic(
        &req.out_dir.join("report.md"),
        markdown(&summary).as_bytes(),
    )?;
    Ok(summary)
}

/// `items` ordered as they appear in `preferred`, the rest alphabetically after.
fn ordered<'a>(items: impl Iterator<Item = &'a str>, preferred: &[String]) -> Vec<&'a str> {
    let mut items: Vec<&str> = items.collect();
    items.sort_by_key(|item| {
        (
            preferred
                .iter()
                .position(|p| p == item)
                .unwrap_or(usize::MAX),
            item.to_string(),
        )
    });
    items
}

fn summarise_algo(
    algo: &str,
    runs: &[&RunSpec],
    runs_dir: &Path,
    grid: u64,
) -> Result<AlgoSummary> {
    let mut curves = Vec::new();
    let mut names = Vec::new();
    for run in runs {
        let name = run.name();
        let metrics: PathBuf = runs::metrics_path(&runs_dir.join(&name));
        let episodes = runs::read_episode_returns(&metrics)?;
        if episodes.is_empty() {
            eprintln!(
                "warning: {} has no {} rows; run {name} is left out of the report",
                metrics.display(),
                runs::EPISODIC_RETURN
            );
            continue;
        }
        curves.push(stats::smoothed_curve(&episodes, WINDOW));
        names.push(name);
    }
    let curve = stats::aggregate(&curves, grid);
    let last = curve.xs.len().checked_sub(1);
    Ok(AlgoSummary {
        algo: algo.to_owned(),
        n_runs: curve.n_runs,
        runs: names,
        final_step: last.map_or(f64::NAN, |i| curve.xs[i]),
        final_mean: last.map_or(f64::NAN, |i| curve.mean[i]),
        final_stderr: last.map_or(f64::NAN, |i| curve.stderr[i]),
        curve,
    })
}

fn machine() -> Machine {
    let uname = Command::new("uname")
        .arg("-a")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
        .filter(|s| !s.is_empty());
    let cpu_model = fs::read_to_string("/proc/cpuinfo").ok().and_then(|info| {
        info.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_owned())
    });
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Machine {
        uname,
        cpu_model,
        cores,
    }
}

fn fmt_num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "n/a".into()
    }
}

fn fmt_step(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.0}")
    } else {
        "n/a".into()
    }
}

fn markdown(s: &Summary) -> String {
    let mut md = String::new();
    let set = &s.settings;
    let _ = writeln!(md, "# Reproduction report: scale `{}`\n", set.scale);
    let _ = writeln!(md, "## Settings\n");
    let _ = writeln!(md, "| setting | value |\n|---|---|");
    let _ = writeln!(md, "| scale | {} |", set.scale);
    let _ = writeln!(md, "| algorithms | {} |", set.algos.join(", "));
    let _ = writeln!(md, "| environments | {} |", set.envs.join(", "));
    let seeds: Vec<String> = set.seeds.iter().map(u64::to_string).collect();
    let _ = writeln!(md, "| seeds | {} |", seeds.join(", "));
    let _ = writeln!(md, "| steps per run | {} |", set.steps);
    if let Some(jobs) = set.jobs {
        let _ = writeln!(md, "| parallel runs | {jobs} |");
    }
    let _ = writeln!(md, "| runs directory | `{}` |", set.runs_dir);
    if !set.sets.is_empty() {
        let _ = writeln!(md, "| settings of every run | `{}` |", set.sets.join(" "));
    }
    let _ = writeln!(md, "| grid step | {} |\n", s.statistic.grid_step);

    let _ = writeln!(md, "## Statistic\n");
    let _ = writeln!(
        md,
        "Curves: {}. Band and ± : {}. The final return is the last point of the curve.\n",
        s.statistic.description, s.statistic.band
    );

    let _ = writeln!(md, "## Results\n");
    for env in &s.envs {
        let _ = writeln!(md, "### {}\n", env.env);
        let _ = writeln!(
            md,
            "| algorithm | n runs | final step | final return (mean ± s.e.) |"
        );
        let _ = writeln!(md, "|---|---|---|---|");
        for a in &env.algos {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} ± {} |",
                a.algo,
                a.n_runs,
                fmt_step(a.final_step),
                fmt_num(a.final_mean),
                fmt_num(a.final_stderr)
            );
        }
        let best = env.best_algo.as_deref().unwrap_or("n/a");
        let _ = writeln!(md, "\nBest algorithm: **{best}**\n");
        let _ = writeln!(
            md,
            "![{}]({})\n\nFigure: [PNG]({}) · [SVG]({})\n",
            env.env, env.figure_png, env.figure_png, env.figure_svg
        );
    }

    if !s.failed_runs.is_empty() {
        let _ = writeln!(md, "## Failed runs\n");
        for name in &s.failed_runs {
            let _ = writeln!(md, "- `{name}` (log: `runs/{name}.log`)");
        }
        md.push('\n');
    }

    let _ = writeln!(md, "## Time and machine\n");
    match s.wall_time_s {
        Some(t) => {
            let _ = writeln!(md, "- wall time of the grid: {t:.1} s");
        }
        None => {
            let _ = writeln!(
                md,
                "- wall time of the grid: not measured (existing runs plotted)"
            );
        }
    }
    match (s.env_steps, s.env_steps_per_s) {
        (Some(steps), Some(rate)) => {
            let _ = writeln!(
                md,
                "- grid throughput: {steps} env steps in total, {rate:.0} env-steps/s \
                 (all runs together, over the wall time of the grid)"
            );
        }
        (Some(_), None) => {
            let _ = writeln!(
                md,
                "- grid throughput: n/a (no run was executed by this invocation)"
            );
        }
        _ => {}
    }
    let _ = writeln!(md, "- cores: {}", s.machine.cores);
    if let Some(cpu) = &s.machine.cpu_model {
        let _ = writeln!(md, "- CPU: {cpu}");
    }
    if let Some(uname) = &s.machine.uname {
        let _ = writeln!(md, "- `uname -a`: `{uname}`");
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_run(runs_dir: &Path, spec: &RunSpec, offset: f64) {
        let dir = runs_dir.join(spec.name());
        fs::create_dir_all(&dir).unwrap();
        let mut csv = String::from("global_step,metric,value\n");
        for ep in 1..=30u64 {
            let step = ep * 200 + spec.seed * 7;
            csv.push_str(&format!("{step},losses/value_loss,0.5\n"));
            csv.push_str(&format!(
                "{step},{},{}\n",
                runs::EPISODIC_RETURN,
                -1000.0 + offset + 10.0 * ep as f64 + spec.seed as f64
            ));
        }
        fs::write(dir.join("metrics.csv"), csv).unwrap();
        fs::write(dir.join("status.json"), r#"{"state":"finished"}"#).unwrap();
    }

    #[test]
    fn report_from_synthetic_runs() {
        let root = std::env::temp_dir().join(format!(
            "xtask-report-test-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        let runs_dir = root.join("runs");
        let specs: Vec<RunSpec> = [("sa", 1), ("sa", 2), ("ppo", 1)]
            .iter()
            .map(|&(algo, seed)| RunSpec {
                algo: algo.into(),
                env: "Toy-v0".into(),
                seed,
            })
            .collect();
        for spec in &specs {
            write_run(&runs_dir, spec, if spec.algo == "sa" { 100.0 } else { 0.0 });
        }
        let settings = Settings {
            scale: "test".into(),
            algos: vec!["sa".into(), "ppo".into()],
            envs: vec!["Toy-v0".into()],
            seeds: vec![1, 2],
            steps: 6000,
            jobs: Some(2),
            runs_dir: runs_dir.display().to_string(),
            sets: vec!["ppo.gamma=0.9".into()],
        };
        let summary = write_report(&Request {
            settings: &settings,
            runs_dir: &runs_dir,
            runs: &specs,
            failed: &[],
            timing: Some(Timing {
                wall_time_s: 2.0,
                env_steps: 18000,
            }),
            out_dir: &root,
        })
        .unwrap();

        let env = &summary.envs[0];
        assert_eq!(env.best_algo.as_deref(), Some("sa"));
        assert_eq!(env.algos[0].algo, "sa");
        assert_eq!(env.algos[0].n_runs, 2);
        assert_eq!(env.algos[1].n_runs, 1);
        assert_eq!(env.algos[1].final_stderr, 0.0);
        assert!(env.algos[0].final_stderr > 0.0);
        assert_eq!(summary.env_steps_per_s, Some(9000.0));

        let md = fs::read_to_string(root.join("report.md")).unwrap();
        assert!(md.contains("Best algorithm: **sa**"));
        assert!(md.contains("figures/Toy-v0.png"));
        let json: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(root.join("summary.json")).unwrap()).unwrap();
        assert_eq!(json["envs"][0]["best_algo"], "sa");
        let png = fs::read(root.join("figures/Toy-v0.png")).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
        let svg = fs::read_to_string(root.join("figures/Toy-v0.svg")).unwrap();
        assert!(svg.contains("<svg") && svg.contains("Toy-v0"));
        let _ = fs::remove_dir_all(&root);
    }
}
