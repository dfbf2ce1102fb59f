//! With the `mujoco` feature: checks that `bash scripts/install-mujoco.sh` has installed the
//! MuJoCo library, and puts its folder in the rpath of the crate's programs and tests, so that
//! they run with no environment variable set. Without the feature it does nothing.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=CARGO_FEATURE_MUJOCO");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    let root = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let lib = root.join("vendor/mujoco/lib");
    let file = lib.join("libmujoco.so.3.17.0");
    println!("cargo::rerun-if-changed={}", file.display());
    if !file.is_file() {
        println!("cargo::error=MuJoCo 3.17.0 is not installed: run `bash scripts/install-mujoco.sh` (the `mujoco` feature needs it)");
        return;
    }
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib.display());
}
