//! `cargo xtask bench`: env-steps per second of whole training runs, one
//! thread each, for every (algorithm, backend) pair, measured in one
//! invocation so the PPO baseline always comes with the numbers it is
//! compared to.
//!
//! Runs go one at a time (never in parallel: they would skew each other's
//! timing), each as `RAYON_NUM_THREADS=1 sa train ...`. The report is
//! `<out>/bench.md` (also printed) and `<out>/bench.json`.

use std::fmt::Write as _;
use std::fs::{self, File};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;

use crate::env_speed::{EnvSpeed, env_speeds, render_env_speed};
use crate::fsutil::tail;
pub use crate::machine::{Machine, machine};
use crate::runs::{self, MetricRow};
use crate::{absolute, check_algos, check_names, mujoco_speed, presets, sa_bin};
use command::{command_line, shell_quote};
use sa_run::write_atomic;

/// Metric names read from `metrics.csv` (one row per PPO iteration).
use sa_run::metrics::{ROLLOUT_SECONDS, SPS, UPDATE_SECONDS};
/// The seed of every benchmark run.
const SEED: u64 = 1;
/// Lines of a failed run's log shown in the error.
const LOG_TAIL_LINES: usize = 20;

#[derive(Args)]
pub struct BenchArgs {
    /// Algorithms, comma-separated.
    #[arg(long, value_name = "A,B", default_value = "sa,ppo")]
    algos: String,
    /// Backends, comma-separated.
    #[arg(long, value_name = "B1,B2", default_value = "flex,ndarray")]
    backends: String,
    /// Environment id.
    #[arg(long, value_name = "ENV", default_value = "Pendulum-v1")]
    env: String,
    /// Environment steps per run, e.g. 20480 or 1e5.
    #[arg(long, value_name = "N", default_value = "20480", value_parser = sa_run::parse_steps)]
    steps: u64,
    /// Runs per (algorithm, backend); repeats are interleaved, every second one in the reverse
    /// order (a drift of the machine's speed then favours no algorithm, M or build).
    #[arg(long, value_name = "N", default_value_t = 1)]
    repeats: u32,
    /// Output directory [default: <workspace>/results/bench].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Use this training binary instead of building `sa` with cargo.
    #[arg(long, value_name = "PATH")]
    sa_bin: Option<PathBuf>,
    /// Also time this other `sa` binary (e.g. built from an older commit), interleaved run by
    /// run with the current one: before/after numbers from one invocation (`build` column).
    #[arg(long, value_name = "PATH")]
    baseline_bin: Option<PathBuf>,
    /// Random-action steps per env for the env-speed table (`sa env-speed`); 0 skips it.
    #[arg(long, value_name = "N", default_value = "20000", value_parser = crate::env_speed::parse_steps_or_zero)]
    env_speed_steps: u64,
    /// Envs of the env-speed table, comma-separated, or `all`.
    #[arg(long, value_name = "E1,E2", default_value = "all")]
    env_speed_envs: String,
    /// Only the env-speed tables: no training runs.
    #[arg(long)]
    env_speed_only: bool,
    /// Build `sa` with the `mujoco` feature and add the MuJoCo tables: ours, the physics alone
    /// and the Python reference (Gymnasium's envs; dm_control's suite tasks), `cargo xtask
    /// setup-mujoco` first.
    #[arg(long)]
    mujoco: bool,
    /// Time each algorithm with skills or options at each of these counts M (e.g. 4,16,64),
    /// PPO once, and add the table of cost against M.
    #[arg(long, value_name = "M1,M2")]
    skills: Option<String>,
}

/// What one run's `metrics.csv` says about its speed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Perf {
    /// The largest `global_step` logged.
    pub env_steps: u64,
    /// PPO iterations: the number of `perf/update_seconds` rows.
    pub iterations: u64,
    /// Sum of `perf/rollout_seconds` (acting and stepping the environments).
    pub rollout_s: f64,
    /// Sum of `perf/update_seconds` (the PPO update).
    pub update_s: f64,
    /// `charts/SPS` of the last iteration (cumulative env-steps/s of the run).
    pub last_sps: f64,
}

/// Reads and sums the timing metrics of a run's `metrics.csv`.
pub fn read_perf(metrics_csv: &Path) -> Result<Perf> {
    let mut reader = runs::open_metrics(metrics_csv)?;
    let mut max_step: Option<f64> = None;
    let (mut rollout_s, mut update_s) = (0.0, 0.0);
    let (mut rollout_rows, mut update_rows) = (0u64, 0u64);
    // (global_step, value) of the last `charts/SPS` row by step, later rows winning ties.
    let mut last_sps: Option<(f64, f64)> = None;
    for (i, row) in reader.deserialize::<MetricRow>().enumerate() {
        let row = row
            .with_context(|| format!("{}: malformed data row {}", metrics_csv.display(), i + 1))?;
        if !row.global_step.is_finite() || row.global_step < 0.0 {
            bail!(
                "{}: data row {} has an invalid global_step {}",
                metrics_csv.display(),
                i + 1,
                row.global_step
            );
        }
        max_step = Some(max_step.map_or(row.global_step, |m: f64| m.max(row.global_step)));
        let finite = row.value.is_finite();
        match row.metric.as_str() {
            ROLLOUT_SECONDS if finite => {
                rollout_s += row.value;
                rollout_rows += 1;
            }
            UPDATE_SECONDS if finite => {
                update_s += row.value;
                update_rows += 1;
            }
            SPS if finite && last_sps.is_none_or(|(step, _)| row.global_step >= step) => {
                last_sps = Some((row.global_step, row.value));
            }
            _ => {}
        }
    }
    let missing = [
        (ROLLOUT_SECONDS, rollout_rows == 0),
        (UPDATE_SECONDS, update_rows == 0),
        (SPS, last_sps.is_none()),
    ];
    let missing: Vec<&str> = missing.iter().filter(|m| m.1).map(|m| m.0).collect();
    if !missing.is_empty() {
        bail!(
            "{} has no {} rows (is the run empty, or was `sa` built from an older version?)",
            metrics_csv.display(),
            missing.join(", ")
        );
    }
    Ok(Perf {
        env_steps: max_step.map_or(0, |s| s as u64),
        iterations: update_rows,
        rollout_s,
        update_s,
        last_sps: last_sps.map_or(f64::NAN, |(_, v)| v),
    })
}

/// One benchmark run: its `metrics.csv` and the wall time measured here.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub algo: String,
    pub backend: String,
    /// `current`, or `baseline` for `--baseline-bin`.
    pub build: String,
    pub repeat: u32,
    pub run_dir: String,
    /// Wall time of the `sa train` process, start to exit.
    pub wall_s: f64,
    pub perf: Perf,
}

/// A row of the report: one (algorithm, backend) over its repeats. Seconds
/// and steps are means over the repeats; rates and shares are ratios of sums.
/// `None` (JSON `null`, `-` in the table) where a denominator is zero.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    pub algo: String,
    pub backend: String,
    pub build: String,
    pub runs: usize,
    pub env_steps: f64,
    pub wall_s: f64,
    /// Env steps / wall seconds.
    pub wall_env_steps_per_s: Option<f64>,
    /// Mean over repeats of the last `charts/SPS`.
    pub last_sps: f64,
    pub rollout_s: f64,
    pub update_s: f64,
    /// Update seconds / (rollout + update seconds), in percent.
    pub update_share_pct: Option<f64>,
    /// Env steps / rollout seconds.
    pub rollout_env_steps_per_s: Option<f64>,
    /// Update seconds per PPO iteration, in milliseconds.
    pub update_ms_per_iter: Option<f64>,
}

fn ratio(num: f64, den: f64) -> Option<f64> {
    (den > 0.0 && num.is_finite() && den.is_finite()).then(|| num / den)
}

/// Aggregates the runs of one (algorithm, backend, build); `None` when there are none.
pub fn aggregate(algo: &str, backend: &str, build: &str, results: &[RunResult]) -> Option<Row> {
    let mine: Vec<&RunResult> = results
        .iter()
        .filter(|r| r.algo == algo && r.backend == backend && r.build == build)
        .collect();
    if mine.is_empty() {
        return None;
    }
    let n = mine.len() as f64;
    let sum = |f: &dyn Fn(&RunResult) -> f64| mine.iter().map(|r| f(r)).sum::<f64>();
    let steps = sum(&|r| r.perf.env_steps as f64);
    let wall = sum(&|r| r.wall_s);
    let rollout = sum(&|r| r.perf.rollout_s);
    let update = sum(&|r| r.perf.update_s);
    let iterations = sum(&|r| r.perf.iterations as f64);
    Some(Row {
        algo: algo.to_owned(),
        backend: backend.to_owned(),
        build: build.to_owned(),
        runs: mine.len(),
        env_steps: steps / n,
        wall_s: wall / n,
        wall_env_steps_per_s: ratio(steps, wall),
        last_sps: sum(&|r| r.perf.last_sps) / n,
        rollout_s: rollout / n,
        update_s: update / n,
        update_share_pct: ratio(100.0 * update, rollout + update),
        rollout_env_steps_per_s: ratio(steps, rollout),
        update_ms_per_iter: ratio(1000.0 * update, iterations),
    })
}

/// The machine and toolchain the numbers were measured on.
#[derive(Serialize)]
struct BenchJson<'a> {
    machine: &'a Machine,
    command: &'a str,
    run_command: &'a str,
    sa_bin: String,
    env: &'a str,
    steps: u64,
    repeats: u32,
    rows: &'a [Row],
    runs: &'a [RunResult],
    env_speed: &'a [EnvSpeed],
    mujoco: &'a [mujoco_speed::MujocoSpeed],
}

pub fn run(args: BenchArgs) -> Result<()> {
    let algos = presets::parse_list(&args.algos);
    let backends = presets::parse_list(&args.backends);
    check_algos(&algos)?;
    check_names("backend", &backends)?;
    for (kind, list) in [("--algos", &algos), ("--backends", &backends)] {
        if let Some((i, dup)) = list
            .iter()
            .enumerate()
            .find(|(i, x)| list[..*i].contains(x))
        {
            bail!("{kind} lists {dup:?} twice (entry {})", i + 1);
        }
    }
    if args.env.trim().is_empty() {
        bail!("--env must not be empty");
    }
    let skill_counts = args.skills.as_deref().map(skills::parse).transpose()?;
    let entries = skills::entries(&algos, skill_counts.as_deref().unwrap_or(&[]));
    if args.repeats == 0 {
        bail!("--repeats must be at least 1");
    }
    let out = match &args.out {
        Some(dir) => absolute(dir)?,
        None => sa_bin::workspace_root().join("results").join("bench"),
    };
    fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;

    let sa = match &args.sa_bin {
        Some(path) => absolute(path)?,
        None => sa_bin::build(if args.mujoco { &["mujoco"] } else { &[] })?,
    };
    let mut builds = vec![("current", sa.clone())];
    if let Some(path) = &args.baseline_bin {
        let path = absolute(path)?;
        if !path.is_file() {
            bail!("--baseline-bin {}: no such file", path.display());
        }
        builds.push(("baseline", path));
    }
    let machine = machine();
    let command = command_line(&args);
    let speeds = if args.env_speed_steps > 0 {
        eprintln!(
            "bench: env speed, {} random-action steps per env ({})",
            args.env_speed_steps, args.env_speed_envs
        );
        env_speeds(&sa, &args.env_speed_envs, args.env_speed_steps, false)?
    } else {
        Vec::new()
    };
    let mut speed_md = if speeds.is_empty() {
        String::new()
    } else {
        render_env_speed(&machine, &command, &speeds)
    };
    let mut mujoco = Vec::new();
    if args.mujoco && args.env_speed_steps > 0 {
        for suite in [mujoco_speed::Suite::Gymnasium, mujoco_speed::Suite::Dmc] {
            mujoco.extend(mujoco_speed::measure(&sa, suite, args.env_speed_steps)?);
        }
    }
    if !mujoco.is_empty() {
        speed_md.push('\n');
        speed_md.push_str(&mujoco_speed::render(&machine, &command, &mujoco));
    }
    if args.env_speed_only {
        let json = serde_json::to_string_pretty(&serde_json::json!({
            "machine": &machine, "command": &command, "env_speed": &speeds, "mujoco": &mujoco,
        }))?;
        write_atomic(&out.join("env-speed.md"), speed_md.as_bytes())?;
        write_atomic(&out.join("env-speed.json"), json.as_bytes())?;
        print!("{speed_md}");
        eprintln!("wrote {}", out.join("env-speed.md").display());
        return Ok(());
    }
    let total = entries.len() * backends.len() * builds.len() * args.repeats as usize;
    eprintln!(
        "bench: {total} runs of {} steps on {}, one at a time, RAYON_NUM_THREADS=1, output in {}",
        args.steps,
        args.env,
        out.display()
    );

    let mut results = Vec::new();
    for slot in order::schedule(args.repeats, entries.len(), backends.len(), builds.len()) {
        let (entry, backend) = (&entries[slot.entry], &backends[slot.backend]);
        let (build, bin) = &builds[slot.build];
        let repeat = slot.repeat;
        let done = results.len();
        let suffix = if *build == "current" { "" } else { "-baseline" };
        let name = format!(
            "{}-{}{suffix}-r{repeat}",
            runs::file_safe(&entry.label),
            runs::file_safe(backend)
        );
        eprintln!("[{}/{total}] {name} ...", done + 1);
        let result = run_one(bin, &out, &name, (entry, backend, build), repeat, &args)?;
        let p = &result.perf;
        eprintln!(
            "[{}/{total}] {name}: {} env steps in {:.1} s wall ({:.0} env-steps/s), rollout {:.1} s, update {:.1} s",
            done + 1,
            p.env_steps,
            result.wall_s,
            p.env_steps as f64 / result.wall_s.max(1e-9),
            p.rollout_s,
            p.update_s
        );
        results.push(result);
    }

    let rows: Vec<Row> = entries
        .iter()
        .map(|e| &e.label)
        .flat_map(|a| backends.iter().map(move |b| (a, b)))
        .flat_map(|(a, b)| builds.iter().map(move |(build, _)| (a, b, *build)))
        .filter_map(|(a, b, build)| aggregate(a, b, build, &results))
        .collect();
    let mut run_command = format!(
        "RAYON_NUM_THREADS=1 sa train --algo A --env {} --steps {} --seed {SEED} --backend B --out {}/A-B-rK",
        shell_quote(&args.env),
        args.steps,
        shell_quote(&out.display().to_string())
    );
    if skill_counts.is_some() {
        run_command.push_str(
            " --set sa.num_skills=M (SA) or --set options.num_options=M (the option baselines)",
        );
    }
    let mut sa_desc = match &args.sa_bin {
        Some(_) => format!("`{}` (given by --sa-bin)", sa.display()),
        None => format!(
            "built by `cargo build -p sa-experiments --bin sa{}` (the optimised dev profile)",
            if args.mujoco {
                " --features mujoco"
            } else {
                ""
            }
        ),
    };
    if let Some((_, path)) = builds.get(1) {
        sa_desc.push_str(&format!(
            "; build `baseline`: `{}` (given by --baseline-bin), interleaved run by run with the current build: each repeat runs the (algorithm, backend, build) triples in order, every second repeat in the reverse order",
            path.display()
        ));
    }
    let mut markdown = render_markdown(&machine, &command, &run_command, &sa_desc, &rows, &results);
    if let Some(counts) = &skill_counts {
        markdown.push_str(&skills::render(&rows, &results, &entries, counts));
    }
    if !speed_md.is_empty() {
        markdown.push('\n');
        markdown.push_str(&speed_md);
    }
    let json = serde_json::to_string_pretty(&BenchJson {
        machine: &machine,
        command: &command,
        run_command: &run_command,
        sa_bin: sa.display().to_string(),
        env: &args.env,
        steps: args.steps,
        repeats: args.repeats,
        rows: &rows,
        runs: &results,
        env_speed: &speeds,
        mujoco: &mujoco,
    })
    .context("cannot serialise the benchmark results")?;
    write_atomic(&out.join("bench.md"), markdown.as_bytes())?;
    write_atomic(&out.join("bench.json"), json.as_bytes())?;
    print!("{markdown}");
    eprintln!(
        "wrote {} and {}",
        out.join("bench.md").display(),
        out.join("bench.json").display()
    );
    Ok(())
}

/// Runs `sa train` once into `<out>/<name>` (deleted first), logging to
/// `<out>/<name>.log`, and reads its metrics.
fn run_one(
    sa: &Path,
    out: &Path,
    name: &str,
    (entry, backend, build): (&skills::Entry, &str, &str),
    repeat: u32,
    args: &BenchArgs,
) -> Result<RunResult> {
    let run_dir = out.join(name);
    if run_dir.exists() {
        fs::remove_dir_all(&run_dir)
            .with_context(|| format!("cannot delete the old run {}", run_dir.display()))?;
    }
    let mut cmd = Command::new(sa);
    cmd.arg("train")
        .args(["--algo", &entry.algo, "--env", &args.env])
        .args(["--steps", &args.steps.to_string()])
        .args(["--seed", &SEED.to_string()])
        .args(["--backend", backend])
        .args(entry.sets().iter().flat_map(|set| ["--set", set.as_str()]))
        .arg("--out")
        .arg(&run_dir)
        .env("RAYON_NUM_THREADS", "1")
        .stdin(Stdio::null());

    let log = out.join(format!("{name}.log"));
    let mut log_file =
        File::create(&log).with_context(|| format!("cannot create the log {}", log.display()))?;
    writeln!(log_file, "=== xtask bench: {cmd:?}")
        .with_context(|| format!("cannot write the log {}", log.display()))?;
    let err = log_file
        .try_clone()
        .with_context(|| format!("cannot reopen the log {}", log.display()))?;

    let start = Instant::now();
    let status = cmd
        .stdout(log_file)
        .stderr(err)
        .status()
        .with_context(|| format!("cannot start {}", sa.display()))?;
    let wall_s = start.elapsed().as_secs_f64();
    if !status.success() {
        bail!(
            "`sa train` for {name} exited with {status}\n--- last {LOG_TAIL_LINES} lines of {} ---\n{}\n---",
            log.display(),
            tail(&log, LOG_TAIL_LINES)
        );
    }
    if !sa_run::is_finished(&run_dir) {
        bail!(
            "`sa train` for {name} exited successfully but {} does not say \"state\": \"finished\"",
            sa_run::RunPaths::new(&run_dir).status().display()
        );
    }
    let perf = read_perf(&sa_run::RunPaths::new(&run_dir).metrics_csv())?;
    Ok(RunResult {
        algo: entry.label.clone(),
        backend: backend.to_owned(),
        build: build.to_owned(),
        repeat,
        run_dir: run_dir.display().to_string(),
        wall_s,
        perf,
    })
}

fn fmt_opt(value: Option<f64>, decimals: usize) -> String {
    value.map_or_else(|| "-".to_owned(), |v| format!("{v:.decimals$}"))
}

/// The table header; `runs` names the third column.
fn table_header(runs: &str) -> String {
    format!(
        "| algo | backend | build | {runs} | env steps | wall s | env-steps/s (wall) | SPS (last charts/SPS) | rollout s | update s | update % | rollout env-steps/s | update ms/iter |\n\
         |---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
}

/// A table line; `runs` is the third cell (the run count, or the repeat).
fn table_line(row: &Row, runs: &str) -> String {
    format!(
        "| {} | {} | {} | {runs} | {:.0} | {:.2} | {} | {:.0} | {:.2} | {:.2} | {} | {} | {} |\n",
        row.algo,
        row.backend,
        row.build,
        row.env_steps,
        row.wall_s,
        fmt_opt(row.wall_env_steps_per_s, 0),
        row.last_sps,
        row.rollout_s,
        row.update_s,
        fmt_opt(row.update_share_pct, 1),
        fmt_opt(row.rollout_env_steps_per_s, 0),
        fmt_opt(row.update_ms_per_iter, 1),
    )
}

/// The report: machine, commands, the table per (algorithm, backend) and,
/// with repeats, a table per run.
pub fn render_markdown(
    machine: &Machine,
    command: &str,
    run_command: &str,
    sa_desc: &str,
    rows: &[Row],
    results: &[RunResult],
) -> String {
    let mut md = String::new();
    md.push_str("## Env-steps per second of whole training runs (one thread each)\n\n");
    let _ = writeln!(md, "- date (UTC): {}", machine.date_utc);
    let _ = writeln!(
        md,
        "- machine: {}, {} logical CPUs",
        machine.cpu, machine.logical_cpus
    );
    let _ = writeln!(md, "- rustc: {}", machine.rustc);
    let _ = writeln!(md, "- command: `{command}`");
    let _ = writeln!(md, "- each run, one at a time: `{run_command}`");
    let _ = writeln!(md, "- sa: {sa_desc}\n");
    md.push_str(&table_header("runs"));
    for row in rows {
        md.push_str(&table_line(row, &row.runs.to_string()));
    }
    if rows.iter().any(|r| r.runs > 1) {
        md.push_str("\nSeconds and steps are means over the runs; rates and shares are ratios of sums.\n\n### Individual runs\n\n");
        md.push_str(&table_header("repeat"));
        for r in results {
            if let Some(row) = aggregate(&r.algo, &r.backend, &r.build, std::slice::from_ref(r)) {
                md.push_str(&table_line(&row, &format!("r{}", r.repeat)));
            }
        }
    }
    md
}

mod command;
mod order;
mod skills;

#[cfg(test)]
mod tests;
