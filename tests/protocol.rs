//! The evaluation protocol's parts on real MuJoCo: references of every kind,
//! episode-wise splits, the identified friction baseline, coverage.

use harness::control::baselines::FrictionCompensation;
use harness::control::reference::{build, ReferenceSection};
use harness::data::split_episodes;
use harness::sim::arm::NJ;
use harness::sim::effects::{Friction, Nonlinearity};

use crate::common::*;

fn reference(kind: &str, edit: &dyn Fn(&mut ReferenceSection)) -> ReferenceSection {
    let mut r = ReferenceSection { kind: kind.into(), name: Some(kind.into()), ..Default::default() };
    edit(&mut r);
    r.check().unwrap();
    r
}

#[test]
fn point_to_point_rests_at_random_postures_and_moves_with_minimum_jerk() {
    let mut p = plant();
    let rf = reference("point_to_point", &|r| {
        r.moves = 4;
        r.move_s = 0.8;
        r.rest_s = 0.4;
        r.seed = 3;
    });
    let s = build(&rf, 1000.0, &mut p).unwrap();
    // rest + 4 × (move + rest)
    assert_eq!(s.len(), (0.4 + 4.0 * 1.2) as usize * 1000 + 201);
    let postures = harness::control::reference::point_postures(&rf, &arm());
    assert_eq!(postures.len(), 5);
    assert_eq!(postures[0], rf.posture.0);
    // at the middle of each rest the arm stands still at the posture
    for (i, q) in postures.iter().enumerate() {
        let k = ((0.2 + i as f64 * 1.2) * 1000.0) as usize;
        assert_eq!(&s.q[k], q, "rest {i}");
        assert!(s.qd[k].iter().chain(&s.qdd[k]).all(|v| *v == 0.0));
    }
    // postures differ, and the draw depends on the reference's seed only
    assert!(postures.windows(2).all(|w| w[0] != w[1]));
    let other = reference("point_to_point", &|r| r.seed = 4);
    assert_ne!(harness::control::reference::point_postures(&other, &arm())[1], postures[1]);
    // velocities are the derivative of the positions (central differences)
    for k in (1..s.len() - 1).step_by(37) {
        for j in 0..NJ {
            let fd = (s.q[k + 1][j] - s.q[k - 1][j]) / 0.002;
            assert!((fd - s.qd[k][j]).abs() < 1e-3 * (1.0 + s.qd[k][j].abs()), "k {k} joint {j}");
        }
    }
    // peak speed of a minimum-jerk move: 1.875 Δ/T
    let d = (postures[1][0] - postures[0][0]).abs();
    let peak = (400..1200).map(|k| s.qd[k][0].abs()).fold(0.0, f64::max);
    assert!((peak - 1.875 * d / 0.8).abs() < 1e-3, "{peak} vs {}", 1.875 * d / 0.8);
}

#[test]
fn the_circle_reference_keeps_the_end_effector_on_its_circle() {
    let mut p = plant();
    let rf = reference("circle", &|r| {
        r.width = 0.16;
        r.height = 0.16;
        r.plane_rpy = [0.0, 0.0, 0.8];
        r.period_s = 3.0;
        r.cycles = 1.0;
    });
    let s = build(&rf, 1000.0, &mut p).unwrap();
    let start = s.ee[0];
    // the circle passes its start point; its centre is 8 cm above it, in the turned plane's z
    let c = [start[0], start[1], start[2] + 0.08];
    for (k, target) in s.ee.iter().enumerate().step_by(50) {
        let r = ((target[0] - c[0]).powi(2) + (target[1] - c[1]).powi(2) + (target[2] - c[2]).powi(2)).sqrt();
        assert!((r - 0.08).abs() < 1e-9, "sample {k}: radius {r}");
        // the joints reach it
        let (mut pe, mut jac) = ([0.0; 3], [0.0; 3 * NJ]);
        p.fk_jacobian(&s.q[k], &mut pe, &mut jac).unwrap();
        let e = (0..3).map(|i| (pe[i] - target[i]).powi(2)).sum::<f64>().sqrt();
        assert!(e < 1e-4, "IK residual {e} m at sample {k}");
    }
}

/// A path built within bounds stops exactly where its full build's central
/// differences first exceed them, and is the full build when it never does.
#[test]
fn a_path_built_within_bounds_stops_at_its_first_sample_beyond_them() {
    use harness::control::reference::build_within;
    use harness::data::motion::{Bounds, ReferenceError};
    let mut p = plant();
    let rf = reference("figure8", &|r| {
        r.width = 0.2;
        r.height = 0.12;
        r.period_s = 1.2;
        r.cycles = 1.0;
    });
    let full = build(&rf, 1000.0, &mut p).unwrap();
    let peak = |j: usize, qdd: bool| {
        let v = if qdd { &full.qdd } else { &full.qd };
        v.iter().map(|x| x[j].abs()).fold(0.0, f64::max)
    };
    let loose = Bounds {
        speed: std::array::from_fn(|j| peak(j, false) * 1.01),
        acceleration: std::array::from_fn(|j| peak(j, true) * 1.01),
    };
    let within = build_within(&rf, 1000.0, &mut p, Some(&loose)).unwrap();
    assert_eq!(within.q, full.q, "within bounds it is the full build");
    // joint 1's acceleration bound at 90 % of its peak: stopped at the first interior sample over it
    let mut tight = loose;
    tight.acceleration[0] = 0.9 * peak(0, true);
    let first = (1..full.len() - 1).find(|&k| full.qdd[k][0].abs() > tight.acceleration[0]).unwrap();
    let stopped = (0..NJ).all(|j| {
        (1..first).all(|k| full.qd[k][j].abs() <= tight.speed[j] && full.qdd[k][j].abs() <= tight.acceleration[j])
    });
    assert!(stopped, "another bound is crossed before sample {first}");
    match build_within(&rf, 1000.0, &mut p, Some(&tight)) {
        Err(ReferenceError::TooFast { time, joint, what, .. }) => {
            assert_eq!((joint, what), (1, "acceleration"));
            assert!(
                (time - first as f64 * 1e-3).abs() < 1e-9,
                "stopped at {time} s, first over the bound at sample {first}"
            );
        }
        other => panic!("expected a stop for joint 1's acceleration, got {other:?}"),
    }
}

#[test]
fn episode_splits_hold_out_whole_episodes() {
    let episode: Vec<u32> = (0..12u32).flat_map(|e| std::iter::repeat_n(e, 100)).collect();
    let es = split_episodes(&episode, 5, 0.1).unwrap();
    assert_eq!(es.episodes, 12);
    assert_eq!(es.test_episodes.len(), 1);
    assert_eq!(es.val_episodes.len(), 1);
    let part = |rows: &[usize]| {
        let mut e: Vec<u32> = rows.iter().map(|&i| episode[i]).collect();
        e.dedup();
        e
    };
    let (tr, va, te) = (part(&es.split.train), part(&es.split.val), part(&es.split.test));
    assert_eq!(te, es.test_episodes);
    assert_eq!(va, es.val_episodes);
    assert!(tr.iter().all(|e| !te.contains(e) && !va.contains(e)), "no episode in two parts");
    assert_eq!(es.split.train.len() + es.split.val.len() + es.split.test.len(), 1200);
    // seeded: the same seed the same split, another seed another one (for some seed)
    assert_eq!(split_episodes(&episode, 5, 0.1).unwrap(), es);
    assert!((6..20).any(|s| split_episodes(&episode, s, 0.1).unwrap().test_episodes != es.test_episodes));
    // too few episodes is an error that says what to do
    let e = split_episodes(&[0, 0, 1, 1], 1, 0.1).unwrap_err().to_string();
    assert!(e.contains("at least 3 episodes") && e.contains("data.rows"), "{e}");
}

#[test]
fn friction_identification_recovers_viscous_and_coulomb_friction() {
    // a plant whose only unmodelled effect is viscous + Coulomb friction with the
    // smoothing the identification assumes: least squares must find it
    let sc = exact_data_scenario();
    let fr = Friction {
        viscous: [1.0, 0.8, 0.6, 0.6, 0.12, 0.12, 0.12],
        coulomb: [2.0, 1.5, 1.2, 1.2, 0.25, 0.25, 0.25],
        stribeck: [2.0, 1.5, 1.2, 1.2, 0.25, 0.25, 0.25],
        stribeck_velocity: [0.15; NJ],
        smoothing_velocity: 0.02,
        stick_velocity: None,
    };
    let nl = Nonlinearity { friction: Some(fr.clone()), ..Nonlinearity::none() };
    let mut p = plant_with(nl, G);
    let ds = generate_with(&sc, &mut p, 3000, 21);
    let rows: Vec<usize> = (0..ds.len()).collect();
    let fc = FrictionCompensation::identify(&mut p, &ds, &rows, 0.02).unwrap();
    for j in 0..NJ {
        assert!(
            (fc.terms.viscous[j] - fr.viscous[j]).abs() < 0.05 * fr.viscous[j] + 0.01,
            "joint {j}: viscous {}",
            fc.terms.viscous[j]
        );
        assert!(
            (fc.terms.coulomb[j] - fr.coulomb[j]).abs() < 0.05 * fr.coulomb[j] + 0.01,
            "joint {j}: coulomb {}",
            fc.terms.coulomb[j]
        );
        assert!(fc.terms.offset[j].abs() < 0.05, "joint {j}: no offset, got {}", fc.terms.offset[j]);
    }
    // and the compensation it adds is the friction torque
    let mut tau = [0.0; NJ];
    let qd = [0.5; NJ];
    fc.add_to(&qd, &mut tau);
    for j in 0..NJ {
        let truth = fr.viscous[j] * 0.5 + fr.coulomb[j] * (0.5f64 / 0.02).tanh();
        assert!((tau[j] - truth).abs() < 0.05 * truth + 0.02, "joint {j}: {} vs {truth}", tau[j]);
    }
}

#[test]
fn friction_identification_on_the_shipped_measured_lagged_data() {
    // figure8_light.toml's plant and data (the light arm, where the bands below were
    // set; on the calibrated arm, whose friction is 0.7 of it, joint 6's Coulomb level
    // comes out at 0.41 F_c): stick-slip friction with a Stribeck hump, deadzone,
    // derating, ripple, the 10 ms actuator lag, sensor noise and accelerations
    // differentiated and low-pass filtered (20 Hz, ~11 ms lag)
    let sc = light_scenario();
    let arm = light_arm();
    let mut p = harness::sim::plant::Plant::new(&arm, sc.plant_config(&arm)).unwrap();
    let ds = generate_with(&sc, &mut p, sc.file.data.rows, sc.file.seed);
    let es = split_episodes(&ds.episode, sc.file.seed, sc.file.evaluation.sim_test_fraction).unwrap();
    let fc =
        FrictionCompensation::identify(&mut p, &ds, &es.split.train, sc.file.controller.friction_smoothing_velocity)
            .unwrap();
    let fr = &sc.file.friction;
    for j in 0..NJ {
        // the regression's single Coulomb level stands for friction that falls from the
        // breakaway level F_s at rest to F_c when sliding (Stribeck), and for the torque
        // the actuator loses to derating (up to 30 %) and ripple (8 %), which a command
        // must make up (1/(0.7·0.92) ≈ 1.55): it lies between F_c and about 1.5·F_s, less
        // what lagged, noisy accelerations shift into the other regressors (down to 0.5·F_c)
        let (c, lo, hi) = (fc.terms.coulomb[j], 0.5 * fr.coulomb.0[j], 1.5 * fr.stribeck.0[j]);
        assert!((lo..=hi).contains(&c), "joint {j}: Coulomb {c:.3} N m outside [{lo:.3}, {hi:.3}]");
        // no band on the viscous coefficient: the actuator lag and the filter's lag put
        // torque that depends on qdd and its history into the qd regressor, which biases b
        // (it even comes out negative on some joints); the held-out check below judges it
    }
    // held-out episodes: the rigid body with and without the identified compensation
    let test = ds.subset(&es.split.test);
    let rb = harness::data::generate::rigid_body_rows(&mut p, &test);
    let mut rbf = rb.clone();
    for i in 0..test.len() {
        let qd: [f64; NJ] = std::array::from_fn(|j| test.input(i)[NJ + j]);
        let mut tau: [f64; NJ] = std::array::from_fn(|j| rb[i * NJ + j]);
        fc.add_to(&qd, &mut tau);
        rbf[i * NJ..(i + 1) * NJ].copy_from_slice(&tau);
    }
    let var = harness::data::metrics::variance_per_joint(&test.targets);
    let mean = |v: [f64; NJ]| v.iter().sum::<f64>() / NJ as f64;
    let n_rb = mean(harness::data::metrics::nmse_percent(&rb, &test.targets, &var));
    let n_rbf = mean(harness::data::metrics::nmse_percent(&rbf, &test.targets, &var));
    // friction and deadzone are the largest part of what the rigid body misses on this plant
    // (the lag and the gain effects are the rest): compensating them must remove at least
    // 30 % of the rigid body's held-out error
    assert!(n_rbf < 0.7 * n_rb, "held-out torque nMSE: rigid body {n_rb:.2} %, with friction {n_rbf:.2} %");
}

#[test]
fn coverage_is_zero_on_training_rows_and_grows_away_from_them() {
    let sc = scenario();
    let mut p = plant();
    let ds = generate_with(&sc, &mut p, 2000, 4);
    let train: Vec<usize> = (0..1000).collect();
    let cloud = harness::eval::coverage::TrainingCloud::new(&ds, &train);
    let row = |i: usize| -> [f64; 21] { ds.input(i).try_into().unwrap() };
    assert_eq!(cloud.distances(&[row(10)]), vec![0.0]);
    let mut far = row(10);
    far[NJ] += 100.0; // a huge joint-1 velocity
    assert!(cloud.distances(&[far])[0] > 10.0);
    let c = harness::eval::coverage::coverage(&cloud, &[row(1500), far], &cloud.distances(&[row(1600)]));
    assert!(c.speed_ratio > 10.0, "{c:?}");
    assert_eq!(c.samples, 2);
}

#[test]
fn drawn_references_are_reachable_reproducible_per_seed_and_drawn_in_turn() {
    use harness::control::drawn::{DrawnSection, Role};
    let mut p = plant();
    let s = DrawnSection { count: 6, attempts: 200, ..Default::default() };
    let peak = [1.0; 7];
    let a = draw(&s, Role::Near, 7, 1000.0, &mut p, &peak).unwrap();
    let b = draw(&s, Role::Near, 7, 1000.0, &mut p, &[9.0; 7]).unwrap();
    let c = draw(&s, Role::Near, 8, 1000.0, &mut p, &peak).unwrap();
    let kinds: Vec<&str> = a.iter().map(|d| d.section.kind.as_str()).collect();
    assert_eq!(kinds, ["figure8", "circle", "point_to_point", "figure8", "circle", "point_to_point"]);
    let arm = arm();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            x.sampled.q, y.sampled.q,
            "{}: the same seed draws the same reference (near: whatever the training speed)",
            x.name
        );
        for (k, (q, qd)) in x.sampled.q.iter().zip(&x.sampled.qd).enumerate() {
            for j in 0..7 {
                let jt = &arm.joints[j];
                assert!(q[j] >= jt.lower && q[j] <= jt.upper, "{} tick {k} joint {j}", x.name);
                assert!(qd[j].abs() <= s.velocity_fraction * jt.velocity + 1e-12, "{} tick {k} joint {j}", x.name);
            }
        }
    }
    assert!(a.iter().zip(&c).all(|(x, y)| x.sampled.q != y.sampled.q), "another seed draws other references");
    // figure-eights in different planes, sizes and speeds
    let f8: Vec<_> = a.iter().filter(|d| d.section.kind == "figure8").collect();
    assert_ne!(f8[0].section.plane_rpy, f8[1].section.plane_rpy);
    assert!(f8.iter().all(|d| (0.08..=0.30).contains(&d.section.width) && (1.0..=5.0).contains(&d.section.period_s)));
    // a distribution nothing reachable comes from: an error naming the section and the draws
    let far = DrawnSection { count: 1, size_m: [1.8, 2.0], attempts: 3, ..Default::default() };
    let e = draw(&far, Role::Near, 7, 1000.0, &mut p, &peak).err().expect("a 2 m figure is out of reach").to_string();
    assert!(e.contains("evaluation.drawn") && e.contains("3 draws") && e.contains("seed 7"), "{e}");
}

#[test]
fn shifted_references_are_centred_mid_range_and_faster_than_the_training_data() {
    use harness::control::drawn::{speed_ratio, DrawnSection, Role};
    let mut p = plant();
    let arm = arm();
    let s = DrawnSection { count: 6, attempts: 500, period_s: [0.8, 3.0], move_s: [0.3, 1.0], ..Default::default() };
    // a training set whose joints peaked at 1 rad/s
    let peak = [1.0; 7];
    let near = draw(&s, Role::Near, 7, 1000.0, &mut p, &peak).unwrap();
    let shifted = draw(&s, Role::Shifted, 7, 1000.0, &mut p, &peak).unwrap();
    assert!(shifted.iter().all(|d| d.name.starts_with("shifted_")), "named apart from the near ones");
    for d in &shifted {
        assert!(speed_ratio(&d.sampled, &peak) >= 1.0, "{}: faster than the training data on some joint", d.name);
    }
    // centred on the middle of the ranges: the figures' postures lie within the spread of it, not of `centre`
    let mid: Vec<f64> = arm.joints.iter().map(|j| 0.5 * (j.lower + j.upper)).collect();
    for d in shifted.iter().filter(|d| d.section.kind != "point_to_point") {
        for j in 0..7 {
            let x = d.section.posture.0[j];
            assert!(
                (x - mid[j]).abs() <= s.spread.0[j] + 1e-9,
                "{} joint {j}: {x} not within the spread of {}",
                d.name,
                mid[j]
            );
        }
    }
    let moved = (0..7).any(|j| (mid[j] - s.centre.0[j]).abs() > s.spread.0[j]);
    assert!(moved, "the test needs a mid-range outside the near draw's box on some joint");
    assert!(near.iter().zip(&shifted).all(|(a, b)| a.sampled.q != b.sampled.q), "a stream of its own");
    // what the training data never reached is not always reachable: the error names the table
    let never = DrawnSection { count: 1, attempts: 3, min_speed_ratio: Some(9.0), ..Default::default() };
    let e = draw(&never, Role::Shifted, 7, 1000.0, &mut p, &[10.0; 7]).err().expect("9x of 10 rad/s is out of reach");
    assert!(e.to_string().contains("evaluation.shifted") && e.to_string().contains("training peak speed"), "{e}");
}

#[test]
fn zero_phase_differentiation_matches_scipy_filtfilt_to_both_ends() {
    // the reference: numpy.gradient, then scipy.signal.filtfilt with butter(2, 20 Hz), odd padding
    // of 100 samples (tests/data/filter/make_reference.py); every sample, the ends included
    use harness::data::sensors::{zero_phase_derivative, Butterworth2, PAD_S};
    let text = std::fs::read_to_string(root().join("tests/data/filter/zero_phase_reference.csv")).unwrap();
    let (v, want): (Vec<f64>, Vec<f64>) = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let (a, b) = l.split_once(',').unwrap();
            (a.parse::<f64>().unwrap(), b.parse::<f64>().unwrap())
        })
        .unzip();
    assert_eq!(v.len(), 600);
    let (fs, pad) = (1000.0, (PAD_S * 1000.0).round() as usize);
    assert_eq!(pad, 100, "the padding the recorder uses at 1 kHz");
    let got = zero_phase_derivative(&v, 1.0 / fs, &Butterworth2::new(20.0, fs), pad);
    let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((g - w).abs() < 1e-9 * scale, "sample {k}: {g} vs scipy {w}");
    }
}

/// [`harness::control::drawn::draw`] of `s` in `role` with `seed`, at `rate`.
fn draw(
    s: &harness::control::drawn::DrawnSection,
    role: harness::control::drawn::Role,
    seed: u64,
    rate: f64,
    p: &mut harness::sim::plant::Plant,
    peak: &[f64; 7],
) -> Result<Vec<harness::control::drawn::Drawn>, harness::control::drawn::DrawError> {
    let of = harness::control::drawn::DrawOf { s, role, seed, control_rate_hz: rate, train_peak_qd: peak };
    harness::control::drawn::draw(&of, p)
}
