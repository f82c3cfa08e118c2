//! ε-SVR with a Gaussian kernel, one per joint, trained by libsvm on
//! standardised inputs and targets (joints in parallel).

use super::kind::{from_json, hyper, Fitted, Kind, Learned, ModelKind, ModelParams, Reader, Writer};
use super::params::{bad, ModelsSection, SvrParams};
use super::{parallel_map, FitData, FitError, ProgressFn};
use crate::data::NIN;
use crate::data::NJ;
use crate::learn::libsvm::{train_svr, SvrSettings, TrainedSvr};

pub fn fit(p: &SvrParams, data: &FitData, threads: usize) -> Result<Vec<TrainedSvr>, FitError> {
    let n = data.n();
    if n == 0 {
        return Err(FitError::Data { model: "svr", msg: "no training rows".into() });
    }
    let s = SvrSettings {
        c: p.c,
        epsilon: p.epsilon,
        gamma: p.gamma.unwrap_or(1.0 / NIN as f64),
        tolerance: p.tolerance,
        cache_mb: p.cache_mb,
    };
    let res = parallel_map(NJ, threads, &|j| {
        let y: Vec<f64> = (0..n).map(|i| data.y[i * NJ + j]).collect();
        train_svr(&data.x, &y, NIN, &s)
    });
    res.into_iter().map(|r| r.map_err(|msg| FitError::Svm { model: "svr", msg })).collect()
}

/// One SVR per joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Svrs(pub Vec<TrainedSvr>);

/// `svr`: ε-SVR with a Gaussian kernel (libsvm), as in the paper.
pub struct SvrKind;

impl Kind for SvrKind {
    fn name(&self) -> &'static str {
        "svr"
    }
    fn label(&self) -> &'static str {
        "SVR (Gaussian kernel)"
    }
    fn params_in(&self, me: ModelKind, models: &ModelsSection) -> ModelParams {
        ModelParams::new(me, models.svr.clone())
    }
    fn params_from_json(&self, me: ModelKind, json: &str) -> Result<ModelParams, String> {
        from_json::<SvrParams>(me, json)
    }
    fn check(&self, p: &ModelParams) -> Result<(), FitError> {
        let p: &SvrParams = hyper(p);
        if !(p.c.is_finite() && p.c > 0.0) {
            return Err(bad("svr", "c", format!("expected > 0, got {}", p.c)));
        }
        if !(p.epsilon.is_finite() && p.epsilon >= 0.0) {
            return Err(bad("svr", "epsilon", format!("expected ≥ 0, got {}", p.epsilon)));
        }
        if let Some(g) = p.gamma {
            if !(g.is_finite() && g > 0.0) {
                return Err(bad("svr", "gamma", format!("expected > 0, got {g}")));
            }
        }
        if !(p.tolerance.is_finite() && p.tolerance > 0.0) {
            return Err(bad("svr", "tolerance", format!("expected > 0, got {}", p.tolerance)));
        }
        if !(p.cache_mb.is_finite() && p.cache_mb >= 1.0) {
            return Err(bad("svr", "cache_mb", format!("expected ≥ 1, got {}", p.cache_mb)));
        }
        Ok(())
    }
    fn threads(&self, p: &ModelParams) -> usize {
        hyper::<SvrParams>(p).threads
    }
    fn fit(
        &self,
        p: &ModelParams,
        data: &FitData,
        _: u64,
        threads: usize,
        _: Option<ProgressFn>,
    ) -> Result<Fitted, FitError> {
        Ok(Fitted { inner: Box::new(Svrs(fit(hyper(p), data, threads)?)), params: p.clone(), selection: None })
    }
    fn read(&self, _: &ModelParams, r: &mut Reader) -> Result<Box<dyn Learned>, String> {
        let n = r.u64()? as usize;
        if n != NJ {
            return Err(format!("{n} SVRs, expected {NJ}"));
        }
        let mut v = Vec::with_capacity(NJ);
        for _ in 0..NJ {
            let dim = r.u64()? as usize;
            let rg = r.f64s()?;
            let coef = r.f64s()?;
            let sv = r.f64s()?;
            if dim != NIN
                || rg.len() != 2
                || sv.len() != coef.len() * dim
                || sv.iter().chain(&coef).chain(&rg).any(|x| !x.is_finite())
            {
                return Err("SVR arrays have the wrong shape".into());
            }
            v.push(TrainedSvr { dim, sv, coef, rho: rg[0], gamma: rg[1] });
        }
        Ok(Box::new(Svrs(v)))
    }
}

impl Learned for Svrs {
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        for (j, m) in self.0.iter().enumerate() {
            z[j] = m.predict(xs);
        }
    }
    fn n_params(&self) -> usize {
        self.0.iter().map(|m| m.coef.len() * (m.dim + 1) + 1).sum()
    }
    fn write(&self, w: &mut Writer) {
        w.u64(self.0.len() as u64);
        for s in &self.0 {
            w.u64(s.dim as u64);
            w.f64s(&[s.rho, s.gamma]);
            w.f64s(&s.coef);
            w.f64s(&s.sv);
        }
    }
}
