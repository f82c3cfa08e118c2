//! The joint-torque channel and the inner torque loop, on real MuJoCo: what
//! the sensor reads on either side of the friction, the loop's response, the
//! oracle through the loop, and the CLI's targets.

use harness::control::reference::{build, ReferenceSection};
use harness::control::{run_closed_loop, tracking, Feedforward, LoopSettings};
use harness::sim::arm::NJ;
use harness::sim::effects::Nonlinearity;

use crate::common::*;

/// The shipped scenario's plant (every effect, stick-slip friction) with the
/// sensor after the friction or not and the torque loop at `loop_hz`.
fn shipped_plant(after_friction: bool, loop_hz: Option<f64>) -> harness::sim::plant::Plant {
    let arm = arm();
    let mut cfg = scenario().plant_config(&arm);
    cfg.nonlinearity.sensor_after_friction = after_friction;
    cfg.nonlinearity.torque_loop = loop_hz.map(|f| std::f64::consts::TAU * f);
    harness::sim::plant::Plant::new(&arm, cfg).unwrap()
}

#[test]
fn the_torque_sensor_reads_the_rigid_body_plus_friction_or_the_rigid_body_alone() {
    // while the joints move under commands outside the deadzone, the reading at the
    // actuator's output minus the friction, and the reading after the friction, are
    // the true rigid body's inverse dynamics of the step (MuJoCo's own mj_inverse)
    for after in [false, true] {
        let mut p = shipped_plant(after, None);
        p.reset(&Q0, &[0.5, -0.5, 0.5, -0.5, 0.5, -0.5, 0.5]);
        let mut with_friction = 0;
        for k in 0..200 {
            let u: [f64; NJ] = std::array::from_fn(|j| {
                [20.0, -25.0, 8.0, 10.0, 1.0, 1.0, 1.0][j] * (1.0 + 0.5 * (k as f64 * 0.03).sin())
            });
            let (q, qd) = (p.q(), p.qd());
            p.step(&u).unwrap();
            let mut rb = [0.0; NJ];
            p.true_inverse(&q, &qd, &p.qdd(), &mut rb);
            let (s, f) = (p.joint_torque(), p.friction_torque());
            for j in 0..NJ {
                let reading = if after { s[j] } else { s[j] - f[j] };
                assert!(
                    (reading - rb[j]).abs() < 1e-6 * (1.0 + rb[j].abs()),
                    "after friction {after}, step {k}, joint {j}: sensor {} vs rigid body {}",
                    reading,
                    rb[j]
                );
                if !after {
                    assert_eq!(s[j], p.applied_torque()[j], "the actuator-output sensor reads the applied torque");
                }
            }
            with_friction += f.iter().any(|v| v.abs() > 0.1) as usize;
        }
        // and the friction is real on most steps: the two sites differ by it
        assert!(with_friction > 150, "friction above 0.1 N m on {with_friction} of 200 steps");
        assert!(p.friction_torque().iter().any(|f| f.abs() > 0.1), "{:?}", p.friction_torque());
    }
}

#[test]
fn the_torque_loop_answers_a_step_like_a_first_order_system_of_its_bandwidth() {
    // lag only (10 ms): the loop cancels its pole, so a set-point step reaches
    // 1 − 1/e of its height near t = 1/ω_c and settles within a few time constants;
    // without the loop the same command reaches it at the lag's 10 ms
    let hz = 30.0;
    let wc = std::f64::consts::TAU * hz;
    let nl = Nonlinearity { lag: Some([0.01; NJ]), torque_loop: Some(wc), ..Nonlinearity::none() };
    let mut p = plant_with(nl, [0.0; 3]);
    p.reset(&Q0, &[0.0; NJ]);
    p.step(&[0.0; NJ]).unwrap(); // settled at the first set-point
    let target = [5.0, 5.0, 2.0, 2.0, 0.3, 0.3, 0.3];
    let dt = p.timestep();
    let mut crossed = [f64::NAN; NJ];
    let mut last = [0.0; NJ];
    for k in 1..=(10.0 / wc / dt) as usize {
        p.step(&target).unwrap();
        last = p.joint_torque();
        for j in 0..NJ {
            if crossed[j].is_nan() && last[j] >= (1.0 - (-1.0f64).exp()) * target[j] {
                crossed[j] = k as f64 * dt;
            }
        }
    }
    for j in 0..NJ {
        assert!(
            crossed[j] > 0.6 / wc && crossed[j] < 1.6 / wc,
            "joint {j}: 63 % at {} s, 1/ω_c = {} s",
            crossed[j],
            1.0 / wc
        );
        assert!((last[j] - target[j]).abs() < 0.01 * target[j], "joint {j}: settled at {} of {}", last[j], target[j]);
    }
}

#[test]
fn the_torque_loop_tracks_set_points_through_deadzone_ripple_and_derating() {
    // every shipped actuator effect on: the sensor follows a 1 Hz set-point with the loop
    // and misses it by the deadzone, ripple and derating without it
    let mut err = Vec::new();
    let arm = arm();
    for loop_hz in [Some(30.0), None] {
        let mut cfg = scenario().plant_config(&arm);
        cfg.gravity = [0.0; 3];
        cfg.nonlinearity.torque_loop = loop_hz.map(|f: f64| std::f64::consts::TAU * f);
        let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
        p.reset(&Q0, &[0.0; NJ]);
        let amp = [3.0, 3.0, 1.5, 1.5, 0.3, 0.3, 0.3];
        let (mut e2, mut s2) = (0.0, 0.0);
        for k in 0..1500 {
            let t = k as f64 * p.timestep();
            let u: [f64; NJ] = std::array::from_fn(|j| amp[j] * (std::f64::consts::TAU * t + j as f64).sin());
            p.step(&u).unwrap();
            if k >= 200 {
                let s = p.joint_torque();
                for j in 0..NJ {
                    e2 += (s[j] - u[j]).powi(2) / (amp[j] * amp[j]);
                    s2 += u[j] * u[j] / (amp[j] * amp[j]);
                }
            }
        }
        err.push((e2 / s2).sqrt());
    }
    assert!(err[0] < 0.1, "with the loop the set-point is missed by {:.3} of its RMS", err[0]);
    assert!(err[1] > 3.0 * err[0], "without the loop {:.3}, with it {:.3}", err[1], err[0]);
}

#[test]
fn the_oracle_inverts_the_torque_loop_and_tracks() {
    let sc = scenario();
    let (kp, kd) = (sc.file.controller.kp.0, sc.file.controller.kd.0);
    for after in [false, true] {
        let mut p = shipped_plant(after, Some(30.0));
        let rf = ReferenceSection { kind: "figure8".into(), name: Some("figure8".into()), ..Default::default() };
        let r = build(&rf, 1000.0, &mut p).unwrap();
        let ls = LoopSettings::exact(kp, kd, 1);
        let oracle = tracking(&run_closed_loop(&mut p, &r, &ls, &Feedforward::Oracle, "oracle"), &r);
        let rb = tracking(&run_closed_loop(&mut p, &r, &ls, &Feedforward::RigidBody, "rb"), &r);
        assert!(
            rb.rmse_rad > 5.0 * oracle.rmse_rad,
            "sensor after friction {after}: rigid body {} vs oracle {} rad",
            rb.rmse_rad,
            oracle.rmse_rad
        );
        assert!(oracle.rmse_rad < 0.01, "sensor after friction {after}: oracle {} rad", oracle.rmse_rad);
    }
}

#[test]
fn generate_writes_the_target_it_was_asked_for_and_says_so() {
    let dir = tempdir();
    let cwd = dir.path();
    let sc = figure8();
    let sc = sc.to_str().unwrap();
    for target in ["command", "joint_torque"] {
        let out = format!("{target}.csv");
        let o = run(cwd, &["generate", sc, "--out", &out, "--rows", "300", "--target", target, "-q"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let side: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(cwd.join(format!("{out}.json"))).unwrap()).unwrap();
        assert_eq!(side["target"], target);
        assert_eq!(side["rows"], 300);
    }
    let a = harness::data::Dataset::from_path(&cwd.join("command.csv")).unwrap();
    let b = harness::data::Dataset::from_path(&cwd.join("joint_torque.csv")).unwrap();
    // the same movement (positions measured with the same noise draws), other torque columns
    assert_eq!(a.inputs[..NJ], b.inputs[..NJ]);
    assert_ne!(a.targets, b.targets);
    let o = run(cwd, &["generate", sc, "--out", "x.csv", "--rows", "300", "--target", "force", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--target: expected command or joint_torque, got 'force'"), "{}", stderr(&o));
    assert!(!cwd.join("x.csv").exists());
    // the sidecar is an output too: it is not replaced without --force
    std::fs::remove_file(cwd.join("command.csv")).unwrap();
    let o = run(cwd, &["generate", sc, "--out", "command.csv", "--rows", "300", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("output exists"), "{}", stderr(&o));
}

#[test]
fn calibrate_exits_1_when_a_band_is_missed_and_writes_its_files() {
    let dir = tempdir();
    let cwd = dir.path();
    let sc = figure8();
    let data = sarcos_dir();
    let args = [
        "calibrate",
        sc.to_str().unwrap(),
        "--out",
        "cal",
        "--sarcos",
        data.to_str().unwrap(),
        "--models",
        "linear",
        "--splits",
        "1",
        "--split",
        "random,contiguous",
        "-q",
    ];
    // a std band of ±1 % no recording of another arm meets
    let mut strict: Vec<&str> = args.to_vec();
    strict.extend(["--std-band", "0.01"]);
    let o = run(cwd, &strict);
    assert_eq!(o.status.code(), Some(1), "{}\n{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("contiguous split") && out.contains("random split"), "{out}");
    assert!(out.contains("missed:") && out.contains("std torque joint"), "{out}");
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("cal/calibration.json")).unwrap()).unwrap();
    assert_eq!(c["pass"], false);
    assert_eq!(c["rows"], 4449);
    assert_eq!(c["keep_every"], 10);
    for set in ["real", "command", "joint_torque"] {
        let m = &c["nmse"][set]["random"][0];
        assert_eq!(m["model"], "linear", "{set}");
        assert!(m["nmse_mean"].as_f64().unwrap() > 0.0, "{set}");
        assert_eq!(c["std"][set].as_array().unwrap().len(), 28, "{set}");
    }
    assert!(c["checks"].as_array().unwrap().iter().any(|k| k["pass"] == false));
    assert!(std::fs::metadata(cwd.join("cal/calibration.png")).unwrap().len() > 10_000);
    // outputs are not replaced without --force
    let o = run(cwd, &args);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("output exists"), "{}", stderr(&o));
}
