//! `harness run`: the main job through the binary, its report, thresholds and exit codes.

use crate::common::*;

fn ci_scenario() -> std::path::PathBuf {
    root().join("scenarios/ci.toml")
}

/// A copy of ci.toml with `extra` appended and its paths made absolute.
fn variant(dir: &std::path::Path, name: &str, edit: &dyn Fn(String) -> String) -> std::path::PathBuf {
    let text = std::fs::read_to_string(ci_scenario())
        .unwrap()
        .replace("urdf = \"../models/sarcos7.urdf\"", &format!("urdf = {:?}", sarcos7().display().to_string()));
    let p = dir.join(name);
    std::fs::write(&p, edit(text)).unwrap();
    p
}

#[test]
fn the_ci_scenario_passes_and_writes_a_complete_report() {
    let d = tempdir();
    let sc = ci_scenario();
    let o =
        run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r", "--sarcos", sarcos_dir().to_str().unwrap(), "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}\n{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("PASS") && out.contains("closed-loop tracking") && out.contains("offline torque nMSE"),
        "{out}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("r/report.json")).unwrap()).unwrap();
    assert_eq!(r["scenario"], "ci");
    assert_eq!(r["seed"], 11);
    assert_eq!(r["versions"]["mujoco"], "2.2.2");
    for c in ["pd", "rigid_body", "oracle", "linear", "tucker"] {
        let t = &r["tracking"][c];
        assert_eq!(t["rmse_rad_per_joint"].as_array().map(|a| a.len()), Some(7), "{c}");
        for k in ["rmse_rad", "max_abs_rad", "ee_rmse_mm"] {
            assert!(t[k].as_f64().unwrap().is_finite(), "{c}.{k}");
        }
    }
    // the ordering the physics demands
    let rmse = |c: &str| r["tracking"][c]["rmse_rad"].as_f64().unwrap();
    assert!(rmse("oracle") < 0.01 * rmse("pd"), "oracle {} vs pd {}", rmse("oracle"), rmse("pd"));
    assert!(rmse("rigid_body") < rmse("pd"));
    assert!(rmse("tucker") < rmse("pd") / 3.0);
    for m in ["linear", "tucker"] {
        assert!(r["offline"]["sim"][m]["nmse_mean"].as_f64().unwrap().is_finite());
        assert_eq!(r["offline"]["sarcos"][m]["nmse_per_joint"].as_array().unwrap().len(), 7);
    }
    let th = r["thresholds"].as_array().unwrap();
    assert_eq!(th.len(), 4);
    assert!(th
        .iter()
        .all(|t| t["pass"] == true && t["value"].is_number() && t["limit"].is_number() && t["name"].is_string()));
    assert_eq!(r["pass"], true);
    for f in ["report.md", "scenario.toml", "train.csv", "models/tucker.model", "models/linear.model"] {
        assert!(d.path().join("r").join(f).is_file(), "{f} missing");
    }
    // a saved model loads and predicts
    harness::learn::file::load(&d.path().join("r/models/tucker.model")).unwrap();
    // an existing run directory is not overwritten
    let before = std::fs::read(d.path().join("r/report.json")).unwrap();
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(d.path().join("r/report.json")).unwrap(), before);
    // without SARCOS data the column says skipped, and the run still passes
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r2", "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("r2/report.json")).unwrap()).unwrap();
    assert!(r2["offline"]["sarcos"].as_str().unwrap().starts_with("skipped"), "{}", r2["offline"]["sarcos"]);
    // same scenario and seed, same numbers
    assert_eq!(r2["tracking"], r["tracking"]);
    assert_eq!(r2["offline"]["sim"], r["offline"]["sim"]);
}

#[test]
fn a_failing_threshold_exits_1_and_lists_value_and_limit() {
    let d = tempdir();
    let p = variant(d.path(), "strict.toml", &|t| {
        t + "\n[[thresholds]]\nmetric = \"tracking.tucker.rmse_rad\"\nmax = 1e-9\n\n[[thresholds]]\nmetric = \"offline.sarcos.tucker.nmse_mean\"\nmax = 50.0\n"
    });
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("FAIL tracking.tucker.rmse_rad <= 0.000000001"), "{out}");
    assert!(
        out.contains("FAIL offline.sarcos.tucker.nmse_mean <= 50") && out.contains("SARCOS evaluation skipped"),
        "{out}"
    );
    assert!(out.contains("PASS improvement.tucker.over_pd"), "{out}");
}

#[test]
fn bad_run_inputs_are_clear_errors() {
    let d = tempdir();
    let unreachable = variant(d.path(), "far.toml", &|t| t.replace("[reference]\n", "[reference]\nwidth = 1.8\n"));
    let o = run(d.path(), &["run", unreachable.to_str().unwrap(), "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("reference unreachable at t = ") && e.contains("far.toml"), "{e}");
    assert!(!d.path().join("r").exists(), "nothing written for a failed run");
    let bad =
        variant(d.path(), "bad.toml", &|t| t.replace("kp = [60.0, 60.0, 30.0, 30.0, 6.0, 6.0, 6.0]", "kp = -1.0"));
    let o = run(d.path(), &["run", bad.to_str().unwrap(), "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("controller.kp"), "{}", stderr(&o));
    let th = variant(d.path(), "th.toml", &|t| t + "\n[[thresholds]]\nmetric = \"x\"\n");
    let o = run(d.path(), &["run", th.to_str().unwrap(), "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("give max, min or both"), "{}", stderr(&o));
}

#[test]
fn a_diverging_controller_is_reported_and_the_others_still_run() {
    // a derivative gain far too stiff for the 1 ms step (explicit damping unstable) with the actuator limits off
    let d = tempdir();
    let p = variant(d.path(), "stiff.toml", &|t| {
        t.replace("kd = [6.0, 6.0, 3.0, 3.0, 0.3, 0.3, 0.3]", "kd = [6.0, 6.0, 3.0, 3.0, 0.3, 0.3, 500.0]")
            .replace("[[thresholds]]\nmetric = \"improvement.tucker.over_pd\"\nmin = 3.0\n", "")
            + "\n[actuator.saturation]\nenabled = false\n"
    });
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q"]);
    let out = stdout(&o);
    assert!(out.contains("diverged at t = "), "{out}\n{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("r/report.json")).unwrap()).unwrap();
    let diverged: Vec<&String> = r["tracking"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(_, v)| v.get("diverged").is_some())
        .map(|(k, _)| k)
        .collect();
    assert!(!diverged.is_empty());
    assert_eq!(r["tracking"].as_object().unwrap().len(), 5, "every controller has an entry");
}
