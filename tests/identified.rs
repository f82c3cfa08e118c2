//! The inertial identification behind `rigid_body_identified`: its regressor
//! against MuJoCo's inverse dynamics, and what least squares recovers.

use harness::control::identified::{link_parameters, IdentifiedModel, Kinematics, NPHI};
use harness::sim::arm::NJ;
use harness::sim::effects::Nonlinearity;
use rand::{Rng, SeedableRng};

use crate::common::*;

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
        let q: [f64; NJ] =
            std::array::from_fn(|j| rng.random_range(arm.joints[j].lower.max(-2.0)..arm.joints[j].upper.min(2.0)));
        let qd: [f64; NJ] = std::array::from_fn(|_| rng.random_range(-2.0..2.0));
        let qdd: [f64; NJ] = std::array::from_fn(|_| rng.random_range(-20.0..20.0));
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

#[test]
fn least_squares_recovers_the_true_rigid_body_from_an_erroneous_description() {
    // exact data from a plant with viscous friction only; the description is off by
    // the shipped error level: the identified model predicts the held-out torque far
    // better than the description it started from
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
