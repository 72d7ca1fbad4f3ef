//! `reproduce-paper --executor slurm`: the grid's unfinished runs as one Slurm job array.
//!
//! `DIR/slurm/runs.txt` holds one `sa train ... --resume` command per run, and
//! `DIR/slurm/array.sh` the batch script with its `#SBATCH` options: array task `i` runs lines
//! `i*K+1 ..= i*K+K` one after another. The script can be read and re-submitted by hand
//! (`sbatch DIR/slurm/array.sh`). `DIR/slurm/array.json` remembers the array, so the same
//! command attaches to a live array instead of submitting a second one. Progress comes from
//! the runs' `status.json` files, the array's end from `squeue`.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::{Deserialize, Serialize};

use crate::grid::{self, GridConfig, GridOutcome, GridTiming, Progress, RunState};
use crate::runs::RunSpec;
use sa_run::write_atomic;

#[derive(Args, Debug, Clone)]
pub struct SlurmArgs {
    /// Slurm partition (`sbatch --partition`) [default: the cluster's default].
    #[arg(long, value_name = "P")]
    pub partition: Option<String>,
    /// Slurm account (`sbatch --account`).
    #[arg(long, value_name = "A")]
    pub account: Option<String>,
    /// Time limit of one array task (`sbatch --time`), e.g. 04:00:00; size it for
    /// --runs-per-task runs, or use --requeue.
    #[arg(long, value_name = "HH:MM:SS")]
    pub time: Option<String>,
    /// CPUs per array task; its runs get as many threads.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub cpus_per_run: usize,
    /// Runs each array task runs one after another.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub runs_per_task: usize,
    /// Array tasks running at once (`--array=...%N`) [default: no limit].
    #[arg(long, value_name = "N")]
    pub max_parallel: Option<usize>,
    /// Requeue a task that is preempted or stopped (its runs resume from their checkpoints).
    #[arg(long)]
    pub requeue: bool,
    /// One more `sbatch` argument, e.g. --sbatch-arg=--qos=long (repeatable).
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
}

/// The array this output directory submitted last.
#[derive(Debug, Serialize, Deserialize)]
struct ArrayRecord {
    job_id: String,
    runs: Vec<String>,
    submitted_unix: u64,
}

fn slurm_dir(out: &Path) -> PathBuf {
    out.join("slurm")
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join(program).is_file()))
}

/// Run a Slurm command; its stdout, or an error with its stderr.
fn slurm(program: &str, args: &[String]) -> Result<String> {
    let o = Command::new(program)
        .args(args)
        .output()
        .with_context(|| format!("cannot run `{program}`"))?;
    if !o.status.success() {
        bail!(
            "`{program} {}` failed ({}): {}",
            args.join(" "),
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

/// Single-quote `s` for bash.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

pub fn check_args(args: &SlurmArgs) -> Result<()> {
    if args.cpus_per_run == 0 || args.runs_per_task == 0 || args.max_parallel == Some(0) {
        bail!("--cpus-per-run, --runs-per-task and --max-parallel must be at least 1");
    }
    if !on_path("sbatch") || !on_path("squeue") {
        bail!(
            "--executor slurm needs Slurm's `sbatch` and `squeue` on PATH, and they are not there; \
             on a cluster, run this on a login node (load its Slurm module), or start a \
             single-node Slurm here with `cargo xtask slurm-local up`"
        );
    }
    if let Some(p) = &args.partition {
        let known = slurm("sinfo", &["-h".into(), "-o".into(), "%P".into()]).unwrap_or_default();
        let known: Vec<&str> = known.lines().map(|l| l.trim_end_matches('*')).collect();
        if !known.contains(&p.as_str()) {
            bail!(
                "--partition {p}: no such partition on this cluster; its partitions: {}",
                known.join(", ")
            );
        }
    }
    Ok(())
}

/// The batch script: `#SBATCH` options, then task `i` runs its K lines of `runs.txt`.
fn array_script(cfg: &GridConfig, args: &SlurmArgs, n_runs: usize) -> String {
    let dir = slurm_dir(cfg.out_dir);
    let tasks = n_runs.div_ceil(args.runs_per_task);
    let limit = args
        .max_parallel
        .map(|n| format!("%{n}"))
        .unwrap_or_default();
    let mut opts = vec![
        format!("--job-name=sa-{}", cfg.scale),
        format!("--array=0-{}{limit}", tasks - 1),
        format!("--cpus-per-task={}", args.cpus_per_run),
        format!("--output={}/task-%A_%a.out", dir.display()),
    ];
    if let Some(p) = &args.partition {
        opts.push(format!("--partition={p}"));
    }
    if let Some(a) = &args.account {
        opts.push(format!("--account={a}"));
    }
    if let Some(t) = &args.time {
        opts.push(format!("--time={t}"));
    }
    opts.push(
        if args.requeue {
            "--requeue"
        } else {
            "--no-requeue"
        }
        .into(),
    );
    opts.extend(args.sbatch_args.iter().cloned());
    let sbatch: String = opts.iter().map(|o| format!("#SBATCH {o}\n")).collect();
    format!(
        "#!/bin/bash\n\
         # Written by `cargo xtask reproduce-paper --executor slurm` (scale {scale}, {n_runs} runs,\n\
         # {k} per array task). Re-submit by hand with: sbatch {script}\n\
         {sbatch}\
         set -u\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\n\
         runs={runs}\n\
         first=$(( SLURM_ARRAY_TASK_ID * {k} + 1 ))\n\
         status=0\n\
         # Slurm's SIGTERM (scancel, time limit, preemption) reaches every process of the job:\n\
         # the running `sa` checkpoints and exits, and this script waits for it (were the script\n\
         # to exit first, Slurm would kill `sa` before its checkpoint), then starts no other run.\n\
         stopping=0\n\
         trap 'stopping=1' TERM INT\n\
         for line in $(seq \"$first\" $(( first + {k} - 1 ))); do\n\
         \x20 cmd=$(sed -n \"${{line}}p\" \"$runs\")\n\
         \x20 [ -z \"$cmd\" ] && continue\n\
         \x20 eval \"$cmd\" &\n\
         \x20 run=$!\n\
         \x20 while :; do wait \"$run\"; rc=$?; kill -0 \"$run\" 2>/dev/null || break; done\n\
         \x20 [ \"$rc\" = 0 ] || status=1\n\
         \x20 [ \"$stopping\" = 1 ] && break\n\
         done\n\
         exit \"$status\"\n",
        scale = cfg.scale,
        k = args.runs_per_task,
        script = dir.join("array.sh").display(),
        runs = quote(&dir.join("runs.txt").display().to_string()),
    )
}

/// One line of `runs.txt`: the run's `sa train` command, appending to its log (`exec`, so that
/// the script waits for `sa` itself).
fn run_line(cfg: &GridConfig, runs_dir: &Path, spec: &RunSpec) -> String {
    let log = quote(&grid::log_path(runs_dir, &spec.name()).display().to_string());
    let cmd: Vec<String> = std::iter::once(cfg.sa_bin.display().to_string())
        .chain(grid::train_args(cfg, runs_dir, spec))
        .map(|a| quote(&a))
        .collect();
    format!(
        "echo \"=== xtask: starting at unix time $(date +%s) in Slurm task ${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}: {}\" >> {log}; exec {} >> {log} 2>&1",
        cmd.join(" ").replace('\'', ""),
        cmd.join(" ")
    )
}

/// Whether the array `job_id` still has tasks in the queue.
fn array_alive(job_id: &str) -> Result<bool> {
    let out = slurm(
        "squeue",
        &[
            "-h".into(),
            "-j".into(),
            job_id.into(),
            "-o".into(),
            "%i".into(),
        ],
    );
    match out {
        Ok(text) => Ok(!text.trim().is_empty()),
        // squeue refuses a job id it no longer knows: the array is gone.
        Err(e) if e.to_string().contains("Invalid job id") => Ok(false),
        Err(e) => Err(e),
    }
}

/// Run (or attach to) the grid on Slurm and follow it to its end.
pub fn run(
    cfg: &GridConfig,
    specs: &[RunSpec],
    args: &SlurmArgs,
    dry_run: bool,
) -> Result<GridOutcome> {
    check_args(args)?;
    // The fields are moved out; the output directory's lock stays in `prepared` to the end.
    let prepared = grid::prepare(cfg, specs)?;
    let runs_dir = prepared.runs_dir;
    let mut entries = prepared.entries;
    let (todo, skipped) = (prepared.todo, prepared.skipped);
    let (start_steps, manifest_path) = (prepared.start_steps, prepared.manifest_path);
    let dir = slurm_dir(cfg.out_dir);
    fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let record_path = dir.join("array.json");
    let live = fs::read_to_string(&record_path)
        .ok()
        .and_then(|t| serde_json::from_str::<ArrayRecord>(&t).ok())
        .filter(|r| array_alive(&r.job_id).unwrap_or(false));
    let start = Instant::now();
    let before = grid::read_timing(cfg.out_dir).unwrap_or_default();
    let record = match live {
        Some(r) if dry_run => bail!(
            "--dry-run: the Slurm array {} of this directory is running; the same command without \
             --dry-run attaches to it",
            r.job_id
        ),
        Some(r) => {
            eprintln!(
                "attaching to the running Slurm array {} ({} runs); not submitting another",
                r.job_id,
                r.runs.len()
            );
            r
        }
        None if todo.is_empty() => {
            return Ok(GridOutcome {
                wall_time: start.elapsed(),
                env_steps: 0,
                skipped,
                failed: Vec::new(),
                finished: specs.to_vec(),
                total: before,
            });
        }
        None => {
            let lines: Vec<String> = todo
                .iter()
                .map(|&i| run_line(cfg, &runs_dir, &specs[i]))
                .collect();
            let script = array_script(cfg, args, lines.len());
            let script_path = dir.join("array.sh");
            write_atomic(
                &dir.join("runs.txt"),
                format!("{}\n", lines.join("\n")).as_bytes(),
            )?;
            write_atomic(&script_path, script.as_bytes())?;
            if dry_run {
                println!("{script}");
                println!("# runs.txt ({} runs):", lines.len());
                for &i in &todo {
                    println!("#   {}", specs[i].name());
                }
                bail!(
                    "--dry-run: nothing submitted; the script is {}",
                    script_path.display()
                );
            }
            let job_id = slurm(
                "sbatch",
                &["--parsable".into(), script_path.display().to_string()],
            )?
            .trim()
            .split(';')
            .next()
            .unwrap_or_default()
            .to_string();
            let record = ArrayRecord {
                job_id,
                runs: todo.iter().map(|&i| specs[i].name()).collect(),
                submitted_unix: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs()),
            };
            write_atomic(
                &record_path,
                serde_json::to_string_pretty(&record)?.as_bytes(),
            )?;
            eprintln!(
                "submitted Slurm array {} ({} runs, {} per task): {}",
                record.job_id,
                record.runs.len(),
                args.runs_per_task,
                script_path.display()
            );
            record
        }
    };
    for e in entries.iter_mut().filter(|e| record.runs.contains(&e.name)) {
        e.state = RunState::Running;
    }
    follow(
        cfg,
        &record,
        &runs_dir,
        &mut entries,
        &manifest_path,
        &start_steps,
    )?;

    let mut failed = Vec::new();
    let mut env_steps = 0;
    for (e, s0) in entries.iter_mut().zip(&start_steps) {
        if e.state != RunState::Running {
            continue;
        }
        let run_dir = runs_dir.join(&e.name);
        e.global_step = sa_run::Status::of_run(&run_dir)
            .map(|s| s.global_step)
            .unwrap_or(e.global_step);
        env_steps += e.global_step.saturating_sub(*s0);
        if grid::finished_at(&run_dir, cfg.steps) {
            e.state = RunState::Finished;
        } else {
            e.state = RunState::Failed;
            failed.push(e.name.clone());
        }
    }
    grid::write_manifest(&manifest_path, cfg, &entries)?;
    let total = GridTiming {
        wall_time_s: before.wall_time_s + start.elapsed().as_secs_f64(),
        env_steps: before.env_steps + env_steps,
        invocations: before.invocations + 1,
    };
    grid::write_timing(cfg.out_dir, &total)?;
    for name in &failed {
        let log = grid::log_path(&runs_dir, name);
        eprintln!(
            "FAILED {name} (its status.json does not say finished)\n--- last {} lines of {} ---\n{}\n---",
            grid::LOG_TAIL_LINES,
            log.display(),
            crate::fsutil::tail(&log, grid::LOG_TAIL_LINES)
        );
    }
    Ok(GridOutcome {
        wall_time: start.elapsed(),
        env_steps,
        skipped,
        failed,
        finished: grid::finished_specs(specs, &entries),
        total,
    })
}

/// Follow the array until it leaves the queue, with the local grid's progress line. Ctrl-C
/// detaches and leaves the array running.
fn follow(
    cfg: &GridConfig,
    record: &ArrayRecord,
    runs_dir: &Path,
    entries: &mut [grid::ManifestEntry],
    manifest_path: &Path,
    start_steps: &[u64],
) -> Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing the Ctrl-C handler")?;
    }
    let todo_steps: u64 = entries
        .iter()
        .zip(start_steps)
        .filter(|(e, _)| e.state == RunState::Running)
        .map(|(_, s0)| cfg.steps.saturating_sub(*s0))
        .sum();
    let progress = Progress::new(record.runs.len() as u64);
    let start = Instant::now();
    let mut last_line = Instant::now();
    let mut errors = 0;
    loop {
        if stop.load(Ordering::SeqCst) {
            progress.finish();
            bail!(
                "detached: the Slurm array {} keeps running. Run the same command again to attach to \
                 it (and get the report when it ends), or `scancel {}` to stop it",
                record.job_id,
                record.job_id
            );
        }
        match array_alive(&record.job_id) {
            Ok(false) => break,
            Ok(true) => errors = 0,
            Err(e) => {
                errors += 1;
                if errors >= 30 {
                    return Err(e.context("squeue kept failing for 30 s"));
                }
            }
        }
        let mut done = 0;
        for e in entries.iter_mut().filter(|e| e.state == RunState::Running) {
            let run_dir = runs_dir.join(&e.name);
            e.global_step = sa_run::Status::of_run(&run_dir)
                .map(|s| s.global_step)
                .unwrap_or(e.global_step);
            done += usize::from(grid::finished_at(&run_dir, cfg.steps));
        }
        grid::write_manifest(manifest_path, cfg, entries)?;
        let steps_now: u64 = entries
            .iter()
            .zip(start_steps)
            .filter(|(e, _)| e.state == RunState::Running)
            .map(|(e, s0)| e.global_step.saturating_sub(*s0))
            .sum();
        // The runs a task is training now, for the progress line.
        let running: Vec<&str> = entries
            .iter()
            .filter(|e| {
                sa_run::Status::of_run(&runs_dir.join(&e.name))
                    .is_some_and(|s| s.state == sa_run::RunState::Running)
            })
            .map(|e| e.name.as_str())
            .collect();
        let status = grid::progress_text(steps_now, todo_steps, start.elapsed(), &running);
        let line = format!(
            "[{done}/{}] array {}: {status}",
            record.runs.len(),
            record.job_id
        );
        progress.message(&line);
        if !progress.is_bar() && last_line.elapsed() >= grid::LINE_EVERY {
            progress.line(&line);
            last_line = Instant::now();
        }
        std::thread::sleep(grid::TICK);
    }
    progress.finish();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_survives_bash() {
        let q = quote("it's a /path with spaces");
        let o = Command::new("bash")
            .args(["-c", &format!("printf %s {q}")])
            .output()
            .unwrap();
        assert_eq!(
            String::from_utf8_lossy(&o.stdout),
            "it's a /path with spaces"
        );
    }
}
