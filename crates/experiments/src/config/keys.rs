//! Config keys as dotted paths over a TOML tree: listing, typo hints, type checks, merging.

use super::ConfigLoadError;

/// Every leaf of `v` as `(dotted.key, value)`, in the tree's order.
pub(super) fn leaves<'a>(
    prefix: &str,
    v: &'a toml::Value,
    out: &mut Vec<(String, &'a toml::Value)>,
) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(&key, v, out);
            }
        }
        _ => out.push((prefix.to_string(), v)),
    }
}

/// The value at a dotted key, if there is one.
pub(super) fn get<'a>(root: &'a toml::Value, key: &str) -> Option<&'a toml::Value> {
    key.split('.').try_fold(root, |cur, part| cur.get(part))
}

fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb))
                .min(row[j] + 1)
                .min(row[j + 1] + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// Keys this project renamed: `old -> current`. Old names are still read (a run's config.toml
/// from before the rename resumes), as the current key.
const RENAMED: &[(&str, &str)] = &[("ppo.clip", "ppo.clip_ratio")];

/// The current name of `key` (itself unless it was renamed).
pub(super) fn current_name(key: &str) -> &str {
    RENAMED
        .iter()
        .find(|(old, _)| *old == key)
        .map_or(key, |(_, new)| new)
}

/// Names other PPO code bases (CleanRL, SB3, the DAC code) use for our keys: `their -> ours`.
const SYNONYMS: &[(&str, &str)] = &[
    ("learning_rate", "lr"),
    ("step_size", "lr"),
    ("discount", "gamma"),
    ("discount_factor", "gamma"),
    ("lambda", "gae_lambda"),
    ("lam", "gae_lambda"),
    ("gae", "gae_lambda"),
    ("clip_range", "clip_ratio"),
    ("clip_coef", "clip_ratio"),
    ("clip_param", "clip_ratio"),
    ("ppo_ratio_clip", "clip_ratio"),
    ("vf_coef", "value_coef"),
    ("value_loss_coef", "value_coef"),
    ("vf_coeff", "value_coef"),
    ("ent_coef", "entropy_coef"),
    ("entropy_weight", "entropy_coef"),
    ("entropy", "entropy_coef"),
    ("n_steps", "rollout_length"),
    ("num_steps", "rollout_length"),
    ("horizon", "rollout_length"),
    ("rollout", "rollout_length"),
    ("batch_size", "minibatch_size"),
    ("mini_batch_size", "minibatch_size"),
    ("minibatch", "minibatch_size"),
    ("n_epochs", "epochs"),
    ("update_epochs", "epochs"),
    ("ppo_epochs", "epochs"),
    ("optimization_epochs", "epochs"),
    ("n_envs", "num_envs"),
    ("num_workers", "num_envs"),
    ("workers", "num_envs"),
    ("max_grad", "max_grad_norm"),
    ("grad_clip", "max_grad_norm"),
    ("gradient_clip", "max_grad_norm"),
    ("clip_grad_norm", "max_grad_norm"),
    ("adam_epsilon", "adam_eps"),
    ("eps", "adam_eps"),
    ("total_timesteps", "total_steps"),
    ("timesteps", "total_steps"),
    ("steps", "total_steps"),
    ("num_options", "num_skills"),
    ("n_skills", "num_skills"),
    ("skills", "num_skills"),
    ("num_skill", "num_skills"),
    ("n_options", "num_options"),
    ("options", "num_options"),
    ("embedding_dim", "embed_dim"),
    ("embed_size", "embed_dim"),
    ("hidden_sizes", "hidden"),
    ("hidden_size", "hidden"),
    ("net_arch", "hidden"),
];

fn split(key: &str) -> (&str, &str) {
    key.rsplit_once('.').unwrap_or(("", key))
}

/// `key` is not a known key: the nearest known one, as a hint. A known synonym wins (in the
/// same section if there is one); otherwise the key sharing most words, then the fewest edits,
/// preferring the same section.
pub(super) fn nearest(key: &str, known: &[String]) -> String {
    let (section, leaf) = split(key);
    let words = |s: &str| -> Vec<String> { s.split(['_', '.']).map(str::to_string).collect() };
    let same_section = |k: &str| split(k).0 == section;
    let by_synonym = SYNONYMS
        .iter()
        .filter(|(theirs, _)| *theirs == leaf)
        .flat_map(|(_, ours)| {
            known.iter().filter(move |k| {
                let l = split(k).1;
                l == *ours || l.ends_with(&format!("_{ours}"))
            })
        })
        .min_by_key(|k| (!same_section(k), levenshtein(split(k).1, leaf)));
    let best = by_synonym.or_else(|| {
        let mine = words(leaf);
        known.iter().min_by_key(|k| {
            let (ks, kl) = split(k);
            let shared = words(kl).iter().filter(|w| mine.contains(w)).count();
            let edits = levenshtein(kl, leaf).min(levenshtein(k, key));
            // Lower is better: edits, less three per shared word, plus two for another section.
            (edits as i64) - 3 * shared as i64 + if ks == section { 0 } else { 2 }
        })
    });
    match best {
        Some(b) => format!("; did you mean `{b}`?"),
        None => String::new(),
    }
}

fn type_name(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "a whole number",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "true or false",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "a list",
        toml::Value::Table(_) => "a section",
    }
}

fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("\"{s}\""),
        other => other.to_string(),
    }
}

/// `given` for `key`, converted to the type of the default value `known` where that loses
/// nothing (`1` for a float, `1e6` for a whole number); otherwise an error naming the key.
pub(super) fn coerce(
    key: &str,
    given: toml::Value,
    known: &toml::Value,
) -> Result<toml::Value, ConfigLoadError> {
    use toml::Value as V;
    let wrong = |given: &V, expected: &str| ConfigLoadError::Type {
        key: key.to_string(),
        message: format!("expected {expected}, got {}", show(given)),
    };
    match (known, given) {
        (V::Float(_), V::Integer(i)) => Ok(V::Float(i as f64)),
        (V::Integer(_), V::Float(f)) => {
            if f.fract() == 0.0 && f.abs() <= 9_007_199_254_740_992.0 {
                Ok(V::Integer(f as i64))
            } else if f.is_finite() && f.fract() == 0.0 {
                Err(ConfigLoadError::Type {
                    key: key.to_string(),
                    message: format!("{f} is out of range (at most 2^53 = 9007199254740992)"),
                })
            } else {
                Err(wrong(&V::Float(f), "a whole number"))
            }
        }
        (V::Integer(_), V::Integer(i)) if i < 0 => Err(ConfigLoadError::Type {
            key: key.to_string(),
            message: format!("expected a whole number of at least 0, got {i}"),
        }),
        (V::Array(k), V::Array(items)) => {
            let Some(elem) = k.first() else {
                return Ok(V::Array(items));
            };
            items
                .into_iter()
                .map(|item| coerce(key, item, elem))
                .collect::<Result<Vec<_>, _>>()
                .map(V::Array)
        }
        (k, g) if std::mem::discriminant(k) == std::mem::discriminant(&g) => Ok(g),
        (k, g) => Err(wrong(&g, type_name(k))),
    }
}

/// Put `value` at the dotted `key` of `root`, creating sections on the way.
pub(super) fn set_path(root: &mut toml::Value, key: &str, value: toml::Value) {
    let mut cur = root;
    let parts: Vec<&str> = key.split('.').collect();
    for p in &parts[..parts.len() - 1] {
        if !cur.get(*p).is_some_and(|v| v.is_table()) {
            if let Some(t) = cur.as_table_mut() {
                t.insert(p.to_string(), toml::Value::Table(Default::default()));
            }
        }
        cur = match cur.get_mut(*p) {
            Some(c) => c,
            None => return,
        };
    }
    if let Some(t) = cur.as_table_mut() {
        t.insert(parts[parts.len() - 1].to_string(), value);
    }
}

/// Parse the value of `--set key=value` as TOML (`3e-4`, `true`, `[64, 64]`, `"x"`), or as a
/// bare string (`--set algo=ppo`).
pub(super) fn parse_set_value(raw: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn known() -> Vec<String> {
        let v = toml::Value::try_from(crate::config::TrainConfig::default()).unwrap();
        let mut out = Vec::new();
        leaves("", &v, &mut out);
        out.into_iter().map(|(k, _)| k).collect()
    }

    #[test]
    fn hints_prefer_synonyms_then_shared_words_then_edits() {
        let k = known();
        for (typo, want) in [
            ("ppo.learning_rate", "ppo.lr"),
            ("ppo.lrr", "ppo.lr"),
            ("ppo.gama", "ppo.gamma"),
            ("ppo.n_steps", "ppo.rollout_length"),
            ("ppo.batch_size", "ppo.minibatch_size"),
            ("ppo.ent_coef", "flat_ppo.entropy_coef"),
            ("sa.num_options", "sa.num_skills"),
            ("ppo.clip_range", "ppo.clip_ratio"),
            ("ppo.n_epochs", "ppo.epochs"),
            ("sa.skill_entropy", "sa.skill_entropy_coef"),
            ("total_timesteps", "total_steps"),
        ] {
            assert_eq!(
                nearest(typo, &k),
                format!("; did you mean `{want}`?"),
                "{typo}"
            );
        }
    }

    #[test]
    fn coercion_keeps_exact_values_and_names_the_key_otherwise() {
        use toml::Value as V;
        assert_eq!(
            coerce("a", V::Integer(1), &V::Float(0.5)).unwrap(),
            V::Float(1.0)
        );
        assert_eq!(
            coerce("a", V::Float(1e6), &V::Integer(3)).unwrap(),
            V::Integer(1_000_000)
        );
        for (given, needle) in [
            (V::Float(1.5), "whole number"),
            (V::Float(1e20), "out of range"),
            (V::Float(f64::INFINITY), "whole number"),
            (V::String("ten".into()), "\"ten\""),
            (V::Integer(-1), "at least 0"),
        ] {
            let e = coerce("ppo.epochs", given, &V::Integer(10))
                .unwrap_err()
                .to_string();
            assert!(e.contains("`ppo.epochs`") && e.contains(needle), "{e}");
        }
        let e = coerce(
            "sa.hidden",
            V::Array(vec![V::String("x".into())]),
            &V::Array(vec![V::Integer(64)]),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("`sa.hidden`"), "{e}");
        let e = coerce("normalize", V::String("yes".into()), &V::Boolean(true)).unwrap_err();
        assert!(e.to_string().contains("true or false"), "{e}");
    }

    #[test]
    fn renamed_keys_are_read_as_their_new_name_in_files_flags_and_checkpoints() {
        use crate::config::TrainConfig;
        assert_eq!(current_name("ppo.clip"), "ppo.clip_ratio");
        assert_eq!(current_name("ppo.lr"), "ppo.lr");
        // A config.toml written before the rename (a run to resume) and a `--set` of the old name.
        let old = [("ppo.clip".to_string(), toml::Value::Float(0.1))];
        let cfg = TrainConfig::default().with_overrides(&old).unwrap();
        assert_eq!(cfg.ppo.clip_ratio, 0.1);
        // What a new run writes uses the new name; an old checkpoint's JSON config still loads.
        assert!(cfg.to_toml().contains("clip_ratio = 0.1"));
        let json = serde_json::to_string(&cfg.ppo)
            .unwrap()
            .replace("clip_ratio", "clip");
        let ppo: sa_ppo::PpoConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(ppo.clip_ratio, 0.1);
        // A bad value under the old name is refused naming the key.
        let bad = [("ppo.clip".to_string(), toml::Value::Float(-1.0))];
        let e = TrainConfig::default()
            .with_overrides(&bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("clip_ratio") && e.contains("positive"), "{e}");
    }
}
