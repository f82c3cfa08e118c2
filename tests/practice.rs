//! Learning from practice: the learning curve of `scenarios/practice.toml`
//! (one seed, two practice runs), the measured rows a run adds, the settings.

use harness::eval::practice::measure_rollout;
use harness::sim::arm::NJ;

use crate::common::*;

#[test]
fn practice_refits_on_the_robots_own_runs_and_reports_the_curve() {
    let d = tempdir();
    let sc = harness::scenario::Scenario::from_path(&root().join("scenarios/practice.toml")).unwrap();
    let arm = harness::sim::arm::SerialArm::from_path(&sc.urdf).unwrap();
    let mut plan = sc.run_plan(&arm);
    plan.seeds.truncate(1);
    plan.practice.runs = 2;
    let opt = harness::report::run::RunOptions {
        out: Some(d.path().join("r")),
        rrd: None,
        no_rrd: false,
        force: false,
        sarcos: Some(sarcos_dir()),
        require_sarcos: false,
        quiet: true,
    };
    let o = harness::report::run::run(&plan, &sc.file.output, &arm, &opt, None).unwrap();
    let p = &o.report["practice"];
    assert_eq!(p["references"], serde_json::json!(["figure8"]));
    assert_eq!(p["held_out_references"], serde_json::json!(["joint_sines", "point_to_point"]));
    let mb = p["best_model_based_rmse_rad"].as_f64().unwrap();
    // the best model-based baseline on the practised reference, as the main table has it
    let rbf = o.report["tracking_by_reference"]["figure8"]["rigid_body_friction"]["rmse_rad"].as_f64().unwrap();
    let rb = o.report["tracking_by_reference"]["figure8"]["rigid_body"]["rmse_rad"].as_f64().unwrap();
    let rbi = o.report["tracking_by_reference"]["figure8"]["rigid_body_identified"]["rmse_rad"].as_f64().unwrap();
    assert!((mb - rbf.min(rb).min(rbi)).abs() < 1e-12, "{mb} vs {rbf} / {rb} / {rbi}");
    for m in ["linear", "tucker", "linear_residual", "tucker_residual"] {
        let v = &p[m];
        let curve = v["curve"].as_array().unwrap_or_else(|| panic!("{m}: {v}"));
        assert_eq!(curve.len(), 3, "{m}: runs 0, 1, 2");
        // run 0 is the first evaluation
        let first = o.report["tracking_by_reference"]["figure8"][m]["rmse_rad"].as_f64().unwrap();
        assert!((curve[0]["practised_rmse_rad"].as_f64().unwrap() - first).abs() < 1e-12, "{m}");
        assert_eq!(curve[0]["rows_added"], 0.0);
        // each run adds one figure-eight, recorded every `decimation`-th tick like generated
        // data and aligned for the preview like them: the rows whose state at t + preview
        // is past the run's end are dropped
        let recorded = o.report["references"]["figure8"]["samples"].as_u64().unwrap().div_ceil(sc.decimation() as u64);
        let ahead = o.report["identified"]["preview"]["preview_s"].as_f64().unwrap() * sc.file.data.record_rate_hz;
        assert!(ahead > 0.5, "practice.toml previews by the identified delay: {ahead} rows");
        let rows = (recorded - (ahead - 1e-9).ceil() as u64) as f64;
        assert_eq!(curve[1]["rows_added"], rows, "{m}");
        assert_eq!(curve[2]["rows_added"], 2.0 * rows, "{m}");
        assert!(curve[1]["refit_s"].as_f64().unwrap() > 0.0);
        for c in curve {
            assert!(c["practised_rmse_rad"].as_f64().unwrap().is_finite());
            assert!(c["held_out_rmse_rad"].as_f64().unwrap().is_finite());
        }
        // the first run after which the practised error is below the best model-based
        // baseline's (0 = before practice), from the curve itself; null if none is
        let first_beat = curve.iter().position(|c| c["practised_rmse_rad"].as_f64().unwrap() < mb);
        assert_eq!(v["runs_to_beat_best_model_based"], serde_json::json!(first_beat), "{m}: {v}");
        let imp = v["improvement_over_best_model_based"].as_f64().unwrap();
        assert!((imp - mb / curve[2]["practised_rmse_rad"].as_f64().unwrap()).abs() < 1e-9);
    }
    // practising the figure-eight makes a locally supported model track it better: after
    // two runs the plain Tucker's error there is at least 10 % lower (a refit that ignored
    // the practice rows would leave it unchanged), and its practised_change says by how much
    // (the residual Tucker on rigid_body_identified does not gain from practice: README)
    let t = &p["tucker"];
    let (e0, e2) =
        (t["curve"][0]["practised_rmse_rad"].as_f64().unwrap(), t["curve"][2]["practised_rmse_rad"].as_f64().unwrap());
    assert!(e2 < 0.9 * e0, "tucker on the figure-eight: {e0} -> {e2} after 2 runs");
    assert!((t["practised_change"].as_f64().unwrap() - (e2 / e0 - 1.0)).abs() < 1e-12);
    // the curve in the report, the figure, the table
    for f in ["practice.png", "report.md", "report.html"] {
        assert!(d.path().join("r").join(f).is_file(), "{f}");
    }
    let md = std::fs::read_to_string(d.path().join("r/report.md")).unwrap();
    assert!(md.contains("## Practice: the learning curve"), "{md}");
    assert!(md.contains("RMSE [rad] on the practised references (figure8)") && md.contains("| tucker | "), "{md}");
    assert!(md.contains("](practice.png)"));
}

#[test]
fn a_practice_run_is_measured_like_generated_data() {
    let sc = harness::scenario::Scenario::from_path(&root().join("scenarios/practice.toml")).unwrap();
    let data = &sc.file.data;
    let n = 50;
    let q: Vec<[f64; NJ]> = (0..n).map(|k| [0.01 * k as f64; NJ]).collect();
    let qd: Vec<[f64; NJ]> = (0..n).map(|k| [0.5 + 0.02 * k as f64; NJ]).collect();
    let qdd: Vec<[f64; NJ]> = vec![[2.0; NJ]; n];
    let u: Vec<[f64; NJ]> = (0..n).map(|k| [k as f64; NJ]).collect();
    let ro = harness::control::Rollout {
        q: q.clone(),
        qd: qd.clone(),
        qdd: qdd.clone(),
        u: u.clone(),
        ..Default::default()
    };
    let rows = measure_rollout(data, &ro, 3, 1, 9);
    let dec = data.decimation();
    assert_eq!(rows.len(), n.div_ceil(dec));
    assert!(rows.episode.iter().all(|&e| e == 9), "one practice run is one episode");
    for i in 0..rows.len() {
        let k = i * dec;
        // the command is recorded without noise (data.noise.tau = 0); q carries its sensor noise
        assert_eq!(rows.target(i), &u[k][..]);
        let x = rows.input(i);
        assert!((x[0] - q[k][0]).abs() < 0.002 && x[0] != q[k][0], "q measured with noise");
        // the acceleration is differentiated from the measured velocity, not MuJoCo's
        assert_ne!(x[2 * NJ], 2.0);
    }
    // the same run and seed give the same rows; another run number other noise
    assert_eq!(measure_rollout(data, &ro, 3, 1, 9).inputs, rows.inputs);
    assert_ne!(measure_rollout(data, &ro, 3, 2, 9).inputs, rows.inputs);
}

#[test]
fn practice_settings_are_checked_against_the_evaluation_suite() {
    let d = tempdir();
    let text = std::fs::read_to_string(root().join("scenarios/practice.toml"))
        .unwrap()
        .replace("references = [\"figure8\"]", "references = [\"figure9\"]");
    let p = d.path().join("p.toml");
    std::fs::write(&p, text.replace("../models", root().join("models").to_str().unwrap())).unwrap();
    let e = harness::scenario::Scenario::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("practice.references[0]") && e.contains("figure9") && e.contains("line "), "{e}");
    let e = harness::eval::thresholds::validate_metric(
        "practice.svr.runs_to_beat_best_model_based",
        &["tucker".into()],
        &["tucker".into()],
        &[],
        &["figure8".into()],
    )
    .unwrap_err();
    assert!(e.contains("svr"), "{e}");
    harness::eval::thresholds::validate_metric(
        "practice.tucker.held_out_change_worst",
        &["tucker".into()],
        &["tucker".into()],
        &[],
        &["figure8".into()],
    )
    .unwrap();
}
