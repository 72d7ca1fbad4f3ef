//! `sa`: train and evaluate Skill-Action and its baselines.

use anyhow::Result;
use clap::{Parser, Subcommand};
use sa_experiments::config::{Backend, TrainConfig};
use std::path::PathBuf;
use std::process::ExitCode;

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
        /// Algorithm: sa | ppo | dac | ahp | ppoc | oc.
        #[arg(long, default_value = "sa")]
        algo: String,
        /// Environment id (see `sa list-envs`).
        #[arg(long, default_value = "Pendulum-v1")]
        env: String,
        /// Total environment steps (accepts 1e6).
        #[arg(long)]
        steps: Option<String>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// flex (default, fastest here) or ndarray.
        #[arg(long)]
        backend: Option<String>,
        /// A TOML file of settings (any key of the resolved config.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override one setting, e.g. --set ppo.lr=1e-4 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Run directory (default runs/<algo>-<env>-s<seed>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the run in --out from its last checkpoint.
        #[arg(long)]
        resume: bool,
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

fn parse_steps(s: &str) -> Result<u64> {
    let v: f64 = s
        .parse()
        .map_err(|_| anyhow::anyhow!("--steps {s}: not a number (use e.g. 100000 or 1e6)"))?;
    if !(v >= 1.0 && v.is_finite() && v.fract() == 0.0) {
        anyhow::bail!("--steps {s}: must be a positive whole number");
    }
    Ok(v as u64)
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train {
            algo,
            env,
            steps,
            seed,
            backend,
            config,
            sets,
            out,
            resume,
        } => {
            let mut base = TrainConfig {
                env: env.clone(),
                seed,
                ..TrainConfig::defaults_for(&algo)
            };
            if let Some(s) = &steps {
                base.total_steps = parse_steps(s)?;
            }
            if let Some(b) = &backend {
                base.backend = Backend::parse(b).map_err(anyhow::Error::msg)?;
            }
            let cfg = TrainConfig::load(base, config.as_deref(), &sets)?;
            let out = out.unwrap_or_else(|| {
                PathBuf::from(format!("runs/{}-{}-s{}", cfg.algo, cfg.env, cfg.seed))
            });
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
                "{} episodes ({}): return mean {:.3} std {:.3}",
                r.returns.len(),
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
                sa_envs::registry()
                    .iter()
                    .map(|s| s.id.to_string())
                    .collect()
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
            println!("{:<26} {:>8} {:<24} description", "id", "obs", "action");
            for spec in sa_envs::registry() {
                let env = match spec.make() {
                    Ok(env) => env,
                    Err(e) => {
                        println!("{:<26} {:>8} {:<24} unavailable: {e}", spec.id, "-", "-");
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
                    "{:<26} {:>8} {:<24} {}",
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
        .init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
