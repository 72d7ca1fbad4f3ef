//! The report of a grid of runs: `report.md`, `summary.json` and one figure
//! per environment under `figures/`.

mod compare;
mod existing;
mod markdown;
#[cfg(test)]
mod tests;
mod transfer;

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};
use sa_run::{RunPaths, write_atomic};
use serde::Serialize;

use crate::reference::{self, PaperNumber, Reference};
use crate::runs::{RunSpec, algo_of};
use crate::stats::{self, Band, Interval, WINDOW};

pub use compare::algo_rank;
use compare::{aggregate_iqm, compare, draw_env, horizon_iqm, summarise_algo};
pub use existing::report_existing;
pub use markdown::format_duration;
use markdown::markdown;
pub use transfer::{PairAlgo, PairSummary, TaskFinal, switch_of};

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
    /// Environment steps the invocations trained (all runs together; a run resumed by a later
    /// invocation counts in each for what each trained).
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
    /// The paper's numbers at 1M steps (from `--reference`, else the embedded table,
    /// [`reference::paper_numbers`]).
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
    /// The same for AHP+PPO.
    pub sa_steps_fraction_of_ahp: Option<f64>,
    /// SA's final mean return over each form of DAC+PPO's and AHP+PPO's (positive returns
    /// only): the paper's HumanoidStandup claim, "240 % better".
    pub sa_over: Vec<(String, f64)>,
    pub figure_png: String,
    pub figure_svg: String,
    pub algos: Vec<AlgoSummary>,
}

/// The normalised IQM over one of the paper's two classes of MuJoCo tasks (§4.1): the four
/// infinite-horizon tasks (no early termination), where the paper says SA leads by a large
/// margin, and the six finite-horizon ones, where it says SA is comparable to the best baseline.
#[derive(Debug, Serialize)]
pub struct HorizonIqm {
    pub horizon: Horizon,
    pub envs: Vec<String>,
    pub algos: Vec<AggregateIqm>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Horizon {
    /// HalfCheetah, Swimmer, Reacher, HumanoidStandup: episodes end at the time limit only.
    Infinite,
    /// Hopper, Walker2d, Ant, Humanoid, InvertedPendulum, InvertedDoublePendulum: episodes
    /// also end when the body falls.
    Finite,
}

impl Horizon {
    /// The class of one of the paper's MuJoCo tasks (a Gymnasium id or its rapier version);
    /// `None` for any other env.
    pub fn of(env: &str) -> Option<Horizon> {
        let name = env.strip_prefix("rapier/").unwrap_or(env);
        let base = name.rsplit_once("-v").map_or(name, |(b, _)| b);
        match base {
            "HalfCheetah" | "Swimmer" | "Reacher" | "HumanoidStandup" => Some(Horizon::Infinite),
            "Hopper"
            | "Walker2d"
            | "Ant"
            | "Humanoid"
            | "InvertedPendulum"
            | "InvertedDoublePendulum" => Some(Horizon::Finite),
            _ => None,
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Horizon::Infinite => "the infinite-horizon tasks",
            Horizon::Finite => "the finite-horizon tasks",
        }
    }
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
    /// [`Summary::aggregate_iqm`] per class of task, when the grid has tasks of both classes.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub horizon_iqm: Vec<HorizonIqm>,
    pub reference_curves: Option<String>,
    pub paper_source: String,
    /// Per algorithm: the resolved `config.toml` of its first run (every hyperparameter).
    pub hyperparameters: Vec<Hyperparameters>,
    pub skill_analyses: Vec<SkillSection>,
    pub wall_time_s: Option<f64>,
    pub invocations: Option<u64>,
    /// The env steps of the reported runs, each run's once (from its `status.json`), whichever
    /// invocation trained them.
    pub env_steps: u64,
    /// The env steps the grid's invocations trained (`timing.json`), and their rate over the
    /// invocations' wall time.
    pub env_steps_trained: Option<u64>,
    pub env_steps_per_s: Option<f64>,
    pub machine: Machine,
    pub failed_runs: Vec<String>,
    pub envs: Vec<EnvSummary>,
    /// Transfer pairs (runs that switch task), each with both tasks' results.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub transfer: Vec<PairSummary>,
    /// Per algorithm: the IQM of the task-2 finals over every pair, normalised per pair.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub transfer_iqm: Vec<AggregateIqm>,
    /// Where the authors' transfer numbers came from (with `transfer`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transfer_source: Option<String>,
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
    // An algorithm's labelled variants are groups of their own (`sa-two_phase`).
    // Runs that switch task are the transfer section's; the others are reported per env.
    let mut groups: BTreeMap<&str, BTreeMap<String, Vec<&RunSpec>>> = BTreeMap::new();
    let mut switching = Vec::new();
    for run in req.runs {
        if let Some((then_env, switch_at)) = transfer::switch_of(req.runs_dir, run) {
            switching.push((run, then_env, switch_at));
            continue;
        }
        groups
            .entry(&run.env)
            .or_default()
            .entry(run.group())
            .or_default()
            .push(run);
    }
    let env_order = ordered(groups.keys().copied(), &req.settings.envs);

    let mut envs = Vec::new();
    for env in env_order {
        let by_algo = &groups[env];
        let mut algos = Vec::new();
        for algo in ordered(by_algo.keys().map(String::as_str), &req.settings.algos) {
            let mut a = summarise_algo(algo, &by_algo[algo], req.runs_dir, grid)?;
            a.paper_1m = reference::lookup(req.paper, env, algo_of(algo)).cloned();
            algos.push(a);
        }
        let env_summary = compare(env, algos);
        draw_env(&env_summary, req, &figures_dir, grid)?;
        envs.push(env_summary);
    }
    let aggregate_iqm = aggregate_iqm(&envs, &req.settings.algos);
    let horizon_iqm = horizon_iqm(&envs, &req.settings.algos);
    let (transfer, transfer_source) = if switching.is_empty() {
        (Vec::new(), None)
    } else {
        let (pairs, source) = transfer::summarise_pairs(req, &switching, &figures_dir, grid)?;
        (pairs, Some(source))
    };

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
        env_steps: req
            .runs
            .iter()
            .filter_map(|r| sa_run::Status::of_run(&req.runs_dir.join(r.name())))
            .map(|s| s.global_step)
            .sum(),
        env_steps_trained: req.timing.map(|t| t.env_steps),
        env_steps_per_s: req
            .timing
            .filter(|t| t.wall_time_s > 0.0 && t.env_steps > 0)
            .map(|t| t.env_steps as f64 / t.wall_time_s),
        machine: machine(),
        failed_runs: req.failed.to_vec(),
        aggregate_iqm,
        horizon_iqm,
        reference_curves: req.reference.map(|r| r.source.clone()),
        paper_source: req.paper_source.clone(),
        skill_analyses: req.skills.to_vec(),
        hyperparameters: hyperparameters(req),
        envs,
        transfer_iqm: transfer::pooled_task2(&transfer, &req.settings.algos),
        transfer,
        transfer_source,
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
pub(crate) fn ordered<'a>(
    items: impl Iterator<Item = &'a str>,
    preferred: &[String],
) -> Vec<&'a str> {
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

/// Each algorithm's first run's `config.toml`.
fn hyperparameters(req: &Request) -> Vec<Hyperparameters> {
    let mut algos: Vec<String> = Vec::new();
    for run in req.runs {
        if !algos.contains(&run.group()) {
            algos.push(run.group());
        }
    }
    ordered(algos.iter().map(String::as_str), &req.settings.algos)
        .into_iter()
        .filter_map(|algo| {
            let run = req.runs.iter().find(|r| r.group() == algo)?;
            let text =
                fs::read_to_string(RunPaths::new(req.runs_dir.join(run.name())).config()).ok()?;
            Some(Hyperparameters {
                algo: algo.to_owned(),
                run: run.name(),
                config_toml: text,
            })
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
