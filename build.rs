//! Links Debian's MuJoCo 2.2 (`apt-get install libmujoco-dev`); libsvm comes
//! from `libsvm-dev`.
//! The raw bindings are committed in `src/sim/mujoco/sys.rs`; see `src/sim/mujoco/README.md`
//! for how to regenerate them. Set `MUJOCO_LIB_DIR` to link a MuJoCo elsewhere.
fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_LIB_DIR") {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rustc-link-lib=dylib=mujoco");
    // libsvm (apt-get install libsvm-dev) is linked from src/libsvm through #[link(name = "svm")].
}
