//! The models on the real SARCOS sample: protocol pieces, accuracy sanity,
//! determinism, model files, allocation-free prediction.

use harness::data::metrics::{mean, nmse_percent, variance_per_joint};
use harness::data::{split, Dataset, SplitKind, NIN};
use harness::learn::file::{from_bytes, to_bytes};
use harness::learn::params::{GpParams, RbfParams, SvrParams, TensorParams};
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
    let (tk, _) = score(&ds, &ModelParams::new(ModelKind::Tucker, small_tensor(40, 8)), 1);
    assert!(mean(&tk) < 0.6 * mean(&lin), "tucker {:.2} % vs linear {:.2} %", mean(&tk), mean(&lin));
}

/// Every kind, small and fast, on the first 1500 SARCOS rows.
fn every_kind_small() -> Vec<ModelParams> {
    vec![
        ModelParams::default_for(ModelKind::Linear),
        ModelParams::new(ModelKind::Rbf, RbfParams { centres: 40, max_epochs: 3, ..RbfParams::paper() }),
        ModelParams::new(ModelKind::Svr, SvrParams { c: 10.0, ..SvrParams::paper() }),
        ModelParams::new(ModelKind::Gp, GpParams { hyper_rows: 200, iterations: 8, ..GpParams::default() }),
        ModelParams::new(ModelKind::Tucker, small_tensor(3, 5)),
        ModelParams::new(ModelKind::Parafac, small_tensor(3, 6)),
        ModelParams::new(ModelKind::TuckerShared, small_tensor(3, 5)),
        ModelParams::new(ModelKind::TuckerAffine, small_tensor(3, 6)),
        ModelParams::new(ModelKind::Tucker, TensorParams { ensemble: 3, ..small_tensor(2, 4) }),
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
        // a version-1 file (before the base torque's standardisation) still loads
        let kl = u32::from_le_bytes(bytes[18..22].try_into().unwrap()) as usize;
        let at = 22 + kl + 8;
        let u = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap()) as usize;
        let std_at = at + 8 + u(at) + 8;
        let base_at = std_at + 8 + 8 * u(std_at);
        assert_eq!(u(base_at), 0, "no base torque: an empty block");
        let mut v1 = bytes[..base_at].to_vec();
        v1.extend_from_slice(&bytes[base_at + 8..bytes.len() - 8]);
        v1[14..18].copy_from_slice(&1u32.to_le_bytes());
        let plen = (u(22 + kl) - 8) as u64;
        v1[22 + kl..at].copy_from_slice(&plen.to_le_bytes());
        let sum = harness::learn::file::fnv1a(&v1);
        v1.extend_from_slice(&sum.to_le_bytes());
        assert_eq!(from_bytes(&v1, p).unwrap(), FittedModel { selection: None, ..m.clone() }, "{}", m.kind);
        let mut v3 = bytes.clone();
        v3[14] = 3;
        let e = from_bytes(&v3, p).unwrap_err().to_string();
        assert!(e.contains("version 3") && e.contains("versions 1 to 2"), "{e}");
        let e = from_bytes(b"q,qd,qdd\n1,2,3\n", p).unwrap_err().to_string();
        assert!(e.contains("not a harness model file"), "{e}");
    }
}

#[test]
fn fitting_is_deterministic_for_a_seed() {
    let (_, fd) = small_data();
    for p in [
        ModelParams::new(ModelKind::Tucker, small_tensor(3, 5)),
        ModelParams::new(ModelKind::Rbf, RbfParams { centres: 30, max_epochs: 2, ..RbfParams::paper() }),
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
        (ModelParams::new(ModelKind::Tucker, TensorParams { rank: Some(0), ..TensorParams::default() }), "rank"),
        (
            ModelParams::new(ModelKind::Parafac, TensorParams { learning_rate: 5.0, ..TensorParams::default() }),
            "learning_rate",
        ),
        (ModelParams::new(ModelKind::Svr, SvrParams { c: -1.0, ..SvrParams::default() }), "`c`"),
        (ModelParams::new(ModelKind::Rbf, RbfParams { centres: 0, ..RbfParams::default() }), "centres"),
        (
            ModelParams::new(ModelKind::Rbf, RbfParams { centres_grid: vec![10, 0], ..RbfParams::default() }),
            "centres_grid",
        ),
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
        let p = ModelParams::new(kind, small_tensor(3, 4));
        let e = FittedModel::fit(&p, &fd, 0, None).unwrap_err().to_string();
        assert!(e.contains("non-finite loss at epoch 1"), "{e}");
    }
    let p = ModelParams::new(ModelKind::Rbf, RbfParams { centres: 20, max_epochs: 2, ..RbfParams::paper() });
    let e = FittedModel::fit(&p, &fd, 0, None).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
}

#[test]
fn auto_rank_keeps_the_candidate_with_the_lowest_validation_error() {
    let (ds, fd) = small_data();
    let p = TensorParams { max_epochs: 6, patience: 3, ..TensorParams::default() };
    assert!(p.is_auto(), "no rank given: auto");
    let m = FittedModel::fit(&ModelParams::new(ModelKind::Tucker, p), &fd, 3, None).unwrap();
    let sel = m.selection.as_ref().expect("auto records its selection");
    // both penalties at the smallest rank, then at least one larger rank
    assert!(sel.candidates.len() >= 3, "{sel:?}");
    let best = sel.candidates.iter().map(|c| c.val_nmse).fold(f64::INFINITY, f64::min);
    assert_eq!(sel.candidates[sel.picked].val_nmse, best, "{sel:?}");
    let Some(picked) = m.params.get::<TensorParams>() else { panic!("tensor") };
    assert!(!picked.is_auto() && picked.core_l2.is_some(), "the stored params are the picked ones");
    assert_eq!(m.picked().unwrap(), picked.describe(ModelKind::Tucker));
    // the kept model is the picked candidate: its validation nMSE is the recorded one
    let val = ds.subset(&split(ds.len(), SplitKind::Random, 5, 0).unwrap().val);
    let pred = m.predict_dataset(&val);
    // (the one validation nMSE: each joint's MSE in % of its validation variance)
    let var = variance_per_joint(&val.targets);
    let v = mean(&nmse_percent(&pred, &val.targets, &var));
    assert!((v - best).abs() < 1e-6 * best.max(1.0), "refitted? {v} vs recorded {best}");
    // a file keeps the picked ranks and predicts the same
    let back = from_bytes(&to_bytes(&m), std::path::Path::new("m")).unwrap();
    assert_eq!(back.params, m.params);
    assert!(back.selection.is_none());
    // the same seed picks the same
    let again = FittedModel::fit(
        &ModelParams::new(ModelKind::Tucker, TensorParams { max_epochs: 6, patience: 3, ..TensorParams::default() }),
        &fd,
        3,
        None,
    )
    .unwrap();
    let vals =
        |m: &FittedModel| m.selection.as_ref().unwrap().candidates.iter().map(|c| c.val_nmse).collect::<Vec<_>>();
    assert_eq!(vals(&again), vals(&m));
    assert_eq!(again.params, m.params);
}

#[test]
fn a_gp_fits_a_smooth_function_and_finds_the_irrelevant_inputs() {
    // y depends on inputs 0 and 8 only; the ARD length scales of the other inputs grow
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let n = 700;
    let mut rows = Vec::new();
    for _ in 0..n {
        let x: Vec<f64> = (0..NIN).map(|_| rng.random_range(-2.0..2.0)).collect();
        let f = (1.5 * x[0]).sin() + 0.5 * x[8] * x[8];
        let mut r = [0.0; NIN + NJ];
        r[..NIN].copy_from_slice(&x);
        for j in 0..NJ {
            r[NIN + j] = f * (1.0 + j as f64) + 0.01 * rng.random_range(-1.0..1.0);
        }
        rows.push(r);
    }
    let ds = Dataset::from_rows(&rows);
    let train: Vec<usize> = (0..500).collect();
    let val: Vec<usize> = (500..520).collect();
    let test: Vec<usize> = (520..n).collect();
    let fd = FitData::new(&ds, &train, &val);
    let m = FittedModel::fit(
        &ModelParams::new(ModelKind::Gp, GpParams { hyper_rows: 300, iterations: 60, ..GpParams::default() }),
        &fd,
        1,
        None,
    )
    .unwrap();
    let t = ds.subset(&test);
    let train_y: Vec<f64> = train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let nmse = nmse_percent(&m.predict_dataset(&t), &t.targets, &variance_per_joint(&train_y));
    assert!(mean(&nmse) < 1.0, "GP nMSE {nmse:?}");
    let Some(gp) = m.inner.as_any().downcast_ref::<harness::learn::gp::Gp>() else { panic!("gp") };
    let j = &gp.joints[0];
    // relevance 1/ℓ² of the two used inputs above every unused one
    let used = j.inv_l2[0].min(j.inv_l2[8]);
    let unused = (0..NIN).filter(|&d| d != 0 && d != 8).map(|d| j.inv_l2[d]).fold(0.0, f64::max);
    assert!(used > 10.0 * unused, "1/ℓ²: {:?}", j.inv_l2);
    // on 60 inducing inputs (k-means centres): the same hyperparameters, a
    // posterior of 60 weights, close to the exact one on held-out rows
    let sparse = FittedModel::fit(
        &ModelParams::new(
            ModelKind::Gp,
            GpParams { hyper_rows: 300, iterations: 60, inducing: 60, ..GpParams::default() },
        ),
        &fd,
        1,
        None,
    )
    .unwrap();
    let Some(sg) = sparse.inner.as_any().downcast_ref::<harness::learn::gp::Gp>() else { panic!("gp") };
    assert_eq!((sg.n(), sg.joints[0].alpha.len(), &sg.joints[0].inv_l2), (60, 60, &j.inv_l2));
    let snmse = nmse_percent(&sparse.predict_dataset(&t), &t.targets, &variance_per_joint(&train_y));
    assert!(mean(&snmse) < 3.0, "sparse {snmse:?} exact {nmse:?}");
    // a model file keeps it
    let dir = tempfile::tempdir().unwrap();
    harness::learn::file::save(&sparse, &dir.path().join("g.model")).unwrap();
    let back = harness::learn::file::load(&dir.path().join("g.model")).unwrap();
    assert_eq!(back.predict_dataset(&t), sparse.predict_dataset(&t));
}

#[test]
fn an_ensemble_predicts_the_average_of_its_members() {
    let (ds, fd) = small_data();
    let one = |seed: u64| {
        FittedModel::fit(&ModelParams::new(ModelKind::Tucker, small_tensor(2, 4)), &fd, seed, None).unwrap()
    };
    let ens = FittedModel::fit(
        &ModelParams::new(ModelKind::Tucker, TensorParams { ensemble: 2, ..small_tensor(2, 4) }),
        &fd,
        9,
        None,
    )
    .unwrap();
    let (a, b) = (one(9), one(harness::learn::tensor::kind::member_seed(9, 1)));
    assert_ne!(a.predict_dataset(&ds)[..7], b.predict_dataset(&ds)[..7], "members differ");
    let (pa, pb, pe) = (a.predict_dataset(&ds), b.predict_dataset(&ds), ens.predict_dataset(&ds));
    for i in 0..pe.len() {
        assert!((pe[i] - 0.5 * (pa[i] + pb[i])).abs() < 1e-9 * (1.0 + pe[i].abs()), "row {} joint {}", i / NJ, i % NJ);
    }
    assert_eq!(ens.n_params(), a.n_params() + b.n_params());
}

#[test]
fn a_blend_averages_the_best_candidates_of_the_search() {
    let (ds, fd) = small_data();
    let auto = |blend: usize, ensemble: usize| {
        let p = TensorParams { max_epochs: 6, patience: 3, blend, ensemble, ..TensorParams::default() };
        FittedModel::fit(&ModelParams::new(ModelKind::TuckerAffine, p), &fd, 3, None).unwrap()
    };
    let (one, two) = (auto(1, 1), auto(2, 1));
    let sel = two.selection.as_ref().unwrap();
    assert_eq!(sel.candidates.len(), one.selection.as_ref().unwrap().candidates.len(), "the same search");
    assert_eq!(sel.averaged.len(), 2, "{sel:?}");
    assert_eq!(sel.averaged[0], sel.picked);
    let (b0, b1) = (sel.candidates[sel.averaged[0]].val_nmse, sel.candidates[sel.averaged[1]].val_nmse);
    let others = sel.candidates.iter().enumerate().filter(|(i, _)| *i != sel.picked).map(|(_, c)| c.val_nmse);
    assert_eq!(b1, others.fold(f64::INFINITY, f64::min), "the second best is blended in: {sel:?}");
    assert!(b0 <= b1);
    assert!(two.picked().unwrap().ends_with("+ next 1 averaged"), "{:?}", two.picked());
    // the first member is the blend-1 model; the blend predicts the average of its two members
    use harness::learn::kind::{Ensemble, Learned};
    use harness::learn::model::learned_bytes as bytes;
    let Some(Ensemble(members)) = two.inner.as_any().downcast_ref::<Ensemble>() else {
        panic!("an ensemble of candidates")
    };
    assert_eq!(members.len(), 2);
    assert_eq!(bytes(&*members[0]), bytes(&*one.inner));
    assert_ne!(bytes(&*members[0]), bytes(&*members[1]));
    let alone = |inner: &dyn Learned| FittedModel { inner: inner.clone_box(), ..two.clone() }.predict_dataset(&ds);
    let (p2, q0, q1) = (two.predict_dataset(&ds), alone(&*members[0]), alone(&*members[1]));
    for i in 0..p2.len() {
        let avg = 0.5 * (q0[i] + q1[i]);
        assert!((p2[i] - avg).abs() < 1e-9 * (1.0 + avg.abs()), "row {} joint {}", i / NJ, i % NJ);
    }
    assert_ne!(one.predict_dataset(&ds), p2);
    // seeds and candidates together: K seeds of the best, then the next candidates
    let both = auto(2, 2);
    let Some(Ensemble(m3)) = both.inner.as_any().downcast_ref::<Ensemble>() else { panic!("ensemble") };
    assert_eq!(m3.len(), 3);
    assert_eq!(bytes(&*m3[0]), bytes(&*members[0]));
    assert_eq!(bytes(&*m3[2]), bytes(&*members[1]));
    // files keep the members; fixed ranks and out-of-range counts are errors naming `blend`
    let back = from_bytes(&to_bytes(&both), std::path::Path::new("m")).unwrap();
    assert_eq!(bytes(&*back.inner), bytes(&*both.inner));
    let fixed = TensorParams { blend: 2, ..small_tensor(2, 4) };
    let e = FittedModel::fit(&ModelParams::new(ModelKind::Tucker, fixed), &fd, 3, None).unwrap_err().to_string();
    assert!(e.contains("blend") && e.contains("auto"), "{e}");
    let zero = TensorParams { blend: 0, ..TensorParams::default() };
    let e = FittedModel::fit(&ModelParams::new(ModelKind::Tucker, zero), &fd, 3, None).unwrap_err().to_string();
    assert!(e.contains("blend") && e.contains("1 to 8"), "{e}");
}

#[test]
fn a_constant_model_predicts_its_torque_for_every_input() {
    let ds = sarcos();
    let c: [f64; NJ] = std::array::from_fn(|j| j as f64 - 2.5);
    for p in every_kind_small() {
        let kind = p.kind();
        let m = FittedModel::constant(kind, p, c);
        assert_eq!(m.kind, kind);
        let all = m.predict_dataset(&ds);
        assert!(all.chunks(NJ).all(|r| r == c), "{kind}");
        let mut y = [1.0; NJ];
        m.predict_to(&[3.0; NIN], &mut y);
        assert_eq!(y, c, "{kind}");
    }
}

#[test]
fn the_fit_cache_misses_when_the_code_or_numeric_path_differs() {
    use harness::learn::cache::{FitCache, Identity, Source};
    let (_, fd) = small_data();
    let p = ModelParams::default_for(ModelKind::Linear);
    let d = tempfile::tempdir().unwrap();
    let here = FitCache::new(d.path().to_path_buf());
    let (a, s) = here.fit(&p, &fd, 1, None).unwrap();
    assert!(matches!(s, Source::Fitted { stored: Ok(()) }), "{s:?}");
    assert_eq!(here.fit(&p, &fd, 1, None).unwrap().1, Source::Cached);
    // each part of the identity, changed alone, is another address: a miss, then a fit of its own
    type Change = (&'static str, fn(&mut Identity));
    let changes: [Change; 6] = [
        ("sources", |i| i.sources = "0".repeat(64)),
        ("rustc", |i| i.rustc.push_str(" (patched)")),
        ("target", |i| i.target = "aarch64-unknown-linux-gnu".into()),
        ("libsvm", |i| i.libsvm += 1),
        ("libc", |i| i.libc.push_str(".1")),
        ("cpu", |i| i.cpu = "x86_64+sse4.2".into()),
    ];
    for (what, change) in changes {
        let mut other = here.clone();
        change(&mut other.identity);
        let (b, s) = other.fit(&p, &fd, 1, None).unwrap();
        assert!(matches!(s, Source::Fitted { .. }), "{what}: {s:?}");
        assert_eq!(to_bytes(&a), to_bytes(&b), "{what}: the same code refits the same model");
        assert_eq!(other.fit(&p, &fd, 1, None).unwrap().1, Source::Cached, "{what}");
    }
    // the identities present, this build's first; prune keeps only them
    let (ids, bad) = here.identities().unwrap();
    assert!(bad.is_empty(), "{bad:?}");
    assert_eq!(ids.len(), 7, "{ids:?}");
    assert_eq!(ids[0].identity.as_ref(), Some(&here.identity));
    assert!(ids.iter().all(|g| g.entries == 1 && g.bytes > 0), "{ids:?}");
    assert_eq!(here.prune().unwrap().0, 6);
    assert_eq!(here.size().unwrap().0, 1);
    assert_eq!(here.fit(&p, &fd, 1, None).unwrap().1, Source::Cached);
}

#[test]
fn the_builds_code_identity_is_the_hash_of_the_sources_it_was_built_from() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let files = harness::learn::code_id::fitting_sources(root).unwrap();
    for f in ["Cargo.lock", "src/learn/tensor/kernels.rs", "src/learn/gp.rs", "src/learn/cache.rs"] {
        assert!(files.contains(&std::path::PathBuf::from(f)), "{f} not covered: {files:?}");
    }
    let id = harness::learn::cache::Identity::current();
    assert_eq!(
        id.sources,
        harness::learn::code_id::sources_hash(root).unwrap(),
        "the build's hash is stale: build.rs did not rerun after src/learn or Cargo.lock changed"
    );
    assert!(id.rustc.starts_with("rustc 1."), "{}", id.rustc);
    // the profile and the features compiled for are part of it (a debug or a
    // target-cpu=native build fits other numbers, so it keys other entries)
    let profile = if cfg!(debug_assertions) { "profile debug" } else { "profile release" };
    assert!(id.build.starts_with(profile) && id.build.contains("opt-level "), "{}", id.build);
    assert_eq!(id.build.contains("avx2"), cfg!(target_feature = "avx2"), "{}", id.build);
    assert!(id.summary().contains(&id.build));
    // every CPU feature a multiversion kernel of src/learn dispatches on is probed
    for f in &files {
        let text = std::fs::read_to_string(root.join(f)).unwrap();
        for line in text.lines().filter(|l| l.contains("multiversion(targets(")) {
            for target in line.split('"').skip(1).step_by(2) {
                for feature in target.split('+').skip(1) {
                    assert!(
                        harness::learn::cache::CPU_FEATURES.contains(&feature),
                        "{}: {feature} is not part of the cache's CPU path",
                        f.display()
                    );
                }
            }
        }
    }
    assert!(id.cpu.starts_with(std::env::consts::ARCH), "{}", id.cpu);
}

#[test]
fn a_gp_with_the_base_feature_learns_a_step_in_the_base_torque_and_needs_that_torque() {
    // the target is a deadzone-like step in a "base torque" that is a
    // nonlinear function of all 21 inputs: easy given the torque, hard without it
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let n = 900;
    let (mut rows, mut base) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let x: Vec<f64> = (0..NIN).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut r = [0.0; NIN + NJ];
        r[..NIN].copy_from_slice(&x);
        for j in 0..NJ {
            let b = (x[j] * x[NJ + j] + (x[2 * NJ + j] + x[(j + 3) % NIN]).sin()) * (1.0 + j as f64);
            base.push(b);
            r[NIN + j] = (1.0 + j as f64) * b.signum() + 0.1 * b + 0.01 * rng.random_range(-1.0..1.0);
        }
        rows.push(r);
    }
    let ds = Dataset::from_rows(&rows);
    let (train, val, test): (Vec<usize>, Vec<usize>, Vec<usize>) =
        ((0..600).collect(), (600..630).collect(), (630..n).collect());
    let fd = FitData::with_base(&ds, &base, &train, &val);
    let params = |on: bool| {
        ModelParams::new(
            ModelKind::Gp,
            GpParams { hyper_rows: 300, iterations: 40, inducing: 200, base_feature: on, ..GpParams::default() },
        )
    };
    let with = FittedModel::fit(&params(true), &fd, 1, None).unwrap();
    let without = FittedModel::fit(&params(false), &fd, 1, None).unwrap();
    assert!(with.takes_base() && !without.takes_base());
    // on rows without a base torque (a plain twin) the setting is not taken, and the model file says so
    let plain = FittedModel::fit(&params(true), &FitData::new(&ds, &train, &val), 1, None).unwrap();
    assert!(!plain.takes_base());
    assert!(!plain.params.get::<GpParams>().unwrap().base_feature);
    let t = ds.subset(&test);
    let tb: Vec<f64> = test.iter().flat_map(|&i| base[i * NJ..(i + 1) * NJ].to_vec()).collect();
    let var = variance_per_joint(&train.iter().flat_map(|&i| ds.target(i).to_vec()).collect::<Vec<_>>());
    let e_with = mean(&nmse_percent(&with.predict_dataset_with_base(&t, Some(&tb)), &t.targets, &var));
    let e_without = mean(&nmse_percent(&without.predict_dataset_with_base(&t, Some(&tb)), &t.targets, &var));
    assert!(e_with < 0.5 * e_without, "with the base torque {e_with:.1} %, without {e_without:.1} %");
    // one row at a time (the loop's path, the GP's per-tick kernels) gives the
    // batch's numbers to within 1e-9 N m per N m; without the torque, NaN
    let pred = with.predict_dataset_with_base(&t, Some(&tb));
    let mut y = [0.0; NJ];
    for i in [0, 17, 200] {
        let x: [f64; NIN] = t.input(i).try_into().unwrap();
        with.predict_with_base(&x, tb[i * NJ..(i + 1) * NJ].try_into().unwrap(), &mut y);
        for (a, b) in y.iter().zip(&pred[i * NJ..(i + 1) * NJ]) {
            assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "row {i}: per tick {a}, batched {b}");
        }
        with.predict_to(&x, &mut y);
        assert!(y.iter().all(|v| v.is_nan()), "a model that takes the base torque cannot answer without it");
    }
    assert!(with.predict_dataset(&t).iter().all(|v| v.is_nan()));
    // a plain model ignores the base torque
    assert_eq!(without.predict_dataset_with_base(&t, Some(&tb)), without.predict_dataset(&t));
    // a model file keeps the base torque's standardisation; a damaged one is refused
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("g.model");
    harness::learn::file::save(&with, &path).unwrap();
    let back = harness::learn::file::load(&path).unwrap();
    assert_eq!(back, with);
    assert_eq!(back.predict_dataset_with_base(&t, Some(&tb)), pred);
    // harness predict refuses it: a data file has no base torque
    let csv = dir.path().join("rows.csv");
    let text: String =
        rows.iter().map(|r| r.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",") + "\n").collect();
    std::fs::write(&csv, text).unwrap();
    let out = run(dir.path(), &["predict", "--model", "g.model", "--data", "rows.csv", "--out", "pred.csv"]);
    let err = stderr(&out);
    assert!(!out.status.success() && err.contains("base_feature") && err.contains("g.model"), "{err}");
    assert!(!dir.path().join("pred.csv").exists());
}

#[test]
fn the_svr_picks_c_epsilon_and_gamma_on_the_validation_rows_and_stores_what_it_used() {
    let (_, fd) = small_data();
    let grid = SvrParams {
        c_grid: vec![0.01, 10.0],
        epsilon_grid: vec![0.1],
        gamma_grid: vec![1.0 / 21.0, 5.0],
        search_rows: 400,
        ..SvrParams::default()
    };
    let m = FittedModel::fit(&ModelParams::new(ModelKind::Svr, grid.clone()), &fd, 3, None).unwrap();
    let sel = m.selection.as_ref().expect("a search records its candidates");
    assert_eq!(sel.candidates.len(), 4, "every combination of the grids");
    let best = sel.candidates.iter().map(|c| c.val_nmse).fold(f64::INFINITY, f64::min);
    assert_eq!(sel.candidates[sel.picked].val_nmse, best);
    // a nearly unpenalised or a very narrow kernel explains little of SARCOS: the picked one is C 10, γ 1/21
    assert_eq!(sel.candidates[sel.picked].label, "C 10, ε 0.1, γ 0.0476", "{:?}", sel.candidates);
    let used: &SvrParams = m.params.get::<SvrParams>().unwrap();
    assert_eq!((used.c, used.epsilon, used.gamma), (10.0, 0.1, Some(1.0 / 21.0)));
    assert!(!used.searches(), "the model file states the values it was fitted with");
    assert_eq!(m.picked().as_deref(), Some("C 10, ε 0.1, γ 0.0476"));
    // fitted on the 400 rows the values were chosen on, and says so: the
    // same as fitting those values directly on those rows, not on every row
    assert!(fd.n() > 400);
    assert_eq!(used.fit_rows, Some(400));
    let fixed = FittedModel::fit(&ModelParams::new(ModelKind::Svr, used.clone()), &fd, 3, None).unwrap();
    let t = sarcos().subset(&(1500..1700).collect::<Vec<_>>());
    assert_eq!(fixed.predict_dataset(&t), m.predict_dataset(&t));
    assert!(fixed.selection.is_none());
    let every = SvrParams { fit_rows: None, ..used.clone() };
    let every = FittedModel::fit(&ModelParams::new(ModelKind::Svr, every), &fd, 3, None).unwrap();
    assert_ne!(every.predict_dataset(&t), m.predict_dataset(&t), "every row is another fit");
    // a grid value out of range names its key
    let bad = SvrParams { gamma_grid: vec![0.1, -1.0], ..SvrParams::default() };
    let e = FittedModel::fit(&ModelParams::new(ModelKind::Svr, bad), &fd, 3, None).unwrap_err().to_string();
    assert!(e.contains("gamma_grid") && e.contains("-1"), "{e}");
    // the paper's SVR searches nothing
    assert!(!SvrParams::paper().searches() && SvrParams::default().searches());
}

#[test]
fn the_gp_picks_a_factor_on_its_length_scales_per_joint_on_the_validation_rows() {
    let (_, fd) = small_data();
    let p = |f: Vec<f64>| {
        ModelParams::new(
            ModelKind::Gp,
            GpParams { hyper_rows: 200, iterations: 20, inducing: 100, scale_factors: f, ..GpParams::default() },
        )
    };
    let m = FittedModel::fit(&p(vec![0.5, 1.0, 3.0]), &fd, 2, None).unwrap();
    let sel = m.selection.as_ref().expect("several factors are a search");
    assert_eq!(sel.candidates.len(), 4, "one per factor and the per-joint picks");
    assert_eq!(sel.picked, 3);
    let per_joint = sel.candidates[3].val_nmse;
    assert!(sel.candidates[..3].iter().all(|c| per_joint <= c.val_nmse + 1e-9), "{:?}", sel.candidates);
    assert!(sel.candidates[3].label.starts_with("ℓ × ") && sel.candidates[3].label.ends_with(" per joint"));
    // the kept length scales are the likelihood's times the picked factor: factor 1 everywhere is the plain fit
    let plain = FittedModel::fit(&p(Vec::new()), &fd, 2, None).unwrap();
    assert!(plain.selection.is_none());
    let gp = |m: &FittedModel| m.inner.as_any().downcast_ref::<harness::learn::gp::Gp>().unwrap().joints.clone();
    let (a, b) = (gp(&m), gp(&plain));
    let factors: Vec<&str> =
        sel.candidates[3].label["ℓ × ".len()..].trim_end_matches(" per joint").split('·').collect();
    for j in 0..NJ {
        let f: f64 = factors[j].parse().unwrap();
        for t in 0..NIN {
            let want = b[j].inv_l2[t] / (f * f);
            assert!((a[j].inv_l2[t] - want).abs() <= 1e-12 * want.abs().max(1e-300), "joint {j} input {t}");
        }
    }
    let e = FittedModel::fit(&p(vec![1.0, 0.0]), &fd, 2, None).unwrap_err().to_string();
    assert!(e.contains("scale_factors"), "{e}");
    // one factor is no search, but it acts: the length scales are the likelihood's times it
    let one = FittedModel::fit(&p(vec![2.0]), &fd, 2, None).unwrap();
    assert!(one.selection.is_none());
    let c = gp(&one);
    for j in 0..NJ {
        for t in 0..NIN {
            let want = b[j].inv_l2[t] / 4.0;
            assert!((c[j].inv_l2[t] - want).abs() <= 1e-12 * want.abs().max(1e-300), "[2.0]: joint {j} input {t}");
        }
    }
}

#[test]
fn a_gp_joint_worse_than_the_training_mean_on_validation_predicts_the_mean() {
    // joint 4's effect flips sign between the training and the validation
    // rows (it does not carry over); every other joint's carries
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let rows: Vec<[f64; NIN + NJ]> = (0..600)
        .map(|i| {
            let mut r = [0.0f64; NIN + NJ];
            for v in &mut r[..NIN] {
                *v = rng.random_range(-2.0..2.0);
            }
            let f = (1.5 * r[0]).sin();
            for j in 0..NJ {
                r[NIN + j] = if j == 3 && i >= 500 { -f } else { f };
            }
            r
        })
        .collect();
    let ds = Dataset::from_rows(&rows);
    let (train, val): (Vec<usize>, Vec<usize>) = ((0..500).collect(), (500..600).collect());
    let fd = FitData::new(&ds, &train, &val);
    let p = |mean_candidate: bool| {
        let gp = GpParams { hyper_rows: 200, iterations: 20, inducing: 60, mean_candidate, ..GpParams::default() };
        FittedModel::fit(&ModelParams::new(ModelKind::Gp, gp), &fd, 3, None).unwrap()
    };
    let (m, plain) = (p(true), p(false));
    let sel = m.selection.as_ref().expect("the mean is a validated choice");
    assert_eq!(sel.candidates[1].label, "mean");
    assert_eq!(sel.candidates[sel.picked].label, "ℓ × 1·1·1·mean·1·1·1 per joint");
    let gp = |m: &FittedModel| m.inner.as_any().downcast_ref::<harness::learn::gp::Gp>().unwrap().joints.clone();
    let (a, b) = (gp(&m), gp(&plain));
    assert!(a[3].alpha.iter().all(|&w| w == 0.0) && b[3].alpha.iter().any(|&w| w != 0.0));
    for j in (0..NJ).filter(|&j| j != 3) {
        assert_eq!(a[j].alpha, b[j].alpha, "joint {j} keeps its GP");
    }
    // joint 4 predicts its training mean on every row
    let pred = m.predict_dataset(&ds);
    let mean4 = train.iter().map(|&i| ds.target(i)[3]).sum::<f64>() / train.len() as f64;
    assert!((0..ds.len()).all(|i| (pred[i * NJ + 3] - mean4).abs() < 1e-9), "{} vs {mean4}", pred[3]);
}

#[test]
fn the_rbf_network_picks_its_number_of_centres_on_the_validation_rows() {
    let (_, fd) = small_data();
    let p = RbfParams { centres_grid: vec![3, 40], max_epochs: 4, ..RbfParams::default() };
    let m = FittedModel::fit(&ModelParams::new(ModelKind::Rbf, p.clone()), &fd, 1, None).unwrap();
    let sel = m.selection.as_ref().expect("a grid is a search");
    let labels: Vec<&str> = sel.candidates.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(labels, ["3 centres", "40 centres"]);
    let best = if sel.candidates[0].val_nmse <= sel.candidates[1].val_nmse { 0 } else { 1 };
    assert_eq!(sel.picked, best);
    // what is kept is the picked network itself, and its params say how many centres it has
    let k = [3, 40][best];
    let rbf = m.inner.as_any().downcast_ref::<harness::learn::rbf::Rbf>().expect("an rbf");
    assert_eq!(rbf.k, k);
    let kept: &RbfParams = m.params.get().unwrap();
    assert_eq!((kept.centres, kept.centres_grid.is_empty()), (k, true));
    let alone = RbfParams { centres: k, centres_grid: Vec::new(), ..p };
    let one = FittedModel::fit(&ModelParams::new(ModelKind::Rbf, alone), &fd, 1, None).unwrap();
    assert_eq!(one.predict_dataset(&small_data().0), m.predict_dataset(&small_data().0));
    // the paper's network: 1000 centres, no search
    assert!(RbfParams::paper().centres_grid.is_empty() && RbfParams::paper().centres == 1000);
}

#[test]
fn a_gp_on_inducing_inputs_is_labelled_sparse_with_its_count() {
    let p = |inducing| ModelParams::new(ModelKind::Gp, GpParams { inducing, ..GpParams::default() });
    assert_eq!(ModelKind::Gp.label_for(&p(500)), "GP (sparse, 500 inducing inputs, ARD squared exp.)");
    assert_eq!(ModelKind::Gp.label_for(&p(0)), "GP (exact, ARD squared exp.)");
    assert_eq!(ModelKind::Linear.label_for(&ModelParams::default_for(ModelKind::Linear)), ModelKind::Linear.label());
}
