//! Experiment presets (`presets.toml`, embedded at compile time) and lists given on the
//! command line (step counts are `sa_run::parse_steps`).

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// The preset file, embedded so the binary works from any directory.
const PRESETS_TOML: &str = include_str!("../presets.toml");

/// Which environment suite a grid runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Suite {
    /// The embedded pure-Rust rapier suite (no system libraries).
    Rapier,
    /// Gymnasium's MuJoCo v5 suite (`cargo xtask setup-mujoco` first).
    Mujoco,
}

impl Suite {
    pub fn name(self) -> &'static str {
        match self {
            Suite::Rapier => "rapier",
            Suite::Mujoco => "mujoco",
        }
    }
}

/// One named experiment scale.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub algos: Vec<String>,
    /// Number of seeds; runs use seeds `1..=seeds`.
    pub seeds: u64,
    /// Environment steps per run.
    pub steps: u64,
    /// Settings passed to every run as `--set KEY=VALUE` (relative paths are not involved).
    #[serde(default)]
    pub sets: Vec<String>,
    /// Environments on the rapier suite.
    pub rapier: Vec<String>,
    /// Environments on the MuJoCo suite.
    pub mujoco: Vec<String>,
}

impl Preset {
    /// The preset's environments on `suite`.
    pub fn envs(&self, suite: Suite) -> &[String] {
        match suite {
            Suite::Rapier => &self.rapier,
            Suite::Mujoco => &self.mujoco,
        }
    }
}

/// All presets, by name.
pub fn all() -> Result<BTreeMap<String, Preset>> {
    toml::from_str(PRESETS_TOML).context("xtask/presets.toml is not a valid preset file")
}

/// The preset called `name`, or an error listing the available ones.
pub fn get(name: &str) -> Result<Preset> {
    let mut presets = all()?;
    match presets.remove(name) {
        Some(p) => Ok(p),
        None => {
            let names: Vec<&str> = presets.keys().map(String::as_str).collect();
            bail!(
                "unknown scale {name:?}; available scales (xtask/presets.toml): {}",
                names.join(", ")
            )
        }
    }
}

/// Parses a comma-separated list, dropping blanks.
pub fn parse_list(text: &str) -> Vec<String> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::to_owned)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_presets() {
        let all_six = sa_run::Algo::ALL.map(sa_run::Algo::name);
        let smoke = get("smoke").unwrap();
        assert_eq!(smoke.algos, all_six);
        assert_eq!(
            smoke.envs(Suite::Rapier),
            ["rapier/HalfCheetah-v0", "rapier/Reacher-v0"]
        );
        assert_eq!(smoke.envs(Suite::Mujoco), ["HalfCheetah-v5", "Reacher-v5"]);
        assert!(smoke.sets.is_empty());
        let quick = get("quick").unwrap();
        assert_eq!(quick.algos, all_six);
        assert_eq!(quick.envs(Suite::Rapier).len(), 4);
        assert_eq!(quick.envs(Suite::Mujoco).len(), 4);
        assert_eq!(quick.seeds, 3);
        let paper = get("paper").unwrap();
        assert_eq!((paper.seeds, paper.steps), (10, 1_000_000));
        assert_eq!(paper.envs(Suite::Mujoco).len(), 10);
        assert!(
            paper
                .envs(Suite::Mujoco)
                .iter()
                .all(|e| sa_run::envs::needs_mujoco(e))
        );
        // Every preset names registered envs (the pendulum preset runs Pendulum-v1 on both).
        for p in all().unwrap().values() {
            for env in p.envs(Suite::Rapier).iter().chain(p.envs(Suite::Mujoco)) {
                assert!(sa_run::envs::family(env).is_some(), "{env}");
            }
            assert!(
                p.envs(Suite::Rapier)
                    .iter()
                    .all(|e| !sa_run::envs::needs_mujoco(e))
            );
            assert!(p.algos.iter().all(|a| sa_run::Algo::from_name(a).is_some()));
        }
        assert!(
            paper
                .envs(Suite::Rapier)
                .iter()
                .all(|e| e.starts_with("rapier/"))
        );
        let pendulum = get("pendulum").unwrap();
        assert!(pendulum.sets.iter().any(|s| s == "ppo.gamma=0.9"));
        assert!(get("huge-nonexistent").is_err());
    }

    #[test]
    fn list_parsing() {
        assert_eq!(parse_list("sa, ppo,,"), ["sa", "ppo"]);
    }
}
