//! `cargo xtask bench --skills 4,16,64`: every algorithm with skills or options timed at each
//! count M (the paper's scalability claim: SA's cost barely grows with M, the option baselines'
//! grows with it), and the table of each one's env-steps/s against its smallest M.

use std::fmt::Write as _;

use anyhow::{Result, bail};

use super::Row;

/// One timed configuration: an algorithm at one skill count (or at its own, `skills: None`).
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// The name in the tables: `sa`, or `sa M=16`.
    pub label: String,
    pub algo: String,
    pub skills: Option<usize>,
}

impl Entry {
    /// The `--set` that gives the run its skill count.
    pub fn sets(&self) -> Vec<String> {
        match (self.skills, key(&self.algo)) {
            (Some(m), Some(k)) => vec![format!("{k}={m}")],
            _ => Vec::new(),
        }
    }
}

/// The setting of an algorithm's M: SA's skills, the option baselines' options; None for PPO.
fn key(algo: &str) -> Option<&'static str> {
    match algo {
        "sa" => Some("sa.num_skills"),
        "dac" | "ahp" | "ppoc" | "oc" => Some("options.num_options"),
        _ => None,
    }
}

/// `--skills 4,16,64`: the counts, each at least 2, no repeats.
pub fn parse(text: &str) -> Result<Vec<usize>> {
    let mut counts = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let m: usize = part
            .parse()
            .map_err(|_| anyhow::anyhow!("--skills: {part:?} is not a whole number"))?;
        if m < 2 {
            bail!("--skills: {m} skills is too few (at least 2)");
        }
        if counts.contains(&m) {
            bail!("--skills lists {m} twice");
        }
        counts.push(m);
    }
    if counts.is_empty() {
        bail!("--skills needs at least one count, e.g. --skills 4,16,64");
    }
    Ok(counts)
}

/// Every algorithm at every count of `skills` (an algorithm without skills once); with no
/// `skills`, every algorithm at its configured count.
pub fn entries(algos: &[String], skills: &[usize]) -> Vec<Entry> {
    let mut out = Vec::new();
    for algo in algos {
        let counts: Vec<Option<usize>> = if skills.is_empty() || key(algo).is_none() {
            vec![None]
        } else {
            skills.iter().copied().map(Some).collect()
        };
        for m in counts {
            out.push(Entry {
                label: m.map_or_else(|| algo.clone(), |m| format!("{algo} M={m}")),
                algo: algo.clone(),
                skills: m,
            });
        }
    }
    out
}

/// The scaling table: per algorithm with skills, its env-steps/s (wall) at each M on the current
/// build and the first backend, and the share of its rate at the smallest M that remains.
pub fn render(rows: &[Row], entries: &[Entry], skills: &[usize]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "\n### Cost against the number of skills M (env-steps/s of whole runs)\n"
    );
    let mut header = String::from("| algo |");
    let mut rule = String::from("|---|");
    for m in skills {
        let _ = write!(header, " M={m} |");
        rule.push_str("---:|");
    }
    let (first, last) = (skills[0], skills[skills.len() - 1]);
    let _ = write!(header, " M={last} / M={first} |");
    rule.push_str("---:|");
    let _ = writeln!(md, "{header}\n{rule}");
    let mut algos: Vec<&str> = Vec::new();
    for e in entries.iter().filter(|e| e.skills.is_some()) {
        if !algos.contains(&e.algo.as_str()) {
            algos.push(&e.algo);
        }
    }
    for algo in algos {
        let rate = |m: usize| {
            let label = format!("{algo} M={m}");
            rows.iter()
                .find(|r| r.algo == label && r.build == "current")
                .and_then(|r| r.wall_env_steps_per_s)
        };
        let mut line = format!("| {algo} |");
        for &m in skills {
            let _ = write!(
                line,
                " {} |",
                rate(m).map_or("-".into(), |v| format!("{v:.0}"))
            );
        }
        let share = match (rate(first), rate(last)) {
            (Some(a), Some(b)) if a > 0.0 => format!("{:.0} %", 100.0 * b / a),
            _ => "-".into(),
        };
        let _ = writeln!(md, "{line} {share} |");
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_algorithm_with_skills_runs_at_each_count_and_ppo_once() {
        let algos = vec!["sa".to_owned(), "ppo".to_owned(), "dac".to_owned()];
        let e = entries(&algos, &[4, 16]);
        let labels: Vec<&str> = e.iter().map(|e| e.label.as_str()).collect();
        assert_eq!(labels, ["sa M=4", "sa M=16", "ppo", "dac M=4", "dac M=16"]);
        assert_eq!(e[1].sets(), ["sa.num_skills=16"]);
        assert_eq!(e[4].sets(), ["options.num_options=16"]);
        assert!(e[2].sets().is_empty());
        assert_eq!(entries(&algos, &[]).len(), 3);
        assert_eq!(parse("4, 16,64").unwrap(), [4, 16, 64]);
        for bad in ["", "4,4", "1", "x"] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_scaling_table_gives_each_rate_and_the_share_left_at_the_largest_m() {
        let algos = vec!["sa".to_owned(), "ppo".to_owned()];
        let e = entries(&algos, &[4, 64]);
        let row = |algo: &str, rate: f64| Row {
            algo: algo.into(),
            backend: "flex".into(),
            build: "current".into(),
            runs: 1,
            env_steps: 1.0,
            wall_s: 1.0,
            wall_env_steps_per_s: Some(rate),
            last_sps: rate,
            rollout_s: 0.0,
            update_s: 0.0,
            update_share_pct: None,
            rollout_env_steps_per_s: None,
            update_ms_per_iter: None,
        };
        let md = render(
            &[
                row("sa M=4", 4000.0),
                row("sa M=64", 3000.0),
                row("ppo", 8000.0),
            ],
            &e,
            &[4, 64],
        );
        assert!(
            md.contains("| algo | M=4 | M=64 | M=64 / M=4 |\n|---|---:|---:|---:|\n"),
            "{md}"
        );
        assert!(md.contains("| sa | 4000 | 3000 | 75 % |"), "{md}");
        assert!(!md.contains("| ppo |"), "{md}");
    }
}
