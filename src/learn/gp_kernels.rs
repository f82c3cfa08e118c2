//! The GP's kernel sums: over stored inputs scaled by each joint's length
//! scales, [`KB`] at a time (the batched path: fits, offline scores), and the
//! per-tick [`TickKernels`] that reads one shared copy of the inputs for all
//! seven joints; both with an exponential made of operations a vector unit has.

use crate::data::NJ;

/// Stored inputs per block of a GP's scaled copy: a block's distances are
/// summed in KB / 4 vector registers side by side (16: four independent
/// chains of additions with AVX2, where 8 gave two; the same bits either way).
pub(super) const KB: usize = 16;

/// Per joint, the `n` inputs `x` (n × d) scaled by its 1 / ℓ_t = √λ_t, in
/// blocks of [`KB`] inputs column by column, the last padded with zeros:
/// what [`weighted_kernels`] reads.
pub(super) fn scaled_copy(x: &[f64], d: usize, inv_l2: &[&[f64]]) -> Vec<f64> {
    let blocks = (x.len() / d).div_ceil(KB);
    let mut scaled = vec![0.0; inv_l2.len() * blocks * KB * d];
    for (j, l) in inv_l2.iter().enumerate() {
        let s: Vec<f64> = l.iter().map(|v| v.sqrt()).collect();
        for (i, xi) in x.chunks_exact(d).enumerate() {
            let base = (j * blocks + i / KB) * KB * d;
            for t in 0..d {
                scaled[base + t * KB + i % KB] = xi[t] * s[t];
            }
        }
    }
    scaled
}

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
    exp_nonpositive_fused(v, false)
}

/// a·b + c, in one rounding where `fused` (a target with FMA), else in two.
#[inline(always)]
pub(crate) fn madd(a: f64, b: f64, c: f64, fused: bool) -> f64 {
    if fused {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// [`exp_nonpositive`] with each product and sum fused where `fused`.
#[inline(always)]
pub(crate) fn exp_nonpositive_fused(v: f64, fused: bool) -> f64 {
    // adding 1.5 · 2^52 rounds to an integer, which then sits in the low mantissa bits
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    // ln 2 in two parts (fdlibm's): k · LN2_HI is exact for |k| < 2^20
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    let v = v.max(-700.0);
    let t = madd(v, std::f64::consts::LOG2_E, MAGIC, fused);
    let k = t - MAGIC;
    // (v − k·LN2_HI) − k·LN2_LO; unfused, the same bits as written that way
    let r = madd(-k, LN2_LO, madd(-k, LN2_HI, v, fused), fused);
    let mut p = 1.0 / 479_001_600.0;
    for c in INV_FACTORIALS {
        p = madd(p, r, c, fused);
    }
    // the low bits of t are 2^51 + k: (k + 1023) lands in the exponent field
    p * f64::from_bits(t.to_bits().wrapping_add(1023) << 52)
}

/// Stored inputs per block of [`TickKernels`]: one AVX2 vector of f64.
const PB: usize = 4;

/// What a GP's per-tick prediction reads: the stored inputs once for all
/// seven joints, and per joint its length scales and weights.
///
/// With the squared distance expanded, each joint's exponent at stored
/// input z_i is −½ Σ_t λ_t (x_t − z_it)² = Σ_t z_it (λ_t x_t) + c_i + c_x,
/// with c_i = −½ Σ_t λ_t z_it² stored and c_x = −½ Σ_t λ_t x_t² once per
/// tick (λ = 1 / ℓ²): a product of the inputs with seven scaled copies of
/// x, one fused multiply-add per input, joint and column, where the batched
/// path takes a difference, a product and a sum from a copy of the inputs
/// per joint. It rounds differently from the batched path (within ~1e-12 of
/// the output's scale, a test checks), and it reads a seventh of the bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct TickKernels {
    /// The stored inputs in blocks of [`PB`], each block column by column
    /// (d × PB), the last block padded with zeros.
    z: Vec<f64>,
    /// Per joint, c_i for every stored input (padded with zeros).
    c: Vec<f64>,
    /// Per joint, the weights α (padded with zeros, so padding adds nothing).
    alpha: Vec<f64>,
    /// Per joint, 1 / ℓ_t² for the d inputs.
    inv_l2: Vec<[f64; MAXD]>,
    /// Per joint, σ_f².
    sf2: [f64; NJ],
    /// Inputs per row.
    d: usize,
}

/// Inputs per row at most (21, and the base torque's 7; `gp::MAXD`).
const MAXD: usize = crate::data::NIN + NJ;

impl TickKernels {
    /// The per-tick copy of `n` stored inputs `x` (n × d) for seven joints'
    /// length scales, weights and signal variances.
    pub fn new(x: &[f64], d: usize, inv_l2: [&[f64]; NJ], alpha: [&[f64]; NJ], sf2: [f64; NJ]) -> TickKernels {
        let n = x.len() / d;
        let np = n.div_ceil(PB) * PB;
        let mut z = vec![0.0; np * d];
        for (i, xi) in x.chunks_exact(d).enumerate() {
            for t in 0..d {
                z[(i / PB) * PB * d + t * PB + i % PB] = xi[t];
            }
        }
        let mut c = vec![0.0; NJ * np];
        let mut a = vec![0.0; NJ * np];
        let mut l = vec![[0.0; MAXD]; NJ];
        for j in 0..NJ {
            l[j][..d].copy_from_slice(inv_l2[j]);
            for (i, xi) in x.chunks_exact(d).enumerate() {
                c[j * np + i] = -0.5 * (0..d).map(|t| inv_l2[j][t] * xi[t] * xi[t]).sum::<f64>();
            }
            a[j * np..j * np + n].copy_from_slice(alpha[j]);
        }
        TickKernels { z, c, alpha: a, inv_l2: l, sf2, d }
    }

    /// Standardised outputs σ_f² Σ_i α_i k(x, z_i) of the seven joints for
    /// one standardised row `xs` (no allocation).
    pub fn predict(&self, xs: &[f64], out: &mut [f64]) {
        let d = self.d;
        let mut u = [[0.0; NJ]; MAXD];
        let mut cx = [0.0; NJ];
        for j in 0..NJ {
            let mut s = 0.0;
            for t in 0..d {
                u[t][j] = self.inv_l2[j][t] * xs[t];
                s += u[t][j] * xs[t];
            }
            cx[j] = -0.5 * s;
        }
        let sums = tick_sums(&self.z, &self.c, &self.alpha, &u[..d], &cx);
        for j in 0..NJ {
            out[j] = self.sf2[j] * sums[j];
        }
    }
}

/// Per joint Σ_i α_i exp(min(0, z_i · u_j + c_ij + cx_j)) over the blocks of
/// [`TickKernels`]; `u[t][j]` = λ_jt x_t. Fused multiply-adds where the
/// target has them (picked at run time).
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+sse4.2"))]
fn tick_sums(z: &[f64], c: &[f64], alpha: &[f64], u: &[[f64; NJ]], cx: &[f64; NJ]) -> [f64; NJ] {
    let fused = multiversion::target::target_cfg_f!(target_feature = "fma");
    let d = u.len();
    let np = c.len() / NJ;
    let nb = np / PB;
    let (cb, _) = c.as_chunks::<PB>();
    let (ab, _) = alpha.as_chunks::<PB>();
    let mut acc = [[0.0; PB]; NJ];
    for (b, block) in z.chunks_exact(PB * d).enumerate() {
        let (cols, _) = block.as_chunks::<PB>();
        // the seven joints' exponents for this block's PB inputs, in registers
        let mut s = [[0.0; PB]; NJ];
        for (j, sj) in s.iter_mut().enumerate() {
            for q in 0..PB {
                sj[q] = cb[j * nb + b][q] + cx[j];
            }
        }
        for (col, ut) in cols.iter().zip(u) {
            for (sj, &uj) in s.iter_mut().zip(ut) {
                for q in 0..PB {
                    sj[q] = madd(col[q], uj, sj[q], fused);
                }
            }
        }
        for (j, sj) in s.iter().enumerate() {
            let a = &ab[j * nb + b];
            for q in 0..PB {
                let k = exp_nonpositive_fused(sj[q].min(0.0), fused);
                acc[j][q] = madd(a[q], k, acc[j][q], fused);
            }
        }
    }
    std::array::from_fn(|j| (acc[j][0] + acc[j][1]) + (acc[j][2] + acc[j][3]))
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

    /// Numbers uniform in [−w, w) from a seeded linear congruential generator.
    fn uniform(seed: u64, w: f64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 * w - w
        }
    }

    #[test]
    fn blocks_give_the_same_bits_as_point_by_point() {
        let mut next = uniform(0x1234_5678, 2.0);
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
    fn the_per_tick_sums_are_the_batched_sums_within_1e_12() {
        let mut next = uniform(0x9E37_79B9, 1.0);
        for (n, d) in [(500usize, 21usize), (501, 28), (3, 21), (37, 28)] {
            let x: Vec<f64> = (0..n * d).map(|_| 2.0 * next()).collect();
            // length scales from 0.3 to 10 (λ from 0.01 to 11), weights of both signs
            let l: Vec<Vec<f64>> = (0..NJ).map(|_| (0..d).map(|_| 0.01 + 5.5 * (1.0 + next())).collect()).collect();
            let alpha: Vec<Vec<f64>> = (0..NJ).map(|_| (0..n).map(|_| 3.0 * next()).collect()).collect();
            let sf2: [f64; NJ] = std::array::from_fn(|j| 0.5 + j as f64);
            let tick = TickKernels::new(
                &x,
                d,
                std::array::from_fn(|j| &l[j][..]),
                std::array::from_fn(|j| &alpha[j][..]),
                sf2,
            );
            let scaled = scaled_copy(&x, d, &l.iter().map(|v| &v[..]).collect::<Vec<_>>());
            let per_joint = (n.div_ceil(KB)) * KB * d;
            for row in 0..20 {
                // rows near stored inputs (large kernels) and between them
                let xs: Vec<f64> = (0..d)
                    .map(|t| if row % 2 == 0 { x[row * d % (n * d) + t] + 0.05 * next() } else { 2.0 * next() })
                    .collect();
                let mut fast = [0.0; NJ];
                tick.predict(&xs, &mut fast);
                for j in 0..NJ {
                    let xj: Vec<f64> = (0..d).map(|t| xs[t] * l[j][t].sqrt()).collect();
                    let slow =
                        sf2[j] * weighted_kernels(&scaled[j * per_joint..(j + 1) * per_joint], &xj, &alpha[j], n);
                    let scale = sf2[j] * alpha[j].iter().map(|a| a.abs()).sum::<f64>();
                    assert!(
                        (fast[j] - slow).abs() <= 1e-12 * scale,
                        "n {n}, d {d}, row {row}, joint {j}: {} against {slow}",
                        fast[j]
                    );
                }
            }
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
