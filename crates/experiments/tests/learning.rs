//! Every algorithm improves clearly within a short budget. SA, PPO, DAC+PPO, AHP+PPO and PPOC on
//! Pendulum-v1: 80k steps with configs/pendulum-fast.toml, the mean return of the last 20
//! episodes must beat the first 20 by at least 250 (random play scores about -1200; in our runs
//! all reach about -700 or better by then, the option baselines -200 to -270). OC, an n-step
//! actor-critic with one gradient step per 4 x 5 steps, is far slower on Pendulum (about -500
//! after 200k); it is checked on rapier/Reacher-v0 instead: 100k steps with its defaults, at
//! least 10 better (random play about -43 per 50-step episode; our run went -59 -> -32).

mod common;

use common::Tmp;
use std::path::Path;
use std::process::Command;

fn returns(dir: &Path) -> Vec<f64> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| l.contains(",charts/episodic_return,"))
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect()
}

fn mean(r: &[f64]) -> f64 {
    r.iter().sum::<f64>() / r.len() as f64
}

/// Train each `(algo, env, steps, extra args)` as its own process, all at once; returns the
/// episode returns of each.
fn train_all(runs: &[(&str, &str, &str, &[&str])]) -> Vec<Vec<f64>> {
    let children: Vec<_> = runs
        .iter()
        .map(|(algo, env, steps, extra)| {
            let out = Tmp::new(&format!("learn-{algo}-{}", env.replace('/', "_")));
            let child = Command::new(env!("CARGO_BIN_EXE_sa"))
                .args([
                    "train", "--algo", algo, "--env", env, "--steps", steps, "--seed", "1",
                ])
                .args(*extra)
                .arg("--out")
                .arg(&*out)
                .env("RAYON_NUM_THREADS", "1")
                .spawn()
                .unwrap();
            (out, child)
        })
        .collect();
    children
        .into_iter()
        .map(|(out, mut child)| {
            assert!(child.wait().unwrap().success());
            returns(&out)
        })
        .collect()
}

#[test]
fn option_baselines_learn() {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/pendulum-fast.toml"
    );
    let fast: &[&str] = &["--config", config];
    let runs = [
        ("dac", "Pendulum-v1", "80000", fast),
        ("ahp", "Pendulum-v1", "80000", fast),
        ("ppoc", "Pendulum-v1", "80000", fast),
        ("oc", "rapier/Reacher-v0", "100000", &[][..]),
    ];
    for ((algo, env, _, _), r) in runs.iter().zip(train_all(&runs)) {
        let (first, last) = (mean(&r[..20]), mean(&r[r.len() - 20..]));
        println!("{algo} on {env}: first 20 episodes {first:.1}, last 20 {last:.1}");
        let needed = if *algo == "oc" { 10.0 } else { 250.0 };
        assert!(
            last > first + needed,
            "{algo} did not learn {env}: {first:.1} -> {last:.1}"
        );
    }
}

#[test]
fn sa_and_ppo_learn_pendulum() {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/pendulum-fast.toml"
    );
    let mut children = Vec::new();
    for algo in ["sa", "ppo"] {
        let out = Tmp::new(&format!("learn-{algo}"));
        let child = Command::new(env!("CARGO_BIN_EXE_sa"))
            .args([
                "train", "--algo", algo, "--steps", "80000", "--seed", "1", "--config", config,
            ])
            .arg("--out")
            .arg(&*out)
            .env("RAYON_NUM_THREADS", "1")
            .spawn()
            .unwrap();
        children.push((algo, out, child));
    }
    for (algo, out, mut child) in children {
        assert!(child.wait().unwrap().success());
        let r = returns(&out);
        let first = r[..20].iter().sum::<f64>() / 20.0;
        let last = r[r.len() - 20..].iter().sum::<f64>() / 20.0;
        println!("{algo}: first 20 episodes {first:.0}, last 20 {last:.0}");
        assert!(
            last > first + 250.0,
            "{algo} did not learn: {first:.0} -> {last:.0}"
        );
    }
}
