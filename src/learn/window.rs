//! `window_ridge`: the built-in model with memory. One ridge regression per
//! joint on a window of rows (the row it is for, `past` rows before it and
//! `preview` rows after it, `stride` rows apart; the loop feeds the desired
//! state there, as it does an external window model):
//!
//! - the 21 standardised inputs of the row itself (every joint, linearly) and a bias;
//! - the joint's own position, velocity and acceleration at every other row of the window;
//! - tanh(qd_j / s) of the joint's own velocity at every row of the window,
//!   for each scale s in `velocity_scales` (in units of that velocity's
//!   standard deviation on the training rows).
//!
//! Why this model: what a static model of (q, qd, qdd) cannot reach on this
//! arm is per joint and in time — a joint that sticks at a reversal (its
//! breakaway depends on how long its velocity has been near zero, which the
//! saturated velocities along the past rows say), and the actuator's 10 ms
//! lag beyond what preview removes (a torque's rate of change, which the
//! rows ahead say). Joint-wise history, as in Çallar & Böttger (2022) and
//! the actuator networks of Hwangbo et al. (2019), keeps it small: about a
//! hundred features a joint, a closed-form fit in under a second and about
//! ten microseconds a tick. The ridge penalty is picked on the validation
//! episodes from `ridges`.

use super::kind::{
    from_json, hyper, Candidate, Fitted, Kind, Learned, ModelKind, ModelParams, Reader, Selection, Writer,
};
use super::linalg::{gemm, solve_spd};
use super::onnx::Window;
pub use super::params::WindowRidgeParams;
use super::params::{bad, ModelsSection};
use super::{parallel_map, FitData, FitError, ProgressFn};
use crate::data::{NIN, NJ};

/// Rows a window may hold (past + 1 + preview).
pub const MAX_WIDTH: usize = 64;
/// Velocity scales a model may have.
pub const MAX_SCALES: usize = 4;
/// Features a joint may have: the bias, the row, the joint's own state at
/// the other rows and its saturated velocities.
const MAX_FEATURES: usize = 1 + NIN + 3 * (MAX_WIDTH - 1) + MAX_SCALES * MAX_WIDTH;

/// A fitted `window_ridge`: per joint, weights over its features.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowRidge {
    pub window: Window,
    pub scales: Vec<f64>,
    /// Per joint, the standardised velocity of standing still (−mean / std),
    /// where the saturated velocities change sign.
    pub still: [f64; NJ],
    /// NJ × features, row-major.
    pub w: Vec<f64>,
}

/// Features of joint `j` a model of `width` rows with `scales` has.
pub fn n_features(width: usize, scales: usize) -> usize {
    1 + NIN + 3 * (width - 1) + scales * width
}

/// Joint `j`'s features of one standardised window (`width` rows of 21,
/// oldest first; the row it is for at index `past`), into `out`.
#[inline]
fn features(j: usize, sample: &[f64], past: usize, scales: &[f64], still: f64, out: &mut [f64]) {
    let width = sample.len() / NIN;
    out[0] = 1.0;
    out[1..1 + NIN].copy_from_slice(&sample[past * NIN..(past + 1) * NIN]);
    let mut f = 1 + NIN;
    for r in (0..width).filter(|&r| r != past) {
        let row = &sample[r * NIN..(r + 1) * NIN];
        out[f] = row[j];
        out[f + 1] = row[NJ + j];
        out[f + 2] = row[2 * NJ + j];
        f += 3;
    }
    for r in 0..width {
        let v = sample[r * NIN + NJ + j] - still;
        for s in scales {
            out[f] = (v / s).tanh();
            f += 1;
        }
    }
}

/// The standardised windows of `x` (rows of 21) taken within each run, the
/// rows beyond a run's ends repeating its first or last row (as
/// [`crate::learn::onnx::window_samples`] does within an episode).
fn windows(x: &[f64], run: &[u32], w: &Window) -> Vec<f64> {
    let n = run.len();
    let mut out = Vec::with_capacity(n * w.width() * NIN);
    let mut start = 0;
    while start < n {
        let mut end = start + 1;
        while end < n && run[end] == run[start] {
            end += 1;
        }
        for i in start..end {
            for off in w.offsets() {
                let r = (i as isize + off).clamp(start as isize, end as isize - 1) as usize;
                out.extend_from_slice(&x[r * NIN..(r + 1) * NIN]);
            }
        }
        start = end;
    }
    out
}

/// Joint `j`'s feature matrix (n × F) of the windows `s`.
fn design(j: usize, s: &[f64], w: &Window, scales: &[f64], still: f64) -> Vec<f64> {
    let width = w.width();
    let nf = n_features(width, scales.len());
    let n = s.len() / (width * NIN);
    let mut phi = vec![0.0; n * nf];
    for i in 0..n {
        features(j, &s[i * width * NIN..(i + 1) * width * NIN], w.past, scales, still, &mut phi[i * nf..(i + 1) * nf]);
    }
    phi
}

/// Per joint and penalty: the weights on the training rows and their
/// validation mean squared error (standardised).
fn fit_joint(j: usize, p: &WindowRidgeParams, data: &FitData, st: &[f64], sv: &[f64]) -> Vec<(Vec<f64>, f64)> {
    let w = &p.window;
    let nf = n_features(w.width(), p.velocity_scales.len());
    let still = still_of(data)[j];
    let phi = design(j, st, w, &p.velocity_scales, still);
    let n = data.n();
    let mut xtx = vec![0.0; nf * nf];
    gemm(nf, n, nf, 1.0, &phi, true, &phi, false, 0.0, &mut xtx);
    let y: Vec<f64> = (0..n).map(|i| data.y[i * NJ + j]).collect();
    let mut xty = vec![0.0; nf];
    gemm(nf, n, 1, 1.0, &phi, true, &y, false, 0.0, &mut xty);
    let phv = design(j, sv, w, &p.velocity_scales, still);
    let nv = data.nv();
    p.ridges
        .iter()
        .map(|&lam| {
            // the bias is not penalised
            let mut a = xtx.clone();
            for k in 1..nf {
                a[k * nf + k] += lam * n as f64;
            }
            let wj = solve_spd(&a, &xty, nf, 0.0)
                .or_else(|| solve_spd(&a, &xty, nf, 1e-9 * n as f64))
                .unwrap_or_else(|| vec![f64::NAN; nf]);
            let err = (0..nv)
                .map(|i| {
                    let pr: f64 = phv[i * nf..(i + 1) * nf].iter().zip(&wj).map(|(a, b)| a * b).sum();
                    (pr - data.yv[i * NJ + j]).powi(2)
                })
                .sum::<f64>()
                / nv.max(1) as f64;
            (wj, err)
        })
        .collect()
}

/// Each joint's standardised velocity of standing still.
fn still_of(data: &FitData) -> [f64; NJ] {
    std::array::from_fn(|j| -data.std.x_mean[NJ + j] / data.std.x_std[NJ + j])
}

pub fn fit(p: &WindowRidgeParams, data: &FitData, threads: usize) -> Result<Fitted, FitError> {
    if data.n() == 0 {
        return Err(FitError::Data { model: "window_ridge", msg: "no training rows".into() });
    }
    let st = windows(&data.x, &data.run, &p.window);
    let sv = windows(&data.xv, &data.runv, &p.window);
    let t0 = std::time::Instant::now();
    let per_joint = parallel_map(NJ, threads, &|j| fit_joint(j, p, data, &st, &sv));
    let fit_s = t0.elapsed().as_secs_f64() / p.ridges.len() as f64;
    let candidates: Vec<Candidate> = p
        .ridges
        .iter()
        .enumerate()
        .map(|(c, lam)| {
            let v = data.validation_nmse_of(&std::array::from_fn(|j| per_joint[j][c].1));
            Candidate { label: format!("λ {lam:e}"), val_nmse: v, fit_s }
        })
        .collect();
    let picked = (0..candidates.len())
        .min_by(|&a, &b| candidates[a].val_nmse.total_cmp(&candidates[b].val_nmse))
        .expect("at least one penalty");
    let weights: Vec<f64> = per_joint.iter().flat_map(|c| c[picked].0.iter().copied()).collect();
    if weights.iter().any(|v| !v.is_finite()) {
        return Err(FitError::Data {
            model: "window_ridge",
            msg: "the features are linearly dependent at every penalty; add a larger value to `ridges`".into(),
        });
    }
    let mut params = p.clone();
    params.ridges = vec![p.ridges[picked]];
    let selection = (p.ridges.len() > 1).then(|| Selection { candidates, picked, averaged: vec![picked] });
    let m = WindowRidge { window: p.window, scales: p.velocity_scales.clone(), still: still_of(data), w: weights };
    Ok(Fitted { inner: Box::new(m), params: ModelParams::new(ModelKind::WindowRidge, params), selection })
}

impl Learned for WindowRidge {
    /// `xs` is one standardised window (W rows of 21, oldest first).
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        let nf = n_features(self.window.width(), self.scales.len());
        let mut f = [0.0; MAX_FEATURES];
        for (j, zj) in z.iter_mut().enumerate() {
            features(j, xs, self.window.past, &self.scales, self.still[j], &mut f[..nf]);
            *zj = f[..nf].iter().zip(&self.w[j * nf..(j + 1) * nf]).map(|(a, b)| a * b).sum();
        }
    }
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        let len = self.window.width() * NIN;
        let mut zr = [0.0; NJ];
        for (x, out) in xs.chunks_exact(len).zip(z.chunks_exact_mut(NJ)) {
            self.predict_row(x, &mut zr);
            out.copy_from_slice(&zr);
        }
    }
    fn window(&self) -> Option<Window> {
        Some(self.window)
    }
    fn n_params(&self) -> usize {
        self.w.len()
    }
    fn write(&self, w: &mut Writer) {
        w.f64s(&self.still);
        w.f64s(&self.w);
    }
}

/// `window_ridge`: the built-in model with memory (see the module's text).
pub struct WindowRidgeKind;

impl Kind for WindowRidgeKind {
    fn name(&self) -> &'static str {
        "window_ridge"
    }
    fn label(&self) -> &'static str {
        "Window ridge (joint-wise history)"
    }
    fn params_in(&self, me: ModelKind, models: &ModelsSection) -> ModelParams {
        ModelParams::new(me, models.window_ridge.clone())
    }
    fn params_from_json(&self, me: ModelKind, json: &str) -> Result<ModelParams, String> {
        from_json::<WindowRidgeParams>(me, json)
    }
    fn check(&self, p: &ModelParams) -> Result<(), FitError> {
        let p: &WindowRidgeParams = hyper(p);
        let m = "window_ridge";
        let w = &p.window;
        if w.stride == 0 || w.width() > MAX_WIDTH {
            return Err(bad(
                m,
                "window",
                format!("expected stride ≥ 1 and past + 1 + preview ≤ {MAX_WIDTH} rows, got {w:?}"),
            ));
        }
        if w.has_history() {
            return Err(bad(
                m,
                "window",
                "window_ridge sees the desired state only: `measured` and `commands` are for `[[models.external]]` windows".into(),
            ));
        }
        if p.ridges.is_empty() || p.ridges.iter().any(|r| !(r.is_finite() && *r >= 0.0)) {
            return Err(bad(m, "ridges", format!("expected one or more values ≥ 0, got {:?}", p.ridges)));
        }
        if p.velocity_scales.len() > MAX_SCALES || p.velocity_scales.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(bad(
                m,
                "velocity_scales",
                format!("expected at most {MAX_SCALES} values > 0, got {:?}", p.velocity_scales),
            ));
        }
        Ok(())
    }
    fn threads(&self, p: &ModelParams) -> usize {
        hyper::<WindowRidgeParams>(p).threads
    }
    fn window(&self, p: &ModelParams) -> Option<Window> {
        Some(hyper::<WindowRidgeParams>(p).window)
    }
    fn fit(
        &self,
        p: &ModelParams,
        data: &FitData,
        _: u64,
        threads: usize,
        _: Option<ProgressFn>,
    ) -> Result<Fitted, FitError> {
        fit(hyper(p), data, threads)
    }
    fn read(&self, p: &ModelParams, r: &mut Reader) -> Result<Box<dyn Learned>, String> {
        let p: &WindowRidgeParams = hyper(p);
        let still = r.f64s()?;
        let w = r.f64s()?;
        let nf = n_features(p.window.width(), p.velocity_scales.len());
        if still.len() != NJ || w.len() != NJ * nf || w.iter().chain(&still).any(|v| !v.is_finite()) {
            return Err(format!(
                "window_ridge arrays: expected {NJ} and {} finite values, got {} and {}",
                NJ * nf,
                still.len(),
                w.len()
            ));
        }
        let still = still.try_into().expect("length checked");
        Ok(Box::new(WindowRidge { window: p.window, scales: p.velocity_scales.clone(), still, w }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Dataset;
    use crate::learn::FittedModel;

    /// Two episodes of a slow sine per joint; the target of joint j is its
    /// velocity three rows earlier (what a model of one row cannot know).
    fn lagged(n_ep: u32, len: usize) -> Dataset {
        let mut ds = Dataset::default();
        for e in 0..n_ep {
            let v = |i: usize, j: usize| ((i as f64) * 0.05 * (1.0 + j as f64 * 0.3) + e as f64).sin();
            for i in 0..len {
                let q: [f64; NJ] = std::array::from_fn(|j| -v(i, j));
                let qd: [f64; NJ] = std::array::from_fn(|j| v(i, j));
                let qdd: [f64; NJ] = std::array::from_fn(|j| v(i + 7, j));
                let tau: [f64; NJ] = std::array::from_fn(|j| v(i.saturating_sub(3), j));
                ds.push(&q, &qd, &qdd, &tau, e);
            }
        }
        ds
    }

    fn params(past: usize, preview: usize) -> ModelParams {
        let p = WindowRidgeParams { window: Window::desired(past, preview, 1), ..Default::default() };
        ModelParams::new(ModelKind::WindowRidge, p)
    }

    #[test]
    fn windows_within_runs_are_the_loop_and_offline_windows() {
        let ds = lagged(3, 40);
        let rows: Vec<usize> = (0..ds.len()).collect();
        let fd = FitData::new(&ds, &rows, &[]);
        let w = Window::desired(4, 2, 2);
        let ours = windows(&fd.x, &fd.run, &w);
        let theirs: Vec<f64> = crate::learn::onnx::window_samples(&ds, &w)
            .unwrap()
            .iter()
            .flat_map(|s| {
                s.chunks_exact(NIN)
                    .flat_map(|r| {
                        let mut x = [0.0; NIN];
                        fd.std.x_to(r, &mut x);
                        x
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        assert_eq!(ours.len(), theirs.len());
        assert!(ours.iter().zip(&theirs).all(|(a, b)| (a - b).abs() < 1e-12));
        // rows that do not follow each other start a new run
        let gap = FitData::new(&ds, &[0, 1, 2, 5, 6, 45, 46], &[]);
        assert_eq!(gap.run, [0, 0, 0, 1, 1, 2, 2]);
    }

    #[test]
    fn a_window_learns_what_one_row_cannot_and_files_keep_it() {
        let ds = lagged(8, 200);
        let train: Vec<usize> = (0..6 * 200).collect();
        let val: Vec<usize> = (6 * 200..7 * 200).collect();
        let test: Vec<usize> = (7 * 200..8 * 200).collect();
        let fd = FitData::new(&ds, &train, &val);
        let t = ds.subset(&test);
        let err = |m: &FittedModel| crate::learn::mse(&m.predict_dataset(&t), &t.targets);
        let one_row = FittedModel::fit(&params(0, 0), &fd, 0, None).unwrap();
        let window = FittedModel::fit(&params(4, 1), &fd, 0, None).unwrap();
        let (e1, ew) = (err(&one_row), err(&window));
        assert!(ew < 1e-3 && ew < e1 / 20.0, "window {ew}, one row {e1}");
        let sel = window.selection.as_ref().expect("the penalty is picked on validation");
        assert_eq!(sel.candidates.len(), WindowRidgeParams::default().ridges.len());
        assert_eq!(hyper::<WindowRidgeParams>(&window.params).ridges.len(), 1, "the picked penalty is kept");
        // a model file reads back to the same predictions, per sample too
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.model");
        crate::learn::file::save(&window, &path).unwrap();
        let back = crate::learn::file::load(&path).unwrap();
        assert_eq!(back.predict_dataset(&t), window.predict_dataset(&t));
        let samples = crate::learn::onnx::window_samples(&t, &Window::desired(4, 1, 1)).unwrap();
        let offline = window.predict_dataset(&t);
        for (i, s) in samples.iter().enumerate().step_by(37) {
            let mut y = [0.0; NJ];
            crate::learn::Predictor::predict_sample(&back, s, &mut y);
            assert_eq!(y[..], offline[i * NJ..(i + 1) * NJ], "sample {i}");
        }
    }

    #[test]
    fn a_model_file_whose_window_reads_a_history_is_refused() {
        let ds = lagged(3, 60);
        let rows: Vec<usize> = (0..ds.len()).collect();
        let mut m = FittedModel::fit(&params(2, 0), &FitData::new(&ds, &rows, &[]), 0, None).unwrap();
        let mut p: WindowRidgeParams = hyper::<WindowRidgeParams>(&m.params).clone();
        p.window.measured = true;
        m.params = ModelParams::new(ModelKind::WindowRidge, p);
        let path = std::path::Path::new("w.model");
        let e = crate::learn::file::from_bytes(&crate::learn::file::to_bytes(&m), path).unwrap_err().to_string();
        assert!(e.contains("w.model") && e.contains("`window`") && e.contains("desired state only"), "{e}");
    }

    #[test]
    fn bad_settings_name_their_key() {
        for (p, key) in [
            (WindowRidgeParams { window: Window::desired(60, 10, 1), ..Default::default() }, "window"),
            (
                WindowRidgeParams {
                    window: Window { commands: true, ..Window::desired(2, 1, 1) },
                    ..Default::default()
                },
                "window",
            ),
            (WindowRidgeParams { ridges: vec![], ..Default::default() }, "ridges"),
            (WindowRidgeParams { ridges: vec![-1.0], ..Default::default() }, "ridges"),
            (WindowRidgeParams { velocity_scales: vec![0.0], ..Default::default() }, "velocity_scales"),
        ] {
            let e = ModelParams::new(ModelKind::WindowRidge, p).check().unwrap_err().to_string();
            assert!(e.contains(&format!("`{key}`")), "{e}");
        }
    }
}
