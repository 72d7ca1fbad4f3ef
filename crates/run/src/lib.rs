//! The run-directory contract of skill-action: what `sa train` and `sa analyze` write, and
//! what the grid runners (`xtask`) and the report (`sa-report`) read, defined once.
//!
//! - [`paths`]: the file names of a run directory ([`RunPaths`]);
//! - [`Status`] and [`RunState`]: `status.json`;
//! - [`metrics`]: the metric names of `metrics.csv` that more than one crate knows;
//! - [`config`]: the `config.toml` header and a run's `(algo, env, seed)`;
//! - `skills.json`: [`SkillAnalysis`];
//! - [`Algo`]: every algorithm with its name and the paper's label;
//! - [`envs`]: every registered env id and its [`EnvFamily`] (MuJoCo or not);
//! - [`write_atomic`] and [`parse_steps`].
//!
//! This crate does not depend on burn or on any other workspace crate.
//!
//! ```
//! use sa_run::{Algo, RunPaths, RunState, Status, write_atomic};
//!
//! let dir = std::env::temp_dir().join(format!("sa-run-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let run = RunPaths::new(&dir);
//! let status = Status {
//!     global_step: 2048,
//!     message: String::new(),
//!     metrics_gap: String::new(),
//!     pid: std::process::id(),
//!     state: RunState::Finished,
//!     total_steps: 2048,
//!     updated_unix: 0,
//! };
//! write_atomic(&run.status(), status.to_json().as_bytes()).unwrap();
//! assert!(sa_run::is_finished(&dir));
//! assert_eq!(Status::read(&run.status()).unwrap(), status);
//!
//! assert_eq!("dac".parse::<Algo>().unwrap().label(), "DAC+PPO");
//! assert!(sa_run::envs::needs_mujoco("Hopper-v5"));
//! assert!(!sa_run::envs::needs_mujoco("rapier/Hopper-v0"));
//! assert_eq!(sa_run::parse_steps("1e6").unwrap(), 1_000_000);
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

pub mod algo;
pub mod config;
pub mod envs;
pub mod fs;
pub mod metrics;
pub mod paths;
pub mod skills;
pub mod status;
pub mod steps;

pub use algo::{Algo, UnknownAlgo};
pub use envs::EnvFamily;
pub use fs::{WriteError, write_atomic, write_durable};
pub use paths::RunPaths;
pub use skills::{Episode, SkillAnalysis, SkillPerturbation, SkillsError};
pub use status::{RunState, Status, StatusError, is_finished};
pub use steps::{StepsError, parse_steps};
