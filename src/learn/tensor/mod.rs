//! Functional tensor models (Baier & Tresp 2017): Tucker and PARAFAC over the
//! three modes positions × velocities × accelerations.
//!
//! Mode m maps its 7 standardised inputs x_m to R_m Gaussian kernels
//! A_m(x_m, r) = exp(−(μ_r − x_m)ᵀ D_r (μ_r − x_m)) with D_r = L_r L_rᵀ
//! (L_r lower triangular, so D_r stays positive semi-definite).
//! Tucker: Φ_o = Σ G_o[r1,r2,r3] A1[r1] A2[r2] A3[r3]; PARAFAC: Φ_o = Σ g_o[r] A1[r] A2[r] A3[r].
//! `n_out` outputs share the kernels (1 for the paper's per-joint model, 7 for
//! the shared-basis model, one core per joint).
//!
//! Batched, the Tucker contraction is a GEMM: T = A1 · G (B × R1)·(R1 × n_out·R2·R3),
//! and so are the core and A1 gradients (A1ᵀ·W and W·Gᵀ).

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::adam::Adam;
use super::linalg::gemm;
use super::params::{KernelShape, TensorParams, WidthInit, MAX_RANK};
use super::{mse, EarlyStop, FitData, FitError, Progress, ProgressFn};
use crate::data::NIN;
use crate::data::NJ;

mod contract;
mod fit;
mod kernels;
pub mod kind;
use contract::*;
pub use fit::{fit, mode_centres, TensorTask};
use kernels::*;

/// Kernel-pair weights below this are skipped in the per-tick contraction
/// (their whole contribution stays below ~1e-9 of the output's scale).
const SKIP: f64 = 1e-12;

/// f32 lanes of an AVX2 register: the padding of the inference copy's rows.
const LANES: usize = 8;
/// Kernels evaluated together in [`kernels_soa`].
const KB: usize = 8;
/// Rows of a mode in [`TensorModel::kern_soa`]: D centre coordinates and the D(D+1)/2 entries of L.
const SOA_ROWS: usize = D + D * (D + 1) / 2;

/// Inputs per mode.
const D: usize = NJ;
const DD: usize = D * D;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Core {
    Tucker,
    Parafac,
}

/// One functional tensor model with `n_out` outputs sharing its kernels.
#[derive(Clone, Debug, PartialEq)]
pub struct TensorModel {
    pub core: Core,
    /// Gaussian kernels per mode.
    pub ranks: [usize; 3],
    /// Mode m's basis also holds the affine functions [1, x_m] (8 columns after the kernels).
    pub linear: [bool; 3],
    pub n_out: usize,
    /// μ (R_m × 7) and L (R_m × 7 × 7, lower triangle used) of the three modes, then the core.
    pub params: Vec<f64>,
    /// An f32 copy of the Tucker core for the per-tick [`TensorModel::predict_row`]:
    /// half the bytes of f64 to read per tick (a rank-30 model's seven cores,
    /// 0.8 MB), accurate to ~1e-7 of the output's scale. Derived from
    /// `params` by [`TensorModel::with_inference_copy`]; empty for PARAFAC.
    pub core32: Vec<f32>,
    /// The kernels of the three modes rearranged for [`TensorModel::predict_row`]
    /// (structure of arrays: per mode blocks of 8 kernels, the last padded with
    /// zeros; per block μ as 7 × 8, then the 28 lower-triangle entries of L
    /// column by column as 28 × 8),
    /// so the per-kernel arithmetic runs across kernels
    /// in SIMD lanes with the same operations in the same order (bit-identical).
    pub kern_soa: Vec<f64>,
}

/// Columns the affine part adds to a mode's basis: 1 and the 7 inputs.
pub const AFFINE: usize = D + 1;

/// Basis size per mode: kernels plus the affine columns.
pub fn basis_sizes(ranks: [usize; 3], linear: [bool; 3]) -> [usize; 3] {
    std::array::from_fn(|m| ranks[m] + if linear[m] { AFFINE } else { 0 })
}

/// Offsets into the flat parameter vector.
#[derive(Clone, Copy, Debug)]
struct Layout {
    mu: [usize; 3],
    l: [usize; 3],
    core: usize,
    len: usize,
}

impl TensorModel {
    fn layout(&self) -> Layout {
        layout(self.core, self.ranks, self.linear, self.n_out)
    }

    /// Basis size per mode.
    pub fn sizes(&self) -> [usize; 3] {
        basis_sizes(self.ranks, self.linear)
    }

    /// Number of core entries for basis sizes `b`.
    pub fn core_len(core: Core, b: [usize; 3], n_out: usize) -> usize {
        match core {
            Core::Tucker => b[0] * n_out * b[1] * b[2],
            Core::Parafac => n_out * b[0],
        }
    }

    /// Checks a parameter vector read from a file.
    pub fn from_parts(
        core: Core,
        ranks: [usize; 3],
        linear: [bool; 3],
        n_out: usize,
        params: Vec<f64>,
    ) -> Option<TensorModel> {
        let b = basis_sizes(ranks, linear);
        if (0..3).any(|m| ranks[m] > MAX_RANK || b[m] == 0) || n_out == 0 || n_out > NJ {
            return None;
        }
        if core == Core::Parafac && (linear.iter().any(|&l| l) || ranks[1] != ranks[0] || ranks[2] != ranks[0]) {
            return None;
        }
        if params.len() != layout(core, ranks, linear, n_out).len || params.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(
            TensorModel { core, ranks, linear, n_out, params, core32: Vec::new(), kern_soa: Vec::new() }
                .with_inference_copy(),
        )
    }

    /// Refreshes [`TensorModel::core32`] from the parameters (after fitting or loading).
    pub fn with_inference_copy(mut self) -> TensorModel {
        let lay = self.layout();
        let mut soa = Vec::new();
        kernels_to_soa(&self.params, &lay, self.ranks, &mut soa);
        self.kern_soa = soa;
        self.core32 = match self.core {
            Core::Tucker => {
                // rows of the last mode padded with zeros to a multiple of 8 (whole AVX2 vectors)
                let [_, _, r3] = self.sizes();
                let r3p = r3.div_ceil(LANES) * LANES;
                let g = &self.params[self.layout().core..];
                let mut out = Vec::with_capacity(g.len() / r3.max(1) * r3p);
                for row in g.chunks_exact(r3) {
                    out.extend(row.iter().map(|&v| v as f32));
                    out.extend(std::iter::repeat_n(0.0f32, r3p - r3));
                }
                out
            }
            Core::Parafac => Vec::new(),
        };
        self
    }

    /// Kernel activations of mode `m` for one standardised 21-input row, one
    /// kernel at a time (the reference [`kernels_soa`] is tested against).
    #[cfg(test)]
    fn kernel_row(&self, lay: &Layout, m: usize, x: &[f64], a: &mut [f64]) {
        let xm = &x[m * D..(m + 1) * D];
        let mu = &self.params[lay.mu[m]..];
        let l = &self.params[lay.l[m]..];
        for r in 0..self.ranks[m] {
            let mut diff = [0.0; D];
            for i in 0..D {
                diff[i] = xm[i] - mu[r * D + i];
            }
            let lr = &l[r * DD..(r + 1) * DD];
            let mut s = 0.0;
            for k in 0..D {
                let mut z = 0.0;
                for i in k..D {
                    z += lr[i * D + k] * diff[i];
                }
                s += z * z;
            }
            a[r] = (-s).exp();
        }
        if self.linear[m] {
            let r = self.ranks[m];
            a[r] = 1.0;
            a[r + 1..r + AFFINE].copy_from_slice(xm);
        }
    }

    /// Predicts the `n_out` standardised outputs of one standardised row without allocating.
    pub fn predict_row(&self, x: &[f64], out: &mut [f64]) {
        let lay = self.layout();
        let mut a1 = [0.0; MAX_RANK + AFFINE];
        let mut a2 = [0.0; MAX_RANK + AFFINE];
        let mut a3 = [0.0; MAX_RANK + AFFINE];
        let [r1, r2, r3] = self.sizes();
        let mut off = 0;
        for (m, a) in [&mut a1[..r1], &mut a2[..r2], &mut a3[..r3]].into_iter().enumerate() {
            let len = soa_len(self.ranks[m]);
            basis_row(&self.kern_soa[off..off + len], self.ranks[m], self.linear[m], &x[m * D..(m + 1) * D], a, true);
            off += len;
        }
        let g = &self.params[lay.core..];
        match self.core {
            Core::Tucker => {
                for o in 0..self.n_out {
                    out[o] = tucker_contract32(&self.core32, &a1[..r1], &a2[..r2], &a3[..r3], self.n_out, o);
                }
            }
            Core::Parafac => {
                for o in 0..self.n_out {
                    let gr = &g[o * r1..(o + 1) * r1];
                    let mut acc = 0.0;
                    for r in 0..r1 {
                        acc += gr[r] * a1[r] * a2[r] * a3[r];
                    }
                    out[o] = acc;
                }
            }
        }
    }
}

fn layout(core: Core, ranks: [usize; 3], linear: [bool; 3], n_out: usize) -> Layout {
    let mut at = 0;
    let mut mu = [0; 3];
    let mut l = [0; 3];
    for m in 0..3 {
        mu[m] = at;
        at += ranks[m] * D;
        l[m] = at;
        at += ranks[m] * DD;
    }
    let core_at = at;
    at += TensorModel::core_len(core, basis_sizes(ranks, linear), n_out);
    Layout { mu, l, core: core_at, len: at }
}

/// Buffers for a batch of up to `cap` rows.
struct Work {
    a: [Vec<f64>; 3],
    ga: [Vec<f64>; 3],
    t: Vec<f64>,
    w: Vec<f64>,
    phi: Vec<f64>,
    e: Vec<f64>,
    grad: Vec<f64>,
    /// The batch's kernels in structure-of-arrays form (rebuilt from the parameters by each forward pass).
    soa: Vec<f64>,
    /// Kernel gradients in the same form, accumulated over the batch's rows.
    gsoa: Vec<f64>,
    /// T·a3 per row, output and second-mode index (the forward pass's partial sums, reused backward).
    dots: Vec<f64>,
}

impl Work {
    fn new(m: &TensorModel, cap: usize) -> Work {
        let [r1, r2, r3] = m.sizes();
        let tw = match m.core {
            Core::Tucker => cap * m.n_out * r2 * r3,
            Core::Parafac => 0,
        };
        Work {
            a: [vec![0.0; cap * r1], vec![0.0; cap * r2], vec![0.0; cap * r3]],
            ga: [vec![0.0; cap * r1], vec![0.0; cap * r2], vec![0.0; cap * r3]],
            t: vec![0.0; tw],
            w: vec![0.0; tw],
            phi: vec![0.0; cap * m.n_out],
            e: vec![0.0; cap * m.n_out],
            grad: vec![0.0; m.params.len()],
            soa: Vec::new(),
            gsoa: Vec::new(),
            dots: vec![0.0; cap * m.n_out * r2],
        }
    }
}

impl TensorModel {
    /// Forward pass over the rows `x` (b × 21): kernels, T (Tucker) and Φ (b × n_out) into `w`.
    fn forward(&self, lay: &Layout, x: &[f64], b: usize, w: &mut Work) {
        let sizes = self.sizes();
        let [r1, r2, r3] = sizes;
        kernels_to_soa(&self.params, lay, self.ranks, &mut w.soa);
        let mut off = 0;
        for m in 0..3 {
            let (r, rk) = (sizes[m], self.ranks[m]);
            let len = soa_len(rk);
            for i in 0..b {
                let xm = &x[i * NIN + m * D..i * NIN + (m + 1) * D];
                basis_row(&w.soa[off..off + len], rk, self.linear[m], xm, &mut w.a[m][i * r..(i + 1) * r], false);
            }
            off += len;
        }
        let no = self.n_out;
        let g = &self.params[lay.core..];
        match self.core {
            Core::Tucker => {
                let cols = no * r2 * r3;
                gemm(b, r1, cols, 1.0, &w.a[0], false, g, false, 0.0, &mut w.t);
                for i in 0..b {
                    let a2 = &w.a[1][i * r2..(i + 1) * r2];
                    let a3 = &w.a[2][i * r3..(i + 1) * r3];
                    for o in 0..no {
                        let t = &w.t[i * cols + o * r2 * r3..i * cols + (o + 1) * r2 * r3];
                        let dots = &mut w.dots[(i * no + o) * r2..(i * no + o + 1) * r2];
                        w.phi[i * no + o] = tucker_row_forward(t, a2, a3, dots);
                    }
                }
            }
            Core::Parafac => {
                for i in 0..b {
                    for o in 0..no {
                        let mut acc = 0.0;
                        for r in 0..r1 {
                            acc += g[o * r1 + r] * w.a[0][i * r1 + r] * w.a[1][i * r1 + r] * w.a[2][i * r1 + r];
                        }
                        w.phi[i * no + o] = acc;
                    }
                }
            }
        }
    }

    /// Backward pass for ∂loss/∂Φ in `w.e` (b × n_out): gradient into `w.grad`.
    fn backward(&self, lay: &Layout, x: &[f64], b: usize, w: &mut Work) {
        let sizes = self.sizes();
        let [r1, r2, r3] = sizes;
        let no = self.n_out;
        // the Tucker core's gradient is written whole by its GEMM (β = 0); the rest accumulates
        let zeroed = match self.core {
            Core::Tucker => lay.core,
            Core::Parafac => w.grad.len(),
        };
        w.grad[..zeroed].iter_mut().for_each(|v| *v = 0.0);
        let g = &self.params[lay.core..];
        match self.core {
            Core::Tucker => {
                let cols = no * r2 * r3;
                for i in 0..b {
                    let a2 = &w.a[1][i * r2..(i + 1) * r2];
                    let a3 = &w.a[2][i * r3..(i + 1) * r3];
                    let [_, g2, g3] = &mut w.ga;
                    let ga2 = &mut g2[i * r2..(i + 1) * r2];
                    ga2.iter_mut().for_each(|v| *v = 0.0);
                    let ga3 = &mut g3[i * r3..(i + 1) * r3];
                    ga3.iter_mut().for_each(|v| *v = 0.0);
                    for o in 0..no {
                        let e = w.e[i * no + o];
                        let off = i * cols + o * r2 * r3;
                        let t = &w.t[off..off + r2 * r3];
                        let wo = &mut w.w[off..off + r2 * r3];
                        let dots = &w.dots[(i * no + o) * r2..(i * no + o + 1) * r2];
                        tucker_row_backward(t, a2, a3, dots, e, ga2, ga3, wo);
                    }
                }
                // core gradient: A1ᵀ · W ; A1 gradient: W · Gᵀ
                let gcore = &mut w.grad[lay.core..];
                gemm(r1, b, cols, 1.0, &w.a[0], true, &w.w, false, 0.0, gcore);
                gemm(b, cols, r1, 1.0, &w.w, false, g, true, 0.0, &mut w.ga[0]);
            }
            Core::Parafac => {
                for m in 0..3 {
                    w.ga[m][..b * r1].iter_mut().for_each(|v| *v = 0.0);
                }
                let gcore = &mut w.grad[lay.core..];
                for i in 0..b {
                    for o in 0..no {
                        let e = w.e[i * no + o];
                        for r in 0..r1 {
                            let (x1, x2, x3) = (w.a[0][i * r1 + r], w.a[1][i * r1 + r], w.a[2][i * r1 + r]);
                            let gr = g[o * r1 + r];
                            gcore[o * r1 + r] += e * x1 * x2 * x3;
                            w.ga[0][i * r1 + r] += e * gr * x2 * x3;
                            w.ga[1][i * r1 + r] += e * gr * x1 * x3;
                            w.ga[2][i * r1 + r] += e * gr * x1 * x2;
                        }
                    }
                }
            }
        }
        // kernels: ∂A/∂s = −A with s = |Lᵀ(x − μ)|², accumulated per row in the
        // structure-of-arrays form (kernels across SIMD lanes), then scattered
        w.gsoa.clear();
        w.gsoa.resize(w.soa.len(), 0.0);
        let mut off = 0;
        for m in 0..3 {
            let (r, rk) = (sizes[m], self.ranks[m]);
            let len = soa_len(rk);
            for i in 0..b {
                kernel_grads_soa(
                    &w.soa[off..off + len],
                    rk,
                    &x[i * NIN + m * D..i * NIN + (m + 1) * D],
                    &w.a[m][i * r..i * r + rk],
                    &w.ga[m][i * r..i * r + rk],
                    &mut w.gsoa[off..off + len],
                );
            }
            for k in 0..rk {
                let g = soa_block(&w.gsoa[off..off + len], k / KB);
                for t in 0..D {
                    w.grad[lay.mu[m] + k * D + t] = g[t][k % KB];
                    for c in 0..=t {
                        w.grad[lay.l[m] + k * DD + t * D + c] = g[soa_row_l(t, c)][k % KB];
                    }
                }
            }
            off += len;
        }
    }

    /// Standardised predictions (n × n_out) for many standardised rows.
    pub fn predict_rows(&self, x: &[f64], out: &mut [f64]) {
        let n = x.len() / NIN;
        let lay = self.layout();
        let chunk = 512;
        let mut w = Work::new(self, chunk.min(n.max(1)));
        let mut i = 0;
        while i < n {
            let b = chunk.min(n - i);
            self.forward(&lay, &x[i * NIN..(i + b) * NIN], b, &mut w);
            out[i * self.n_out..(i + b) * self.n_out].copy_from_slice(&w.phi[..b * self.n_out]);
            i += b;
        }
    }
}

#[cfg(test)]
mod tests;
