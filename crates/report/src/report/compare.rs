//! Per env: each algorithm's curve and final returns, the winner, the best baseline and the
//! steps to reach it; over envs: the aggregate IQM; the env's figure.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use sa_run::metrics::EPISODIC_RETURN;
use sa_run::{Algo, RunPaths};

use super::{AggregateIqm, AlgoSummary, EnvSummary, Horizon, HorizonIqm, Request, ordered};
use crate::plot::{self, Series};
use crate::reference;
use crate::runs::{self, RunSpec, algo_of, file_safe};
use crate::stats::{self, BOOTSTRAP_REPS, Band, Interval, WINDOW};

pub(super) fn summarise_algo(
    algo: &str,
    runs: &[&RunSpec],
    runs_dir: &Path,
    grid: u64,
) -> Result<AlgoSummary> {
    let mut curves = Vec::new();
    let mut names = Vec::new();
    for run in runs {
        let name = run.name();
        let metrics = RunPaths::new(runs_dir.join(&name)).metrics_csv();
        let episodes = runs::read_episode_returns(&metrics)?;
        if episodes.is_empty() {
            eprintln!(
                "warning: {} has no {} rows; run {name} is left out of the report",
                metrics.display(),
                EPISODIC_RETURN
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

/// The position of `algo` in the usual order ([`Algo::ALL`]), which also picks its colour.
pub(super) fn algo_position(algo: &str) -> Option<usize> {
    Algo::ALL.iter().position(|a| a.name() == algo)
}

/// Sort key of `algo`: its position in [`Algo::ALL`] (unknown algorithms after, in name order).
pub fn algo_rank(algo: &str) -> (usize, String) {
    let i = algo_position(algo_of(algo)).unwrap_or(Algo::ALL.len());
    (i, algo.to_owned())
}

/// The seed of every bootstrap in a report (reports are reproducible).
pub(super) const BOOTSTRAP_SEED: u64 = 20_211_129;

/// Winner, best baseline, steps to reach it, and SA's steps relative to DAC+PPO's.
pub(super) fn compare(env: &str, mut algos: Vec<AlgoSummary>) -> EnvSummary {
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
        .find(|a| algo_of(&a.algo) != "sa")
        .map(|a| (a.algo.clone(), a.final_mean));
    if let Some((_, target)) = &best_baseline {
        for a in &mut algos {
            a.steps_to_best_baseline = stats::steps_to_reach(&a.curve, *target);
        }
    }
    // The paper's claim: SA reaches DAC+PPO's final return in about 40% of DAC+PPO's steps.
    // The algorithm itself, else its default form's variant (`sa-paper`, `dac-exact` in
    // `ablation`: not `dac-compat`, which sorts first), else its first variant.
    let find = |name: &str, default_label: &str| {
        let default = format!("{name}-{default_label}");
        let by_name = |want: &str| algos.iter().find(|a| a.algo == want);
        by_name(name)
            .or_else(|| by_name(&default))
            .or_else(|| algos.iter().find(|a| algo_of(&a.algo) == name))
    };
    let sa = find("sa", "paper");
    let fraction_of = |baseline: Option<&AlgoSummary>| match (sa, baseline) {
        (Some(sa), Some(b)) if b.final_mean.is_finite() && b.final_step > 0.0 => {
            stats::steps_to_reach(&sa.curve, b.final_mean).map(|s| s / b.final_step)
        }
        _ => None,
    };
    let sa_steps_fraction_of_dac = fraction_of(find("dac", "exact"));
    let sa_steps_fraction_of_ahp = fraction_of(find("ahp", ""));
    // The paper's HumanoidStandup claim ("240 % better" than DAC+PPO and AHP+PPO): SA's final
    // mean over each option baseline's, every form of it.
    let sa_over: Vec<(String, f64)> = match sa {
        Some(sa) if sa.final_mean > 0.0 => algos
            .iter()
            .filter(|a| matches!(algo_of(&a.algo), "dac" | "ahp") && a.final_mean > 0.0)
            .map(|a| (a.algo.clone(), sa.final_mean / a.final_mean))
            .collect(),
        _ => Vec::new(),
    };
    let stem = file_safe(env);
    EnvSummary {
        env: env.to_owned(),
        best_algo,
        winner_ci_overlaps_runner_up,
        best_baseline,
        sa_steps_fraction_of_dac,
        sa_steps_fraction_of_ahp,
        sa_over,
        figure_png: format!("figures/{stem}.png"),
        figure_svg: format!("figures/{stem}.svg"),
        algos,
    }
}

/// The learning-curve figure of one env, with the published curves dashed when given.
pub(super) fn draw_env(
    env: &EnvSummary,
    req: &Request,
    figures_dir: &Path,
    grid: u64,
) -> Result<()> {
    let colour = |algo: &str| group_colour(&req.settings.algos, algo);
    let max_step = env
        .algos
        .iter()
        .map(|a| a.final_step)
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let ours: Vec<(&str, &Band)> = env
        .algos
        .iter()
        .map(|a| (a.algo.as_str(), &a.curve))
        .collect();
    let published = published_once(&ours, &colour, |algo| {
        let band = req
            .reference?
            .band(&env.env, algo, grid.max(10_000), max_step)?;
        Some((
            format!("{} (paper, gym v2)", reference::paper_label(algo)?),
            band,
        ))
    });
    let series = figure_series(&ours, &published, &colour);
    let stem = file_safe(&env.env);
    plot::plot_env(
        &env.env,
        &series,
        &figures_dir.join(format!("{stem}.png")),
        &figures_dir.join(format!("{stem}.svg")),
    )
    .with_context(|| format!("cannot draw the figure for {}", env.env))
}

/// The authors' curve of each algorithm of `groups` once (its first group's colour), from
/// `band_of(algo)`: `(label, band)`.
pub(super) fn published_once(
    groups: &[(&str, &Band)],
    colour: &dyn Fn(&str) -> usize,
    band_of: impl Fn(&str) -> Option<(String, Band)>,
) -> Vec<(String, Band, usize)> {
    let mut drawn: Vec<&str> = Vec::new();
    groups
        .iter()
        .filter_map(|&(group, _)| {
            let algo = algo_of(group);
            if drawn.contains(&algo) {
                return None;
            }
            drawn.push(algo);
            let (label, band) = band_of(algo)?;
            Some((label, band, colour(group)))
        })
        .collect()
}

/// A figure's series: our groups' curves solid, then the published ones dashed.
pub(super) fn figure_series<'a>(
    ours: &[(&'a str, &'a Band)],
    published: &'a [(String, Band, usize)],
    colour: &dyn Fn(&str) -> usize,
) -> Vec<Series<'a>> {
    let solid = ours.iter().map(|&(label, band)| Series {
        label,
        band,
        colour: colour(label),
        dashed: false,
    });
    let dashed = published.iter().map(|(label, band, c)| Series {
        label,
        band,
        colour: *c,
        dashed: true,
    });
    solid.chain(dashed).collect()
}

/// The colour of a report group: each algorithm keeps its colour in every figure and report;
/// with labelled variants in the grid (`groups`), each group its own by its place in the list.
pub(super) fn group_colour(groups: &[String], algo: &str) -> usize {
    let place = |algo: &str| groups.iter().position(|a| a == algo);
    let variants = groups.iter().any(|a| algo_of(a) != a.as_str());
    match (variants, algo_position(algo)) {
        (false, Some(i)) => i,
        (false, None) => Algo::ALL.len() + place(algo).unwrap_or(0),
        (true, _) => place(algo).unwrap_or(groups.len()),
    }
}

/// Per algorithm: IQM over all envs' runs of final returns min-max normalised per env (0 = the
/// worst run of any algorithm on that env, 1 = the best), with a stratified bootstrap over envs.
pub(super) fn aggregate_iqm(envs: &[EnvSummary], order: &[String]) -> Vec<AggregateIqm> {
    pooled_iqm(envs.iter().map(finals), order)
}

/// Each algorithm's per-run final returns on `env`.
fn finals(env: &EnvSummary) -> Vec<(&str, &[f64])> {
    env.algos
        .iter()
        .map(|a| (a.algo.as_str(), a.final_per_run.as_slice()))
        .collect()
}

/// [`aggregate_iqm`] over each class of the paper's MuJoCo tasks ([`Horizon`]), when `envs`
/// hold tasks of both; empty otherwise.
pub(super) fn horizon_iqm(envs: &[EnvSummary], order: &[String]) -> Vec<HorizonIqm> {
    let class = |h: Horizon| -> Vec<&EnvSummary> {
        envs.iter()
            .filter(|e| Horizon::of(&e.env) == Some(h) && e.algos.len() >= 2)
            .collect()
    };
    let (inf, fin) = (class(Horizon::Infinite), class(Horizon::Finite));
    if inf.is_empty() || fin.is_empty() {
        return Vec::new();
    }
    [(Horizon::Infinite, inf), (Horizon::Finite, fin)]
        .into_iter()
        .map(|(horizon, envs)| HorizonIqm {
            horizon,
            envs: envs.iter().map(|e| e.env.clone()).collect(),
            algos: pooled_iqm(envs.iter().copied().map(finals), order),
        })
        .collect()
}

/// Per algorithm: IQM over the runs of every task of `tasks` (each task: each algorithm's
/// per-run finals), min-max normalised per task (0 = the worst run of any algorithm on that
/// task, 1 = the best), with a stratified bootstrap over tasks. Tasks where fewer than two
/// algorithms ran say nothing about their order, and are left out.
pub(super) fn pooled_iqm<'a>(
    tasks: impl IntoIterator<Item = Vec<(&'a str, &'a [f64])>>,
    order: &[String],
) -> Vec<AggregateIqm> {
    let mut per_algo: BTreeMap<&str, Vec<Vec<f64>>> = BTreeMap::new();
    for task in tasks.into_iter().filter(|t| t.len() >= 2) {
        let all = task.iter().flat_map(|(_, runs)| runs.iter().copied());
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        // Also when the finals are NaN (no order at all).
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            continue;
        }
        for (algo, runs) in &task {
            let normalised = runs.iter().map(|v| (v - lo) / (hi - lo)).collect();
            per_algo.entry(algo).or_default().push(normalised);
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
