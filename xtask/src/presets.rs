//! Experiment presets (`presets.toml`, embedded at compile time) and lists given on the
//! command line (step counts are `sa_run::parse_steps`).

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use sa_report::runs::RunSpec;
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
    /// The DeepMind Control Suite's tasks on MuJoCo (`dmc/...`; `cargo xtask setup-mujoco` first).
    Dmc,
}

impl Suite {
    pub fn name(self) -> &'static str {
        match self {
            Suite::Rapier => "rapier",
            Suite::Mujoco => "mujoco",
            Suite::Dmc => "dmc",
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
    /// Environments on the DeepMind Control Suite (`--suite dmc`).
    #[serde(default)]
    pub dmc: Vec<String>,
    /// Two tasks per run: the second task of each first-task env (`then_env`), switched to at
    /// `switch_at` (half the steps if absent).
    #[serde(default)]
    pub then: BTreeMap<String, String>,
    #[serde(default)]
    pub switch_at: Option<u64>,
    /// Runs of an algorithm with settings of their own. An algorithm with variants runs as
    /// its variants only (each on the envs it names, or on all of them).
    #[serde(default)]
    pub variants: Vec<Variant>,
}

/// One variant of an algorithm in a preset: its runs are `ALGO-LABEL__ENV__sSEED` (or
/// `ALGO__ENV__sSEED` without a label) with `sets` on top of the preset's.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub algo: String,
    /// The run's `label` setting, e.g. `two_phase` (letters, digits, `_`); empty for none.
    #[serde(default)]
    pub label: String,
    #[serde(default)]
    pub sets: Vec<String>,
    /// Only these envs of the grid (ids of either suite); all of them if absent.
    #[serde(default)]
    pub envs: Option<Vec<String>>,
    /// Seeds `1..=seeds` instead of the preset's (`--seeds` overrides both).
    #[serde(default)]
    pub seeds: Option<u64>,
}

/// One run of a grid: what it is, and the settings of its variant (beyond the grid's).
#[derive(Debug, Clone, PartialEq)]
pub struct GridRun {
    pub spec: RunSpec,
    pub sets: Vec<String>,
}

/// The runs of a grid, env by env in the given order, then algorithm by algorithm (an
/// algorithm with variants as its variants, in the preset's order), then seed. `seeds_flag` is
/// `--seeds`, which overrides every variant's own count.
pub fn grid_runs(
    algos: &[String],
    envs: &[String],
    seeds: u64,
    seeds_flag: Option<u64>,
    variants: &[Variant],
) -> Vec<GridRun> {
    let mut runs = Vec::new();
    for env in envs {
        for algo in algos {
            let mine: Vec<&Variant> = variants.iter().filter(|v| &v.algo == algo).collect();
            if mine.is_empty() {
                runs.extend((1..=seeds).map(|seed| GridRun {
                    spec: RunSpec::new(algo, env, seed),
                    sets: Vec::new(),
                }));
                continue;
            }
            for v in mine {
                if v.envs.as_ref().is_some_and(|only| !only.contains(env)) {
                    continue;
                }
                let n = seeds_flag.or(v.seeds).unwrap_or(seeds);
                runs.extend((1..=n).map(|seed| {
                    let mut sets = v.sets.clone();
                    if !v.label.is_empty() {
                        sets.push(format!("label=\"{}\"", v.label));
                    }
                    GridRun {
                        spec: RunSpec {
                            label: v.label.clone(),
                            ..RunSpec::new(algo, env, seed)
                        },
                        sets,
                    }
                }));
            }
        }
    }
    runs
}

/// Each run on a first task of `then` also gets its second task and the switch step.
pub fn add_transfer(runs: &mut [GridRun], then: &BTreeMap<String, String>, switch_at: u64) {
    for r in runs {
        if let Some(second) = then.get(&r.spec.env) {
            r.sets.push(format!("then_env=\"{second}\""));
            r.sets.push(format!("switch_at={switch_at}"));
        }
    }
}

/// The report's groups in the grid's order (`ALGO`, or `ALGO-LABEL` per variant).
pub fn groups(runs: &[GridRun]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in runs {
        let g = r.spec.group();
        if !out.contains(&g) {
            out.push(g);
        }
    }
    out
}

impl Preset {
    /// The preset's environments on `suite`.
    pub fn envs(&self, suite: Suite) -> &[String] {
        match suite {
            Suite::Rapier => &self.rapier,
            Suite::Mujoco => &self.mujoco,
            Suite::Dmc => &self.dmc,
        }
    }
}

/// The suites on which `preset` has runs, by name.
pub fn suites_of(preset: &Preset) -> Vec<&'static str> {
    [Suite::Rapier, Suite::Mujoco, Suite::Dmc]
        .into_iter()
        .filter(|s| !preset.envs(*s).is_empty())
        .map(Suite::name)
        .collect()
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
    fn ablation_runs_every_switch_alone_on_half_cheetah_and_swimmer_and_both_dacs_everywhere() {
        let p = get("ablation").unwrap();
        let envs = p.envs(Suite::Mujoco).to_vec();
        let runs = grid_runs(&p.algos, &envs, p.seeds, None, &p.variants);
        assert_eq!(runs.len(), 90);
        // The longest runs first.
        assert_eq!(runs[0].spec.env, "HumanoidStandup-v5");
        let on = |env: &str| -> Vec<String> {
            let mine: Vec<&GridRun> = runs.iter().filter(|r| r.spec.env == env).collect();
            groups(&mine.into_iter().cloned().collect::<Vec<_>>())
        };
        assert_eq!(
            on("HumanoidStandup-v5"),
            ["sa-paper", "dac-exact", "dac-compat"]
        );
        let hc = on("HalfCheetah-v5");
        assert_eq!(hc.len(), 14);
        assert_eq!(hc, on("Swimmer-v5"));
        assert!(hc.contains(&"dac-compat_row0_bug".to_string()));
        // Each variant's label is its run's `label`, on top of its own settings; the paper's
        // form has no settings of its own.
        let two_phase = runs.iter().find(|r| r.spec.label == "two_phase").unwrap();
        assert_eq!(
            two_phase.sets,
            ["sa.update=\"two_phase\"", "label=\"two_phase\""]
        );
        let paper = runs.iter().find(|r| r.spec.label == "paper").unwrap();
        assert_eq!(paper.sets, ["label=\"paper\""]);
        let ppo = runs.iter().find(|r| r.spec.algo == "ppo").unwrap();
        assert!(ppo.sets.is_empty() && ppo.spec.name().starts_with("ppo__"));
        // Every switch of `sa.variant = "released"` has its own variant.
        for (key, _) in sa_run::config::sa_variant("released").unwrap() {
            assert!(
                p.variants
                    .iter()
                    .any(|v| v.sets.len() == 1 && v.sets[0].starts_with(key)),
                "{key}"
            );
        }
        // --seeds overrides the variants' own counts.
        let one = grid_runs(&p.algos, &envs, 1, Some(1), &p.variants);
        assert_eq!(one.len(), 3 + 14 * 2);
    }

    #[test]
    fn paper_infinite_shares_the_ablation_runs_names_and_settings_where_they_overlap() {
        let p = get("paper-infinite").unwrap();
        let paper = get("paper").unwrap();
        assert_eq!((p.steps, p.sets.clone()), (paper.steps, paper.sets.clone()));
        for suite in [Suite::Mujoco, Suite::Rapier] {
            let envs = p.envs(suite).to_vec();
            assert_eq!(envs.len(), 4);
            assert!(
                envs.iter().all(|e| paper.envs(suite).contains(e)),
                "{suite:?}"
            );
            assert!(
                envs[0].contains("HumanoidStandup"),
                "the longest runs first"
            );
            let runs = grid_runs(&p.algos, &envs, p.seeds, None, &p.variants);
            // SA in two forms (paper, start_ffn), PPO, DAC+PPO.
            assert_eq!(runs.len(), 4 * 4 * 3);
            let a = get("ablation").unwrap();
            let ablation = grid_runs(&a.algos, a.envs(suite), a.seeds, None, &a.variants);
            let mut shared = 0;
            for r in &runs {
                if let Some(same) = ablation.iter().find(|x| x.spec.name() == r.spec.name()) {
                    assert_eq!(same, r, "{}", r.spec.name());
                    shared += 1;
                }
            }
            // HalfCheetah and Swimmer: 4 x 3 each; HumanoidStandup: SA (paper) and DAC+PPO, 2 seeds.
            assert_eq!(shared, 12 + 12 + 4, "{suite:?}");
        }
    }

    #[test]
    fn paper_released_gives_sa_the_authors_env_count_per_task() {
        let p = get("paper-released").unwrap();
        for suite in [Suite::Mujoco, Suite::Rapier] {
            let envs = p.envs(suite).to_vec();
            let runs = grid_runs(&p.algos, &envs, 1, None, &p.variants);
            assert_eq!(
                runs.len(),
                envs.len() * 6,
                "{suite:?}: one SA variant per env"
            );
            for r in runs.iter().filter(|r| r.spec.algo == "sa") {
                assert_eq!(r.spec.label, "released");
                let four = r.sets.iter().any(|s| s == "ppo.num_envs=4");
                let authors_four = ["HalfCheetah", "Swimmer", "Humanoid-", "InvertedPendulum"]
                    .iter()
                    .any(|t| r.spec.env.contains(t));
                assert_eq!(four, authors_four, "{}", r.spec.env);
            }
        }
    }

    #[test]
    fn transfer_smoke_runs_each_pair_as_two_tasks_switching_halfway() {
        let p = get("transfer-smoke").unwrap();
        for suite in [Suite::Rapier, Suite::Dmc] {
            let envs = p.envs(suite).to_vec();
            let mut runs = grid_runs(&p.algos, &envs, p.seeds, None, &p.variants);
            add_transfer(&mut runs, &p.then, p.switch_at.unwrap_or(p.steps / 2));
            assert_eq!(runs.len(), envs.len() * 6 * 2, "{suite:?}");
            for r in &runs {
                let second = &p.then[&r.spec.env];
                assert_eq!(
                    r.sets,
                    [
                        format!("then_env=\"{second}\""),
                        format!("switch_at={}", p.steps / 2)
                    ]
                );
            }
        }
        assert_eq!(
            p.then["rapier/HalfCheetah-v0"],
            "rapier/HalfCheetahBackward-v0"
        );
    }

    #[test]
    fn transfer_runs_the_six_pairs_with_the_authors_settings() {
        let p = get("transfer").unwrap();
        let envs = p.envs(Suite::Dmc).to_vec();
        let mut runs = grid_runs(&p.algos, &envs, p.seeds, None, &p.variants);
        add_transfer(&mut runs, &p.then, p.switch_at.unwrap_or(p.steps / 2));
        // Six algorithms, SA in two forms (the paper's, `sa`, and the released code's).
        assert_eq!(runs.len(), 6 * 7 * 10);
        assert_eq!((p.steps, p.switch_at), (2_000_000, Some(1_000_000)));
        for r in &runs {
            assert!(r.sets.contains(&"switch_at=1000000".to_string()));
            if r.spec.algo == "sa" {
                let e = if ["dmc/reacher-easy", "dmc/walker-squat"].contains(&r.spec.env.as_str()) {
                    "sa.embed_dim=30"
                } else {
                    "sa.embed_dim=20"
                };
                assert!(
                    r.sets.iter().any(|s| s == e) && r.sets.iter().any(|s| s == "ppo.num_envs=4")
                );
                assert!(
                    ["", "released"].contains(&r.spec.label.as_str()),
                    "SA's paper-form runs keep the plain name"
                );
                assert_eq!(
                    r.spec.label == "released",
                    r.sets.iter().any(|s| s == "sa.variant=\"released\"")
                );
            }
        }
        assert!(p.sets.iter().any(|s| s == "options.activation=\"relu\""));
    }

    #[test]
    fn paper_table_adds_the_rest_of_the_table_to_paper_infinite_with_the_authors_settings() {
        let p = get("paper-table").unwrap();
        let inf = get("paper-infinite").unwrap();
        assert_eq!(
            (p.steps, p.seeds, &p.sets),
            (inf.steps, inf.seeds, &inf.sets)
        );
        let envs = p.envs(Suite::Mujoco).to_vec();
        assert_eq!(envs.len(), 10);
        assert_eq!(&envs[..3], ["HumanoidStandup-v5", "Humanoid-v5", "Ant-v5"]);
        let runs = grid_runs(&p.algos, &envs, p.seeds, None, &p.variants);
        // 4 infinite-horizon tasks x 7 groups (SA twice, PPO, DAC+PPO, AHP+PPO, PPOC, OC) and
        // 6 finite-horizon tasks x 4 groups, 3 seeds each.
        assert_eq!(runs.len(), (4 * 7 + 6 * 4) * 3);
        // paper-infinite's 48 runs are among them, with the same names and settings.
        for suite in [Suite::Mujoco, Suite::Rapier] {
            let theirs = grid_runs(&inf.algos, inf.envs(suite), inf.seeds, None, &inf.variants);
            let mine = grid_runs(&p.algos, p.envs(suite), p.seeds, None, &p.variants);
            assert_eq!(theirs.len(), 48);
            for r in &theirs {
                assert!(
                    mine.contains(r),
                    "{suite:?}: {} differs or is missing",
                    r.spec.name()
                );
            }
        }
        let sets_of = |group: &str, env: &str| {
            let r = runs
                .iter()
                .find(|r| r.spec.group() == group && r.spec.env == env);
            r.map(|r| r.sets.clone())
        };
        let has = |group: &str, env: &str, set: &str| {
            sets_of(group, env).is_some_and(|s| s.iter().any(|x| x == set))
        };
        // The authors' (128, 128) baselines on the September tasks, DAC's (64, 64) on the July ones.
        for env in [
            "Ant-v5",
            "Humanoid-v5",
            "InvertedPendulum-v5",
            "InvertedDoublePendulum-v5",
        ] {
            assert!(has("ppo", env, "flat_ppo.hidden=[128, 128]"), "{env}");
            assert!(has("dac-exact", env, "options.hidden=[128, 128]"), "{env}");
        }
        for env in ["HumanoidStandup-v5", "Reacher-v5"] {
            for g in ["ahp", "ppoc", "oc"] {
                assert!(has(g, env, "options.hidden=[128, 128]"), "{g} {env}");
            }
        }
        for env in ["Hopper-v5", "Walker2d-v5"] {
            assert_eq!(sets_of("ppo", env), Some(vec![]), "{env}");
        }
        assert_eq!(sets_of("ahp", "HalfCheetah-v5"), Some(vec![]));
        // The authors' SA envs: 4 on Humanoid and InvertedPendulum.
        for env in ["Humanoid-v5", "InvertedPendulum-v5"] {
            assert!(
                has("sa-paper", env, "ppo.num_envs=4")
                    && has("sa-start_ffn", env, "ppo.num_envs=4")
            );
        }
        assert!(!has("sa-paper", "Hopper-v5", "ppo.num_envs=4"));
        // No option baseline beyond DAC+PPO on the finite-horizon tasks.
        assert!(sets_of("oc", "Hopper-v5").is_none() && sets_of("ahp", "Ant-v5").is_none());
    }

    #[test]
    fn transfer_ablation_runs_each_candidate_on_the_cheetah_pair_sharing_the_transfer_runs() {
        let p = get("transfer-ablation").unwrap();
        assert_eq!(suites_of(&p), ["rapier", "dmc"]);
        let envs = p.envs(Suite::Dmc).to_vec();
        assert_eq!(envs, ["dmc/cheetah-run"]);
        let mut runs = grid_runs(&p.algos, &envs, p.seeds, None, &p.variants);
        add_transfer(&mut runs, &p.then, p.switch_at.unwrap_or(p.steps / 2));
        let groups = groups(&runs);
        assert_eq!(
            groups,
            [
                "sa",
                "sa-state_std",
                "sa-freeze_policy",
                "sa-transformer",
                "sa-rollout_dropout",
                "sa-action_redraw",
                "sa-action_entropy",
                "sa-released",
                "ppo",
                "ppo-entropy"
            ]
        );
        assert_eq!(runs.len(), 10 * 3);
        // Each candidate is the paper's form with one switch more (two for the rollout's dropout,
        // which needs the transformer block); every run switches at 1M to cheetah-backward.
        let sets = |label: &str| {
            let r = runs.iter().find(|r| r.spec.group() == label).unwrap();
            r.sets.clone()
        };
        assert!(sets("sa-rollout_dropout").contains(&"sa.rollout_dropout_bug=true".to_string()));
        assert!(
            sets("sa-rollout_dropout").contains(&"sa.attention_block=\"transformer\"".to_string())
        );
        assert!(sets("sa-action_redraw").contains(&"sa.action_redraw_bug=true".to_string()));
        for r in &runs {
            assert!(
                r.sets
                    .contains(&"then_env=\"dmc/cheetah-backward\"".to_string())
            );
            assert!(r.sets.contains(&"switch_at=1000000".to_string()));
        }
        // The paper's form, the released form and PPO are the `transfer` grid's runs: same names,
        // same settings.
        let t = get("transfer").unwrap();
        let mut theirs = grid_runs(&t.algos, &envs, 3, Some(3), &t.variants);
        add_transfer(&mut theirs, &t.then, t.switch_at.unwrap_or(t.steps / 2));
        for group in ["sa", "sa-released", "ppo"] {
            let mine: Vec<_> = runs.iter().filter(|r| r.spec.group() == group).collect();
            let same: Vec<_> = theirs.iter().filter(|r| r.spec.group() == group).collect();
            assert_eq!(mine.len(), 3);
            for (a, b) in mine.iter().zip(&same) {
                assert_eq!((a.spec.name(), &a.sets), (b.spec.name(), &b.sets));
            }
        }
        assert_eq!((p.sets.clone(), p.steps), (t.sets.clone(), t.steps));
    }

    #[test]
    fn list_parsing() {
        assert_eq!(parse_list("sa, ppo,,"), ["sa", "ppo"]);
    }
}
