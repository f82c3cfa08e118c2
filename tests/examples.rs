//! The PyTorch worked example (examples/my_torch.toml, examples/train_torch.py)
//! and `harness bench loop`. The example runs
//! from the networks committed under tests/data/onnx/torch_window/ (written
//! by train_torch.py on `harness export examples/my_torch.toml`), so the test
//! needs no PyTorch.

use crate::common::*;

#[test]
fn the_pytorch_example_runs_in_the_loop_from_its_committed_networks() {
    let d = tempdir();
    let nets = root().join("tests/data/onnx/torch_window");
    for s in [11, 12, 13] {
        assert!(nets.join(format!("my_torch_seed{s}.onnx")).exists(), "the committed network of seed {s}");
    }
    // the example as shipped, its networks the committed ones, on its first seed
    let text = format!(
        "base = {:?}\n\n[evaluation]\nseeds = 1\n\n[[models.external]]\nname = \"my_torch\"\nonnx = {:?}\n\
         window = {{ past = 10, preview = 0, stride = 1 }}\ntarget = \"residual\"\n",
        root().join("examples/my_torch.toml").display().to_string(),
        nets.join("my_torch_seed{seed}.onnx").display().to_string()
    );
    std::fs::write(d.path().join("t.toml"), text).unwrap();
    let o = run(d.path(), &["run", "t.toml", "--out", "r", "-q", "--no-rrd"]);
    assert!(o.status.code() == Some(0) || o.status.code() == Some(1), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("r/report.json")).unwrap()).unwrap();
    let rmse = |c: &str| r["tracking"][c]["rmse_rad"].as_f64().unwrap_or_else(|| panic!("{c}: {}", r["tracking"][c]));
    // a residual on rigid_body_identified, read with the window it was trained on: it tracks
    // like its base give or take what it learned, far from PD alone
    let (mine, base, pd) = (rmse("my_torch"), rmse("rigid_body_identified"), rmse("pd"));
    assert!(mine < 1.5 * base && mine > base / 3.0, "my_torch {mine} against its base {base}");
    assert!(mine < pd / 3.0, "my_torch {mine} against PD {pd}");
    // offline: the held-out episodes' residual is explained in part, as on the validation rows it was picked on
    let nmse = r["offline"]["sim"]["my_torch"]["nmse_mean"].as_f64().unwrap_or(f64::NAN);
    assert!(nmse.is_finite(), "{}", r["offline"]["sim"]["my_torch"]);
}

/// `harness bench draw`: the draws with the early stops are those with every
/// candidate built whole (the bench fails otherwise), and both are timed.
#[test]
fn bench_draw_times_the_early_stops_against_whole_builds_on_the_same_draws() {
    let d = tempdir();
    let ci = root().join("scenarios/ci.toml");
    let overlay = format!(
        "base = {:?}\n[evaluation.drawn]\ncount = 1\n[evaluation.shifted]\ncount = 1\n",
        ci.display().to_string()
    );
    std::fs::write(d.path().join("draw.toml"), overlay).unwrap();
    let o = run(d.path(), &["bench", "draw", "--scenario", "draw.toml", "--rounds", "1"]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    for set in ["near", "shifted"] {
        let row = out.lines().find(|l| l.starts_with(set)).unwrap_or_else(|| panic!("no {set} row:\n{out}"));
        let v: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(v[1], "1", "{row}");
        let (early, whole): (f64, f64) = (v[3].parse().unwrap(), v[4].parse().unwrap());
        assert!(early > 0.0 && whole > 0.0, "{row}");
    }
}

#[test]
fn bench_loop_prints_the_per_tick_cost_of_every_controller_in_the_loop() {
    let d = tempdir();
    let ci = root().join("scenarios/ci.toml");
    let o = run(d.path(), &["bench", "loop", "--scenario", ci.to_str().unwrap(), "--rounds", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("p50") && out.contains("p99") && out.contains("max"), "{out}");
    assert!(out.contains("2 rounds"), "{out}");
    let sc = harness::scenario::Scenario::from_path(&ci).unwrap();
    let learned = harness::eval::scores::learned_of(&sc.file.models);
    let mut names: Vec<String> = sc.file.controller.baselines.iter().map(|b| b.to_string()).collect();
    names.extend(learned.iter().map(|l| l.name()));
    for n in &names {
        let row = out.lines().find(|l| l.split_whitespace().next() == Some(n.as_str()));
        let row = row.unwrap_or_else(|| panic!("no row for {n}:\n{out}"));
        let v: Vec<f64> = row.split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect();
        assert!(v.len() == 6 && v[0] <= v[1] && v[1] <= v[2], "{n}: p50 ≤ p99 ≤ max: {row}");
        assert!(v[5] >= 0.0 && v[5].is_finite(), "{n}: the rounds' p99 spread: {row}");
    }
    let e = run(d.path(), &["bench", "nonsense"]);
    assert_eq!(e.status.code(), Some(2));
    assert!(stderr(&e).contains("loop"), "{}", stderr(&e));
}

/// `harness bench predict`: the per-tick cost of every built-in kind (a
/// window model with its window), each beside how far it lies from the
/// kind's batched path, on a SARCOS-layout file of 800 rows.
#[test]
fn bench_predict_times_every_built_in_kind_against_its_batched_path() {
    let d = tempdir();
    let text = std::fs::read_to_string(sarcos_dir().join("sarcos_inv_test.csv")).expect("the SARCOS sample");
    let rows: Vec<&str> = text.lines().take(800).collect();
    std::fs::write(d.path().join("rows.csv"), rows.join("\n") + "\n").unwrap();
    let sc = figure8();
    let o = run(d.path(), &["bench", "predict", "--data", "rows.csv", "--scenario", sc.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for k in harness::learn::ModelKind::all() {
        let line = out
            .lines()
            .find(|l| l.starts_with(&format!("predict {} ", k.name())))
            .unwrap_or_else(|| panic!("no line for {}:\n{out}", k.name()));
        let after = |key: &str| -> f64 {
            let i = line.find(key).unwrap_or_else(|| panic!("'{key}' in {line}")) + key.len();
            line[i..].split_whitespace().next().unwrap().parse().unwrap_or_else(|_| panic!("{key} in {line}"))
        };
        let (min, dev) = (after("min "), after("batched f64 path "));
        assert!(min > 0.0 && min < 1e4, "{line}");
        // the f32 cores of the tensor kinds round at ~1e-6 of a torque std; every other kind far below
        assert!((0.0..1e-4).contains(&dev), "{line}");
    }
}
