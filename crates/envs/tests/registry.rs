//! The registry knows Gymnasium's ten MuJoCo v5 ids and the twelve DeepMind Control Suite ids in
//! every build: with the `mujoco` feature they build, without it `make` says what they need
//! instead of "unknown env id".

use sa_envs::{DMC_IDS, EnvFamily, MUJOCO_IDS, MakeError, make, registry};

#[test]
fn every_mujoco_id_is_registered_exactly_once_as_a_mujoco_env() {
    for id in MUJOCO_IDS {
        let specs: Vec<_> = registry().iter().filter(|s| s.id == id).collect();
        assert_eq!(specs.len(), 1, "{id} must be registered exactly once");
        assert_eq!(specs[0].family, EnvFamily::Mujoco, "{id}");
        assert!(specs[0].needs_mujoco(), "{id}");
    }
    let of = |family: EnvFamily| -> Vec<&str> {
        registry()
            .iter()
            .filter(|s| s.family == family)
            .map(|s| s.id)
            .collect()
    };
    assert_eq!(
        of(EnvFamily::Mujoco),
        MUJOCO_IDS,
        "the MuJoCo specs are MUJOCO_IDS, in order"
    );
    assert_eq!(
        of(EnvFamily::Dmc),
        DMC_IDS,
        "the suite specs are DMC_IDS, in order"
    );
    for s in registry() {
        assert_eq!(
            s.needs_mujoco(),
            matches!(s.family, EnvFamily::Mujoco | EnvFamily::Dmc),
            "{}",
            s.id
        );
    }
    let mut ids: Vec<&str> = registry().iter().map(|s| s.id).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), registry().len(), "no id is registered twice");
    for s in registry().iter().filter(|s| !s.needs_mujoco()) {
        let want = if s.id.starts_with("rapier/") {
            EnvFamily::Rapier
        } else {
            EnvFamily::ClassicControl
        };
        assert_eq!(s.family, want, "{}", s.id);
    }
}

/// With the feature, the specs are built by the `MjTask`s: their `ID`s are `MUJOCO_IDS`.
#[cfg(feature = "mujoco")]
#[test]
fn mujoco_task_ids_agree_with_the_registered_id_list() {
    use sa_envs::mujoco::*;
    let task_ids = [
        HalfCheetah::ID,
        Hopper::ID,
        Walker2d::ID,
        Swimmer::ID,
        Reacher::ID,
        Ant::ID,
        Humanoid::ID,
        HumanoidStandup::ID,
        InvertedPendulum::ID,
        InvertedDoublePendulum::ID,
    ];
    assert_eq!(task_ids, MUJOCO_IDS);
    for id in MUJOCO_IDS {
        let env = make(id).unwrap_or_else(|e| panic!("{id}: {e}"));
        assert_eq!(env.id(), id);
    }
}

/// With the feature, every suite id builds an env of that id, with dm_control's 1000-step
/// episodes as its time limit.
#[cfg(feature = "mujoco")]
#[test]
fn every_dmc_id_builds_with_a_1000_step_limit() {
    for id in DMC_IDS {
        let env = make(id).unwrap_or_else(|e| panic!("{id}: {e}"));
        assert_eq!(env.id(), id);
        assert_eq!(env.max_episode_steps(), Some(1000), "{id}");
    }
}

#[cfg(not(feature = "mujoco"))]
#[test]
fn a_mujoco_id_without_the_feature_is_unavailable_and_says_how_to_get_it() {
    for id in MUJOCO_IDS.into_iter().chain(DMC_IDS) {
        match make(id) {
            Err(e @ MakeError::Unavailable { .. }) => {
                let msg = e.to_string();
                assert!(msg.contains(id), "{msg}");
                assert!(msg.contains("`mujoco` feature"), "{msg}");
                assert!(msg.contains("cargo xtask setup-mujoco"), "{msg}");
                assert!(msg.contains("--features mujoco"), "{msg}");
            }
            Err(e) => panic!("{id}: expected Unavailable, got {e}"),
            Ok(_) => panic!("{id} built without the mujoco feature"),
        }
    }
}

#[test]
fn a_misspelt_mujoco_version_is_still_an_unknown_id() {
    match make("HalfCheetah-v9") {
        Err(MakeError::Unknown(e)) => {
            assert_eq!(e.id, "HalfCheetah-v9");
            assert!(e.known.contains("HalfCheetah-v5"), "{e}");
        }
        Err(e) => panic!("expected Unknown, got {e}"),
        Ok(_) => panic!("HalfCheetah-v9 is not an env"),
    }
}

/// `sa-run`'s env table (what xtask and the report know without linking the envs) is the
/// registry: the same ids, in the same order, with the same families.
#[test]
fn the_registry_agrees_with_sa_runs_env_table() {
    let registered: Vec<(&str, EnvFamily)> = registry().iter().map(|s| (s.id, s.family)).collect();
    let table: Vec<(&str, EnvFamily)> = sa_run::envs::catalogue().collect();
    assert_eq!(registered, table);
    for s in registry() {
        assert_eq!(sa_run::envs::family(s.id), Some(s.family), "{}", s.id);
        assert_eq!(
            sa_run::envs::needs_mujoco(s.id),
            s.needs_mujoco(),
            "{}",
            s.id
        );
    }
}
