//! A fitted model of any kind: the kind's learned part behind
//! [`Learned`](super::kind::Learned), the standardisation fitted on the
//! training rows, allocation-free `predict_to` and batch prediction.

pub use super::kind::{Candidate, ModelKind, Selection};
use super::kind::{Learned, Writer};
use super::params::ModelParams;
use super::window::MAX_WIDTH;
use super::{BaseScale, FitData, FitError, ProgressFn, Standardizer};
use crate::data::NJ;
use crate::data::{Dataset, NIN};

/// A fitted model: raw inputs (q, qd, qdd) → raw torques.
#[derive(Clone, Debug)]
pub struct FittedModel {
    pub kind: ModelKind,
    pub params: ModelParams,
    pub seed: u64,
    pub std: Standardizer,
    /// The kind's learned part, in standardised units.
    pub inner: Box<dyn Learned>,
    /// How rank and penalty were chosen when they were `auto` (not stored in model files;
    /// the chosen values are, in `params`).
    pub selection: Option<Selection>,
    /// A model that takes the residual base's torque as an input
    /// (`base_feature`): that torque's standardisation on the training rows.
    pub base: Option<BaseScale>,
}

impl PartialEq for FittedModel {
    /// Equal kinds, parameters, seeds, standardisations and selections, and
    /// learned arrays that write the same bytes.
    fn eq(&self, o: &Self) -> bool {
        self.kind == o.kind
            && self.params == o.params
            && self.seed == o.seed
            && self.std == o.std
            && self.selection == o.selection
            && self.base == o.base
            && learned_bytes(&*self.inner) == learned_bytes(&*o.inner)
    }
}

/// The model-file bytes of a learned part (to compare two).
pub fn learned_bytes(l: &dyn Learned) -> Vec<u8> {
    let mut w = Writer::default();
    l.write(&mut w);
    w.0
}

impl FittedModel {
    /// A model that learned nothing: it predicts the torque `c` for every
    /// input — zero or the training mean in a control run (`harness run
    /// --null-models`) — labelled with `kind` and `params` so it stands in
    /// for that kind everywhere a fitted one goes.
    pub fn constant(kind: ModelKind, params: ModelParams, c: [f64; NJ]) -> FittedModel {
        FittedModel {
            kind,
            params,
            seed: 0,
            std: Standardizer::identity(),
            inner: Box::new(super::linear::Linear { w: vec![0.0; NIN * NJ], b: c }),
            selection: None,
            base: None,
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
        let kind = params.kind();
        let f = kind.spec().fit(params, data, seed, params.threads(), progress)?;
        let base = if f.inner.takes_base() { data.base } else { None };
        if f.inner.takes_base() && base.is_none() {
            return Err(FitError::Data {
                model: kind.name(),
                msg: "fitted on the base torque, which the rows lack".into(),
            });
        }
        Ok(FittedModel {
            kind,
            params: f.params,
            seed,
            std: data.std.clone(),
            inner: f.inner,
            selection: f.selection,
            base,
        })
    }

    /// The hyperparameters picked by validation, e.g. "R 10·10·10, λ 1e-3" (None if fixed).
    pub fn picked(&self) -> Option<String> {
        let sel = self.selection.as_ref()?;
        Some(self.kind.spec().picked(&self.params, sel))
    }

    /// Whether it takes the residual base's torque as an input
    /// (`base_feature`): then only [`FittedModel::predict_with_base`] and
    /// [`FittedModel::predict_dataset_with_base`] answer, everything else
    /// returns NaN.
    pub fn takes_base(&self) -> bool {
        self.base.is_some()
    }

    /// Torques for one input row and the residual base's torque `tau_base`
    /// at it (a model with `base_feature`; any other ignores it). Allocates nothing.
    #[inline]
    pub fn predict_with_base(&self, x: &[f64; NIN], tau_base: &[f64; NJ], y: &mut [f64; NJ]) {
        let Some(b) = &self.base else { return self.predict_to(x, y) };
        let mut xs = [0.0; NIN + NJ];
        self.std.x_to(x, &mut xs[..NIN]);
        b.to(tau_base, &mut xs[NIN..]);
        let mut z = [0.0; NJ];
        self.inner.predict_row(&xs, &mut z);
        self.std.y_from(&z, y);
    }

    /// Torques (N m) for one input row (q, qd, qdd), written into `y`.
    /// Allocates nothing. A window model sees that row at every row of its
    /// window (a reference that stands still). NaN for a model that needs
    /// the base torque ([`FittedModel::predict_with_base`]).
    #[inline]
    pub fn predict_to(&self, x: &[f64; NIN], y: &mut [f64; NJ]) {
        if self.base.is_some() {
            *y = [f64::NAN; NJ];
            return;
        }
        let mut xs = [0.0; NIN];
        self.std.x_to(x, &mut xs);
        let mut z = [0.0; NJ];
        match self.inner.window() {
            None => self.inner.predict_row(&xs, &mut z),
            Some(w) => {
                let mut buf = [0.0; MAX_WIDTH * NIN];
                let n = w.width() * NIN;
                for r in buf[..n].chunks_exact_mut(NIN) {
                    r.copy_from_slice(&xs);
                }
                self.inner.predict_row(&buf[..n], &mut z);
            }
        }
        self.std.y_from(&z, y);
    }

    /// Torques for one raw sample: the window's rows, oldest first (W × 21
    /// values; 21 for a model of one row). Allocates nothing.
    #[inline]
    pub fn predict_sample(&self, sample: &[f64], y: &mut [f64; NJ]) {
        if self.base.is_some() {
            *y = [f64::NAN; NJ];
            return;
        }
        let mut buf = [0.0; MAX_WIDTH * NIN];
        let n = sample.len().min(buf.len());
        for (r, x) in buf[..n].chunks_exact_mut(NIN).zip(sample.chunks_exact(NIN)) {
            self.std.x_to(x, r);
        }
        let mut z = [0.0; NJ];
        self.inner.predict_row(&buf[..n], &mut z);
        self.std.y_from(&z, y);
    }

    /// Torques for every row of `ds` (n × 7, row-major), using batched paths
    /// where they exist. A window model takes its windows within each
    /// episode of `ds` (rows in time order), the rows beyond an episode's
    /// ends repeating its first or last row.
    pub fn predict_dataset(&self, ds: &Dataset) -> Vec<f64> {
        self.predict_dataset_with_base(ds, None)
    }

    /// [`FittedModel::predict_dataset`] with the residual base's torque on
    /// every row of `ds` (n × 7), which a model with `base_feature` takes as
    /// an input (others ignore it); without it such a model returns NaN.
    pub fn predict_dataset_with_base(&self, ds: &Dataset, base: Option<&[f64]>) -> Vec<f64> {
        let n = ds.len();
        let xs = match (self.inner.window(), &self.base) {
            (_, Some(s)) => {
                let Some(base) = base.filter(|b| b.len() == n * NJ) else { return vec![f64::NAN; n * NJ] };
                let w = NIN + NJ;
                let mut xs = vec![0.0; n * w];
                for i in 0..n {
                    self.std.x_to(ds.input(i), &mut xs[i * w..i * w + NIN]);
                    s.to(&base[i * NJ..(i + 1) * NJ], &mut xs[i * w + NIN..(i + 1) * w]);
                }
                xs
            }
            (None, None) => {
                let mut xs = vec![0.0; n * NIN];
                for i in 0..n {
                    self.std.x_to(ds.input(i), &mut xs[i * NIN..(i + 1) * NIN]);
                }
                xs
            }
            (Some(w), None) => {
                let mut xs = Vec::with_capacity(n * w.width() * NIN);
                let mut r = [0.0; NIN];
                // a built-in window holds the desired state alone (its kind's check, also on a file's)
                let desired = super::onnx::Window::desired(w.past, w.preview, w.stride);
                let samples = super::onnx::window_samples(ds, &desired).expect("a desired window needs no history");
                for sample in samples {
                    for x in sample.chunks_exact(NIN) {
                        self.std.x_to(x, &mut r);
                        xs.extend_from_slice(&r);
                    }
                }
                xs
            }
        };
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
        self.inner.n_params()
    }
}
