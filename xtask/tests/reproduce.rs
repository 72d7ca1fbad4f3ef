//! `cargo xtask reproduce-paper` end to end: real `sa train` processes, real files.
//!
//! The training binary is the `sa` that `cargo test --workspace` builds next to this test
//! (sa-experiments' integration tests need it).

mod common;

use common::{json, read, sa_bin, text, tmp, xtask};

#[test]
fn smoke_grid_writes_a_report_with_every_algorithm() {
    let out = tmp("smoke");
    let o = xtask()
        .args([
            "reproduce-paper",
            "--scale",
            "smoke",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(&out)
        .arg("--sa-bin")
        .arg(sa_bin())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));

    let algos = ["sa", "ppo", "dac", "ahp", "ppoc", "oc"];
    let envs = ["rapier/HalfCheetah-v0", "rapier/Reacher-v0"];
    let manifest = json(&out.join("manifest.json"));
    let runs = manifest["runs"].as_array().unwrap();
    assert_eq!(runs.len(), algos.len() * envs.len() * 2);
    assert!(runs.iter().all(|r| r["state"] == "finished"), "{manifest}");

    let summary = json(&out.join("summary.json"));
    let md = read(&out.join("report.md"));
    for (i, env) in envs.iter().enumerate() {
        let e = &summary["envs"][i];
        assert_eq!(e["env"], *env);
        let names: Vec<&str> = e["algos"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["algo"].as_str().unwrap())
            .collect();
        assert_eq!(names, algos, "{env}");
        for a in e["algos"].as_array().unwrap() {
            assert_eq!(a["n_runs"], 2);
            assert!(a["final_mean"].as_f64().unwrap().is_finite());
            let iqm = &a["final_iqm"];
            assert!(iqm["low"].as_f64().unwrap() <= iqm["high"].as_f64().unwrap());
            assert!(
                a["paper_1m"]["mean"].as_f64().is_some(),
                "{env}: paper number"
            );
        }
        assert!(algos.contains(&e["best_algo"].as_str().unwrap()));
        let stem = env.replace('/', "-");
        for ext in ["png", "svg"] {
            let fig = out.join(format!("figures/{stem}.{ext}"));
            assert!(
                std::fs::metadata(&fig).unwrap().len() > 1000,
                "{}",
                fig.display()
            );
            for name in ["timelines", "w_s", "durations"] {
                let f = out.join(format!("skills/{stem}/{name}.{ext}"));
                assert!(f.is_file(), "{}", f.display());
            }
        }
        assert!(out.join(format!("skills/{stem}/skills.json")).is_file());
        // Every algorithm has a row in the env's table.
        let section = md.split(&format!("### {env}\n")).nth(1).unwrap();
        for a in algos {
            assert!(
                section.contains(&format!("| {a} |")) || section.contains(&format!("| **{a}** |")),
                "{env}: no row for {a}"
            );
        }
    }
    for needle in [
        "IQM [95% CI]",
        "Winner: **",
        "paper, 1M (gym v2)",
        "## All environments together",
        "## Skill analysis",
        "env-steps/s",
        "CPU:",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn ablation_variants_train_with_their_own_settings_report_as_groups_and_resume() {
    let out = tmp("ablation");
    let grid = || {
        let mut cmd = xtask();
        cmd.args([
            "reproduce-paper",
            "--scale",
            "ablation",
            "--suite",
            "rapier",
            "--envs",
            "rapier/Swimmer-v0",
            "--algos",
            "sa,dac",
            "--seeds",
            "1",
            "--steps",
            "8192",
            "--jobs",
            "2",
            "--no-skill-analysis",
            "--out",
        ])
        .arg(&out)
        .arg("--sa-bin")
        .arg(sa_bin());
        cmd
    };
    let o = grid().output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let groups = [
        "sa-paper",
        "sa-released",
        "sa-detach_context",
        "sa-state_dependent_std",
        "sa-two_phase",
        "sa-two_tokens",
        "sa-transformer",
        "sa-vector_critic",
        "sa-start_ffn",
        "sa-num_envs4",
        "dac-exact",
        "dac-compat",
        "dac-compat_row0_bug",
    ];
    let summary = json(&out.join("summary.json"));
    let names: Vec<&str> = summary["envs"][0]["algos"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["algo"].as_str().unwrap())
        .collect();
    assert_eq!(names, groups);
    // Each run was trained with its variant's settings, and records its label.
    let config = |group: &str| -> toml::Table {
        let dir = out.join(format!("runs/{group}__rapier-Swimmer-v0__s1"));
        toml::from_str(&read(&dir.join("config.toml"))).unwrap()
    };
    let sa = |group: &str, key: &str| config(group)["sa"][key].clone();
    assert_eq!(config("sa-two_phase")["label"].as_str(), Some("two_phase"));
    assert_eq!(sa("sa-two_phase", "update").as_str(), Some("two_phase"));
    assert_eq!(sa("sa-paper", "update").as_str(), Some("joint"));
    assert_eq!(sa("sa-start_ffn", "episode_start").as_str(), Some("ffn"));
    assert_eq!(
        config("sa-num_envs4")["ppo"]["num_envs"].as_integer(),
        Some(4)
    );
    for (key, value) in [
        ("detach_context", "true"),
        ("query", "two_tokens"),
        ("attention_block", "transformer"),
        ("critic_head", "vector"),
    ] {
        assert_eq!(sa("sa-released", key).to_string().trim_matches('"'), value);
    }
    assert_eq!(
        config("dac-compat")["options"]["dac_compat"].as_bool(),
        Some(true)
    );
    assert_eq!(
        config("dac-exact")["options"]["dac_compat"].as_bool(),
        Some(false)
    );
    let bug = &config("dac-compat_row0_bug")["options"];
    assert_eq!(
        (
            bug["dac_compat"].as_bool(),
            bug["dac_pi_hat_row0_bug"].as_bool()
        ),
        (Some(true), Some(true))
    );
    let md = read(&out.join("report.md"));
    assert!(md.contains("| sa-released |") || md.contains("| **sa-released** |"));
    // Run again: every run is finished with the settings it was started with.
    let o = grid().output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("13 finished (13 already before)"),
        "{}",
        text(&o)
    );
}

#[test]
fn calibration_measures_each_algorithm_and_the_dry_run_orders_and_estimates_the_grid() {
    let root = tmp("calibrate");
    let o = xtask()
        .args([
            "reproduce-paper",
            "--scale",
            "smoke",
            "--algos",
            "ppo,sa",
            "--envs",
            "rapier/Reacher-v0",
            "--seeds",
            "2",
            "--steps",
            "1e6",
            "--jobs",
            "2",
            "--calibrate",
            "--dry-run",
            "--out",
        ])
        .arg(root.join("grid"))
        .arg("--sa-bin")
        .arg(sa_bin())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    // One short run per algorithm, beside the grid's directory.
    for algo in ["ppo", "sa"] {
        let run = root.join(format!(
            "calibration-rapier/runs/{algo}__rapier-Reacher-v0__s1"
        ));
        assert!(run.join("metrics.csv").is_file(), "{}", run.display());
    }
    // Every run has an estimate; SA (the slower) comes first, though listed second.
    let lines: Vec<&str> = out
        .lines()
        .filter(|l| l.contains("env steps to go"))
        .collect();
    assert_eq!(lines.len(), 4, "{out}");
    assert!(lines.iter().all(|l| l.contains("env-steps/s")), "{out}");
    assert!(
        lines[0].starts_with("sa__") && lines[1].starts_with("sa__"),
        "{out}"
    );
    assert!(out.contains("estimated wall time here: "), "{out}");
    assert!(!root.join("grid/runs/sa__rapier-Reacher-v0__s1").exists());
}

#[test]
fn transfer_smoke_switches_task_in_every_run_on_rapier_and_on_dmc() {
    for (suite, algos, steps, pairs) in [
        (
            "rapier",
            "sa,ppo",
            "8192",
            vec![("rapier/HalfCheetah-v0", "rapier/HalfCheetahBackward-v0")],
        ),
        (
            "dmc",
            "sa",
            "4096",
            vec![
                ("dmc/cartpole-balance", "dmc/cartpole-balance_sparse"),
                ("dmc/cheetah-run", "dmc/cheetah-backward"),
            ],
        ),
    ] {
        let out = tmp(&format!("transfer-{suite}"));
        let o = xtask()
            .args([
                "reproduce-paper",
                "--scale",
                "transfer-smoke",
                "--suite",
                suite,
            ])
            .args([
                "--algos", algos, "--seeds", "1", "--steps", steps, "--jobs", "2",
            ])
            // The rapier pair's SA run gets its skill analysis, on the task it ended on.
            .args((suite == "dmc").then_some("--no-skill-analysis"))
            .args(["--reference", "paper", "--out"])
            .arg(&out)
            .arg("--sa-bin")
            .arg(sa_bin())
            .output()
            .unwrap();
        assert!(o.status.success(), "{suite}: {}", text(&o));
        // The report's transfer section: one pair per first task, none reported per env.
        let summary: serde_json::Value =
            serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
        assert_eq!(summary["envs"].as_array().map(Vec::len), Some(0), "{suite}");
        let reported = summary["transfer"].as_array().unwrap();
        assert_eq!(reported.len(), pairs.len(), "{suite}");
        let md = read(&out.join("report.md"));
        assert!(md.contains("## Transfer (paper §4.4, Figure 5)"), "{md}");
        for (pair, (first, second)) in reported.iter().zip(&pairs) {
            assert_eq!(pair["env"].as_str(), Some(*first));
            assert_eq!(pair["then_env"].as_str(), Some(*second));
            assert!(out.join(pair["figure_png"].as_str().unwrap()).is_file());
            // The authors ran the DMC pairs, not the rapier one.
            let sa = &pair["algos"][0];
            assert_eq!(sa["algo"], "sa");
            assert_eq!(
                sa["task2"]["authors"]["n"].is_u64(),
                suite == "dmc",
                "{pair}"
            );
        }
        // `--reference paper` is the authors' transfer file for a grid that switches tasks
        // (their curves start at 10k steps: nothing to draw beside these short runs).
        assert_eq!(
            summary["reference_curves"].as_str(),
            Some("crates/report/data/reference/sa_paper_transfer_curves.csv.gz")
        );
        for algo in algos.split(',') {
            for (first, second) in &pairs {
                let dir = out.join(format!("runs/{algo}__{}__s1", first.replace('/', "-")));
                let config: toml::Table = toml::from_str(&read(&dir.join("config.toml"))).unwrap();
                assert_eq!(config["then_env"].as_str(), Some(*second));
                let half: i64 = steps.parse::<i64>().unwrap() / 2;
                assert_eq!(config["switch_at"].as_integer(), Some(half));
                let metrics = read(&dir.join("metrics.csv"));
                for task in [0, 1] {
                    let row = format!(",charts/episodic_task,{task}");
                    // The DMC episodes are 1000 steps: the short cheetah run sees both tasks too.
                    assert!(
                        metrics.contains(&row),
                        "{}: no episode of task {task}",
                        dir.display()
                    );
                }
            }
        }
        assert!(out.join("report.md").is_file());
        if suite == "rapier" {
            let skills = out.join("skills/rapier-HalfCheetahBackward-v0/skills.json");
            assert!(skills.is_file(), "{}", skills.display());
            assert!(!out.join("skills/rapier-HalfCheetah-v0").exists());
        }
    }
}

#[test]
fn bad_arguments_are_refused_with_a_clear_message() {
    let cases: [(&[&str], &str); 6] = [
        (&["reproduce-paper", "--scale", "huge"], "available scales"),
        (
            &[
                "reproduce-paper",
                "--scale",
                "transfer-ablation",
                "--suite",
                "mujoco",
            ],
            "no runs on the mujoco suite; it runs on --suite rapier or --suite dmc",
        ),
        (
            &[
                "reproduce-paper",
                "--scale",
                "transfer-ablation",
                "--suite",
                "dmc",
                "--envs",
                "dmc/walker-walk",
            ],
            "dmc/walker-walk has no second task in it; give --envs from its pairs: dmc/cheetah-run -> dmc/cheetah-backward",
        ),
        (&["reproduce-paper", "--suite", "gazebo"], "rapier"),
        (
            &["reproduce-paper", "--seeds", "0"],
            "--seeds must be at least 1",
        ),
        (
            &[
                "analyze",
                "--checkpoint",
                "/nonexistent/latest.ckpt",
                "--out",
                "/tmp/x",
            ],
            "no checkpoint",
        ),
    ];
    for (args, needle) in cases {
        let o = xtask()
            .args(args)
            .arg("--sa-bin")
            .arg(sa_bin())
            .output()
            .unwrap();
        let t = text(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(t.contains(needle), "{args:?}: {needle:?} not in {t}");
    }
    let bad_ref = tmp("bad-ref");
    std::fs::create_dir_all(&bad_ref).unwrap();
    let csv = bad_ref.join("ref.csv");
    std::fs::write(&csv, "env,algo\nx,y\n").unwrap();
    let o = xtask()
        .args(["plot", "--runs"])
        .arg(&bad_ref)
        .arg("--out")
        .arg(&bad_ref)
        .arg("--reference")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("return_last20_mean"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&bad_ref);
}

/// Another preset into an existing grid's --out would replace that grid's report: refused
/// before anything runs, naming --add-to-grid, which then trains beside it.
#[test]
fn another_grid_into_an_existing_out_is_refused_unless_added() {
    let out = tmp("two-grids");
    let grid = |scale: &str, env: &str, extra: &[&str]| {
        xtask()
            .args([
                "reproduce-paper",
                "--scale",
                scale,
                "--algos",
                "ppo",
                "--envs",
                env,
            ])
            .args([
                "--seeds",
                "1",
                "--steps",
                "2048",
                "--jobs",
                "1",
                "--no-skill-analysis",
            ])
            .args(extra)
            .arg("--out")
            .arg(&out)
            .arg("--sa-bin")
            .arg(sa_bin())
            .output()
            .unwrap()
    };
    let o = grid("smoke", "rapier/Reacher-v0", &[]);
    assert!(o.status.success(), "{}", text(&o));
    let report = read(&out.join("report.md"));
    let o = grid("pendulum", "Pendulum-v1", &[]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains("holds the grid of --scale smoke (1 runs), and this is --scale pendulum")
            && t.contains("--add-to-grid"),
        "{t}"
    );
    assert_eq!(
        read(&out.join("report.md")),
        report,
        "the report was touched"
    );
    assert!(!out.join("runs/ppo__Pendulum-v1__s1").exists());
    // The same preset with fewer runs is refused too; with more, it continues the grid.
    let o = grid("smoke", "rapier/HalfCheetah-v0", &[]);
    assert!(
        text(&o).contains("1 of its runs are not in this one"),
        "{}",
        text(&o)
    );
    let o = grid("pendulum", "Pendulum-v1", &["--add-to-grid"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("runs/ppo__Pendulum-v1__s1/status.json").is_file());
    assert!(
        out.join("runs/ppo__rapier-Reacher-v0__s1/status.json")
            .is_file()
    );
    // A run directory named as `sa train` names one by default is named by `plot`, with where
    // it would be read.
    let hand = out.join("runs/ppo-rapier-Reacher-v0-s1");
    std::fs::create_dir_all(&hand).unwrap();
    for f in ["config.toml", "metrics.csv", "status.json"] {
        std::fs::copy(
            out.join("runs/ppo__rapier-Reacher-v0__s1").join(f),
            hand.join(f),
        )
        .unwrap();
    }
    let o = xtask()
        .args(["plot", "--runs"])
        .arg(out.join("runs"))
        .arg("--out")
        .arg(out.join("plot"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("ppo-rapier-Reacher-v0-s1 is skipped")
            && text(&o).contains("says ppo on rapier/Reacher-v0 seed 1"),
        "{}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(&out);
}
