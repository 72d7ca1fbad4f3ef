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

#[cfg(test)]
mod tests {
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

#[cfg(test)]
mod identity_tests {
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
