//! The `sa` command end to end: real training on real files.

mod common;

use common::{Tmp, deterministic_metrics, sa, stderr};
use std::path::Path;
use std::process::Output;

/// A run directory removed when the test ends.
fn tmp(name: &str) -> Tmp {
    Tmp::new(&format!("cli-{name}"))
}

const SMALL: [&str; 6] = [
    "--set",
    "ppo.rollout_length=256",
    "--set",
    "ppo.epochs=2",
    "--set",
    "checkpoint_every=1",
];

fn train(algo: &str, steps: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "train", "--algo", algo, "--steps", steps, "--seed", "3", "--out",
    ];
    let out = out.to_str().unwrap();
    args.push(out);
    args.extend(SMALL);
    args.extend(extra);
    sa(&args)
}

#[test]
fn same_seed_and_config_give_identical_metrics_files() {
    for algo in ["sa", "ppo"] {
        let (a, b) = (tmp(&format!("det-a-{algo}")), tmp(&format!("det-b-{algo}")));
        assert!(train(algo, "1024", &a, &[]).status.success());
        assert!(train(algo, "1024", &b, &[]).status.success());
        let (ma, mb) = (deterministic_metrics(&a), deterministic_metrics(&b));
        assert!(ma.contains("charts/episodic_return") && ma.contains("losses/approx_kl"));
        assert_eq!(ma, mb, "{algo}: metrics differ between two identical runs");
        let other = tmp(&format!("det-c-{algo}"));
        assert!(
            train(algo, "1024", &other, &["--set", "seed=4"])
                .status
                .success()
        );
        assert_ne!(ma, deterministic_metrics(&other));
    }
}

#[test]
fn resume_gives_the_same_result_as_an_uninterrupted_run() {
    for (algo, backend) in [("sa", "flex"), ("ppo", "flex"), ("sa", "ndarray")] {
        let full = tmp(&format!("full-{algo}-{backend}"));
        let part = tmp(&format!("part-{algo}-{backend}"));
        let b = ["--backend", backend];
        assert!(train(algo, "1536", &full, &b).status.success());
        // 768 steps = 3 rollouts of 256: stop in the middle of an episode (200 steps each).
        assert!(train(algo, "768", &part, &b).status.success());
        let o = train(algo, "1536", &part, &[&b[..], &["--resume"]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(
            deterministic_metrics(&full),
            deterministic_metrics(&part),
            "{algo}/{backend}: resumed run differs"
        );
        let ck = std::fs::read(full.join("checkpoints/latest.ckpt")).unwrap();
        let ck2 = std::fs::read(part.join("checkpoints/latest.ckpt")).unwrap();
        assert_eq!(ck.len(), ck2.len());
        let status = std::fs::read_to_string(part.join("status.json")).unwrap();
        assert!(status.contains("\"finished\""));
    }
}

#[test]
fn bad_inputs_are_refused_with_a_message_that_names_the_fix() {
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (
            vec!["train", "--env", "Pendulum-v0"],
            &["Pendulum-v1", "unknown env"],
        ),
        (
            vec!["train", "--algo", "dqn"],
            &["'dqn' for '--algo", "sa, ppo, dac, ahp, ppoc, oc"],
        ),
        (
            vec!["train", "--set", "ppo.lrr=0.1"],
            &["ppo.lrr", "did you mean `ppo.lr`"],
        ),
        (
            vec!["train", "--set", "ppo.minibatch_size=5000"],
            &["minibatch_size", "larger than the rollout"],
        ),
        (
            vec!["train", "--set", "sa.num_skills=0"],
            &["num_skills", "at least one skill"],
        ),
        (
            vec!["train", "--set", "ppo.lr=-0.001"],
            &["ppo.lr", "must be in (0, 1]"],
        ),
        (
            vec!["train", "--set", "ppo.epochs=ten"],
            &["`ppo.epochs`", "expected a whole number", "\"ten\""],
        ),
        // A choice that is not one names its key and the choices.
        (
            vec!["train", "--set", "sa.update=bogus"],
            &["`sa.update`", "`joint` or `two_phase`"],
        ),
        (
            vec![
                "train",
                "--algo",
                "ppo",
                "--set",
                "flat_ppo.activation=sigmoid",
            ],
            &["`flat_ppo.activation`", "`relu` or `tanh`"],
        ),
        (
            vec!["train", "--set", "sa.variant=bogus"],
            &["`sa.variant`", "`paper` or `released`"],
        ),
        (
            vec![
                "train",
                "--algo",
                "dac",
                "--set",
                "options.dac_pi_hat_row0_bug=true",
            ],
            &["dac_pi_hat_row0_bug", "options.dac_compat = true"],
        ),
        (
            vec![
                "train",
                "--algo",
                "ppoc",
                "--set",
                "options.dac_compat=true",
                "--set",
                "options.dac_pi_hat_row0_bug=true",
            ],
            &["options.dac_pi_hat_row0_bug", "--algo dac"],
        ),
        (
            vec!["train", "--steps", "2048", "--set", "ppo.num_envs=1000"],
            &["total_steps", "1000 x 2048 = 2048000", "at least 2048000"],
        ),
        (
            vec!["train", "--steps", "100"],
            &["total_steps", "1 x 2048 = 2048", "at least 2048"],
        ),
        (
            vec!["train", "--set", "sa.rollout_dropout_bug=true"],
            &[
                "sa.rollout_dropout_bug",
                "sa.attention_block = \"transformer\"",
                "sa.dropout > 0",
            ],
        ),
        (
            vec![
                "train",
                "--algo",
                "ppo",
                "--set",
                "sa.action_redraw_bug=true",
            ],
            &["sa.action_redraw_bug", "--algo sa"],
        ),
        (
            vec!["train", "--set", "sa.attention_block=bogus"],
            &["`sa.attention_block`", "`paper` or `transformer`"],
        ),
        (
            vec!["train", "--set", "sa.dropout=1"],
            &["sa.dropout", "[0, 1)"],
        ),
        (vec!["train", "--set", "label=a__b"], &["label", "`__`"]),
        (
            vec!["train", "--set", "ppo.value_target=bogus"],
            &[
                "`ppo.value_target`",
                "`lambda_return` or `discounted_return`",
            ],
        ),
        // Non-finite values, wherever they are.
        (
            vec!["train", "--set", "ppo.adam_eps=inf"],
            &["ppo.adam_eps", "finite"],
        ),
        (
            vec!["train", "--set", "ppo.clip=inf"],
            &["ppo.clip", "finite"],
        ),
        (
            vec!["train", "--set", "ppo.max_grad_norm=inf"],
            &["ppo.max_grad_norm", "finite"],
        ),
        (vec!["train", "--set", "ppo.lr=nan"], &["ppo.lr", "finite"]),
        (
            vec!["train", "--set", "ppo.lr=1e300"],
            &["`ppo.lr` = 1e300", "must be in (0, 1]"],
        ),
        // A float prints as a float, not as its 301 digits.
        (
            vec!["train", "--set", "ppo.gamma=1e300"],
            &["`ppo.gamma` = 1e300:"],
        ),
        // Sizes that cannot fit in memory, refused with the number before anything runs.
        (
            vec!["train", "--set", "sa.num_skills=100000"],
            &["GiB of memory", "sa.num_skills"],
        ),
        (
            vec!["train", "--algo", "ppo", "--set", "ppo.rollout_length=1e12"],
            &["GiB of memory", "ppo.rollout_length"],
        ),
        (
            vec!["train", "--steps", "1e20"],
            &["--steps 1e20", "from 1 to 9007199254740992"],
        ),
        (
            vec!["train", "--seed", "18446744073709551615"],
            &["--seed", "at most"],
        ),
        (
            vec!["train", "--set", "total_steps=1e20"],
            &["`total_steps`", "out of range"],
        ),
        (
            vec!["train", "--set", "ppo.learning_rate=1e-4"],
            &["ppo.learning_rate", "did you mean `ppo.lr`"],
        ),
        (vec!["train", "--set", "=1"], &["`--set =1`", "key=value"]),
        (vec!["train", "--set", "ppo.=1"], &["key=value"]),
        (vec!["train", "--backend", "cuda"], &["flex, ndarray"]),
        (vec!["train", "--steps", "lots"], &["--steps"]),
        (
            vec!["eval", "--checkpoint", "/nonexistent/x.ckpt"],
            &["cannot read checkpoint"],
        ),
    ];
    for (args, needles) in cases {
        let o = sa(&args);
        let e = stderr(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
        for n in needles {
            assert!(e.contains(n), "{args:?}: `{n}` not in: {e}");
        }
    }
    let cfg = tmp("badcfg");
    std::fs::create_dir_all(&cfg).unwrap();
    std::fs::write(cfg.join("c.toml"), "[ppo]\ngama = 0.9\n").unwrap();
    let o = sa(&["train", "--config", cfg.join("c.toml").to_str().unwrap()]);
    assert!(
        stderr(&o).contains("did you mean `ppo.gamma`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn corrupt_truncated_and_mismatched_checkpoints_are_refused() {
    let run = tmp("ckpt");
    assert!(train("sa", "256", &run, &[]).status.success());
    let ck = run.join("checkpoints/latest.ckpt");
    let eval = |p: &Path| {
        sa(&[
            "eval",
            "--checkpoint",
            p.to_str().unwrap(),
            "--episodes",
            "2",
        ])
    };
    let o = eval(&ck);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("return mean"));

    let bytes = std::fs::read(&ck).unwrap();
    let bad = run.join("bad.ckpt");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    assert!(stderr(&eval(&bad)).contains("truncated or corrupt"));
    let mut flipped = bytes.clone();
    let mid = flipped.len() - 100;
    flipped[mid] ^= 0xff;
    std::fs::write(&bad, &flipped).unwrap();
    assert!(stderr(&eval(&bad)).contains("truncated or corrupt"));
    std::fs::write(&bad, b"hello world, not a checkpoint").unwrap();
    assert!(stderr(&eval(&bad)).contains("not a skill-action checkpoint"));

    // Other algorithm: resuming an SA run as PPO.
    let o = train("ppo", "512", &run, &["--resume"]);
    assert!(stderr(&o).contains("holds a run of `sa`"), "{}", stderr(&o));
    // Other observation size: the checkpoint edited to claim a CartPole run.
    let mut ckpt = sa_experiments::checkpoint::Checkpoint::load(&ck).unwrap();
    ckpt.config.env = "CartPole-v1".into();
    ckpt.save(&bad).unwrap();
    let e = stderr(&eval(&bad));
    assert!(
        e.contains("observation size 3") && e.contains("CartPole-v1 has 4"),
        "{e}"
    );
    // An existing run is not overwritten without --resume.
    assert!(stderr(&train("sa", "256", &run, &[])).contains("pass --resume"));
}

#[test]
fn a_non_finite_loss_stops_the_run_and_keeps_the_last_good_checkpoint() {
    let run = tmp("nan");
    let o = train(
        "sa",
        "4096",
        &run,
        // std = softplus(-200) underflows to 0: every log-density is -inf.
        &["--set", "sa.std_init=-200"],
    );
    let e = stderr(&o);
    assert!(!o.status.success() && !e.contains("panicked"), "{e}");
    assert!(
        e.contains("training stopped at iteration") && e.contains("not finite"),
        "{e}"
    );
    let status = std::fs::read_to_string(run.join("status.json")).unwrap();
    assert!(status.contains("\"failed\""));
    let ck = run.join("checkpoints/latest.ckpt");
    assert!(sa_experiments::checkpoint::Checkpoint::load(&ck).is_ok());
}

#[test]
fn list_envs_shows_sizes() {
    let o = sa(&["list-envs"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("Pendulum-v1") && s.contains("Box(1)") && s.contains("Discrete(2)"));
}

#[test]
fn a_file_in_the_way_and_a_missing_checkpoint_are_named_once() {
    let t = tmp("file-in-the-way");
    let run = t.join("run");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("checkpoints"), "not a directory").unwrap();
    let e = stderr(&train("ppo", "2048", &run, &[]));
    assert!(
        e.contains("checkpoints is a file where the run needs a directory"),
        "{e}"
    );
    let o = sa(&["eval", "--checkpoint", "/nonexistent/latest.ckpt"]);
    let e = stderr(&o);
    assert!(!o.status.success());
    assert_eq!(e.matches("No such file or directory").count(), 1, "{e}");
}

/// A new user's first runs: the resolved settings without training, one run folder for an env
/// id with a slash, and a log file with no colour codes that never reads past 100 %.
#[test]
fn print_config_the_default_out_and_a_log_file_read_as_a_user_expects() {
    let t = tmp("first-runs");
    let cwd = t.join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    let sa_in = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_sa"))
            .args(args)
            .current_dir(&cwd)
            .output()
            .unwrap()
    };
    let o = sa_in(&[
        "train",
        "--env",
        "rapier/Reacher-v0",
        "--print-config",
        "--set",
        "ppo.lr=1e-3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(printed.contains("env = \"rapier/Reacher-v0\"") && printed.contains("lr = 0.001"));
    assert!(!cwd.join("runs").exists(), "--print-config created a run");
    // 5,000 steps are 2 whole iterations of 2 x 2,048 steps: the run says so and ends at 8,192.
    let args = [
        "train",
        "--env",
        "rapier/Reacher-v0",
        "--steps",
        "5000",
        "--set",
        "ppo.num_envs=2",
    ];
    let o = sa_in(&args);
    let log = stderr(&o);
    assert!(o.status.success(), "{log}");
    assert!(
        cwd.join("runs/sa-rapier-Reacher-v0-s1/status.json")
            .is_file()
    );
    assert!(!log.contains('\u{1b}'), "colour codes in a log file: {log}");
    assert!(
        log.contains("this one ends at step 8192, 3192 past total_steps = 5000"),
        "{log}"
    );
    assert!(
        log.contains("step 8192/8192") && !log.contains("/5000 "),
        "{log}"
    );
}
