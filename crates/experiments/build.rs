//! Records the git commit the binary is built from (`SA_GIT_COMMIT`, written into every run's
//! `config.toml`). With the `mujoco` feature: check that libmujoco is where `MUJOCO_DYNAMIC_LINK_DIR` points
//! (`.cargo/config.toml` points it at `.mujoco/lib`, which `cargo xtask setup-mujoco` fills), and
//! give this crate's tests and examples an rpath to it, so they run without `LD_LIBRARY_PATH`.
fn main() {
    git_commit();
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    let dir = std::env::var("MUJOCO_DYNAMIC_LINK_DIR").unwrap_or_default();
    let lib = std::path::Path::new(&dir).join("libmujoco.so");
    println!("cargo::rerun-if-changed={}", lib.display());
    if dir.is_empty() || !lib.exists() {
        panic!(
            "the `mujoco` feature needs libmujoco 3.17.0 in MUJOCO_DYNAMIC_LINK_DIR ({}): \
             run `cargo xtask setup-mujoco` first",
            if dir.is_empty() { "unset" } else { &dir }
        );
    }
    println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
}

/// `SA_GIT_COMMIT` = `git rev-parse HEAD` of the source tree ("unknown" outside a git checkout),
/// refreshed when HEAD or a branch moves.
fn git_commit() {
    let dir = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default();
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(&dir)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo::rustc-env=SA_GIT_COMMIT={commit}");
    if let Some(git_dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        for watched in ["HEAD", "refs/heads", "packed-refs"] {
            let path = std::path::Path::new(&git_dir).join(watched);
            if path.exists() {
                println!("cargo::rerun-if-changed={}", path.display());
            }
        }
    }
}
