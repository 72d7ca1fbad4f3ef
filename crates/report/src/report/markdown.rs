//! `report.md`.

use std::fmt::Write as _;

use super::Summary;
use crate::reference::PaperNumber;
use crate::stats::{BOOTSTRAP_REPS, Interval};

/// A duration as `42s`, `1m 15s` or `1h 01m`.
pub fn format_duration(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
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
        Some(p) => format!(
            "{} ± {} (s.d. {}, n={})",
            fmt_num(p.mean),
            fmt_num(p.stderr),
            fmt_sd(p.stderr, p.n),
            p.n
        ),
        None => "–".into(),
    }
}

/// The standard deviation over `n` runs from the standard error of their mean (sample std with
/// n-1, / sqrt(n)): what the paper's "variance" claims are about. "–" for fewer than two runs.
fn fmt_sd(stderr: f64, n: usize) -> String {
    if n < 2 {
        "–".into()
    } else {
        fmt_num(stderr * (n as f64).sqrt())
    }
}

pub(super) fn markdown(s: &Summary) -> String {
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
         final return is its own smoothed curve there. *s.d. over runs*: the sample standard \
         deviation of the runs' final returns (the spread the paper's claims of low variance \
         are about; the paper's column gives it for the authors' runs too).\n",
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

    if !s.envs.is_empty() {
        let _ = writeln!(md, "## Results\n");
    }
    for env in &s.envs {
        let _ = writeln!(md, "### {}\n", env.env);
        let target = match &env.best_baseline {
            Some((algo, ret)) => format!("steps to {algo}'s {}", fmt_num(*ret)),
            None => "steps to best baseline".into(),
        };
        let _ = writeln!(
            md,
            "| algorithm | n | final step | final return (mean ± s.e.) | s.d. over runs | IQM [95% CI] | {target} | paper, 1M (gym v2) |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
        for a in &env.algos {
            let win = env.best_algo.as_deref() == Some(a.algo.as_str());
            let name = if win {
                format!("**{}**", a.algo)
            } else {
                a.algo.clone()
            };
            let _ = writeln!(
                md,
                "| {name} | {} | {} | {} ± {} | {} | {} | {} | {} |",
                a.n_runs,
                fmt_step(a.final_step),
                fmt_num(a.final_mean),
                fmt_num(a.final_stderr),
                fmt_sd(a.final_stderr, a.n_runs),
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
        for (name, f) in [
            ("DAC+PPO", env.sa_steps_fraction_of_dac),
            ("AHP+PPO", env.sa_steps_fraction_of_ahp),
        ] {
            if let Some(f) = f {
                let _ = writeln!(
                    md,
                    "SA reaches {name}'s final return in {:.0}% of {name}'s steps \
                     (the paper: about 40% on HalfCheetah and Swimmer).",
                    100.0 * f
                );
            }
        }
        if !env.sa_over.is_empty() && env.env.contains("HumanoidStandup") {
            let ratios: Vec<String> = env
                .sa_over
                .iter()
                .map(|(a, r)| format!("{r:.2}x {a}'s"))
                .collect();
            let _ = writeln!(
                md,
                "SA's final return is {} (the paper: 240% better than DAC+PPO and AHP+PPO on \
                 HumanoidStandup; its authors' logs give about 2.35x).",
                ratios.join(", ")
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
        iqm_rows(&mut md, &s.aggregate_iqm);
        for h in &s.horizon_iqm {
            let _ = writeln!(
                md,
                "### The same over {} ({})\n\n| algorithm | envs | normalised IQM [95% CI] |\n|---|---|---|",
                h.horizon.title(),
                h.envs.join(", ")
            );
            iqm_rows(&mut md, &h.algos);
        }
    }

    if let Some(source) = &s.transfer_source {
        md.push_str(&super::transfer::markdown(
            &s.transfer,
            &s.transfer_iqm,
            source,
        ));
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
                format_duration(t)
            );
        }
        None => {
            let _ = writeln!(
                md,
                "- wall time of the grid: not recorded (runs plotted without their `timing.json`)"
            );
        }
    }
    let _ = writeln!(
        md,
        "- env steps: {} in the reported runs (each run's once)",
        s.env_steps
    );
    match (s.env_steps_trained, s.env_steps_per_s) {
        (Some(steps), Some(rate)) => {
            let _ = writeln!(
                md,
                "- grid throughput: {rate:.0} env-steps/s, the {steps} env steps its invocations \
                 trained (all runs together) over their wall time"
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
    #[test]
    fn durations() {
        assert_eq!(super::format_duration(42.0), "42s");
        assert_eq!(super::format_duration(75.0), "1m 15s");
        assert_eq!(super::format_duration(3700.0), "1h 01m");
    }
}

/// One row per algorithm of a pooled IQM table, and the blank line after it.
fn iqm_rows(md: &mut String, algos: &[super::AggregateIqm]) {
    for a in algos {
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
