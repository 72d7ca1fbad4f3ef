//! The report from synthetic runs.

use super::*;

fn write_run(runs_dir: &Path, spec: &RunSpec, offset: f64) {
    let dir = runs_dir.join(spec.name());
    fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from("global_step,metric,value\n");
    for ep in 1..=30u64 {
        let step = ep * 200 + spec.seed * 7;
        csv.push_str(&format!("{step},losses/value_loss,0.5\n"));
        csv.push_str(&format!(
            "{step},{},{}\n",
            sa_run::metrics::EPISODIC_RETURN,
            -1000.0 + offset + 10.0 * ep as f64 + spec.seed as f64
        ));
    }
    fs::write(dir.join("metrics.csv"), csv).unwrap();
    fs::write(dir.join("status.json"), r#"{"state":"finished"}"#).unwrap();
}

#[test]
fn report_from_synthetic_runs() {
    let root = std::env::temp_dir().join(format!(
        "sa-report-test-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    ));
    let runs_dir = root.join("runs");
    let specs: Vec<RunSpec> = [("sa", 1), ("sa", 2), ("ppo", 1)]
        .iter()
        .map(|&(algo, seed)| RunSpec::new(algo, "Toy-v0", seed))
        .collect();
    for spec in &specs {
        write_run(&runs_dir, spec, if spec.algo == "sa" { 100.0 } else { 0.0 });
    }
    let settings = Settings {
        scale: "test".into(),
        suite: Some("rapier".into()),
        algos: vec!["sa".into(), "ppo".into()],
        envs: vec!["Toy-v0".into()],
        seeds: vec![1, 2],
        steps: 6000,
        jobs: Some(2),
        runs_dir: runs_dir.display().to_string(),
        sets: vec!["ppo.gamma=0.9".into()],
    };
    let summary = write_report(&Request {
        settings: &settings,
        runs_dir: &runs_dir,
        runs: &specs,
        failed: &[],
        timing: Some(Timing {
            wall_time_s: 2.0,
            env_steps: 18000,
            invocations: 1,
        }),
        out_dir: &root,
        reference: None,
        paper: &[],
        paper_source: "none".into(),
        skills: &[],
    })
    .unwrap();

    let env = &summary.envs[0];
    assert_eq!(env.best_algo.as_deref(), Some("sa"));
    assert_eq!(env.algos[0].algo, "sa");
    assert_eq!(env.algos[0].n_runs, 2);
    assert_eq!(env.algos[1].n_runs, 1);
    assert_eq!(env.algos[1].final_stderr, 0.0);
    assert!(env.algos[0].final_stderr > 0.0);
    assert_eq!(summary.env_steps_per_s, Some(9000.0));

    let md = fs::read_to_string(root.join("report.md")).unwrap();
    assert!(md.contains("Winner: **sa**"));
    assert!(md.contains("IQM [95% CI]"));
    // sa's best baseline is ppo (final about -1000 + 30*10 + 1 = -699): sa starts above it.
    assert!(env.algos[0].steps_to_best_baseline.is_some());
    assert_eq!(
        env.best_baseline.as_ref().map(|b| b.0.as_str()),
        Some("ppo")
    );
    assert_eq!(env.algos[0].final_per_run.len(), 2);
    assert!(md.contains("figures/Toy-v0.png"));
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(root.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["envs"][0]["best_algo"], "sa");
    let png = fs::read(root.join("figures/Toy-v0.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    let svg = fs::read_to_string(root.join("figures/Toy-v0.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("Toy-v0"));
    let _ = fs::remove_dir_all(&root);
}
