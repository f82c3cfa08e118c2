//! `harness fit`, `harness predict` and `harness sarcos` through the binary.

use crate::common::*;

fn ok(o: &std::process::Output) {
    assert!(o.status.success(), "exit {:?}: {}", o.status.code(), stderr(o));
}

fn fails_with(o: &std::process::Output, needles: &[&str]) {
    assert_eq!(o.status.code(), Some(2), "{}", stderr(o));
    let e = stderr(o);
    assert_eq!(e.trim_end().lines().count(), 1, "one line expected: {e}");
    for n in needles {
        assert!(e.contains(n), "'{n}' missing in: {e}");
    }
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn fit_then_predict_round_trip() {
    let d = tempdir();
    let data = sarcos_dir().join("sarcos_inv_test.csv");
    let data = data.to_str().unwrap();
    let o = run(
        d.path(),
        &["fit", "--data", data, "--model", "tucker", "--rank", "5", "--epochs", "5", "--out", "m.model", "-q"],
    );
    ok(&o);
    assert!(stdout(&o).contains("early-stopping rows"), "{}", stdout(&o));
    let o = run(d.path(), &["predict", "--model", "m.model", "--data", data, "--out", "pred.csv"]);
    ok(&o);
    // accuracy on the (mostly training) rows: measured 11.3 % mean for rank 5 after 5 epochs
    let said = stdout(&o);
    let mean: f64 = said.split("mean ").nth(1).and_then(|t| t.split(';').next()).unwrap().trim().parse().unwrap();
    assert!(mean < 15.0 && said.contains("training-target variance"), "{said}");
    let ds = harness::data::Dataset::from_path(std::path::Path::new(data)).unwrap();
    let pred: Vec<f64> = std::fs::read_to_string(d.path().join("pred.csv"))
        .unwrap()
        .lines()
        .flat_map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect::<Vec<_>>())
        .collect();
    let own = harness::data::metrics::nmse_percent(
        &pred,
        &ds.targets,
        &harness::data::metrics::variance_per_joint(&ds.targets),
    );
    assert!(harness::data::metrics::mean(&own) < 15.0, "{own:?}");
    let text = std::fs::read_to_string(d.path().join("pred.csv")).unwrap();
    assert_eq!(text.lines().count(), 4449);
    assert!(text
        .lines()
        .all(|l| l.split(',').count() == 7 && l.split(',').all(|v| v.parse::<f64>().unwrap().is_finite())));
    // the same model predicts the same file identically
    let o = run(d.path(), &["predict", "--model", "m.model", "--data", data, "--out", "pred2.csv"]);
    ok(&o);
    assert_eq!(std::fs::read(d.path().join("pred.csv")).unwrap(), std::fs::read(d.path().join("pred2.csv")).unwrap());
    // an existing output is kept
    let o = run(d.path(), &["predict", "--model", "m.model", "--data", data, "--out", "pred.csv"]);
    fails_with(&o, &["pred.csv", "--force"]);
}

#[test]
fn bad_model_inputs_give_exit_code_2() {
    let d = tempdir();
    let data = sarcos_dir().join("sarcos_inv_test.mat");
    let data = data.to_str().unwrap();
    fails_with(&run(d.path(), &["fit", "--data", data, "--model", "tuckr", "--out", "m"]), &["tuckr", "tucker"]);
    fails_with(&run(d.path(), &["fit", "--data", data, "--model", "tucker", "--rank", "0", "--out", "m"]), &["rank"]);
    fails_with(
        &run(d.path(), &["fit", "--data", data, "--model", "parafac", "--learning-rate", "7", "--out", "m"]),
        &["learning_rate"],
    );
    std::fs::write(d.path().join("bad.csv"), "1,2,3\n").unwrap();
    fails_with(
        &run(d.path(), &["fit", "--data", "bad.csv", "--model", "linear", "--out", "m"]),
        &["bad.csv", "row 1", "28 columns"],
    );
    std::fs::write(d.path().join("corrupt.model"), "HARNESS-MODEL\n\x01\x00\x00\x00garbage").unwrap();
    fails_with(
        &run(d.path(), &["predict", "--model", "corrupt.model", "--data", data, "--out", "p.csv"]),
        &["corrupt.model"],
    );
    assert!(!d.path().join("p.csv").exists());
    std::fs::write(d.path().join("s.toml"), "[models.tucker]\nrank = 0\n").unwrap();
    fails_with(
        &run(d.path(), &["fit", "--data", data, "--model", "tucker", "--scenario", "s.toml", "--out", "m"]),
        &["models.tucker.rank", "line 2", "s.toml"],
    );
    std::fs::write(d.path().join("u.toml"), "[models.tucker]\nrank = \"big\"\n").unwrap();
    fails_with(
        &run(d.path(), &["fit", "--data", data, "--model", "tucker", "--scenario", "u.toml", "--out", "m"]),
        &["models.tucker.rank", "line 2", "auto", "big"],
    );
    fails_with(
        &run(d.path(), &["sarcos", "--data", data, "--models", "linear,gpp", "--out", "s"]),
        &["gpp", "gp", "tucker_affine"],
    );
    std::fs::write(d.path().join("t.toml"), "[models.tucker]\nrnak = 3\n").unwrap();
    fails_with(
        &run(d.path(), &["fit", "--data", data, "--model", "tucker", "--scenario", "t.toml", "--out", "m"]),
        &["rnak", "line 2"],
    );
    std::fs::write(d.path().join("trunc.mat"), &std::fs::read(data).unwrap()[..5000]).unwrap();
    fails_with(&run(d.path(), &["fit", "--data", "trunc.mat", "--model", "linear", "--out", "m"]), &["trunc.mat"]);
}

#[test]
fn the_sarcos_table_and_rank_figure_are_written() {
    let d = tempdir();
    let o = run(
        d.path(),
        &[
            "sarcos",
            "--data",
            sarcos_dir().to_str().unwrap(),
            "--splits",
            "2",
            "--models",
            "linear,tucker",
            "--rank",
            "4",
            "--epochs",
            "3",
            "--ranks",
            "2,4",
            "--out",
            "out",
            "-q",
        ],
    );
    ok(&o);
    let out = stdout(&o);
    assert!(
        out.contains("Linear regression") && out.contains("Functional Tucker") && out.contains("Mean ± std"),
        "{out}"
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("out/sarcos.json")).unwrap()).unwrap();
    for m in ["linear", "tucker"] {
        let r = &j["models"][m];
        assert_eq!(r["nmse_per_joint"].as_array().unwrap().len(), 7, "{m}");
        assert_eq!(r["nmse_per_split"].as_array().unwrap().len(), 2, "{m}");
        for k in ["nmse_mean", "nmse_mean_std", "fit_seconds", "predict_seconds"] {
            assert!(r[k].as_f64().unwrap().is_finite(), "{m}.{k}");
        }
    }
    // the peer figure: scikit-learn's linear regression gives 11.8 ± 0.6 % over 10 random splits
    let lin = j["models"]["linear"]["nmse_mean"].as_f64().unwrap();
    assert!((10.0..=13.6).contains(&lin), "linear regression {lin} % outside 11.8 ± 3·0.6 %");
    let csv = std::fs::read_to_string(d.path().join("out/rank.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let png = std::fs::read(d.path().join("out/rank.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // the same command again refuses to overwrite
    let o = run(
        d.path(),
        &["sarcos", "--data", sarcos_dir().to_str().unwrap(), "--splits", "1", "--models", "linear", "--out", "out"],
    );
    fails_with(&o, &["sarcos.csv", "--force"]);
}
