//! Stage 3, learning (never sees MuJoCo; depends on `data` types only):
//! Learned inverse-dynamics models (linfa style: params → check → fit →
//! fitted model with `predict_to`). Every fitted model takes raw inputs
//! (q, qd, qdd; 21 values) and returns raw torques (7 values); the
//! standardisation fitted on the training rows travels inside the model.

pub mod adam;
pub mod cache;
pub mod cholesky;
/// The hash of the code that fits (shared with build.rs).
pub mod code_id;
pub mod file;
pub mod gp;
mod gp_hyper;
pub mod gp_kernels;
pub mod gp_select;
pub mod id;
pub mod kernel_shape;
pub mod kind;
pub mod kmeans;
pub mod libsvm;
pub mod linalg;
pub mod linear;
pub mod model;
pub mod onnx;
pub mod onnx_graph;
pub mod onnx_ml;
pub mod params;
pub mod rbf;
pub mod registry;
pub mod svr;
mod svr_tick;
pub mod tensor;
pub mod window;

use crate::data::NJ;
use crate::data::{Dataset, NIN};

pub use model::{FittedModel, ModelKind};

/// What a model with memory (a recurrent network's state) carries through
/// one rollout or one episode: made fresh at its start by
/// [`Predictor::memory`], advanced by [`Predictor::predict_step`]. Its
/// content is the model's own.
pub struct Memory(pub Box<dyn std::any::Any + Send>);

/// What a controller's feedforward needs of a learned model, fitted here or
/// loaded from a file: raw inputs (q, qd, qdd) → raw torques, once per tick.
pub trait Predictor: Send + Sync {
    /// Torques (N m) for one input row, written into `y`; non-finite values
    /// when the model fails (the closed loop then reports it as diverged).
    /// A model with memory answers from its fresh state.
    fn predict_to(&self, x: &[f64; NIN], y: &mut [f64; NJ]);

    /// A fresh memory for a model that has one (None: a static model, the default).
    fn memory(&self) -> Option<Memory> {
        None
    }

    /// One tick of a rollout: the torques for `x` from the memory `mem`,
    /// which then takes the model's next state when `advance` (at the rate of
    /// the rows it learned from; in between it is read and kept). A static
    /// model ignores both.
    fn predict_step(&self, x: &[f64; NIN], mem: &mut Option<Memory>, advance: bool, y: &mut [f64; NJ]) {
        let _ = (mem, advance);
        self.predict_to(x, y)
    }

    /// The window of rows a window model sees (None: one row, the default).
    fn window(&self) -> Option<onnx::Window> {
        None
    }

    /// Whether it takes the residual base's torque as an input
    /// (`base_feature`; false, the default: it is not given one).
    fn takes_base(&self) -> bool {
        false
    }

    /// Torques for one input row and the residual base's torque at it;
    /// a model that does not take the base ignores it.
    fn predict_with_base(&self, x: &[f64; NIN], tau_base: &[f64; NJ], y: &mut [f64; NJ]) {
        let _ = tau_base;
        self.predict_to(x, y)
    }

    /// Torques for one raw sample: the window's rows, oldest first (W × 21
    /// values; 21 for a model of one row).
    fn predict_sample(&self, sample: &[f64], y: &mut [f64; NJ]) {
        let x: &[f64; NIN] = sample[..NIN].try_into().expect("21 inputs");
        self.predict_to(x, y)
    }
}

impl Predictor for FittedModel {
    #[inline]
    fn predict_to(&self, x: &[f64; NIN], y: &mut [f64; NJ]) {
        FittedModel::predict_to(self, x, y)
    }

    fn window(&self) -> Option<onnx::Window> {
        self.inner.window()
    }

    fn takes_base(&self) -> bool {
        FittedModel::takes_base(self)
    }

    #[inline]
    fn predict_with_base(&self, x: &[f64; NIN], tau_base: &[f64; NJ], y: &mut [f64; NJ]) {
        FittedModel::predict_with_base(self, x, tau_base, y)
    }

    #[inline]
    fn predict_sample(&self, sample: &[f64], y: &mut [f64; NJ]) {
        FittedModel::predict_sample(self, sample, y)
    }
}

impl Predictor for onnx::OnnxModel {
    fn predict_to(&self, x: &[f64; NIN], y: &mut [f64; NJ]) {
        if self.try_predict(x, y).is_err() {
            *y = [f64::NAN; NJ];
        }
    }

    fn memory(&self) -> Option<Memory> {
        self.fresh_state().map(|s| Memory(Box::new(s)))
    }

    fn window(&self) -> Option<onnx::Window> {
        onnx::OnnxModel::window(self)
    }

    fn predict_sample(&self, sample: &[f64], y: &mut [f64; NJ]) {
        if self.try_predict_sample(sample, y).is_err() {
            *y = [f64::NAN; NJ];
        }
    }

    fn predict_step(&self, x: &[f64; NIN], mem: &mut Option<Memory>, advance: bool, y: &mut [f64; NJ]) {
        let ok = match mem.as_mut().and_then(|m| m.0.downcast_mut::<onnx::RecurrentState>()) {
            Some(s) => self.try_step(x, s, advance, y).is_ok(),
            None => self.try_predict(x, y).is_ok(),
        };
        if !ok {
            *y = [f64::NAN; NJ];
        }
    }
}
pub use params::ModelParams;

/// Errors while checking parameters or fitting.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{model}: parameter `{key}`: {msg}")]
    Param { model: &'static str, key: &'static str, msg: String },
    #[error("{model}: training diverged (non-finite loss at epoch {epoch}); lower the learning rate")]
    NonFinite { model: &'static str, epoch: usize },
    #[error("{model}: {msg}")]
    Data { model: &'static str, msg: String },
    #[error("{model}: libsvm: {msg}")]
    Svm { model: &'static str, msg: String },
}

/// Per-column mean and standard deviation, fitted on training rows.
#[derive(Clone, Debug, PartialEq)]
pub struct Standardizer {
    pub x_mean: [f64; NIN],
    pub x_std: [f64; NIN],
    pub y_mean: [f64; NJ],
    pub y_std: [f64; NJ],
}

impl Standardizer {
    /// No scaling: means 0, standard deviations 1 (exact: x − 0 and z·1 + 0 are x and z).
    pub fn identity() -> Standardizer {
        Standardizer { x_mean: [0.0; NIN], x_std: [1.0; NIN], y_mean: [0.0; NJ], y_std: [1.0; NJ] }
    }

    /// Fits on `rows` of `ds`. Constant columns get std 1.
    pub fn fit(ds: &Dataset, rows: &[usize]) -> Standardizer {
        let n = rows.len().max(1) as f64;
        let mut s = Standardizer { x_mean: [0.0; NIN], x_std: [0.0; NIN], y_mean: [0.0; NJ], y_std: [0.0; NJ] };
        for &i in rows {
            for (m, v) in s.x_mean.iter_mut().zip(ds.input(i)) {
                *m += v / n;
            }
            for (m, v) in s.y_mean.iter_mut().zip(ds.target(i)) {
                *m += v / n;
            }
        }
        for &i in rows {
            for (k, v) in ds.input(i).iter().enumerate() {
                s.x_std[k] += (v - s.x_mean[k]).powi(2) / n;
            }
            for (k, v) in ds.target(i).iter().enumerate() {
                s.y_std[k] += (v - s.y_mean[k]).powi(2) / n;
            }
        }
        let fix = |v: &mut f64| *v = if *v > 1e-24 { v.sqrt() } else { 1.0 };
        s.x_std.iter_mut().for_each(fix);
        s.y_std.iter_mut().for_each(fix);
        s
    }

    #[inline]
    pub fn x_to(&self, x: &[f64], out: &mut [f64]) {
        for k in 0..NIN {
            out[k] = (x[k] - self.x_mean[k]) / self.x_std[k];
        }
    }
    #[inline]
    pub fn y_from(&self, z: &[f64], out: &mut [f64]) {
        for j in 0..NJ {
            out[j] = z[j] * self.y_std[j] + self.y_mean[j];
        }
    }

    pub fn to_vec(&self) -> Vec<f64> {
        [&self.x_mean[..], &self.x_std, &self.y_mean, &self.y_std].concat()
    }
    pub fn from_slice(v: &[f64]) -> Option<Standardizer> {
        if v.len() != 2 * NIN + 2 * NJ || v.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let mut s = Standardizer { x_mean: [0.0; NIN], x_std: [0.0; NIN], y_mean: [0.0; NJ], y_std: [0.0; NJ] };
        s.x_mean.copy_from_slice(&v[..NIN]);
        s.x_std.copy_from_slice(&v[NIN..2 * NIN]);
        s.y_mean.copy_from_slice(&v[2 * NIN..2 * NIN + NJ]);
        s.y_std.copy_from_slice(&v[2 * NIN + NJ..]);
        if s.x_std.iter().chain(&s.y_std).any(|&x| x <= 0.0) {
            return None;
        }
        Some(s)
    }
}

/// The mean and standard deviation of the residual base's torque on the
/// training rows: how a model that takes the base torque as an input
/// (`base_feature`) sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseScale {
    pub mean: [f64; NJ],
    pub std: [f64; NJ],
}

impl BaseScale {
    /// Fits on `rows` of `base` (7 per row). Constant columns get std 1.
    pub fn fit(base: &[f64], rows: &[usize]) -> BaseScale {
        let n = rows.len().max(1) as f64;
        let mut s = BaseScale { mean: [0.0; NJ], std: [0.0; NJ] };
        for &i in rows {
            for j in 0..NJ {
                s.mean[j] += base[i * NJ + j] / n;
            }
        }
        for &i in rows {
            for j in 0..NJ {
                s.std[j] += (base[i * NJ + j] - s.mean[j]).powi(2) / n;
            }
        }
        s.std.iter_mut().for_each(|v| *v = if *v > 1e-24 { v.sqrt() } else { 1.0 });
        s
    }
    #[inline]
    pub fn to(&self, b: &[f64], out: &mut [f64]) {
        for j in 0..NJ {
            out[j] = (b[j] - self.mean[j]) / self.std[j];
        }
    }
    pub fn to_vec(&self) -> Vec<f64> {
        [&self.mean[..], &self.std].concat()
    }
    /// From [`BaseScale::to_vec`]'s 14 values (None: wrong length, non-finite or a std ≤ 0).
    pub fn from_slice(v: &[f64]) -> Option<BaseScale> {
        if v.len() != 2 * NJ || v.iter().any(|x| !x.is_finite()) || v[NJ..].iter().any(|&x| x <= 0.0) {
            return None;
        }
        Some(BaseScale { mean: v[..NJ].try_into().ok()?, std: v[NJ..].try_into().ok()? })
    }
}

/// Standardised training and validation matrices, shared by every model of a split.
#[derive(Clone, Debug)]
pub struct FitData {
    pub std: Standardizer,
    /// n × 21 standardised inputs.
    pub x: Vec<f64>,
    /// n × 7 standardised targets.
    pub y: Vec<f64>,
    pub xv: Vec<f64>,
    pub yv: Vec<f64>,
    /// The run (a stretch of consecutive rows of one episode, in time order)
    /// of each training and validation row: what a window model takes its
    /// windows within.
    pub run: Vec<u32>,
    pub runv: Vec<u32>,
    /// With [`FitData::with_base`]: the residual base's torque on the
    /// training and validation rows (n × 7, standardised by `base`), for a
    /// kind whose `base_feature` is on; empty otherwise.
    pub xb: Vec<f64>,
    pub xbv: Vec<f64>,
    pub base: Option<BaseScale>,
}

/// The run of each of `rows`: a new one wherever a row does not follow the
/// previous one in `ds` within the same episode.
fn runs(ds: &Dataset, rows: &[usize]) -> Vec<u32> {
    let mut id = 0u32;
    rows.iter()
        .enumerate()
        .map(|(k, &i)| {
            if k > 0 && (i != rows[k - 1] + 1 || ds.episode[i] != ds.episode[rows[k - 1]]) {
                id += 1;
            }
            id
        })
        .collect()
}

impl FitData {
    pub fn new(ds: &Dataset, train: &[usize], val: &[usize]) -> FitData {
        let std = Standardizer::fit(ds, train);
        let pack = |rows: &[usize]| {
            let mut x = vec![0.0; rows.len() * NIN];
            let mut y = vec![0.0; rows.len() * NJ];
            for (k, &i) in rows.iter().enumerate() {
                std.x_to(ds.input(i), &mut x[k * NIN..(k + 1) * NIN]);
                for j in 0..NJ {
                    y[k * NJ + j] = (ds.target(i)[j] - std.y_mean[j]) / std.y_std[j];
                }
            }
            (x, y)
        };
        let (x, y) = pack(train);
        let (xv, yv) = pack(val);
        FitData {
            std,
            x,
            y,
            xv,
            yv,
            run: runs(ds, train),
            runv: runs(ds, val),
            xb: Vec::new(),
            xbv: Vec::new(),
            base: None,
        }
    }

    /// [`FitData::new`] for a residual model's rows, with the base's torque
    /// `base` on every row of `ds` (n × 7) beside them, standardised on the
    /// training rows: what a kind with `base_feature` on also sees.
    pub fn with_base(ds: &Dataset, base: &[f64], train: &[usize], val: &[usize]) -> FitData {
        assert_eq!(base.len(), ds.len() * NJ, "one base torque per row");
        let mut fd = FitData::new(ds, train, val);
        let s = BaseScale::fit(base, train);
        let pack = |rows: &[usize]| {
            let mut b = vec![0.0; rows.len() * NJ];
            for (k, &i) in rows.iter().enumerate() {
                s.to(&base[i * NJ..(i + 1) * NJ], &mut b[k * NJ..(k + 1) * NJ]);
            }
            b
        };
        fd.xb = pack(train);
        fd.xbv = pack(val);
        fd.base = Some(s);
        fd
    }

    /// The training (or validation) rows as a kind with the base feature
    /// sees them: per row the 21 standardised inputs, then (when the data
    /// carry it) the 7 standardised base torques.
    pub fn inputs_with_base(&self, validation: bool) -> Vec<f64> {
        let (x, xb) = if validation { (&self.xv, &self.xbv) } else { (&self.x, &self.xb) };
        let n = x.len() / NIN;
        let mut out = Vec::with_capacity(x.len() + xb.len());
        for i in 0..n {
            out.extend_from_slice(&x[i * NIN..(i + 1) * NIN]);
            if !xb.is_empty() {
                out.extend_from_slice(&xb[i * NJ..(i + 1) * NJ]);
            }
        }
        out
    }
    pub fn n(&self) -> usize {
        self.y.len() / NJ
    }
    pub fn nv(&self) -> usize {
        self.yv.len() / NJ
    }

    /// Each joint's target variance on the validation rows (standardised
    /// units, at least 1e-12): what a kind's validation nMSE divides by.
    pub fn validation_variance(&self) -> [f64; NJ] {
        let nv = self.nv().max(1) as f64;
        std::array::from_fn(|j| {
            let m = (0..self.nv()).map(|i| self.yv[i * NJ + j]).sum::<f64>() / nv;
            ((0..self.nv()).map(|i| (self.yv[i * NJ + j] - m).powi(2)).sum::<f64>() / nv).max(1e-12)
        })
    }

    /// The validation nMSE every kind ranks its candidates and stops by, the
    /// one definition: the mean over joints of each joint's mean squared
    /// error on the validation rows (`mse`, standardised units) in % of that
    /// joint's validation variance ([`Self::validation_variance`]); infinite
    /// without validation rows or where an error is not finite.
    pub fn validation_nmse_of(&self, mse: &[f64; NJ]) -> f64 {
        if self.nv() == 0 {
            return f64::INFINITY;
        }
        let var = self.validation_variance();
        let v = (0..NJ).map(|j| 100.0 * mse[j] / var[j]).sum::<f64>() / NJ as f64;
        if v.is_finite() {
            v
        } else {
            f64::INFINITY
        }
    }

    /// [`Self::validation_nmse_of`] of predictions on the validation rows
    /// (`pred`, row-major like `yv`).
    pub fn validation_nmse(&self, pred: &[f64]) -> f64 {
        let nv = self.nv();
        let mse: [f64; NJ] = std::array::from_fn(|j| {
            (0..nv).map(|i| (pred[i * NJ + j] - self.yv[i * NJ + j]).powi(2)).sum::<f64>() / nv.max(1) as f64
        });
        self.validation_nmse_of(&mse)
    }
}

/// Training progress: (model, joint or None for all, epoch, train loss, validation nMSE %).
pub type ProgressFn<'a> = &'a (dyn Fn(&Progress) + Sync);

#[derive(Clone, Debug)]
pub struct Progress {
    pub model: &'static str,
    pub joint: Option<usize>,
    pub epoch: usize,
    pub max_epochs: usize,
    pub loss: f64,
    pub val_nmse: f64,
}

/// Early stopping on the validation error: keeps the best parameters seen.
pub struct EarlyStop {
    best: Vec<f64>,
    best_val: f64,
    since: usize,
    patience: usize,
}

impl EarlyStop {
    pub fn new(params: &[f64], patience: usize) -> EarlyStop {
        EarlyStop { best: params.to_vec(), best_val: f64::INFINITY, since: 0, patience }
    }
    /// Records the validation error of `params`; true when training should stop.
    pub fn update(&mut self, val: f64, params: &[f64]) -> bool {
        if val < self.best_val {
            self.best_val = val;
            self.best.copy_from_slice(params);
            self.since = 0;
        } else {
            self.since += 1;
        }
        self.since >= self.patience
    }
    /// Continues from the best parameters (written into `params`) with a fresh patience.
    pub fn restart(&mut self, params: &mut [f64]) {
        params.copy_from_slice(&self.best);
        self.since = 0;
    }
    /// The best parameters.
    pub fn into_best(self) -> Vec<f64> {
        self.best
    }
}

/// Mean squared difference of two equally long slices.
pub fn mse(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / a.len().max(1) as f64
}

/// Runs `f(j)` for j in 0..n on up to `threads` threads; results in index order.
pub fn parallel_map<T: Send>(n: usize, threads: usize, f: &(dyn Fn(usize) -> T + Sync)) -> Vec<T> {
    let threads = threads.clamp(1, n.max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    let slots = std::sync::Mutex::new(&mut out);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let j = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                if j >= n {
                    break;
                }
                let r = f(j);
                slots.lock().unwrap_or_else(|e| e.into_inner())[j] = Some(r);
            });
        }
    });
    out.into_iter().map(|o| o.expect("every index computed")).collect()
}

/// Number of worker threads: all cores.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}
