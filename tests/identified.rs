//! The inertial identification behind `rigid_body_identified`: its regressor
//! against MuJoCo's inverse dynamics, and what least squares recovers.

use harness::control::identified::{link_parameters, IdentifiedModel, Kinematics, NPHI};
use harness::sim::arm::NJ;
use harness::sim::effects::{Friction, Nonlinearity};
use rand::{Rng, SeedableRng};

use crate::common::*;

/// A state drawn uniformly: positions within the joint range (and ±2 rad),
/// velocities within ±`qd`, accelerations within ±`qdd`.
type State = ([f64; NJ], [f64; NJ], [f64; NJ]);
fn random_state(rng: &mut rand_chacha::ChaCha8Rng, arm: &harness::sim::arm::SerialArm, qd: f64, qdd: f64) -> State {
    let q = std::array::from_fn(|j| rng.random_range(arm.joints[j].lower.max(-2.0)..arm.joints[j].upper.min(2.0)));
    (q, std::array::from_fn(|_| rng.random_range(-qd..qd)), std::array::from_fn(|_| rng.random_range(-qdd..qdd)))
}

#[test]
fn the_regressor_times_the_true_parameters_is_mujocos_inverse_dynamics() {
    // nominal = true here: Y(q, qd, qdd)·φ + armature·qdd must be mj_inverse to rounding
    let mut p = plant_with(Nonlinearity::none(), G);
    let arm = arm();
    let (desc, armature) = p.nominal_description();
    let (desc, armature) = (desc.clone(), *armature);
    let kin = Kinematics::new(&desc, G);
    let phi = link_parameters(&desc);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut y = vec![0.0; NJ * NPHI];
    let mut worst: f64 = 0.0;
    for _ in 0..50 {
        let (q, qd, qdd) = random_state(&mut rng, &arm, 2.0, 20.0);
        let mut want = [0.0; NJ];
        p.rigid_body_inverse(&q, &qd, &qdd, &mut want);
        kin.regressor(&q, &qd, &qdd, &mut y);
        for j in 0..NJ {
            let got: f64 = (0..NPHI).map(|c| y[j * NPHI + c] * phi[c]).sum::<f64>() + armature[j] * qdd[j];
            worst = worst.max((got - want[j]).abs() / (1.0 + want[j].abs()));
        }
    }
    assert!(worst < 1e-8, "regressor against mj_inverse: worst relative error {worst:e}");
}

/// The per-tick feedforward's contracted recursion is the regressor's Y φ
/// to rounding, for any parameters (here the description's, perturbed).
#[test]
fn the_contracted_recursion_is_the_regressor_times_the_parameters() {
    let arm = arm();
    let kin = Kinematics::new(&arm, G);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let phi: [f64; NPHI] = std::array::from_fn(|c| link_parameters(&arm)[c] * rng.random_range(0.5..1.5));
    let mut y = vec![0.0; NJ * NPHI];
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let (q, qd, qdd) = random_state(&mut rng, &arm, 3.0, 30.0);
        kin.regressor(&q, &qd, &qdd, &mut y);
        let got = kin.inverse(&q, &qd, &qdd, &phi);
        for j in 0..NJ {
            let want: f64 = (0..NPHI).map(|c| y[j * NPHI + c] * phi[c]).sum();
            worst = worst.max((got[j] - want).abs() / (1.0 + want.abs()));
        }
    }
    assert!(worst < 1e-12, "contracted recursion against the regressor: worst relative error {worst:e}");
}

#[test]
fn least_squares_recovers_the_true_rigid_body_from_an_erroneous_description() {
    // exact data from a plant with no friction and no actuator effects; the description
    // is off by the shipped error level: the identified model predicts the held-out
    // torque far better than the description it started from
    let sc = exact_data_scenario();
    let arm = arm();
    let mut cfg = sc.plant_config(&arm);
    let mut err = sc.file.nominal.error.clone();
    err.enabled = true;
    cfg.nominal_error = err.draw(&arm, 5);
    cfg.nonlinearity = Nonlinearity::none();
    let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
    let ds = generate_with(&sc, &mut p, 4000, 9);
    let (train, test): (Vec<usize>, Vec<usize>) = (0..ds.len()).partition(|&i| !ds.episode[i].is_multiple_of(4));
    let (desc, armature) = p.nominal_description();
    let id = IdentifiedModel::identify(desc, armature, G, &ds, &train, 0.02, 1e-6).unwrap();
    let truth: Vec<f64> = test.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let var = harness::data::metrics::variance_per_joint(&truth);
    let pred = id.predict_rows(&ds, &test);
    let n_id = harness::data::metrics::mean(&harness::data::metrics::nmse_percent(&pred, &truth, &var));
    let sub = ds.subset(&test);
    let n_rb = harness::data::metrics::mean(&harness::data::generate::rigid_body_nmse(&mut p, &sub));
    assert!(n_rb > 0.5, "the erroneous description must miss something: {n_rb:.3} %");
    assert!(n_id < 0.05 * n_rb && n_id < 0.1, "held-out nMSE: identified {n_id:.4} %, description {n_rb:.3} %");
}

#[test]
fn on_exact_data_least_squares_recovers_the_friction_and_the_dynamics_everywhere() {
    // exact data from a plant with an erroneous description (seed 5 of the shipped error
    // level) and viscous + Coulomb friction with the smoothing the identification assumes:
    // the model class holds the truth, so what the data determine must come out exactly.
    // Recovered within stated bounds (measured: 5e-6 relative and better): each joint's viscous
    // b and Coulomb F_c within 0.01 % (and 1e-4), the offset within 1e-4 N m; and, since link
    // masses, moments and the armature are only identifiable in combination, those
    // combinations through the torque itself on 200 random states over the joint range (not
    // the training motion): within 1e-4 of the torque's largest value per joint (measured 2e-5)
    let sc = exact_data_scenario();
    let arm = arm();
    let (b, fc) = ([1.0, 0.8, 0.6, 0.6, 0.12, 0.12, 0.12], [2.0, 1.5, 1.2, 1.2, 0.25, 0.25, 0.25]);
    let fr = Friction {
        viscous: b,
        coulomb: fc,
        stribeck: fc,
        stribeck_velocity: [0.15; NJ],
        smoothing_velocity: 0.02,
        stick_velocity: None,
    };
    let mut cfg = sc.plant_config(&arm);
    let mut err = sc.file.nominal.error.clone();
    err.enabled = true;
    cfg.nominal_error = err.draw(&arm, 5);
    cfg.nonlinearity = Nonlinearity { friction: Some(fr), ..Nonlinearity::none() };
    let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
    let ds = generate_with(&sc, &mut p, 6000, 9);
    let rows: Vec<usize> = (0..ds.len()).collect();
    let (desc, armature) = p.nominal_description();
    let id = IdentifiedModel::identify(desc, armature, G, &ds, &rows, 0.02, 1e-6).unwrap();
    for j in 0..NJ {
        assert!(
            (id.friction.viscous[j] - b[j]).abs() < 1e-4 * b[j] + 1e-4,
            "joint {j}: viscous {} vs {}",
            id.friction.viscous[j],
            b[j]
        );
        assert!(
            (id.friction.coulomb[j] - fc[j]).abs() < 1e-4 * fc[j] + 1e-4,
            "joint {j}: Coulomb {} vs {}",
            id.friction.coulomb[j],
            fc[j]
        );
        assert!(id.friction.offset[j].abs() < 1e-4, "joint {j}: offset {}", id.friction.offset[j]);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut worst, mut peak) = ([0.0f64; NJ], [0.0f64; NJ]);
    for _ in 0..200 {
        let (q, qd, qdd) = random_state(&mut rng, &arm, 1.5, 10.0);
        let mut want = [0.0; NJ];
        p.true_inverse(&q, &qd, &qdd, &mut want);
        let mut got = [0.0; NJ];
        id.torque(&q, &qd, &qdd, &mut got);
        for j in 0..NJ {
            let w = want[j] + b[j] * qd[j] + fc[j] * (qd[j] / 0.02).tanh();
            worst[j] = worst[j].max((got[j] - w).abs());
            peak[j] = peak[j].max(w.abs());
        }
    }
    for j in 0..NJ {
        assert!(worst[j] < 1e-4 * peak[j], "joint {j}: torque off by {:.4} N m of {:.2}", worst[j], peak[j]);
    }
}

#[test]
fn the_identified_feedforward_allocates_nothing() {
    // it runs every control tick of rigid_body_identified and of the residuals on it
    let sc = exact_data_scenario();
    let mut p = plant_with(Nonlinearity::none(), G);
    let ds = generate_with(&sc, &mut p, 600, 2);
    let rows: Vec<usize> = (0..ds.len()).collect();
    let (desc, armature) = p.nominal_description();
    let id = IdentifiedModel::identify(desc, armature, G, &ds, &rows, 0.02, 1e-4).unwrap();
    let mut tau = [0.0; NJ];
    let before = crate::alloc_count::allocations();
    for i in 0..50 {
        let (q, qd, qdd) = ds.state(i);
        id.torque(&q, &qd, &qdd, &mut tau);
    }
    assert_eq!(crate::alloc_count::allocations(), before, "IdentifiedModel::torque allocates");
    assert!(tau.iter().all(|t| t.is_finite()));
}

/// The shipped scenario's plant with seed `seed`'s description error, its
/// data (`rows`) and an episode-wise split.
fn shipped_data(
    rows: usize,
    seed: u64,
) -> (harness::sim::plant::Plant, harness::data::Dataset, harness::data::EpisodeSplit) {
    let sc = scenario();
    let arm = arm();
    let mut cfg = sc.plant_config(&arm);
    cfg.nominal_error = sc.file.nominal.error.draw(&arm, seed);
    let mut p = harness::sim::plant::Plant::new(&arm, cfg).unwrap();
    let ds = generate_with(&sc, &mut p, rows, seed);
    let es = harness::data::split_episodes(&ds.episode, seed, 0.1).unwrap();
    (p, ds, es)
}

#[test]
fn the_model_based_baselines_are_physical_chosen_on_validation_and_never_worse_than_the_description() {
    // the shipped plant and data (stick-slip friction, actuator effects, lag, noise,
    // differentiated accelerations) with seed 203's description error: every link of
    // rigid_body_identified a realisable body, every coefficient that must be
    // non-negative non-negative, the chosen setting the grid's best on validation,
    // and the identified model no worse there than the description with its friction
    let (mut p, ds, es) = shipped_data(6000, 203);
    let section = harness::control::identify::IdentificationSection::default();
    let (desc, armature) = p.nominal_description();
    let (desc, armature) = (desc.clone(), *armature);
    let ib = harness::control::identify::identify_baselines(
        &desc,
        &armature,
        G,
        &ds,
        &es.split.train,
        &es.split.val,
        0.02,
        &section,
    )
    .unwrap();
    let id = &ib.identified;
    for j in 0..NJ {
        assert!(
            id.link_consistency[j] > 0.0,
            "link {}: pseudo-inertia not positive definite: {:?}",
            j + 1,
            id.link_consistency
        );
        assert!(
            id.mass[j] > 0.0 && id.armature[j] >= 0.0,
            "joint {j}: mass {} armature {}",
            id.mass[j],
            id.armature[j]
        );
        for f in [&id.friction, &ib.friction.terms] {
            assert!(f.viscous[j] >= 0.0 && f.coulomb[j] >= 0.0 && f.stribeck[j] >= 0.0, "joint {j}: {f:?}");
        }
    }
    // unconstrained, least squares makes links no body has on these data
    let c = ib.identified_selection.constraint.as_ref().unwrap();
    assert!(!c.projection.links_not_physical.is_empty(), "expected the constraint to act: {c:?}");
    for sel in [&ib.friction_selection, &ib.identified_selection] {
        assert_eq!(sel.grid.len(), 50, "5 ridges x (2 forms + 2 Stribeck forms x 4 velocities)");
        let best = sel.grid.iter().map(|g| g.validation_nmse).fold(f64::INFINITY, f64::min);
        assert_eq!(sel.validation_nmse, best, "the chosen setting is the grid's best on validation");
    }
    let fb = &ib.fallback;
    assert_eq!(fb.used, fb.least_squares_validation_nmse > fb.description_with_friction_validation_nmse);
    let kept = if fb.used { fb.description_with_friction_validation_nmse } else { fb.least_squares_validation_nmse };
    assert!(kept <= fb.description_with_friction_validation_nmse);
    // its torque on the validation rows is what the selection scored
    let truth: Vec<f64> = es.split.train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let var = harness::data::metrics::variance_per_joint(&truth);
    let vt: Vec<f64> = es.split.val.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let pred = id.predict_rows(&ds, &es.split.val);
    let n = harness::data::metrics::mean(&harness::data::metrics::nmse_percent(&pred, &vt, &var));
    assert!((n - kept).abs() < 1e-6 * (1.0 + kept), "validation nMSE recomputed {n} vs selected {kept}");
    // the description with the identified friction is what rigid_body_friction commands
    let (q, qd, qdd) = ds.state(es.split.val[0]);
    let mut want = [0.0; NJ];
    p.rigid_body_inverse(&q, &qd, &qdd, &mut want);
    ib.friction.add_to(&qd, &mut want);
    assert!(want.iter().all(|v| v.is_finite()));
}

#[test]
fn where_least_squares_scores_worse_on_validation_the_description_with_friction_is_kept() {
    // too few training rows for 105 parameters and almost no ridge: least squares
    // overfits, scores worse on the validation episodes than the description with
    // identified friction, and rigid_body_identified becomes that description
    let (mut p, ds, es) = shipped_data(3000, 11);
    let train: Vec<usize> = es.split.train.iter().copied().step_by(40).collect();
    let section =
        harness::control::identify::IdentificationSection { ridge: vec![1e-9], physical: false, ..Default::default() };
    let (desc, armature) = p.nominal_description();
    let (desc, armature) = (desc.clone(), *armature);
    let ib =
        harness::control::identify::identify_baselines(&desc, &armature, G, &ds, &train, &es.split.val, 0.02, &section)
            .unwrap();
    let fb = &ib.fallback;
    assert!(fb.used, "expected the fallback on {} training rows: {fb:?}", train.len());
    assert_eq!(ib.identified.source, harness::control::identified::IdentifiedSource::DescriptionWithFriction);
    assert!(fb.reason.contains("the description is kept"), "{}", fb.reason);
    for &i in es.split.val.iter().step_by(50) {
        let (q, qd, qdd) = ds.state(i);
        let (mut a, mut b) = ([0.0; NJ], [0.0; NJ]);
        ib.identified.torque(&q, &qd, &qdd, &mut a);
        p.rigid_body_inverse(&q, &qd, &qdd, &mut b);
        ib.friction.add_to(&qd, &mut b);
        for j in 0..NJ {
            // the regressor against MuJoCo's inverse: the same to rounding (1e-8 relative)
            assert!((a[j] - b[j]).abs() < 1e-6, "row {i} joint {j}: {} vs {}", a[j], b[j]);
        }
    }
    // with the fallback off the overfitted model is kept, and the reason says so
    let off = harness::control::identify::IdentificationSection { fallback: false, ..section };
    let ib =
        harness::control::identify::identify_baselines(&desc, &armature, G, &ds, &train, &es.split.val, 0.02, &off)
            .unwrap();
    assert!(!ib.fallback.used && ib.fallback.reason.contains("fallback = false"), "{:?}", ib.fallback);
    assert_eq!(ib.identified.source, harness::control::identified::IdentifiedSource::LeastSquares);
}

#[test]
fn identification_grids_come_back_from_their_records_bit_for_bit_and_a_damaged_one_is_solved_anew() {
    use harness::control::identify::{identify_baselines, identify_baselines_with, GridStore, IdentificationSection};
    use harness::eval::identify_cache::IdentificationRecords;
    let (p, ds, es) = shipped_data(3000, 12);
    let section = IdentificationSection::default();
    let (desc, armature) = p.nominal_description();
    let (desc, armature) = (desc.clone(), *armature);
    let (train, val) = (&es.split.train, &es.split.val);
    let dir = tempfile::tempdir().unwrap();
    let cache = harness::learn::cache::FitCache::new(dir.path().to_path_buf());
    let run = |store: &dyn GridStore, train: &[usize]| {
        identify_baselines_with(&desc, &armature, G, &ds, train, val, 0.02, &section, store).unwrap()
    };
    // everything the run uses of an identification, as Rust spells it (every number bit for bit)
    let spelled = |ib: &harness::control::identify::Identified| {
        format!(
            "{:?} {:?} {:?} {:?} {:?}",
            ib.identified, ib.friction, ib.friction_selection, ib.identified_selection, ib.fallback
        )
    };
    let plain = spelled(&identify_baselines(&desc, &armature, G, &ds, train, val, 0.02, &section).unwrap());
    let counts = |s: &IdentificationRecords| {
        (s.grids.load(std::sync::atomic::Ordering::Relaxed), s.read.load(std::sync::atomic::Ordering::Relaxed))
    };
    let first = IdentificationRecords::new(Some(&cache));
    assert_eq!(spelled(&run(&first, train)), plain);
    assert_eq!(counts(&first), (2, 0));
    assert!(first.problems.lock().unwrap().is_empty(), "{:?}", first.problems);
    let second = IdentificationRecords::new(Some(&cache));
    assert_eq!(spelled(&run(&second, train)), plain, "read from the records");
    assert_eq!(counts(&second), (2, 2));
    // other training rows: other normal equations, another address
    let fewer: Vec<usize> = train.iter().copied().step_by(2).collect();
    let other = IdentificationRecords::new(Some(&cache));
    assert_ne!(spelled(&run(&other, &fewer)), plain);
    assert_eq!(counts(&other), (2, 0));
    // a damaged record is said, solved anew with the same numbers and replaced
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir.path().join("identification"))
        .unwrap()
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).unwrap().map(|e| e.unwrap().path()))
        .collect();
    files.sort();
    assert_eq!(files.len(), 4, "{files:?}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        std::fs::write(f, text.replacen("\"numbers\":[", "\"numbers\":[9", 1)).unwrap();
    }
    let damaged = IdentificationRecords::new(Some(&cache));
    assert_eq!(spelled(&run(&damaged, train)), plain);
    assert_eq!(counts(&damaged), (2, 0));
    let problems = damaged.problems.lock().unwrap().clone();
    assert!(problems.len() == 2 && problems.iter().all(|p| p.contains("checksum mismatch")), "{problems:?}");
    let again = IdentificationRecords::new(Some(&cache));
    assert_eq!(spelled(&run(&again, train)), plain);
    assert_eq!(counts(&again), (2, 2), "the damaged records were replaced");
    // without a cache every grid is solved
    let none = IdentificationRecords::new(None);
    assert_eq!(spelled(&run(&none, train)), plain);
    assert_eq!(counts(&none), (2, 0));
}
