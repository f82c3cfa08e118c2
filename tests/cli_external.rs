//! `[[models.external]]` through `harness run`, and `harness export`: the
//! external model's offline score recomputed from the export with the
//! fixture network written out in Rust, its place in every table, gates and
//! the null-model control, exit codes for bad entries, byte-identical exports.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::common::*;
use crate::onnx::{fixture, fixture_mlp};

/// ci.toml with the fixture network as a command model and as a residual
/// model (with a SARCOS file), a gate on each, in `dir`.
fn scenario_with_externals(dir: &Path, extra: &str) -> PathBuf {
    let mut s = std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap();
    s = s.replace("urdf = \"../models/sarcos7.urdf\"", &format!("urdf = {:?}", root().join("models/sarcos7.urdf")));
    let at = s.find("[controller]").unwrap();
    let mlp = fixture("mlp.onnx");
    let ext = format!(
        "[[models.external]]\nname = \"ext_cmd\"\nonnx = {mlp:?}\n\n[[models.external]]\nname = \"ext_res\"\nonnx = {mlp:?}\ntarget = \"residual\"\nsarcos_onnx = {mlp:?}\n{extra}\n"
    );
    s.insert_str(at, &ext);
    let at = s.find("[[thresholds]]").unwrap();
    s.insert_str(
        at,
        "[[thresholds]]\nmetric = \"tracking.ext_cmd.rmse_rad\"\nmax = 0.5\n\n[[thresholds]]\nmetric = \"improvement.ext_res.over_pd\"\nmin = 1.5\n\n",
    );
    let p = dir.join("ext.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// The identified rigid body that `harness export` subtracts for `seed` of scenario `sc`
/// (ci.toml's `residual_base = "identified"`), made as a run makes it.
fn base_of(sc: &Path, seed: u64) -> harness::control::identified::IdentifiedModel {
    use harness::eval::context::SeedContext;
    use harness::eval::seed::{baselines_phase, data_phase, training_plant};
    let sc = harness::scenario::Scenario::from_path(sc).unwrap();
    assert_eq!(sc.file.models.residual_base, "identified");
    let arm = harness::sim::arm::SerialArm::from_path(&sc.urdf).unwrap();
    let plan = sc.run_plan(&arm);
    let (keep_traces, keep_rollouts) = (false, true);
    let cx = SeedContext {
        plan: &plan,
        arm: &arm,
        seed,
        quiet: true,
        progress: None,
        keep_traces,
        keep_rollouts,
        spare_threads: 0,
        loop_records: Default::default(),
    };
    let (mut plant, _) = training_plant(&cx).unwrap();
    let d = data_phase(&cx, &mut plant, &mut Default::default()).unwrap();
    let b = baselines_phase(&cx, &mut plant, &d).unwrap();
    assert!(b.on_identified);
    b.identified
}

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

fn read_rows(p: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect()
}

#[test]
fn an_external_model_runs_in_every_table_gate_and_score_as_the_export_says() {
    let d = tempdir();
    let sc = scenario_with_externals(d.path(), "");
    let sc_s = sc.to_str().unwrap();
    let sarcos = sarcos_dir();
    let o = run(d.path(), &["run", sc_s, "--seeds", "1", "--out", "out", "--sarcos", sarcos.to_str().unwrap(), "-q"]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let r = report(&d.path().join("out"));
    let names: Vec<&str> = r["controllers"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
    assert!(names.contains(&"ext_cmd") && names.contains(&"ext_res"), "{names:?}");
    for c in ["ext_cmd", "ext_res"] {
        assert!(r["tracking"][c]["rmse_rad"].as_f64().unwrap() > 0.0, "{c}");
        let lt = &r["loop_timing"][c];
        let (min, med, p99) = (
            lt["feedforward_us_min"].as_f64().unwrap(),
            lt["feedforward_us_median"].as_f64().unwrap(),
            lt["feedforward_us_p99"].as_f64().unwrap(),
        );
        assert!(0.0 < min && min <= med && med <= p99, "{c}: {lt}");
    }
    assert!(r["thresholds"]
        .as_array()
        .unwrap()
        .iter()
        .any(|t| t["metric"] == "tracking.ext_cmd.rmse_rad" && t["value"].is_number()));
    assert!(r["improvement"]["ext_res"]["over_base"].is_number(), "{}", r["improvement"]["ext_res"]);
    assert!(r["offline"]["sim"]["ext_res"]["residual_nmse_mean"].is_number());
    assert!(r["offline"]["sarcos"]["ext_cmd"].as_str().unwrap().starts_with("not given"));
    assert!(r["offline"]["sarcos"]["ext_res"]["nmse_mean"].is_number());
    let table = stdout(&o);
    assert!(table.contains("ext_cmd") && table.contains("not given"), "{table}");
    let md = std::fs::read_to_string(d.path().join("out/report.md")).unwrap();
    assert!(md.contains("ext_res"), "report.md names the external model");

    // the offline score, recomputed from the export of the same seed with the network written out here
    let o = run(d.path(), &["export", sc_s, "--out", "export", "--seeds", "1", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let seed = r["seeds"]["list"][0].as_u64().unwrap();
    let dir = d.path().join(format!("export/seed-{seed}"));
    let (train, test) = (read_rows(&dir.join("train.csv")), read_rows(&dir.join("test.csv")));
    let m: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["splits"]["test"]["rows"].as_u64().unwrap() as usize, test.len());
    assert_eq!(m["target"], "command");
    // the input columns named, and the metadata that declares their order to harness
    let names: Vec<&str> =
        m["columns"]["input_names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!((names.len(), names[0], names[7], names[20]), (21, "q1", "qd1", "qdd7"));
    assert_eq!(m["columns"]["onnx_metadata"]["harness_inputs"], names.join(","));
    // the same episodes with the joint torque in the torque columns, and the manifest says so
    let o = run(d.path(), &["export", sc_s, "--out", "export_jt", "--seeds", "1", "--target", "joint_torque", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let jt_dir = d.path().join(format!("export_jt/seed-{seed}"));
    let mj: Value = serde_json::from_str(&std::fs::read_to_string(jt_dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(mj["target"], "joint_torque");
    let jt = read_rows(&jt_dir.join("test.csv"));
    // the rows are realigned by the preview identified on them, so only the torques' scale compares
    assert!(jt.len() as f64 > 0.9 * test.len() as f64 && jt.iter().all(|r| r.len() == 28));
    assert_ne!(jt[0][21..], test[0][21..]);
    let mut nmse = 0.0;
    for j in 0..7 {
        let mean = train.iter().map(|row| row[21 + j]).sum::<f64>() / train.len() as f64;
        let var = train.iter().map(|row| (row[21 + j] - mean).powi(2)).sum::<f64>() / train.len() as f64;
        let se: f64 = test
            .iter()
            .map(|row| {
                let x: [f64; 21] = row[..21].try_into().unwrap();
                (fixture_mlp(&x)[j] - row[21 + j]).powi(2)
            })
            .sum::<f64>()
            / test.len() as f64;
        nmse += 100.0 * se / var / 7.0;
    }
    let got = r["offline"]["sim"]["ext_cmd"]["nmse_mean"].as_f64().unwrap();
    assert!((got - nmse).abs() < 1e-6 * nmse.max(1.0), "report {got} vs recomputed {nmse}");

    // a model that learned nothing: the command model is PD alone, the residual its base;
    // with the SARCOS rows from a file named like the training file, sarcos_onnx is not scored
    let train_named = d.path().join("sarcos_inv.mat");
    std::fs::copy(sarcos.join("sarcos_inv_test.mat"), &train_named).unwrap();
    let args = [
        "run",
        sc_s,
        "--seeds",
        "1",
        "--out",
        "null",
        "--null-models",
        "--sarcos",
        train_named.to_str().unwrap(),
        "-q",
    ];
    let o = run(d.path(), &args);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", stderr(&o));
    let n = report(&d.path().join("null"));
    assert_eq!(n["tracking"]["ext_cmd"]["rmse_rad"], n["tracking"]["pd"]["rmse_rad"]);
    assert_eq!(n["tracking"]["ext_res"]["rmse_rad"], n["tracking"]["rigid_body_identified"]["rmse_rad"]);
    let refused = n["offline"]["sarcos"]["ext_res"].as_str().unwrap_or_default();
    assert!(refused.starts_with("refused: in-sample") && refused.contains("sarcos_inv_test"), "{refused}");
    assert!(n["offline"]["sarcos"]["linear"]["nmse_mean"].is_number(), "the fitted kinds split the file as ever");
    for table in [stdout(&o), std::fs::read_to_string(d.path().join("null/report.md")).unwrap()] {
        let row = table.lines().find(|l| l.contains("ext_res") && l.contains("refused: in-sample"));
        assert!(row.is_some(), "{table}");
    }
}

#[test]
fn bad_external_entries_exit_2_naming_the_model_and_what_was_expected() {
    let d = tempdir();
    // a missing file for one seed ({seed} substituted): nothing runs
    let sc = scenario_with_externals(
        d.path(),
        &format!(
            "\n[[models.external]]\nname = \"per_seed\"\nonnx = \"{}/mlp_seed{{seed}}.onnx\"\n",
            d.path().display()
        ),
    );
    std::fs::copy(fixture("mlp.onnx"), d.path().join("mlp_seed11.onnx")).unwrap();
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--seeds", "2", "--out", "out", "-q"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("'per_seed'") && e.contains("mlp_seed12.onnx") && e.contains("cannot read"), "{e}");
    assert!(!d.path().join("out/report.json").exists(), "stopped before any seed ran");
    // wrong shapes and a file that is not ONNX
    for (file, needle) in [
        ("wrong_inputs.onnx", "[N, 21]"),
        ("wrong_outputs.onnx", "[1, 7]"),
        ("make_fixtures.py", "not a usable ONNX model"),
    ] {
        let sc = scenario_with_externals(
            d.path(),
            &format!("\n[[models.external]]\nname = \"bad\"\nonnx = {:?}\n", fixture(file)),
        );
        let o = run(d.path(), &["run", sc.to_str().unwrap(), "--seeds", "1", "--out", "bad", "-q"]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{file}: {e}");
        assert!(e.contains("'bad'") && e.contains(file) && e.contains(needle), "{file}: {e}");
    }
    // a name that is a built-in controller's, an unknown target
    for (entry, needle) in [
        ("name = \"linear\"\nonnx = \"x.onnx\"", "models.external[2].name"),
        ("name = \"x\"\nonnx = \"x.onnx\"\ntarget = \"torque\"", "expected command or residual"),
    ] {
        let sc = scenario_with_externals(d.path(), &format!("\n[[models.external]]\n{entry}\n"));
        let o = run(d.path(), &["run", sc.to_str().unwrap(), "--seeds", "1", "--out", "bad", "-q"]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(e.contains(needle), "{e}");
    }
}

#[test]
fn the_same_seed_exports_byte_identical_files_and_a_full_directory_is_left_alone() {
    let d = tempdir();
    let sc = root().join("scenarios/ci.toml");
    let sc_s = sc.to_str().unwrap();
    for out in ["a", "b"] {
        let o = run(d.path(), &["export", sc_s, "--out", out, "--seeds", "2", "-q"]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let mut files = 0;
    for seed in ["seed-11", "seed-12"] {
        for f in [
            "train.csv",
            "val.csv",
            "test.csv",
            "train_residual.csv",
            "val_residual.csv",
            "test_residual.csv",
            "train_sequences.csv",
            "val_sequences.csv",
            "test_sequences.csv",
            "manifest.json",
        ] {
            let a = std::fs::read(d.path().join("a").join(seed).join(f)).unwrap();
            let b = std::fs::read(d.path().join("b").join(seed).join(f)).unwrap();
            assert!(a == b, "{seed}/{f} differs between two exports");
            files += 1;
        }
        let m: Value = serde_json::from_str(
            &std::fs::read_to_string(d.path().join("a").join(seed).join("manifest.json")).unwrap(),
        )
        .unwrap();
        let sp = &m["splits"];
        let total: u64 = ["train", "val", "test"].iter().map(|s| sp[s]["rows"].as_u64().unwrap()).sum();
        assert_eq!(total, m["data"]["rows"].as_u64().unwrap());
        // whole episodes: no episode in two parts
        let eps =
            |s: &str| sp[s]["episodes"].as_array().unwrap().iter().map(|e| e.as_u64().unwrap()).collect::<Vec<_>>();
        for e in eps("test") {
            assert!(!eps("train").contains(&e) && !eps("val").contains(&e), "episode {e} split");
        }
        assert_eq!(m["standardisation"]["x_mean"].as_array().unwrap().len(), 21);
        assert!(m["harness_version"].is_string() && m["seed"].is_u64());
        // the residual targets are the command minus the base: 7 columns, as many rows, and
        // each value the row's exported command minus the identified rigid body's torque at
        // the row's exported state, the base identified anew here for that seed as a run does
        let rows = read_rows(&d.path().join("a").join(seed).join("train_residual.csv"));
        assert_eq!(rows.len() as u64, sp["train"]["rows"].as_u64().unwrap());
        assert!(rows.iter().all(|r| r.len() == 7));
        let data = read_rows(&d.path().join("a").join(seed).join("train.csv"));
        assert!(data.iter().all(|r| r.len() == 28));
        let s: u64 = seed.trim_start_matches("seed-").parse().unwrap();
        let base = base_of(&sc, s);
        let mut worst: f64 = 0.0;
        for (row, res) in data.iter().zip(&rows) {
            let (q, qd, qdd) =
                (row[..7].try_into().unwrap(), row[7..14].try_into().unwrap(), row[14..21].try_into().unwrap());
            let mut tau = [0.0; 7];
            base.torque(&q, &qd, &qdd, &mut tau);
            for j in 0..7 {
                worst = worst.max((res[j] - (row[21 + j] - tau[j])).abs() / (1.0 + row[21 + j].abs()));
            }
        }
        assert!(worst < 1e-9, "{seed}: residual against command - base: worst relative error {worst:e}");
    }
    assert_eq!(files, 20);
    // the two seeds differ
    assert!(
        std::fs::read(d.path().join("a/seed-11/train.csv")).unwrap()
            != std::fs::read(d.path().join("a/seed-12/train.csv")).unwrap()
    );
    // an export into a directory that holds something is refused, the file kept
    std::fs::create_dir(d.path().join("full")).unwrap();
    std::fs::write(d.path().join("full/mine.txt"), "keep").unwrap();
    let o = run(d.path(), &["export", sc_s, "--out", "full", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not empty"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(d.path().join("full/mine.txt")).unwrap(), "keep");
}

#[test]
fn a_practice_gate_on_an_external_model_is_refused_before_the_run() {
    let d = tempdir();
    let sc = scenario_with_externals(d.path(), "");
    let text = std::fs::read_to_string(&sc).unwrap()
        + "\n[[thresholds]]\nmetric = \"practice.ext_cmd.held_out_change\"\nmax = 1.0\n";
    std::fs::write(&sc, text).unwrap();
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--seeds", "1", "--out", "out", "-q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("external model") && stderr(&o).contains("practice.ext_cmd"), "{}", stderr(&o));
}

#[test]
fn sequences_are_the_rows_in_time_order_beside_the_desired_state_and_the_manifest_gives_the_loop_window() {
    let d = tempdir();
    let text = absolute_paths(&std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap())
        .replace("fit = [\"linear\", \"tucker\"]", "fit = [\"linear\", \"window_ridge\"]")
        + "\n[models.window_ridge]\nwindow = { past = 3, preview = 1, stride = 2 }\n";
    assert!(text.contains("window_ridge\"]"), "the fit list changed");
    std::fs::write(d.path().join("w.toml"), text).unwrap();
    let o = run(d.path(), &["export", "w.toml", "--out", "x", "--seeds", "1", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = d.path().join("x/seed-11");
    let m: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let lp = &m["loop"];
    assert_eq!(lp["ticks_per_row"], 10);
    assert_eq!(lp["preview_ticks"].as_f64().unwrap(), (m["preview_s"].as_f64().unwrap() * 1000.0).round());
    let w = &lp["windows"]["window_ridge"];
    assert_eq!(w["row_offsets"], serde_json::json!([-6, -4, -2, 0, 2]), "{w}");
    assert_eq!(w["time_offsets_s"][0].as_f64().unwrap(), -0.06);
    let text = std::fs::read_to_string(dir.join("train_sequences.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 2 + 11 * 7);
    assert_eq!(
        (header[0], header[1], header[2], header[23], header[44], header[51], header[58], header[65], header[72]),
        ("episode", "t_s", "q_des_1", "q_1", "u_1", "r_1", "qm_1", "qdm_1", "u_prev_1")
    );
    assert_eq!(m["sequences"]["header"].as_str().unwrap(), header.join(","));
    let seq: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let rows = read_rows(&dir.join("train.csv"));
    let res = read_rows(&dir.join("train_residual.csv"));
    assert_eq!(seq.len(), rows.len());
    let (mut worst_q, mut worst_qd, mut worst_m) = (0.0f64, 0.0f64, 0.0f64);
    for (k, s) in seq.iter().enumerate() {
        // the measured state, the torque and the residual are the csv files' rows, in their order
        assert_eq!(s[23..51], rows[k][..], "row {k}");
        assert_eq!(s[51..58], res[k][..], "row {k}");
        // each episode's rows one row period apart, from 0; no command before its first
        if k == 0 || s[0] != seq[k - 1][0] {
            assert_eq!(s[1], 0.0, "row {k} starts episode {}", s[0]);
            assert!(s[72..79].iter().all(|&v| v == 0.0), "row {k}: {:?}", &s[72..79]);
        } else {
            assert!((s[1] - seq[k - 1][1] - 0.01).abs() < 1e-9, "row {k}: t {} after {}", s[1], seq[k - 1][1]);
            // the previous row's command (ci.toml records it without noise)
            assert_eq!(s[72..79], seq[k - 1][44..51], "row {k}");
        }
        // measured at the command's time: near the state the row has at t + preview, not it
        for j in 0..7 {
            worst_m = worst_m.max((s[58 + j] - s[23 + j]).abs());
        }
        // the desired state is what the measured one tracked: close, never equal
        for j in 0..7 {
            worst_q = worst_q.max((s[2 + j] - s[23 + j]).abs());
            worst_qd = worst_qd.max((s[9 + j] - s[30 + j]).abs());
        }
    }
    assert!(worst_q > 0.0 && worst_q < 0.2, "largest |q_des - q| {worst_q} rad");
    assert!(worst_qd > 0.0 && worst_qd < 3.0, "largest |qd_des - qd| {worst_qd} rad/s");
    assert!(worst_m > 0.0 && worst_m < 0.2, "largest |qm - q| {worst_m} rad");
}

/// An external window with the measured state and past commands: its
/// offline score is what the fixture network gives on windows built from
/// the export's sequences as the manifest says.
#[test]
fn a_window_with_a_history_is_scored_on_the_windows_the_export_describes() {
    use harness::learn::onnx::{OnnxModel, Window};
    let d = tempdir();
    let hist = fixture("window_history.onnx");
    let text = absolute_paths(&std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap())
        .replace("fit = [\"linear\", \"tucker\"]", "fit = [\"linear\"]");
    let at = text.find("[controller]").unwrap();
    let mut text = text.clone();
    text.insert_str(
        at,
        &format!(
            "[[models.external]]\nname = \"hist\"\nonnx = {hist:?}\nwindow = {{ past = 1, preview = 1, stride = 2, measured = true, commands = true }}\n\n"
        ),
    );
    std::fs::write(d.path().join("h.toml"), &text).unwrap();
    let o = run(d.path(), &["run", "h.toml", "--seeds", "1", "--out", "r", "-q", "--no-rrd"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&d.path().join("r"));
    assert!(r["tracking"]["hist"]["rmse_rad"].as_f64().unwrap() > 0.0, "{}", r["tracking"]["hist"]);
    assert!(r["loop_timing"]["hist"]["feedforward_us_median"].as_f64().unwrap() > 0.0);
    let o = run(d.path(), &["export", "h.toml", "--out", "x", "--seeds", "1", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = d.path().join("x/seed-11");
    let m: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let w = &m["loop"]["windows"]["hist"];
    assert_eq!(
        (w["measured"].as_bool(), w["commands"].as_bool(), w["row_values"].as_u64()),
        (Some(true), Some(true), Some(42))
    );
    let seq = |split: &str| -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(dir.join(format!("{split}_sequences.csv"))).unwrap();
        text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect()
    };
    let (train, test) = (seq("train"), seq("test"));
    // the manifest's rule: the rows' inputs (as the split's csv file) o = -2, 0, 2 rows away within
    // the episode, the history of the row min(o, 0) away
    let window = Window { measured: true, commands: true, ..Window::desired(1, 1, 2) };
    let model = OnnxModel::load_with("hist", &hist, None, Some(window)).unwrap();
    let mut pred = Vec::new();
    for (i, row) in test.iter().enumerate() {
        let same = |j: isize| j >= 0 && (j as usize) < test.len() && test[j as usize][0] == row[0];
        let within = |o: isize| {
            let mut j = i as isize;
            while j != i as isize + o && same(j + o.signum()) {
                j += o.signum();
            }
            j as usize
        };
        let mut s = Vec::new();
        for o in [-2isize, 0, 2] {
            s.extend_from_slice(&test[within(o)][23..44]);
            s.extend_from_slice(&test[within(o.min(0))][58..79]);
        }
        let mut y = [0.0; 7];
        model.try_predict_sample(&s, &mut y).unwrap();
        pred.push(y);
    }
    let mut nmse = 0.0;
    for j in 0..7 {
        let mean = train.iter().map(|r| r[44 + j]).sum::<f64>() / train.len() as f64;
        let var = train.iter().map(|r| (r[44 + j] - mean).powi(2)).sum::<f64>() / train.len() as f64;
        let se = test.iter().zip(&pred).map(|(r, p)| (p[j] - r[44 + j]).powi(2)).sum::<f64>() / test.len() as f64;
        nmse += 100.0 * se / var / 7.0;
    }
    let got = r["offline"]["sim"]["hist"]["nmse_mean"].as_f64().unwrap();
    assert!((got - nmse).abs() < 1e-6 * nmse, "report {got} vs the export's windows {nmse}");
    // a standardisation file with such a window: refused at load, naming the entry's file
    let bad = text.replace("commands = true }", "commands = true }\nstandardisation = \"std.json\"");
    std::fs::write(d.path().join("std.json"), "{}").unwrap();
    std::fs::write(d.path().join("b.toml"), bad).unwrap();
    let o = run(d.path(), &["run", "b.toml", "--seeds", "1", "--out", "b", "-q", "--no-rrd"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("takes no standardisation file"), "{}", stderr(&o));
}

/// `[models] inputs = "desired"`: the learned kinds fit and are scored on the
/// desired state the export's sequences give; a least-squares fit on those
/// columns, recomputed here, scores what the report says.
#[test]
fn with_desired_inputs_the_models_learn_from_the_exported_desired_state() {
    let d = tempdir();
    let text = absolute_paths(&std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap())
        .replace("fit = [\"linear\", \"tucker\"]", "fit = [\"linear\"]")
        .replace("residual_base = \"identified\"", "residual_base = \"identified\"\ninputs = \"desired\"");
    assert!(text.contains("inputs = \"desired\"") && text.contains("fit = [\"linear\"]"));
    std::fs::write(d.path().join("w.toml"), &text).unwrap();
    let o = run(d.path(), &["run", "w.toml", "--seeds", "1", "--out", "r", "-q", "--no-rrd"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&d.path().join("r"));
    let o = run(d.path(), &["export", "w.toml", "--out", "x", "--seeds", "1", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let seq = |split: &str| -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(d.path().join(format!("x/seed-11/{split}_sequences.csv"))).unwrap();
        text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect()
    };
    let (train, test) = (seq("train"), seq("test"));
    let design = |rows: &[Vec<f64>]| {
        nalgebra::DMatrix::from_fn(rows.len(), 22, |i, c| if c < 21 { rows[i][2 + c] } else { 1.0 })
    };
    let (x, xt) = (design(&train), design(&test));
    let mut nmse = 0.0;
    for j in 0..7 {
        let y = nalgebra::DVector::from_fn(train.len(), |i, _| train[i][44 + j]);
        let w = (x.transpose() * &x).cholesky().unwrap().solve(&(x.transpose() * &y));
        let pred = &xt * w;
        let mean = y.mean();
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64;
        let se = (0..test.len()).map(|i| (pred[i] - test[i][44 + j]).powi(2)).sum::<f64>() / test.len() as f64;
        nmse += 100.0 * se / var / 7.0;
    }
    let got = r["offline"]["sim"]["linear"]["nmse_mean"].as_f64().unwrap();
    assert!((got - nmse).abs() < 1e-6 * nmse, "report {got} vs least squares on the desired columns {nmse}");
    assert!(r["tracking"]["linear_residual"]["rmse_rad"].as_f64().unwrap() > 0.0);
    // --practice refits on measured runs: refused with these inputs
    let o = run(d.path(), &["run", "w.toml", "--seeds", "1", "--out", "p", "-q", "--no-rrd", "--practice", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("inputs = \"desired\""), "{}", stderr(&o));
}

/// The GP on inducing inputs runs where every kind runs: fitted on a seed's
/// episodes, in the closed loop with its per-tick cost, offline, and in the
/// SARCOS column.
#[test]
fn a_gp_on_inducing_inputs_runs_in_the_loop_offline_and_on_sarcos() {
    let d = tempdir();
    let text = absolute_paths(&std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap())
        .replace("fit = [\"linear\", \"tucker\"]", "fit = [\"linear\", \"gp\"]")
        + "\n[models.gp]\ninducing = 80\nhyper_rows = 200\niterations = 10\n";
    std::fs::write(d.path().join("g.toml"), &text).unwrap();
    let sarcos = sarcos_dir();
    let o = run(
        d.path(),
        &["run", "g.toml", "--seeds", "1", "--out", "r", "-q", "--no-rrd", "--sarcos", sarcos.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&d.path().join("r"));
    for c in ["gp", "gp_residual"] {
        assert!(r["tracking"][c]["rmse_rad"].as_f64().unwrap() > 0.0, "{c}");
        let lt = &r["loop_timing"][c];
        assert!(lt["feedforward_us_median"].as_f64().unwrap() > 0.0, "{c}: {lt}");
        assert!(r["offline"]["sim"][c]["nmse_mean"].as_f64().unwrap() > 0.0, "{c}");
    }
    // on SARCOS the small GP (80 inducing inputs, 10 iterations) measures 7.0 % against
    // the linear model's 11.8 % on this split: it must have learned what linear cannot
    let sar = |m: &str| r["offline"]["sarcos"][m]["nmse_mean"].as_f64().unwrap();
    assert!(sar("gp") < 9.0 && sar("gp") < 0.8 * sar("linear"), "gp {} vs linear {}", sar("gp"), sar("linear"));
    // a residual that learned something from 80 inducing inputs: better than its base offline
    let own = r["offline"]["sim"]["gp_residual"]["residual_nmse_mean"].as_f64().unwrap();
    assert!(own < 100.0, "gp_residual explains none of its target: {own} %");
}
