//! The SVRs' per-tick prediction: Σ_i c_i exp(−γ |x − s_i|²) − ρ per joint
//! over its support vectors, with the squared distance expanded as in the
//! GP's [`super::gp_kernels::TickKernels`]: −γ|x − s|² = s · (2γx) + c_s + c_x
//! with c_s = −γ|s|² stored and c_x = −γ|x|² once per tick, so each support
//! vector costs one fused multiply-add per input, and the exponentials of a
//! block of support vectors are taken at once
//! ([`super::gp_kernels::exp_nonpositive_fused`]). It rounds differently from
//! [`super::libsvm::TrainedSvr::predict`], which the batched path and the
//! fits keep (within ~1e-12 of the output's scale, a test checks).

use super::gp_kernels::{exp_nonpositive_fused, madd};
use super::libsvm::TrainedSvr;

/// Support vectors per block: four AVX-512 vectors of f64 (eight of AVX2),
/// so four independent chains of multiply-adds are in flight per input.
const SB: usize = 32;

/// One joint's support vectors rearranged for the tick.
#[derive(Clone, Debug, PartialEq)]
struct Joint {
    /// Blocks of [`SB`] support vectors, each block column by column
    /// (dim × SB), the last block padded with zeros.
    z: Vec<f64>,
    /// −γ |s_i|² per support vector (padded with zeros).
    c: Vec<f64>,
    /// The dual coefficients (padded with zeros, so padding adds nothing).
    coef: Vec<f64>,
    gamma: f64,
    rho: f64,
}

/// The per-tick copy of seven SVRs (derived from them, not stored in files).
#[derive(Clone, Debug, PartialEq)]
pub struct SvrTick {
    joints: Vec<Joint>,
    dim: usize,
}

impl SvrTick {
    pub fn new(svrs: &[TrainedSvr]) -> SvrTick {
        let dim = svrs.first().map_or(0, |s| s.dim);
        let joints = svrs
            .iter()
            .map(|s| {
                let n = s.coef.len();
                let np = n.div_ceil(SB) * SB;
                let mut z = vec![0.0; np * dim];
                let mut c = vec![0.0; np];
                for (i, si) in s.sv.chunks_exact(dim).enumerate() {
                    for (t, &v) in si.iter().enumerate() {
                        z[(i / SB) * SB * dim + t * SB + i % SB] = v;
                    }
                    c[i] = -s.gamma * si.iter().map(|v| v * v).sum::<f64>();
                }
                let mut coef = vec![0.0; np];
                coef[..n].copy_from_slice(&s.coef);
                Joint { z, c, coef, gamma: s.gamma, rho: s.rho }
            })
            .collect();
        SvrTick { joints, dim }
    }

    /// Joint j's output for one standardised row `xs` (no allocation).
    pub fn predict(&self, j: usize, xs: &[f64]) -> f64 {
        let m = &self.joints[j];
        let mut u = [0.0; crate::data::NIN];
        let u = &mut u[..self.dim];
        let mut x2 = 0.0;
        for (ut, &x) in u.iter_mut().zip(xs) {
            *ut = 2.0 * m.gamma * x;
            x2 += x * x;
        }
        block_sums(&m.z, &m.c, &m.coef, u, -m.gamma * x2) - m.rho
    }
}

/// Σ_i coef_i exp(min(0, z_i · u + c_i + cx)) over the blocks of one joint.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.2"))]
fn block_sums(z: &[f64], c: &[f64], coef: &[f64], u: &[f64], cx: f64) -> f64 {
    let fused = multiversion::target::target_cfg_f!(target_feature = "fma");
    let d = u.len();
    let (cb, _) = c.as_chunks::<SB>();
    let (ab, _) = coef.as_chunks::<SB>();
    let mut acc = [0.0; SB];
    for ((block, cq), aq) in z.chunks_exact(SB * d).zip(cb).zip(ab) {
        let (cols, _) = block.as_chunks::<SB>();
        let mut s = [0.0; SB];
        for q in 0..SB {
            s[q] = cq[q] + cx;
        }
        for (col, &ut) in cols.iter().zip(u) {
            for q in 0..SB {
                s[q] = madd(col[q], ut, s[q], fused);
            }
        }
        for q in 0..SB {
            acc[q] = madd(aq[q], exp_nonpositive_fused(s[q].min(0.0), fused), acc[q], fused);
        }
    }
    acc.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_per_tick_sums_are_the_exact_sums_within_1e_12() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let dim = crate::data::NIN;
        // 7 joints with different counts of support vectors (a partial last block each)
        let svrs: Vec<TrainedSvr> = (0..7)
            .map(|j| {
                let n = 37 + 11 * j;
                TrainedSvr {
                    dim,
                    sv: (0..n * dim).map(|_| rng.random_range(-2.5..2.5)).collect(),
                    coef: (0..n).map(|_| rng.random_range(-100.0..100.0)).collect(),
                    rho: rng.random_range(-1.0..1.0),
                    gamma: rng.random_range(0.01..0.2),
                }
            })
            .collect();
        let tick = SvrTick::new(&svrs);
        for _ in 0..50 {
            let x: Vec<f64> = (0..dim).map(|_| rng.random_range(-2.5..2.5)).collect();
            for (j, s) in svrs.iter().enumerate() {
                let (exact, fast) = (s.predict(&x), tick.predict(j, &x));
                // the scale of a sum of such terms: Σ |c_i|
                let scale: f64 = s.coef.iter().map(|c| c.abs()).sum();
                assert!((exact - fast).abs() <= 1e-12 * scale, "joint {j}: {exact} against {fast}");
            }
        }
        // a row on a support vector: the exponent is 0, not a rounding above it
        let s = &svrs[0];
        let on = &s.sv[..dim];
        assert!((s.predict(on) - tick.predict(0, on)).abs() <= 1e-12 * s.coef.iter().map(|c| c.abs()).sum::<f64>());
    }
}
