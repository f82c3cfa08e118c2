//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Output;

use harness::scenario::Scenario;
use harness::sim::arm::{SerialArm, NJ};
use harness::sim::effects::Nonlinearity;
use harness::sim::plant::Plant;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn figure8() -> PathBuf {
    root().join("scenarios/figure8.toml")
}

/// The light arm's description (ci.toml, joint_sines.toml, payload_drift.toml,
/// practice.toml and figure8_light.toml run on it).
pub fn sarcos7() -> PathBuf {
    root().join("models/sarcos7.urdf")
}

/// The calibrated arm's description, figure8.toml's.
pub fn sarcos7_calibrated() -> PathBuf {
    root().join("models/sarcos7_calibrated.urdf")
}

/// A shipped scenario's text with its relative paths (either arm's URDF, the
/// SARCOS directory) made absolute, so a copy of it runs from any directory.
pub fn absolute_paths(text: &str) -> String {
    text.replace("urdf = \"../models/sarcos7.urdf\"", &format!("urdf = {:?}", sarcos7().display().to_string()))
        .replace(
            "urdf = \"../models/sarcos7_calibrated.urdf\"",
            &format!("urdf = {:?}", sarcos7_calibrated().display().to_string()),
        )
        .replace("path = \"../../shared/data/sarcos\"", &format!("path = {:?}", sarcos_dir().display().to_string()))
}

/// The real SARCOS data directory: `HARNESS_SARCOS`, else `../shared/data/sarcos`
/// beside the checkout. Fails (never skips) with instructions when absent.
pub fn sarcos_dir() -> PathBuf {
    let p =
        std::env::var_os("HARNESS_SARCOS").map(PathBuf::from).unwrap_or_else(|| root().join("../shared/data/sarcos"));
    let dir = if p.is_file() { p.parent().unwrap().to_path_buf() } else { p };
    assert!(
        dir.join("sarcos_inv_test.mat").is_file() && dir.join("sarcos_inv_test.csv").is_file(),
        "the SARCOS sample is missing: put sarcos_inv_test.mat and sarcos_inv_test.csv (GPML inverse-dynamics data) \
         into {} or set HARNESS_SARCOS to the directory holding them",
        dir.display()
    );
    dir
}

pub fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("harness-test-").tempdir().expect("temp dir")
}

pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_harness"))
}

/// A fit-cache home of its own for one invocation under `cwd`: every run a
/// test starts fits from scratch unless the test shares a cache on purpose
/// (`--cache DIR`), so no test depends on which ran first.
pub fn fresh_cache(cwd: &Path) -> PathBuf {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    cwd.join(format!(".xdg-cache-{}", N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)))
}

/// Runs the binary in `cwd` with the given arguments (a fresh fit cache).
pub fn run(cwd: &Path, args: &[&str]) -> Output {
    std::process::Command::new(bin())
        .args(args)
        .current_dir(cwd)
        .env("XDG_CACHE_HOME", fresh_cache(cwd))
        .env_remove("HARNESS_SARCOS")
        .stdin(std::process::Stdio::null())
        .output()
        .expect("run harness")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn scenario() -> Scenario {
    Scenario::from_path(&figure8()).expect("shipped scenario loads")
}

/// The light arm's suite, `figure8_light.toml`.
pub fn light_scenario() -> Scenario {
    Scenario::from_path(&root().join("scenarios/figure8_light.toml")).expect("shipped scenario loads")
}

/// The light arm (`models/sarcos7.urdf`).
pub fn light_arm() -> SerialArm {
    SerialArm::from_path(&sarcos7()).expect("sarcos7 loads")
}

/// `figure8_light.toml`'s plant (the light arm).
pub fn light_plant() -> Plant {
    let (sc, arm) = (light_scenario(), light_arm());
    Plant::new(&arm, sc.plant_config(&arm)).expect("plant")
}

/// As [`plant_cfg`], on the light arm with `figure8_light.toml`'s settings.
pub fn light_plant_cfg(nl: Nonlinearity, gravity: [f64; 3], joint_limits: bool) -> Plant {
    plant_of(&light_scenario(), &light_arm(), nl, gravity, joint_limits)
}

/// The shipped scenario's arm (figure8.toml's: the calibrated one).
pub fn arm() -> SerialArm {
    SerialArm::from_path(&scenario().urdf).expect("figure8.toml's arm loads")
}

/// The shipped scenario's plant.
pub fn plant() -> Plant {
    let sc = scenario();
    let arm = arm();
    Plant::new(&arm, sc.plant_config(&arm)).expect("plant")
}

/// The shipped scenario's plant with the static effects only (no actuator
/// lag, smooth friction): the static inverse is then exact.
pub fn static_plant() -> Plant {
    let sc = scenario();
    let arm = arm();
    let mut cfg = sc.plant_config(&arm);
    cfg.nonlinearity.lag = None;
    if let Some(f) = &mut cfg.nonlinearity.friction {
        f.stick_velocity = None;
    }
    Plant::new(&arm, cfg).expect("plant")
}

/// The shipped scenario with exact accelerations and no sensor noise (for
/// tests of what the data would be with perfect sensors).
pub fn exact_data_scenario() -> Scenario {
    let mut sc = scenario();
    sc.file.data.sensors.acceleration = "exact".into();
    sc.file.data.noise = Default::default();
    sc
}

/// A plant with the given nonlinearity and gravity.
pub fn plant_with(nl: Nonlinearity, gravity: [f64; 3]) -> Plant {
    plant_cfg(nl, gravity, true)
}

/// A plant with the given nonlinearity, gravity and joint limits on or off.
pub fn plant_cfg(nl: Nonlinearity, gravity: [f64; 3], joint_limits: bool) -> Plant {
    plant_of(&scenario(), &arm(), nl, gravity, joint_limits)
}

/// `sc`'s plant of `arm` with the given nonlinearity, gravity and joint limits.
fn plant_of(sc: &Scenario, arm: &SerialArm, nl: Nonlinearity, gravity: [f64; 3], joint_limits: bool) -> Plant {
    let mut cfg = sc.plant_config(arm);
    cfg.nonlinearity = nl;
    cfg.gravity = gravity;
    cfg.joint_limits = joint_limits;
    // the description is the true arm: these plants test one effect at a time
    cfg.nominal_error = None;
    Plant::new(arm, cfg).expect("plant")
}

pub const G: [f64; 3] = [0.0, 0.0, -9.81];
pub const Q0: [f64; NJ] = [0.3, -0.5, 0.0, 1.3, 0.0, 0.0, 0.1];

/// `rows` rows of the scenario's training data from `seed`.
pub fn generate_with(
    sc: &harness::scenario::Scenario,
    plant: &mut Plant,
    rows: usize,
    seed: u64,
) -> harness::data::Dataset {
    let opt = harness::data::generate::GenerateOptions { rows, seed };
    harness::data::generate::generate(&sc.file.data, plant, &opt, &mut |_, _| {}).expect("generate")
}
