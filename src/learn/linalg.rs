//! Dense row-major matrix helpers. GEMM is `matrixmultiply` (runtime-detected
//! SIMD), called with explicit strides. nalgebra's strided views are not used
//! here: its small-matrix fallback misbehaved with row-major strides.

/// C (m×n) = alpha · op(A) · op(B) + beta · C, every buffer row-major.
/// `ta`: A is stored k×m and op(A) = Aᵀ (else stored m×k); `tb`: B stored n×k (else k×n).
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f64,
    a: &[f64],
    ta: bool,
    b: &[f64],
    tb: bool,
    beta: f64,
    c: &mut [f64],
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n, "gemm: buffer too small");
    let (rsa, csa) = if ta { (1, m as isize) } else { (k as isize, 1) };
    let (rsb, csb) = if tb { (1, k as isize) } else { (n as isize, 1) };
    // SAFETY: with these strides dgemm reads A at i·rsa + l·csa < m·k,
    // B at l·rsb + j·csb < k·n and writes C at i·n + j < m·n (i < m, l < k,
    // j < n); the lengths are checked above, C does not alias A or B (&mut).
    unsafe {
        matrixmultiply::dgemm(
            m,
            k,
            n,
            alpha,
            a.as_ptr(),
            rsa,
            csa,
            b.as_ptr(),
            rsb,
            csb,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// Solves the symmetric positive definite system (A + ridge·I) x = b, A n×n row-major.
pub fn solve_spd(a: &[f64], b: &[f64], n: usize, ridge: f64) -> Option<Vec<f64>> {
    let mut m = nalgebra::DMatrix::from_row_slice(n, n, a);
    for i in 0..n {
        m[(i, i)] += ridge;
    }
    let chol = nalgebra::Cholesky::new(m)?;
    let x = chol.solve(&nalgebra::DVector::from_column_slice(b));
    Some(x.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    fn naive(m: usize, k: usize, n: usize, a: &[f64], ta: bool, b: &[f64], tb: bool) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                for l in 0..k {
                    let av = if ta { a[l * m + i] } else { a[i * k + l] };
                    let bv = if tb { b[j * k + l] } else { b[l * n + j] };
                    c[i * n + j] += av * bv;
                }
            }
        }
        c
    }
    #[test]
    fn gemm_matches_naive_for_all_transposes() {
        for (m, k, n) in [(13, 9, 11), (6, 4, 15), (3, 2, 5), (15, 4, 1)] {
            let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.7).sin()).collect();
            let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.3).cos()).collect();
            for ta in [false, true] {
                for tb in [false, true] {
                    let mut c = vec![1.0; m * n];
                    gemm(m, k, n, 2.0, &a, ta, &b, tb, 0.5, &mut c);
                    let r = naive(m, k, n, &a, ta, &b, tb);
                    for (x, y) in c.iter().zip(&r) {
                        assert!((x - (2.0 * y + 0.5)).abs() < 1e-12, "{ta} {tb}");
                    }
                }
            }
        }
    }
}
