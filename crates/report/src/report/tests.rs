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

/// The settings of a grid of SA and PPO, seeds 1 and 2, on `envs` of `suite`.
fn sa_and_ppo(suite: &str, envs: Vec<String>, steps: u64, runs_dir: &Path) -> Settings {
    Settings {
        scale: "test".into(),
        suite: Some(suite.into()),
        algos: vec!["sa".into(), "ppo".into()],
        envs,
        seeds: vec![1, 2],
        steps,
        jobs: None,
        runs_dir: runs_dir.display().to_string(),
        sets: Vec::new(),
    }
}

/// The report of `specs` with no timing, reference curves or paper numbers.
fn untimed_report(settings: &Settings, runs_dir: &Path, specs: &[RunSpec], out: &Path) -> Summary {
    write_report(&Request {
        settings,
        runs_dir,
        runs: specs,
        failed: &[],
        timing: None,
        out_dir: out,
        reference: None,
        paper: &[],
        paper_source: "none".into(),
        skills: &[],
    })
    .unwrap()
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
    // The spread over runs (the paper's variance claims): sa's two runs' sample s.d., none for
    // ppo's single run.
    let sa = &env.algos[0].final_per_run;
    let sd = (sa[0] - sa[1]).abs() / 2f64.sqrt();
    assert!(sd > 0.0);
    let row = |algo: &str| {
        md.lines()
            .find(|l| {
                l.starts_with(&format!("| {algo} |")) || l.starts_with(&format!("| **{algo}** |"))
            })
            .unwrap()
            .to_owned()
    };
    assert!(row("sa").contains(&format!("| {sd:.2} |")), "{}", row("sa"));
    assert!(row("ppo").contains(" ± 0.00 | – |"), "{}", row("ppo"));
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

/// Guards the paper's steps-to-DAC claim in a grid of variants (the `ablation` preset): it is
/// measured against `dac-exact`, DAC+PPO's default form, not `dac-compat`, which sorts first.
#[test]
fn sa_steps_to_dac_use_the_default_forms_of_both_variants() {
    let root = std::env::temp_dir().join(format!("sa-report-variants-{}", std::process::id()));
    let runs_dir = root.join("runs");
    let labelled = |algo: &str, label: &str, seed| RunSpec {
        label: label.into(),
        ..RunSpec::new(algo, "Toy-v0", seed)
    };
    let specs = vec![
        labelled("sa", "paper", 1),
        labelled("dac", "compat", 1),
        labelled("dac", "exact", 1),
    ];
    for (spec, offset) in specs.iter().zip([100.0, -200.0, 50.0]) {
        write_run(&runs_dir, spec, offset);
    }
    let settings = Settings {
        scale: "ablation".into(),
        suite: None,
        algos: vec!["sa".into(), "dac".into()],
        envs: vec!["Toy-v0".into()],
        seeds: vec![1],
        steps: 6000,
        jobs: None,
        runs_dir: runs_dir.display().to_string(),
        sets: vec![],
    };
    let summary = untimed_report(&settings, &runs_dir, &specs, &root);
    let env = &summary.envs[0];
    let of = |name: &str| env.algos.iter().find(|a| a.algo == name).unwrap();
    let (sa, exact) = (of("sa-paper"), of("dac-exact"));
    let expected = stats::steps_to_reach(&sa.curve, exact.final_mean).map(|s| s / exact.final_step);
    assert!(expected.is_some());
    assert_eq!(env.sa_steps_fraction_of_dac, expected);
    let _ = fs::remove_dir_all(&root);
}

/// A transfer run: episodes every 200 steps, returns `before` on task 1 and `after + ep` on task 2.
fn write_transfer_run(runs_dir: &Path, spec: &RunSpec, switch_at: u64, before: f64, after: f64) {
    write_pair_run(
        runs_dir,
        spec,
        "dmc/cheetah-backward",
        switch_at,
        (before, after),
    );
}

/// [`write_transfer_run`] of any pair.
fn write_pair_run(
    runs_dir: &Path,
    spec: &RunSpec,
    then_env: &str,
    switch_at: u64,
    (before, after): (f64, f64),
) {
    let dir = runs_dir.join(spec.name());
    fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from("global_step,metric,value\n");
    for ep in 1..=40u64 {
        let step = ep * 200;
        let value = if step <= switch_at {
            before + ep as f64
        } else {
            after + ep as f64
        };
        csv.push_str(&format!(
            "{step},{},{value}\n",
            sa_run::metrics::EPISODIC_RETURN
        ));
        // The policy diagnostics every 1000 steps: the std falls by 0.01 per 1000 steps, SA's
        // skill entropy is 1.5 - that.
        if step % 1000 == 0 {
            let std = 0.7 - step as f64 * 1e-5;
            csv.push_str(&format!("{step},{},{std}\n", sa_run::metrics::ACTION_STD));
            if spec.algo == "sa" {
                let h = 1.5 - std;
                csv.push_str(&format!("{step},{},{h}\n", sa_run::metrics::SKILL_ENTROPY));
            }
        }
    }
    fs::write(dir.join("metrics.csv"), csv).unwrap();
    fs::write(dir.join("status.json"), r#"{"state":"finished"}"#).unwrap();
    fs::write(
        dir.join("config.toml"),
        format!(
            "algo = \"{}\"\nenv = \"{}\"\nseed = {}\nthen_env = \"{then_env}\"\nswitch_at = {switch_at}\n",
            spec.algo, spec.env, spec.seed
        ),
    )
    .unwrap();
}

#[test]
fn transfer_runs_get_both_tasks_finals_ranks_and_the_authors_numbers() {
    let root = std::env::temp_dir().join(format!("sa-report-transfer-{}", std::process::id()));
    let runs_dir = root.join("runs");
    let switch_at = 4000;
    let specs: Vec<RunSpec> = [("sa", 1), ("sa", 2), ("ppo", 1)]
        .iter()
        .map(|&(algo, seed)| RunSpec::new(algo, "dmc/cheetah-run", seed))
        .collect();
    for spec in &specs {
        // PPO is better on task 1, SA on task 2 (by its seed, so its runs differ).
        let (before, after) = match spec.algo.as_str() {
            "sa" => (100.0, 500.0 + 10.0 * spec.seed as f64),
            _ => (300.0, 50.0),
        };
        write_transfer_run(&runs_dir, spec, switch_at, before, after);
    }
    let settings = sa_and_ppo("dmc", vec!["dmc/cheetah-run".into()], 8000, &runs_dir);
    let summary = untimed_report(&settings, &runs_dir, &specs, &root);
    assert!(
        summary.envs.is_empty(),
        "transfer runs are not reported per env"
    );
    let pair = &summary.transfer[0];
    assert_eq!(
        (pair.env.as_str(), pair.then_env.as_str()),
        ("dmc/cheetah-run", "dmc/cheetah-backward")
    );
    assert_eq!(pair.authors_pair.as_deref(), Some("cheetah-run->backward"));
    let (sa, ppo) = (&pair.algos[0], &pair.algos[1]);
    assert_eq!((sa.algo.as_str(), sa.n_runs), ("sa", 2));
    // Task 1: episodes 1..=20 (steps 200..=4000), the mean of all 20 = before + 10.5.
    assert_eq!(sa.task1.step, 4000.0);
    assert_eq!(sa.task1.per_run, [110.5, 110.5]);
    assert_eq!(ppo.task1.per_run, [310.5]);
    // Task 2: episodes 21..=40 only (none of task 1 in the window), at step 8000.
    assert_eq!(sa.task2.step, 8000.0);
    assert_eq!(sa.task2.per_run, [540.5, 550.5]);
    assert_eq!(ppo.task2.per_run, [80.5]);
    assert_eq!((sa.rank_task2, ppo.rank_task2), (1, 2));
    assert_eq!(pair.sa_rank_task2, Some(1));
    // The authors' numbers from the embedded table: 10 runs of each at 1M and at 2M.
    for a in [sa, ppo] {
        let (t1, t2) = (
            a.task1.authors.as_ref().unwrap(),
            a.task2.authors.as_ref().unwrap(),
        );
        assert_eq!((t1.step, t2.step, t1.n, t2.n), (1e6, 2e6, 10, 10));
    }
    // In the authors' runs SA is above PPO on cheetah-backward.
    assert_eq!(pair.authors_sa_rank_task2, Some(1));
    // The curve holds both tasks' grid points, task 2's after the switch.
    assert!(sa.curve.xs.iter().any(|&x| x <= 4000.0) && sa.curve.xs.iter().any(|&x| x > 4000.0));

    // Each run's diagnostics at the switch (the last logged at or before 4000) beside its
    // task-2 return; PPO has no skill policy.
    let at = &sa.at_switch[1];
    assert_eq!(at.name, specs[1].name());
    assert_eq!(at.action_std_at_switch, Some(0.7 - 4000.0 * 1e-5));
    assert_eq!(at.action_std_at_end, Some(0.7 - 8000.0 * 1e-5));
    assert_eq!(
        at.skill_entropy_at_switch,
        Some(1.5 - (0.7 - 4000.0 * 1e-5))
    );
    assert_eq!(at.task2, Some(550.5));
    assert_eq!(ppo.at_switch[0].skill_entropy_at_switch, None);

    let md = fs::read_to_string(root.join("report.md")).unwrap();
    assert!(md.contains("## Transfer"), "{md}");
    assert!(
        md.contains("| sa | sa__dmc-cheetah-run__s2 | 0.660 | 0.620 | 0.840 | 550.5 |"),
        "{md}"
    );
    assert!(
        md.contains("| ppo | ppo__dmc-cheetah-run__s1 | 0.660 | 0.620 | – | 80.5 |"),
        "{md}"
    );
    assert!(
        md.contains("### dmc/cheetah-run → dmc/cheetah-backward (switch at 4k)"),
        "{md}"
    );
    assert!(
        md.contains(
            "SA's place on task 2: 1 of 2; among the same algorithms in the authors' runs: 1."
        ),
        "{md}"
    );
    assert!(!md.contains("## Results"), "{md}");
    let svg = fs::read_to_string(root.join(&pair.figure_svg)).unwrap();
    assert!(svg.contains("switch") && svg.contains("dmc/cheetah-run -&gt; dmc/cheetah-backward"));
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(root.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        json["transfer"][0]["algos"][0]["task2"]["per_run"][1],
        550.5
    );
    let _ = fs::remove_dir_all(&root);
}

#[test]
fn the_paper_s_two_classes_of_task_get_a_pooled_iqm_each() {
    assert_eq!(
        Horizon::of("rapier/HalfCheetah-v0"),
        Some(Horizon::Infinite)
    );
    assert_eq!(Horizon::of("HumanoidStandup-v5"), Some(Horizon::Infinite));
    assert_eq!(Horizon::of("Humanoid-v5"), Some(Horizon::Finite));
    assert_eq!(
        Horizon::of("InvertedDoublePendulum-v5"),
        Some(Horizon::Finite)
    );
    assert_eq!(Horizon::of("Pendulum-v1"), None);
    assert_eq!(Horizon::of("dmc/cheetah-run"), None);

    let root = std::env::temp_dir().join(format!("sa-report-horizon-{}", std::process::id()));
    let runs_dir = root.join("runs");
    let envs = ["HalfCheetah-v5", "Swimmer-v5", "Hopper-v5"];
    let mut specs = Vec::new();
    for env in envs {
        for (algo, seed) in [("sa", 1), ("sa", 2), ("ppo", 1), ("ppo", 2)] {
            let spec = RunSpec::new(algo, env, seed);
            // SA ahead on the infinite-horizon tasks, PPO on the finite-horizon one.
            let ahead = (algo == "sa") == (Horizon::of(env) == Some(Horizon::Infinite));
            write_run(&runs_dir, &spec, if ahead { 100.0 } else { 0.0 });
            specs.push(spec);
        }
    }
    let settings = sa_and_ppo(
        "mujoco",
        envs.iter().map(|e| e.to_string()).collect(),
        6000,
        &runs_dir,
    );
    let summary = untimed_report(&settings, &runs_dir, &specs, &root);
    let [inf, fin] = &summary.horizon_iqm[..] else {
        panic!("{:?}", summary.horizon_iqm)
    };
    assert_eq!(
        (inf.horizon, fin.horizon),
        (Horizon::Infinite, Horizon::Finite)
    );
    assert_eq!(inf.envs, ["HalfCheetah-v5", "Swimmer-v5"]);
    assert_eq!(fin.envs, ["Hopper-v5"]);
    let est = |h: &HorizonIqm, algo: &str| {
        let a = h.algos.iter().find(|a| a.algo == algo).unwrap();
        (a.n_envs, a.iqm.estimate)
    };
    assert!(est(inf, "sa").1 > est(inf, "ppo").1 && est(inf, "sa").0 == 2);
    assert!(est(fin, "ppo").1 > est(fin, "sa").1 && est(fin, "ppo").0 == 1);
    let md = fs::read_to_string(root.join("report.md")).unwrap();
    assert!(
        md.contains("### The same over the infinite-horizon tasks (HalfCheetah-v5, Swimmer-v5)"),
        "{md}"
    );
    assert!(
        md.contains("### The same over the finite-horizon tasks (Hopper-v5)"),
        "{md}"
    );
    let _ = fs::remove_dir_all(&root);
}

#[test]
fn transfer_pairs_get_a_pooled_normalised_iqm_on_task_2() {
    let root = std::env::temp_dir().join(format!("sa-report-pooled-{}", std::process::id()));
    let runs_dir = root.join("runs");
    let pairs = [
        ("dmc/cheetah-run", "dmc/cheetah-backward"),
        ("dmc/cartpole-balance", "dmc/cartpole-balance_sparse"),
    ];
    let mut specs = Vec::new();
    for (env, then_env) in pairs {
        for (algo, seed) in [("sa", 1), ("sa", 2), ("ppo", 1), ("ppo", 2)] {
            let spec = RunSpec::new(algo, env, seed);
            // SA ahead on task 2 of both pairs, by more on the cheetah's.
            let after = match (algo, env) {
                ("sa", "dmc/cheetah-run") => 600.0,
                ("sa", _) => 300.0,
                _ => 100.0,
            } + seed as f64;
            write_pair_run(&runs_dir, &spec, then_env, 4000, (200.0, after));
            specs.push(spec);
        }
    }
    let settings = sa_and_ppo(
        "dmc",
        pairs.iter().map(|p| p.0.to_string()).collect(),
        8000,
        &runs_dir,
    );
    let summary = untimed_report(&settings, &runs_dir, &specs, &root);
    assert_eq!(summary.transfer.len(), 2);
    let [sa, ppo] = &summary.transfer_iqm[..] else {
        panic!("{:?}", summary.transfer_iqm)
    };
    assert_eq!((sa.algo.as_str(), sa.n_envs, ppo.n_envs), ("sa", 2, 2));
    // Normalised per pair: SA's runs are the best on both (near 1), PPO's the worst (near 0),
    // whatever the pairs' scales.
    assert!(
        sa.iqm.estimate > 0.9 && ppo.iqm.estimate < 0.1,
        "{sa:?} {ppo:?}"
    );
    let md = fs::read_to_string(root.join("report.md")).unwrap();
    assert!(md.contains("### All pairs together: task 2"), "{md}");
    let _ = fs::remove_dir_all(&root);
}

#[test]
fn sa_is_set_against_every_form_of_dac_and_against_ahp() {
    let root = std::env::temp_dir().join(format!("sa-report-ratios-{}", std::process::id()));
    let runs_dir = root.join("runs");
    let labelled = |algo: &str, label: &str| RunSpec {
        label: label.into(),
        ..RunSpec::new(algo, "HumanoidStandup-v5", 1)
    };
    let specs = vec![
        labelled("sa", "paper"),
        labelled("dac", "compat"),
        labelled("dac", "exact"),
        labelled("ahp", ""),
    ];
    // Positive returns (a ratio of returns means something only then): SA far ahead.
    for (spec, offset) in specs.iter().zip([3000.0, 1500.0, 1800.0, 1700.0]) {
        write_run(&runs_dir, spec, offset);
    }
    let mut settings = sa_and_ppo("mujoco", vec!["HumanoidStandup-v5".into()], 6000, &runs_dir);
    settings.algos = vec!["sa".into(), "dac".into(), "ahp".into()];
    settings.seeds = vec![1];
    let summary = untimed_report(&settings, &runs_dir, &specs, &root);
    let env = &summary.envs[0];
    let of = |name: &str| env.algos.iter().find(|a| a.algo == name).unwrap();
    let sa = of("sa-paper");
    let ratio = |name: &str| sa.final_mean / of(name).final_mean;
    let mut got: Vec<(&str, f64)> = env.sa_over.iter().map(|(a, r)| (a.as_str(), *r)).collect();
    got.sort_by(|a, b| a.0.cmp(b.0));
    assert_eq!(
        got,
        [
            ("ahp", ratio("ahp")),
            ("dac-compat", ratio("dac-compat")),
            ("dac-exact", ratio("dac-exact"))
        ]
    );
    let ahp = of("ahp");
    let expected = stats::steps_to_reach(&sa.curve, ahp.final_mean).map(|s| s / ahp.final_step);
    assert!(expected.is_some());
    assert_eq!(env.sa_steps_fraction_of_ahp, expected);
    let md = fs::read_to_string(root.join("report.md")).unwrap();
    assert!(md.contains("SA reaches AHP+PPO's final return in"), "{md}");
    assert!(
        md.contains(&format!("{:.2}x dac-exact's", ratio("dac-exact"))),
        "{md}"
    );
    let _ = fs::remove_dir_all(&root);
}
