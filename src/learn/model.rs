//! The fitted models behind one type: fit dispatch, allocation-free
//! `predict_to`, and batch prediction.

use serde::{Deserialize, Serialize};

use super::linear::Linear;
use super::params::ModelParams;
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
    Tucker,
    Parafac,
    TuckerShared,
    TuckerAffine,
}

impl ModelKind {
    pub const ALL: [ModelKind; 7] = [
        ModelKind::Linear,
        ModelKind::Rbf,
        ModelKind::Svr,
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
    /// One tensor model per joint (the paper's setup).
    PerJoint(Vec<TensorModel>),
    /// One tensor model with 7 outputs sharing the kernels.
    Shared(TensorModel),
}

/// A fitted model: raw inputs (q, qd, qdd) → raw torques.
#[derive(Clone, Debug, PartialEq)]
pub struct FittedModel {
    pub kind: ModelKind,
    pub params: ModelParams,
    pub seed: u64,
    pub std: Standardizer,
    pub inner: Inner,
}

impl FittedModel {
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
            ModelParams::Tensor(kind, p) => {
                let ranks = p.mode_ranks(*kind);
                let core = if *kind == ModelKind::Parafac { Core::Parafac } else { Core::Tucker };
                if data.n() < ranks.iter().copied().max().unwrap_or(1) {
                    return Err(FitError::Data {
                        model: kind.name(),
                        msg: format!("{} training rows are fewer than the rank {:?}", data.n(), ranks),
                    });
                }
                let centres = tensor::mode_centres(&data.x, ranks, p.kmeans_iterations, seed)
                    .map_err(|msg| FitError::Data { model: kind.name(), msg })?;
                fn task<'a>(
                    kind: ModelKind,
                    core: Core,
                    p: &'a super::params::TensorParams,
                    centres: &'a [Vec<f64>; 3],
                    outputs: &'a [usize],
                    seed: u64,
                ) -> TensorTask<'a> {
                    TensorTask {
                        core,
                        params: p,
                        ranks: p.mode_ranks(kind),
                        linear: p.linear_terms(kind),
                        core_l2: p.core_l2(kind),
                        outputs,
                        centres,
                        seed,
                        model_name: kind.name(),
                    }
                }
                if *kind == ModelKind::TuckerShared {
                    let all: Vec<usize> = (0..NJ).collect();
                    Inner::Shared(tensor::fit(&task(*kind, core, p, &centres, &all, seed), data, progress)?)
                } else {
                    let models = parallel_map(NJ, threads, &|j| {
                        let out = [j];
                        tensor::fit(
                            &task(*kind, core, p, &centres, &out, seed.wrapping_add(1 + j as u64)),
                            data,
                            progress,
                        )
                    });
                    Inner::PerJoint(models.into_iter().collect::<Result<Vec<_>, _>>()?)
                }
            }
        };
        Ok(FittedModel { kind: params.kind(), params: params.clone(), seed, std: data.std.clone(), inner })
    }

    /// Standardised outputs for one standardised row.
    #[inline]
    fn predict_std(&self, xs: &[f64], z: &mut [f64; NJ]) {
        match &self.inner {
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
        }
    }

    /// Torques (N m) for one input row (q, qd, qdd), written into `y`. Allocates nothing.
    #[inline]
    pub fn predict_to(&self, x: &[f64; NIN], y: &mut [f64; NJ]) {
        let mut xs = [0.0; NIN];
        self.std.x_to(x, &mut xs);
        let mut z = [0.0; NJ];
        self.predict_std(&xs, &mut z);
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
        match &self.inner {
            Inner::Rbf(m) => m.predict_rows(&xs, &mut z),
            Inner::Shared(m) => m.predict_rows(&xs, &mut z),
            Inner::PerJoint(ms) => {
                let mut col = vec![0.0; n];
                for (j, m) in ms.iter().enumerate() {
                    m.predict_rows(&xs, &mut col);
                    for i in 0..n {
                        z[i * NJ + j] = col[i];
                    }
                }
            }
            _ => {
                let mut zr = [0.0; NJ];
                for i in 0..n {
                    self.predict_std(&xs[i * NIN..(i + 1) * NIN], &mut zr);
                    z[i * NJ..(i + 1) * NJ].copy_from_slice(&zr);
                }
            }
        }
        let mut out = vec![0.0; n * NJ];
        for i in 0..n {
            self.std.y_from(&z[i * NJ..(i + 1) * NJ], &mut out[i * NJ..(i + 1) * NJ]);
        }
        out
    }

    /// Number of learned parameters.
    pub fn n_params(&self) -> usize {
        match &self.inner {
            Inner::Linear(m) => m.w.len() + NJ,
            Inner::Rbf(m) => m.params.len(),
            Inner::Svr(ms) => ms.iter().map(|m| m.coef.len() * (m.dim + 1) + 1).sum(),
            Inner::PerJoint(ms) => ms.iter().map(|m| m.params.len()).sum(),
            Inner::Shared(m) => m.params.len(),
        }
    }
}
