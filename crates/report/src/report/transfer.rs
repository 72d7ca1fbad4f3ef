//! The transfer section of a report (the paper's §4.4 and Figure 5): per pair of tasks (runs that
//! train on `env` and, from step `switch_at` on, on `then_env`), both tasks' curves on one axis
//! with the switch marked, each algorithm's final return on task 1 (at the switch) and on task 2
//! (at the end) with IQM and bootstrap intervals, the ranking on task 2, and the SA authors'
//! numbers beside ours.
//!
//! Each task's curve is the paper's statistic over that task's episodes alone (an episode
//! belongs to task 1 when it finished at or before the switch): so the first point of task 2 is
//! never a mean over task-1 episodes. A run's final return on a task is the mean of its last 20
//! episodes of that task finished by the task's end, the statistic of the authors' table.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result};
use sa_run::RunPaths;
use sa_run::metrics::{ACTION_STD, SKILL_ENTROPY};
use serde::Serialize;

use super::compare::{BOOTSTRAP_SEED, figure_series, group_colour, pooled_iqm, published_once};
use super::{AggregateIqm, Request, ordered};
use crate::plot;
use crate::reference::transfer::{TASK_ENDS, lookup_at, pair_key, transfer_numbers};
use crate::reference::{PaperNumber, paper_label};
use crate::runs::{self, RunSpec, algo_of, file_safe};
use crate::stats::{self, BOOTSTRAP_REPS, Band, Curve, Interval, WINDOW};

/// Where a run switches task, from its `config.toml` (None: a run on one task).
pub fn switch_of(runs_dir: &Path, run: &RunSpec) -> Option<(String, u64)> {
    let text = fs::read_to_string(RunPaths::new(runs_dir.join(run.name())).config()).ok()?;
    sa_run::config::task_switch(&text)
}

/// The final returns of one algorithm on one task of a pair.
#[derive(Debug, Clone, Serialize)]
pub struct TaskFinal {
    /// The step the returns are taken at (the switch, or the pair's last common step).
    pub step: f64,
    /// Each run's mean of its last 20 episodes of this task finished by `step`.
    pub per_run: Vec<f64>,
    pub mean: f64,
    pub stderr: f64,
    pub iqm: Interval,
    /// The authors' number at the end of this task (1M or 2M steps), when they ran the pair.
    pub authors: Option<PaperNumber>,
}

/// One run of a pair: its policy diagnostics at the switch beside its final return on task 2
/// (a policy whose action std collapsed during task 1 explores little on task 2).
#[derive(Debug, Clone, Serialize)]
pub struct RunAtSwitch {
    pub name: String,
    /// `policy/action_std` at the last iteration at or before the switch, and at the end.
    pub action_std_at_switch: Option<f64>,
    pub action_std_at_end: Option<f64>,
    /// `policy/skill_entropy` at the last iteration at or before the switch.
    pub skill_entropy_at_switch: Option<f64>,
    /// The run's final return on task 2 (as [`TaskFinal::per_run`]).
    pub task2: Option<f64>,
}

#[derive(Debug, Serialize)]
pub struct PairAlgo {
    pub algo: String,
    pub n_runs: usize,
    pub runs: Vec<String>,
    /// Each run's diagnostics at the switch, in `runs`' order.
    pub at_switch: Vec<RunAtSwitch>,
    pub task1: TaskFinal,
    pub task2: TaskFinal,
    /// Place by mean final return on task 2 (1 = best) among this pair's algorithms.
    pub rank_task2: usize,
    /// Mean ± standard error over runs: task 1's grid points, then task 2's.
    pub curve: Band,
}

#[derive(Debug, Serialize)]
pub struct PairSummary {
    pub env: String,
    pub then_env: String,
    pub switch_at: u64,
    /// The authors' name of the pair (`cheetah-run->backward`), when they ran it.
    pub authors_pair: Option<String>,
    /// SA's place on task 2 here, and among the same algorithms in the authors' runs.
    pub sa_rank_task2: Option<usize>,
    pub authors_sa_rank_task2: Option<usize>,
    pub figure_png: String,
    pub figure_svg: String,
    pub algos: Vec<PairAlgo>,
}

/// Every pair among `runs` (each with its switch), summarised and drawn into `figures_dir`.
/// Returns the pairs and where the authors' numbers came from.
pub(super) fn summarise_pairs(
    req: &Request,
    runs: &[(&RunSpec, String, u64)],
    figures_dir: &Path,
    grid: u64,
) -> Result<(Vec<PairSummary>, String)> {
    let (authors, source) = transfer_numbers(req.reference)?;
    let mut pairs: BTreeMap<(&str, &str, u64), BTreeMap<String, Vec<&RunSpec>>> = BTreeMap::new();
    for (run, then_env, switch_at) in runs {
        pairs
            .entry((run.env.as_str(), then_env.as_str(), *switch_at))
            .or_default()
            .entry(run.group())
            .or_default()
            .push(run);
    }
    let mut out = Vec::new();
    for ((env, then_env, switch_at), by_algo) in pairs {
        let authors_pair = pair_key(env, then_env);
        let mut per_algo = Vec::new();
        for algo in ordered(by_algo.keys().map(String::as_str), &req.settings.algos) {
            per_algo.push((algo, read_phases(&by_algo[algo], req.runs_dir, switch_at)?));
        }
        // Task 2 is compared at the last step every run of the pair reached.
        let end = per_algo
            .iter()
            .flat_map(|(_, runs)| runs.iter().filter_map(|r| r.task2.xs.last().copied()))
            .fold(f64::INFINITY, f64::min);
        let mut algos: Vec<PairAlgo> = per_algo
            .into_iter()
            .filter(|(_, runs)| !runs.is_empty())
            .map(|(algo, runs)| {
                let look = |i: usize| {
                    let pair = authors_pair.as_deref()?;
                    lookup_at(&authors, pair, algo_of(algo), TASK_ENDS[i]).cloned()
                };
                let task1 = task_final(runs.iter().map(|r| &r.task1), switch_at as f64, look(0));
                let task2 = task_final(runs.iter().map(|r| &r.task2), end, look(1));
                let mut curve = stats::aggregate(
                    &runs.iter().map(|r| r.task1.clone()).collect::<Vec<_>>(),
                    grid,
                );
                let after = stats::aggregate(
                    &runs.iter().map(|r| r.task2.clone()).collect::<Vec<_>>(),
                    grid,
                );
                curve.n_runs = curve.n_runs.min(after.n_runs);
                curve.xs.extend(after.xs);
                curve.mean.extend(after.mean);
                curve.stderr.extend(after.stderr);
                let at_switch = runs
                    .iter()
                    .map(|r| RunAtSwitch {
                        name: r.name.clone(),
                        action_std_at_switch: last_at_or_before(&r.action_std, switch_at as f64),
                        action_std_at_end: r.action_std.last().map(|(_, v)| *v),
                        skill_entropy_at_switch: last_at_or_before(
                            &r.skill_entropy,
                            switch_at as f64,
                        ),
                        task2: at_or_before(&r.task2, end),
                    })
                    .collect();
                PairAlgo {
                    algo: algo.to_owned(),
                    n_runs: runs.len(),
                    runs: runs.iter().map(|r| r.name.clone()).collect(),
                    at_switch,
                    task1,
                    task2,
                    rank_task2: 0,
                    curve,
                }
            })
            .collect();
        let ranks = rank_desc(&algos.iter().map(|a| a.task2.mean).collect::<Vec<_>>());
        for (a, r) in algos.iter_mut().zip(&ranks) {
            a.rank_task2 = *r;
        }
        let sa = algos.iter().position(|a| algo_of(&a.algo) == "sa");
        let authors_t2: Vec<f64> = algos
            .iter()
            .map(|a| a.task2.authors.as_ref().map_or(f64::NAN, |p| p.mean))
            .collect();
        let complete = authors_t2.iter().all(|v| v.is_finite());
        let stem = format!("{}__to__{}", file_safe(env), file_safe(then_env));
        let pair = PairSummary {
            env: env.to_owned(),
            then_env: then_env.to_owned(),
            switch_at,
            sa_rank_task2: sa.map(|i| ranks[i]),
            authors_sa_rank_task2: sa.filter(|_| complete).map(|i| rank_desc(&authors_t2)[i]),
            authors_pair,
            figure_png: format!("figures/{stem}.png"),
            figure_svg: format!("figures/{stem}.svg"),
            algos: std::mem::take(&mut algos),
        };
        draw_pair(&pair, req, &figures_dir.join(&stem), grid)?;
        out.push(pair);
    }
    Ok((out, source))
}

/// Per algorithm: the IQM of the task-2 finals over every pair, normalised per pair (0 = the
/// worst run of any algorithm on that pair's second task, 1 = the best; bootstrap over pairs).
pub(super) fn pooled_task2(pairs: &[PairSummary], order: &[String]) -> Vec<AggregateIqm> {
    if pairs.len() < 2 {
        return Vec::new();
    }
    let tasks = pairs.iter().map(|p| {
        p.algos
            .iter()
            .map(|a| (a.algo.as_str(), a.task2.per_run.as_slice()))
            .collect()
    });
    pooled_iqm(tasks, order)
}

/// One run's smoothed curves of its two tasks, and its policy diagnostics `(step, value)`.
struct Phases {
    name: String,
    task1: Curve,
    task2: Curve,
    action_std: Vec<(f64, f64)>,
    skill_entropy: Vec<(f64, f64)>,
}

fn read_phases(runs: &[&RunSpec], runs_dir: &Path, switch_at: u64) -> Result<Vec<Phases>> {
    let mut out = Vec::new();
    for run in runs {
        let name = run.name();
        let rows = runs::read_metric_rows(&RunPaths::new(runs_dir.join(&name)).metrics_csv())?;
        let episodes = runs::episode_returns(&rows);
        let series = |metric: &str| -> Vec<(f64, f64)> {
            rows.iter()
                .filter(|r| r.metric == metric && r.value.is_finite())
                .map(|r| (r.global_step, r.value))
                .collect()
        };
        let split = episodes.partition_point(|&(step, _)| step <= switch_at as f64);
        let (first, second) = episodes.split_at(split);
        if first.is_empty() || second.is_empty() {
            eprintln!(
                "warning: run {name} has no finished episode of {}; left out of the transfer table",
                if first.is_empty() { "task 1" } else { "task 2" }
            );
            continue;
        }
        out.push(Phases {
            name,
            task1: stats::smoothed_curve(first, WINDOW),
            task2: stats::smoothed_curve(second, WINDOW),
            action_std: series(ACTION_STD),
            skill_entropy: series(SKILL_ENTROPY),
        });
    }
    Ok(out)
}

/// The value of a smoothed curve at its last point at or before `step` (the mean of the last
/// episodes finished by then); None before its first point.
fn at_or_before(curve: &Curve, step: f64) -> Option<f64> {
    let n = curve.xs.partition_point(|&x| x <= step);
    n.checked_sub(1).map(|i| curve.ys[i])
}

/// The value of the last `(step, value)` at or before `step` (rows in logged order).
fn last_at_or_before(series: &[(f64, f64)], step: f64) -> Option<f64> {
    series
        .iter()
        .rev()
        .find(|(x, _)| *x <= step)
        .map(|(_, v)| *v)
}

fn task_final<'a>(
    curves: impl Iterator<Item = &'a Curve>,
    step: f64,
    authors: Option<PaperNumber>,
) -> TaskFinal {
    let per_run: Vec<f64> = curves.filter_map(|c| at_or_before(c, step)).collect();
    let (mean, stderr) = stats::mean_stderr(&per_run);
    let iqm = stats::stratified_bootstrap(
        std::slice::from_ref(&per_run),
        stats::iqm,
        BOOTSTRAP_REPS,
        BOOTSTRAP_SEED,
    );
    TaskFinal {
        step,
        per_run,
        mean,
        stderr,
        iqm,
        authors,
    }
}

/// 1-based places by value, highest first (NaN last; ties share the better place).
fn rank_desc(values: &[f64]) -> Vec<usize> {
    values
        .iter()
        .map(|v| {
            if v.is_nan() {
                values.len()
            } else {
                1 + values.iter().filter(|w| **w > *v).count()
            }
        })
        .collect()
}

fn draw_pair(pair: &PairSummary, req: &Request, stem: &Path, grid: u64) -> Result<()> {
    let colour = |algo: &str| group_colour(&req.settings.algos, algo);
    let max_step = pair
        .algos
        .iter()
        .filter_map(|a| a.curve.xs.last().copied())
        .fold(0.0, f64::max);
    let reference = req.reference.filter(|r| r.pairs);
    let ours: Vec<(&str, &Band)> = pair
        .algos
        .iter()
        .map(|a| (a.algo.as_str(), &a.curve))
        .collect();
    let published = published_once(&ours, &colour, |algo| {
        let key = pair.authors_pair.as_deref()?;
        let band = reference?.band(key, algo, grid.max(10_000), max_step)?;
        Some((format!("{} (authors)", paper_label(algo)?), band))
    });
    let series = figure_series(&ours, &published, &colour);
    let title = format!("{} -> {}", pair.env, pair.then_env);
    plot::plot_marked(
        &title,
        &series,
        &[(pair.switch_at as f64, "switch".to_owned())],
        &stem.with_extension("png"),
        &stem.with_extension("svg"),
    )
    .with_context(|| format!("cannot draw the figure for {title}"))
}

fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "n/a".into()
    }
}

fn fmt_authors(p: &Option<PaperNumber>) -> String {
    p.as_ref().map_or("–".into(), |p| {
        format!("{} ± {} (n={})", fmt(p.mean), fmt(p.stderr), p.n)
    })
}

fn fmt_iqm(i: &Interval) -> String {
    if i.low.is_finite() && i.high.is_finite() {
        format!("{} [{}, {}]", fmt(i.estimate), fmt(i.low), fmt(i.high))
    } else {
        fmt(i.estimate)
    }
}

/// The report's transfer section.
pub(super) fn markdown(pairs: &[PairSummary], pooled: &[AggregateIqm], source: &str) -> String {
    let mut md = String::new();
    if pairs.is_empty() {
        return md;
    }
    let _ = writeln!(md, "## Transfer (paper §4.4, Figure 5)\n");
    let _ = writeln!(
        md,
        "Each run trains on the first task, then from the switch on the second, carrying its \
         networks, optimiser state and observation normaliser (SA as its `sa.transfer_freeze` \
         says). Curves: the statistic above over each task's own episodes (an episode belongs \
         to task 1 when it finished at or before the switch); the dotted line marks the switch. \
         A run's final return on a task: the mean of its last 20 episodes of that task finished \
         by the task's end (task 2: the last step all runs of the pair reached); mean ± s.e. \
         over runs, and the IQM with its 95% stratified-bootstrap interval. *Authors*: the same \
         statistic at 1M (task 1) and 2M (task 2) steps over the SA authors' runs of the pair \
         ({source}); their OC is their 4-worker OC (the curve the paper's Figure 5 calls OC is \
         their IOPG runs, in the table file as `IOPG`). Dashed curves, when drawn: the authors' \
         runs.\n"
    );
    for p in pairs {
        let _ = writeln!(
            md,
            "### {} → {} (switch at {})\n",
            p.env,
            p.then_env,
            plot::steps_label(p.switch_at as f64)
        );
        let end = p.algos.first().map_or(f64::NAN, |a| a.task2.step);
        let _ = writeln!(
            md,
            "| algorithm | n | task 1 at {} (mean ± s.e.) | task 1 IQM [95% CI] | task 2 at {} \
             (mean ± s.e.) | task 2 IQM [95% CI] | rank on task 2 | authors, task 1 | authors, \
             task 2 |\n|---|---|---|---|---|---|---|---|---|",
            plot::steps_label(p.switch_at as f64),
            plot::steps_label(end)
        );
        for a in &p.algos {
            let name = if a.rank_task2 == 1 {
                format!("**{}**", a.algo)
            } else {
                a.algo.clone()
            };
            let _ = writeln!(
                md,
                "| {name} | {} | {} ± {} | {} | {} ± {} | {} | {} | {} | {} |",
                a.n_runs,
                fmt(a.task1.mean),
                fmt(a.task1.stderr),
                fmt_iqm(&a.task1.iqm),
                fmt(a.task2.mean),
                fmt(a.task2.stderr),
                fmt_iqm(&a.task2.iqm),
                a.rank_task2,
                fmt_authors(&a.task1.authors),
                fmt_authors(&a.task2.authors),
            );
        }
        md.push('\n');
        diagnostics_table(&mut md, p);
        if let Some(r) = p.sa_rank_task2 {
            let theirs = match p.authors_sa_rank_task2 {
                Some(t) => format!("; among the same algorithms in the authors' runs: {t}"),
                None => String::new(),
            };
            let _ = writeln!(
                md,
                "SA's place on task 2: {r} of {}{theirs}.\n",
                p.algos.len()
            );
        }
        let _ = writeln!(
            md,
            "![{} -> {}]({})\n\nFigure: [PNG]({}) · [SVG]({})\n",
            p.env, p.then_env, p.figure_png, p.figure_png, p.figure_svg
        );
    }
    if !pooled.is_empty() {
        let _ = writeln!(
            md,
            "### All pairs together: task 2\n\nIQM of the task-2 finals normalised per pair (0 = \
             the worst run of any algorithm on that pair's second task, 1 = the best), 95% \
             stratified-bootstrap interval (resampling runs within each pair).\n\n| algorithm | \
             pairs | normalised IQM on task 2 [95% CI] |\n|---|---|---|"
        );
        for a in pooled {
            let _ = writeln!(md, "| {} | {} | {} |", a.algo, a.n_envs, fmt_iqm(&a.iqm));
        }
        md.push('\n');
    }
    md
}

/// Per run: the action std and the skill entropy at the switch beside the task-2 return.
fn diagnostics_table(md: &mut String, p: &PairSummary) {
    let rows: Vec<(&str, &RunAtSwitch)> = p
        .algos
        .iter()
        .flat_map(|a| a.at_switch.iter().map(move |r| (a.algo.as_str(), r)))
        .collect();
    if rows.iter().all(|(_, r)| r.action_std_at_switch.is_none()) {
        return; // runs that logged no diagnostics (trained before they were logged)
    }
    let opt = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.3}"));
    let _ = writeln!(
        md,
        "Each run at the switch: the mean std of the Gaussians its last task-1 rollout acted \
         with (`policy/action_std`) and the entropy of its skill (or option) policy there \
         (`policy/skill_entropy`, nats; – where the algorithm has none), beside its final \
         return on task 2.\n\n| algorithm | run | action std at the switch | at the end | \
         skill entropy at the switch | task 2 return |\n|---|---|---|---|---|---|"
    );
    for (algo, r) in rows {
        let _ = writeln!(
            md,
            "| {algo} | {} | {} | {} | {} | {} |",
            r.name,
            opt(r.action_std_at_switch),
            opt(r.action_std_at_end),
            opt(r.skill_entropy_at_switch),
            r.task2.map_or("n/a".into(), fmt),
        );
    }
    md.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_put_the_highest_first_and_nan_last() {
        assert_eq!(rank_desc(&[1.0, 3.0, 2.0]), [3, 1, 2]);
        assert_eq!(rank_desc(&[5.0, f64::NAN, 5.0]), [1, 3, 1]);
    }

    #[test]
    fn a_task_final_is_the_last_point_at_or_before_its_end() {
        let c = Curve {
            xs: vec![10.0, 20.0, 30.0],
            ys: vec![1.0, 2.0, 3.0],
        };
        assert_eq!(at_or_before(&c, 25.0), Some(2.0));
        assert_eq!(at_or_before(&c, 30.0), Some(3.0));
        assert_eq!(at_or_before(&c, 5.0), None);
    }
}
