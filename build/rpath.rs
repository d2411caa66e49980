//! Shared build script: embeds an rpath to the native libraries that `scripts/setup.sh`
//! installs (MuJoCo, and libtorch from the venv's torch wheel), so that binaries and tests run
//! without `LD_LIBRARY_PATH`.
//!
//! `MUJOCO_DYNAMIC_LINK_DIR` comes from `.cargo/config.toml` (`.deps/mujoco/lib`, a symlink into
//! the per-user cache); it is resolved to its real path so the rpath survives a new checkout.
//! `cargo:rustc-link-arg` only reaches the targets of the package that runs the script, which is
//! why every crate that links MuJoCo names this file as its `build` script (fovea-eval through
//! its own build.rs, which adds the source commit).

use std::path::PathBuf;

pub fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-env-changed=LIBTORCH");
    // libtorch, for the crates that use tch (an unused rpath entry costs nothing elsewhere).
    if let Some(real) =
        std::env::var_os("LIBTORCH").map(PathBuf::from).and_then(|d| d.join("lib").canonicalize().ok())
    {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{}", real.display());
    }
    match std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from) {
        Some(dir) => match dir.canonicalize() {
            Ok(real) => println!("cargo::rustc-link-arg=-Wl,-rpath,{}", real.display()),
            Err(_) => println!(
                "cargo::warning=MuJoCo library folder {} is missing: run scripts/setup.sh",
                dir.display()
            ),
        },
        None => println!("cargo::warning=MUJOCO_DYNAMIC_LINK_DIR is not set: run scripts/setup.sh"),
    }
}
