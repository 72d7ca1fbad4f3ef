//! `sa_envs::dmc::rewards::Tolerance` against dm_control's own `rewards.tolerance` (the
//! dm_control that `cargo xtask setup-mujoco` installs into `.mujoco/python`): every sigmoid, at
//! and around its margins, inside and outside finite and one-sided bounds, and the parameter
//! checks. Built with the `mujoco` feature, as the other tests that need that installation.

use sa_envs::dmc::rewards::{SIGMOIDS, Sigmoid, Tolerance};

#[test]
fn the_value_at_the_margin_is_value_at_margin_and_bounds_give_one() {
    for s in SIGMOIDS {
        let t = Tolerance::new((-1.0, 2.0), 0.5, s, 0.25).unwrap();
        assert_eq!(t.eval(-1.0), 1.0);
        assert_eq!(t.eval(2.0), 1.0);
        assert!((t.eval(2.5) - 0.25).abs() < 1e-12, "{s:?}");
        assert!((t.eval(-1.5) - 0.25).abs() < 1e-12, "{s:?}");
        assert!(t.eval(40.0) < 0.25);
    }
    let hard = Tolerance::new((0.0, 1.0), 0.0, Sigmoid::Gaussian, 0.1).unwrap();
    assert_eq!((hard.eval(0.5), hard.eval(1.0 + 1e-12)), (1.0, 0.0));
    assert!(Tolerance::new((1.0, 0.0), 1.0, Sigmoid::Gaussian, 0.1).is_err());
    assert!(Tolerance::new((0.0, 1.0), -1.0, Sigmoid::Gaussian, 0.1).is_err());
    assert!(Tolerance::new((0.0, 1.0), 1.0, Sigmoid::Gaussian, 0.0).is_err());
    assert!(Tolerance::new((0.0, 1.0), 1.0, Sigmoid::Linear, 0.0).is_ok());
    assert!(Tolerance::new((0.0, 1.0), 1.0, Sigmoid::Linear, 1.0).is_err());
}

#[cfg(feature = "mujoco")]
#[test]
fn every_sigmoid_matches_dm_control() {
    use sa_envs::mujoco::mujoco_dir;
    use serde_json::{Value, json};
    use std::io::Write;
    use std::process::{Command, Stdio};

    let xs: Vec<f64> = (-60..=60).map(|i| i as f64 * 0.11).collect();
    let configs: Vec<((f64, f64), f64, f64)> = vec![
        ((-1.0, 1.0), 1.0, 0.1),
        ((0.0, 0.0), 2.0, 0.5),
        ((0.5, 3.0), 0.3, 0.01),
        ((1.2, f64::INFINITY), 0.6, 0.1), // walker's "standing" (one-sided)
        ((f64::NEG_INFINITY, 0.0), 4.0, 0.9),
        ((-0.25, 0.25), 0.0, 0.1), // a hard indicator
        ((0.0, 1.0), 1.5, 0.0),    // 0 at the margin: cosine, linear and quadratic only
    ];
    let bound = |b: f64| {
        if b.is_finite() {
            json!(b)
        } else {
            json!(if b > 0.0 { "inf" } else { "-inf" })
        }
    };
    let mut cases = Vec::new();
    let mut ours = Vec::new();
    for s in SIGMOIDS {
        for &((lo, hi), margin, v) in &configs {
            cases.push(json!({
                "bounds": [bound(lo), bound(hi)],
                "margin": margin,
                "sigmoid": Tolerance::sigmoid_name(s),
                "value_at_margin": v,
                "xs": xs,
            }));
            ours.push(
                Tolerance::new((lo, hi), margin, s, v)
                    .map(|t| xs.iter().map(|x| t.eval(*x)).collect::<Vec<f64>>()),
            );
        }
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/dmc_tolerance.py");
    let setup = "run `cargo xtask setup-mujoco` (it installs dm_control into .mujoco/python)";
    let mut child = Command::new("python3")
        .arg(script)
        .env("PYTHONPATH", mujoco_dir().join("python"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}): {setup}"));
    let input = serde_json::to_vec(&cases).unwrap();
    child.stdin.take().unwrap().write_all(&input).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "dm_control's tolerance failed ({setup}):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let theirs: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(theirs.len(), ours.len());
    let (mut compared, mut refused, mut worst) = (0, 0, 0.0f64);
    for ((case, mine), theirs) in cases.iter().zip(&ours).zip(&theirs) {
        match (mine, theirs) {
            (Ok(values), Value::Array(want)) => {
                for ((x, a), b) in xs.iter().zip(values).zip(want) {
                    let b = b.as_f64().expect("a number");
                    let err = (a - b).abs();
                    worst = worst.max(err);
                    assert!(err <= 1e-12, "{case}: at x = {x} ours {a}, dm_control {b}");
                    compared += 1;
                }
            }
            (Err(_), Value::Object(e)) if e.contains_key("error") => refused += 1,
            (mine, theirs) => panic!("{case}: ours {mine:?}, dm_control {theirs}"),
        }
    }
    // 8 sigmoids x 7 settings; the 5 sigmoids that need value_at_margin > 0 refuse the last.
    assert_eq!(refused, 5);
    assert_eq!(compared, (8 * 7 - 5) * xs.len());
    eprintln!("{compared} values compared, largest difference {worst:e}");
}
