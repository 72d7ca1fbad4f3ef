//! `sa`: train and evaluate Skill-Action and its baselines.

use anyhow::Context;
use anyhow::Result;
use clap::builder::PossibleValuesParser;
use clap::{Parser, Subcommand};
use sa_experiments::config::{Backend, ConfigRequest, TrainConfig};
use sa_run::Algo;
use std::path::PathBuf;
use std::process::ExitCode;

/// mimalloc instead of the system allocator: a training step allocates and frees many small
/// tensors (docs/benchmarks.md, "Where the time goes"). It changes no result: allocation order
/// and addresses never enter the maths.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "sa",
    version,
    about = "Skill-Action and option-framework baselines, trained by PPO"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train an agent; writes a run directory (config, metrics, checkpoints).
    Train {
        /// Algorithm [default: sa].
        #[arg(long, value_parser = PossibleValuesParser::new(Algo::ALL.map(Algo::name)))]
        algo: Option<String>,
        /// Environment id (see `sa list-envs`) [default: Pendulum-v1].
        #[arg(long)]
        env: Option<String>,
        /// Total environment steps (accepts 1e6) [default: 1e6].
        #[arg(long)]
        steps: Option<String>,
        /// [default: 1]
        #[arg(long)]
        seed: Option<u64>,
        /// The CPU backend (flex: the default, fastest here).
        #[arg(long, value_parser = PossibleValuesParser::new(["flex", "ndarray"]))]
        backend: Option<String>,
        /// A second task: after --switch-at steps, train on this env (same observation and
        /// action sizes), networks, optimiser and normaliser carried over; SA freezes W_S
        /// (sa.transfer_freeze).
        #[arg(long, value_name = "ENV")]
        then_env: Option<String>,
        /// The step of the switch to --then-env (accepts 1e6).
        #[arg(long, value_name = "N")]
        switch_at: Option<String>,
        /// Start from the networks of this checkpoint (another run's, same algorithm and
        /// sizes) with a fresh optimiser; SA freezes as a switch does (sa.transfer_freeze);
        /// init_normalizer=false starts a fresh observation normaliser.
        #[arg(long, value_name = "CHECKPOINT")]
        init_from: Option<PathBuf>,
        /// A TOML file of settings (any key of the resolved config.toml). Precedence: the
        /// defaults < this file < the flags given explicitly < --set.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override one setting, e.g. --set ppo.lr=1e-4 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Run directory (default runs/<algo>-<env>-s<seed>, a slash in the env id as `-`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the run in --out from its last checkpoint, with its own settings (only
        /// --steps, checkpoint_every, log_every and keep_checkpoints may change).
        #[arg(long)]
        resume: bool,
        /// Do not write the TensorBoard event file (the same as --set tensorboard=false).
        #[arg(long)]
        no_tensorboard: bool,
        /// Print the resolved settings (the config.toml the run would write) and exit, without
        /// training or creating anything.
        #[arg(long)]
        print_config: bool,
        /// With --resume: go on where a metrics file ends before the checkpoint's step (it was
        /// cut or deleted), recording the gap in status.json (allow_metrics_gap).
        #[arg(long)]
        allow_metrics_gap: bool,
    },
    /// Evaluate a checkpoint: mean and std of episode returns.
    Eval {
        #[arg(long)]
        checkpoint: PathBuf,
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Use each distribution's mode instead of sampling.
        #[arg(long)]
        deterministic: bool,
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
    },
    /// The skill analysis of an SA checkpoint (paper §4.2-4.3): skill timelines of K episodes,
    /// W_S, and the perturbation analysis; writes OUT/skills.json (`cargo xtask analyze` draws
    /// the figures).
    Analyze {
        #[arg(long)]
        checkpoint: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Independent episodes for the skill timelines.
        #[arg(long, default_value_t = 4)]
        episodes: usize,
        /// Use each distribution's mode instead of sampling.
        #[arg(long)]
        deterministic: bool,
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
    },
    /// List the environments with their observation and action sizes.
    ListEnvs,
    /// Environment tools.
    Env {
        #[command(subcommand)]
        command: EnvCommand,
    },
    /// Env-steps per second under random actions, one thread (`--env all` for every env).
    EnvSpeed {
        #[arg(long, default_value = "all")]
        env: String,
        /// Steps per env (accepts 1e5).
        #[arg(long, default_value = "20000")]
        steps: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// One JSON object per line instead of a table.
        #[arg(long)]
        json: bool,
        /// Also measure the physics alone (`mj_step` x frame_skip) of MuJoCo envs.
        #[arg(long)]
        physics: bool,
    },
}

#[derive(Subcommand)]
enum EnvCommand {
    /// Run an env on given actions from a given state; write observations, rewards, reward
    /// terms and flags (compare with any other implementation, e.g. Gymnasium's).
    Replay {
        /// Environment id (see `sa list-envs`).
        #[arg(long)]
        env: String,
        /// Initial state: JSON {"seed", "qpos", "qvel"} or CSV rows `seed,N` / `qpos,...` /
        /// `qvel,...` (default: reset with seed 0).
        #[arg(long)]
        init_state: Option<PathBuf>,
        /// Actions: JSON [[...], ...] or CSV, one action per row.
        #[arg(long)]
        actions: PathBuf,
        /// Output file: `.csv` for CSV, anything else JSON.
        #[arg(long)]
        out: PathBuf,
    },
}

/// `--steps`: a whole number from 1 to 2^53 ([`sa_run::parse_steps`]: `100000`, `100_000`, `1e6`).
fn parse_steps(s: &str) -> Result<u64> {
    sa_run::parse_steps(s).map_err(|e| anyhow::anyhow!("--steps {s}: {e}"))
}

/// The explicit `train` flags as config keys (they win over `--config`, lose to `--set`).
fn flag_overrides(
    algo: Option<String>,
    env: Option<String>,
    steps: Option<&str>,
    seed: Option<u64>,
    backend: Option<&str>,
    (then_env, switch_at): (Option<String>, Option<&str>),
) -> Result<Vec<(String, toml::Value)>> {
    let mut flags = Vec::new();
    if let Some(e) = then_env {
        flags.push(("then_env".to_string(), toml::Value::String(e)));
    }
    if let Some(s) = switch_at {
        let n = sa_run::parse_steps(s).map_err(|e| anyhow::anyhow!("--switch-at {s}: {e}"))?;
        flags.push(("switch_at".into(), toml::Value::Integer(n as i64)));
    }
    if let Some(a) = algo {
        flags.push(("algo".to_string(), toml::Value::String(a)));
    }
    if let Some(e) = env {
        flags.push(("env".to_string(), toml::Value::String(e)));
    }
    if let Some(s) = steps {
        flags.push((
            "total_steps".into(),
            toml::Value::Integer(parse_steps(s)? as i64),
        ));
    }
    if let Some(seed) = seed {
        let seed = i64::try_from(seed).map_err(|_| {
            anyhow::anyhow!("--seed {seed}: must be at most 9223372036854775807 (2^63 - 1)")
        })?;
        flags.push(("seed".into(), toml::Value::Integer(seed)));
    }
    if let Some(b) = backend {
        let b = Backend::parse(b).map_err(anyhow::Error::msg)?;
        flags.push(("backend".into(), toml::Value::try_from(b)?));
    }
    Ok(flags)
}

/// The resolved config of the run in `dir` (its `config.toml`), if there is one.
fn stored_config(dir: &std::path::Path) -> Result<Option<TrainConfig>> {
    let path = dir.join("config.toml");
    match std::fs::read_to_string(&path) {
        Ok(text) => toml::from_str(&text).map(Some).with_context(|| {
            format!(
                "--resume: cannot read the run's settings from {}",
                path.display()
            )
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train {
            algo,
            env,
            steps,
            seed,
            backend,
            then_env,
            switch_at,
            init_from,
            config,
            sets,
            out,
            resume,
            no_tensorboard,
            print_config,
            allow_metrics_gap,
        } => {
            let transfer = (then_env, switch_at.as_deref());
            let request = ConfigRequest {
                file: config,
                flags: flag_overrides(
                    algo,
                    env,
                    steps.as_deref(),
                    seed,
                    backend.as_deref(),
                    transfer,
                )?
                .into_iter()
                .chain(no_tensorboard.then(|| ("tensorboard".into(), false.into())))
                // One invocation's choice: a later --resume without the flag checks again.
                .chain(std::iter::once((
                    "allow_metrics_gap".into(),
                    allow_metrics_gap.into(),
                )))
                .collect(),
                sets,
            };
            let mut request = request;
            if let Some(p) = init_from {
                let p = std::path::absolute(&p).unwrap_or(p);
                let p = toml::Value::String(p.display().to_string());
                request.flags.push(("init_from".into(), p));
            }
            // Without --out the directory follows from the settings.
            let out = match out {
                Some(out) => out,
                None => {
                    let c = request.resolve(None)?;
                    // One folder, also for an env id with a slash (`rapier/...`, `dmc/...`).
                    let env = c.env.replace('/', "-");
                    PathBuf::from(format!("runs/{}-{env}-s{}", c.algo, c.seed))
                }
            };
            // A resumed run starts from its own settings; the request changes them.
            let stored = if resume { stored_config(&out)? } else { None };
            let cfg = request.resolve(stored.as_ref())?;
            if print_config {
                print!("{}", cfg.to_toml());
                return Ok(());
            }
            sa_experiments::train::train(cfg, &out, resume)
        }
        Command::Eval {
            checkpoint,
            episodes,
            deterministic,
            seed,
        } => {
            let r = sa_experiments::eval::evaluate(&checkpoint, episodes, deterministic, seed)?;
            println!(
                "{} episodes on {} ({}): return mean {:.3} std {:.3}",
                r.returns.len(),
                r.env,
                if deterministic {
                    "deterministic"
                } else {
                    "stochastic"
                },
                r.mean,
                r.std
            );
            Ok(())
        }
        Command::Analyze {
            checkpoint,
            out,
            episodes,
            deterministic,
            seed,
        } => {
            let a =
                sa_experiments::analyze::analyze(&checkpoint, &out, episodes, deterministic, seed)?;
            let returns: Vec<String> = a.episodes.iter().map(|e| format!("{:.1}", e.ret)).collect();
            println!(
                "{} at step {}: {} episodes (returns {}), {} skills; wrote {}",
                a.env,
                a.global_step,
                a.episodes.len(),
                returns.join(", "),
                a.num_skills,
                out.join("skills.json").display()
            );
            Ok(())
        }
        Command::EnvSpeed {
            env,
            steps,
            seed,
            json,
            physics,
        } => {
            let steps = parse_steps(&steps)?;
            let ids: Vec<String> = if env == "all" {
                // Every env this build can make: a MuJoCo id without the `mujoco` feature is
                // skipped with a note rather than failing the whole run.
                let mut ids = Vec::new();
                for spec in sa_envs::registry() {
                    match spec.make() {
                        Ok(_) => ids.push(spec.id.to_string()),
                        Err(e @ sa_envs::MakeError::Unavailable { .. }) => {
                            eprintln!("note: skipping an env this build cannot make: {e}")
                        }
                        Err(e) => return Err(e.into()),
                    }
                }
                ids
            } else {
                env.split(',').map(|s| s.trim().to_string()).collect()
            };
            if !json {
                println!(
                    "{:<26} {:>10} {:>10} {:>14}",
                    "id", "steps", "episodes", "env-steps/s"
                );
            }
            for id in ids {
                let mut r = sa_experiments::env_speed::measure(&id, steps, seed)?;
                if physics {
                    r.physics_steps_per_s = sa_experiments::env_speed::physics(&id, steps, seed)?;
                }
                if json {
                    println!("{}", serde_json::to_string(&r)?);
                } else {
                    let phys = r
                        .physics_steps_per_s
                        .map(|p| format!(" {p:>14.0} (physics alone)"))
                        .unwrap_or_default();
                    println!(
                        "{:<26} {:>10} {:>10} {:>14.0}{phys}",
                        r.env, r.steps, r.episodes, r.steps_per_s
                    );
                }
            }
            Ok(())
        }
        Command::Env {
            command:
                EnvCommand::Replay {
                    env,
                    init_state,
                    actions,
                    out,
                },
        } => {
            let r = sa_experiments::replay::run(&env, init_state.as_deref(), &actions, &out)?;
            let ret: f64 = r.steps.iter().map(|s| s.reward).sum();
            let end = r
                .steps
                .iter()
                .position(|s| s.terminated || s.truncated)
                .map(|t| format!(", episode ended at step {}", t + 1))
                .unwrap_or_default();
            println!(
                "{}: replayed {} actions, return {ret:.6}{end}; wrote {}",
                r.env,
                r.steps.len(),
                out.display()
            );
            Ok(())
        }
        Command::ListEnvs => {
            println!("{:<30} {:>8} {:<24} description", "id", "obs", "action");
            for spec in sa_envs::registry() {
                let env = match spec.make() {
                    Ok(env) => env,
                    Err(e) => {
                        println!("{:<30} {:>8} {:<24} unavailable: {e}", spec.id, "-", "-");
                        continue;
                    }
                };
                let act = match env.action_space() {
                    sa_core::Space::Box(b) => {
                        format!("Box({}) [{}, {}]", b.dim(), b.low[0], b.high[0])
                    }
                    sa_core::Space::Discrete(n) => format!("Discrete({n})"),
                };
                println!(
                    "{:<30} {:>8} {:<24} {}",
                    spec.id,
                    env.observation_space().dim(),
                    act,
                    spec.description
                );
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_target(false)
        // No colour codes into a file or a pipe.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        // Logs and progress go to stderr; stdout carries only results (eval, analyze, list-envs).
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            match e.downcast_ref::<sa_experiments::train::Interrupted>() {
                // As a shell reports a process ended by the signal: 130 for SIGINT, 143 for SIGTERM.
                Some(i) => ExitCode::from((128 + i.signal).clamp(0, 255) as u8),
                None => ExitCode::FAILURE,
            }
        }
    }
}
