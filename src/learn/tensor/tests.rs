//! Gradients against finite differences, the per-tick path against the batch path.

use super::*;
use rand::Rng;

fn model(core: Core, ranks: [usize; 3], linear: [bool; 3], n_out: usize, seed: u64) -> TensorModel {
    let lay = layout(core, ranks, linear, n_out);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut params: Vec<f64> = (0..lay.len).map(|_| rng.random_range(-0.5..0.5)).collect();
    for m in 0..3 {
        for r in 0..ranks[m] {
            for t in 0..D {
                params[lay.l[m] + r * DD + t * D + t] += 1.0;
                for c in t + 1..D {
                    params[lay.l[m] + r * DD + t * D + c] = 0.0;
                }
            }
        }
    }
    TensorModel { core, ranks, linear, n_out, params, core32: Vec::new(), kern_soa: Vec::new() }.with_inference_copy()
}

/// Analytic gradients against central differences of the batch loss.
fn check_gradients(core: Core, ranks: [usize; 3], linear: [bool; 3], n_out: usize) {
    let mut m = model(core, ranks, linear, n_out, 5);
    let lay = m.layout();
    let b = 6;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let x: Vec<f64> = (0..b * NIN).map(|_| rng.random_range(-0.6..0.6)).collect();
    let y: Vec<f64> = (0..b * n_out).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut w = Work::new(&m, b);
    let loss = |m: &TensorModel, w: &mut Work| {
        m.forward(&lay, &x, b, w);
        w.phi[..b * n_out].iter().zip(&y).map(|(p, t)| (p - t) * (p - t)).sum::<f64>()
    };
    loss(&m, &mut w);
    for k in 0..b * n_out {
        w.e[k] = 2.0 * (w.phi[k] - y[k]);
    }
    m.backward(&lay, &x, b, &mut w);
    let grad = w.grad.clone();
    let h = 1e-6;
    for i in (0..m.params.len()).step_by(7) {
        let v = m.params[i];
        m.params[i] = v + h;
        let lp = loss(&m, &mut w);
        m.params[i] = v - h;
        let lm = loss(&m, &mut w);
        m.params[i] = v;
        let fd = (lp - lm) / (2.0 * h);
        assert!((fd - grad[i]).abs() < 1e-5 * (1.0 + fd.abs()), "param {i}: analytic {} vs numeric {fd}", grad[i]);
    }
}

#[test]
fn tucker_gradients_are_exact() {
    check_gradients(Core::Tucker, [4, 3, 5], [false; 3], 1);
    check_gradients(Core::Tucker, [3, 4, 2], [false; 3], 3);
    check_gradients(Core::Tucker, [3, 4, 0], [false, false, true], 2);
    check_gradients(Core::Tucker, [2, 3, 4], [true, false, true], 1);
}

#[test]
fn parafac_gradients_are_exact() {
    check_gradients(Core::Parafac, [5, 5, 5], [false; 3], 1);
    check_gradients(Core::Parafac, [4, 4, 4], [false; 3], 2);
}

/// For `rows` random inputs and each mode of a Tucker model with ranks 30, 11
/// and 5: the per-kernel loop's activations and `kernels`' from the
/// structure-of-arrays copy, handed to `check` with the mode.
fn compare_kernels(
    seed: u64,
    rows: usize,
    kernels: fn(&[f64], usize, &[f64], &mut [f64]),
    check: impl Fn(usize, &[f64], &[f64]),
) {
    let m = model(Core::Tucker, [30, 11, 5], [false, false, true], 1, 4);
    let lay = m.layout();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..rows {
        let x: Vec<f64> = (0..NIN).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut off = 0;
        for mode in 0..3 {
            let r = m.ranks[mode];
            let (mut a, mut b) = ([0.0; MAX_RANK + AFFINE], [0.0; MAX_RANK + AFFINE]);
            m.kernel_row(&lay, mode, &x, &mut a[..m.sizes()[mode]]);
            kernels(&m.kern_soa[off..off + soa_len(r)], r, &x[mode * D..(mode + 1) * D], &mut b[..r]);
            check(mode, &a[..r], &b[..r]);
            off += soa_len(r);
        }
    }
}

#[test]
fn the_simd_kernels_equal_the_per_kernel_loop_bit_for_bit() {
    compare_kernels(9, 20, kernels_soa, |mode, a, b| assert_eq!(a, b, "mode {mode}"));
}

#[test]
fn the_per_tick_kernels_are_the_per_kernel_loop_within_1e_14_absolute() {
    compare_kernels(10, 50, kernels_soa_tick, |mode, a, b| {
        for q in 0..a.len() {
            // activations lie in [0, 1]: the error that reaches an output is absolute
            assert!((a[q] - b[q]).abs() <= 1e-14, "mode {mode}, kernel {q}: {} against {}", b[q], a[q]);
        }
    });
}

#[test]
fn single_row_prediction_matches_the_batch_path() {
    for core in [Core::Tucker, Core::Parafac] {
        let m = model(core, [6, 6, 6], [false; 3], 2, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let x: Vec<f64> = (0..10 * NIN).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut batch = vec![0.0; 20];
        m.predict_rows(&x, &mut batch);
        for i in 0..10 {
            let mut one = [0.0; 2];
            m.predict_row(&x[i * NIN..(i + 1) * NIN], &mut one);
            for o in 0..2 {
                // the per-tick path reads an f32 copy of the Tucker core: within 1e-5 of
                // the standardised output (the bound: 1e-5 of the torque's std)
                let tol = if core == Core::Tucker { 1e-5 } else { 1e-12 };
                assert!((one[o] - batch[i * 2 + o]).abs() < tol, "{} vs {}", one[o], batch[i * 2 + o]);
            }
        }
    }
}

/// Targets of one joint's input each: a Tucker model with per-joint kernels
/// learns them, with its kernels' metrics kept to their one joint; the
/// paper's kernels over the whole mode, at the same rank, do far worse.
#[test]
fn per_joint_kernels_see_one_joint_and_learn_its_effects() {
    use crate::data::{Dataset, NCOL};
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let rows: Vec<[f64; NCOL]> = (0..2400)
        .map(|_| {
            let mut r = [0.0f64; NCOL];
            for v in &mut r[..NIN] {
                *v = rng.random_range(-1.7..1.7);
            }
            // a ripple along joint 2's angle and a Stribeck-like step in joint 4's velocity
            r[NIN] = (3.0 * r[2]).sin() + (6.0 * r[D + 4]).tanh();
            r
        })
        .collect();
    let ds = Dataset::from_rows(&rows);
    let (train, val): (Vec<usize>, Vec<usize>) = ((0..2000).collect(), (2000..2400).collect());
    let data = FitData::new(&ds, &train, &val);
    let fit_with = |kernels: KernelShape| {
        let p = TensorParams { kernels, max_epochs: 150, patience: 150, lr_drops: 0, ..TensorParams::default() };
        let ranks = [28; 3];
        let centres = mode_centres(&data.x, ranks, kernels, 20, 1).unwrap();
        let task = TensorTask {
            core: Core::Tucker,
            params: &p,
            ranks,
            linear: [false; 3],
            core_l2: 0.0,
            outputs: &[0],
            centres: &centres,
            seed: 1,
            model_name: "tucker",
        };
        let m = fit(&task, &data, None).unwrap();
        let mut pred = vec![0.0; data.nv()];
        m.predict_rows(&data.xv, &mut pred);
        let yv: Vec<f64> = (0..data.nv()).map(|i| data.yv[i * NJ]).collect();
        (m, mse(&pred, &yv))
    };
    let (joint, joint_nmse) = fit_with(KernelShape::Joint);
    let (_, mode_nmse) = fit_with(KernelShape::Mode);
    assert!(joint_nmse < 0.15 && joint_nmse < 0.5 * mode_nmse, "per joint {joint_nmse}, whole mode {mode_nmse}");
    // each kernel's metric sees its joint alone, and its centre sits on that joint's axis
    let lay = joint.layout();
    for m in 0..3 {
        for r in 0..28 {
            let j = r % NJ;
            let l = &joint.params[lay.l[m] + r * DD..lay.l[m] + (r + 1) * DD];
            assert!(l[j * D + j] != 0.0 && l.iter().enumerate().all(|(e, &v)| e == j * D + j || v == 0.0));
            let mu = &joint.params[lay.mu[m] + r * D..lay.mu[m] + (r + 1) * D];
            assert!(mu.iter().enumerate().all(|(t, &v)| t == j || v == 0.0), "mode {m} kernel {r}: {mu:?}");
        }
    }
    // the four kernels of a joint start at its 1/8, 3/8, 5/8 and 7/8 quantiles of the training rows
    let c = mode_centres(&data.x, [28; 3], KernelShape::Joint, 20, 1).unwrap();
    let mut q2: Vec<f64> = (0..data.n()).map(|i| data.x[i * NIN + 2]).collect();
    q2.sort_by(f64::total_cmp);
    let starts: Vec<f64> = [2, 9, 16, 23].iter().map(|&r| c[0][r * D + 2]).collect();
    assert_eq!(starts, [q2[250], q2[750], q2[1250], q2[1750]]);
}

#[test]
fn mixed_kernels_are_half_over_the_mode_and_half_per_joint() {
    use crate::data::{Dataset, NCOL};
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let rows: Vec<[f64; NCOL]> = (0..400).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
    let data = FitData::new(&Dataset::from_rows(&rows), &(0..400).collect::<Vec<_>>(), &[]);
    let mixed = mode_centres(&data.x, [28; 3], KernelShape::Mixed, 20, 2).unwrap();
    let whole = mode_centres(&data.x, [14; 3], KernelShape::Mode, 20, 2).unwrap();
    let mut q0: Vec<f64> = (0..400).map(|i| data.x[i * NIN]).collect();
    q0.sort_by(f64::total_cmp);
    // kernels 0..14: the k-means centres of 14; kernel 14 the first of joint 1's two (quantile 1/4), 21 the second
    assert_eq!(mixed[0][..14 * D], whole[0][..]);
    assert_eq!(&mixed[0][14 * D..15 * D], &[q0[100], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(mixed[0][21 * D], q0[300]);
    assert_eq!((0..28).map(|r| KernelShape::Mixed.joint_of(r, 28)).filter(Option::is_some).count(), 14);
}

/// Predicts a fixed standardised row: the validation nMSE's test double.
#[derive(Clone, Debug)]
struct Constant([f64; NJ]);

impl crate::learn::kind::Learned for Constant {
    fn predict_row(&self, _: &[f64], z: &mut [f64; NJ]) {
        *z = self.0;
    }
    fn n_params(&self) -> usize {
        0
    }
    fn write(&self, _: &mut crate::learn::kind::Writer) {}
}

#[test]
fn every_kind_scores_validation_by_the_one_nmse_helper() {
    use crate::data::{Dataset, NCOL};
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // the validation rows' targets spread 3× the training rows': an MSE of
    // standardised targets (what the tensor kind ranked by before) reads 9×
    let rows: Vec<[f64; NCOL]> = (0..600)
        .map(|i| {
            let mut r = [0.0f64; NCOL];
            for v in &mut r[..NIN] {
                *v = rng.random_range(-1.0..1.0);
            }
            let s = if i < 400 { 1.0 } else { 3.0 };
            for j in 0..NJ {
                r[NIN + j] = s * rng.random_range(-1.0..1.0);
            }
            r
        })
        .collect();
    let ds = Dataset::from_rows(&rows);
    let data = FitData::new(&ds, &(0..400).collect::<Vec<_>>(), &(400..600).collect::<Vec<_>>());
    let nv = data.nv();
    let mean: [f64; NJ] = std::array::from_fn(|j| (0..nv).map(|i| data.yv[i * NJ + j]).sum::<f64>() / nv as f64);
    let z: Vec<f64> = (0..nv).flat_map(|_| mean).collect();
    // the mean of the validation rows scores 100 % on every joint
    assert!((data.validation_nmse(&z) - 100.0).abs() < 1e-9, "{}", data.validation_nmse(&z));
    let tensor = super::kind::validation_nmse(&Constant(mean), &data);
    assert!((tensor - 100.0).abs() < 1e-9, "the tensor kind's score is the helper's: {tensor}");
    let old = 100.0 * crate::learn::mse(&z, &data.yv);
    assert!(old > 500.0, "the standardised MSE differs here ({old}), so the test tells them apart");
    let empty = FitData::new(&ds, &(0..400).collect::<Vec<_>>(), &[]);
    assert!(empty.validation_nmse(&[]).is_infinite() && empty.validation_nmse_of(&[1.0; NJ]).is_infinite());
    assert!(data.validation_nmse_of(&[f64::NAN; NJ]).is_infinite(), "a non-finite error ranks last");
}
