//! The runs of a grid (`RunSpec`, `sa-report`'s) and whether a run's `config.toml` agrees with
//! the grid's `--set`s.

use std::fs;
use std::path::Path;

pub use sa_report::runs::{MetricRow, RunSpec, file_safe, open_metrics};
use sa_run::RunPaths;

/// The first `KEY=VALUE` of `sets` that the run's `config.toml` contradicts, as
/// `"KEY = <the run's value>"` (an `sa.variant` stands for the switches it sets). None when all
/// agree (or the run has no config yet).
pub fn config_mismatch(run_dir: &Path, sets: &[String]) -> Option<String> {
    let text = fs::read_to_string(RunPaths::new(run_dir).config()).ok()?;
    let config: toml::Value = toml::from_str(&text).ok()?;
    // After the variant's expansion the last setting of a key is the one the run was given.
    let expanded = sa_run::config::expand_sa_variant(sets);
    let key_of = |s: &String| s.split_once('=').map(|(k, _)| k.trim().to_owned());
    let last: Vec<&String> = expanded
        .iter()
        .enumerate()
        .filter(|(i, s)| {
            let k = key_of(s);
            !expanded[i + 1..].iter().any(|later| key_of(later) == k)
        })
        .map(|(_, s)| s)
        .collect();
    for set in last {
        let (key, value) = set.split_once('=')?;
        let (key, value) = (key.trim(), value.trim());
        let wanted = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_owned()));
        let have = key.split('.').try_fold(&config, |v, part| v.get(part));
        let same = match (have, &wanted) {
            (Some(h), w) => match (as_number(h), as_number(w)) {
                (Some(a), Some(b)) => a == b,
                _ => h == w,
            },
            (None, _) => false,
        };
        if !same {
            let have = have.map_or("(missing)".to_owned(), |h| h.to_string());
            return Some(format!("{key} = {have}"));
        }
    }
    None
}

fn as_number(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_mismatch_names_the_setting() {
        let dir = std::env::temp_dir().join(format!("xtask-runs-cfg-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        fs::write(
            dir.join("config.toml"),
            "algo = \"sa\"\n[ppo]\ngamma = 0.9\nnum_envs = 4\nvalue_target = \"lambda_return\"\n",
        )
        .unwrap();
        let sets = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            config_mismatch(&dir, &sets(&["ppo.gamma=0.9", "ppo.num_envs=4"])),
            None
        );
        assert_eq!(config_mismatch(&dir, &sets(&["ppo.num_envs=4.0"])), None);
        assert_eq!(
            config_mismatch(&dir, &sets(&["ppo.value_target=lambda_return"])),
            None
        );
        assert_eq!(
            config_mismatch(&dir, &sets(&["ppo.gamma=0.99"])),
            Some("ppo.gamma = 0.9".into())
        );
        assert!(config_mismatch(&dir, &sets(&["ppo.nope=1"])).is_some());
        // A variant is its switches: the paper's are this run's (the defaults), not the released.
        fs::write(
            dir.join("config.toml"),
            "algo = \"sa\"\n[sa]\ndetach_context = false\nstate_dependent_std = false\n\
             update = \"joint\"\nquery = \"concat\"\nattention_block = \"paper\"\n\
             critic_head = \"per_skill\"\nepisode_start = \"start_vector\"\n",
        )
        .unwrap();
        assert_eq!(config_mismatch(&dir, &sets(&["sa.variant=paper"])), None);
        // A switch given after the variant is the run's setting, not the variant's.
        assert_eq!(
            config_mismatch(
                &dir,
                &sets(&["sa.variant=paper", "sa.update=\"two_phase\""])
            ),
            Some("sa.update = \"joint\"".into())
        );
        assert_eq!(
            config_mismatch(
                &dir,
                &sets(&["sa.update=\"two_phase\"", "sa.update=\"joint\""])
            ),
            None
        );
        assert_eq!(
            config_mismatch(&dir, &sets(&["sa.variant=released"])),
            Some("sa.detach_context = false".into())
        );
        let _ = fs::remove_dir_all(&dir);
    }
}
