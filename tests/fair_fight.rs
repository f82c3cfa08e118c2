//! What makes the comparison fair: the nominal model's error, offline data
//! processed without lag, the feedforward's preview and its identified delay,
//! feedback that measures like the robot.

use harness::control::delay::identify_delay;
use harness::control::reference::{build, ReferenceSection};
use harness::control::{run_closed_loop, tracking, Feedforward, LoopSettings};
use harness::data::{align, Dataset};
use harness::sim::arm::NJ;
use harness::sim::effects::Nonlinearity;
use harness::sim::plant::Plant;

use crate::common::*;

fn error_section() -> harness::sim::nominal::NominalErrorSection {
    let mut e = scenario().file.nominal.error.clone();
    e.enabled = true;
    e
}

#[test]
fn the_error_scale_scales_one_draw_and_zero_is_an_exact_description() {
    let arm = arm();
    let sec = error_section();
    let one = sec.draw(&arm, 7).unwrap();
    let mut twice = sec.clone();
    twice.scale = 2.0;
    let two = twice.draw(&arm, 7).unwrap();
    for i in 0..NJ {
        // the same normal draw, twice as far from 1 (unless clamped at 0.3 / 3)
        let (a, b) = (one.mass[i] - 1.0, two.mass[i] - 1.0);
        if two.mass[i] > 0.3 && two.mass[i] < 3.0 {
            assert!(
                (b - 2.0 * a).abs() < 1e-12,
                "link {i}: mass factor {} at scale 1, {} at 2",
                one.mass[i],
                two.mass[i]
            );
        }
        for k in 0..3 {
            assert!((two.com[i][k] - 2.0 * one.com[i][k]).abs() < 1e-12);
        }
    }
    assert_eq!(one.unmodelled.len(), two.unmodelled.len());
    for (a, b) in one.unmodelled.iter().zip(&two.unmodelled) {
        assert!((b.mass - 2.0 * a.mass).abs() < 1e-12 && a.at == b.at, "the same bodies, twice the mass");
    }
    let mut zero = sec.clone();
    zero.scale = 0.0;
    let z = zero.draw(&arm, 7).unwrap();
    assert!(z.unmodelled.is_empty());
    assert!((0..NJ).all(|i| z.mass[i] == 1.0 && z.inertia[i] == 1.0 && z.armature[i] == 1.0 && z.com[i] == [0.0; 3]));
    let mut bad = sec.clone();
    bad.scale = -1.0;
    let e = bad.check().unwrap_err().to_string();
    assert!(e.contains("nominal.error.scale"), "{e}");
}

#[test]
fn the_nominal_error_is_drawn_per_seed_and_leaves_the_oracle_exact() {
    // on the light arm, where the 2 % below was measured (on the calibrated arm the
    // same drawn error is 0.85 % of the torque at this state)
    let arm = light_arm();
    let sec = error_section();
    let (a, b) = (sec.draw(&arm, 7).unwrap(), sec.draw(&arm, 8).unwrap());
    assert_eq!(sec.draw(&arm, 7).unwrap(), a, "the same seed draws the same error");
    assert_ne!(a, b, "another seed draws another error");
    let mut off = sec.clone();
    off.enabled = false;
    assert!(off.draw(&arm, 7).is_none());
    // the nominal model then predicts the true rigid body's torque with an error, the oracle does not
    let sc = light_scenario();
    let mut cfg = sc.plant_config(&arm);
    cfg.nonlinearity = Nonlinearity::none();
    cfg.nominal_error = Some(a.clone());
    let mut p = Plant::new(&arm, cfg).unwrap();
    let (q, qd, qdd) = (Q0, [0.5; NJ], [2.0; NJ]);
    let (mut nominal, mut truth) = ([0.0; NJ], [0.0; NJ]);
    p.rigid_body_inverse(&q, &qd, &qdd, &mut nominal);
    p.true_inverse(&q, &qd, &qdd, &mut truth);
    let rel = (0..NJ).map(|j| (nominal[j] - truth[j]).abs()).sum::<f64>() / truth.iter().map(|t| t.abs()).sum::<f64>();
    assert!(rel > 0.02, "the description must be off by the drawn error: {rel:.4}");
    assert!(!a.unmodelled.is_empty(), "the shipped level includes bodies the description lacks");
    // the oracle tracks as well as without the error: it inverts the true plant, unmodelled bodies included
    let r = figure8_reference(&mut p);
    let ls = LoopSettings::exact(sc.file.controller.kp.0, sc.file.controller.kd.0, 1);
    let with = tracking(&run_closed_loop(&mut p, &r, &ls, &Feedforward::Oracle, "oracle"), &r).rmse_rad;
    let rb = tracking(&run_closed_loop(&mut p, &r, &ls, &Feedforward::RigidBody, "rb"), &r).rmse_rad;
    assert!(with < 1e-4, "oracle with the nominal error: {with:e} rad");
    assert!(rb > 10.0 * with, "the erroneous nominal model tracks worse: {rb:e} rad");
    // `[nominal] mass_scale` still scales the (erroneous) description
    let mut cfg = sc.plant_config(&arm);
    cfg.nominal_error = Some(a);
    let base = Plant::new(&arm, cfg.clone()).unwrap().nominal_description().0.links[3].mass;
    cfg.nominal_mass_scale[3] = 1.5;
    let scaled = Plant::new(&arm, cfg).unwrap().nominal_description().0.links[3].mass;
    assert!((scaled - 1.5 * base).abs() < 1e-12, "{scaled} vs 1.5 × {base}");
}

#[test]
fn aligning_rows_pairs_the_command_with_the_later_state_within_each_episode() {
    // inputs that are the row's time, targets its index; two episodes of 5 rows
    let rows: Vec<[f64; 28]> =
        (0..10).map(|i| std::array::from_fn(|c| if c < 21 { i as f64 * 0.01 } else { i as f64 })).collect();
    let mut ds = Dataset::from_rows(&rows);
    ds.episode = vec![0, 0, 0, 0, 0, 1, 1, 1, 1, 1];
    let a = align(&ds, 0.015, 0.01);
    // 1.5 rows ahead: each episode loses its last two rows
    assert_eq!(a.len(), 6);
    assert_eq!(a.episode, vec![0, 0, 0, 1, 1, 1]);
    for (k, &i) in [0usize, 1, 2, 5, 6, 7].iter().enumerate() {
        assert_eq!(a.target(k)[0], i as f64, "the command stays");
        assert!((a.input(k)[0] - (i as f64 * 0.01 + 0.015)).abs() < 1e-12, "the state is 15 ms later");
    }
    assert_eq!(align(&ds, 0.0, 0.01), ds);
}

#[test]
fn the_identified_delay_follows_the_actuator_lag() {
    // exact accelerations and no noise: the delay that best explains the rows is
    // the plant's lag (10 ms) with it, and about nothing without it
    let sc = exact_data_scenario();
    let delay = |lag: Option<[f64; NJ]>| {
        let mut p = plant_with(Nonlinearity { lag, ..Nonlinearity::none() }, G);
        let ds = generate_with(&sc, &mut p, 3000, 4);
        let rows: Vec<usize> = (0..ds.len()).collect();
        let (desc, armature) = p.nominal_description();
        identify_delay(desc, armature, G, &ds, &rows, 0.01, 0.02, 1e-6, 3000).unwrap()
    };
    let with = delay(Some([0.01; NJ]));
    let without = delay(None);
    assert!((0.006..=0.016).contains(&with.delay_s), "with a 10 ms lag: {:?}", with.curve);
    assert!(without.delay_s <= 0.004, "without lag: {:?}", without.curve);
}

#[test]
fn zero_phase_processing_removes_the_filters_lag_from_the_data() {
    // the recorded acceleration against MuJoCo's, causal and zero-phase, on the shipped sensors
    let mut sc = scenario();
    let err = |filter: &str, sc: &mut harness::scenario::Scenario| {
        sc.file.data.sensors.filter = filter.into();
        let mut p = plant();
        let opt = harness::data::generate::GenerateOptions { rows: 2000, seed: 3 };
        let (ds, exact) =
            harness::data::generate::generate_with_exact(&sc.file.data, &mut p, &opt, &mut |_, _| {}).unwrap();
        let measured: Vec<f64> = (0..ds.len()).flat_map(|i| ds.input(i)[2 * NJ..].to_vec()).collect();
        let var = harness::data::metrics::variance_per_joint(&exact);
        harness::data::metrics::mean(&harness::data::metrics::nmse_percent(&measured, &exact, &var))
    };
    let causal = err("causal", &mut sc);
    let zero = err("zero_phase", &mut sc);
    assert!(zero < 0.5 * causal, "acceleration nMSE: causal {causal:.2} %, zero phase {zero:.2} %");
}

#[test]
fn measured_feedback_is_the_same_draw_for_every_controller() {
    let sc = scenario();
    let mut p = static_plant();
    let r = figure8_reference(&mut p);
    let exact = LoopSettings::exact(sc.file.controller.kp.0, sc.file.controller.kd.0, 1);
    let noisy = LoopSettings { noise_q: 2e-4, noise_qd: 3e-3, noise_seed: 11, ..exact.clone() };
    let a = run_closed_loop(&mut p, &r, &noisy, &Feedforward::None, "pd");
    let b = run_closed_loop(&mut p, &r, &noisy, &Feedforward::None, "pd");
    let c = run_closed_loop(&mut p, &r, &exact, &Feedforward::None, "pd");
    assert_eq!(a.u, b.u, "the same seed gives the same measurements");
    let d: f64 = a.u_fb.iter().zip(&c.u_fb).map(|(x, y)| (x[0] - y[0]).abs()).fold(0.0, f64::max);
    // kd·3e-3 rad/s + kp·2e-4 rad of noise on joint 1 is ~0.03 N m: visible in the feedback
    assert!(d > 0.01, "the noise reaches the feedback: {d}");
}

#[test]
fn the_measured_posture_reads_the_previewed_reference_moved_by_the_tracking_error() {
    use harness::control::Posture;
    let mut p = plant();
    let rf = ReferenceSection { kind: "circle".into(), name: Some("c".into()), ..Default::default() };
    let r = build(&rf, 1000.0, &mut p).unwrap();
    let (k, preview) = (1500, 10);
    let qm: [f64; NJ] = std::array::from_fn(|j| r.q[k][j] + 0.05 * (j as f64 - 3.0));
    let (mut x, mut res) = ([0.0; 3 * NJ], [0.0; NJ]);
    let ff = Feedforward::RigidBody;
    let mut mem = ff.fresh_memory(1);
    let (mut got, mut want) = ([0.0; NJ], [0.0; NJ]);
    ff.at(&mut p, &r, k, preview, Posture::Measured, Some(&qm), &mut x, &mut res, &mut mem, &mut got);
    let shifted: [f64; NJ] = std::array::from_fn(|j| r.q[k + preview][j] + qm[j] - r.q[k][j]);
    p.rigid_body_inverse(&shifted, &r.qd[k + preview], &r.qdd[k + preview], &mut want);
    assert_eq!(got, want);
    // at the desired posture the measurement does not enter
    ff.at(&mut p, &r, k, preview, Posture::Desired, Some(&qm), &mut x, &mut res, &mut mem, &mut got);
    p.rigid_body_inverse(&r.q[k + preview], &r.qd[k + preview], &r.qdd[k + preview], &mut want);
    assert_eq!(got, want);
}

#[test]
fn at_a_bent_elbow_the_low_gains_lose_the_arm_unless_the_feedforward_reads_the_measured_posture() {
    // a circle seed 203 of figure8.toml drew (elbow at 1.77 rad), the erroneous
    // description of that seed, the shipped gains: there gravity's negative stiffness
    // leaves the humeral-rotation and elbow pair ~9 of its 30 N m/rad (docs/run.md), and
    // the description's feedforward error moves the arm far (harness run: 0.45 rad);
    // with the same model read at the measured posture its ∂g/∂q cancels the plant's
    use harness::control::Posture;
    let sc = scenario();
    let arm = arm();
    let mut cfg = sc.plant_config(&arm);
    cfg.nominal_error = sc.file.nominal.error.draw(&arm, 203);
    let mut p = Plant::new(&arm, cfg).unwrap();
    let rf = ReferenceSection {
        kind: "circle".into(),
        name: Some("drawn".into()),
        width: 0.2067,
        height: 0.2067,
        plane_rpy: [-0.4919, -1.1041, 1.0692],
        period_s: 4.56,
        cycles: 2.0,
        ramp_s: 1.0,
        posture: harness::sim::settings::PerJoint([0.5145, -0.6454, 0.3445, 1.7687, -0.5041, -0.0958, -0.2905]),
        ..Default::default()
    };
    let r = build(&rf, 1000.0, &mut p).unwrap();
    let c = &sc.file.controller;
    let base = LoopSettings { preview: 10, ..LoopSettings::exact(c.kp.0, c.kd.0, 1) };
    let worst = |p: &mut Plant, posture| {
        let ls = LoopSettings { posture, ..base.clone() };
        tracking(&run_closed_loop(p, &r, &ls, &Feedforward::RigidBody, "rigid_body"), &r).max_abs_rad
    };
    let (desired, measured) = (worst(&mut p, Posture::Desired), worst(&mut p, Posture::Measured));
    assert!(desired > 0.3, "desired posture: largest joint error {desired:.3} rad");
    assert!(measured < 0.7 * desired, "measured posture: {measured:.3} rad against {desired:.3}");
}

#[test]
fn a_rollouts_poses_are_those_of_its_states_bit_for_bit() {
    // the end effector and links of each tick come from the step's own kinematics
    // pass; a pass of their own at the tick's state gives the same bits
    let sc = scenario();
    let mut p = plant();
    let r = figure8_reference(&mut p);
    for substeps in [1, 2] {
        let ls = LoopSettings::exact(sc.file.controller.kp.0, sc.file.controller.kd.0, substeps);
        let ro = run_closed_loop(&mut p, &r, &ls, &Feedforward::RigidBody, "rigid_body");
        assert!(ro.diverged.is_none());
        assert_eq!((ro.ee.len(), ro.links.len()), (r.len(), r.len()), "one pose per tick");
        let mut moved: f64 = 0.0;
        for k in 0..ro.len() {
            let (ee, links) = p.poses_at(&ro.q[k]);
            assert_eq!(ee, ro.ee[k], "substeps {substeps}, tick {k}: end effector");
            assert_eq!(links, ro.links[k], "substeps {substeps}, tick {k}: links");
            moved = moved.max((0..3).map(|i| (ee[i] - ro.ee[0][i]).abs()).fold(0.0, f64::max));
        }
        assert!(moved > 0.05, "the end effector moves along the reference: {moved} m");
    }
}

/// The default figure-eight, sampled at 1 kHz on `p`.
fn figure8_reference(p: &mut Plant) -> harness::data::motion::Sampled {
    let rf = ReferenceSection { kind: "figure8".into(), name: Some("f".into()), ..Default::default() };
    build(&rf, 1000.0, p).unwrap()
}
