//! Dense Cholesky for the exact GP: a blocked in-place factorisation whose
//! trailing updates are GEMMs, the two triangular solves, and the inverse
//! from the factor (for the marginal likelihood's gradient).

/// Rows of the diagonal blocks of [`cholesky`].
const NB: usize = 64;

/// In-place Cholesky factorisation A = L·Lᵀ of a row-major n × n symmetric
/// positive definite matrix: L is left in the lower triangle (the upper
/// triangle is overwritten with scratch). Right-looking and blocked: the
/// trailing update of each block column is one GEMM per block row.
/// Err(i) if the leading minor of order i + 1 is not positive definite.
pub fn cholesky(a: &mut [f64], n: usize) -> Result<(), usize> {
    assert!(a.len() >= n * n, "cholesky: buffer too small");
    let mut panel = Vec::new();
    for k0 in (0..n).step_by(NB) {
        let kb = NB.min(n - k0);
        diagonal_block(a, n, k0, kb)?;
        // the panel below it: L_ik = (A_ik − Σ L_ip L_kp) / L_kk, each entry's sum
        // in order; PR rows at a time, so their sums' chains run side by side
        let (top, below) = a[..n * n].split_at_mut((k0 + kb) * n);
        let mut rows = below.chunks_exact_mut(PR * n);
        for block in rows.by_ref() {
            panel_rows::<PR>(top, block, n, k0, kb);
        }
        for row in rows.into_remainder().chunks_exact_mut(n) {
            panel_rows::<1>(top, row, n, k0, kb);
        }
        if k0 + kb == n {
            break;
        }
        trailing_update(a, n, k0, kb, &mut panel);
    }
    Ok(())
}

/// Factors [`cholesky`]'s diagonal block k0..k0 + kb in place (already
/// updated by the earlier block columns), column by column, each entry's
/// sum in order. Err(j) if the pivot of column j is not positive.
fn diagonal_block(a: &mut [f64], n: usize, k0: usize, kb: usize) -> Result<(), usize> {
    for j in k0..k0 + kb {
        for i in j..k0 + kb {
            let mut s = a[i * n + j];
            for p in k0..j {
                s -= a[i * n + p] * a[j * n + p];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return Err(j);
                }
                a[j * n + j] = s.sqrt();
            } else {
                a[i * n + j] = s / a[j * n + j];
            }
        }
    }
    Ok(())
}

/// The trailing update of [`cholesky`]'s block column k0..k0 + kb:
/// A_22 −= P·Pᵀ (lower block triangle only), P the factored panel below the
/// diagonal block, copied into `panel`; one GEMM per block row.
fn trailing_update(a: &mut [f64], n: usize, k0: usize, kb: usize, panel: &mut Vec<f64>) {
    let r0 = k0 + kb;
    let mrows = n - r0;
    panel.clear();
    for i in r0..n {
        panel.extend_from_slice(&a[i * n + k0..i * n + k0 + kb]);
    }
    for ib in (0..mrows).step_by(4 * NB) {
        let mb = (4 * NB).min(mrows - ib);
        let cols = ib + mb;
        let c = &mut a[(r0 + ib) * n + r0..];
        assert!(c.len() >= (mb - 1) * n + cols, "cholesky: update block");
        // SAFETY: A is the panel rows ib..ib+mb (mb × kb, row stride kb), B is
        // Pᵀ for panel rows 0..cols (read with strides 1, kb: B[p][j] = P[j][p]),
        // C is the mb × cols block of `a` at (r0 + ib, r0) with row stride n,
        // inside `c` (length checked above); panel and a do not alias.
        unsafe {
            matrixmultiply::dgemm(
                mb,
                kb,
                cols,
                -1.0,
                panel.as_ptr().add(ib * kb),
                kb as isize,
                1,
                panel.as_ptr(),
                1,
                kb as isize,
                1.0,
                c.as_mut_ptr(),
                n as isize,
                1,
            );
        }
    }
}

/// Rows of the panel factored together in [`cholesky`].
const PR: usize = 8;

/// R panel rows (`rows`: R rows of n, the columns k0..k0 + kb to factor) against
/// the factored diagonal block in `top` (rows ..k0 + kb): for each column j in
/// order, s_r = A_rj − Σ_{p = k0}^{j−1} L_rp·L_jp summed in p order, L_rj = s_r / L_jj
/// — the same operations in the same order as one row at a time.
#[inline(always)]
fn panel_rows<const R: usize>(top: &[f64], rows: &mut [f64], n: usize, k0: usize, kb: usize) {
    for j in k0..k0 + kb {
        let lj = &top[j * n + k0..j * n + j];
        let mut s: [f64; R] = std::array::from_fn(|r| rows[r * n + j]);
        for (q, &l) in lj.iter().enumerate() {
            for r in 0..R {
                s[r] -= rows[r * n + k0 + q] * l;
            }
        }
        let d = top[j * n + j];
        for r in 0..R {
            rows[r * n + j] = s[r] / d;
        }
    }
}

/// Solves L·z = b in place (L in the lower triangle of `l`).
pub fn solve_lower(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let row = &l[i * n..i * n + i];
        let s: f64 = row.iter().zip(&b[..i]).map(|(a, c)| a * c).sum();
        b[i] = (b[i] - s) / l[i * n + i];
    }
}

/// Solves Lᵀ·z = b in place (L in the lower triangle of `l`).
pub fn solve_upper_t(l: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        b[i] /= l[i * n + i];
        let bi = b[i];
        for (bk, lk) in b[..i].iter_mut().zip(&l[i * n..i * n + i]) {
            *bk -= lk * bi;
        }
    }
}

/// K⁻¹ = L⁻ᵀ·L⁻¹ (full, row-major) from the factor in the lower triangle of
/// `l`, into `out`, with `y` for L⁻¹ (both resized to n × n and cleared
/// first: reused buffers give fresh ones' numbers).
pub fn inverse_from_cholesky_into(l: &[f64], n: usize, y: &mut Vec<f64>, out: &mut Vec<f64>) {
    // Y = L⁻¹ (lower triangular) by block rows I = [i0, i1):
    // Y[I, ..i0] = −L_II⁻¹ · (L[I, ..i0] · Y[..i0, ..i0]) (one GEMM), Y[I, I] = L_II⁻¹,
    // the L_II⁻¹ applied by forward substitution over the block's rows
    y.clear();
    y.resize(n * n, 0.0);
    let mut tmp = Vec::new();
    for i0 in (0..n).step_by(NB) {
        let i1 = (i0 + NB).min(n);
        let nb = i1 - i0;
        tmp.clear();
        tmp.resize(nb * i0, 0.0);
        if i0 > 0 {
            assert!(l.len() >= (i1 - 1) * n + i0 && y.len() >= (i0 - 1) * n + i0, "inverse rows");
            // SAFETY: A = L[i0..i1, ..i0] (row stride n) and B = Y[..i0, ..i0] (row stride n)
            // lie inside `l` and `y` (checked); C = tmp (nb × i0, row stride i0) is its own buffer.
            unsafe {
                matrixmultiply::dgemm(
                    nb,
                    i0,
                    i0,
                    1.0,
                    l.as_ptr().add(i0 * n),
                    n as isize,
                    1,
                    y.as_ptr(),
                    n as isize,
                    1,
                    0.0,
                    tmp.as_mut_ptr(),
                    i0 as isize,
                    1,
                );
            }
        }
        for r in 0..nb {
            let i = i0 + r;
            let (done, rest) = y.split_at_mut(i * n);
            let yi = &mut rest[..i1];
            for (v, t) in yi[..i0].iter_mut().zip(&tmp[r * i0..(r + 1) * i0]) {
                *v = -t;
            }
            yi[i] = 1.0;
            for p in 0..r {
                let c = l[i * n + i0 + p];
                let yp = &done[(i0 + p) * n..(i0 + p) * n + i1];
                for (a, b) in yi.iter_mut().zip(yp) {
                    *a -= c * b;
                }
            }
            let d = l[i * n + i];
            yi.iter_mut().for_each(|v| *v /= d);
        }
    }
    // lower triangle of YᵀY by block rows: (YᵀY)_ij = Σ_{k ≥ i} Y_ki Y_kj for j ≤ i
    // (Y_ki = 0 for k < i), so block row [i0, i1) is Y[i0.., i0..i1]ᵀ · Y[i0.., ..i1]
    out.clear();
    out.resize(n * n, 0.0);
    for i0 in (0..n).step_by(NB) {
        let i1 = (i0 + NB).min(n);
        let c = &mut out[i0 * n..];
        assert!(y.len() >= (n - 1) * n + i1 && c.len() >= (i1 - i0 - 1) * n + i1, "inverse block");
        // SAFETY: A = Y[i0.., i0..i1]ᵀ read at (r, k) → y[(i0 + k)·n + i0 + r] with
        // r < i1 − i0, k < n − i0; B = Y[i0.., ..i1] read at (k, j) → y[(i0 + k)·n + j],
        // j < i1; both inside `y` (checked); C rows i0..i1, columns ..i1 of `out`, row
        // stride n, inside `c` (checked); `out` and `y` are distinct.
        unsafe {
            matrixmultiply::dgemm(
                i1 - i0,
                n - i0,
                i1,
                1.0,
                y.as_ptr().add(i0 * n + i0),
                1,
                n as isize,
                y.as_ptr().add(i0 * n),
                n as isize,
                1,
                0.0,
                c.as_mut_ptr(),
                n as isize,
                1,
            );
        }
    }
    for i in 0..n {
        for j in i + 1..n {
            out[i * n + j] = out[j * n + i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> Vec<f64> {
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let d = (i as f64 - j as f64) / 7.0;
                a[i * n + j] = (-d * d).exp();
            }
            a[i * n + i] += 0.5;
        }
        a
    }

    #[test]
    fn blocked_cholesky_matches_nalgebra_and_solves() {
        for n in [1, 5, 64, 65, 200, 333] {
            let a = spd(n);
            let mut l = a.clone();
            cholesky(&mut l, n).unwrap();
            let na = nalgebra::Cholesky::new(nalgebra::DMatrix::from_row_slice(n, n, &a)).unwrap();
            let nl = na.l();
            for i in 0..n {
                for j in 0..=i {
                    assert!((l[i * n + j] - nl[(i, j)]).abs() < 1e-10, "n {n} ({i},{j})");
                }
            }
            let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
            let mut x = b.clone();
            solve_lower(&l, n, &mut x);
            solve_upper_t(&l, n, &mut x);
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| a[i * n + j] * x[j]).sum();
                assert!((ax - b[i]).abs() < 1e-9, "n {n} row {i}: {ax} vs {}", b[i]);
            }
            let (mut y, mut inv) = (Vec::new(), Vec::new());
            inverse_from_cholesky_into(&l, n, &mut y, &mut inv);
            for i in 0..n {
                for j in 0..n {
                    let v: f64 = (0..n).map(|k| a[i * n + k] * inv[k * n + j]).sum();
                    assert!((v - (i == j) as u8 as f64).abs() < 1e-8, "n {n} inverse ({i},{j}) {v}");
                }
            }
        }
    }

    /// [`cholesky`] with its panel factored one row at a time (the order of
    /// operations the interleaved rows must keep).
    fn cholesky_row_by_row(a: &mut [f64], n: usize) {
        for k0 in (0..n).step_by(NB) {
            let kb = NB.min(n - k0);
            // the diagonal block as cholesky factors it; the panel below, row by row
            diagonal_block(a, n, k0, kb).expect("positive definite");
            for i in k0 + kb..n {
                for j in k0..k0 + kb {
                    let mut s = a[i * n + j];
                    for p in k0..j {
                        s -= a[i * n + p] * a[j * n + p];
                    }
                    a[i * n + j] = s / a[j * n + j];
                }
            }
            // the trailing update cholesky makes, on the panel factored here
            trailing_update(a, n, k0, kb, &mut Vec::new());
        }
    }

    #[test]
    fn the_interleaved_panel_rows_give_the_row_by_row_factor_bit_for_bit() {
        for n in [1, 7, 64, 65, 72, 137, 200, 333, 520] {
            let a = spd(n);
            let (mut fast, mut slow) = (a.clone(), a.clone());
            cholesky(&mut fast, n).unwrap();
            cholesky_row_by_row(&mut slow, n);
            for i in 0..n {
                for j in 0..=i {
                    assert_eq!(fast[i * n + j].to_bits(), slow[i * n + j].to_bits(), "n {n} ({i},{j})");
                }
            }
        }
    }

    #[test]
    fn cholesky_reports_an_indefinite_matrix() {
        let mut a = vec![1.0, 2.0, 2.0, 1.0];
        assert_eq!(cholesky(&mut a, 2), Err(1));
    }
}
