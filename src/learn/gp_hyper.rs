//! The GP's hyperparameters (ARD length scales, σ_f, σ_n) and their search:
//! the negative log marginal likelihood per row and its gradient (Rasmussen &
//! Williams 2006, eq. 5.9), minimised in log space with iRprop⁻ (Igel &
//! Hüsken 2000) on growing nested subsets of the hyperparameter rows; the
//! exact posterior α = (K + σ_n² I)⁻¹ y both the search and an exact GP use.
//!
//! The search keeps its m × m matrices (K, its factor, L⁻¹ and K⁻¹) in one
//! [`Scratch`] across its steps: each step then writes into memory it already
//! has instead of taking (and the kernel zeroing) 20 MB of fresh pages at
//! m = 800. The numbers are those of fresh buffers, bit for bit.

use super::cholesky::{cholesky, inverse_from_cholesky_into, solve_lower, solve_upper_t};

/// The widest input row: the 21 inputs and the 7 base torques.
pub const MAXD: usize = crate::data::NIN + crate::data::NJ;

/// θ = [log ℓ_1 … log ℓ_d, log σ_f, log σ_n] (d + 2 values).
pub(super) type Theta = Vec<f64>;
/// Bounds of θ (log space): length scales 0.05 … 1000, σ_f 1e-3 … 1e2, σ_n 1e-3 … 10.
const LO: [f64; 3] = [-3.0, -6.9, -6.9];
const HI: [f64; 3] = [6.9, 4.6, 2.3];

#[derive(Clone, Copy)]
pub(super) struct Hyper {
    /// 1 / ℓ² of the first `d` inputs.
    pub inv_l2: [f64; MAXD],
    pub d: usize,
    pub sf2: f64,
    pub sn2: f64,
}

impl Hyper {
    pub fn from_theta(t: &[f64]) -> Hyper {
        let d = t.len() - 2;
        let mut inv_l2 = [0.0; MAXD];
        for k in 0..d {
            inv_l2[k] = (-2.0 * t[k]).exp();
        }
        Hyper { inv_l2, d, sf2: (2.0 * t[d]).exp(), sn2: (2.0 * t[d + 1]).exp() }
    }
}

fn clamp_theta(t: &mut [f64]) {
    let nd = t.len() - 2;
    for (d, v) in t.iter_mut().enumerate() {
        let b = if d < nd { 0 } else { d - nd + 1 };
        *v = v.clamp(LO[b], HI[b]);
    }
}

/// The m × m matrices of one posterior and its likelihood gradient, reused.
#[derive(Default)]
pub(super) struct Scratch {
    /// K, noise-free.
    k: Vec<f64>,
    /// K + (σ_n² + jitter) I, factored in place: L in its lower triangle.
    l: Vec<f64>,
    /// L⁻¹ (the inverse's first stage).
    y: Vec<f64>,
    /// K⁻¹ of the factored matrix.
    inv: Vec<f64>,
}

/// Noise-free kernel matrix (row-major m × m, full) of the rows `x`.
pub(super) fn kernel_matrix(x: &[f64], h: &Hyper) -> Vec<f64> {
    let mut k = Vec::new();
    kernel_matrix_into(x, h, &mut k);
    k
}

/// [`kernel_matrix`] into `k` (every entry written).
fn kernel_matrix_into(x: &[f64], h: &Hyper, k: &mut Vec<f64>) {
    let w = h.d;
    let m = x.len() / w;
    k.resize(m * m, 0.0);
    for i in 0..m {
        let xi = &x[i * w..(i + 1) * w];
        for j in 0..=i {
            let xj = &x[j * w..(j + 1) * w];
            let mut d = 0.0;
            for t in 0..w {
                let e = xi[t] - xj[t];
                d += e * e * h.inv_l2[t];
            }
            let v = h.sf2 * (-0.5 * d).exp();
            k[i * m + j] = v;
            k[j * m + i] = v;
        }
    }
}

/// α = (K + σ_n² I)⁻¹ y of the rows `x`; a jitter grows from 1e-8 σ_f² until
/// the factorisation succeeds. K and the factor L stay in `s`.
pub(super) fn posterior(x: &[f64], y: &[f64], h: &Hyper, s: &mut Scratch) -> Option<Vec<f64>> {
    let m = y.len();
    kernel_matrix_into(x, h, &mut s.k);
    let mut jitter = 0.0;
    for _ in 0..6 {
        s.l.clear();
        s.l.extend_from_slice(&s.k);
        for i in 0..m {
            s.l[i * m + i] += h.sn2 + jitter;
        }
        if cholesky(&mut s.l, m).is_ok() {
            let mut alpha = y.to_vec();
            solve_lower(&s.l, m, &mut alpha);
            solve_upper_t(&s.l, m, &mut alpha);
            return Some(alpha);
        }
        jitter = if jitter == 0.0 { 1e-8 * h.sf2 } else { jitter * 100.0 };
    }
    None
}

/// Negative log marginal likelihood per row and its gradient in θ.
fn nlml(x: &[f64], y: &[f64], t: &[f64], s: &mut Scratch) -> Option<(f64, Theta)> {
    let m = y.len();
    let h = Hyper::from_theta(t);
    let nd = h.d;
    let alpha = posterior(x, y, &h, s)?;
    let l = &s.l;
    let logdet: f64 = (0..m).map(|i| l[i * m + i].ln()).sum();
    let fit: f64 = y.iter().zip(&alpha).map(|(a, b)| a * b).sum();
    let value = (0.5 * fit + logdet + 0.5 * m as f64 * (2.0 * std::f64::consts::PI).ln()) / m as f64;
    inverse_from_cholesky_into(l, m, &mut s.y, &mut s.inv);
    let (kinv, k) = (&s.inv, &s.k);
    // W = ααᵀ − K⁻¹; ∂(−log p)/∂θ = −½ tr(W ∂K/∂θ)
    let mut g = vec![0.0; nd + 2];
    for i in 0..m {
        let xi = &x[i * nd..(i + 1) * nd];
        for j in 0..i {
            let xj = &x[j * nd..(j + 1) * nd];
            let w = alpha[i] * alpha[j] - kinv[i * m + j];
            let mut e2 = [0.0; MAXD];
            for t in 0..nd {
                let e = xi[t] - xj[t];
                e2[t] = e * e * h.inv_l2[t];
            }
            // K_ij as `kernel_matrix` computed it for the factorisation (the same
            // operations on the same pair): not its exponential again
            let kij = k[i * m + j];
            // off-diagonal pairs count twice (symmetry)
            let wk = 2.0 * w * kij;
            for t in 0..nd {
                g[t] += wk * e2[t];
            }
            g[nd] += 2.0 * wk;
        }
        let w = alpha[i] * alpha[i] - kinv[i * m + i];
        g[nd] += 2.0 * w * h.sf2;
        g[nd + 1] += 2.0 * w * h.sn2;
    }
    for v in &mut g {
        *v *= -0.5 / m as f64;
    }
    Some((value, g))
}

/// The marginal likelihood is maximised on growing nested subsets of the
/// hyperparameter rows: a quarter (`iterations` steps), a half and all of them
/// (a quarter of the steps each, warm-started), so most steps are cheap.
pub(super) fn optimise(x: &[f64], y: &[f64], d: usize, iterations: usize) -> Option<(Theta, f64)> {
    let m = y.len();
    let mut t = vec![0.0; d + 2];
    for v in t.iter_mut().take(d) {
        *v = 0.5 * (d as f64).ln();
    }
    t[d] = 0.0;
    t[d + 1] = (0.1f64).ln();
    let mut best = (t, f64::NAN);
    let mut s = Scratch::default();
    for (frac, iters, step0) in [(4, iterations, 0.1), (2, iterations / 4, 0.05), (1, iterations / 4, 0.05)] {
        let ms = (m / frac).max(2.min(m));
        if frac > 1 && ms < 50 {
            continue;
        }
        best = rprop(&x[..ms * d], &y[..ms], best.0, iters, step0, &mut s)?;
    }
    Some((best.0, -best.1))
}

/// iRprop⁻ on θ from `t` with initial steps `step0` (log units); returns the
/// best θ seen and its negative log marginal likelihood per row.
fn rprop(x: &[f64], y: &[f64], mut t: Theta, iterations: usize, step0: f64, s: &mut Scratch) -> Option<(Theta, f64)> {
    let nt = t.len();
    let (mut f, mut g) = nlml(x, y, &t, s)?;
    let mut best = (t.clone(), f);
    let mut step = vec![step0; nt];
    let mut g_prev = vec![0.0; nt];
    for _ in 0..iterations {
        for d in 0..nt {
            let sg = g[d] * g_prev[d];
            if sg > 0.0 {
                step[d] = (step[d] * 1.2).min(1.0);
            } else if sg < 0.0 {
                step[d] = (step[d] * 0.5).max(1e-6);
                g[d] = 0.0;
            }
            t[d] -= step[d] * g[d].signum() * (g[d] != 0.0) as u8 as f64;
        }
        clamp_theta(&mut t);
        g_prev = g;
        match nlml(x, y, &t, s) {
            Some((fv, gv)) => {
                f = fv;
                g = gv;
            }
            None => {
                // not positive definite at this θ: go back to the best and shrink every step
                t = best.0.clone();
                step.iter_mut().for_each(|v| *v *= 0.5);
                g_prev = vec![0.0; nt];
                let (fv, gv) = nlml(x, y, &t, s)?;
                f = fv;
                g = gv;
            }
        }
        if f < best.1 {
            best = (t.clone(), f);
        }
    }
    Some(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::NIN;
    use rand::{Rng, SeedableRng};

    #[test]
    fn likelihood_gradient_matches_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let m = 40;
        let x: Vec<f64> = (0..m * NIN).map(|_| rng.random_range(-1.5..1.5)).collect();
        let y: Vec<f64> = (0..m).map(|i| (x[i * NIN] * 2.0).sin() + 0.3 * x[i * NIN + 5]).collect();
        let mut t = vec![0.3; NIN + 2];
        t[NIN] = 0.1;
        t[NIN + 1] = -1.5;
        t[4] = -0.4;
        let s = &mut Scratch::default();
        let (_, g) = nlml(&x, &y, &t, s).unwrap();
        for d in 0..NIN + 2 {
            let h = 1e-5;
            let mut tp = t.clone();
            tp[d] += h;
            let mut tm = t.clone();
            tm[d] -= h;
            let fd = (nlml(&x, &y, &tp, s).unwrap().0 - nlml(&x, &y, &tm, s).unwrap().0) / (2.0 * h);
            assert!((fd - g[d]).abs() < 1e-6 + 1e-4 * fd.abs(), "θ_{d}: analytic {} vs numeric {fd}", g[d]);
        }
    }

    /// Reused buffers (a larger problem's first, then a smaller one's) give
    /// what fresh ones give, bit for bit.
    #[test]
    fn a_reused_scratch_gives_the_numbers_of_a_fresh_one() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let x: Vec<f64> = (0..90 * NIN).map(|_| rng.random_range(-1.5..1.5)).collect();
        let y: Vec<f64> = (0..90).map(|i| (x[i * NIN + 2] * 3.0).cos()).collect();
        let t: Vec<f64> = (0..NIN + 2).map(|k| 0.1 * (k % 5) as f64 - 0.2).collect();
        let mut reused = Scratch::default();
        nlml(&x, &y, &t, &mut reused).unwrap();
        for m in [90, 37, 64] {
            let (x, y) = (&x[..m * NIN], &y[..m]);
            let (fa, ga) = nlml(x, y, &t, &mut reused).unwrap();
            let (fb, gb) = nlml(x, y, &t, &mut Scratch::default()).unwrap();
            assert_eq!(fa.to_bits(), fb.to_bits(), "m {m}");
            assert!(ga.iter().zip(&gb).all(|(a, b)| a.to_bits() == b.to_bits()), "m {m}: {ga:?} against {gb:?}");
        }
    }
}
