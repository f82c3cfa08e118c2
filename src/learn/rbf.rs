//! RBF network (the paper's baseline): y = Σ_i w_i exp(−β_i |x − c_i|²) + b on the
//! 21 standardised inputs, 7 outputs sharing the centres. Centres start at
//! k-means centroids, β_i at 1 / (squared distance to the nearest other centre);
//! centres, widths (as log β) and weights are trained with Adam on mini-batches,
//! early-stopped on the validation rows.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::adam::Adam;
use super::kind::{
    from_json, hyper, Candidate, Fitted, Kind, Learned, ModelKind, ModelParams, Reader, Selection, Writer,
};
use super::linalg::gemm;
use super::params::{bad, check_training, ModelsSection, RbfParams};
use super::{mse, EarlyStop, FitData, FitError, Progress, ProgressFn};
use crate::data::NIN;
use crate::data::NJ;

#[derive(Clone, Debug, PartialEq)]
pub struct Rbf {
    pub k: usize,
    /// centres (k × 21), log β (k), weights (k × 7), bias (7).
    pub params: Vec<f64>,
}

struct Lay {
    c: usize,
    lb: usize,
    w: usize,
    b: usize,
    len: usize,
}

fn lay(k: usize) -> Lay {
    Lay { c: 0, lb: k * NIN, w: k * NIN + k, b: k * NIN + k + k * NJ, len: k * NIN + k + k * NJ + NJ }
}

impl Rbf {
    pub fn from_parts(k: usize, params: Vec<f64>) -> Option<Rbf> {
        (k > 0 && params.len() == lay(k).len && params.iter().all(|v| v.is_finite())).then_some(Rbf { k, params })
    }

    /// Standardised outputs for one standardised row (no allocation).
    pub fn predict_row(&self, x: &[f64], out: &mut [f64]) {
        let l = lay(self.k);
        out[..NJ].copy_from_slice(&self.params[l.b..l.b + NJ]);
        for i in 0..self.k {
            let c = &self.params[l.c + i * NIN..l.c + (i + 1) * NIN];
            let d2: f64 = c.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum();
            let phi = (-self.params[l.lb + i].exp() * d2).exp();
            for j in 0..NJ {
                out[j] += phi * self.params[l.w + i * NJ + j];
            }
        }
    }

    /// φ (b × k) and d² (b × k) for the rows `x`.
    fn activations(&self, x: &[f64], b: usize, xx: &mut [f64], d2: &mut [f64], phi: &mut [f64]) {
        let l = lay(self.k);
        let k = self.k;
        let c = &self.params[l.c..l.c + k * NIN];
        gemm(b, NIN, k, -2.0, x, false, c, true, 0.0, d2);
        for i in 0..b {
            xx[i] = x[i * NIN..(i + 1) * NIN].iter().map(|v| v * v).sum();
        }
        for r in 0..k {
            let cc: f64 = c[r * NIN..(r + 1) * NIN].iter().map(|v| v * v).sum();
            let beta = self.params[l.lb + r].exp();
            for i in 0..b {
                let v = (d2[i * k + r] + xx[i] + cc).max(0.0);
                d2[i * k + r] = v;
                phi[i * k + r] = (-beta * v).exp();
            }
        }
    }

    pub fn predict_rows(&self, x: &[f64], out: &mut [f64]) {
        let n = x.len() / NIN;
        let chunk = 256;
        let k = self.k;
        let l = lay(k);
        let (mut xx, mut d2, mut phi) = (vec![0.0; chunk], vec![0.0; chunk * k], vec![0.0; chunk * k]);
        let mut i = 0;
        while i < n {
            let b = chunk.min(n - i);
            self.activations(&x[i * NIN..(i + b) * NIN], b, &mut xx, &mut d2, &mut phi);
            let o = &mut out[i * NJ..(i + b) * NJ];
            for r in 0..b {
                o[r * NJ..(r + 1) * NJ].copy_from_slice(&self.params[l.b..l.b + NJ]);
            }
            gemm(b, k, NJ, 1.0, &phi, false, &self.params[l.w..l.w + k * NJ], false, 1.0, o);
            i += b;
        }
    }
}

pub fn fit(p: &RbfParams, data: &FitData, seed: u64, progress: Option<ProgressFn>) -> Result<Rbf, FitError> {
    let n = data.n();
    if n == 0 {
        return Err(FitError::Data { model: "rbf", msg: "no training rows".into() });
    }
    let k = p.centres.min(n);
    let l = lay(k);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let centres = super::kmeans::kmeans(&data.x, NIN, k, p.kmeans_iterations, &mut rng)
        .map_err(|msg| FitError::Data { model: "rbf", msg })?;
    let mut params = vec![0.0; l.len];
    params[..k * NIN].copy_from_slice(&centres);
    for r in 0..k {
        let cr = &centres[r * NIN..(r + 1) * NIN];
        let mut nn = f64::INFINITY;
        for s in 0..k {
            if s != r {
                let d2: f64 = cr.iter().zip(&centres[s * NIN..(s + 1) * NIN]).map(|(a, b)| (a - b) * (a - b)).sum();
                if d2 > 1e-12 {
                    nn = nn.min(d2);
                }
            }
        }
        params[l.lb + r] = (1.0 / if nn.is_finite() { nn } else { NIN as f64 }).ln();
    }
    let mut model = Rbf { k, params };
    let bs = p.batch_size.min(n);
    let (mut xx, mut d2, mut phi) = (vec![0.0; bs], vec![0.0; bs * k], vec![0.0; bs * k]);
    let mut gphi = vec![0.0; bs * k];
    let mut yhat = vec![0.0; bs * NJ];
    let mut e = vec![0.0; bs * NJ];
    let mut xb = vec![0.0; bs * NIN];
    let mut grad = vec![0.0; l.len];
    let mut adam = Adam::new(l.len, p.learning_rate);
    let mut order: Vec<usize> = (0..n).collect();
    let mut stop = EarlyStop::new(&model.params, p.patience);
    let mut pv = vec![0.0; data.yv.len()];
    for epoch in 1..=p.max_epochs {
        order.shuffle(&mut rng);
        let mut loss_sum = 0.0;
        for chunk in order.chunks(bs) {
            let b = chunk.len();
            for (r, &i) in chunk.iter().enumerate() {
                xb[r * NIN..(r + 1) * NIN].copy_from_slice(&data.x[i * NIN..(i + 1) * NIN]);
            }
            model.activations(&xb, b, &mut xx, &mut d2, &mut phi);
            for r in 0..b {
                yhat[r * NJ..(r + 1) * NJ].copy_from_slice(&model.params[l.b..l.b + NJ]);
            }
            gemm(b, k, NJ, 1.0, &phi, false, &model.params[l.w..l.w + k * NJ], false, 1.0, &mut yhat);
            let scale = 2.0 / (b * NJ) as f64;
            grad.iter_mut().for_each(|v| *v = 0.0);
            for (r, &i) in chunk.iter().enumerate() {
                for j in 0..NJ {
                    let dlt = yhat[r * NJ + j] - data.y[i * NJ + j];
                    loss_sum += dlt * dlt;
                    e[r * NJ + j] = scale * dlt;
                    grad[l.b + j] += scale * dlt;
                }
            }
            // weights: φᵀ E; φ gradient: E Wᵀ
            gemm(k, b, NJ, 1.0, &phi, true, &e, false, 0.0, &mut grad[l.w..l.w + k * NJ]);
            gemm(b, NJ, k, 1.0, &e, false, &model.params[l.w..l.w + k * NJ], true, 0.0, &mut gphi);
            // through φ = exp(−β d²): ∂/∂d² = −β φ gφ; ∂/∂logβ = −β d² φ gφ
            for r in 0..k {
                let beta = model.params[l.lb + r].exp();
                let mut glb = 0.0;
                for i in 0..b {
                    let g = gphi[i * k + r] * phi[i * k + r];
                    glb -= beta * d2[i * k + r] * g;
                    gphi[i * k + r] = -beta * g; // now ∂loss/∂d²
                }
                grad[l.lb + r] = glb;
            }
            // ∂d²/∂c = −2 (x − c): grad_c = −2 (Gᵀ X − c · colsum(G))
            gemm(k, b, NIN, -2.0, &gphi, true, &xb, false, 0.0, &mut grad[l.c..l.c + k * NIN]);
            for r in 0..k {
                let cs: f64 = (0..b).map(|i| gphi[i * k + r]).sum();
                for t in 0..NIN {
                    grad[l.c + r * NIN + t] += 2.0 * cs * model.params[l.c + r * NIN + t];
                }
            }
            adam.step(&mut model.params, &grad);
        }
        let loss = loss_sum / (n * NJ) as f64;
        if !loss.is_finite() || model.params.iter().any(|v| !v.is_finite()) {
            return Err(FitError::NonFinite { model: "rbf", epoch });
        }
        let val = if data.yv.is_empty() {
            loss
        } else {
            model.predict_rows(&data.xv, &mut pv);
            mse(&pv, &data.yv)
        };
        let done = stop.update(val, &model.params);
        if let Some(f) = progress {
            f(&Progress { model: "rbf", joint: None, epoch, max_epochs: p.max_epochs, loss, val_nmse: 100.0 * val });
        }
        if done {
            break;
        }
    }
    model.params = stop.into_best();
    Ok(model)
}

/// The validation nMSE of `m` ([`FitData::validation_nmse`]).
fn validation_nmse(m: &Rbf, data: &FitData) -> f64 {
    let mut z = vec![0.0; data.nv() * NJ];
    m.predict_rows(&data.xv, &mut z);
    data.validation_nmse(&z)
}

/// `rbf`: the RBF network of the paper's table.
pub struct RbfKind;

impl Kind for RbfKind {
    fn name(&self) -> &'static str {
        "rbf"
    }
    fn label(&self) -> &'static str {
        "RBF network"
    }
    fn params_in(&self, me: ModelKind, models: &ModelsSection) -> ModelParams {
        ModelParams::new(me, models.rbf.clone())
    }
    fn params_from_json(&self, me: ModelKind, json: &str) -> Result<ModelParams, String> {
        from_json::<RbfParams>(me, json)
    }
    fn check(&self, p: &ModelParams) -> Result<(), FitError> {
        let p: &RbfParams = hyper(p);
        if p.centres == 0 || p.centres > 100_000 {
            return Err(bad("rbf", "centres", format!("expected 1 to 100000, got {}", p.centres)));
        }
        if let Some(k) = p.centres_grid.iter().find(|&&k| k == 0 || k > 100_000) {
            return Err(bad("rbf", "centres_grid", format!("expected numbers of centres 1 to 100000, got {k}")));
        }
        check_training("rbf", p.learning_rate, p.batch_size, p.max_epochs)
    }
    fn threads(&self, p: &ModelParams) -> usize {
        hyper::<RbfParams>(p).threads
    }
    fn fit(
        &self,
        p: &ModelParams,
        data: &FitData,
        seed: u64,
        _: usize,
        progress: Option<ProgressFn>,
    ) -> Result<Fitted, FitError> {
        let rp: &RbfParams = hyper(p);
        if rp.centres_grid.len() <= 1 {
            let one = RbfParams { centres: rp.centres_grid.first().copied().unwrap_or(rp.centres), ..rp.clone() };
            let params = ModelParams::new(ModelKind::Rbf, RbfParams { centres_grid: Vec::new(), ..one.clone() });
            return Ok(Fitted { inner: Box::new(fit(&one, data, seed, progress)?), params, selection: None });
        }
        // each number of centres fitted and scored on the validation episodes; the best kept
        let mut tried = Vec::new();
        let mut best: Option<(f64, usize, Rbf)> = None;
        for (i, &k) in rp.centres_grid.iter().enumerate() {
            let t0 = std::time::Instant::now();
            let m = fit(&RbfParams { centres: k, ..rp.clone() }, data, seed, progress)?;
            let val = validation_nmse(&m, data);
            tried.push(Candidate { label: format!("{k} centres"), val_nmse: val, fit_s: t0.elapsed().as_secs_f64() });
            if best.as_ref().is_none_or(|b| val < b.0) {
                best = Some((val, i, m));
            }
        }
        let (_, picked, m) = best.expect("a grid of two or more");
        let params =
            ModelParams::new(ModelKind::Rbf, RbfParams { centres: m.k, centres_grid: Vec::new(), ..rp.clone() });
        let selection = Selection { candidates: tried, picked, averaged: vec![picked] };
        Ok(Fitted { inner: Box::new(m), params, selection: Some(selection) })
    }
    fn read(&self, _: &ModelParams, r: &mut Reader) -> Result<Box<dyn Learned>, String> {
        let k = r.u64()? as usize;
        Ok(Box::new(Rbf::from_parts(k, r.f64s()?).ok_or("rbf arrays do not match its size")?))
    }
}

impl Learned for Rbf {
    #[inline]
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        Rbf::predict_row(self, xs, z)
    }
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        Rbf::predict_rows(self, xs, z)
    }
    fn n_params(&self) -> usize {
        self.params.len()
    }
    fn write(&self, w: &mut Writer) {
        w.u64(self.k as u64);
        w.f64s(&self.params);
    }
}
