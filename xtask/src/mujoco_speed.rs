//! The MuJoCo tables of `cargo xtask bench --mujoco`: per Gymnasium v5 env and per DeepMind
//! Control Suite task, our env-steps/s, the physics alone (the ceiling: Gymnasium's `frame_skip`
//! x `mj_step`, or dm_control's legacy `Physics.step(n_sub_steps)` and the task's reset), and the
//! reference implementation's Python env (Gymnasium's, or dm_control's own task), all measured
//! in the same invocation under random actions on one thread.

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

/// A suite of MuJoCo envs with a Python reference to time them against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Suite {
    /// Gymnasium's MuJoCo v5 envs against `gym.make(id)`.
    Gymnasium,
    /// The DeepMind Control Suite tasks (`dmc/...`) against dm_control's `suite.load`.
    Dmc,
}

impl Suite {
    fn ids(self) -> &'static [&'static str] {
        match self {
            Suite::Gymnasium => &MUJOCO_ENVS,
            Suite::Dmc => &sa_run::envs::DMC_IDS,
        }
    }
    /// The Python script (under `xtask/python/`) and the package it needs.
    fn script(self) -> (&'static str, &'static str) {
        match self {
            Suite::Gymnasium => ("gym_env_speed.py", "gymnasium"),
            Suite::Dmc => ("dmc_env_speed.py", "dm_control"),
        }
    }
    fn reference(self) -> &'static str {
        match self {
            Suite::Gymnasium => "Gymnasium",
            Suite::Dmc => "dm_control",
        }
    }
}

/// One env's row.
#[derive(Debug, Clone, Serialize)]
pub struct MujocoSpeed {
    pub suite: Suite,
    pub env: String,
    pub steps: u64,
    pub ours: f64,
    pub physics: f64,
    /// The reference implementation's Python env (Gymnasium's, or dm_control's task).
    pub python: f64,
}

/// The Python reference's rates, from its script on the `.mujoco` installation.
fn python_speeds(suite: Suite, steps: u64) -> Result<Vec<EnvSpeed>> {
    let root = workspace_root();
    let site = match std::env::var_os("SA_MUJOCO_DIR") {
        Some(d) if !d.is_empty() => Path::new(&d).join("python"),
        _ => root.join(".mujoco/python"),
    };
    let (script, package) = suite.script();
    if !site.join(package).is_dir() {
        bail!(
            "{package} is not installed in {}: run `cargo xtask setup-mujoco` first",
            site.display()
        );
    }
    let out = Command::new("python3")
        .arg(root.join("xtask/python").join(script))
        .arg(steps.to_string())
        .arg("0")
        .args(suite.ids())
        .env("PYTHONPATH", &site)
        .env("OMP_NUM_THREADS", "1")
        .env("MUJOCO_GL", "disable")
        .stderr(Stdio::inherit())
        .output()
        .with_context(|| format!("cannot run python3 for {package}'s env speed"))?;
    if !out.status.success() {
        bail!("xtask/python/{script} failed ({})", out.status);
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).with_context(|| format!("bad {package} speed line {l:?}")))
        .collect()
}

/// Ours (with the physics-only rate) for every env of `suite`, then the Python reference's.
pub fn measure(sa: &Path, suite: Suite, steps: u64) -> Result<Vec<MujocoSpeed>> {
    let ids = suite.ids();
    let reference = suite.reference();
    eprintln!(
        "bench: {reference} envs, ours and the physics alone ({steps} random-action steps each)"
    );
    let ours = env_speeds(sa, &ids.join(","), steps, true)?;
    eprintln!("bench: {reference}'s Python envs ({steps} steps each)");
    let python = python_speeds(suite, steps)?;
    ids.iter()
        .map(|id| {
            let o = ours
                .iter()
                .find(|r| r.env == *id)
                .with_context(|| format!("sa env-speed gave no row for {id}"))?;
            let p = python
                .iter()
                .find(|r| r.env == *id)
                .with_context(|| format!("{reference} gave no row for {id}"))?;
            Ok(MujocoSpeed {
                suite,
                env: id.to_string(),
                steps,
                ours: o.steps_per_s,
                physics: o.physics_steps_per_s.with_context(|| {
                    format!("no physics rate for {id}: is `sa` built with --features mujoco?")
                })?,
                python: p.steps_per_s,
            })
        })
        .collect()
}

/// The markdown table of each suite among `rows`.
pub fn render(machine: &Machine, command: &str, rows: &[MujocoSpeed]) -> String {
    let mut md = String::new();
    for suite in [Suite::Gymnasium, Suite::Dmc] {
        let rows: Vec<&MujocoSpeed> = rows.iter().filter(|r| r.suite == suite).collect();
        if rows.is_empty() {
            continue;
        }
        let (title, how) = match suite {
            Suite::Gymnasium => (
                "MuJoCo v5 envs: ours, the physics alone and Gymnasium",
                "ours = `sa env-speed --physics` (registered env, TimeLimit, resets), physics = the \
                 same episodes replayed through `frame_skip` x `mj_step` alone, Gymnasium = \
                 `gym.make(id)` stepped by `xtask/python/gym_env_speed.py` (mujoco 3.17.0, \
                 gymnasium 1.4.0)",
            ),
            Suite::Dmc => (
                "DeepMind Control Suite tasks: ours, the physics alone and dm_control",
                "ours = `sa env-speed --physics` (registered task, time limit, resets), physics = \
                 the same episodes replayed as `ctrl` + the legacy `Physics.step(n_sub_steps)` \
                 with each episode's reset (the task's own physics, e.g. cheetah's 200 settling \
                 steps), dm_control = `suite.load(domain, task)` stepped by \
                 `xtask/python/dmc_env_speed.py` (dm_control 1.0.50, mujoco 3.17.0)",
            ),
        };
        let reference = suite.reference();
        if !md.is_empty() {
            md.push('\n');
        }
        let _ = writeln!(md, "## {title} (one thread)\n");
        let _ = writeln!(md, "- date (UTC): {}", machine.date_utc);
        let _ = writeln!(
            md,
            "- machine: {}, {} logical CPUs",
            machine.cpu, machine.logical_cpus
        );
        let _ = writeln!(md, "- command: `{command}`; {how}\n");
        let _ = writeln!(
            md,
            "| env | steps | ours (env-steps/s) | physics alone | ours / physics | {reference} | ours / {reference} |\n\
             |---|---:|---:|---:|---:|---:|---:|"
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
                r.python,
                r.ours / r.python.max(1e-12)
            );
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_suite_gets_its_table_with_its_reference_named() {
        let machine = Machine {
            cpu: "cpu".into(),
            logical_cpus: 2,
            rustc: "rustc".into(),
            date_utc: "today".into(),
        };
        let row = |suite, env: &str| MujocoSpeed {
            suite,
            env: env.into(),
            steps: 100,
            ours: 900.0,
            physics: 1000.0,
            python: 300.0,
        };
        let md = render(
            &machine,
            "cargo xtask bench --mujoco",
            &[
                row(Suite::Gymnasium, "Hopper-v5"),
                row(Suite::Dmc, "dmc/cheetah-run"),
            ],
        );
        let (gym, dmc) = md.split_once("## DeepMind Control Suite").unwrap();
        assert!(
            gym.contains("| Hopper-v5 | 100 | 900 | 1000 | 90 % | 300 | 3.00x |"),
            "{md}"
        );
        assert!(gym.contains("| Gymnasium | ours / Gymnasium |") && !gym.contains("cheetah"));
        assert!(dmc.contains("| dm_control | ours / dm_control |"), "{md}");
        assert!(dmc.contains("| dmc/cheetah-run | 100 | 900 | 1000 | 90 % | 300 | 3.00x |"));
        assert!(Suite::Dmc.ids().contains(&"dmc/walker-backward"));
    }
}
