//! `cargo xtask setup-mujoco`: install the pinned MuJoCo and Gymnasium wheels into a
//! project-local directory and prepare the link directory `mujoco-rs` needs.
//!
//! Layout under `--dir` (default `<workspace>/.mujoco`):
//! - `python/`: `pip install --target` of `mujoco==3.17.0`, `gymnasium[mujoco]==1.4.0`,
//!   `tensorboard==2.22.0` and `dm_control==1.0.50` (the native `libmujoco.so.3.17.0`, its C
//!   headers, Gymnasium's MJCF assets and reference envs; TensorBoard's event reader for the
//!   event-file tests; the DeepMind Control Suite, the reference for a dm_control port, and the
//!   numpy whose `RandomState` `sa_envs::dmc::rng` is tested against);
//! - `lib/libmujoco.so` and `lib/libmujoco.so.3.17.0`: symlinks to the wheel's library (the linker
//!   needs the unversioned name, the loader the SONAME);
//! - `env.sh`: the environment variables to build with the `mujoco` feature and to run the
//!   Python reference (`MUJOCO_DYNAMIC_LINK_DIR`, `SA_MUJOCO_DIR`, `PYTHONPATH`).
//!
//! Re-running is cheap: an installation whose versions match is kept. A (re)install goes into
//! `python.new/` and replaces `python/` only once pip has finished, so a failed install keeps the
//! old one and processes that are running from it (or start meanwhile) keep finding their files.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use clap::Args;

use sa_run::write_atomic;

/// The pins (issue 4): `mujoco-rs 7.0.0+mj-3.17.0` checks that the linked library is 3.17.0.
pub const MUJOCO_VERSION: &str = "3.17.0";
pub const GYMNASIUM_VERSION: &str = "1.4.0";
/// TensorBoard's own reader (`EventAccumulator`) checks our event files in the tests.
pub const TENSORBOARD_VERSION: &str = "2.22.0";
/// The DeepMind Control Suite (it requires `mujoco>=3.17.0`, so it takes the pinned MuJoCo).
pub const DM_CONTROL_VERSION: &str = "1.0.50";

#[derive(Args)]
pub struct SetupMujocoArgs {
    /// Where to install [default: <workspace>/.mujoco].
    #[arg(long, value_name = "DIR")]
    dir: Option<PathBuf>,
    /// The Python interpreter whose pip installs the wheels.
    #[arg(long, value_name = "PATH", default_value = "python3")]
    python: String,
    /// Reinstall even if the installed versions match.
    #[arg(long)]
    force: bool,
}

/// Version of an installed distribution, from its `*.dist-info` directory name.
fn installed_version(site: &Path, dist: &str) -> Option<String> {
    let prefix = format!("{dist}-");
    fs::read_dir(site).ok()?.flatten().find_map(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        name.strip_prefix(&prefix)
            .and_then(|rest| rest.strip_suffix(".dist-info"))
            .map(str::to_owned)
    })
}

pub fn run(args: SetupMujocoArgs) -> Result<()> {
    let dir = match args.dir {
        Some(d) if d.is_absolute() => d,
        Some(d) => std::env::current_dir()?.join(d),
        None => crate::sa_bin::workspace_root().join(".mujoco"),
    };
    let site = dir.join("python");
    let have_mujoco = installed_version(&site, "mujoco");
    let have_gym = installed_version(&site, "gymnasium");
    let have_tb = installed_version(&site, "tensorboard");
    let have_dmc = installed_version(&site, "dm_control");
    let up_to_date = have_mujoco.as_deref() == Some(MUJOCO_VERSION)
        && have_gym.as_deref() == Some(GYMNASIUM_VERSION)
        && have_tb.as_deref() == Some(TENSORBOARD_VERSION)
        && have_dmc.as_deref() == Some(DM_CONTROL_VERSION);
    if up_to_date && !args.force {
        println!(
            "setup-mujoco: mujoco {MUJOCO_VERSION}, gymnasium {GYMNASIUM_VERSION}, tensorboard {TENSORBOARD_VERSION} and dm_control {DM_CONTROL_VERSION} already in {}",
            site.display()
        );
    } else {
        // Install beside the old installation, then swap: see the module doc.
        let staging = dir.join("python.new");
        let old = dir.join("python.old");
        for d in [&staging, &old] {
            if d.exists() {
                fs::remove_dir_all(d)
                    .with_context(|| format!("cannot remove the leftover {}", d.display()))?;
            }
        }
        fs::create_dir_all(&staging)
            .with_context(|| format!("cannot create {}", staging.display()))?;
        let pins = [
            format!("mujoco=={MUJOCO_VERSION}"),
            format!("gymnasium[mujoco]=={GYMNASIUM_VERSION}"),
            format!("tensorboard=={TENSORBOARD_VERSION}"),
            format!("dm_control=={DM_CONTROL_VERSION}"),
        ];
        println!(
            "setup-mujoco: {} -m pip install --target {} {}",
            args.python,
            staging.display(),
            pins.join(" ")
        );
        let status = Command::new(&args.python)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "--root-user-action=ignore",
                "--target",
            ])
            .arg(&staging)
            .args(&pins)
            .status()
            .inspect_err(|_| {
                let _ = fs::remove_dir_all(&staging);
            })
            .with_context(|| {
                format!(
                    "cannot run `{} -m pip`; is Python 3 with pip installed?",
                    args.python
                )
            })?;
        if !status.success() {
            let _ = fs::remove_dir_all(&staging);
            bail!(
                "pip could not install {} ({status}); it needs PyPI access and Python 3.10-3.13",
                pins.join(" ")
            );
        }
        if site.exists() {
            fs::rename(&site, &old)
                .with_context(|| format!("cannot move {} to {}", site.display(), old.display()))?;
        }
        fs::rename(&staging, &site)
            .with_context(|| format!("cannot move {} to {}", staging.display(), site.display()))?;
        if old.exists() {
            // Running processes keep the files they have open or mapped.
            fs::remove_dir_all(&old)
                .with_context(|| format!("cannot remove the old {}", old.display()))?;
        }
    }
    let so_name = format!("libmujoco.so.{MUJOCO_VERSION}");
    let so = site.join("mujoco").join(&so_name);
    if !so.is_file() {
        bail!(
            "{} is missing after the install: the mujoco wheel should ship it (re-run with --force)",
            so.display()
        );
    }
    let lib = dir.join("lib");
    fs::create_dir_all(&lib).with_context(|| format!("cannot create {}", lib.display()))?;
    for name in ["libmujoco.so", so_name.as_str()] {
        // A new link under a temporary name, renamed over the old one: never a moment without.
        let link = lib.join(name);
        let tmp = lib.join(format!("{name}.tmp"));
        let _ = fs::remove_file(&tmp);
        std::os::unix::fs::symlink(&so, &tmp)
            .with_context(|| format!("cannot link {} -> {}", tmp.display(), so.display()))?;
        fs::rename(&tmp, &link)
            .with_context(|| format!("cannot move {} to {}", tmp.display(), link.display()))?;
    }
    let env_sh = format!(
        "# Written by `cargo xtask setup-mujoco`.\n\
         export MUJOCO_DYNAMIC_LINK_DIR={lib}\n\
         export SA_MUJOCO_DIR={dir}\n\
         export PYTHONPATH={site}${{PYTHONPATH:+:$PYTHONPATH}}\n\
         export LD_LIBRARY_PATH={lib}${{LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}}\n",
        lib = lib.display(),
        dir = dir.display(),
        site = site.display(),
    );
    write_atomic(&dir.join("env.sh"), env_sh.as_bytes())?;
    println!("setup-mujoco: library  {}", so.display());
    println!(
        "setup-mujoco: link dir {} (libmujoco.so, {so_name})",
        lib.display()
    );
    println!(
        "setup-mujoco: MJCF assets {}",
        site.join("gymnasium/envs/mujoco/assets").display()
    );
    println!(
        "setup-mujoco: wrote {} (for shells and other build tools; cargo in this workspace \
         needs nothing: .cargo/config.toml points at {})",
        dir.join("env.sh").display(),
        lib.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_versions_from_dist_info_names() {
        let root = std::env::temp_dir().join(format!("sa-mj-setup-{}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        fs::create_dir_all(root.join("mujoco-3.17.0.dist-info")).unwrap();
        fs::create_dir_all(root.join("gymnasium-1.4.0.dist-info")).unwrap();
        fs::create_dir_all(root.join("dm_control-1.0.50.dist-info")).unwrap();
        assert_eq!(
            installed_version(&root, "mujoco").as_deref(),
            Some("3.17.0")
        );
        assert_eq!(
            installed_version(&root, "gymnasium").as_deref(),
            Some("1.4.0")
        );
        assert_eq!(
            installed_version(&root, "dm_control").as_deref(),
            Some(DM_CONTROL_VERSION)
        );
        assert_eq!(installed_version(&root, "numpy"), None);
        fs::remove_dir_all(&root).unwrap();
    }
}
