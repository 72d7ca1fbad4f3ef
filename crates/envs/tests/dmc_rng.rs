//! `sa_envs::dmc::rng::RandomState` against the real numpy: `tests/python/numpy_rng.py` runs
//! numpy's legacy `RandomState` (the numpy that `cargo xtask setup-mujoco` installs into
//! `.mujoco/python`) and every value must match bit for bit (`f64::to_bits`, exact integers),
//! as must the generator's state after seeding and after an odd number of normals.
//!
//! The numpy comparison needs that installation, as the MuJoCo tests do, so it is built with
//! the `mujoco` feature; without python3 or numpy it fails and says how to install them.

use sa_envs::dmc::rng::{LegacyState, RandomState, STATE_LEN};

#[test]
fn a_clone_continues_identically() {
    let mut a = RandomState::new(12345);
    // Leave a cached Gaussian behind and a key part-way used.
    let _ = a.standard_normal_vec(3);
    let _ = a.uniform_vec(-1.0, 1.0, 5);
    let mut b = a.clone();
    assert_eq!(a, b);
    for _ in 0..700 {
        // 700 rounds of several draws cross the 624-word regeneration more than once.
        assert_eq!(a.random_sample().to_bits(), b.random_sample().to_bits());
        assert_eq!(a.standard_normal().to_bits(), b.standard_normal().to_bits());
        assert_eq!(a.randint(-5, 1_000_000_007), b.randint(-5, 1_000_000_007));
        assert_eq!(a.randint(i64::MIN, i64::MAX), b.randint(i64::MIN, i64::MAX));
    }
    assert_eq!(a, b);
}

#[test]
fn the_state_round_trips_through_serde_and_set_state() {
    let mut a = RandomState::new(7);
    let _ = a.standard_normal();
    let json = serde_json::to_string(&a).expect("serialises");
    let mut b: RandomState = serde_json::from_str(&json).expect("deserialises");
    let mut c = RandomState::from_state(a.state()).expect("its own state is valid");
    for _ in 0..50 {
        let x = a.standard_normal().to_bits();
        assert_eq!(x, b.standard_normal().to_bits());
        assert_eq!(x, c.standard_normal().to_bits());
    }
    let short = LegacyState {
        key: vec![0; 10],
        ..a.state()
    };
    assert!(RandomState::from_state(short).is_err());
    let past = LegacyState {
        pos: STATE_LEN + 1,
        ..a.state()
    };
    assert!(RandomState::from_state(past).is_err());
    assert!(
        serde_json::from_str::<RandomState>(
            r#"{"key":[1,2],"pos":0,"has_gauss":false,"gauss":0.0}"#
        )
        .is_err()
    );
    assert!(a.randint(5, 5).is_err());
    assert!(a.randint(6, 5).is_err());
    assert_eq!(a.randint(4, 5), Ok(4));
}

#[cfg(feature = "mujoco")]
mod against_numpy {
    use super::*;
    use sa_envs::mujoco::mujoco_dir;
    use serde_json::Value;
    use std::process::Command;

    const SETUP: &str = "run `cargo xtask setup-mujoco` (it installs numpy into .mujoco/python)";

    fn numpy_reference() -> Value {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/numpy_rng.py");
        let site = mujoco_dir().join("python");
        let out = Command::new("python3")
            .arg(script)
            .env("PYTHONPATH", &site)
            .output()
            .unwrap_or_else(|e| panic!("cannot run python3 ({e}): install Python 3, then {SETUP}"));
        assert!(
            out.status.success(),
            "the numpy reference failed (is numpy in {}? {SETUP}):\n{}",
            site.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("numpy_rng.py prints JSON")
    }

    fn u64s(v: &Value, field: &str) -> Vec<u64> {
        v[field]
            .as_array()
            .unwrap_or_else(|| panic!("no `{field}` in the reference"))
            .iter()
            .map(|x| x.as_u64().expect("float bits are u64"))
            .collect()
    }

    fn i64s(v: &Value, field: &str) -> Vec<i64> {
        v[field]
            .as_array()
            .unwrap_or_else(|| panic!("no `{field}` in the reference"))
            .iter()
            .map(|x| x.as_i64().expect("int64"))
            .collect()
    }

    fn bits(xs: &[f64]) -> Vec<u64> {
        xs.iter().map(|x| x.to_bits()).collect()
    }

    fn state_of(v: &Value) -> LegacyState {
        LegacyState {
            key: u64s(v, "key").into_iter().map(|k| k as u32).collect(),
            pos: v["pos"].as_u64().expect("pos") as usize,
            has_gauss: v["has_gauss"].as_bool().expect("has_gauss"),
            gauss: f64::from_bits(v["gauss"].as_u64().expect("gauss bits")),
        }
    }

    /// Compares one sequence both as the `*_vec` form and as single calls; returns its length.
    fn check(seed: u32, what: &str, want: &[u64], vec: Vec<u64>, single: Vec<u64>) -> usize {
        assert_eq!(
            vec, want,
            "seed {seed}: {what} (array form) differs from numpy"
        );
        assert_eq!(
            single, want,
            "seed {seed}: {what} (one call each) differs from numpy"
        );
        want.len()
    }

    #[test]
    fn random_state_matches_numpy_bit_for_bit() {
        let reference = numpy_reference();
        let seeds = reference["seeds"].as_array().expect("seeds");
        assert_eq!(seeds.len(), 5);
        let mut compared = 0;
        for s in seeds {
            let seed = u32::try_from(s["seed"].as_u64().expect("seed")).expect("a u32 seed");
            let new = || RandomState::new(seed);
            assert_eq!(
                new().state(),
                state_of(&s["state_after_seed"]),
                "seed {seed}: seeding"
            );
            compared += STATE_LEN;

            let want = u64s(s, "random_sample");
            let mut r = new();
            let one: Vec<f64> = (0..want.len()).map(|_| r.random_sample()).collect();
            compared += check(
                seed,
                "random_sample",
                &want,
                bits(&new().random_sample_vec(20)),
                bits(&one),
            );

            let want = u64s(s, "uniform");
            let mut r = new();
            let one: Vec<f64> = (0..want.len()).map(|_| r.uniform(-3.5, 2.0)).collect();
            compared += check(
                seed,
                "uniform(-3.5, 2.0)",
                &want,
                bits(&new().uniform_vec(-3.5, 2.0, 20)),
                bits(&one),
            );

            let want = u64s(s, "standard_normal");
            let mut r = new();
            let one: Vec<f64> = (0..want.len()).map(|_| r.standard_normal()).collect();
            compared += check(
                seed,
                "standard_normal",
                &want,
                bits(&new().standard_normal_vec(21)),
                bits(&one),
            );
            assert_eq!(
                r.state(),
                state_of(&s["state_after_normals"]),
                "seed {seed}: state after 21 normals"
            );
            compared += STATE_LEN + 1;

            let want = u64s(s, "normal");
            let mut r = new();
            let one: Vec<f64> = (0..want.len()).map(|_| r.normal(0.5, 2.5)).collect();
            compared += check(
                seed,
                "normal(0.5, 2.5)",
                &want,
                bits(&new().normal_vec(0.5, 2.5, 7)),
                bits(&one),
            );

            let mut r = new();
            let mut inter = Vec::new();
            for _ in 0..3 {
                inter.extend([
                    r.uniform(-3.5, 2.0),
                    r.randn(),
                    r.uniform(0.0, 1.0),
                    r.randn(),
                ]);
                inter.extend([r.randn(), r.uniform(-3.5, 2.0)]);
            }
            let want = u64s(s, "interleaved");
            assert_eq!(
                bits(&inter),
                want,
                "seed {seed}: the interleaved draws differ from numpy"
            );
            compared += want.len();

            for (field, lo, hi) in [
                ("randint_0_7", 0, 7),
                ("randint_m5_1000000007", -5, 1_000_000_007),
                ("randint_wide", -(1i64 << 62), 1i64 << 62),
                ("randint_full", i64::MIN, i64::MAX),
            ] {
                let want = i64s(s, field);
                let vec = new()
                    .randint_vec(lo, hi, want.len())
                    .expect("a non-empty range");
                let mut r = new();
                let one: Vec<i64> = (0..want.len())
                    .map(|_| r.randint(lo, hi).expect("range"))
                    .collect();
                assert_eq!(
                    vec, want,
                    "seed {seed}: randint({lo}, {hi}) (array form) differs"
                );
                assert_eq!(
                    one, want,
                    "seed {seed}: randint({lo}, {hi}) (one call each) differs"
                );
                compared += want.len();
            }
        }
        println!(
            "{compared} values compared with numpy {}, all bit-exact",
            reference["numpy"]
        );
    }
}
