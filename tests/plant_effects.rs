//! The effects that make the plant harder than a static regressor's function
//! class, on real MuJoCo: actuator lag, stick-slip friction, measured
//! (differentiated) accelerations, payload; the oracle with all of them on.

use harness::control::reference::{build, ReferenceSection};
use harness::control::{run_closed_loop, tracking, Feedforward, LoopSettings};
use harness::data::sensors::Butterworth2;
use harness::sim::arm::NJ;
use harness::sim::effects::{Friction, Nonlinearity};

use crate::common::*;

fn lag_only(t: f64) -> Nonlinearity {
    Nonlinearity { lag: Some([t; NJ]), ..Nonlinearity::none() }
}

fn stick_slip() -> Nonlinearity {
    Nonlinearity {
        friction: Some(Friction {
            viscous: [0.5; NJ],
            coulomb: [1.5, 1.5, 1.0, 1.0, 0.2, 0.2, 0.2],
            stribeck: [2.5, 2.5, 1.6, 1.6, 0.35, 0.35, 0.35],
            stribeck_velocity: [0.15; NJ],
            smoothing_velocity: 0.05,
            stick_velocity: Some(1e-3),
        }),
        ..Nonlinearity::none()
    }
}

#[test]
fn the_actuator_lag_step_response_reaches_63_percent_at_t() {
    let t = 0.01;
    let mut p = plant_with(lag_only(t), [0.0; 3]);
    p.reset(&Q0, &[0.0; NJ]);
    p.step(&[0.0; NJ]).unwrap(); // the lag settles at the first command
    let u = [10.0, 10.0, 5.0, 5.0, 1.0, 1.0, 1.0];
    let steps = (t / p.timestep()).round() as usize;
    let mut at_t = [0.0; NJ];
    for k in 1..=5 * steps {
        p.step(&u).unwrap();
        if k == steps {
            at_t = p.applied_torque();
        }
    }
    for j in 0..NJ {
        let frac = at_t[j] / u[j];
        assert!((frac - 0.632).abs() < 0.05 * 0.632, "joint {j}: {frac} of the step at T");
        // and it settles
        assert!((p.applied_torque()[j] / u[j] - 1.0).abs() < 0.01, "joint {j}");
    }
}

#[test]
fn stiction_holds_a_joint_below_breakaway_and_lets_it_go_above() {
    let fs = stick_slip().friction.unwrap().stribeck;
    for (scale, moves) in [(0.8, false), (1.2, true)] {
        let mut p = plant_with(stick_slip(), [0.0; 3]);
        p.reset(&Q0, &[0.0; NJ]);
        let mut u = [0.0; NJ];
        u[0] = scale * fs[0];
        u[3] = -scale * fs[3];
        for _ in 0..1000 {
            p.step(&u).unwrap();
        }
        let q = p.q();
        let d0 = (q[0] - Q0[0]).abs();
        let d3 = (q[3] - Q0[3]).abs();
        if moves {
            assert!(d0 > 0.05 && d3 > 0.05, "above breakaway the joints move: {d0} {d3} rad");
        } else {
            assert!(d0 < 1e-4 && d3 < 1e-4, "below breakaway the joints stay: {d0} {d3} rad");
            let drift = q.iter().zip(&Q0).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(drift < 1e-4, "every joint stays: {drift} rad");
        }
    }
    // holding joints at rest is solved on the stack: stepping allocates nothing
    let mut p = plant_with(stick_slip(), [0.0; 3]);
    p.reset(&Q0, &[0.0; NJ]);
    p.step(&[0.0; NJ]).unwrap();
    let before = crate::alloc_count::allocations();
    for _ in 0..100 {
        p.step(&[0.5; NJ]).unwrap();
    }
    assert_eq!(crate::alloc_count::allocations(), before, "a stick-slip step allocated");
    // the smooth model creeps under the same torque (the difference stick-slip makes)
    let mut smooth = stick_slip();
    smooth.friction.as_mut().unwrap().stick_velocity = None;
    let mut p = plant_with(smooth, [0.0; 3]);
    p.reset(&Q0, &[0.0; NJ]);
    let mut u = [0.0; NJ];
    u[0] = 0.8 * fs[0];
    for _ in 0..1000 {
        p.step(&u).unwrap();
    }
    assert!((p.q()[0] - Q0[0]).abs() > 1e-3, "smooth friction creeps");
}

#[test]
fn the_payload_adds_m_g_r_at_the_shoulder() {
    let arm = arm();
    let sc = scenario();
    let m = 2.0;
    let offset = [0.0, 0.0, 0.05];
    let mut cfg = sc.plant_config(&arm);
    cfg.nonlinearity = Nonlinearity::none();
    cfg.payload = Some((m, offset));
    // the description is the true arm here: the payload is the only difference
    cfg.nominal_error = None;
    let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
    let q = Q0;
    let zero = [0.0; NJ];
    let (mut with, mut without) = ([0.0; NJ], [0.0; NJ]);
    harness::control::oracle::inverse(&mut p, &q, &zero, &zero, &mut with);
    p.rigid_body_inverse(&q, &zero, &zero, &mut without);
    // the payload point: the tool point plus the offset in the tool frame
    p.reset(&q, &zero);
    let (ee, rot) = p.ee_pose();
    let x: [f64; 3] = std::array::from_fn(|i| ee[i] + (0..3).map(|c| rot[3 * i + c] * offset[c]).sum::<f64>());
    // joint 1's axis in the world: its origin is the base frame's child pose
    let j = &arm.joints[0];
    let r0 = nalgebra::UnitQuaternion::from_euler_angles(j.origin.rpy[0], j.origin.rpy[1], j.origin.rpy[2]);
    let axis = r0 * nalgebra::Vector3::from(j.axis);
    let lever = nalgebra::Vector3::from(x) - nalgebra::Vector3::from(j.origin.xyz);
    let force = nalgebra::Vector3::new(0.0, 0.0, -9.81 * m);
    // the motor must hold the payload's moment: −axis·(r × F)
    let expected = -axis.dot(&lever.cross(&force));
    let got = with[0] - without[0];
    assert!(expected.abs() > 0.5, "a meaningful lever: {expected} N m");
    assert!((got - expected).abs() < 0.01 * expected.abs(), "payload torque {got} vs m g r {expected}");
}

#[test]
fn differentiated_accelerations_carry_the_filters_lag() {
    // one sine per joint at 1 Hz, no noise: the recorded qdd is the exact one
    // delayed by one control tick (backward difference) and passed through the
    // Butterworth filter, so its error is |1 − H(f)·e^{−jωΔ}|² of the signal
    let d = tempdir();
    // the light arm's suite (one frequency scale for every joint), overlaid
    let light = root().join("scenarios/figure8_light.toml");
    let f = 1.0;
    let sc_text = format!(
        "base = {:?}\n\n[data]\nepisode_s = 10.0\n\n[data.excitation]\nsines = 1\nfreq_min_hz = {f}\nfreq_max_hz = {f}\n\
         speed_min = 1.0\nlissajous_fraction = 0.0\n\n[data.noise]\nq = 0.0\nqd = 0.0\n\n\
         [data.sensors]\n# the online estimate: its lag is what this test measures (zero phase: tests/fair_fight.rs)\n\
         filter = \"causal\"\n",
        light.display().to_string()
    );
    let p = d.path().join("sine.toml");
    std::fs::write(&p, sc_text).unwrap();
    let sc = harness::scenario::Scenario::from_path(&p).unwrap();
    assert_eq!(sc.file.data.sensors.acceleration, "differentiated", "the shipped scenario differentiates");
    assert!(sc.file.data.episode_s == 10.0 && sc.file.data.sensors.filter == "causal", "10 s causal episodes");
    let mut plant = plant_with(Nonlinearity::none(), G);
    let (ds, exact) = harness::data::generate::generate_with_exact(
        &sc.file.data,
        &mut plant,
        &harness::data::generate::GenerateOptions { rows: 2000, seed: 5 },
        &mut |_, _| {},
    )
    .unwrap();
    let fs = sc.file.data.control_rate_hz;
    let (gain, phase) = Butterworth2::new(20.0, fs).response(f, fs);
    let w = std::f64::consts::TAU * f / fs;
    let (re, im) = (gain * (phase - w).cos(), gain * (phase - w).sin());
    let predicted = 100.0 * ((1.0 - re).powi(2) + im * im);
    // rows after each episode's 1 s ramp (the sine then has a constant amplitude)
    let rows: Vec<usize> = (0..ds.len()).filter(|i| i % 1000 >= 200).collect();
    for j in [0, 3] {
        let (mut se, mut ss) = (0.0, 0.0);
        for &i in &rows {
            let e = ds.input(i)[2 * NJ + j] - exact[i * NJ + j];
            se += e * e;
            ss += exact[i * NJ + j].powi(2);
        }
        let got = 100.0 * se / ss;
        assert!(
            (got - predicted).abs() < 0.25 * predicted,
            "joint {j}: measured qdd error {got:.3} % vs the filter's {predicted:.3} %"
        );
    }
    assert!(predicted > 0.1, "the filter's lag is visible: {predicted} %");
}

#[test]
fn the_oracle_recovers_recorded_commands_with_every_effect_on() {
    // drive the plant with commands outside deadzone and saturation while every
    // joint moves (no joint in the stick window): from the recorded states
    // (previous and current), the oracle's discrete lag inverse gives back the
    // commands to rounding
    let arm = arm();
    let sc = scenario();
    let mut cfg = sc.plant_config(&arm);
    let mut nl = cfg.nonlinearity.clone();
    nl.lag = Some([0.01; NJ]);
    if let Some(f) = &mut nl.friction {
        f.stick_velocity = Some(1e-3);
    }
    cfg.nonlinearity = nl;
    cfg.payload = Some((1.5, [0.0, 0.0, 0.05]));
    let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
    p.reset(&Q0, &[0.5, -0.5, 0.5, -0.5, 0.5, -0.5, 0.5]);
    let dead = p.nonlinearity().deadzone.unwrap();
    let dt = p.timestep();
    let mut prev: Option<([f64; NJ], [f64; NJ], [f64; NJ])> = None;
    let mut checked = 0;
    for k in 0..300 {
        let u: [f64; NJ] = std::array::from_fn(|j| {
            let g = [20.0, -25.0, 8.0, 10.0, 1.0, 1.0, 1.0][j];
            g + (2.0 * dead[j] + 1.0) * ((k as f64) * 0.02 + j as f64).sin()
        });
        let (q, qd) = (p.q(), p.qd());
        p.step(&u).unwrap();
        let now = (q, qd, p.qdd());
        let moving = qd.iter().all(|v| v.abs() > 1e-2) && u.iter().zip(&dead).all(|(v, d)| v.abs() > *d + 0.1);
        if let (Some(pr), true) = (prev, moving && k > 0) {
            let mut u_or = [0.0; NJ];
            let sat = harness::control::oracle::command(
                &mut p,
                (&pr.0, &pr.1, &pr.2),
                (&now.0, &now.1, &now.2),
                dt,
                &mut u_or,
            );
            assert_eq!(sat, [false; NJ]);
            for j in 0..NJ {
                assert!(
                    (u_or[j] - u[j]).abs() < 1e-6 * (1.0 + u[j].abs()),
                    "step {k} joint {j}: {} vs {}",
                    u_or[j],
                    u[j]
                );
            }
            checked += 1;
        }
        // the lag's recursion needs an exact previous state: only consecutive moving steps count
        prev = if moving { Some(now) } else { None };
    }
    assert!(checked > 50, "{checked} steps checked");
}

#[test]
fn the_oracle_tracks_with_every_effect_on() {
    // lag, deadzone, derating, ripple, saturation, payload; smooth and stick-slip friction,
    // on the light arm (figure8_light.toml), whose friction the factors below were measured
    // with (the calibrated arm's, at 0.7 of it, leaves the oracle 2.3x worse with stick-slip)
    let arm = light_arm();
    let sc = light_scenario();
    let mut oracle_rmse = std::collections::BTreeMap::new();
    for stick in [false, true] {
        let mut cfg = sc.plant_config(&arm);
        let mut nl = cfg.nonlinearity.clone();
        nl.lag = Some([0.01; NJ]);
        if let Some(f) = &mut nl.friction {
            f.stick_velocity = stick.then_some(1e-3);
        }
        cfg.nonlinearity = nl;
        cfg.payload = Some((1.5, [0.0, 0.0, 0.05]));
        let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
        for kind in ["figure8", "point_to_point"] {
            let rf = ReferenceSection { kind: kind.into(), name: Some(kind.into()), ..Default::default() };
            let r = build(&rf, 1000.0, &mut p).unwrap();
            let (kp, kd) = (sc.file.controller.kp.0, sc.file.controller.kd.0);
            let oracle = tracking(
                &run_closed_loop(&mut p, &r, &LoopSettings::exact(kp, kd, 1), &Feedforward::Oracle, "oracle"),
                &r,
            );
            let rb = tracking(
                &run_closed_loop(&mut p, &r, &LoopSettings::exact(kp, kd, 1), &Feedforward::RigidBody, "rb"),
                &r,
            );
            // whatever the friction, the exact inverse is an order of magnitude better than
            // the rigid body, which knows neither friction, actuator nor payload
            assert!(
                rb.rmse_rad > 10.0 * oracle.rmse_rad,
                "{kind}, stick-slip {stick}: rigid body {} vs oracle {}",
                rb.rmse_rad,
                oracle.rmse_rad
            );
            oracle_rmse.insert((kind, stick), oracle.rmse_rad);
        }
    }
    for kind in ["figure8", "point_to_point"] {
        let (smooth, stick) = (oracle_rmse[&(kind, false)], oracle_rmse[&(kind, true)]);
        // smooth friction: the reference's central differences against MuJoCo's
        // semi-implicit Euler step leave errors of order dt²·q⃛ (1e-5 rad); the lag's
        // discrete inverse is exact
        assert!(smooth < 5e-4, "{kind}: oracle RMSE {smooth} rad with smooth friction");
        // dry friction's discontinuity cannot be inverted from the reference alone: where a
        // joint's velocity reverses it sticks until the low-gain PD builds up the breakaway
        // torque (the physics of stiction), so with stick-slip on the oracle tracks several
        // times worse than with the smooth model (README: ~2e-3 against 1e-4 rad)
        assert!(stick > 3.0 * smooth, "{kind}: oracle {stick} rad with stick-slip, {smooth} rad with smooth friction");
    }
}

#[test]
fn the_static_oracle_is_the_oracle_without_history_and_measurably_worse_with_it() {
    let arm = arm();
    let sc = scenario();
    let (kp, kd) = (sc.file.controller.kp.0, sc.file.controller.kd.0);
    let base = {
        let mut cfg = sc.plant_config(&arm);
        cfg.payload = Some((1.5, [0.0, 0.0, 0.05]));
        cfg
    };
    assert!(base.nominal_error.as_ref().is_some_and(|e| !e.unmodelled.is_empty()), "the unmodelled bodies are on");
    for kind in ["figure8", "point_to_point"] {
        let rf = ReferenceSection { kind: kind.into(), name: Some(kind.into()), ..Default::default() };
        // history off: no lag, friction that never sticks; deadzone, derating, ripple,
        // saturation, payload and unmodelled bodies on
        let mut cfg = base.clone();
        cfg.nonlinearity.lag = None;
        if let Some(f) = &mut cfg.nonlinearity.friction {
            f.stick_velocity = None;
        }
        let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
        let r = build(&rf, 1000.0, &mut p).unwrap();
        let ls = LoopSettings::exact(kp, kd, 1);
        let a = run_closed_loop(&mut p, &r, &ls, &Feedforward::Oracle, "oracle");
        let b = run_closed_loop(&mut p, &r, &ls, &Feedforward::StaticOracle, "static_oracle");
        assert!(a.diverged.is_none() && b.diverged.is_none());
        let du =
            a.u_ff.iter().zip(&b.u_ff).flat_map(|(x, y)| (0..NJ).map(move |j| (x[j] - y[j]).abs())).fold(0.0, f64::max);
        let dq = a.q.iter().zip(&b.q).flat_map(|(x, y)| (0..NJ).map(move |j| (x[j] - y[j]).abs())).fold(0.0, f64::max);
        assert!(
            du < 1e-9 && dq < 1e-12,
            "{kind}: static oracle differs from the oracle without history: {du} N m, {dq} rad"
        );
        // the lag on (friction smooth, so the oracle's inverse stays exact): the static
        // inverse, read ahead by the lag, cannot invert the lag's dynamics
        let mut cfg = base.clone();
        if let Some(f) = &mut cfg.nonlinearity.friction {
            f.stick_velocity = None;
        }
        let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
        let r = build(&rf, 1000.0, &mut p).unwrap();
        let oracle = tracking(&run_closed_loop(&mut p, &r, &ls, &Feedforward::Oracle, "oracle"), &r).rmse_rad;
        let ahead = LoopSettings { preview: 10, ..ls.clone() };
        let st = tracking(&run_closed_loop(&mut p, &r, &ahead, &Feedforward::StaticOracle, "s"), &r).rmse_rad;
        assert!(st > 2.0 * oracle, "{kind}: static oracle {st} rad vs oracle {oracle} rad with the lag");
        // and sticking on too: neither inverse is exact where joints reverse (the oracle's
        // lag inverse turns the friction's jump into a spike), but the static one stays far
        // better than the description's rigid body
        let mut p = harness::sim::plant::Plant::new(&arm, base.clone()).unwrap();
        let st = tracking(&run_closed_loop(&mut p, &r, &ahead, &Feedforward::StaticOracle, "s"), &r).rmse_rad;
        let rb = tracking(&run_closed_loop(&mut p, &r, &ahead, &Feedforward::RigidBody, "rb"), &r).rmse_rad;
        assert!(st < 0.5 * rb, "{kind}: static oracle {st} rad vs the description's rigid body {rb} rad");
    }
}
