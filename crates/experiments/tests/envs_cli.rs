//! `sa list-envs` and `sa env-speed --env all` on the whole registry, real `sa` processes: an
//! env this build cannot make (a MuJoCo id without the `mujoco` feature) is listed with the
//! reason and skipped by `env-speed`, never an error.

mod common;

use common::sa;
use std::process::Output;

fn ok(o: &Output) -> (String, String) {
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    );
    assert!(o.status.success(), "sa failed: {err}");
    (out, err)
}

#[test]
fn list_envs_shows_every_registered_id_and_why_a_mujoco_one_is_unavailable() {
    let (out, err) = ok(&sa(&["list-envs"]));
    // MuJoCo's note on the cheetah models' `settotalmass` (theirs, at every load) stays out.
    assert!(!format!("{out}{err}").contains("deprecated"), "{out}{err}");
    for spec in sa_envs::registry() {
        let line = out
            .lines()
            .find(|l| l.split_whitespace().next() == Some(spec.id))
            .unwrap_or_else(|| panic!("{} is not listed:\n{out}", spec.id));
        let unavailable = line.contains("unavailable:");
        if spec.needs_mujoco() && !cfg!(feature = "mujoco") {
            assert!(unavailable, "{line}");
            assert!(
                line.contains("`mujoco` feature") && line.contains("cargo xtask setup-mujoco"),
                "{line}"
            );
        } else {
            assert!(!unavailable, "{line}");
        }
    }
}

#[test]
fn env_speed_all_measures_every_env_this_build_can_make_and_skips_the_rest() {
    let o = sa(&["env-speed", "--env", "all", "--steps", "20", "--json"]);
    let (out, err) = ok(&o);
    let measured: Vec<String> = out
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["env"].as_str().unwrap().to_string()
        })
        .collect();
    let want: Vec<&str> = sa_envs::registry()
        .iter()
        .filter(|s| cfg!(feature = "mujoco") || !s.needs_mujoco())
        .map(|s| s.id)
        .collect();
    assert_eq!(measured, want);
    for id in sa_envs::MUJOCO_IDS {
        let skipped = err
            .lines()
            .any(|l| l.starts_with("note: skipping") && l.contains(id));
        assert_eq!(skipped, !cfg!(feature = "mujoco"), "{id}: {err}");
    }
}

/// `--physics` gives every MuJoCo-backed env (Gymnasium's and the DeepMind Control Suite's) its
/// physics-only rate, over episodes that cross a time limit (so resets are in it), and no other.
#[cfg(feature = "mujoco")]
#[test]
fn env_speed_physics_rates_every_mujoco_env_and_dmc_task() {
    let ids = [
        "Hopper-v5",
        "dmc/cheetah-run",
        "dmc/walker-squat",
        "Pendulum-v1",
    ];
    let (out, _) = ok(&sa(&[
        "env-speed",
        "--env",
        &ids.join(","),
        "--steps",
        "1100",
        "--json",
        "--physics",
    ]));
    let rows: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), ids.len(), "{out}");
    for (id, row) in ids.iter().zip(&rows) {
        assert_eq!(row["env"], *id);
        let physics = row["physics_steps_per_s"].as_f64();
        assert_eq!(physics.is_some(), *id != "Pendulum-v1", "{row}");
        assert!(physics.is_none_or(|r| r.is_finite() && r > 0.0), "{row}");
    }
    // 1100 steps of a 1000-step task: one episode ended and the next began.
    assert_eq!(rows[1]["episodes"], 1, "{out}");
}
