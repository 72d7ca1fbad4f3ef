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

/// The workspace crates' manifests by package name (from `[workspace.dependencies]` paths).
fn workspace_crate(name: &str) -> Option<toml::Table> {
    let root = manifest("Cargo.toml");
    let path = root["workspace"]["dependencies"]
        .get(name)?
        .get("path")?
        .as_str()?;
    Some(manifest(&format!("{path}/Cargo.toml")))
}

/// Every dependency `rel` pulls in by default: its non-optional dependencies and, through the
/// workspace crates among them, theirs (features turned on across crates are checked where
/// they matter, e.g. sa-core's `tensor` above).
fn default_dependency_closure(rel: &str) -> Vec<String> {
    let mut seen: Vec<String> = Vec::new();
    let mut todo = vec![manifest(rel)];
    while let Some(m) = todo.pop() {
        for (name, spec) in deps(&m) {
            let optional = spec.get("optional").and_then(|o| o.as_bool()) == Some(true);
            if optional || seen.contains(&name) {
                continue;
            }
            if let Some(inner) = workspace_crate(&name) {
                todo.push(inner);
            }
            seen.push(name);
        }
    }
    seen
}

/// The goal is a fast build of the tools and the report: none of them compiles burn.
#[test]
fn sa_run_sa_report_and_xtask_do_not_depend_on_burn() {
    for rel in [
        "crates/run/Cargo.toml",
        "crates/report/Cargo.toml",
        "xtask/Cargo.toml",
    ] {
        let all = default_dependency_closure(rel);
        for name in &all {
            assert!(!name.starts_with("burn"), "{rel} pulls in {name}");
        }
        // Only the burn-free workspace crates.
        for name in all.iter().filter(|n| workspace_crate(n).is_some()) {
            assert!(
                name == "sa-run" || name == "sa-report",
                "{rel} depends on the workspace crate {name}"
            );
        }
    }
    // sa-run is the contract: no workspace crate below it.
    assert!(
        default_dependency_closure("crates/run/Cargo.toml")
            .iter()
            .all(|n| workspace_crate(n).is_none())
    );
    // sa-envs' closure (sa-core without `tensor`, sa-run) has no burn either.
    let envs = default_dependency_closure("crates/envs/Cargo.toml");
    assert!(envs.iter().all(|n| !n.starts_with("burn")), "{envs:?}");
}

#[test]
fn burn_is_pinned_without_default_features() {
    let root = manifest("Cargo.toml");
    let burn = &root["workspace"]["dependencies"]["burn"];
    assert_eq!(burn["version"].as_str(), Some("=0.22.1"));
    assert_eq!(burn["default-features"].as_bool(), Some(false));
}
