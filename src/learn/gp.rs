//! Exact Gaussian-process regression (Rasmussen & Williams 2006, ch. 2 and 5),
//! one GP per joint on the 21 standardised inputs and standardised targets:
//! k(x, x') = σ_f² exp(−½ Σ_d (x_d − x'_d)² / ℓ_d²) (ARD squared exponential)
//! plus noise σ_n² on the diagonal, zero prior mean.
//!
//! Hyperparameters (21 length scales, σ_f, σ_n per joint) maximise the log
//! marginal likelihood on a seeded random subset of the training rows
//! (`hyper_rows`; the likelihood's gradient needs K⁻¹, cubic in the rows),
//! optimised in log space with iRprop⁻ (Igel & Hüsken 2000), which needs no
//! line search. The posterior mean then uses every training row (up to
//! `max_rows`, a seeded random subset beyond that): α = K⁻¹ y from a blocked
//! Cholesky factorisation whose trailing updates are GEMMs.
//!
//! With `inducing` = m > 0 the posterior mean is the subset-of-regressors
//! (DTC) one on m inducing inputs Z, k-means centres of every training row
//! (Quiñonero-Candela & Rasmussen 2005): μ(x) = k(x, Z) β with
//! β = (σ_n² K_ZZ + K_Zn K_nZ)⁻¹ K_Zn y, the same hyperparameters; a
//! prediction then costs m kernel evaluations per joint instead of n, which
//! is what puts a GP into the 1 kHz loop.
//!
//! With `base_feature` a residual GP also sees the residual base's torque
//! (7 more standardised inputs, each with its own length scale): effects
//! proportional to the torque (ripple, derating) and the deadzone's step in
//! the torque are then functions of a few inputs.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::cholesky::{cholesky, solve_lower, solve_upper_t};
use super::gp_hyper::{kernel_matrix, optimise, posterior, Hyper, Scratch};
use super::gp_kernels::{scaled_copy, weighted_kernels, TickKernels, KB};
use super::gp_select::{scale_selection, val_mse};
use super::kind::{from_json, hyper, Fitted, Learned, ModelKind, ModelParams, Reader, Writer};
use super::params::{bad, GpParams, ModelsSection};
use super::{parallel_map, FitData, FitError};
use crate::data::NIN;
use crate::data::NJ;

pub use super::gp_hyper::MAXD;

/// One joint's GP: hyperparameters and the weights α of the posterior mean.
#[derive(Clone, Debug, PartialEq)]
pub struct GpJoint {
    /// 1 / ℓ_d² per input (21, or 28 with the base torque).
    pub inv_l2: Vec<f64>,
    /// Signal variance σ_f².
    pub sf2: f64,
    /// Noise variance σ_n².
    pub sn2: f64,
    /// α = (K + σ_n² I)⁻¹ y over the stored inputs.
    pub alpha: Vec<f64>,
    /// Log marginal likelihood per row on the hyperparameter subset.
    pub lml_per_row: f64,
}

/// Seven joint GPs over one set of stored (standardised) training inputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Gp {
    /// n × d standardised training inputs (d = 21, or 28 with the base torque).
    pub x: Vec<f64>,
    pub joints: Vec<GpJoint>,
    /// Per joint, the inputs scaled by its 1 / ℓ_d, in blocks of [`KB`]
    /// inputs stored column by column (derived from `x` and the length
    /// scales, not stored in model files): what the batched prediction reads.
    scaled: Vec<f64>,
    /// The per-tick copy (also derived, not stored).
    tick: TickKernels,
    /// Inputs per row.
    d: usize,
}

impl Gp {
    /// The model of `x` and `joints`, with its scaled copy.
    fn new(x: Vec<f64>, joints: Vec<GpJoint>) -> Gp {
        let d = joints[0].inv_l2.len();
        let scaled = scaled_copy(&x, d, &joints.iter().map(|g| &g.inv_l2[..]).collect::<Vec<_>>());
        let tick = TickKernels::new(
            &x,
            d,
            std::array::from_fn(|j| &joints[j].inv_l2[..]),
            std::array::from_fn(|j| &joints[j].alpha[..]),
            std::array::from_fn(|j| joints[j].sf2),
        );
        Gp { x, joints, scaled, tick, d }
    }
}

impl Gp {
    /// Checks arrays read from a file.
    pub fn from_parts(x: Vec<f64>, joints: Vec<GpJoint>) -> Option<Gp> {
        let d = joints.first().map_or(0, |j| j.inv_l2.len());
        if d != NIN && d != MAXD {
            return None;
        }
        let n = x.len() / d;
        let ok = !x.is_empty()
            && x.len().is_multiple_of(d)
            && joints.len() == NJ
            && joints.iter().all(|j| j.inv_l2.len() == d)
            && x.iter().all(|v| v.is_finite())
            && joints.iter().all(|j| {
                j.alpha.len() == n
                    && j.alpha.iter().all(|v| v.is_finite())
                    && j.inv_l2.iter().all(|v| v.is_finite() && *v >= 0.0)
                    && j.sf2.is_finite()
                    && j.sf2 > 0.0
                    && j.sn2.is_finite()
                    && j.sn2 > 0.0
            });
        ok.then(|| Gp::new(x, joints))
    }

    /// Number of stored training rows.
    pub fn n(&self) -> usize {
        self.x.len() / self.d
    }

    /// Whether its inputs include the base torque (28 per row).
    pub fn takes_base(&self) -> bool {
        self.d == MAXD
    }

    /// Standardised outputs for one standardised row, per tick (no
    /// allocation): [`TickKernels`], within ~1e-12 of [`Gp::predict_row_batched`].
    pub fn predict_row(&self, xs: &[f64], out: &mut [f64]) {
        self.tick.predict(xs, out)
    }

    /// Standardised outputs for one standardised row, as fits and offline
    /// scores take them: per joint, the scaled distances to the stored
    /// inputs [`KB`] at a time.
    pub fn predict_row_batched(&self, xs: &[f64], out: &mut [f64]) {
        let n = self.n();
        let blocks = n.div_ceil(KB);
        let d = self.d;
        for (j, g) in self.joints.iter().enumerate() {
            let mut xj = [0.0; MAXD];
            for t in 0..d {
                xj[t] = xs[t] * g.inv_l2[t].sqrt();
            }
            let scaled = &self.scaled[j * blocks * KB * d..(j + 1) * blocks * KB * d];
            out[j] = g.sf2 * weighted_kernels(scaled, &xj[..d], &g.alpha, n);
        }
    }
}

/// Fits the seven joint GPs on the training rows of `data`; the validation
/// rows only score the `scale_factors`, if there are several, and the
/// training mean (`mean_candidate`). Also returns, per joint, the validation
/// MSE at each of `scale_factors`, then of the mean (empty unless validated).
pub fn fit(p: &GpParams, data: &FitData, seed: u64, threads: usize) -> Result<(Gp, Vec<Vec<f64>>), FitError> {
    let n = data.n();
    if n < 2 {
        return Err(FitError::Data { model: "gp", msg: format!("{n} training rows; a GP needs at least 2") });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rows: Vec<usize> = (0..n).collect();
    rows.shuffle(&mut rng);
    let keep = if n > p.max_rows { &rows[..p.max_rows] } else { &rows[..] };
    let mut keep = keep.to_vec();
    keep.sort_unstable();
    let hyper: Vec<usize> = rows[..p.hyper_rows.min(n)].to_vec();
    // the rows as the GP sees them: with the base feature, each row's base torque after its inputs
    let with_base = p.base_feature && !data.xb.is_empty();
    let d = if with_base { MAXD } else { NIN };
    let all: std::borrow::Cow<[f64]> =
        if with_base { data.inputs_with_base(false).into() } else { data.x[..n * NIN].into() };
    let pack = |idx: &[usize]| idx.iter().flat_map(|&i| all[i * d..(i + 1) * d].iter().copied()).collect();
    let sparse = p.inducing > 0 && n > p.inducing;
    let x: Vec<f64> = if sparse {
        let mut krng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_1D0C);
        super::kmeans::kmeans(&all, d, p.inducing, 10, &mut krng).map_err(|msg| FitError::Data { model: "gp", msg })?
    } else {
        pack(&keep)
    };
    let xh: Vec<f64> = pack(&hyper);
    let validates = p.scale_factors.len() > 1 || p.mean_candidate;
    let val = match (validates, with_base) {
        (false, _) => Vec::new(),
        (true, true) => data.inputs_with_base(true),
        (true, false) => data.xv.clone(),
    };
    let joints = parallel_map(NJ, threads, &|j| {
        let yh: Vec<f64> = hyper.iter().map(|&i| data.y[i * NJ + j]).collect();
        let theta = optimise(&xh, &yh, d, p.iterations)
            .ok_or_else(|| format!("joint {}: the marginal likelihood could not be evaluated", j + 1))?;
        let h0 = Hyper::from_theta(&theta.0);
        // the joint's targets on the rows the posterior uses: every training row (sparse) or the kept ones
        let y: Vec<f64> = if sparse {
            (0..n).map(|i| data.y[i * NJ + j]).collect()
        } else {
            keep.iter().map(|&i| data.y[i * NJ + j]).collect()
        };
        let weights = |h: &Hyper| -> Result<Vec<f64>, String> {
            if sparse {
                return sparse_weights(&x, &all, &y, h).ok_or_else(|| {
                    format!("joint {}: the inducing inputs' system is not positive definite even with jitter", j + 1)
                });
            }
            posterior(&x, &y, h, &mut Scratch::default()).ok_or_else(|| {
                format!(
                    "joint {}: the kernel matrix of {} rows is not positive definite even with jitter",
                    j + 1,
                    keep.len()
                )
            })
        };
        // each factor on the length scales, scored on the validation rows (one: applied as given; none: 1)
        let mut best: Option<(f64, Hyper, Vec<f64>)> = None;
        let mut scores = Vec::new();
        for &f in if p.scale_factors.is_empty() { &[1.0][..] } else { &p.scale_factors[..] } {
            let mut h = h0;
            h.inv_l2[..d].iter_mut().for_each(|v| *v /= f * f);
            let alpha = weights(&h)?;
            let e = if validates { val_mse(&x, &alpha, &h.inv_l2[..d], h.sf2, &val, &data.yv, j) } else { 0.0 };
            scores.push(e);
            if best.as_ref().is_none_or(|b| e < b.0) {
                best = Some((e, h, alpha));
            }
        }
        let (e, h, mut alpha) = best.expect("one factor at least");
        if p.mean_candidate {
            // the training mean: 0 in standardised units
            let nv = data.nv();
            let mean_mse = (0..nv).map(|i| data.yv[i * NJ + j].powi(2)).sum::<f64>() / nv.max(1) as f64;
            scores.push(mean_mse);
            if nv > 0 && mean_mse <= e {
                alpha.iter_mut().for_each(|a| *a = 0.0);
            }
        }
        let joint = GpJoint { inv_l2: h.inv_l2[..d].to_vec(), sf2: h.sf2, sn2: h.sn2, alpha, lml_per_row: theta.1 };
        Ok::<_, String>((joint, scores))
    });
    let (joints, scores): (Vec<GpJoint>, Vec<Vec<f64>>) = joints
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
        .map_err(|msg| FitError::Data { model: "gp", msg })?
        .into_iter()
        .unzip();
    Ok((Gp::new(x, joints), scores))
}

/// The subset-of-regressors weights β = (σ_n² K_ZZ + K_Zn K_nZ)⁻¹ K_Zn y on
/// the inducing inputs `z` for the training rows `x`, `y`. A jitter grows
/// from 1e-10 of the system's largest diagonal entry until it factorises.
fn sparse_weights(z: &[f64], x: &[f64], y: &[f64], h: &Hyper) -> Option<Vec<f64>> {
    let w = h.d;
    let (m, n) = (z.len() / w, y.len());
    let mut kzn = vec![0.0; m * n];
    for (i, zi) in z.chunks_exact(w).enumerate() {
        for (c, xc) in x.chunks_exact(w).enumerate() {
            let mut d = 0.0;
            for t in 0..w {
                let e = zi[t] - xc[t];
                d += e * e * h.inv_l2[t];
            }
            kzn[i * n + c] = h.sf2 * (-0.5 * d).exp();
        }
    }
    let mut a0 = kernel_matrix(z, h);
    a0.iter_mut().for_each(|v| *v *= h.sn2);
    super::linalg::gemm(m, n, m, 1.0, &kzn, false, &kzn, true, 1.0, &mut a0);
    let mut b = vec![0.0; m];
    super::linalg::gemm(m, n, 1, 1.0, &kzn, false, y, false, 0.0, &mut b);
    let top = (0..m).map(|i| a0[i * m + i]).fold(0.0, f64::max);
    let mut jitter = 0.0;
    for _ in 0..8 {
        let mut a = a0.clone();
        for i in 0..m {
            a[i * m + i] += jitter;
        }
        if cholesky(&mut a, m).is_ok() {
            let mut beta = b.clone();
            solve_lower(&a, m, &mut beta);
            solve_upper_t(&a, m, &mut beta);
            return beta.iter().all(|v| v.is_finite()).then_some(beta);
        }
        jitter = if jitter == 0.0 { 1e-10 * top } else { jitter * 100.0 };
    }
    None
}

/// `gp`: GP regression per joint, exact or on inducing inputs.
pub struct GpKind;

impl super::kind::Kind for GpKind {
    fn name(&self) -> &'static str {
        "gp"
    }
    fn label(&self) -> &'static str {
        "GP (exact, ARD squared exp.)"
    }
    fn params_in(&self, me: ModelKind, models: &ModelsSection) -> ModelParams {
        ModelParams::new(me, models.gp.clone())
    }
    fn params_from_json(&self, me: ModelKind, json: &str) -> Result<ModelParams, String> {
        from_json::<GpParams>(me, json)
    }
    fn check(&self, p: &ModelParams) -> Result<(), FitError> {
        let p: &GpParams = hyper(p);
        if p.hyper_rows < 10 || p.hyper_rows > 5000 {
            return Err(bad("gp", "hyper_rows", format!("expected 10 to 5000, got {}", p.hyper_rows)));
        }
        if p.iterations > 10_000 {
            return Err(bad("gp", "iterations", format!("expected 0 to 10000, got {}", p.iterations)));
        }
        if p.max_rows < 2 || p.max_rows > 20_000 {
            return Err(bad("gp", "max_rows", format!("expected 2 to 20000, got {}", p.max_rows)));
        }
        if let Some(f) = p.scale_factors.iter().find(|f| !(f.is_finite() && **f >= 0.1 && **f <= 10.0)) {
            return Err(bad("gp", "scale_factors", format!("expected factors 0.1 to 10, got {f}")));
        }
        if p.inducing > 5000 {
            return Err(bad(
                "gp",
                "inducing",
                format!("expected 0 (exact) to 5000 inducing inputs, got {}", p.inducing),
            ));
        }
        Ok(())
    }
    fn threads(&self, p: &ModelParams) -> usize {
        hyper::<GpParams>(p).threads
    }
    fn fit(
        &self,
        p: &ModelParams,
        data: &FitData,
        seed: u64,
        threads: usize,
        _: Option<super::ProgressFn>,
    ) -> Result<Fitted, FitError> {
        let gp: &GpParams = hyper(p);
        let (m, scores) = fit(gp, data, seed, threads)?;
        let selection = (gp.scale_factors.len() > 1 || gp.mean_candidate).then(|| scale_selection(gp, &scores, data));
        // as fitted: a GP on rows without a base torque (the plain twin) did not take it
        let params = ModelParams::new(ModelKind::Gp, GpParams { base_feature: m.takes_base(), ..gp.clone() });
        Ok(Fitted { inner: Box::new(m), params, selection })
    }
    fn read(&self, _: &ModelParams, r: &mut Reader) -> Result<Box<dyn Learned>, String> {
        let x = r.f64s()?;
        let n = r.u64()? as usize;
        if n != NJ {
            return Err(format!("{n} joint GPs, expected {NJ}"));
        }
        let mut joints = Vec::with_capacity(NJ);
        for _ in 0..NJ {
            let l = r.f64s()?;
            let h = r.f64s()?;
            let alpha = r.f64s()?;
            if (l.len() != NIN && l.len() != MAXD) || h.len() != 3 {
                return Err("GP hyperparameters have the wrong shape".into());
            }
            joints.push(GpJoint { inv_l2: l, sf2: h[0], sn2: h[1], lml_per_row: h[2], alpha });
        }
        Ok(Box::new(Gp::from_parts(x, joints).ok_or("GP arrays do not match its inputs")?))
    }
}

impl Learned for Gp {
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        Gp::predict_row(self, xs, z)
    }
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        let mut zr = [0.0; NJ];
        for (x, out) in xs.chunks_exact(self.d).zip(z.chunks_exact_mut(NJ)) {
            Gp::predict_row_batched(self, x, &mut zr);
            out.copy_from_slice(&zr);
        }
    }
    fn takes_base(&self) -> bool {
        Gp::takes_base(self)
    }
    fn n_params(&self) -> usize {
        self.x.len() + self.joints.iter().map(|j| j.alpha.len() + self.d + 2).sum::<usize>()
    }
    fn write(&self, w: &mut Writer) {
        w.f64s(&self.x);
        w.u64(self.joints.len() as u64);
        for j in &self.joints {
            w.f64s(&j.inv_l2);
            w.f64s(&[j.sf2, j.sn2, j.lml_per_row]);
            w.f64s(&j.alpha);
        }
    }
}
