//! The experiments layer of skill-action: the `sa` command (`train`, `eval`, `list-envs`,
//! `env-speed`, `env replay`, `analyze`),
//! its configuration ([`config::TrainConfig`]: defaults, TOML file, `--set key=value`), run
//! directories with `config.toml`, `metrics.csv`/`metrics.jsonl` and atomic checkpoints, and
//! resume. Only this crate and `xtask` touch the file system.
//!
//! ```no_run
//! use sa_experiments::config::TrainConfig;
//!
//! let cfg = TrainConfig::load(TrainConfig::default(), None, &["ppo.lr=1e-4".into()]).unwrap();
//! sa_experiments::train::train(cfg, std::path::Path::new("runs/example"), false).unwrap();
//! ```

pub mod agents;
pub mod algo;
pub mod analyze;
pub mod checkpoint;
pub mod config;
pub mod env_speed;
pub mod eval;
pub mod fault;
pub mod memory;
pub mod metrics;
pub mod progress;
pub mod replay;
pub mod run_dir;
pub mod signals;
pub mod tensorboard;
pub mod train;
