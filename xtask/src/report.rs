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
use crate::reference::{self, PaperNumber, Reference};
use crate::runs::{self, RunSpec, file_safe};
use crate::stats::{self, BOOTSTRAP_REPS, Band, Interval, WINDOW};

/// Settings of the grid, recorded verbatim in the report.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// Preset name, or a description when plotting existing runs.
    pub scale: String,
    /// `rapier` or `mujoco` (None when plotting existing runs).
    pub suite: Option<String>,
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
    /// Wall time of the grid, summed over the invocations that ran part of it.
    pub wall_time_s: f64,
    /// Environment steps executed (all runs together, all invocations).
    pub env_steps: u64,
    /// Invocations the grid took (more than 1 when it was interrupted and resumed).
    pub invocations: u64,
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
    /// Published curves to draw dashed beside ours (`--reference`).
    pub reference: Option<&'a Reference>,
    /// The paper's numbers at 1M steps (from `--reference`, else `xtask/paper_1m.csv`).
    pub paper: &'a [PaperNumber],
    /// Where the paper's numbers came from.
    pub paper_source: String,
    /// Skill analyses of SA runs, listed in the report.
    pub skills: &'a [SkillSection],
}

/// One SA run's skill analysis (`cargo xtask analyze`), as the report lists it.
#[derive(Debug, Clone, Serialize)]
pub struct SkillSection {
    pub env: String,
    pub run: String,
    /// Figures as `(caption, path relative to the report)`.
    pub figures: Vec<(String, String)>,
    /// Findings, one line each (for example the dimensions that matter most per skill).
    pub notes: Vec<String>,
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
    /// Each run's smoothed return at `final_step`, in the order of `runs`.
    pub final_per_run: Vec<f64>,
    /// IQM of `final_per_run` with its 95% stratified-bootstrap interval.
    pub final_iqm: Interval,
    /// First step at which the mean curve reaches the best baseline's final return.
    pub steps_to_best_baseline: Option<f64>,
    /// The paper's number for this cell at 1M steps (gym v2 / MuJoCo 2.0).
    pub paper_1m: Option<PaperNumber>,
    /// Mean curve and standard-error band on the common grid.
    pub curve: Band,
    /// The runs' smoothed curves.
    #[serde(skip)]
    pub run_curves: Vec<stats::Curve>,
}

#[derive(Debug, Serialize)]
pub struct EnvSummary {
    pub env: String,
    /// The algorithm with the highest final mean return.
    pub best_algo: Option<String>,
    /// Whether the winner's IQM interval overlaps the runner-up's (then the two are not
    /// separated by these runs).
    pub winner_ci_overlaps_runner_up: Option<bool>,
    /// The best algorithm other than SA, and its final mean return.
    pub best_baseline: Option<(String, f64)>,
    /// SA's steps to reach DAC+PPO's final return over DAC+PPO's own (the paper: about 0.4
    /// on HalfCheetah and Swimmer).
    pub sa_steps_fraction_of_dac: Option<f64>,
    pub figure_png: String,
    pub figure_svg: String,
    pub algos: Vec<AlgoSummary>,
}

#[derive(Debug, Serialize)]
pub struct AggregateIqm {
    pub algo: String,
    /// Envs in the aggregate for this algorithm.
    pub n_envs: usize,
    pub iqm: Interval,
}

#[derive(Debug, Serialize)]
pub struct Hyperparameters {
    pub algo: String,
    pub run: String,
    pub config_toml: String,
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
    /// Per algorithm over all envs: IQM of min-max normalised final returns, stratified
    /// bootstrap over envs.
    pub aggregate_iqm: Vec<AggregateIqm>,
    pub reference_curves: Option<String>,
    pub paper_source: String,
    /// Per algorithm: the resolved `config.toml` of its first run (every hyperparameter).
    pub hyperparameters: Vec<Hyperparameters>,
    pub skill_analyses: Vec<SkillSection>,
    pub wall_time_s: Option<f64>,
    pub invocations: Option<u64>,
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
            let mut a = summarise_algo(algo, &by_algo[algo], req.runs_dir, grid)?;
            a.paper_1m = reference::lookup(req.paper, env, algo).cloned();
            algos.push(a);
        }
        let env_summary = compare(env, algos);
        draw_env(&env_summary, req, &figures_dir, grid)?;
        envs.push(env_summary);
    }
    let aggregate_iqm = aggregate_iqm(&envs, &req.settings.algos);

    let summary = Summary {
        settings: req.settings.clone(),
        statistic: Statistic {
            description: STATISTIC,
            window_episodes: WINDOW,
            grid_step: grid,
            band: "standard error of the mean over runs (sample std with n-1, / sqrt(n); 0 for n=1)",
        },
        invocations: req.timing.map(|t| t.invocations),
        wall_time_s: req.timing.map(|t| t.wall_time_s),
        env_steps: req.timing.map(|t| t.env_steps),
        env_steps_per_s: req
            .timing
            .filter(|t| t.wall_time_s > 0.0 && t.env_steps > 0)
            .map(|t| t.env_steps as f64 / t.wall_time_s),
        machine: machine(),
        failed_runs: req.failed.to_vec(),
        aggregate_iqm,
        reference_curves: req.reference.map(|r| r.source.clone()),
        paper_source: req.paper_source.clone(),
        skill_analyses: req.skills.to_vec(),
        hyperparameters: hyperparameters(req),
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
    let mut summary = AlgoSummary {
        algo: algo.to_owned(),
        n_runs: curve.n_runs,
        runs: names,
        final_step: f64::NAN,
        final_mean: f64::NAN,
        final_stderr: f64::NAN,
        final_per_run: Vec::new(),
        final_iqm: Interval {
            estimate: f64::NAN,
            low: f64::NAN,
            high: f64::NAN,
        },
        steps_to_best_baseline: None,
        paper_1m: None,
        curve,
        run_curves: curves,
    };
    let last = summary.curve.xs.last().copied().unwrap_or(f64::NAN);
    summary.set_final(last);
    Ok(summary)
}

impl AlgoSummary {
    /// The final returns at `step`: each run's smoothed curve there, their mean ± s.e. and IQM.
    fn set_final(&mut self, step: f64) {
        self.final_step = step;
        self.final_per_run = self
            .run_curves
            .iter()
            .filter_map(|c| stats::interpolate(c, step))
            .collect();
        (self.final_mean, self.final_stderr) = stats::mean_stderr(&self.final_per_run);
        self.final_iqm = stats::stratified_bootstrap(
            std::slice::from_ref(&self.final_per_run),
            stats::iqm,
            BOOTSTRAP_REPS,
            BOOTSTRAP_SEED,
        );
    }
}

/// Each algorithm's first run's `config.toml`.
fn hyperparameters(req: &Request) -> Vec<Hyperparameters> {
    let mut algos: Vec<&str> = Vec::new();
    for run in req.runs {
        if !algos.contains(&run.algo.as_str()) {
            algos.push(&run.algo);
        }
    }
    ordered(algos.into_iter(), &req.settings.algos)
        .into_iter()
        .filter_map(|algo| {
            let run = req.runs.iter().find(|r| r.algo == algo)?;
            let text =
                fs::read_to_string(req.runs_dir.join(run.name()).join("config.toml")).ok()?;
            Some(Hyperparameters {
                algo: algo.to_owned(),
                run: run.name(),
                config_toml: text,
            })
        })
        .collect()
}

/// The algorithms in their usual order (and colours).
const ALGO_ORDER: [&str; 6] = ["sa", "ppo", "dac", "ahp", "ppoc", "oc"];

/// Position of `algo` in [`ALGO_ORDER`] (unknown algorithms after, in name order).
pub fn algo_rank(algo: &str) -> (usize, String) {
    let i = ALGO_ORDER
        .iter()
        .position(|a| *a == algo)
        .unwrap_or(ALGO_ORDER.len());
    (i, algo.to_owned())
}

/// The seed of every bootstrap in a report (reports are reproducible).
const BOOTSTRAP_SEED: u64 = 20_211_129;

/// Winner, best baseline, steps to reach it, and SA's steps relative to DAC+PPO's.
fn compare(env: &str, mut algos: Vec<AlgoSummary>) -> EnvSummary {
    // Every algorithm is compared at the same step: the earliest final step among them (they
    // differ when some runs are unfinished, or by up to a grid step otherwise).
    let common = algos
        .iter()
        .map(|a| a.final_step)
        .filter(|x| x.is_finite())
        .fold(f64::INFINITY, f64::min);
    if common.is_finite() {
        for a in &mut algos {
            if a.final_step != common {
                a.set_final(common);
            }
        }
    }
    let mut ranked: Vec<&AlgoSummary> = algos.iter().filter(|a| a.final_mean.is_finite()).collect();
    ranked.sort_by(|a, b| b.final_mean.total_cmp(&a.final_mean));
    let best_algo = ranked.first().map(|a| a.algo.clone());
    // Whether the winner's IQM interval overlaps the runner-up's; no claim from single runs.
    let winner_ci_overlaps_runner_up = match (ranked.first(), ranked.get(1)) {
        (Some(w), Some(r)) if w.n_runs >= 2 && r.n_runs >= 2 => {
            let (a, b) = (&w.final_iqm, &r.final_iqm);
            Some(a.low <= b.high && b.low <= a.high)
        }
        _ => None,
    };
    let best_baseline = ranked
        .iter()
        .find(|a| a.algo != "sa")
        .map(|a| (a.algo.clone(), a.final_mean));
    if let Some((_, target)) = &best_baseline {
        for a in &mut algos {
            a.steps_to_best_baseline = stats::steps_to_reach(&a.curve, *target);
        }
    }
    // The paper's claim: SA reaches DAC+PPO's final return in about 40% of DAC+PPO's steps.
    let find = |name: &str| algos.iter().find(|a| a.algo == name);
    let sa_steps_fraction_of_dac = match (find("sa"), find("dac")) {
        (Some(sa), Some(dac)) if dac.final_mean.is_finite() && dac.final_step > 0.0 => {
            stats::steps_to_reach(&sa.curve, dac.final_mean).map(|s| s / dac.final_step)
        }
        _ => None,
    };
    let stem = file_safe(env);
    EnvSummary {
        env: env.to_owned(),
        best_algo,
        winner_ci_overlaps_runner_up,
        best_baseline,
        sa_steps_fraction_of_dac,
        figure_png: format!("figures/{stem}.png"),
        figure_svg: format!("figures/{stem}.svg"),
        algos,
    }
}

/// The learning-curve figure of one env, with the published curves dashed when given.
fn draw_env(env: &EnvSummary, req: &Request, figures_dir: &Path, grid: u64) -> Result<()> {
    // Each algorithm keeps its colour in every figure and report.
    let colour = |algo: &str| {
        ALGO_ORDER
            .iter()
            .position(|a| *a == algo)
            .unwrap_or_else(|| {
                ALGO_ORDER.len()
                    + req
                        .settings
                        .algos
                        .iter()
                        .position(|a| a == algo)
                        .unwrap_or(0)
            })
    };
    let max_step = env
        .algos
        .iter()
        .map(|a| a.final_step)
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let published: Vec<(String, Band, usize)> = env
        .algos
        .iter()
        .filter_map(|a| {
            let r = req.reference?;
            let band = r.band(&env.env, &a.algo, grid.max(10_000), max_step)?;
            let label = reference::paper_label(&a.algo)?;
            Some((format!("{label} (paper, gym v2)"), band, colour(&a.algo)))
        })
        .collect();
    let mut series: Vec<Series> = env
        .algos
        .iter()
        .map(|a| Series {
            label: &a.algo,
            band: &a.curve,
            colour: colour(&a.algo),
            dashed: false,
        })
        .collect();
    series.extend(published.iter().map(|(label, band, c)| Series {
        label,
        band,
        colour: *c,
        dashed: true,
    }));
    let stem = file_safe(&env.env);
    plot::plot_env(
        &env.env,
        &series,
        &figures_dir.join(format!("{stem}.png")),
        &figures_dir.join(format!("{stem}.svg")),
    )
    .with_context(|| format!("cannot draw the figure for {}", env.env))
}

/// Per algorithm: IQM over all envs' runs of final returns min-max normalised per env (0 = the
/// worst run of any algorithm on that env, 1 = the best), with a stratified bootstrap over envs.
fn aggregate_iqm(envs: &[EnvSummary], order: &[String]) -> Vec<AggregateIqm> {
    let mut per_algo: BTreeMap<&str, Vec<Vec<f64>>> = BTreeMap::new();
    // Envs where fewer than two algorithms ran say nothing about their order: left out.
    for env in envs.iter().filter(|e| e.algos.len() >= 2) {
        let all = env
            .algos
            .iter()
            .flat_map(|a| a.final_per_run.iter().copied());
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        if !(hi > lo) {
            continue;
        }
        for a in &env.algos {
            let normalised = a
                .final_per_run
                .iter()
                .map(|v| (v - lo) / (hi - lo))
                .collect();
            per_algo.entry(&a.algo).or_default().push(normalised);
        }
    }
    let names = ordered(per_algo.keys().copied(), order);
    names
        .into_iter()
        .map(|algo| {
            let interval = stats::stratified_bootstrap(
                &per_algo[algo],
                stats::iqm,
                BOOTSTRAP_REPS,
                BOOTSTRAP_SEED,
            );
            AggregateIqm {
                algo: algo.to_owned(),
                n_envs: per_algo[algo].len(),
                iqm: interval,
            }
        })
        .collect()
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

fn fmt_interval(i: &Interval) -> String {
    if i.low.is_finite() && i.high.is_finite() {
        format!(
            "{} [{}, {}]",
            fmt_num(i.estimate),
            fmt_num(i.low),
            fmt_num(i.high)
        )
    } else {
        fmt_num(i.estimate)
    }
}

fn fmt_paper(p: &Option<PaperNumber>) -> String {
    match p {
        Some(p) => format!("{} ± {} (n={})", fmt_num(p.mean), fmt_num(p.stderr), p.n),
        None => "–".into(),
    }
}

fn markdown(s: &Summary) -> String {
    let mut md = String::new();
    let set = &s.settings;
    let _ = writeln!(md, "# Reproduction report: scale `{}`\n", set.scale);
    let _ = writeln!(md, "## Settings\n");
    let _ = writeln!(md, "| setting | value |\n|---|---|");
    let _ = writeln!(md, "| scale | {} |", set.scale);
    if let Some(suite) = &set.suite {
        let _ = writeln!(md, "| suite | {suite} |");
    }
    let _ = writeln!(md, "| algorithms | {} |", set.algos.join(", "));
    let _ = writeln!(md, "| environments | {} |", set.envs.join(", "));
    let seeds: Vec<String> = set.seeds.iter().map(u64::to_string).collect();
    let _ = writeln!(md, "| seeds | {} |", seeds.join(", "));
    let _ = writeln!(md, "| steps per run | {} |", set.steps);
    if let Some(jobs) = set.jobs {
        let _ = writeln!(md, "| parallel runs | {jobs} (one thread each) |");
    }
    let _ = writeln!(md, "| runs directory | `{}` |", set.runs_dir);
    if !set.sets.is_empty() {
        let _ = writeln!(md, "| settings of every run | `{}` |", set.sets.join(" "));
    }
    let _ = writeln!(
        md,
        "| hyperparameters | each run's resolved `config.toml` in its run directory |"
    );
    let _ = writeln!(md, "| grid step | {} |\n", s.statistic.grid_step);

    let _ = writeln!(md, "## Statistic\n");
    let _ = writeln!(
        md,
        "Curves: {}. Band and ± : {}. The final return is the last point of the curve; a run's \
         final return is its own smoothed curve there.\n",
        s.statistic.description, s.statistic.band
    );
    let _ = writeln!(
        md,
        "IQM: interquartile mean of the runs' final returns (`scipy.stats.trim_mean(x, 0.25)`), \
         with a 95% percentile interval from {BOOTSTRAP_REPS} stratified-bootstrap resamples \
         of the runs (rliable's method). *Steps to best baseline*: the first grid step at which \
         the algorithm's mean curve reaches the final return of the best algorithm other than \
         SA. *Paper, 1M*: the same statistic at 1M steps from the SA authors' published runs \
         (gym v2 / MuJoCo 2.0, the paper's hyperparameters; {}). Our environments differ (rapier \
         or Gymnasium v5), and our runs may be shorter than 1M steps: compare orderings and \
         rough magnitudes, not the numbers.\n",
        s.paper_source
    );
    if let Some(src) = &s.reference_curves {
        let _ = writeln!(
            md,
            "Dashed curves: the published runs from `{src}`, same statistic, cut at our last step.\n"
        );
    }

    let _ = writeln!(md, "## Results\n");
    for env in &s.envs {
        let _ = writeln!(md, "### {}\n", env.env);
        let target = match &env.best_baseline {
            Some((algo, ret)) => format!("steps to {algo}'s {}", fmt_num(*ret)),
            None => "steps to best baseline".into(),
        };
        let _ = writeln!(
            md,
            "| algorithm | n | final step | final return (mean ± s.e.) | IQM [95% CI] | {target} | paper, 1M (gym v2) |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|");
        for a in &env.algos {
            let win = env.best_algo.as_deref() == Some(a.algo.as_str());
            let name = if win {
                format!("**{}**", a.algo)
            } else {
                a.algo.clone()
            };
            let _ = writeln!(
                md,
                "| {name} | {} | {} | {} ± {} | {} | {} | {} |",
                a.n_runs,
                fmt_step(a.final_step),
                fmt_num(a.final_mean),
                fmt_num(a.final_stderr),
                fmt_interval(&a.final_iqm),
                match (&env.best_baseline, a.steps_to_best_baseline) {
                    (None, _) => "–".into(),
                    (Some(_), None) => "never".into(),
                    (Some(_), Some(x)) => fmt_step(x),
                },
                fmt_paper(&a.paper_1m),
            );
        }
        let best = env.best_algo.as_deref().unwrap_or("n/a");
        let sep = match env.winner_ci_overlaps_runner_up {
            Some(true) => {
                " (its IQM interval overlaps the runner-up's: not separated by these runs)"
            }
            Some(false) => " (its IQM interval lies above the runner-up's)",
            None => "",
        };
        let _ = writeln!(md, "\nWinner: **{best}**{sep}.");
        if let Some(f) = env.sa_steps_fraction_of_dac {
            let _ = writeln!(
                md,
                "SA reaches DAC+PPO's final return in {:.0}% of DAC+PPO's steps \
                 (the paper: about 40% on HalfCheetah and Swimmer).",
                100.0 * f
            );
        }
        let _ = writeln!(
            md,
            "\n![{}]({})\n\nFigure: [PNG]({}) · [SVG]({})\n",
            env.env, env.figure_png, env.figure_png, env.figure_svg
        );
    }

    if !s.aggregate_iqm.is_empty() && s.envs.len() > 1 {
        let _ = writeln!(md, "## All environments together\n");
        let _ = writeln!(
            md,
            "IQM of final returns normalised per environment (0 = the worst run of any \
             algorithm there, 1 = the best; environments where only one algorithm ran are left \
             out), 95% stratified-bootstrap interval (resampling runs within each environment).\n"
        );
        let _ = writeln!(
            md,
            "| algorithm | envs | normalised IQM [95% CI] |\n|---|---|---|"
        );
        for a in &s.aggregate_iqm {
            let _ = writeln!(
                md,
                "| {} | {} | {} |",
                a.algo,
                a.n_envs,
                fmt_interval(&a.iqm)
            );
        }
        md.push('\n');
    }

    if !s.skill_analyses.is_empty() {
        let _ = writeln!(md, "## Skill analysis (paper §4.2–4.3, A.3)\n");
        for sk in &s.skill_analyses {
            let _ = writeln!(md, "### {} (`{}`)\n", sk.env, sk.run);
            for note in &sk.notes {
                let _ = writeln!(md, "- {note}");
            }
            if !sk.notes.is_empty() {
                md.push('\n');
            }
            for (caption, path) in &sk.figures {
                let _ = writeln!(md, "![{caption}]({path})\n\n*{caption}*\n");
            }
        }
    }

    if !s.hyperparameters.is_empty() {
        let _ = writeln!(md, "## Hyperparameters\n");
        let _ = writeln!(
            md,
            "Every setting of each algorithm, as its first run resolved it (`config.toml` in each \
             run directory; runs of one algorithm differ only in env and seed).\n"
        );
        for h in &s.hyperparameters {
            let _ = writeln!(
                md,
                "<details><summary>{} (<code>{}</code>)</summary>\n\n```toml\n{}\n```\n\n</details>\n",
                h.algo,
                h.run,
                h.config_toml.trim_end()
            );
        }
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
            let parts = match s.invocations {
                Some(n) if n > 1 => format!(" (summed over the {n} invocations that ran it)"),
                _ => String::new(),
            };
            let _ = writeln!(
                md,
                "- wall time of the grid: {t:.1} s ({}){parts}",
                crate::grid::format_duration(t)
            );
        }
        None => {
            let _ = writeln!(
                md,
                "- wall time of the grid: not recorded (runs plotted without their `timing.json`)"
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
            let _ = writeln!(md, "- grid throughput: n/a (no env steps recorded)");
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
            suite: Some("rapier".into()),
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
                invocations: 1,
            }),
            out_dir: &root,
            reference: None,
            paper: &[],
            paper_source: "none".into(),
            skills: &[],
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
        assert!(md.contains("Winner: **sa**"));
        assert!(md.contains("IQM [95% CI]"));
        // sa's best baseline is ppo (final about -1000 + 30*10 + 1 = -699): sa starts above it.
        assert!(env.algos[0].steps_to_best_baseline.is_some());
        assert_eq!(
            env.best_baseline.as_ref().map(|b| b.0.as_str()),
            Some("ppo")
        );
        assert_eq!(env.algos[0].final_per_run.len(), 2);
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
