//! Building the training binary `sa` (package `sa-experiments`), and running `sa analyze`.

use std::env;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use anyhow::{Context, Result, bail};

/// The workspace root of the checkout this xtask runs for, found at run time (see
/// [`workspace_root_from`]) and cached.
///
/// Not the compile-time `CARGO_MANIFEST_DIR` alone: with one `CARGO_TARGET_DIR` shared by
/// several checkouts, `cargo xtask` in one checkout may run the binary another checkout built,
/// whose compile-time path is that other checkout.
pub fn workspace_root() -> PathBuf {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        let runtime = env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from);
        workspace_root_from(
            runtime.as_deref(),
            locate_project,
            Path::new(env!("CARGO_MANIFEST_DIR")),
        )
    })
    .clone()
}

/// The workspace root, from the first of:
/// 1. `runtime_manifest_dir`, the `CARGO_MANIFEST_DIR` that `cargo run` (the `xtask` alias)
///    sets in the environment, `<workspace>/xtask`: the nearest directory at or above it whose
///    `Cargo.toml` has a `[workspace]` table;
/// 2. `locate()`: `cargo locate-project --workspace` from the current directory;
/// 3. the parent of `compile_time_manifest_dir` (where this binary was built from).
pub fn workspace_root_from(
    runtime_manifest_dir: Option<&Path>,
    locate: impl FnOnce() -> Option<PathBuf>,
    compile_time_manifest_dir: &Path,
) -> PathBuf {
    if let Some(root) = runtime_manifest_dir
        .filter(|d| !d.as_os_str().is_empty())
        .and_then(|d| d.ancestors().find(|a| is_workspace_root(a)))
    {
        return root.to_path_buf();
    }
    if let Some(root) = locate() {
        return root;
    }
    compile_time_manifest_dir
        .parent()
        .unwrap_or(compile_time_manifest_dir)
        .to_path_buf()
}

/// Whether `dir/Cargo.toml` exists and has a `[workspace]` table.
fn is_workspace_root(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("Cargo.toml"))
        .ok()
        .and_then(|text| toml::from_str::<toml::Table>(&text).ok())
        .is_some_and(|t| t.contains_key("workspace"))
}

/// `cargo locate-project --workspace --message-format plain` from the current directory: the
/// directory of the workspace's `Cargo.toml`, or `None` if cargo cannot tell.
fn locate_project() -> Option<PathBuf> {
    let cargo = env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(cargo)
        .args(["locate-project", "--workspace", "--message-format", "plain"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let manifest = PathBuf::from(String::from_utf8(out.stdout).ok()?.trim());
    manifest.parent().map(Path::to_path_buf)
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
    // `--workspace`: the features of the dependencies are resolved for the whole workspace, as
    // `cargo test --workspace` resolves them, so that both share one build of burn.
    let mut args = vec!["build", "--workspace", "--bin", "sa"];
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

/// Runs `sa analyze` on `checkpoint` into `out_dir` (it writes `out_dir/skills.json`).
pub fn run_sa_analyze(
    sa_bin: &Path,
    checkpoint: &Path,
    out_dir: &Path,
    episodes: usize,
) -> Result<()> {
    let output = Command::new(sa_bin)
        .arg("analyze")
        .arg("--checkpoint")
        .arg(checkpoint)
        .arg("--out")
        .arg(out_dir)
        .args(["--episodes", &episodes.to_string()])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .with_context(|| format!("cannot start {}", sa_bin.display()))?;
    if !output.status.success() {
        bail!(
            "`sa analyze --checkpoint {}` failed ({}): {}",
            checkpoint.display(),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake checkout: `<dir>/Cargo.toml` with `[workspace]`, and `<dir>/xtask/`.
    struct Fake(PathBuf);

    impl Fake {
        fn new(name: &str) -> Self {
            let d = env::temp_dir().join(format!("xtask-root-{}-{name}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(d.join("xtask")).unwrap();
            std::fs::write(d.join("Cargo.toml"), "[workspace]\nmembers = [\"xtask\"]\n").unwrap();
            std::fs::write(d.join("xtask/Cargo.toml"), "[package]\nname = \"xtask\"\n").unwrap();
            Fake(d)
        }
    }

    impl Drop for Fake {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    #[test]
    fn workspace_root_prefers_the_runtime_manifest_dir_then_cargo_then_the_compile_time_one() {
        let fake = Fake::new("unit");
        let compiled = Path::new("/elsewhere/checkout/xtask");
        let never = || -> Option<PathBuf> { panic!("not consulted") };
        // `cargo run -p xtask` sets CARGO_MANIFEST_DIR to <workspace>/xtask ...
        assert_eq!(
            workspace_root_from(Some(&fake.0.join("xtask")), never, compiled),
            fake.0
        );
        // ... and another package's dir inside the workspace finds the same root.
        std::fs::create_dir_all(fake.0.join("crates/a")).unwrap();
        assert_eq!(
            workspace_root_from(Some(&fake.0.join("crates/a")), never, compiled),
            fake.0
        );
        // No workspace above it (or no variable): cargo locate-project, then the build path.
        let located = || Some(PathBuf::from("/located"));
        let bare = fake.0.join("crates");
        std::fs::remove_file(fake.0.join("Cargo.toml")).unwrap();
        assert_eq!(
            workspace_root_from(Some(&bare), located, compiled),
            Path::new("/located")
        );
        assert_eq!(
            workspace_root_from(None, located, compiled),
            Path::new("/located")
        );
        assert_eq!(
            workspace_root_from(Some(Path::new("")), || None, compiled),
            Path::new("/elsewhere/checkout")
        );
    }
}
