//! With the `mujoco` feature: give the `sa` binary and this crate's tests an rpath to the MuJoCo link
//! directory, so they find `libmujoco.so.3.17.0` without `LD_LIBRARY_PATH`.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(dir) if !dir.is_empty() => println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}"),
        _ => panic!(
            "the `mujoco` feature needs MUJOCO_DYNAMIC_LINK_DIR: run `cargo xtask setup-mujoco`, \
             then `source .mujoco/env.sh`"
        ),
    }
}
