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

/// The invocation as a `cargo xtask bench` command with every setting spelt out.
pub(super) fn command_line(args: &BenchArgs) -> String {
    let mut parts = vec![
        "cargo xtask bench".to_owned(),
        format!("--algos {}", shell_quote(&args.algos)),
        format!("--backends {}", shell_quote(&args.backends)),
        format!("--env {}", shell_quote(&args.env)),
        format!("--steps {}", args.steps),
        format!("--repeats {}", args.repeats),
        format!("--env-speed-steps {}", args.env_speed_steps),
        format!("--env-speed-envs {}", shell_quote(&args.env_speed_envs)),
    ];
    if args.mujoco {
        parts.push("--mujoco".to_owned());
    }
    if args.env_speed_only {
        parts.push("--env-speed-only".to_owned());
    }
    if let Some(skills) = &args.skills {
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
    if let Some(bin) = &args.baseline_bin {
        let bin = shell_quote(&bin.display().to_string());
        parts.push(format!("--baseline-bin {bin}"));
    }
    parts.join(" ")
}
