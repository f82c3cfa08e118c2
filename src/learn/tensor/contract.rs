//! The core contractions: the training rows' Tucker forward and backward
//! passes (f64), and the per-tick contraction of an f32 core copy with
//! register-held accumulators.

use super::{AFFINE, LANES, MAX_RANK, SKIP};

/// Φ_o = Σ_j a2[j]·(T[j,:]·a3) of one training row, keeping the partial sums
/// T[j,:]·a3 in `dots`. Four rows of T at a time, each summed in order (four
/// independent chains, the same result as one row at a time).
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn tucker_row_forward(t: &[f64], a2: &[f64], a3: &[f64], dots: &mut [f64]) -> f64 {
    let (r2, r3) = (a2.len(), a3.len());
    let mut j = 0;
    while j + 4 <= r2 {
        let (t0, rest) = t[j * r3..(j + 4) * r3].split_at(r3);
        let (t1, rest) = rest.split_at(r3);
        let (t2, t3) = rest.split_at(r3);
        // zipped rows of equal length: no bounds checks in the loop
        let mut d = [0.0; 4];
        for ((((x0, x1), x2), x3), &ak) in t0.iter().zip(t1).zip(t2).zip(t3).zip(a3) {
            d[0] += x0 * ak;
            d[1] += x1 * ak;
            d[2] += x2 * ak;
            d[3] += x3 * ak;
        }
        dots[j..j + 4].copy_from_slice(&d);
        j += 4;
    }
    for jj in j..r2 {
        let row = &t[jj * r3..(jj + 1) * r3];
        let mut dot = 0.0;
        for k in 0..r3 {
            dot += row[k] * a3[k];
        }
        dots[jj] = dot;
    }
    let mut acc = 0.0;
    for j in 0..r2 {
        acc += a2[j] * dots[j];
    }
    acc
}

/// The backward pass of [`tucker_row_forward`] for ∂loss/∂Φ_o = `e`: adds to
/// the gradients of a2 and a3 and writes W[j,k] = e·a2[j]·a3[k] (the core
/// gradient's row, multiplied by A1 in a GEMM afterwards).
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn tucker_row_backward(
    t: &[f64],
    a2: &[f64],
    a3: &[f64],
    dots: &[f64],
    e: f64,
    ga2: &mut [f64],
    ga3: &mut [f64],
    w: &mut [f64],
) {
    let r3 = a3.len();
    let ga3 = &mut ga3[..r3];
    for (j, (trow, wrow)) in t.chunks_exact(r3).zip(w.chunks_exact_mut(r3)).enumerate() {
        let ea2 = e * a2[j];
        for k in 0..r3 {
            ga3[k] += ea2 * trow[k];
            wrow[k] = ea2 * a3[k];
        }
        ga2[j] += e * dots[j];
    }
}

/// Φ_o = Σ_{i,j} a1[i]·a2[j]·(G[i,o,j,:] · a3) for one sample, computed as
/// w = Σ_{i,j} (a1[i]·a2[j])·G[i,o,j,:] (contiguous AXPYs, no reduction chain)
/// and Φ_o = w · a3. Compiled for AVX2+FMA too and picked at run time: this is
/// the feedforward's cost per control tick.
/// It reads the f32 copy of the core: w accumulates in f32 (8 lanes per AVX2
/// FMA), the products a1·a2 and the final dot with a3 in f64.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn tucker_contract32(g: &[f32], a1: &[f64], a2: &[f64], a3: &[f64], n_out: usize, o: usize) -> f64 {
    // the common padded widths with w held in registers across the whole sum
    // (a fixed-size accumulator: no loads and stores of w per core row)
    match a3.len().div_ceil(LANES) * LANES {
        8 => contract_fixed::<8>(g, a1, a2, a3, n_out, o),
        16 => contract_fixed::<16>(g, a1, a2, a3, n_out, o),
        24 => contract_fixed::<24>(g, a1, a2, a3, n_out, o),
        32 => contract_fixed::<32>(g, a1, a2, a3, n_out, o),
        40 => contract_fixed::<40>(g, a1, a2, a3, n_out, o),
        48 => contract_fixed::<48>(g, a1, a2, a3, n_out, o),
        _ => contract_any(g, a1, a2, a3, n_out, o),
    }
}

/// [`tucker_contract32`] for a padded last-mode width of `P`: rows in pairs
/// with an accumulator each, so consecutive rows' FMAs do not wait on each
/// other (the sum is the same up to f32 rounding order); a skipped row of a
/// pair adds exact zeros.
#[inline(always)]
pub(super) fn contract_fixed<const P: usize>(
    g: &[f32],
    a1: &[f64],
    a2: &[f64],
    a3: &[f64],
    n_out: usize,
    o: usize,
) -> f64 {
    let r2 = a2.len();
    let mut w0 = [0.0f32; P];
    let mut w1 = [0.0f32; P];
    let weight = |s: f64| if s.abs() < SKIP { 0.0 } else { s as f32 };
    // the row weights of one a1 entry, computed in one vectorisable pass
    let mut sw = [0.0f32; MAX_RANK + AFFINE];
    for (i, &ai) in a1.iter().enumerate() {
        if ai == 0.0 {
            continue;
        }
        for (w, &aj) in sw[..r2].iter_mut().zip(a2) {
            *w = weight(ai * aj);
        }
        let base = (i * n_out + o) * r2 * P;
        let block = &g[base..base + r2 * P];
        let mut pairs = block.chunks_exact(2 * P);
        let mut j = 0;
        for pair in pairs.by_ref() {
            let (s0, s1) = (sw[j], sw[j + 1]);
            j += 2;
            if s0 == 0.0 && s1 == 0.0 {
                continue;
            }
            let (r0, r1) = pair.split_at(P);
            let (r0, r1): (&[f32; P], &[f32; P]) = (r0.try_into().expect("P"), r1.try_into().expect("P"));
            for k in 0..P {
                w0[k] += s0 * r0[k];
                w1[k] += s1 * r1[k];
            }
        }
        let rest = pairs.remainder();
        if !rest.is_empty() {
            let s0 = sw[j];
            if s0 != 0.0 {
                let r0: &[f32; P] = rest.try_into().expect("P");
                for k in 0..P {
                    w0[k] += s0 * r0[k];
                }
            }
        }
    }
    (0..a3.len()).map(|k| (w0[k] + w1[k]) as f64 * a3[k]).sum()
}

#[inline(always)]
pub(super) fn contract_any(g: &[f32], a1: &[f64], a2: &[f64], a3: &[f64], n_out: usize, o: usize) -> f64 {
    let (r2, r3) = (a2.len(), a3.len());
    let r3p = r3.div_ceil(LANES) * LANES;
    let mut w = [0.0f32; (MAX_RANK + AFFINE).div_ceil(LANES) * LANES];
    let w = &mut w[..r3p];
    for (i, &ai) in a1.iter().enumerate() {
        if ai == 0.0 {
            continue;
        }
        let base = (i * n_out + o) * r2 * r3p;
        let block = &g[base..base + r2 * r3p];
        for (row, &aj) in block.chunks_exact(r3p).zip(a2) {
            let s = ai * aj;
            // a pair of far-away kernels contributes below 1e-12 of a core row: skipping it
            // saves the row's bytes (the cost here is memory, not arithmetic)
            if s.abs() < SKIP {
                continue;
            }
            let s = s as f32;
            for (wk, gk) in w.iter_mut().zip(row) {
                *wk += s * gk;
            }
        }
    }
    w.iter().zip(a3).map(|(a, b)| *a as f64 * b).sum()
}
