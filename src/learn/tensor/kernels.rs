//! The Gaussian kernels of the three modes in a block-major structure of
//! arrays (blocks of `KB` kernels: μ's rows, then L column by column), their
//! evaluation across SIMD lanes and their gradients.

use super::{Layout, AFFINE, D, DD, KB, SOA_ROWS};
use crate::learn::gp_kernels::{exp_nonpositive_fused, madd};

/// Row of the entry L[t][c] (t ≥ c) in a mode's structure-of-arrays block
/// (μ's D rows first, then L column by column, each from the diagonal down).
pub(super) const fn soa_row_l(t: usize, c: usize) -> usize {
    D + c * D - c * (c.saturating_sub(1)) / 2 + (t - c)
}

/// Writes the kernels of the three modes into `soa` in the layout of [`TensorModel::kern_soa`].
pub(super) fn kernels_to_soa(params: &[f64], lay: &Layout, ranks: [usize; 3], soa: &mut Vec<f64>) {
    soa.clear();
    for m in 0..3 {
        let r = ranks[m];
        let mu = &params[lay.mu[m]..lay.mu[m] + r * D];
        let l = &params[lay.l[m]..lay.l[m] + r * DD];
        // blocks of KB kernels, the last padded with zeros (the padding's activations are not used)
        for q0 in (0..r).step_by(KB) {
            let n = KB.min(r - q0);
            for i in 0..D {
                soa.extend((q0..q0 + n).map(|q| mu[q * D + i]));
                soa.extend(std::iter::repeat_n(0.0, KB - n));
            }
            for k in 0..D {
                for i in k..D {
                    soa.extend((q0..q0 + n).map(|q| l[q * DD + i * D + k]));
                    soa.extend(std::iter::repeat_n(0.0, KB - n));
                }
            }
        }
    }
}

/// Length of one mode's structure-of-arrays copy for `r` kernels (whole blocks).
pub(super) fn soa_len(r: usize) -> usize {
    SOA_ROWS * r.div_ceil(KB) * KB
}

/// One mode's basis for one row: its `r` kernel activations, then 1 and the
/// mode's inputs when the mode is affine. `tick`: by [`kernels_soa_tick`]
/// (the per-tick prediction), else by [`kernels_soa`] (fits, offline scores).
#[inline]
pub(super) fn basis_row(soa: &[f64], r: usize, linear: bool, xm: &[f64], a: &mut [f64], tick: bool) {
    if tick {
        kernels_soa_tick(soa, r, xm, a);
    } else {
        kernels_soa(soa, r, xm, a);
    }
    if linear {
        a[r] = 1.0;
        a[r + 1..r + AFFINE].copy_from_slice(xm);
    }
}

/// Block `q` (kernels KB·q to KB·q + KB − 1) of one mode's structure-of-arrays copy.
#[inline(always)]
pub(super) fn soa_block(soa: &[f64], q: usize) -> &[[f64; KB]; SOA_ROWS] {
    let (rows, _) = soa[q * KB * SOA_ROWS..(q + 1) * KB * SOA_ROWS].as_chunks::<KB>();
    rows.try_into().expect("whole blocks")
}

#[inline(always)]
pub(super) fn soa_block_mut(soa: &mut [f64], q: usize) -> &mut [[f64; KB]; SOA_ROWS] {
    let (rows, _) = soa[q * KB * SOA_ROWS..(q + 1) * KB * SOA_ROWS].as_chunks_mut::<KB>();
    rows.try_into().expect("whole blocks")
}

/// Column c of Lᵀ(x − μ) for a block of KB kernels: z_c = Σ_{t ≥ c}
/// L[t][c]·diff_t, summed from t = c up (products and sums fused where
/// `fused`). A constant trip count for each column, so the loops unroll into
/// whole vectors with the sums in registers.
#[inline(always)]
fn lt_diff_column<const C: usize>(k: &[[f64; KB]; SOA_ROWS], diff: &[[f64; KB]; D], fused: bool) -> [f64; KB] {
    let mut z = [0.0; KB];
    for t in C..D {
        let l = &k[soa_row_l(t, C)];
        for q in 0..KB {
            z[q] = madd(l[q], diff[t][q], z[q], fused);
        }
    }
    z
}

/// Every column of Lᵀ(x − μ) for a block ([`lt_diff_column`]).
#[inline(always)]
fn lt_diff(k: &[[f64; KB]; SOA_ROWS], diff: &[[f64; KB]; D], fused: bool) -> [[f64; KB]; D] {
    const { assert!(D == 7, "one lt_diff_column per joint") };
    [
        lt_diff_column::<0>(k, diff, fused),
        lt_diff_column::<1>(k, diff, fused),
        lt_diff_column::<2>(k, diff, fused),
        lt_diff_column::<3>(k, diff, fused),
        lt_diff_column::<4>(k, diff, fused),
        lt_diff_column::<5>(k, diff, fused),
        lt_diff_column::<6>(k, diff, fused),
    ]
}

/// Gaussian kernel activations exp(−|Lᵀ(x − μ_r)|²) of one mode's `r` kernels
/// from the structure-of-arrays copy (see [`TensorModel::kern_soa`]), the same
/// operations in the same order as the per-kernel loop, vectorised across kernels.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn kernels_soa(soa: &[f64], r: usize, x: &[f64], a: &mut [f64]) {
    kernels_soa_with(soa, r, x, a, None)
}

/// [`kernels_soa`] for the per-tick prediction: products and sums fused where
/// the target has FMA and the exponentials a block at a time
/// ([`exp_nonpositive_fused`], within 4e-15 of `f64::exp`), where the
/// batched path calls `f64::exp` kernel by kernel. Within ~1e-14 of it (a
/// test checks), far below the f32 core's rounding that follows.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn kernels_soa_tick(soa: &[f64], r: usize, x: &[f64], a: &mut [f64]) {
    kernels_soa_with(soa, r, x, a, Some(multiversion::target::target_cfg_f!(target_feature = "fma")))
}

/// The kernels' arithmetic: `tick` = None as [`kernels_soa`], Some(fused) as [`kernels_soa_tick`].
#[inline(always)]
fn kernels_soa_with(soa: &[f64], r: usize, x: &[f64], a: &mut [f64], tick: Option<bool>) {
    let fused = tick == Some(true);
    // whole blocks of KB kernels (see `kernels_to_soa`): fixed-size arrays, so
    // every loop below is unrolled into whole vectors
    for qb in 0..r.div_ceil(KB) {
        let k = soa_block(soa, qb);
        let q0 = qb * KB;
        let mut diff = [[0.0; KB]; D];
        for i in 0..D {
            for q in 0..KB {
                diff[i][q] = x[i] - k[i][q];
            }
        }
        // s = Σ_c z_c², z_c the columns of Lᵀ(x − μ), in column order
        let mut s = [0.0; KB];
        for z in lt_diff(k, &diff, fused) {
            for q in 0..KB {
                s[q] = madd(z[q], z[q], s[q], fused);
            }
        }
        if tick.is_some() {
            let mut e = [0.0; KB];
            for q in 0..KB {
                e[q] = exp_nonpositive_fused(-s[q], fused);
            }
            let n = KB.min(r - q0);
            a[q0..q0 + n].copy_from_slice(&e[..n]);
        } else {
            for q in 0..KB.min(r - q0) {
                a[q0 + q] = (-s[q]).exp();
            }
        }
    }
}

/// Gradients of one row's loss with respect to one mode's kernels, added to
/// `gsoa` (the layout of `soa`): with s = |Lᵀ(x − μ)|² and ∂A/∂s = −A,
/// ∂s/∂L[t][c] = 2 diff_t z_c (t ≥ c) and ∂s/∂μ_t = −2 (L z)_t, z = Lᵀ diff.
/// Per kernel the same operations in the same order as one kernel at a time.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn kernel_grads_soa(soa: &[f64], r: usize, x: &[f64], a: &[f64], ga: &[f64], gsoa: &mut [f64]) {
    for qb in 0..r.div_ceil(KB) {
        let q0 = qb * KB;
        let mut gs = [0.0; KB];
        let mut any = false;
        for q in 0..KB.min(r - q0) {
            gs[q] = -a[q0 + q] * ga[q0 + q];
            any |= gs[q] != 0.0;
        }
        if !any {
            continue;
        }
        let k = soa_block(soa, qb);
        let g = soa_block_mut(gsoa, qb);
        let mut diff = [[0.0; KB]; D];
        for t in 0..D {
            for q in 0..KB {
                diff[t][q] = x[t] - k[t][q];
            }
        }
        let z = lt_diff(k, &diff, false);
        // a constant trip count in every loop (one macro call per row of L):
        // fully unrolled, the accumulators in registers
        const { assert!(D == 7, "one l_row! per joint") };
        macro_rules! l_row {
            ($t:literal) => {{
                // 2·gs·diff_t, the same product for every column of the row
                let mut gd = [0.0; KB];
                for q in 0..KB {
                    gd[q] = 2.0 * gs[q] * diff[$t][q];
                }
                let mut lz = [0.0; KB];
                for c in 0..=$t {
                    let row = soa_row_l($t, c);
                    for q in 0..KB {
                        g[row][q] += gd[q] * z[c][q];
                        lz[q] += k[row][q] * z[c][q];
                    }
                }
                for q in 0..KB {
                    g[$t][q] -= 2.0 * gs[q] * lz[q];
                }
            }};
        }
        l_row!(0);
        l_row!(1);
        l_row!(2);
        l_row!(3);
        l_row!(4);
        l_row!(5);
        l_row!(6);
    }
}
