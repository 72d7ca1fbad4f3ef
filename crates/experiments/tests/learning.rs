//! SA and PPO each improve Pendulum-v1 clearly: 80k steps with configs/pendulum-fast.toml,
//! the mean return of the last 20 episodes must beat the first 20 by at least 250 (random
//! play scores about -1200; in our runs both reach about -700 or better by then).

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

#[test]
fn sa_and_ppo_learn_pendulum() {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/pendulum-fast.toml"
    );
    let mut children = Vec::new();
    for algo in ["sa", "ppo"] {
        let out = std::env::temp_dir().join(format!("sa-learn-{}-{algo}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let child = Command::new(env!("CARGO_BIN_EXE_sa"))
            .args([
                "train", "--algo", algo, "--steps", "80000", "--seed", "1", "--config", config,
            ])
            .arg("--out")
            .arg(&out)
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
