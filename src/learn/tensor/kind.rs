//! The four tensor kinds (`tucker`, `parafac`, `tucker_shared`,
//! `tucker_affine`) as [`Kind`]s: fixed ranks, or ranks and core penalty
//! picked on the validation rows (`auto`), ensembles over seeds, blends of
//! candidates; their model-file layout.

use super::{Core, TensorModel, TensorTask};
use crate::data::NJ;
use crate::learn::kind::{averaged, from_json, hyper, Fitted, Kind, Learned, ModelKind, ModelParams, Reader, Writer};
use crate::learn::model::{Candidate, Selection};
use crate::learn::params::{ModelsSection, TensorParams, AUTO_CORE_L2};
use crate::learn::{parallel_map, FitData, FitError, ProgressFn};

/// One of the tensor kinds.
pub struct TensorKind {
    name: &'static str,
    label: &'static str,
}

pub static TUCKER: TensorKind = TensorKind { name: "tucker", label: "Functional Tucker" };
pub static PARAFAC: TensorKind = TensorKind { name: "parafac", label: "Functional PARAFAC" };
pub static TUCKER_SHARED: TensorKind = TensorKind { name: "tucker_shared", label: "Functional Tucker, shared basis" };
pub static TUCKER_AFFINE: TensorKind =
    TensorKind { name: "tucker_affine", label: "Functional Tucker, affine qdd + L2" };

impl Kind for TensorKind {
    fn name(&self) -> &'static str {
        self.name
    }
    fn label(&self) -> &'static str {
        self.label
    }
    fn params_in(&self, me: ModelKind, m: &ModelsSection) -> ModelParams {
        let p = match me {
            ModelKind::Parafac => &m.parafac,
            ModelKind::TuckerShared => &m.tucker_shared,
            ModelKind::TuckerAffine => &m.tucker_affine,
            _ => &m.tucker,
        };
        ModelParams::new(me, p.clone())
    }
    fn params_from_json(&self, me: ModelKind, json: &str) -> Result<ModelParams, String> {
        from_json::<TensorParams>(me, json)
    }
    fn check(&self, p: &ModelParams) -> Result<(), FitError> {
        hyper::<TensorParams>(p).check(p.kind())
    }
    fn threads(&self, p: &ModelParams) -> usize {
        hyper::<TensorParams>(p).threads
    }
    fn fit(
        &self,
        params: &ModelParams,
        data: &FitData,
        seed: u64,
        threads: usize,
        progress: Option<ProgressFn>,
    ) -> Result<Fitted, FitError> {
        let (kind, p) = (params.kind(), hyper::<TensorParams>(params));
        let cx = Ctx { data, seed, threads, progress };
        if p.is_auto() {
            // rank and core penalty by validation (see `auto_fit`), on the first member
            let (cand, mut blended, sel) = auto_fit(kind, p, &cx)?;
            // the seeds of the best candidate, then the next blended candidates
            let mut members = seed_members(kind, &cand, blended.remove(0), &cx)?;
            members.append(&mut blended);
            return Ok(Fitted { inner: averaged(members), params: ModelParams::new(kind, cand), selection: Some(sel) });
        }
        if p.blend > 1 {
            return Err(FitError::Param {
                model: kind.name(),
                key: "blend",
                msg: format!("blends the best {} candidates of rank = \"auto\"; the ranks here are fixed", p.blend),
            });
        }
        let first = fit_tensor(kind, p, &cx)?;
        Ok(Fitted { inner: averaged(seed_members(kind, p, first, &cx)?), params: params.clone(), selection: None })
    }
    fn read(&self, params: &ModelParams, r: &mut Reader) -> Result<Box<dyn Learned>, String> {
        let p = hyper::<TensorParams>(params);
        let (e, b) = (p.ensemble, p.blend);
        if e == 0 || e > 64 || b == 0 || b > 8 {
            return Err(format!("ensemble of {e} seeds and {b} blended candidates, expected 1 to 64 and 1 to 8"));
        }
        let members = (0..e + b - 1).map(|_| read_one(params.kind(), r)).collect::<Result<Vec<_>, _>>()?;
        Ok(averaged(members))
    }
    fn picked(&self, params: &ModelParams, sel: &Selection) -> String {
        let blend = hyper::<TensorParams>(params).blend;
        let more = if blend > 1 { format!(" + next {} averaged", blend - 1) } else { String::new() };
        format!("{}{more}", sel.candidates[sel.picked].label)
    }
}

/// One tensor model per joint (the paper's setup).
#[derive(Clone, Debug, PartialEq)]
pub struct PerJoint(pub Vec<TensorModel>);

impl Learned for PerJoint {
    #[inline]
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        for (j, m) in self.0.iter().enumerate() {
            m.predict_row(xs, &mut z[j..j + 1]);
        }
    }
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        let n = z.len() / NJ;
        let mut col = vec![0.0; n];
        for (j, m) in self.0.iter().enumerate() {
            m.predict_rows(xs, &mut col);
            for i in 0..n {
                z[i * NJ + j] = col[i];
            }
        }
    }
    fn n_params(&self) -> usize {
        self.0.iter().map(|m| m.params.len()).sum()
    }
    fn write(&self, w: &mut Writer) {
        w.u64(self.0.len() as u64);
        for t in &self.0 {
            put_tensor(w, t);
        }
    }
}

/// One tensor model with 7 outputs sharing the kernels (`tucker_shared`).
impl Learned for TensorModel {
    #[inline]
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        TensorModel::predict_row(self, xs, z)
    }
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        TensorModel::predict_rows(self, xs, z)
    }
    fn n_params(&self) -> usize {
        self.params.len()
    }
    fn write(&self, w: &mut Writer) {
        put_tensor(w, self)
    }
}

fn put_tensor(w: &mut Writer, m: &TensorModel) {
    w.u64(match m.core {
        Core::Tucker => 0,
        Core::Parafac => 1,
    });
    for r in m.ranks {
        w.u64(r as u64);
    }
    w.u64(m.linear.iter().enumerate().map(|(i, &l)| (l as u64) << i).sum());
    w.u64(m.n_out as u64);
    w.f64s(&m.params);
}

fn get_tensor(r: &mut Reader) -> Result<TensorModel, String> {
    let core = match r.u64()? {
        0 => Core::Tucker,
        1 => Core::Parafac,
        c => return Err(format!("unknown core kind {c}")),
    };
    let ranks = [r.u64()? as usize, r.u64()? as usize, r.u64()? as usize];
    let bits = r.u64()?;
    if bits > 7 {
        return Err(format!("bad affine-mode flags {bits}"));
    }
    let linear = [bits & 1 != 0, bits & 2 != 0, bits & 4 != 0];
    let n_out = r.u64()? as usize;
    let params = r.f64s()?;
    TensorModel::from_parts(core, ranks, linear, n_out, params)
        .ok_or_else(|| "tensor model arrays do not match its ranks".into())
}

/// One member of `kind` (7 per-joint models, or one shared-basis model).
fn read_one(kind: ModelKind, r: &mut Reader) -> Result<Box<dyn Learned>, String> {
    if kind == ModelKind::TuckerShared {
        return Ok(Box::new(get_tensor(r)?));
    }
    let n = r.u64()? as usize;
    if n != NJ {
        return Err(format!("{n} per-joint models, expected {NJ}"));
    }
    let ms = (0..NJ).map(|_| get_tensor(r)).collect::<Result<Vec<_>, _>>()?;
    if ms.iter().any(|m| m.n_out != 1) {
        return Err("per-joint models must have one output".into());
    }
    Ok(Box::new(PerJoint(ms)))
}

/// The validation nMSE of a tensor model ([`FitData::validation_nmse`]).
pub(crate) fn validation_nmse(inner: &dyn Learned, data: &FitData) -> f64 {
    let mut z = vec![0.0; data.nv() * NJ];
    inner.predict_rows(&data.xv, &mut z);
    data.validation_nmse(&z)
}

type Tried = (f64, TensorParams, Box<dyn Learned>);

/// What the search keeps: the picked candidate's parameters, the members to
/// average (best first) and the record of every candidate.
type Search = (TensorParams, Vec<Box<dyn Learned>>, Selection);

/// Picks ranks and core penalty of an `auto` tensor model on the validation rows:
/// at the smallest rank of [`TensorParams::auto_ranks`] every penalty of
/// [`AUTO_CORE_L2`] (or the given `core_l2`) is tried; with the best one the
/// rank then grows along the list until the validation nMSE stops improving.
/// Every candidate is fitted with the same seed; the best fitted model is kept
/// (no refit), followed by the next `blend` − 1 candidates in order of their
/// validation nMSE. At most 2 + (ranks − 1) fits.
fn auto_fit(kind: ModelKind, p: &TensorParams, cx: &Ctx) -> Result<Search, FitError> {
    let ranks = p.auto_ranks(kind);
    let l2s: Vec<f64> = p.core_l2.map(|l| vec![l]).unwrap_or_else(|| AUTO_CORE_L2.to_vec());
    let mut tried: Vec<Candidate> = Vec::new();
    let mut fitted: Vec<Tried> = Vec::new();
    let try_one = |cand: TensorParams, tried: &mut Vec<Candidate>, fitted: &mut Vec<Tried>| {
        let t0 = std::time::Instant::now();
        let inner = fit_tensor(kind, &cand, cx)?;
        let val = validation_nmse(&*inner, cx.data);
        tried.push(Candidate { label: cand.describe(kind), val_nmse: val, fit_s: t0.elapsed().as_secs_f64() });
        let better = fitted.iter().all(|f| val < f.0);
        fitted.push((val, cand, inner));
        Ok::<bool, FitError>(better)
    };
    for &l in &l2s {
        try_one(p.with(kind, ranks[0], l), &mut tried, &mut fitted)?;
    }
    let l2 = fitted.iter().min_by(|a, b| a.0.total_cmp(&b.0)).map(|b| b.1.core_l2(kind)).expect("one candidate");
    for &r in &ranks[1..] {
        if !try_one(p.with(kind, r, l2), &mut tried, &mut fitted)? {
            break;
        }
    }
    // best first (a stable sort: ties keep the order they were tried in)
    let mut order: Vec<usize> = (0..fitted.len()).collect();
    order.sort_by(|&a, &b| fitted[a].0.total_cmp(&fitted[b].0));
    let picked = order[0];
    let blend = p.blend.min(fitted.len());
    let mut cand = fitted[picked].1.clone();
    cand.blend = blend;
    let mut slots: Vec<Option<Box<dyn Learned>>> = fitted.into_iter().map(|f| Some(f.2)).collect();
    let members = order[..blend].iter().map(|&i| slots[i].take().expect("each once")).collect();
    Ok((cand, members, Selection { candidates: tried, picked, averaged: order[..blend].to_vec() }))
}

/// Seed of ensemble member `e` (member 0 is the model's own seed).
pub fn member_seed(seed: u64, e: usize) -> u64 {
    seed.wrapping_add(7919 * e as u64)
}

/// `first`, then with `ensemble` K > 1 members 1..K fitted with their own seeds.
fn seed_members(
    kind: ModelKind,
    p: &TensorParams,
    first: Box<dyn Learned>,
    cx: &Ctx,
) -> Result<Vec<Box<dyn Learned>>, FitError> {
    let mut members = vec![first];
    for e in 1..p.ensemble {
        members.push(fit_tensor(kind, p, &Ctx { seed: member_seed(cx.seed, e), ..*cx })?);
    }
    Ok(members)
}

/// What every tensor fit of one model shares.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    data: &'a FitData,
    seed: u64,
    threads: usize,
    progress: Option<ProgressFn<'a>>,
}

/// The joint indices, as output lists of the tensor fits.
const JOINTS: [usize; NJ] = [0, 1, 2, 3, 4, 5, 6];

/// Fits one tensor model kind with fixed ranks and penalty.
fn fit_tensor(kind: ModelKind, p: &TensorParams, cx: &Ctx) -> Result<Box<dyn Learned>, FitError> {
    let Ctx { data, seed, threads, progress } = *cx;
    let ranks = p.mode_ranks(kind);
    let core = if kind == ModelKind::Parafac { Core::Parafac } else { Core::Tucker };
    if data.n() < ranks.iter().copied().max().unwrap_or(1) {
        return Err(FitError::Data {
            model: kind.name(),
            msg: format!("{} training rows are fewer than the rank {:?}", data.n(), ranks),
        });
    }
    let centres = super::mode_centres(&data.x, ranks, p.kernels, p.kmeans_iterations, seed)
        .map_err(|msg| FitError::Data { model: kind.name(), msg })?;
    let (linear, core_l2) = (p.linear_terms(kind), p.core_l2(kind));
    let centres = &centres;
    let task = |outputs: &'static [usize], seed: u64| TensorTask {
        core,
        params: p,
        ranks,
        linear,
        core_l2,
        outputs,
        centres,
        seed,
        model_name: kind.name(),
    };
    Ok(if kind == ModelKind::TuckerShared {
        Box::new(super::fit(&task(&JOINTS, seed), data, progress)?)
    } else {
        let models = parallel_map(NJ, threads, &|j| {
            super::fit(&task(&JOINTS[j..j + 1], seed.wrapping_add(1 + j as u64)), data, progress)
        });
        Box::new(PerJoint(models.into_iter().collect::<Result<Vec<_>, _>>()?))
    })
}
