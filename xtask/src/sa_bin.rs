//! Building the training binary `sa` (package `sa-experiments`).

use std::env;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The workspace root: the parent of this crate's directory.
pub fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().unwrap_or(manifest).to_path_buf()
}

/// `CARGO_TARGET_DIR` if set (relative to the workspace root), else `<workspace>/target`.
fn target_dir(root: &Path) -> PathBuf {
    match env::var_os("CARGO_TARGET_DIR") {
        Some(dir) if !dir.is_empty() => root.join(dir),
        _ => root.join("target"),
    }
}

/// Runs `cargo build -p sa-experiments --bin sa` in the workspace root and returns the path
/// of the built binary. The workspace's dev profile is optimised (opt-level 2, dependencies 3),
/// so this shares one build of burn with `cargo test --workspace` instead of compiling a
/// second, release copy.
/// `features` are `sa-experiments` features (`mujoco` for the MuJoCo envs).
pub fn build(features: &[&str]) -> Result<PathBuf> {
    let root = workspace_root();
    let cargo = env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut args = vec!["build", "-p", "sa-experiments", "--bin", "sa"];
    let joined = features.join(",");
    if !features.is_empty() {
        args.extend(["--features", &joined]);
    }
    eprintln!("building the training binary: cargo {}", args.join(" "));
    let status = Command::new(&cargo)
        .args(&args)
        .current_dir(&root)
        .status()
        .with_context(|| format!("cannot start {}", Path::new(&cargo).display()))?;
    if !status.success() {
        bail!("building the training binary failed ({status}); see the cargo output above");
    }
    let bin = target_dir(&root)
        .join("debug")
        .join(format!("sa{}", env::consts::EXE_SUFFIX));
    if !bin.is_file() {
        bail!("cargo succeeded but {} does not exist", bin.display());
    }
    Ok(bin)
}
