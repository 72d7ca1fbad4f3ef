//! `cargo xtask`: developer tasks for the skill-action workspace.
//!
//! - `cargo xtask reproduce-paper --scale smoke`: build `sa`, run the grid of
//!   training runs, write the report (report.md, summary.json, figures).
//! - `cargo xtask plot --runs DIR --out DIR`: the report alone, from
//!   existing run directories.
//! - `cargo xtask analyze --checkpoint PATH --out DIR`: the skill analysis of
//!   an SA checkpoint (paper §4.2-4.3): figures and `analysis.md`.
//! - `cargo xtask paper-table [--reference FILE.csv[.gz]]`: regenerate
//!   `crates/report/data/paper_1m.csv`, the paper's numbers at 1M steps (by default from the
//!   authors' curves shipped in `crates/report/data/reference/`); with `--transfer`,
//!   `crates/report/data/paper_transfer.csv`, their transfer numbers at 1M and 2M steps.
//! - `cargo xtask bench`: env-steps per second of whole training runs, one
//!   thread each, per algorithm and backend (results/bench/bench.md).
//!
//! The statistics, the report and the figures are `sa-report`'s; the run-directory contract is
//! `sa-run`'s. xtask talks to `sa` through its command line and run directories.

mod bench;
mod cli;
mod env_speed;
mod estimate;
mod fsutil;
mod grid;
mod grid_dir;
mod machine;
mod mujoco_setup;
mod mujoco_speed;
mod pack;
mod presets;
mod progress;
mod runs;
mod sa_bin;
mod slurm;
mod slurm_local;
mod supervise;

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Parser;
use sa_report::reference::{self, Reference, Shipped};
use sa_report::report::{self, Request, Settings, SkillSection, Timing};
use sa_report::runs::RunSpec;
use sa_report::skills;
use sa_run::{Algo, RunPaths, write_atomic};

use crate::cli::{AnalyzeArgs, Cli, Cmd, Executor, PaperTableArgs, PlotArgs, ReproduceArgs};

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Cmd::ReproducePaper(args) => reproduce(args),
        Cmd::Plot(args) => plot_existing(args),
        Cmd::Report(args) => plot_existing(PlotArgs {
            runs: grid::runs_dir(&args.out),
            out: args.out,
            steps: None,
            reference: args.reference,
        }),
        Cmd::PackRuns(args) => pack::run(args),
        Cmd::SlurmLocal(args) => slurm_local::run(args),
        Cmd::Bench(args) => bench::run(args),
        Cmd::SetupMujoco(args) => mujoco_setup::run(args),
        Cmd::Analyze(args) => analyze(args),
        Cmd::PaperTable(args) => paper_table(args),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn absolute(path: &Path) -> Result<PathBuf> {
    std::path::absolute(path).with_context(|| format!("invalid path {}", path.display()))
}

/// Every name must be an algorithm ([`Algo`]), and a valid part of a run directory's name.
fn check_algos(names: &[String]) -> Result<()> {
    check_names("algorithm", names)?;
    for name in names {
        name.parse::<Algo>()?;
    }
    Ok(())
}

fn check_names(kind: &str, names: &[String]) -> Result<()> {
    if names.is_empty() {
        bail!("no {kind} given");
    }
    for name in names {
        if name.contains("__") {
            bail!("{kind} name {name:?} must not contain \"__\" (used in run directory names)");
        }
    }
    Ok(())
}

fn reproduce(args: ReproduceArgs) -> Result<()> {
    let preset = presets::get(&args.scale)?;
    let algos = args
        .algos
        .as_deref()
        .map_or_else(|| preset.algos.clone(), presets::parse_list);
    if args.envs.is_none() && preset.envs(args.suite).is_empty() {
        bail!(
            "the {} preset has no runs on the {} suite; it runs on --suite {} (xtask/presets.toml)",
            args.scale,
            args.suite.name(),
            presets::suites_of(&preset).join(" or --suite ")
        );
    }
    let envs = args
        .envs
        .as_deref()
        .map_or_else(|| preset.envs(args.suite).to_vec(), presets::parse_list);
    if !preset.then.is_empty() {
        if let Some(env) = envs.iter().find(|e| !preset.then.contains_key(*e)) {
            let pairs: Vec<String> = preset
                .then
                .iter()
                .map(|(a, b)| format!("{a} -> {b}"))
                .collect();
            bail!(
                "the {} preset switches tasks, and {env} has no second task in it; give --envs \
                 from its pairs: {}",
                args.scale,
                pairs.join(", ")
            );
        }
    }
    let seeds = args.seeds.unwrap_or(preset.seeds);
    let steps = args.steps.unwrap_or(preset.steps);
    let preset_sets = preset.sets.clone();
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    check_algos(&algos)?;
    check_names("environment", &envs)?;
    if seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    if jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let out = match &args.out {
        Some(dir) => absolute(dir)?,
        None => sa_bin::workspace_root().join("results").join(format!(
            "{}-{}",
            args.scale,
            args.suite.name()
        )),
    };
    // `--reference paper` means the authors' transfer curves for a grid that switches tasks.
    let kind = if preset.then.is_empty() {
        Shipped::Mujoco
    } else {
        Shipped::Transfer
    };
    let reference = load_reference(args.reference.as_deref(), kind)?;
    let (paper, paper_source) = reference::paper_numbers(reference.as_ref())?;
    fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;

    for v in &preset.variants {
        v.algo.parse::<Algo>()?;
        if let Err(why) = sa_run::config::check_label(&v.label) {
            bail!(
                "xtask/presets.toml: variant label {:?} of {}: {why}",
                v.label,
                v.algo
            );
        }
    }
    let mut runs = presets::grid_runs(&algos, &envs, seeds, args.seeds, &preset.variants);
    presets::add_transfer(
        &mut runs,
        &preset.then,
        preset.switch_at.unwrap_or(steps / 2),
    );
    let specs: Vec<RunSpec> = runs.iter().map(|r| r.spec.clone()).collect();
    let run_sets: BTreeMap<String, Vec<String>> = runs
        .iter()
        .filter(|r| !r.sets.is_empty())
        .map(|r| (r.spec.name(), r.sets.clone()))
        .collect();
    let names: BTreeSet<String> = specs.iter().map(RunSpec::name).collect();
    if names.len() != specs.len() {
        bail!(
            "two runs of the grid map to the same directory name; check --algos and --envs for duplicates"
        );
    }
    if specs.is_empty() {
        bail!("the grid has no runs: no variant of --algos runs on --envs");
    }
    for algo in &algos {
        if !specs.iter().any(|s| &s.algo == algo) {
            eprintln!(
                "warning: {algo} has no run in this grid: none of its variants in \
                 xtask/presets.toml runs on {}",
                envs.join(", ")
            );
        }
    }

    grid_dir::check_same_grid(&out, &args.scale, &specs, args.add_to_grid)?;
    if args.executor == Executor::Slurm {
        // Bad Slurm settings are refused before the build and before anything is submitted.
        slurm::check_args(&args.slurm)?;
    }
    let sa = match &args.sa_bin {
        Some(path) => absolute(path)?,
        // Gymnasium's MuJoCo envs need `sa` built with the `mujoco` feature.
        None if envs.iter().any(|e| sa_run::envs::needs_mujoco(e)) => sa_bin::build(&["mujoco"])?,
        None => sa_bin::build(&[])?,
    };
    eprintln!(
        "scale {} on the {} suite: {} runs ({} algos or variants on {} envs, up to {seeds} seeds, {steps} steps each), {jobs} at a time, output in {}",
        args.scale,
        args.suite.name(),
        specs.len(),
        presets::groups(&runs).len(),
        envs.len(),
        out.display()
    );

    // Rates measured here: every run under results/, the grid's own, and the calibration's
    // (beside the grid's output directory).
    // `XTASK_RATES_FROM` replaces results/ (the tests point it at an empty directory, so that
    // a user's earlier grids do not change their order).
    let results = std::env::var_os("XTASK_RATES_FROM")
        .map(PathBuf::from)
        .unwrap_or_else(|| sa_bin::workspace_root().join("results"));
    let cal_out = out
        .parent()
        .unwrap_or(&out)
        .join(format!("calibration-{}", args.suite.name()));
    let roots = [results.as_path(), out.as_path(), cal_out.as_path()];
    let mut rates = estimate::Rates::measured(&roots);
    if args.calibrate {
        calibrate(&sa, &specs, &run_sets, &preset_sets, jobs, &rates, &cal_out)?;
        rates = estimate::Rates::measured(&roots);
    }
    let grid_cfg = grid::GridConfig {
        sa_bin: &sa,
        scale: &args.scale,
        steps,
        jobs,
        out_dir: &out,
        sets: &preset_sets,
        run_sets: &run_sets,
        rates: &rates,
    };
    let outcome = match args.executor {
        Executor::Slurm => slurm::run(&grid_cfg, &specs, &args.slurm, args.dry_run)?,
        Executor::Local if args.dry_run => return estimate::dry_run(&grid_cfg, &specs),
        Executor::Local => grid::run_grid(&grid_cfg, &specs)?,
    };
    let wall = outcome.wall_time.as_secs_f64();
    eprintln!(
        "grid done in {wall:.1} s ({} env steps): {} finished ({} already before), {} failed",
        outcome.env_steps,
        outcome.finished.len(),
        outcome.skipped,
        outcome.failed.len()
    );

    let runs_dir = grid::runs_dir(&out);
    let skills = if args.no_skill_analysis {
        Vec::new()
    } else {
        analyse_sa_runs(&sa, &runs_dir, &outcome.finished, &out)
    };
    let settings = Settings {
        scale: args.scale.clone(),
        suite: Some(args.suite.name().to_owned()),
        algos: presets::groups(&runs),
        envs,
        seeds: specs
            .iter()
            .map(|s| s.seed)
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect(),
        steps,
        jobs: Some(jobs),
        runs_dir: runs_dir.display().to_string(),
        sets: preset_sets.clone(),
    };
    if outcome.finished.is_empty() {
        bail!("all {} runs failed; no report written", specs.len());
    }
    let summary = report::write_report(&Request {
        settings: &settings,
        runs_dir: &runs_dir,
        runs: &outcome.finished,
        failed: &outcome.failed,
        timing: Some(Timing {
            wall_time_s: outcome.total.wall_time_s,
            env_steps: outcome.total.env_steps,
            invocations: outcome.total.invocations,
        }),
        out_dir: &out,
        reference: reference.as_ref(),
        paper: &paper,
        paper_source,
        skills: &skills,
    })?;
    print_summary(&summary, &out);

    if !outcome.failed.is_empty() {
        bail!(
            "{} run(s) failed: {} (logs in {})",
            outcome.failed.len(),
            outcome.failed.join(", "),
            runs_dir.display()
        );
    }
    Ok(())
}

/// `--calibrate`: one short run (seed 1) of every (algorithm or variant, env) of the grid that
/// has no measured rate, as a grid of its own in `out` (`results/calibration-<suite>/` beside a
/// default output directory).
fn calibrate(
    sa: &Path,
    specs: &[RunSpec],
    run_sets: &BTreeMap<String, Vec<String>>,
    sets: &[String],
    jobs: usize,
    rates: &estimate::Rates,
    out: &Path,
) -> Result<()> {
    const CALIBRATION_STEPS: u64 = 10_240;
    let mut todo: Vec<RunSpec> = Vec::new();
    for s in specs.iter().filter(|s| !rates.has_own(s)) {
        let one = RunSpec {
            seed: 1,
            ..s.clone()
        };
        if !todo.contains(&one) {
            todo.push(one);
        }
    }
    if todo.is_empty() {
        eprintln!("calibration: every run of the grid has a measured rate");
        return Ok(());
    }
    eprintln!(
        "calibration: {} short runs ({CALIBRATION_STEPS} steps each) into {}",
        todo.len(),
        out.display()
    );
    let cal_sets: BTreeMap<String, Vec<String>> = todo
        .iter()
        .filter_map(|s| {
            let seeded = specs
                .iter()
                .find(|o| o.group() == s.group() && o.env == s.env)?;
            Some((s.name(), run_sets.get(&seeded.name())?.clone()))
        })
        .collect();
    let cfg = grid::GridConfig {
        sa_bin: sa,
        scale: "calibration",
        steps: CALIBRATION_STEPS,
        jobs,
        out_dir: out,
        sets,
        run_sets: &cal_sets,
        rates: &estimate::Rates::default(),
    };
    let outcome = grid::run_grid(&cfg, &todo)?;
    if !outcome.failed.is_empty() {
        bail!(
            "calibration: {} run(s) failed: {} (logs in {})",
            outcome.failed.len(),
            outcome.failed.join(", "),
            grid::runs_dir(out).display()
        );
    }
    Ok(())
}

fn plot_existing(args: PlotArgs) -> Result<()> {
    let runs_dir = absolute(&args.runs)?;
    let out = absolute(&args.out)?;
    // A bad reference file is refused before anything is read or drawn.
    // `--reference paper` means the authors' transfer curves for runs that switch tasks.
    let switching = sa_report::runs::discover(&runs_dir)
        .unwrap_or_default()
        .iter()
        .any(|r| report::switch_of(&runs_dir, r).is_some());
    let kind = if switching {
        Shipped::Transfer
    } else {
        Shipped::Mujoco
    };
    let reference = load_reference(args.reference.as_deref(), kind)?;
    // The grid's own record, when the runs directory is a reproduce-paper output's.
    let timing = runs_dir
        .parent()
        .and_then(grid::read_timing)
        .map(|t| Timing {
            wall_time_s: t.wall_time_s,
            env_steps: t.env_steps,
            invocations: t.invocations,
        });
    let summary = report::report_existing(&runs_dir, &out, args.steps, reference.as_ref(), timing)?;
    print_summary(&summary, &out);
    Ok(())
}

/// The `--reference` curves of `reproduce-paper` and `plot` (for `paper`, the shipped file of
/// `kind`), if given.
fn load_reference(arg: Option<&Path>, kind: Shipped) -> Result<Option<Reference>> {
    arg.map(|a| reference_file(a, kind)).transpose()
}

/// Reads a `--reference` argument, named in the report relative to the workspace.
fn reference_file(arg: &Path, kind: Shipped) -> Result<Reference> {
    let root = sa_bin::workspace_root();
    Reference::load_in(&reference::resolve(arg, kind, &root)?, &root)
}

/// The skill analysis of one SA run per env (the lowest seed that finished), into
/// `OUT/skills/<env>/`, where `<env>` is the task the run ended on (a transfer's second: its
/// last checkpoint, which `sa analyze` runs, is on that task). A failure is reported and leaves
/// that env out; it never stops the grid.
fn analyse_sa_runs(
    sa: &Path,
    runs_dir: &Path,
    finished: &[RunSpec],
    out: &Path,
) -> Vec<SkillSection> {
    let chosen = skills::runs_to_analyse(finished);
    let mut sections = Vec::new();
    for run in chosen {
        let run_dir = RunPaths::new(runs_dir.join(run.name()));
        let env = skills::analysed_env(runs_dir, run);
        let rel = skills::analysis_dir(&env);
        let dir = out.join(&rel);
        eprintln!("skill analysis of {} into {}", run.name(), dir.display());
        let result = sa_bin::run_sa_analyze(sa, &run_dir.latest(), &dir, 4)
            .and_then(|()| skills::draw_analysis(&dir, Some(&run_dir.metrics_csv())));
        match result {
            Ok(drawn) => sections.push(skills::section(run, &env, &rel, drawn)),
            Err(e) => eprintln!(
                "warning: the skill analysis of {} failed: {e:#}",
                run.name()
            ),
        }
    }
    sections
}

fn analyze(args: AnalyzeArgs) -> Result<()> {
    let checkpoint = absolute(&args.checkpoint)?;
    let out = absolute(&args.out)?;
    if !checkpoint.is_file() {
        bail!("no checkpoint at {}", checkpoint.display());
    }
    let sa = match &args.sa_bin {
        Some(path) => absolute(path)?,
        None => sa_bin::build(&sa_features_for_checkpoint(&checkpoint))?,
    };
    sa_bin::run_sa_analyze(&sa, &checkpoint, &out, args.episodes)?;
    // RUN/checkpoints/latest.ckpt -> RUN/metrics.csv, for the durations over training.
    let metrics = sa_run::paths::run_of_checkpoint(&checkpoint)
        .map(|run| RunPaths::new(run).metrics_csv())
        .filter(|p| p.is_file());
    let drawn = skills::draw_analysis(&out, metrics.as_deref())?;
    for note in &drawn.notes {
        println!("{note}");
    }
    println!("analysis: {}", out.join("analysis.md").display());
    Ok(())
}

/// `mujoco` when the checkpoint's run directory holds a MuJoCo env's config.
fn sa_features_for_checkpoint(checkpoint: &Path) -> Vec<&'static str> {
    let text = sa_run::paths::run_of_checkpoint(checkpoint)
        .and_then(|run| fs::read_to_string(RunPaths::new(run).config()).ok())
        .unwrap_or_default();
    match sa_run::config::identity(&text) {
        Some((_, env, _)) if sa_run::envs::needs_mujoco(&env) => vec!["mujoco"],
        _ => Vec::new(),
    }
}

fn paper_table(args: PaperTableArgs) -> Result<()> {
    let kind = if args.transfer {
        Shipped::Transfer
    } else {
        Shipped::Mujoco
    };
    let reference = reference_file(&args.reference, kind)?;
    if reference.pairs != args.transfer {
        bail!(
            "{} is keyed by {}; {}",
            reference.source,
            if reference.pairs {
                "transfer pair"
            } else {
                "env"
            },
            if reference.pairs {
                "pass --transfer for the transfer table"
            } else {
                "the transfer table needs a file with a `pair` column"
            }
        );
    }
    let (table, default_out) = if args.transfer {
        let table = reference::transfer::transfer_table(&reference);
        (table, reference::transfer::TRANSFER_TABLE)
    } else {
        let table = reference::paper_table(&reference, args.step as f64);
        (table, reference::PAPER_TABLE)
    };
    let out = match &args.out {
        Some(p) => absolute(p)?,
        None => sa_bin::workspace_root().join(default_out),
    };
    write_atomic(&out, reference::table_csv(&table)?.as_bytes())?;
    for p in &table {
        println!(
            "{:<34} {:<8} n={:<3} at {:>7} {:.1} ± {:.1}",
            p.env, p.algorithm, p.n, p.step, p.mean, p.stderr
        );
    }
    println!("wrote {} ({} cells)", out.display(), table.len());
    Ok(())
}

fn print_summary(summary: &report::Summary, out: &Path) {
    for env in &summary.envs {
        for a in &env.algos {
            println!(
                "{:<20} {:<8} n={:<3} final return {:.2} ± {:.2}",
                env.env, a.algo, a.n_runs, a.final_mean, a.final_stderr
            );
        }
        if let Some(best) = &env.best_algo {
            println!("{:<20} best: {best}", env.env);
        }
    }
    if let Some(rate) = summary.env_steps_per_s {
        println!("grid throughput: {rate:.0} env-steps/s");
    }
    println!("report: {}", out.join("report.md").display());
}
