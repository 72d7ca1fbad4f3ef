//! `cargo xtask bench --skills 4,16,64`: every algorithm with skills or options timed at each
//! count M (the paper's scalability claim: SA's cost barely grows with M, the option baselines'
//! grows with it), and the table of each one's env-steps/s against its smallest M.

use std::fmt::Write as _;

use anyhow::{Result, bail};

use super::{Row, RunResult, aggregate, ratio};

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

/// The scaling table: per algorithm with skills and per build (the current one, then
/// `--baseline-bin`'s), its env-steps/s (wall) at each M on the first backend, the share of its
/// rate at the smallest M that remains at the largest (of the means over the repeats), and
/// that share per repeat with its median. The share of the means weighs a slow repeat more;
/// the per-repeat shares show the spread, and their median is not moved by one odd repeat.
pub fn render(rows: &[Row], results: &[RunResult], entries: &[Entry], skills: &[usize]) -> String {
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
    let _ = write!(
        header,
        " M={last} / M={first} | M={last} / M={first} per repeat | median of the repeats |"
    );
    rule.push_str("---:|---|---:|");
    let _ = writeln!(md, "{header}\n{rule}");
    let mut algos: Vec<&str> = Vec::new();
    for e in entries.iter().filter(|e| e.skills.is_some()) {
        if !algos.contains(&e.algo.as_str()) {
            algos.push(&e.algo);
        }
    }
    let Some(backend) = rows.first().map(|r| r.backend.as_str()) else {
        return md;
    };
    for algo in algos {
        for build in ["current", "baseline"] {
            let label = |m: usize| format!("{algo} M={m}");
            let row = |m: usize| {
                rows.iter()
                    .find(|r| r.algo == label(m) && r.build == build && r.backend == backend)
            };
            if row(first).is_none() {
                continue;
            }
            let rate = |m: usize| row(m).and_then(|r| r.wall_env_steps_per_s);
            let name = if build == "current" {
                algo.to_owned()
            } else {
                format!("{algo} (baseline)")
            };
            let mut line = format!("| {name} |");
            for &m in skills {
                let _ = write!(
                    line,
                    " {} |",
                    rate(m).map_or("-".into(), |v| format!("{v:.0}"))
                );
            }
            // `b / a`: the share of the rate at the smallest M left at the largest.
            let share = |a: Option<f64>, b: Option<f64>| a.zip(b).and_then(|(a, b)| ratio(b, a));
            let pct = |v: Option<f64>| v.map_or("-".into(), |v| format!("{:.0} %", 100.0 * v));
            let mut repeats: Vec<u32> = results.iter().map(|r| r.repeat).collect();
            repeats.sort_unstable();
            repeats.dedup();
            let per_repeat: Vec<f64> = repeats
                .iter()
                .filter_map(|&repeat| {
                    let runs: Vec<RunResult> = results
                        .iter()
                        .filter(|r| r.repeat == repeat)
                        .cloned()
                        .collect();
                    let rate = |m: usize| {
                        aggregate(&label(m), backend, build, &runs)
                            .and_then(|r| r.wall_env_steps_per_s)
                    };
                    share(rate(first), rate(last))
                })
                .collect();
            let listed: Vec<String> = per_repeat.iter().map(|v| pct(Some(*v))).collect();
            let _ = writeln!(
                md,
                "{line} {} | {} | {} |",
                pct(share(rate(first), rate(last))),
                if listed.is_empty() {
                    "-".into()
                } else {
                    listed.join(", ")
                },
                pct(median(&per_repeat))
            );
        }
    }
    let _ = writeln!(
        md,
        "\nM={last} / M={first}: the share of the mean rate at M={first} left at M={last}; per repeat, \
         the same share of each repeat's two runs (a repeat missing a run is left out), and the \
         median of those. The share of the means weighs a slow repeat more."
    );
    md
}

/// The median of `values` (the mean of the middle two for an even count); `None` if empty.
fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
    }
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
    fn the_scaling_table_gives_each_builds_rates_and_the_share_per_repeat() {
        let algos = vec!["sa".to_owned(), "ppo".to_owned()];
        let e = entries(&algos, &[4, 64]);
        // (label, build, repeat, wall seconds of 1000 env steps)
        let runs = [
            ("sa M=4", "current", 1, 0.25),
            ("sa M=64", "current", 1, 1.0 / 3.0),
            ("sa M=4", "current", 2, 0.5), // a slow repeat: the machine drifted
            ("sa M=64", "current", 2, 0.5),
            ("sa M=4", "current", 3, 0.25),
            ("sa M=64", "current", 3, 0.3125),
            ("sa M=4", "baseline", 1, 0.25),
            ("sa M=64", "baseline", 1, 0.5),
            ("ppo", "current", 1, 0.125),
        ];
        let results: Vec<RunResult> = runs
            .iter()
            .map(|&(algo, build, repeat, wall_s)| RunResult {
                algo: algo.into(),
                backend: "flex".into(),
                build: build.into(),
                repeat,
                run_dir: String::new(),
                wall_s,
                perf: super::super::Perf {
                    env_steps: 1000,
                    iterations: 1,
                    rollout_s: 0.0,
                    update_s: 0.0,
                    last_sps: 0.0,
                },
            })
            .collect();
        let row = |algo: &str, build: &str| {
            let mine: Vec<RunResult> = results
                .iter()
                .filter(|r| r.algo == algo && r.build == build)
                .cloned()
                .collect();
            super::super::aggregate(algo, "flex", build, &mine).expect("a row")
        };
        let rows = [
            row("sa M=4", "current"),
            row("sa M=64", "current"),
            row("sa M=4", "baseline"),
            row("sa M=64", "baseline"),
            row("ppo", "current"),
        ];
        let md = render(&rows, &results, &e, &[4, 64]);
        assert!(
            md.contains(
                "| algo | M=4 | M=64 | M=64 / M=4 | M=64 / M=4 per repeat | median of the repeats |\n|---|---:|---:|---:|---|---:|\n"
            ),
            "{md}"
        );
        // Means: 3000 / 1.0 s and 3000 / 1.1458 s; per repeat 75 %, 100 %, 80 %.
        assert!(
            md.contains("| sa | 3000 | 2618 | 87 % | 75 %, 100 %, 80 % | 80 % |"),
            "{md}"
        );
        assert!(
            md.contains("| sa (baseline) | 4000 | 2000 | 50 % | 50 % | 50 % |"),
            "{md}"
        );
        assert!(!md.contains("| ppo"), "{md}");
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }
}
