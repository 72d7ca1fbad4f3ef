//! The env-speed table of `cargo xtask bench`: random-action env-steps/s per env, measured by
//! `sa env-speed --json` (one process, one thread).

use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::bench::Machine;

/// One env's random-action speed, as `sa env-speed --json` prints it.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct EnvSpeed {
    pub env: String,
    pub steps: u64,
    pub episodes: u64,
    pub seconds: f64,
    pub steps_per_s: f64,
    /// MuJoCo envs with `--physics`: the physics alone (`frame_skip` x `mj_step`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics_steps_per_s: Option<f64>,
}

/// Runs `sa env-speed` (one process, one thread) and parses its JSON lines.
pub fn env_speeds(sa: &Path, envs: &str, steps: u64, physics: bool) -> Result<Vec<EnvSpeed>> {
    let mut args = vec![
        "env-speed".to_owned(),
        "--env".to_owned(),
        envs.to_owned(),
        "--steps".to_owned(),
        steps.to_string(),
        "--json".to_owned(),
    ];
    if physics {
        args.push("--physics".to_owned());
    }
    let out = Command::new(sa)
        .args(&args)
        .env("RAYON_NUM_THREADS", "1")
        .stderr(Stdio::inherit())
        .output()
        .with_context(|| format!("cannot run {} env-speed", sa.display()))?;
    if !out.status.success() {
        bail!("`sa env-speed --env {envs}` failed ({})", out.status);
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).with_context(|| format!("bad env-speed line {l:?}")))
        .collect()
}

/// The env-speed table.
pub fn render_env_speed(machine: &Machine, command: &str, rows: &[EnvSpeed]) -> String {
    let mut md = String::new();
    md.push_str("## Env-steps per second under random actions (one thread)\n\n");
    let _ = writeln!(md, "- date (UTC): {}", machine.date_utc);
    let _ = writeln!(
        md,
        "- machine: {}, {} logical CPUs",
        machine.cpu, machine.logical_cpus
    );
    let _ = writeln!(md, "- command: `{command}` (runs `sa env-speed --json`)\n");
    md.push_str("| env | steps | episodes | seconds | env-steps/s |\n|---|---:|---:|---:|---:|\n");
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.2} | {:.0} |",
            r.env, r.steps, r.episodes, r.seconds, r.steps_per_s
        );
    }
    md
}

/// `0` (skip the table) or a step count like `parse_steps` reads.
pub fn parse_steps_or_zero(s: &str) -> Result<u64> {
    if s.trim() == "0" {
        Ok(0)
    } else {
        Ok(sa_run::parse_steps(s)?)
    }
}
