//! The comment header of a run's `config.toml` (TOML ignores it; people read it).

/// The first line of every `config.toml` that `sa train` writes.
pub const CONFIG_HEADER_TITLE: &str = "# skill-action training run";

/// The header `sa train` writes above the resolved config: the title, the git commit of the
/// build and the backend (as `{:?}` shows it).
pub fn config_header(git_commit: &str, backend: &str) -> String {
    format!(
        "{CONFIG_HEADER_TITLE}\n# git commit (of the build): {git_commit}\n# backend: {backend}\n"
    )
}

/// A run's free-form `label` (a grid's variant of an algorithm, e.g. `two_phase`), from its
/// `config.toml` text; empty when it has none.
pub fn label(config_toml: &str) -> String {
    toml::from_str::<toml::Table>(config_toml)
        .ok()
        .and_then(|t| t.get("label")?.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// Why a `label` cannot be used (it becomes part of a directory name, `ALGO-LABEL__ENV__sSEED`).
pub fn check_label(label: &str) -> Result<(), &'static str> {
    if !label.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err("only letters, digits and `_` (it is part of the run's directory name)");
    }
    if label.contains("__") || label.starts_with('_') || label.ends_with('_') {
        return Err("no `__` and no leading or trailing `_` (`__` separates a run name's parts)");
    }
    Ok(())
}

/// The key that sets all of SA's switches at once.
pub const SA_VARIANT: &str = "sa.variant";

/// The settings `sa.variant = NAME` stands for, as `(key, TOML value)`, or `None` for an
/// unknown name. `paper` is the paper's form (the defaults), `released` the SA authors'
/// released code's choices (docs/decisions.md §0.1). The env count is not among them: the
/// authors chose it per task (the `paper-released` preset).
pub fn sa_variant(name: &str) -> Option<[(&'static str, &'static str); 7]> {
    match name {
        "paper" => Some([
            ("sa.detach_context", "false"),
            ("sa.state_dependent_std", "false"),
            ("sa.update", "\"joint\""),
            ("sa.query", "\"concat\""),
            ("sa.attention_block", "\"paper\""),
            ("sa.critic_head", "\"per_skill\""),
            ("sa.episode_start", "\"start_vector\""),
        ]),
        "released" => Some([
            ("sa.detach_context", "true"),
            ("sa.state_dependent_std", "true"),
            ("sa.update", "\"two_phase\""),
            ("sa.query", "\"two_tokens\""),
            ("sa.attention_block", "\"transformer\""),
            ("sa.critic_head", "\"vector\""),
            ("sa.episode_start", "\"ffn\""),
        ]),
        _ => None,
    }
}

/// `sets` (`KEY=VALUE`) with every `sa.variant=NAME` replaced by the settings it stands for,
/// first, so that a switch given explicitly anywhere overrides the variant. Unknown variant
/// names are kept as they are (the training run refuses them with the error).
pub fn expand_sa_variant(sets: &[String]) -> Vec<String> {
    let is_variant = |s: &String| {
        s.split_once('=')
            .is_some_and(|(k, _)| k.trim() == SA_VARIANT)
    };
    let mut out = Vec::new();
    for set in sets.iter().filter(|s| is_variant(s)) {
        let name = set
            .split_once('=')
            .map_or("", |(_, v)| v.trim().trim_matches('"'));
        match sa_variant(name) {
            Some(pairs) => out.extend(pairs.iter().map(|(k, v)| format!("{k}={v}"))),
            None => out.push(set.clone()),
        }
    }
    out.extend(sets.iter().filter(|s| !is_variant(s)).cloned());
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn variants_expand_first_so_explicit_switches_win() {
        let sets: Vec<String> = ["sa.update=\"joint\"", "sa.variant=released", "seed=3"]
            .map(String::from)
            .to_vec();
        let out = super::expand_sa_variant(&sets);
        assert_eq!(out.len(), 9);
        assert_eq!(out[0], "sa.detach_context=true");
        assert_eq!(out[2], "sa.update=\"two_phase\"");
        assert_eq!(&out[7..], ["sa.update=\"joint\"", "seed=3"]);
        let bogus = super::expand_sa_variant(&["sa.variant=bogus".to_string()]);
        assert_eq!(bogus, ["sa.variant=bogus"]);
    }

    #[test]
    fn labels_are_file_safe_and_never_hold_the_name_separator() {
        assert!(super::check_label("two_phase").is_ok());
        assert!(super::check_label("").is_ok());
        for bad in ["a__b", "_a", "a_", "a-b", "a/b", "a b"] {
            assert!(super::check_label(bad).is_err(), "{bad}");
        }
        assert_eq!(super::label("algo = \"sa\"\nlabel = \"x\"\n"), "x");
        assert_eq!(super::label("algo = \"sa\"\n"), "");
    }

    #[test]
    fn the_header_is_three_comment_lines() {
        let h = super::config_header("abc", "Flex");
        assert_eq!(
            h,
            "# skill-action training run\n# git commit (of the build): abc\n# backend: Flex\n"
        );
        assert!(toml::from_str::<toml::Table>(&h).unwrap().is_empty());
    }
}

/// What a run is, from its `config.toml` text: `(algo, env, seed)` exactly as configured
/// (the directory name escapes the `/` of `rapier/HalfCheetah-v0`, this does not).
pub fn identity(config_toml: &str) -> Option<(String, String, u64)> {
    let value: toml::Table = toml::from_str(config_toml).ok()?;
    Some((
        value.get("algo")?.as_str()?.to_owned(),
        value.get("env")?.as_str()?.to_owned(),
        u64::try_from(value.get("seed")?.as_integer()?).ok()?,
    ))
}

/// A run's task switch from its `config.toml` text: `(then_env, switch_at)` when it trains on
/// `then_env` from step `switch_at` on; None for a run on one task.
pub fn task_switch(config_toml: &str) -> Option<(String, u64)> {
    let value: toml::Table = toml::from_str(config_toml).ok()?;
    let then_env = value.get("then_env")?.as_str()?;
    if then_env.is_empty() {
        return None;
    }
    let switch_at = u64::try_from(value.get("switch_at")?.as_integer()?).ok()?;
    Some((then_env.to_owned(), switch_at))
}

#[cfg(test)]
mod identity_tests {
    #[test]
    fn task_switch_reads_then_env_and_switch_at() {
        let text = "algo = \"sa\"\nenv = \"dmc/cheetah-run\"\nthen_env = \"dmc/cheetah-backward\"\nswitch_at = 1000000\n";
        assert_eq!(
            super::task_switch(text),
            Some(("dmc/cheetah-backward".into(), 1_000_000))
        );
        assert_eq!(super::task_switch("then_env = \"\"\nswitch_at = 5\n"), None);
        assert_eq!(super::task_switch("algo = \"sa\"\n"), None);
    }

    #[test]
    fn identity_reads_algo_env_and_seed() {
        let text = format!(
            "{}algo = \"sa\"\nenv = \"rapier/Hopper-v0\"\nseed = 3\n",
            super::config_header("abc", "Flex")
        );
        assert_eq!(
            super::identity(&text),
            Some(("sa".into(), "rapier/Hopper-v0".into(), 3))
        );
        assert_eq!(
            super::identity("algo = \"sa\"\nseed = -1\nenv = \"x\""),
            None
        );
    }
}
