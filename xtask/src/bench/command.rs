//! The bench's invocation written back as a shell command, every setting spelt out.

use super::BenchArgs;

pub(super) fn shell_quote(arg: &str) -> String {
    let safe = !arg.is_empty()
        && arg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./,=:+@%".contains(c));
    if safe {
        arg.to_owned()
    } else {
        format!("'{}'", arg.replace('\'', r"'\''"))
    }
}

/// The invocation as a `cargo xtask bench` command with every setting it used spelt out (with
/// `--env-speed-only`, none of the training runs' settings).
pub(super) fn command_line(args: &BenchArgs) -> String {
    let mut parts = vec!["cargo xtask bench".to_owned()];
    if !args.env_speed_only {
        parts.extend([
            format!("--algos {}", shell_quote(&args.algos)),
            format!("--backends {}", shell_quote(&args.backends)),
            format!("--env {}", shell_quote(&args.env)),
            format!("--steps {}", args.steps),
            format!("--repeats {}", args.repeats),
        ]);
    }
    parts.extend([
        format!("--env-speed-steps {}", args.env_speed_steps),
        format!("--env-speed-envs {}", shell_quote(&args.env_speed_envs)),
    ]);
    if args.mujoco {
        parts.push("--mujoco".to_owned());
    }
    if args.env_speed_only {
        parts.push("--env-speed-only".to_owned());
    }
    if let Some(skills) = args.skills.as_ref().filter(|_| !args.env_speed_only) {
        parts.push(format!("--skills {}", shell_quote(skills)));
    }
    if let Some(out) = &args.out {
        parts.push(format!("--out {}", shell_quote(&out.display().to_string())));
    }
    if let Some(bin) = &args.sa_bin {
        parts.push(format!(
            "--sa-bin {}",
            shell_quote(&bin.display().to_string())
        ));
    }
    if let Some(bin) = args.baseline_bin.as_ref().filter(|_| !args.env_speed_only) {
        let bin = shell_quote(&bin.display().to_string());
        parts.push(format!("--baseline-bin {bin}"));
    }
    parts.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        bench: BenchArgs,
    }

    fn line(args: &[&str]) -> String {
        let cli = Cli::try_parse_from(std::iter::once("bench").chain(args.iter().copied()));
        command_line(&cli.expect("valid bench flags").bench)
    }

    /// Guards the report's header: it names the settings the bench used, and no others.
    #[test]
    fn the_env_speed_only_command_line_names_no_training_settings() {
        let full = line(&["--env", "HalfCheetah-v5", "--skills", "4,64"]);
        assert!(
            full.contains("--algos sa,ppo") && full.contains("--env HalfCheetah-v5"),
            "{full}"
        );
        assert!(full.contains("--skills 4,64"), "{full}");
        let only = line(&[
            "--env-speed-only",
            "--env",
            "HalfCheetah-v5",
            "--skills",
            "4,64",
        ]);
        assert_eq!(
            only,
            "cargo xtask bench --env-speed-steps 20000 --env-speed-envs all --env-speed-only"
        );
    }
}
