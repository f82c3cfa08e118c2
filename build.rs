//! Links Debian's MuJoCo 2.2 (`apt-get install libmujoco-dev`); libsvm comes
//! from `libsvm-dev`.
//! The raw bindings are committed in `src/sim/mujoco/sys.rs`; see `src/sim/mujoco/README.md`
//! for how to regenerate them. Set `MUJOCO_LIB_DIR` to link a MuJoCo elsewhere.
//!
//! It also stamps the build with the identity of the code that fits, which
//! keys the fit cache (`src/learn/cache.rs`): the SHA-256 of `src/learn/`
//! and `Cargo.lock` (`src/learn/code_id.rs`), the compiler's version, the
//! target, the profile, RUSTFLAGS and the target features compiled for.

mod code_id {
    include!("src/learn/code_id.rs");
}

fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_LIB_DIR") {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rustc-link-lib=dylib=mujoco");
    // libsvm (apt-get install libsvm-dev) is linked from src/libsvm through #[link(name = "svm")].

    // A directory given to rerun-if-changed is scanned whole, so any file
    // added, edited or removed under src/learn reruns this script.
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/learn");
    println!("cargo:rerun-if-changed=Cargo.lock");
    let root = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let hash = code_id::sources_hash(&root)
        .unwrap_or_else(|e| panic!("cannot hash src/learn and Cargo.lock under {}: {e}", root.display()));
    println!("cargo:rustc-env=HARNESS_FIT_SOURCES={hash}");
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let version = std::process::Command::new(&rustc)
        .arg("-V")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| panic!("cannot run `{rustc} -V` to stamp the fit cache's code identity"));
    println!("cargo:rustc-env=HARNESS_RUSTC={version}");
    println!("cargo:rustc-env=HARNESS_TARGET={}", std::env::var("TARGET").expect("cargo sets TARGET"));
    // what else changes the fitted numbers: the profile and its optimisation
    // level, RUSTFLAGS (e.g. -C target-cpu=native) and the CPU features the
    // code is compiled for (cargo reruns this script when any of them changes)
    let env = |k: &str| std::env::var(k).unwrap_or_default();
    let build = format!(
        "profile {}, opt-level {}, rustflags [{}], target features {}",
        env("PROFILE"),
        env("OPT_LEVEL"),
        env("CARGO_ENCODED_RUSTFLAGS").replace('\x1f', " "),
        env("CARGO_CFG_TARGET_FEATURE")
    );
    println!("cargo:rustc-env=HARNESS_BUILD={build}");
}
