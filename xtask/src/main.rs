//! `cargo xtask`: developer tasks for the skill-action workspace.
//!
//! - `cargo xtask reproduce-paper --scale smoke`: build `sa`, run the grid of
//!   training runs, write the report (report.md, summary.json, figures).
//! - `cargo xtask plot --runs DIR --out DIR`: the report alone, from
//!   existing run directories.
//! - `cargo xtask bench`: env-steps per second of whole training runs, one
//!   thread each, per algorithm and backend (results/bench/bench.md).

mod bench;
mod env_speed;
mod fsutil;
mod grid;
mod mujoco_setup;
mod mujoco_speed;
mod plot;
mod presets;
mod report;
mod runs;
mod sa_bin;
mod stats;

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};

use crate::report::{Request, Settings, Timing};
use crate::runs::RunSpec;

#[derive(Parser)]
#[command(
    name = "xtask",
    about = "Developer tasks for the skill-action workspace"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Build `sa`, train the grid of runs of a preset, and write the report.
    ReproducePaper(ReproduceArgs),
    /// Write the report (report.md, summary.json, figures) from existing runs.
    Plot(PlotArgs),
    /// Build `sa` and measure env-steps/s of whole training runs per algorithm and backend.
    Bench(bench::BenchArgs),
    /// Install the pinned mujoco and gymnasium wheels into `.mujoco/` and prepare linking.
    SetupMujoco(mujoco_setup::SetupMujocoArgs),
}

#[derive(Args)]
struct ReproduceArgs {
    /// Preset from xtask/presets.toml (smoke, quick, pendulum, paper).
    #[arg(long, default_value = "smoke")]
    scale: String,
    /// Algorithms, comma-separated (overrides the preset).
    #[arg(long, value_name = "A,B")]
    algos: Option<String>,
    /// Environment ids, comma-separated (overrides the preset).
    #[arg(long, value_name = "E1,E2")]
    envs: Option<String>,
    /// Number of seeds; runs use seeds 1..=N (overrides the preset).
    #[arg(long, value_name = "N")]
    seeds: Option<u64>,
    /// Environment steps per run, e.g. 20480 or 2e6 (overrides the preset).
    #[arg(long, value_name = "N", value_parser = presets::parse_steps)]
    steps: Option<u64>,
    /// Runs in parallel [default: number of cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Output directory [default: <workspace>/results/<scale>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Use this training binary instead of building `sa` with cargo.
    #[arg(long, value_name = "PATH")]
    sa_bin: Option<PathBuf>,
}

#[derive(Args)]
struct PlotArgs {
    /// Directory holding run directories named ALGO__ENV__sSEED.
    #[arg(long, value_name = "DIR")]
    runs: PathBuf,
    /// Where to write report.md, summary.json and figures/.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Steps per run, for the grid spacing [default: the last logged step].
    #[arg(long, value_name = "N", value_parser = presets::parse_steps)]
    steps: Option<u64>,
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Cmd::ReproducePaper(args) => reproduce(args),
        Cmd::Plot(args) => plot_existing(args),
        Cmd::Bench(args) => bench::run(args),
        Cmd::SetupMujoco(args) => mujoco_setup::run(args),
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
        .map_or(preset.algos, presets::parse_list);
    let envs = args
        .envs
        .as_deref()
        .map_or(preset.envs, presets::parse_list);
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
        None => sa_bin::workspace_root().join("results").join(&args.scale),
    };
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

    let sa = match &args.sa_bin {
        Some(path) => absolute(path)?,
        // Gymnasium's MuJoCo envs (`*-v5`) need `sa` built with the `mujoco` feature.
        None if envs.iter().any(|e| e.ends_with("-v5")) => sa_bin::build(&["mujoco"])?,
        None => sa_bin::build(&[])?,
    };
    eprintln!(
        "scale {}: {} runs ({} algos x {} envs x {seeds} seeds, {steps} steps each), {jobs} at a time, output in {}",
        args.scale,
        specs.len(),
        algos.len(),
        envs.len(),
        out.display()
    );

    let outcome = grid::run_grid(
        &grid::GridConfig {
            sa_bin: &sa,
            scale: &args.scale,
            steps,
            jobs,
            out_dir: &out,
            sets: &preset_sets,
        },
        &specs,
    )?;
    let wall = outcome.wall_time.as_secs_f64();
    eprintln!(
        "grid done in {wall:.1} s: {} finished ({} already before), {} failed",
        outcome.finished.len(),
        outcome.skipped,
        outcome.failed.len()
    );

    let runs_dir = grid::runs_dir(&out);
    let settings = Settings {
        scale: args.scale.clone(),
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
            wall_time_s: wall,
            env_steps: outcome.env_steps,
        }),
        out_dir: &out,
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
    let entries = fs::read_dir(&runs_dir)
        .with_context(|| format!("cannot read the runs directory {}", runs_dir.display()))?;
    let mut specs = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot read {}", runs_dir.display()))?;
        let path = entry.path();
        if !path.is_dir() {
            continue;
        }
        let Some(spec) = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(RunSpec::parse_name)
        else {
            continue;
        };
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
    let settings = Settings {
        scale: "plot (existing runs)".into(),
        algos: uniq(|s| s.algo.clone()),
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
        timing: None,
        out_dir: &out,
    })?;
    print_summary(&summary, &out);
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
