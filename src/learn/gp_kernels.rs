//! The GP's per-tick arithmetic: kernel sums over stored inputs scaled by
//! each joint's length scales, [`KB`] at a time, with an exponential made of
//! operations a vector unit has.

/// Stored inputs per block of a GP's scaled copy: a block's distances are
/// summed in KB / 4 vector registers side by side (16: four independent
/// chains of additions with AVX2, where 8 gave two; the same bits either way).
pub(super) const KB: usize = 16;

/// Σ_i α_i exp(−½ |x − z_i|²) over the `n` scaled inputs `z` (blocks of
/// [`KB`] of `x.len()` columns, column by column) for the scaled row `x`.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn weighted_kernels(z: &[f64], x: &[f64], alpha: &[f64], n: usize) -> f64 {
    let mut sum = 0.0;
    for (b, block) in z.chunks_exact(KB * x.len()).enumerate() {
        // fixed-size columns: the loop over a block's inputs is whole vectors
        let (cols, _) = block.as_chunks::<KB>();
        let mut d = [0.0; KB];
        for (t, col) in cols.iter().enumerate() {
            for q in 0..KB {
                let e = x[t] - col[q];
                d[q] += e * e;
            }
        }
        let mut k = [0.0; KB];
        for q in 0..KB {
            k[q] = exp_nonpositive(-0.5 * d[q]);
        }
        let i0 = b * KB;
        for q in 0..KB.min(n - i0) {
            sum += alpha[i0 + q] * k[q];
        }
    }
    sum
}

/// exp(v) for v ≤ 0 in operations a vector unit has (no call, no branch),
/// so a block of kernels is exponentiated at once: v = k ln 2 + r with
/// |r| ≤ ln 2 / 2, exp(r) by its Taylor series to degree 12 (truncation
/// below 2e-16 relative), 2^k written into the exponent bits. Below −700
/// it returns exp(−700) ≈ 1e-304.
#[inline(always)]
pub fn exp_nonpositive(v: f64) -> f64 {
    // adding 1.5 · 2^52 rounds to an integer, which then sits in the low mantissa bits
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    // ln 2 in two parts (fdlibm's): k · LN2_HI is exact for |k| < 2^20
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    let v = v.max(-700.0);
    let t = v * std::f64::consts::LOG2_E + MAGIC;
    let k = t - MAGIC;
    let r = (v - k * LN2_HI) - k * LN2_LO;
    let mut p = 1.0 / 479_001_600.0;
    for c in INV_FACTORIALS {
        p = p * r + c;
    }
    // the low bits of t are 2^51 + k: (k + 1023) lands in the exponent field
    p * f64::from_bits(t.to_bits().wrapping_add(1023) << 52)
}

/// 1 / 11!, 1 / 10!, …, 1 / 1!, 1 / 0!.
const INV_FACTORIALS: [f64; 12] = [
    1.0 / 39_916_800.0,
    1.0 / 3_628_800.0,
    1.0 / 362_880.0,
    1.0 / 40_320.0,
    1.0 / 5_040.0,
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    1.0 / 2.0,
    1.0,
    1.0,
];

#[cfg(test)]
mod tests {
    use super::*;

    /// The sum point by point, in the order of the points (independent of [`KB`]).
    fn point_by_point(z: &[f64], x: &[f64], alpha: &[f64], n: usize) -> f64 {
        let d = x.len();
        let mut sum = 0.0;
        for i in 0..n {
            let base = (i / KB) * KB * d + i % KB;
            let mut dist = 0.0;
            for t in 0..d {
                let e = x[t] - z[base + t * KB];
                dist += e * e;
            }
            sum += alpha[i] * exp_nonpositive(-0.5 * dist);
        }
        sum
    }

    #[test]
    fn blocks_give_the_same_bits_as_point_by_point() {
        let mut state = 0x1234_5678_u64;
        let mut next = || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        for (n, d) in [(500usize, 21usize), (504, 28), (7, 21), (33, 28), (1, 21), (40, 3)] {
            let blocks = n.div_ceil(KB);
            let z: Vec<f64> = (0..blocks * KB * d).map(|_| next()).collect();
            let alpha: Vec<f64> = (0..n).map(|_| next()).collect();
            let x: Vec<f64> = (0..d).map(|_| 0.5 * next()).collect();
            let (a, b) = (weighted_kernels(&z, &x, &alpha, n), point_by_point(&z, &x, &alpha, n));
            assert_eq!(a.to_bits(), b.to_bits(), "n {n}, d {d}: {a} against {b}");
        }
    }

    #[test]
    fn the_vector_exponential_is_the_exponential() {
        let mut worst: f64 = 0.0;
        for i in 0..=200_000 {
            let v = -700.0 * i as f64 / 200_000.0 - 1e-3 * (i % 7) as f64;
            let (a, b) = (exp_nonpositive(v), v.max(-700.0).exp());
            worst = worst.max((a - b).abs() / b);
        }
        assert!(worst < 4e-15, "largest relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert!(exp_nonpositive(-1e6) < 1e-300 && exp_nonpositive(-1e6) >= 0.0);
    }
}
