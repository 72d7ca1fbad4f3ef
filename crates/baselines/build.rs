//! An rpath to libmujoco for this crate's tests and examples: when a workspace build turns on
//! `sa-envs/mujoco` (`cargo test --workspace --features mujoco`), they link it through sa-envs.
//! `.cargo/config.toml` sets MUJOCO_DYNAMIC_LINK_DIR; without MuJoCo the rpath is unused.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(dir) if !dir.is_empty() => println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}"),
        _ => {}
    }
}
