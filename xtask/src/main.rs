//! `cargo xtask`: developer tasks for the skill-action workspace.
//!
//! - `cargo xtask reproduce-paper --scale smoke`: build `sa`, run the grid of
//!   training runs, write the report (report.md, summary.json, figures).
//! - `cargo xtask plot --runs DIR --out DIR`: the report alone, from
//!   existing run directories.
//! - `cargo xtask analyze --checkpoint PATH --out DIR`: the skill analysis of
//!   an SA checkpoint (paper §4.2-4.3): figures and `analysis.md`.
//! - `cargo xtask paper-table [--reference FILE.csv[.gz]]`: regenerate
//!   `xtask/paper_1m.csv`, the paper's numbers at 1M steps (by default from the
//!   authors' curves shipped in `xtask/data/reference/`).
//! - `cargo xtask bench`: env-steps per second of whole training runs, one
//!   thread each, per algorithm and backend (results/bench/bench.md).

mod bench;
mod cli;
mod env_speed;
mod fsutil;
mod grid;
mod mujoco_setup;
mod mujoco_speed;
mod plot;
mod presets;
mod progress;
mod reference;
mod report;
mod runs;
mod sa_bin;
mod skills;
mod slurm;
mod slurm_local;
mod stats;

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Parser;

use crate::cli::{AnalyzeArgs, Cli, Cmd, Executor, PaperTableArgs, PlotArgs, ReproduceArgs};

use crate::reference::{PaperNumber, Reference, Shipped};
use crate::report::{Request, Settings, SkillSection, Timing};
use crate::runs::{RunSpec, file_safe};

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
    let envs = args
        .envs
        .as_deref()
        .map_or_else(|| preset.envs(args.suite).to_vec(), presets::parse_list);
    let seeds = args.seeds.unwrap_or(preset.seeds);
    let steps = args.steps.unwrap_or(preset.steps);
    let preset_sets = preset.sets.clone();
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    check_names("algorithm", &algos)?;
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
    let reference = load_reference(args.reference.as_deref())?;
    let (paper, paper_source) = paper_numbers(reference.as_ref())?;
    fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;

    let specs: Vec<RunSpec> = envs
        .iter()
        .flat_map(|env| {
            algos.iter().flat_map(move |algo| {
                (1..=seeds).map(move |seed| RunSpec {
                    algo: algo.clone(),
                    env: env.clone(),
                    seed,
                })
            })
        })
        .collect();
    let names: BTreeSet<String> = specs.iter().map(RunSpec::name).collect();
    if names.len() != specs.len() {
        bail!(
            "two runs of the grid map to the same directory name; check --algos and --envs for duplicates"
        );
    }

    if args.executor == Executor::Slurm {
        // Bad Slurm settings are refused before the build and before anything is submitted.
        slurm::check_args(&args.slurm)?;
    }
    let sa = match &args.sa_bin {
        Some(path) => absolute(path)?,
        // Gymnasium's MuJoCo envs (`*-v5`) need `sa` built with the `mujoco` feature.
        None if envs.iter().any(|e| e.ends_with("-v5")) => sa_bin::build(&["mujoco"])?,
        None => sa_bin::build(&[])?,
    };
    eprintln!(
        "scale {} on the {} suite: {} runs ({} algos x {} envs x {seeds} seeds, {steps} steps each), {jobs} at a time, output in {}",
        args.scale,
        args.suite.name(),
        specs.len(),
        algos.len(),
        envs.len(),
        out.display()
    );

    let grid_cfg = grid::GridConfig {
        sa_bin: &sa,
        scale: &args.scale,
        steps,
        jobs,
        out_dir: &out,
        sets: &preset_sets,
    };
    let outcome = match args.executor {
        Executor::Slurm => slurm::run(&grid_cfg, &specs, &args.slurm, args.dry_run)?,
        Executor::Local if args.dry_run => return grid::dry_run(&grid_cfg, &specs),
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
        algos,
        envs,
        seeds: (1..=seeds).collect(),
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

fn plot_existing(args: PlotArgs) -> Result<()> {
    let runs_dir = absolute(&args.runs)?;
    let out = absolute(&args.out)?;
    // A bad reference file is refused before anything is read or drawn.
    let reference = load_reference(args.reference.as_deref())?;
    let (paper, paper_source) = paper_numbers(reference.as_ref())?;
    let entries = fs::read_dir(&runs_dir)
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
            continue;
        };
        // The config has the env id as given (`rapier/HalfCheetah-v0`, not `rapier-...`).
        let spec = runs::spec_from_config(&path)
            .filter(|s| s.name() == dir_name)
            .unwrap_or(parsed);
        if !runs::metrics_path(&path).is_file() {
            eprintln!("warning: {} has no metrics.csv; skipped", path.display());
            continue;
        }
        if !runs::is_finished(&path) {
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

    let steps = match args.steps {
        Some(s) => s,
        None => specs
            .iter()
            .filter_map(|s| runs::max_global_step(&runs::metrics_path(&runs_dir.join(s.name()))))
            .max()
            .unwrap_or(0)
            .max(1),
    };
    let uniq = |f: fn(&RunSpec) -> String| -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for s in &specs {
            let x = f(s);
            if !v.contains(&x) {
                v.push(x);
            }
        }
        v
    };
    let seeds: BTreeSet<u64> = specs.iter().map(|s| s.seed).collect();
    let mut algos = uniq(|s| s.algo.clone());
    algos.sort_by_key(|a| report::algo_rank(a));
    let settings = Settings {
        scale: "plot (existing runs)".into(),
        suite: None,
        algos,
        envs: uniq(|s| s.env.clone()),
        seeds: seeds.into_iter().collect(),
        steps,
        jobs: None,
        runs_dir: runs_dir.display().to_string(),
        sets: Vec::new(),
    };
    fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let summary = report::write_report(&Request {
        settings: &settings,
        runs_dir: &runs_dir,
        runs: &specs,
        failed: &[],
        // The grid's own record, when the runs directory is a reproduce-paper output's.
        timing: runs_dir
            .parent()
            .and_then(grid::read_timing)
            .map(|t| Timing {
                wall_time_s: t.wall_time_s,
                env_steps: t.env_steps,
                invocations: t.invocations,
            }),
        out_dir: &out,
        reference: reference.as_ref(),
        paper: &paper,
        paper_source,
        skills: &existing_skills(&runs_dir, &specs, &out),
    })?;
    print_summary(&summary, &out);
    Ok(())
}

/// The `--reference` curves of `reproduce-paper` and `plot` (MuJoCo ones for `paper`), if given.
fn load_reference(arg: Option<&Path>) -> Result<Option<Reference>> {
    arg.map(|a| Reference::load(&reference::resolve(a, Shipped::Mujoco)?))
        .transpose()
}

/// The paper's numbers at 1M: from `reference` when given, else the embedded table.
fn paper_numbers(reference: Option<&Reference>) -> Result<(Vec<PaperNumber>, String)> {
    Ok(match reference {
        Some(r) => (
            reference::paper_table(r, 1e6),
            format!("computed from `{}` at 1M steps", r.source),
        ),
        None => (
            reference::embedded_paper_table()?,
            "`xtask/paper_1m.csv`, computed from the authors' logs \
             (`xtask/data/reference/sa_paper_mujoco_curves.csv.gz`) by `cargo xtask paper-table`"
                .to_owned(),
        ),
    })
}

/// The skill analysis of one SA run per env (the lowest seed that finished), into
/// `OUT/skills/<env>/`. A failure is reported and leaves that env out; it never stops the grid.
fn analyse_sa_runs(
    sa: &Path,
    runs_dir: &Path,
    finished: &[RunSpec],
    out: &Path,
) -> Vec<SkillSection> {
    let mut chosen: Vec<&RunSpec> = Vec::new();
    for run in finished.iter().filter(|r| r.algo == "sa") {
        match chosen.iter_mut().find(|c| c.env == run.env) {
            Some(c) if run.seed < c.seed => *c = run,
            Some(_) => {}
            None => chosen.push(run),
        }
    }
    let mut sections = Vec::new();
    for run in chosen {
        let run_dir = runs_dir.join(run.name());
        let rel = format!("skills/{}", file_safe(&run.env));
        let dir = out.join(&rel);
        eprintln!("skill analysis of {} into {}", run.name(), dir.display());
        let result = skills::run_sa_analyze(sa, &run_dir.join("checkpoints/latest.ckpt"), &dir, 4)
            .and_then(|()| draw_analysis(&dir, Some(&runs::metrics_path(&run_dir))));
        match result {
            Ok(drawn) => sections.push(section(run, &rel, drawn)),
            Err(e) => eprintln!(
                "warning: the skill analysis of {} failed: {e:#}",
                run.name()
            ),
        }
    }
    sections
}

/// For `plot`: the analyses already under `OUT/skills/<env>/` (from an earlier reproduce-paper).
fn existing_skills(runs_dir: &Path, specs: &[RunSpec], out: &Path) -> Vec<SkillSection> {
    let mut sections = Vec::new();
    let mut seen = BTreeSet::new();
    for run in specs.iter().filter(|r| r.algo == "sa") {
        let rel = format!("skills/{}", file_safe(&run.env));
        let dir = out.join(&rel);
        if !seen.insert(rel.clone()) || !dir.join("skills.json").is_file() {
            continue;
        }
        let metrics = runs::metrics_path(&runs_dir.join(run.name()));
        match draw_analysis(&dir, metrics.is_file().then_some(metrics.as_path())) {
            Ok(drawn) => sections.push(section(run, &rel, drawn)),
            Err(e) => eprintln!("warning: cannot redraw {}: {e:#}", dir.display()),
        }
    }
    sections
}

/// The report shows the durations, timelines, W_S and the perturbation figure of the most
/// used skill; `analysis.md` beside them has every figure.
fn section(run: &RunSpec, rel: &str, drawn: skills::Drawn) -> SkillSection {
    let mut notes = drawn.notes;
    notes.push(format!(
        "every figure, the perturbation of each skill included: [`{rel}/analysis.md`]({rel}/analysis.md)"
    ));
    SkillSection {
        env: run.env.clone(),
        run: run.name(),
        figures: drawn
            .figures
            .into_iter()
            .filter(|(_, file)| {
                !file.starts_with("perturbation_") || Some(file) == drawn.main_perturbation.as_ref()
            })
            .map(|(caption, file)| (caption, format!("{rel}/{file}")))
            .collect(),
        notes,
    }
}

/// Draws the figures of `dir/skills.json` and writes `dir/analysis.md`.
fn draw_analysis(dir: &Path, metrics: Option<&Path>) -> Result<skills::Drawn> {
    let data = skills::load(&dir.join("skills.json"))?;
    let drawn = skills::draw_all(&data, metrics, dir)?;
    let mut md = format!(
        "# Skill analysis: {} at step {}

",
        data.env, data.global_step
    );
    for note in &drawn.notes {
        md.push_str(&format!(
            "- {note}
"
        ));
    }
    md.push('\n');
    for (caption, file) in &drawn.figures {
        md.push_str(&format!("![{caption}]({file})\n\n*{caption}*\n\n"));
    }
    fsutil::write_atomic(&dir.join("analysis.md"), md.as_bytes())?;
    Ok(drawn)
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
    skills::run_sa_analyze(&sa, &checkpoint, &out, args.episodes)?;
    // RUN/checkpoints/latest.ckpt -> RUN/metrics.csv, for the durations over training.
    let metrics = checkpoint
        .parent()
        .and_then(Path::parent)
        .map(runs::metrics_path)
        .filter(|p| p.is_file());
    let drawn = draw_analysis(&out, metrics.as_deref())?;
    for note in &drawn.notes {
        println!("{note}");
    }
    println!("analysis: {}", out.join("analysis.md").display());
    Ok(())
}

/// `mujoco` when the checkpoint's run directory holds a `-v5` env's config.
fn sa_features_for_checkpoint(checkpoint: &Path) -> Vec<&'static str> {
    let config = checkpoint
        .parent()
        .and_then(Path::parent)
        .map(|run| run.join("config.toml"));
    let text = config
        .and_then(|c| fs::read_to_string(c).ok())
        .unwrap_or_default();
    if text
        .lines()
        .any(|l| l.starts_with("env =") && l.contains("-v5"))
    {
        vec!["mujoco"]
    } else {
        Vec::new()
    }
}

fn paper_table(args: PaperTableArgs) -> Result<()> {
    let reference = Reference::load(&reference::resolve(&args.reference, Shipped::Mujoco)?)?;
    let table = reference::paper_table(&reference, args.step as f64);
    let out = match &args.out {
        Some(p) => absolute(p)?,
        None => sa_bin::workspace_root().join("xtask").join("paper_1m.csv"),
    };
    fsutil::write_atomic(&out, reference::table_csv(&table)?.as_bytes())?;
    for p in &table {
        println!(
            "{:<28} {:<8} n={:<3} {:.1} ± {:.1}",
            p.env, p.algorithm, p.n, p.mean, p.stderr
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
