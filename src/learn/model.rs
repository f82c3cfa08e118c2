//! The fitted models behind one type: fit dispatch, allocation-free
//! `predict_to`, and batch prediction.

use serde::{Deserialize, Serialize};

use super::linear::Linear;
use super::params::{ModelParams, TensorParams, AUTO_CORE_L2};
use super::rbf::Rbf;
use super::tensor::{self, Core, TensorModel, TensorTask};
use super::{parallel_map, FitData, FitError, ProgressFn, Standardizer};
use crate::data::NJ;
use crate::data::{Dataset, NIN};
use crate::learn::libsvm::TrainedSvr;

/// The model kinds, in the order of the paper's table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    Linear,
    Rbf,
    Svr,
    Gp,
    Tucker,
    Parafac,
    TuckerShared,
    TuckerAffine,
}

impl ModelKind {
    pub const ALL: [ModelKind; 8] = [
        ModelKind::Linear,
        ModelKind::Rbf,
        ModelKind::Svr,
        ModelKind::Gp,
        ModelKind::Tucker,
        ModelKind::Parafac,
        ModelKind::TuckerShared,
        ModelKind::TuckerAffine,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Linear => "linear",
            ModelKind::Rbf => "rbf",
            ModelKind::Svr => "svr",
            ModelKind::Gp => "gp",
            ModelKind::Tucker => "tucker",
            ModelKind::Parafac => "parafac",
            ModelKind::TuckerShared => "tucker_shared",
            ModelKind::TuckerAffine => "tucker_affine",
        }
    }

    /// Human-readable label for tables.
    pub fn label(self) -> &'static str {
        match self {
            ModelKind::Linear => "Linear regression",
            ModelKind::Rbf => "RBF network",
            ModelKind::Svr => "SVR (Gaussian kernel)",
            ModelKind::Gp => "GP (exact, ARD squared exp.)",
            ModelKind::Tucker => "Functional Tucker",
            ModelKind::Parafac => "Functional PARAFAC",
            ModelKind::TuckerShared => "Functional Tucker, shared basis",
            ModelKind::TuckerAffine => "Functional Tucker, affine qdd + L2",
        }
    }

    pub fn parse(s: &str) -> Option<ModelKind> {
        ModelKind::ALL.into_iter().find(|k| k.name() == s)
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The learned part of a fitted model (all in standardised units).
#[derive(Clone, Debug, PartialEq)]
pub enum Inner {
    Linear(Linear),
    Rbf(Rbf),
    /// One SVR per joint.
    Svr(Vec<TrainedSvr>),
    /// One exact GP per joint over shared stored inputs.
    Gp(super::gp::Gp),
    /// One tensor model per joint (the paper's setup).
    PerJoint(Vec<TensorModel>),
    /// One tensor model with 7 outputs sharing the kernels.
    Shared(TensorModel),
    /// The average of tensor models fitted with different seeds (`ensemble` > 1).
    Ensemble(Vec<Inner>),
}

impl Inner {
    /// Standardised outputs for one standardised row (no allocation).
    #[inline]
    pub fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        match self {
            Inner::Linear(m) => m.predict_row(xs, z),
            Inner::Rbf(m) => m.predict_row(xs, z),
            Inner::Svr(ms) => {
                for (j, m) in ms.iter().enumerate() {
                    z[j] = m.predict(xs);
                }
            }
            Inner::PerJoint(ms) => {
                for (j, m) in ms.iter().enumerate() {
                    m.predict_row(xs, &mut z[j..j + 1]);
                }
            }
            Inner::Shared(m) => m.predict_row(xs, z),
            Inner::Gp(m) => m.predict_row(xs, z),
            Inner::Ensemble(ms) => {
                let mut sum = [0.0; NJ];
                let mut zm = [0.0; NJ];
                for m in ms {
                    m.predict_row(xs, &mut zm);
                    for j in 0..NJ {
                        sum[j] += zm[j];
                    }
                }
                let k = ms.len() as f64;
                for j in 0..NJ {
                    z[j] = sum[j] / k;
                }
            }
        }
    }

    /// Standardised outputs (n × 7) for n standardised rows, batched where a model has a batched path.
    pub fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        let n = xs.len() / NIN;
        match self {
            Inner::Rbf(m) => m.predict_rows(xs, z),
            Inner::Shared(m) => m.predict_rows(xs, z),
            Inner::PerJoint(ms) => {
                let mut col = vec![0.0; n];
                for (j, m) in ms.iter().enumerate() {
                    m.predict_rows(xs, &mut col);
                    for i in 0..n {
                        z[i * NJ + j] = col[i];
                    }
                }
            }
            Inner::Ensemble(ms) => {
                let mut sum = vec![0.0; n * NJ];
                let mut zm = vec![0.0; n * NJ];
                for m in ms {
                    m.predict_rows(xs, &mut zm);
                    sum.iter_mut().zip(&zm).for_each(|(a, b)| *a += b);
                }
                let k = ms.len() as f64;
                z.iter_mut().zip(&sum).for_each(|(a, b)| *a = b / k);
            }
            _ => {
                let mut zr = [0.0; NJ];
                for i in 0..n {
                    self.predict_row(&xs[i * NIN..(i + 1) * NIN], &mut zr);
                    z[i * NJ..(i + 1) * NJ].copy_from_slice(&zr);
                }
            }
        }
    }
}

/// A fitted model: raw inputs (q, qd, qdd) → raw torques.
#[derive(Clone, Debug, PartialEq)]
pub struct FittedModel {
    pub kind: ModelKind,
    pub params: ModelParams,
    pub seed: u64,
    pub std: Standardizer,
    pub inner: Inner,
    /// How rank and penalty were chosen when they were `auto` (not stored in model files;
    /// the chosen values are, in `params`).
    pub selection: Option<Selection>,
}

/// The grid searched for an `auto` tensor model and what each candidate scored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    pub candidates: Vec<Candidate>,
    /// Index of the kept candidate.
    pub picked: usize,
    /// Indices of the candidates averaged into the model (`blend`; the picked one first).
    pub averaged: Vec<usize>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub label: String,
    /// Mean over joints of the nMSE (%) on the early-stopping validation rows
    /// (infinite without validation rows; JSON null, read back as infinite).
    #[serde(deserialize_with = "infinite_if_null")]
    pub val_nmse: f64,
    pub fit_s: f64,
}

fn infinite_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

/// Mean over joints of the validation nMSE in % (targets standardised on the training rows).
fn validation_nmse(inner: &Inner, data: &FitData) -> f64 {
    let nv = data.nv();
    if nv == 0 {
        return f64::INFINITY;
    }
    let mut z = vec![0.0; nv * NJ];
    inner.predict_rows(&data.xv, &mut z);
    100.0 * super::mse(&z, &data.yv)
}

/// Picks ranks and core penalty of an `auto` tensor model on the validation rows:
/// at the smallest rank of [`TensorParams::auto_ranks`] every penalty of
/// [`AUTO_CORE_L2`] (or the given `core_l2`) is tried; with the best one the
/// rank then grows along the list until the validation nMSE stops improving.
/// Every candidate is fitted with the same seed; the best fitted model is kept
/// (no refit), followed by the next `blend` − 1 candidates in order of their
/// validation nMSE. At most 2 + (ranks − 1) fits.
fn auto_fit(kind: ModelKind, p: &TensorParams, cx: &Ctx) -> Result<(TensorParams, Vec<Inner>, Selection), FitError> {
    let ranks = TensorParams::auto_ranks(kind);
    let l2s: Vec<f64> = p.core_l2.map(|l| vec![l]).unwrap_or_else(|| AUTO_CORE_L2.to_vec());
    let mut tried: Vec<Candidate> = Vec::new();
    let mut fitted: Vec<(f64, TensorParams, Inner)> = Vec::new();
    let try_one = |cand: TensorParams, tried: &mut Vec<Candidate>, fitted: &mut Vec<(f64, TensorParams, Inner)>| {
        let t0 = std::time::Instant::now();
        let inner = fit_tensor(kind, &cand, cx)?;
        let val = validation_nmse(&inner, cx.data);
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
    let mut slots: Vec<Option<Inner>> = fitted.into_iter().map(|f| Some(f.2)).collect();
    let members = order[..blend].iter().map(|&i| slots[i].take().expect("each once")).collect();
    Ok((cand, members, Selection { candidates: tried, picked, averaged: order[..blend].to_vec() }))
}

/// Seed of ensemble member `e` (member 0 is the model's own seed).
pub fn member_seed(seed: u64, e: usize) -> u64 {
    seed.wrapping_add(7919 * e as u64)
}

/// `first`, then with `ensemble` K > 1 members 1..K fitted with their own seeds.
fn seed_members(kind: ModelKind, p: &TensorParams, first: Inner, cx: &Ctx) -> Result<Vec<Inner>, FitError> {
    let mut members = vec![first];
    for e in 1..p.ensemble {
        members.push(fit_tensor(kind, p, &Ctx { seed: member_seed(cx.seed, e), ..*cx })?);
    }
    Ok(members)
}

/// The average of `members`, or the one member alone.
fn averaged(mut members: Vec<Inner>) -> Inner {
    if members.len() == 1 {
        members.pop().expect("one member")
    } else {
        Inner::Ensemble(members)
    }
}

/// What every tensor fit of one `FittedModel::fit` shares.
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
fn fit_tensor(kind: ModelKind, p: &TensorParams, cx: &Ctx) -> Result<Inner, FitError> {
    let Ctx { data, seed, threads, progress } = *cx;
    let ranks = p.mode_ranks(kind);
    let core = if kind == ModelKind::Parafac { Core::Parafac } else { Core::Tucker };
    if data.n() < ranks.iter().copied().max().unwrap_or(1) {
        return Err(FitError::Data {
            model: kind.name(),
            msg: format!("{} training rows are fewer than the rank {:?}", data.n(), ranks),
        });
    }
    let centres = tensor::mode_centres(&data.x, ranks, p.kmeans_iterations, seed)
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
        Inner::Shared(tensor::fit(&task(&JOINTS, seed), data, progress)?)
    } else {
        let models = parallel_map(NJ, threads, &|j| {
            tensor::fit(&task(&JOINTS[j..j + 1], seed.wrapping_add(1 + j as u64)), data, progress)
        });
        Inner::PerJoint(models.into_iter().collect::<Result<Vec<_>, _>>()?)
    })
}

impl FittedModel {
    /// A model that learned nothing: it predicts exactly zero torque for
    /// every input (`harness run --null-models`), labelled with `kind` and
    /// `params` so it stands in for that kind everywhere a fitted one goes.
    pub fn null(kind: ModelKind, params: ModelParams) -> FittedModel {
        FittedModel {
            kind,
            params,
            seed: 0,
            std: Standardizer { x_mean: [0.0; NIN], x_std: [1.0; NIN], y_mean: [0.0; NJ], y_std: [1.0; NJ] },
            inner: Inner::Linear(super::linear::Linear { w: vec![0.0; NIN * NJ], b: [0.0; NJ] }),
            selection: None,
        }
    }

    /// Checks the parameters and fits on `data` (training + validation rows).
    pub fn fit(
        params: &ModelParams,
        data: &FitData,
        seed: u64,
        progress: Option<ProgressFn>,
    ) -> Result<FittedModel, FitError> {
        params.check()?;
        let threads = params.threads();
        let inner = match params {
            ModelParams::Linear(p) => Inner::Linear(super::linear::fit(p, data)?),
            ModelParams::Rbf(p) => Inner::Rbf(super::rbf::fit(p, data, seed, progress)?),
            ModelParams::Svr(p) => Inner::Svr(super::svr::fit(p, data, threads)?),
            ModelParams::Gp(p) => Inner::Gp(super::gp::fit(p, data, seed, threads)?),
            ModelParams::Tensor(kind, p) if p.is_auto() => {
                // rank and core penalty by validation (see `auto_fit`), on the first member
                let cx = Ctx { data, seed, threads, progress };
                let (cand, mut blended, sel) = auto_fit(*kind, p, &cx)?;
                // the seeds of the best candidate, then the next blended candidates
                let mut members = seed_members(*kind, &cand, blended.remove(0), &cx)?;
                members.append(&mut blended);
                let inner = averaged(members);
                return Ok(FittedModel {
                    kind: *kind,
                    params: ModelParams::Tensor(*kind, cand),
                    seed,
                    std: data.std.clone(),
                    inner,
                    selection: Some(sel),
                });
            }
            ModelParams::Tensor(kind, p) => {
                if p.blend > 1 {
                    return Err(FitError::Param {
                        model: kind.name(),
                        key: "blend",
                        msg: format!(
                            "blends the best {} candidates of rank = \"auto\"; the ranks here are fixed",
                            p.blend
                        ),
                    });
                }
                let cx = Ctx { data, seed, threads, progress };
                let first = fit_tensor(*kind, p, &cx)?;
                averaged(seed_members(*kind, p, first, &cx)?)
            }
        };
        Ok(FittedModel {
            kind: params.kind(),
            params: params.clone(),
            seed,
            std: data.std.clone(),
            inner,
            selection: None,
        })
    }

    /// The hyperparameters picked by validation, e.g. "R 10·10·10, λ 1e-3" (None if fixed).
    pub fn picked(&self) -> Option<String> {
        let sel = self.selection.as_ref()?;
        let blend = match &self.params {
            ModelParams::Tensor(_, p) if p.blend > 1 => format!(" + next {} averaged", p.blend - 1),
            _ => String::new(),
        };
        Some(format!("{}{blend}", sel.candidates[sel.picked].label))
    }

    /// Torques (N m) for one input row (q, qd, qdd), written into `y`. Allocates nothing.
    #[inline]
    pub fn predict_to(&self, x: &[f64; NIN], y: &mut [f64; NJ]) {
        let mut xs = [0.0; NIN];
        self.std.x_to(x, &mut xs);
        let mut z = [0.0; NJ];
        self.inner.predict_row(&xs, &mut z);
        self.std.y_from(&z, y);
    }

    /// Torques for every row of `ds` (n × 7, row-major), using batched paths where they exist.
    pub fn predict_dataset(&self, ds: &Dataset) -> Vec<f64> {
        let n = ds.len();
        let mut xs = vec![0.0; n * NIN];
        for i in 0..n {
            self.std.x_to(ds.input(i), &mut xs[i * NIN..(i + 1) * NIN]);
        }
        let mut z = vec![0.0; n * NJ];
        self.inner.predict_rows(&xs, &mut z);
        let mut out = vec![0.0; n * NJ];
        for i in 0..n {
            self.std.y_from(&z[i * NJ..(i + 1) * NJ], &mut out[i * NJ..(i + 1) * NJ]);
        }
        out
    }

    /// Number of learned parameters.
    pub fn n_params(&self) -> usize {
        FittedModel::inner_params(&self.inner)
    }

    fn inner_params(inner: &Inner) -> usize {
        match inner {
            Inner::Linear(m) => m.w.len() + NJ,
            Inner::Rbf(m) => m.params.len(),
            Inner::Svr(ms) => ms.iter().map(|m| m.coef.len() * (m.dim + 1) + 1).sum(),
            Inner::PerJoint(ms) => ms.iter().map(|m| m.params.len()).sum(),
            Inner::Shared(m) => m.params.len(),
            Inner::Gp(m) => m.x.len() + m.joints.iter().map(|j| j.alpha.len() + NIN + 2).sum::<usize>(),
            Inner::Ensemble(ms) => ms.iter().map(FittedModel::inner_params).sum(),
        }
    }
}
