//! The analysis of skill-action runs as a library: point it at run directories that
//! `sa train` wrote (the contract is `sa-run`'s) and get the report that `cargo xtask
//! reproduce-paper` and `cargo xtask plot` write.
//!
//! - [`stats`]: the paper's curve statistic (20-episode moving average, common grid, mean ±
//!   standard error), the IQM and the stratified bootstrap (rliable's method);
//! - [`reference`]: the SA authors' published curves (shipped in `data/reference/`, gzip),
//!   the paper's numbers at 1M steps (`data/paper_1m.csv`, embedded) and their transfer numbers
//!   at the end of each task (`data/paper_transfer.csv`, embedded; [`reference::transfer`]);
//! - [`runs`]: which run directories a folder holds, their metrics and episode returns;
//! - [`report`]: `report.md`, `summary.json` and one learning-curve figure per env
//!   ([`report_existing`] for a folder of runs, [`report::write_report`] for a chosen set); runs
//!   that switch task get a transfer section instead: one figure per pair with the switch
//!   marked, both tasks' final returns, the ranking on the second task;
//! - [`skills`]: the skill figures of an SA run from its `skills.json` (`sa analyze`);
//! - [`plot`]: the figures' shared drawing (PNG and SVG, embedded font).
//!
//! Errors are [`anyhow::Error`]s with the file they concern in the message. This crate does
//! not depend on burn.
//!
//! ```
//! use std::fmt::Write as _;
//!
//! // A folder with one finished run of PPO, as `sa train` leaves it.
//! let root = std::env::temp_dir().join(format!("sa-report-doc-{}", std::process::id()));
//! let run = sa_run::RunPaths::new(root.join("runs/ppo__Pendulum-v1__s1"));
//! std::fs::create_dir_all(run.root()).unwrap();
//! let mut csv = format!("{}\n", sa_run::metrics::CSV_HEADER);
//! for ep in 1..=30 {
//!     writeln!(csv, "{},{},{}", ep * 200, sa_run::metrics::EPISODIC_RETURN, -1000.0 + 10.0 * ep as f64).unwrap();
//! }
//! std::fs::write(run.metrics_csv(), csv).unwrap();
//! std::fs::write(run.config(), "algo = \"ppo\"\nenv = \"Pendulum-v1\"\nseed = 1\n").unwrap();
//!
//! let out = root.join("report");
//! let summary = sa_report::report_existing(&root.join("runs"), &out, None, None, None).unwrap();
//! assert_eq!(summary.envs[0].env, "Pendulum-v1");
//! assert_eq!(summary.envs[0].algos[0].n_runs, 1);
//! assert!(out.join("report.md").is_file() && out.join("figures/Pendulum-v1.svg").is_file());
//! std::fs::remove_dir_all(&root).unwrap();
//! ```

pub mod plot;
pub mod reference;
pub mod report;
pub mod runs;
pub mod skills;
pub mod stats;

pub use reference::Reference;
pub use report::{Summary, report_existing};
pub use runs::RunSpec;
