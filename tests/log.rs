//! Robot logs (docs/logs.md): `harness generate --log` writes every column,
//! `Log::read` reads it back, and a log that cannot be used is an error
//! naming the file, the row and the column.

use harness::data::log::Log;
use harness::data::Dataset;
use harness::sim::arm::NJ;

use crate::common::*;

#[test]
fn generate_writes_a_log_with_every_column_that_reads_back() {
    let d = tempdir();
    let ci = root().join("scenarios/ci.toml");
    let ci = ci.to_str().unwrap();
    let o = run(d.path(), &["generate", ci, "--log", "--out", "log.csv", "--rows", "700", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let log = Log::read(&d.path().join("log.csv")).unwrap();
    assert_eq!(log.len(), 700);
    let (qdd, u, tau) = (log.qdd.as_ref().unwrap(), log.u.as_ref().unwrap(), log.tau.as_ref().unwrap());
    // the same rows as the training CSV of the joint torque, from the same seed
    let o =
        run(d.path(), &["generate", ci, "--out", "rows.csv", "--rows", "700", "--target", "joint_torque", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ds = Dataset::from_path(&d.path().join("rows.csv")).unwrap();
    for i in [0, 1, 350, 699] {
        let x = ds.input(i);
        for j in 0..NJ {
            assert_eq!((log.q[i][j], log.qd[i][j], qdd[i][j]), (x[j], x[NJ + j], x[2 * NJ + j]), "row {i} joint {j}");
            assert_eq!(tau[i][j], ds.target(i)[j], "row {i} joint {j}");
        }
    }
    // time at the recording rate; one segment per 3-s episode (300 rows at 100 Hz)
    assert!((log.t[699] - 6.99).abs() < 1e-9, "{}", log.t[699]);
    assert_eq!((log.segment[299], log.segment[300], log.segment[699]), (0, 1, 2));
    // the command is what the actuator was sent: friction and the actuator's
    // effects lie between it and the sensor's reading
    let diff: f64 = (0..700).map(|i| (0..NJ).map(|j| (u[i][j] - tau[i][j]).abs()).sum::<f64>()).sum::<f64>() / 4900.0;
    assert!(diff > 0.05, "command and joint torque nearly equal: mean |u - tau| = {diff} N m");
    // the header names every column; the sidecar says what they hold
    let text = std::fs::read_to_string(d.path().join("log.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with("t,q1,") && header.contains(",u7,tau1,") && header.ends_with(",segment"), "{header}");
    let side = std::fs::read_to_string(d.path().join("log.csv.json")).unwrap();
    assert!(side.contains("joint-torque sensor"), "{side}");
    // --log with --target is refused; an existing log is kept without --force
    let o = run(d.path(), &["generate", ci, "--log", "--target", "command", "--out", "x.csv"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = run(d.path(), &["generate", ci, "--log", "--out", "log.csv", "--rows", "100"]);
    assert_ne!(o.status.code(), Some(0));
    assert_eq!(std::fs::read_to_string(d.path().join("log.csv")).unwrap(), text);
}

/// A log of `rows` rows with the columns `cols` (t first), one segment.
fn log_text(rows: usize, cols: &[String]) -> String {
    let mut s = cols.join(",") + "\n";
    for i in 0..rows {
        let cells: Vec<String> = (0..cols.len())
            .map(|k| {
                if k == 0 {
                    format!("{}", i as f64 / 100.0)
                } else {
                    format!("{}", (i as f64 * 0.1 + k as f64).sin())
                }
            })
            .collect();
        s.push_str(&(cells.join(",") + "\n"));
    }
    s
}

/// t, q1-7, qd1-7 and tau1-7.
fn columns() -> Vec<String> {
    let mut c = vec!["t".to_string()];
    for g in ["q", "qd", "tau"] {
        c.extend((1..=NJ).map(|j| format!("{g}{j}")));
    }
    c
}

/// `text` with the cell of data row `i` (file line i + 2) in column `col` replaced by `v`.
fn with_cell(text: &str, cols: &[String], i: usize, col: &str, v: &str) -> String {
    let k = cols.iter().position(|c| c == col).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut cells: Vec<String> = lines[i + 1].split(',').map(str::to_string).collect();
    cells[k] = v.to_string();
    lines[i + 1] = cells.join(",");
    lines.join("\n") + "\n"
}

#[test]
fn a_log_that_cannot_be_used_names_file_row_and_column() {
    let d = tempdir();
    let read = |name: &str, text: String| {
        let p = d.path().join(name);
        std::fs::write(&p, text).unwrap();
        Log::read(&p).map(|l| l.len()).map_err(|e| e.to_string())
    };
    let cols = columns();
    let ok = log_text(60, &cols);
    assert_eq!(read("ok.csv", ok.clone()), Ok(60));
    let without = |name: &str| -> Vec<String> { cols.iter().filter(|c| *c != name).cloned().collect() };
    let with = |name: &str| -> Vec<String> { cols.iter().cloned().chain([name.to_string()]).collect() };
    let renamed: Vec<String> = cols.iter().map(|c| if c == "t" { "time".to_string() } else { c.clone() }).collect();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("missing.csv", log_text(60, &without("qd4")), vec!["missing.csv", "qd4"]),
        ("no_t.csv", log_text(60, &renamed), vec!["no_t.csv", "unknown column `time`"]),
        ("joints.csv", log_text(60, &with("tau8")), vec!["joints.csv", "`tau8`", "7 joints"]),
        ("time.csv", with_cell(&ok, &cols, 5, "t", "0.03"), vec!["time.csv", "row 7", "`t`", "increase"]),
        ("nan.csv", with_cell(&ok, &cols, 10, "q1", "NaN"), vec!["nan.csv", "row 12", "`q1`", "finite"]),
        ("inf.csv", with_cell(&ok, &cols, 19, "qd1", "inf"), vec!["inf.csv", "row 21", "`qd1`", "finite"]),
        ("text.csv", with_cell(&ok, &cols, 30, "tau7", "n/a"), vec!["text.csv", "row 32", "`tau7`", "'n/a'"]),
        ("short.csv", log_text(20, &cols), vec!["short.csv", "20 rows", "at least 50"]),
        ("ragged.csv", with_cell(&ok, &cols, 20, "t", "0.2,1"), vec!["ragged.csv", "line 22"]),
    ];
    for (name, text, want) in cases {
        let e = read(name, text).expect_err(name);
        for w in want {
            assert!(e.contains(w), "{name}: `{w}` not in: {e}");
        }
    }
}

/// `harness calibrate --fit`: a log of a plant whose links, armature,
/// friction and actuator (deadzone, lag, derating, ripple) differ from
/// ci.toml's, fitted from ci.toml, gives back each parameter it calls
/// identifiable within 15 % (the tolerance; the ripple's phase within
/// 0.05 rad), says which it cannot separate or pin down, and the fitted
/// plant tracks like the true one in closed loop (figures in docs/logs.md).
#[test]
fn calibrate_fit_recovers_the_plant_a_log_came_from() {
    let d = tempdir();
    let ci = root().join("scenarios/ci.toml");
    let truth = format!(
        "base = {:?}\n[robot]\nmass_scale = [1.0, 1.0, 1.1, 0.9, 1.05, 1.0, 1.15]\n\
         armature = [0.14, 0.10, 0.12, 0.07, 0.05, 0.04, 0.10]\n[friction]\n\
         viscous = [1.2, 1.2, 0.72, 0.72, 0.144, 0.144, 0.144]\ncoulomb = [1.7, 1.7, 1.02, 1.02, 0.21, 0.21, 0.21]\n\
         stribeck = [3.3, 3.3, 2.0, 2.0, 0.44, 0.44, 0.44]\n\
         [actuator.deadzone]\nwidth = [1.3, 0.8, 0.7, 0.5, 0.12, 0.08, 0.11]\n\
         [actuator.lag]\ntime_constant = [0.013, 0.008, 0.012, 0.009, 0.011, 0.014, 0.007]\n\
         [actuator.derating]\nfraction = [0.25, 0.35, 0.3, 0.2, 0.3, 0.4, 0.3]\n\
         [actuator.ripple]\namplitude = [0.07, 0.09, 0.08, 0.1, 0.06, 0.08, 0.09]\n\
         phase = [0.3, 0.9, 1.5, 2.7, 3.6, 4.9, 5.4]\ncycles_per_rad = [1.0, 1.2, 1.0, 0.9, 1.0, 1.0, 1.1]\n",
        ci.display().to_string()
    );
    std::fs::write(d.path().join("true.toml"), &truth).unwrap();
    let o = run(d.path(), &["generate", "true.toml", "--log", "--out", "log.csv", "--rows", "6000", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(d.path(), &["calibrate", ci.to_str().unwrap(), "--fit", "log.csv", "--out", "fitted.toml"]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let sc = harness::scenario::Scenario::from_path(&d.path().join("true.toml")).unwrap();
    let f = &sc.file;
    let want = |group: &str, j: usize| -> f64 {
        match group {
            "robot.mass_scale" => f.robot.mass_scale.0[j],
            "robot.armature" => f.robot.armature.0[j],
            "friction.viscous" => f.friction.viscous.0[j],
            "friction.coulomb" => f.friction.coulomb.0[j],
            "friction.stribeck" => f.friction.stribeck.0[j],
            "friction.stribeck_velocity" => f.friction.stribeck_velocity.0[j],
            "actuator.deadzone.width" => f.actuator.deadzone.width.0[j],
            "actuator.lag.time_constant" => f.actuator.lag.time_constant.0[j],
            "actuator.derating.fraction" => f.actuator.derating.fraction.0[j],
            "actuator.ripple.amplitude" => f.actuator.ripple.amplitude.0[j],
            "actuator.ripple.phase" => f.actuator.ripple.phase.0[j],
            "actuator.ripple.cycles_per_rad" => f.actuator.ripple.cycles_per_rad.0[j],
            _ => panic!("unknown group {group}"),
        }
    };
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("fitted.toml.json")).unwrap()).unwrap();
    let params = side["fit"]["params"].as_array().unwrap();
    let actuator = side["fit"]["actuator"]["params"].as_array().unwrap();
    assert_eq!(actuator.len(), 42, "the actuator's 6 parameters per joint");
    let mut fitted = 0;
    for p in params.iter().chain(actuator) {
        let (g, j) = (p["group"].as_str().unwrap(), p["joint"].as_u64().unwrap() as usize);
        if p["fitted"] == true {
            let (v, t) = (p["value"].as_f64().unwrap(), want(g, j));
            let tol = if g == "actuator.ripple.phase" { 0.05 } else { 0.15 * t.abs() };
            assert!((v - t).abs() <= tol, "{g} joint {}: fitted {v}, true {t}", j + 1);
            fitted += 1;
        } else {
            assert!(!p["reason"].as_str().unwrap().is_empty(), "{g} joint {}: not fitted without a reason", j + 1);
        }
    }
    // every friction level, armature and actuator parameter is identifiable
    // from this motion (the log's joint torque is noise-free)
    let groups = ["friction.viscous", "friction.coulomb", "friction.stribeck", "robot.armature"];
    for g in groups.into_iter().chain(harness::eval::actuator_fit::GROUPS) {
        let n = params.iter().chain(actuator).filter(|p| p["group"] == g && p["fitted"] == true).count();
        assert_eq!(n, 7, "{g}: only {n} of 7 joints fitted");
    }
    assert!(fitted >= 32 + 42, "{fitted} of 84 parameters fitted");
    let nm = |k: &str| -> Vec<f64> {
        side["fit"]["actuator"][k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
    };
    for (j, (a, b)) in nm("nmse_scenario").iter().zip(nm("nmse_fitted")).enumerate() {
        assert!(b < 0.01 && b < a / 10.0, "joint {}: actuator replay nMSE {a} % with ci.toml's, {b} % fitted", j + 1);
    }
    let nm = |k: &str| -> Vec<f64> { side["fit"][k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
    for (j, (a, b)) in nm("nmse_scenario").iter().zip(nm("nmse_fitted")).enumerate() {
        assert!(b < 0.5 && b < a / 4.0, "joint {}: torque nMSE {a} % with ci.toml's values, {b} % fitted", j + 1);
    }
    // the overlay runs as is, and the fitted plant tracks like the true one
    let report = |name: &str| -> serde_json::Value {
        let out = format!("run_{name}");
        let o = run(d.path(), &["run", name, "--out", &out, "--no-rrd", "-q"]);
        assert!(o.status.code().is_some_and(|c| c <= 1), "{name}: {}", stderr(&o));
        let dir = d.path().join(out);
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
    };
    let (t, fit) = (report("true.toml"), report("fitted.toml"));
    let v = |r: &serde_json::Value| r["verdict"]["best_learned"]["over_best_model_based"].as_f64().unwrap();
    assert!((v(&fit) / v(&t) - 1.0).abs() <= 0.10, "verdict {} on the fitted plant, {} on the true", v(&fit), v(&t));
    // the controllers that identify nothing track within 3 % (measured: 0.5-1.1 %;
    // ci.toml's own values: 3-10 % off); the verdict measured 4.8 % apart over ci.toml's 3 seeds
    for c in ["pd", "gravity", "rigid_body"] {
        let rmse = |r: &serde_json::Value| r["tracking"][c]["rmse_rad"].as_f64().unwrap();
        let (a, b) = (rmse(&fit), rmse(&t));
        assert!((a / b - 1.0).abs() <= 0.03, "{c}: {a} rad on the fitted plant, {b} on the true");
    }
}

/// `calibrate --fit`'s bad input exits 2 naming what is wrong, and writes nothing.
#[test]
fn calibrate_fit_refuses_what_it_cannot_use() {
    let d = tempdir();
    let ci = root().join("scenarios/ci.toml");
    let ci = ci.to_str().unwrap();
    let cols: Vec<String> = columns().into_iter().filter(|c| !c.starts_with("tau")).collect();
    std::fs::write(d.path().join("no_tau.csv"), log_text(60, &cols)).unwrap();
    std::fs::write(d.path().join("ok.csv"), log_text(60, &columns())).unwrap();
    for (args, want) in [
        (vec!["--fit", "no_tau.csv", "--out", "f.toml"], vec!["no joint torque", "no_tau.csv"]),
        (vec!["--fit", "ok.csv", "--out", "f.txt"], vec!["--out FITTED.toml"]),
        (vec!["--fit", "ok.csv", "--out", "f.toml", "--params", "robot.masses"], vec!["--params", "robot.masses"]),
        (vec!["--params", "robot.armature"], vec!["--fit LOG"]),
        (
            vec!["--fit", "ok.csv", "--out", "f.toml", "--params", "actuator.lag.time_constant"],
            vec!["actuator.lag.time_constant", "no u1-u7", "ok.csv"],
        ),
        (vec!["--fit", "missing.csv", "--out", "f.toml"], vec!["missing.csv"]),
    ] {
        let mut a = vec!["calibrate", ci];
        a.extend(&args);
        let o = run(d.path(), &a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        for w in want {
            assert!(stderr(&o).contains(w), "{args:?}: `{w}` not in {}", stderr(&o));
        }
        assert!(!d.path().join("f.toml").exists(), "{args:?} wrote an overlay");
    }
}

/// The real SARCOS sample (q, qd, qdd, joint torque, no time) is read as a
/// log by `calibrate --fit`, and the overlay it writes loads as a scenario.
#[test]
fn calibrate_fit_reads_the_sarcos_sample_as_a_log() {
    let d = tempdir();
    let mat = sarcos_dir().join("sarcos_inv_test.mat");
    let f8 = figure8();
    let args = ["calibrate", f8.to_str().unwrap(), "--fit", mat.to_str().unwrap(), "--out", "s.toml", "--seed", "5"];
    let o = run(d.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("s.toml.json")).unwrap()).unwrap();
    assert_eq!(side["fit"]["rows"], 4449);
    // the test file is a 10-Hz subsample (its README): rows 0.1 s apart, not the scenario's 100 Hz
    let dt = side["row_period_s"].as_f64().unwrap();
    assert!((0.095..0.115).contains(&dt), "rows {dt} s apart");
    assert_eq!(side["seed"], 5, "--seed sets the plant's seed");
    let sc = harness::scenario::Scenario::from_path(&d.path().join("s.toml")).unwrap();
    // every value the overlay holds is one the scenario accepts: kept fits are physical
    assert!(sc.file.robot.mass_scale.0.iter().all(|s| (0.01..=10.0).contains(s)), "{:?}", sc.file.robot.mass_scale);
    assert!(sc.file.friction.viscous.0.iter().chain(&sc.file.friction.coulomb.0).all(|v| *v >= 0.0));
    // docs/results/sarcos_fit.md is what the fit prints today (the lines between the paths)
    let args = ["calibrate", f8.to_str().unwrap(), "--fit", mat.to_str().unwrap(), "--out", "sarcos_fit.toml"];
    let o = run(d.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = |text: &str| -> Vec<String> {
        let lines: Vec<&str> = text.lines().collect();
        let from = lines.iter().position(|l| l.starts_with("fitted on ")).expect("the table");
        let to = lines.iter().position(|l| l.starts_with("wrote ")).expect("the last line");
        lines[from..to].iter().map(|l| l.to_string()).collect()
    };
    let doc = std::fs::read_to_string(root().join("docs/results/sarcos_fit.md")).unwrap();
    assert_eq!(table(&stdout(&o)), table(&doc), "docs/results/sarcos_fit.md is not what calibrate --fit prints");
}
