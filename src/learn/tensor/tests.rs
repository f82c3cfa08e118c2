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

#[test]
fn the_simd_kernels_equal_the_per_kernel_loop_bit_for_bit() {
    let m = model(Core::Tucker, [30, 11, 5], [false, false, true], 1, 4);
    let lay = m.layout();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..20 {
        let x: Vec<f64> = (0..NIN).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut off = 0;
        for mode in 0..3 {
            let r = m.ranks[mode];
            let (mut a, mut b) = ([0.0; MAX_RANK + AFFINE], [0.0; MAX_RANK + AFFINE]);
            m.kernel_row(&lay, mode, &x, &mut a[..m.sizes()[mode]]);
            kernels_soa(&m.kern_soa[off..off + soa_len(r)], r, &x[mode * D..(mode + 1) * D], &mut b[..r]);
            assert_eq!(a[..r], b[..r], "mode {mode}");
            off += soa_len(r);
        }
    }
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
