//! ε-SVR with a Gaussian kernel, one per joint, trained by libsvm on
//! standardised inputs and targets (joints in parallel).

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::kind::{
    from_json, hyper, Candidate, Fitted, Kind, Learned, ModelKind, ModelParams, Reader, Selection, Writer,
};
use super::params::{bad, ModelsSection, SvrParams};
use super::{parallel_map, FitData, FitError, ProgressFn};
use crate::data::NIN;
use crate::data::NJ;
use crate::learn::libsvm::{train_svr, SvrSettings, TrainedSvr};
use crate::learn::svr_tick::SvrTick;

fn settings(p: &SvrParams, c: f64, epsilon: f64, gamma: f64) -> SvrSettings {
    SvrSettings { c, epsilon, gamma, tolerance: p.tolerance, cache_mb: p.cache_mb }
}

/// Seven SVRs on `rows` of `data` (all of them when None).
fn fit_joints(
    s: &SvrSettings,
    data: &FitData,
    rows: Option<&[usize]>,
    threads: usize,
) -> Result<Vec<TrainedSvr>, FitError> {
    let (x, ys): (std::borrow::Cow<[f64]>, Vec<Vec<f64>>) = match rows {
        None => (
            data.x[..data.n() * NIN].into(),
            (0..NJ).map(|j| (0..data.n()).map(|i| data.y[i * NJ + j]).collect()).collect(),
        ),
        Some(r) => (
            r.iter().flat_map(|&i| data.x[i * NIN..(i + 1) * NIN].iter().copied()).collect::<Vec<_>>().into(),
            (0..NJ).map(|j| r.iter().map(|&i| data.y[i * NJ + j]).collect()).collect(),
        ),
    };
    let res = parallel_map(NJ, threads, &|j| train_svr(&x, &ys[j], NIN, s));
    res.into_iter().map(|r| r.map_err(|msg| FitError::Svm { model: "svr", msg })).collect()
}

/// The validation nMSE of the per-joint SVRs ([`FitData::validation_nmse`]).
fn val_nmse(m: &[TrainedSvr], data: &FitData) -> f64 {
    let nv = data.nv();
    let mut z = vec![0.0; nv * NJ];
    for (j, svr) in m.iter().enumerate() {
        for i in 0..nv {
            z[i * NJ + j] = svr.predict(&data.xv[i * NIN..(i + 1) * NIN]);
        }
    }
    data.validation_nmse(&z)
}

/// Fits on every training row with the fixed C, ε, γ, or, when a grid is
/// set, with the combination that validates best after a search on
/// `search_rows` of them, on those same rows; returns the SVRs, the values
/// used and the search.
pub fn fit(
    p: &SvrParams,
    data: &FitData,
    seed: u64,
    threads: usize,
) -> Result<(Vec<TrainedSvr>, SvrParams, Option<Selection>), FitError> {
    let n = data.n();
    if n == 0 {
        return Err(FitError::Data { model: "svr", msg: "no training rows".into() });
    }
    let gamma = p.gamma.unwrap_or(1.0 / NIN as f64);
    let grid = |g: &[f64], fixed: f64| if g.is_empty() { vec![fixed] } else { g.to_vec() };
    let mut combos = Vec::new();
    for &c in &grid(&p.c_grid, p.c) {
        for &e in &grid(&p.epsilon_grid, p.epsilon) {
            for &g in &grid(&p.gamma_grid, gamma) {
                combos.push((c, e, g));
            }
        }
    }
    let (mut c, mut e, mut g) = combos[0];
    let mut selection = None;
    // the rows the final SVRs are fitted on: every training row, or after a
    // search the rows C, ε and γ were chosen on (libsvm's C weighs a sum over
    // the rows: the value that validates best on 2,000 rows is not that of 14,000)
    let subset = |k: usize| -> Vec<usize> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5356_5253);
        let mut rows: Vec<usize> = (0..n).collect();
        rows.shuffle(&mut rng);
        rows.truncate(k.min(n));
        rows.sort_unstable();
        rows
    };
    let mut fitted: Option<Vec<usize>> = p.fit_rows.filter(|&k| k < n).map(subset);
    if combos.len() > 1 {
        let rows = subset(p.search_rows);
        let mut candidates = Vec::with_capacity(combos.len());
        for &(cc, ee, gg) in &combos {
            let t = std::time::Instant::now();
            let m = fit_joints(&settings(p, cc, ee, gg), data, Some(&rows), threads)?;
            candidates.push(Candidate {
                label: format!("C {cc}, ε {ee}, γ {gg:.4}"),
                val_nmse: val_nmse(&m, data),
                fit_s: t.elapsed().as_secs_f64(),
            });
        }
        let picked = (0..candidates.len())
            .min_by(|&a, &b| candidates[a].val_nmse.total_cmp(&candidates[b].val_nmse))
            .expect("at least one candidate");
        (c, e, g) = combos[picked];
        selection = Some(Selection { candidates, picked, averaged: vec![picked] });
        fitted = (rows.len() < n).then_some(rows);
    }
    let m = fit_joints(&settings(p, c, e, g), data, fitted.as_deref(), threads)?;
    let used = SvrParams {
        c,
        epsilon: e,
        gamma: Some(g),
        c_grid: Vec::new(),
        epsilon_grid: Vec::new(),
        gamma_grid: Vec::new(),
        fit_rows: fitted.as_ref().map(Vec::len),
        ..p.clone()
    };
    Ok((m, used, selection))
}

/// One SVR per joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Svrs {
    svrs: Vec<TrainedSvr>,
    /// Their per-tick copy ([`SvrTick`]), derived from `svrs`.
    tick: SvrTick,
}

impl Svrs {
    pub fn new(svrs: Vec<TrainedSvr>) -> Svrs {
        let tick = SvrTick::new(&svrs);
        Svrs { svrs, tick }
    }
}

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
        // ε may be 0 (no tube), C and γ must be positive
        for (key, grid, zero_ok) in [
            ("c_grid", &p.c_grid, false),
            ("epsilon_grid", &p.epsilon_grid, true),
            ("gamma_grid", &p.gamma_grid, false),
        ] {
            if let Some(v) = grid.iter().find(|v| !(v.is_finite() && (**v > 0.0 || (zero_ok && **v == 0.0)))) {
                let want = if zero_ok { "≥ 0" } else { "> 0" };
                return Err(bad("svr", key, format!("expected values {want}, got {v}")));
            }
            if grid.len() > 20 {
                return Err(bad("svr", key, format!("expected at most 20 values, got {}", grid.len())));
            }
        }
        if p.searches() && !(10..=100_000).contains(&p.search_rows) {
            return Err(bad("svr", "search_rows", format!("expected 10 to 100000, got {}", p.search_rows)));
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
        seed: u64,
        threads: usize,
        _: Option<ProgressFn>,
    ) -> Result<Fitted, FitError> {
        let (m, used, selection) = fit(hyper(p), data, seed, threads)?;
        Ok(Fitted { inner: Box::new(Svrs::new(m)), params: ModelParams::new(ModelKind::Svr, used), selection })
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
        Ok(Box::new(Svrs::new(v)))
    }
}

impl Learned for Svrs {
    /// The per-tick path ([`SvrTick`]: within ~1e-12 of the exact sums).
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        for (j, zj) in z.iter_mut().enumerate() {
            *zj = self.tick.predict(j, xs);
        }
    }
    /// The batched path: libsvm's sums as [`TrainedSvr::predict`] forms them.
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        for (x, out) in xs.chunks_exact(NIN).zip(z.chunks_exact_mut(NJ)) {
            for (o, m) in out.iter_mut().zip(&self.svrs) {
                *o = m.predict(x);
            }
        }
    }
    fn n_params(&self) -> usize {
        self.svrs.iter().map(|m| m.coef.len() * (m.dim + 1) + 1).sum()
    }
    fn write(&self, w: &mut Writer) {
        w.u64(self.svrs.len() as u64);
        for s in &self.svrs {
            w.u64(s.dim as u64);
            w.f64s(&[s.rho, s.gamma]);
            w.f64s(&s.coef);
            w.f64s(&s.sv);
        }
    }
}
