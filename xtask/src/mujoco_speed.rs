//! The MuJoCo table of `cargo xtask bench --mujoco`: per Gymnasium v5 env, our env-steps/s, the
//! physics alone (`frame_skip` x `mj_step`, the ceiling), and Gymnasium's Python env, all
//! measured in the same invocation under random actions on one thread.

use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::bench::Machine;
use crate::env_speed::{EnvSpeed, env_speeds};
use crate::sa_bin::workspace_root;

/// Gymnasium's ten MuJoCo v5 envs, as `sa-envs` registers them (`sa-run`'s env table).
pub use sa_run::envs::MUJOCO_IDS as MUJOCO_ENVS;

/// One env's row.
#[derive(Debug, Clone, Serialize)]
pub struct MujocoSpeed {
    pub env: String,
    pub steps: u64,
    pub ours: f64,
    pub physics: f64,
    pub gymnasium: f64,
}

/// Gymnasium's rates, from `xtask/python/gym_env_speed.py` on the `.mujoco` installation.
fn gymnasium_speeds(steps: u64) -> Result<Vec<EnvSpeed>> {
    let root = workspace_root();
    let site = match std::env::var_os("SA_MUJOCO_DIR") {
        Some(d) if !d.is_empty() => Path::new(&d).join("python"),
        _ => root.join(".mujoco/python"),
    };
    if !site.join("gymnasium").is_dir() {
        bail!(
            "Gymnasium is not installed in {}: run `cargo xtask setup-mujoco` first",
            site.display()
        );
    }
    let out = Command::new("python3")
        .arg(root.join("xtask/python/gym_env_speed.py"))
        .arg(steps.to_string())
        .arg("0")
        .args(MUJOCO_ENVS)
        .env("PYTHONPATH", &site)
        .env("OMP_NUM_THREADS", "1")
        .stderr(Stdio::inherit())
        .output()
        .context("cannot run python3 for Gymnasium's env speed")?;
    if !out.status.success() {
        bail!("xtask/python/gym_env_speed.py failed ({})", out.status);
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).with_context(|| format!("bad Gymnasium speed line {l:?}")))
        .collect()
}

/// Ours (with the physics-only rate) for all ten, then Gymnasium's for all ten.
pub fn measure(sa: &Path, steps: u64) -> Result<Vec<MujocoSpeed>> {
    eprintln!("bench: MuJoCo envs, ours and the physics alone ({steps} random-action steps each)");
    let ours = env_speeds(sa, &MUJOCO_ENVS.join(","), steps, true)?;
    eprintln!("bench: MuJoCo envs, Gymnasium's Python envs ({steps} steps each)");
    let gym = gymnasium_speeds(steps)?;
    MUJOCO_ENVS
        .iter()
        .map(|id| {
            let o = ours
                .iter()
                .find(|r| r.env == *id)
                .with_context(|| format!("sa env-speed gave no row for {id}"))?;
            let g = gym
                .iter()
                .find(|r| r.env == *id)
                .with_context(|| format!("Gymnasium gave no row for {id}"))?;
            Ok(MujocoSpeed {
                env: id.to_string(),
                steps,
                ours: o.steps_per_s,
                physics: o.physics_steps_per_s.with_context(|| {
                    format!("no physics rate for {id}: is `sa` built with --features mujoco?")
                })?,
                gymnasium: g.steps_per_s,
            })
        })
        .collect()
}

/// The markdown table.
pub fn render(machine: &Machine, command: &str, rows: &[MujocoSpeed]) -> String {
    let mut md = String::new();
    md.push_str("## MuJoCo v5 envs: ours, the physics alone and Gymnasium (one thread)\n\n");
    let _ = writeln!(md, "- date (UTC): {}", machine.date_utc);
    let _ = writeln!(
        md,
        "- machine: {}, {} logical CPUs",
        machine.cpu, machine.logical_cpus
    );
    let _ = writeln!(
        md,
        "- command: `{command}`; ours = `sa env-speed --physics` (registered env, TimeLimit, resets), \
         physics = the same episodes replayed through `frame_skip` x `mj_step` alone, Gymnasium = \
         `gym.make(id)` stepped by `xtask/python/gym_env_speed.py` (mujoco 3.17.0, gymnasium 1.4.0)\n"
    );
    md.push_str(
        "| env | steps | ours (env-steps/s) | physics alone | ours / physics | Gymnasium | ours / Gymnasium |\n\
         |---|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {:.0} | {:.0} | {:.0} % | {:.0} | {:.2}x |",
            r.env,
            r.steps,
            r.ours,
            r.physics,
            100.0 * r.ours / r.physics.max(1e-12),
            r.gymnasium,
            r.ours / r.gymnasium.max(1e-12)
        );
    }
    md
}
