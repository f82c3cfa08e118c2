//! `harness calibrate` (without `--fit`): the bands measure the arm. Each
//! model is fitted with one fixed setting on every data set, the nMSE and
//! order bands are checked on the random and the contiguous split, and the
//! exit code says whether every band holds: 0 for an arm against its own
//! recording, 1 for the light arm against the calibrated one.

use crate::common::*;

fn json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn calibrate_passes_an_arm_against_its_own_recording_and_fails_the_light_arm_against_it() {
    let d = tempdir();
    let sample = sarcos_dir().join("sarcos_inv_test.mat");
    let figure8 = root().join("scenarios/figure8.toml");
    let light = root().join("scenarios/figure8_light.toml");
    // one cheap model: the tensor and kernel models' fixed settings are unit-tested
    let calibrate = |scenario: &std::path::Path, against: &std::path::Path, out: &str| {
        let (scenario, against) = (scenario.to_str().unwrap(), against.to_str().unwrap());
        run(
            d.path(),
            &["calibrate", scenario, "--sarcos", against, "--out", out, "--models", "linear", "--splits", "1", "-q"],
        )
    };
    // 1. the shipped arm against the real sample: it writes the recording it compared
    let o = calibrate(&figure8, &sample, "real");
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let c = json(&d.path().join("real/calibration.json"));
    let settings: Vec<&str> = c["settings"].as_array().unwrap().iter().map(|s| s.as_str().unwrap()).collect();
    assert_eq!(settings, ["ridge 0"], "the model's one setting is stated");
    let md = std::fs::read_to_string(d.path().join("real/calibration.md")).unwrap();
    assert!(md.contains("one setting on every data set") && md.contains("contiguous split"), "{md}");
    let recording = d.path().join("real/recording_joint_torque.csv");
    assert!(recording.is_file() && d.path().join("real/recording_command.csv").is_file());

    // 2. the same arm against that recording: the recording made again is the
    // sample, so every band holds (on other movements of the same arm, other
    // seeds, joint 6's acceleration spread moves by more than the band:
    // docs/generate.md)
    let o = calibrate(&figure8, &recording, "same");
    let out = stdout(&o);
    assert_eq!(o.status.code(), Some(0), "the same arm passes every band:\n{out}{}", stderr(&o));
    let c = json(&d.path().join("same/calibration.json"));
    assert_eq!(c["pass"], true);
    let checks = c["checks"].as_array().unwrap();
    let named = |s: &str| checks.iter().filter(|k| k["name"].as_str().unwrap().contains(s)).count();
    // 28 spreads, then per split the nMSE ratio and the order
    assert_eq!(checks.len(), 28 + 2 * 2, "{checks:?}");
    assert_eq!((named("random split"), named("contiguous split")), (2, 2));
    assert!(out.contains("32 of 32 checks pass"), "{out}");

    // 3. the light arm against the calibrated arm's recording: its torques spread
    // far less, so the bands fail and the exit code says so
    let o = calibrate(&light, &recording, "light");
    let out = stdout(&o);
    assert_eq!(o.status.code(), Some(1), "the light arm misses a band:\n{out}{}", stderr(&o));
    let c = json(&d.path().join("light/calibration.json"));
    assert_eq!(c["pass"], false);
    let missed: Vec<&str> = c["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|k| k["pass"] == false)
        .map(|k| k["name"].as_str().unwrap())
        .collect();
    assert!(missed.iter().any(|n| n.starts_with("std torque")), "{missed:?}");
    assert!(out.contains("missed:") && out.contains("std torque joint"), "{out}");

    // 4. existing outputs are kept without --force
    let before = std::fs::read(d.path().join("light/calibration.json")).unwrap();
    let o = calibrate(&figure8, &recording, "light");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(d.path().join("light/calibration.json")).unwrap(), before, "an output was replaced");
}
