//! The dependency invariants of docs/ARCHITECTURE.md, read from the manifests.

use std::path::Path;

fn manifest(rel: &str) -> toml::Table {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel);
    toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

fn deps(m: &toml::Table) -> Vec<(String, toml::Value)> {
    m.get("dependencies")
        .and_then(|d| d.as_table())
        .map(|t| t.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default()
}

#[test]
fn envs_does_not_depend_on_burn() {
    let envs = manifest("crates/envs/Cargo.toml");
    for (name, spec) in deps(&envs) {
        assert!(!name.starts_with("burn"), "sa-envs depends on {name}");
        if name == "sa-core" {
            let features = spec.get("features").and_then(|f| f.as_array());
            assert!(
                features.is_none_or(|f| !f.iter().any(|x| x.as_str() == Some("tensor"))),
                "sa-envs turns on sa-core's tensor feature (burn)"
            );
        }
    }
    let core = manifest("crates/core/Cargo.toml");
    let burn = deps(&core)
        .into_iter()
        .find(|(n, _)| n == "burn")
        .unwrap()
        .1;
    assert_eq!(burn.get("optional").and_then(|o| o.as_bool()), Some(true));
    let default = core["features"]["default"].as_array().unwrap();
    assert!(
        default.is_empty(),
        "sa-core's default features must not pull in burn"
    );
}

#[test]
fn xtask_depends_on_no_workspace_crate_and_not_on_burn() {
    let x = manifest("xtask/Cargo.toml");
    for (name, _) in deps(&x) {
        assert!(
            !name.starts_with("burn") && !name.starts_with("sa-") && name != "skill-action",
            "xtask depends on {name}"
        );
    }
}

#[test]
fn burn_is_pinned_without_default_features() {
    let root = manifest("Cargo.toml");
    let burn = &root["workspace"]["dependencies"]["burn"];
    assert_eq!(burn["version"].as_str(), Some("=0.22.1"));
    assert_eq!(burn["default-features"].as_bool(), Some(false));
}
