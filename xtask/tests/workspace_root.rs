//! `cargo xtask` works on the checkout it is run in, found at run time, not on the checkout
//! the binary was built in (one `CARGO_TARGET_DIR` shared by several checkouts reuses one
//! xtask binary). Real `xtask` processes on a fake checkout in a temp dir.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fake checkout, removed when dropped: a workspace `Cargo.toml` and an `xtask` member.
struct FakeCheckout(PathBuf);

impl FakeCheckout {
    fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("xtask-root-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("xtask/src")).unwrap();
        std::fs::write(d.join("Cargo.toml"), "[workspace]\nmembers = [\"xtask\"]\n").unwrap();
        std::fs::write(
            d.join("xtask/Cargo.toml"),
            "[package]\nname = \"xtask\"\nversion = \"0.0.0\"\nedition = \"2021\"\n",
        )
        .unwrap();
        std::fs::write(d.join("xtask/src/main.rs"), "fn main() {}\n").unwrap();
        // Canonical, as cargo prints it (the temp dir may be behind a symlink).
        FakeCheckout(d.canonicalize().unwrap())
    }
}

impl Drop for FakeCheckout {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `setup-mujoco` with a Python that does not exist: it says where it installs (the default
/// `<workspace>/.mujoco`), creates that directory and fails at once, before any download.
fn setup_mujoco_in(cmd: &mut Command, fake: &Path) -> String {
    let o = cmd
        .args(["setup-mujoco", "--python"])
        .arg(fake.join("no-such-python"))
        .output()
        .expect("run xtask");
    let out = text(&o);
    assert!(!o.status.success(), "a missing python must fail: {out}");
    assert!(out.contains("no-such-python"), "{out}");
    out
}

/// pip installs into `.mujoco/python.new` first (then swaps it in): the target is inside the
/// fake checkout, and a failed install leaves no half-made directory behind.
fn assert_installed_into(checkout: &std::path::Path, out: &str) {
    let staging = checkout.join(".mujoco").join("python.new");
    assert!(out.contains(&staging.display().to_string()), "{out}");
    assert!(checkout.join(".mujoco").is_dir(), "{out}");
    assert!(
        !staging.exists(),
        "{} was left behind: {out}",
        staging.display()
    );
}

#[test]
fn xtask_uses_the_runtime_cargo_manifest_dir_as_its_workspace() {
    let fake = FakeCheckout::new("env");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_xtask"));
    // As `cargo xtask` (`cargo run --package xtask`) run in the fake checkout sets it.
    cmd.env("CARGO_MANIFEST_DIR", fake.0.join("xtask"))
        .current_dir(std::env::temp_dir());
    let out = setup_mujoco_in(&mut cmd, &fake.0);
    assert_installed_into(&fake.0, &out);
}

#[test]
fn xtask_run_directly_finds_the_workspace_of_the_current_directory() {
    let fake = FakeCheckout::new("cwd");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_xtask"));
    cmd.env_remove("CARGO_MANIFEST_DIR").current_dir(&fake.0);
    let out = setup_mujoco_in(&mut cmd, &fake.0);
    assert_installed_into(&fake.0, &out);
}
