//! The models on the real SARCOS sample: protocol pieces, accuracy sanity,
//! determinism, model files, allocation-free prediction.

use harness::data::metrics::{mean, nmse_percent, variance_per_joint};
use harness::data::{split, Dataset, SplitKind, NIN};
use harness::learn::file::{from_bytes, to_bytes};
use harness::learn::params::{RbfParams, SvrParams, TensorParams};
use harness::learn::{FitData, FittedModel, ModelKind, ModelParams};
use harness::sim::arm::NJ;

use crate::common::*;

fn sarcos() -> Dataset {
    Dataset::from_path(&sarcos_dir().join("sarcos_inv_test.mat")).unwrap()
}

/// nMSE (% of training-target variance) of `params` on split 0.
fn score(ds: &Dataset, params: &ModelParams, seed: u64) -> ([f64; NJ], FittedModel) {
    let sp = split(ds.len(), SplitKind::Random, seed, 0).unwrap();
    let fd = FitData::new(ds, &sp.train, &sp.val);
    let m = FittedModel::fit(params, &fd, seed, None).unwrap();
    let test = ds.subset(&sp.test);
    let train_y: Vec<f64> = sp.train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    (nmse_percent(&m.predict_dataset(&test), &test.targets, &variance_per_joint(&train_y)), m)
}

fn small_tensor(epochs: usize, rank: usize) -> TensorParams {
    TensorParams { rank: Some(rank), max_epochs: epochs, ..TensorParams::default() }
}

#[test]
fn splits_follow_the_protocol() {
    let n = 4449;
    for kind in [SplitKind::Random, SplitKind::Contiguous] {
        let s = split(n, kind, 3, 2).unwrap();
        assert_eq!(s.test.len(), 445);
        assert_eq!(s.val.len(), 200, "5 % of the 4004 training rows");
        assert_eq!(s.train.len() + s.val.len() + s.test.len(), n);
        let mut all: Vec<usize> = s.train.iter().chain(&s.val).chain(&s.test).copied().collect();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), n, "parts are disjoint and cover every row");
        assert_eq!(split(n, kind, 3, 2).unwrap(), s, "seeded");
        assert_ne!(split(n, kind, 3, 3).unwrap().test, s.test, "another repeat is another split");
    }
    let c = split(n, SplitKind::Contiguous, 0, 4).unwrap();
    for w in c.test.windows(2) {
        assert_eq!((w[0] + 1) % n, w[1], "contiguous test block");
    }
}

#[test]
fn standardisation_is_fitted_on_training_rows_only() {
    let ds = sarcos();
    let sp = split(ds.len(), SplitKind::Random, 0, 0).unwrap();
    let fd = FitData::new(&ds, &sp.train, &sp.val);
    let m0: f64 = sp.train.iter().map(|&i| ds.input(i)[0]).sum::<f64>() / sp.train.len() as f64;
    assert!((fd.std.x_mean[0] - m0).abs() < 1e-12);
    let mean_all: f64 = (0..ds.len()).map(|i| ds.input(i)[0]).sum::<f64>() / ds.len() as f64;
    assert!((fd.std.x_mean[0] - mean_all).abs() > 1e-9, "must differ from the all-rows mean");
    let col: Vec<f64> = (0..fd.n()).map(|i| fd.x[i * NIN]).collect();
    assert!(mean(&col).abs() < 1e-12);
}

#[test]
fn linear_regression_matches_the_known_sarcos_figure() {
    let ds = sarcos();
    let (nmse, _) = score(&ds, &ModelParams::default_for(ModelKind::Linear), 0);
    let m = mean(&nmse);
    // measured elsewhere with the same protocol: 10.9 %
    assert!((9.0..13.0).contains(&m), "linear mean nMSE {m:.2} % (per joint {nmse:?})");
}

#[test]
fn a_small_tucker_model_beats_linear_regression() {
    let ds = sarcos();
    let (lin, _) = score(&ds, &ModelParams::default_for(ModelKind::Linear), 1);
    let (tk, _) = score(&ds, &ModelParams::Tensor(ModelKind::Tucker, small_tensor(40, 8)), 1);
    assert!(mean(&tk) < 0.6 * mean(&lin), "tucker {:.2} % vs linear {:.2} %", mean(&tk), mean(&lin));
}

/// Every kind, small and fast, on the first 1500 SARCOS rows.
fn every_kind_small() -> Vec<ModelParams> {
    vec![
        ModelParams::default_for(ModelKind::Linear),
        ModelParams::Rbf(RbfParams { centres: 40, max_epochs: 3, ..RbfParams::default() }),
        ModelParams::Svr(SvrParams { c: 10.0, ..SvrParams::default() }),
        ModelParams::Tensor(ModelKind::Tucker, small_tensor(3, 5)),
        ModelParams::Tensor(ModelKind::Parafac, small_tensor(3, 6)),
        ModelParams::Tensor(ModelKind::TuckerShared, small_tensor(3, 5)),
        ModelParams::Tensor(ModelKind::TuckerAffine, small_tensor(3, 6)),
    ]
}

fn small_data() -> (Dataset, FitData) {
    let ds = sarcos();
    let rows: Vec<usize> = (0..1500).collect();
    let small = ds.subset(&rows);
    let sp = split(small.len(), SplitKind::Random, 5, 0).unwrap();
    let fd = FitData::new(&small, &sp.train, &sp.val);
    (small, fd)
}

#[test]
fn model_files_round_trip_bit_identically_and_reject_damage() {
    let (ds, fd) = small_data();
    let dir = tempdir();
    for p in every_kind_small() {
        let m = FittedModel::fit(&p, &fd, 11, None).unwrap();
        let path = dir.path().join(format!("{}.model", m.kind));
        harness::learn::file::save(&m, &path).unwrap();
        let back = harness::learn::file::load(&path).unwrap();
        assert_eq!(back, m, "{}: loaded model differs", m.kind);
        let (mut y1, mut y2) = ([0.0; NJ], [0.0; NJ]);
        for i in (0..ds.len()).step_by(97) {
            let x: [f64; NIN] = ds.input(i).try_into().unwrap();
            m.predict_to(&x, &mut y1);
            back.predict_to(&x, &mut y2);
            assert_eq!(y1.map(f64::to_bits), y2.map(f64::to_bits), "{}: prediction not bit-identical", m.kind);
        }
        // damage
        let bytes = to_bytes(&m);
        let p = std::path::Path::new("m.model");
        let e = from_bytes(&bytes[..bytes.len() - 9], p).unwrap_err().to_string();
        assert!(e.contains("truncated") && e.contains("m.model"), "{e}");
        let mut edited = bytes.clone();
        let k = bytes.len() / 2;
        edited[k] ^= 0x10;
        let e = from_bytes(&edited, p).unwrap_err().to_string();
        assert!(e.contains("checksum"), "{e}");
        let mut v2 = bytes.clone();
        v2[14] = 2;
        let e = from_bytes(&v2, p).unwrap_err().to_string();
        assert!(e.contains("version 2"), "{e}");
        let e = from_bytes(b"q,qd,qdd\n1,2,3\n", p).unwrap_err().to_string();
        assert!(e.contains("not a harness model file"), "{e}");
    }
}

#[test]
fn fitting_is_deterministic_for_a_seed() {
    let (_, fd) = small_data();
    for p in [
        ModelParams::Tensor(ModelKind::Tucker, small_tensor(3, 5)),
        ModelParams::Rbf(RbfParams { centres: 30, max_epochs: 2, ..RbfParams::default() }),
    ] {
        let a = FittedModel::fit(&p, &fd, 4, None).unwrap();
        let b = FittedModel::fit(&p, &fd, 4, None).unwrap();
        assert_eq!(a, b, "{}: same data, model and seed must give the same model", a.kind);
        let c = FittedModel::fit(&p, &fd, 5, None).unwrap();
        assert_ne!(a, c, "{}: another seed, another model", a.kind);
    }
}

#[test]
fn predict_to_allocates_nothing() {
    let (ds, fd) = small_data();
    for p in every_kind_small() {
        let m = FittedModel::fit(&p, &fd, 1, None).unwrap();
        let x: [f64; NIN] = ds.input(3).try_into().unwrap();
        let mut y = [0.0; NJ];
        m.predict_to(&x, &mut y);
        let before = crate::alloc_count::allocations();
        for _ in 0..100 {
            m.predict_to(&x, &mut y);
        }
        assert_eq!(crate::alloc_count::allocations(), before, "{} allocates in predict_to", m.kind);
        assert!(y.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn bad_hyperparameters_are_errors_naming_the_key() {
    let (_, fd) = small_data();
    let cases = [
        (ModelParams::Tensor(ModelKind::Tucker, TensorParams { rank: Some(0), ..TensorParams::default() }), "rank"),
        (
            ModelParams::Tensor(ModelKind::Parafac, TensorParams { learning_rate: 5.0, ..TensorParams::default() }),
            "learning_rate",
        ),
        (ModelParams::Svr(SvrParams { c: -1.0, ..SvrParams::default() }), "`c`"),
        (ModelParams::Rbf(RbfParams { centres: 0, ..RbfParams::default() }), "centres"),
    ];
    for (p, key) in cases {
        let e = FittedModel::fit(&p, &fd, 0, None).unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
    }
}

#[test]
fn a_non_finite_loss_is_an_error_not_a_model() {
    let (_, mut fd) = small_data();
    // a poisoned target (data files cannot hold one: loading rejects them)
    fd.y[5] = f64::INFINITY;
    for kind in [ModelKind::Tucker, ModelKind::Parafac] {
        let p = ModelParams::Tensor(kind, small_tensor(3, 4));
        let e = FittedModel::fit(&p, &fd, 0, None).unwrap_err().to_string();
        assert!(e.contains("non-finite loss at epoch 1"), "{e}");
    }
    let p = ModelParams::Rbf(RbfParams { centres: 20, max_epochs: 2, ..RbfParams::default() });
    let e = FittedModel::fit(&p, &fd, 0, None).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
}
