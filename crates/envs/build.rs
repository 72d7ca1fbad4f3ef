//! With the `mujoco` feature: check that libmujoco is where `MUJOCO_DYNAMIC_LINK_DIR` points
//! (`.cargo/config.toml` points it at `.mujoco/lib`, which `cargo xtask setup-mujoco` fills), and
//! give this crate's tests and examples an rpath to it, so they run without `LD_LIBRARY_PATH`.
fn main() {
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
