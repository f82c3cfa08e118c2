//! Linear regression with bias, y = W x + b, by (ridge) least squares on standardised data.

use super::kind::{from_json, hyper, Fitted, Kind, Learned, ModelKind, ModelParams, Reader, Writer};
use super::linalg::solve_spd;
use super::params::{bad, LinearParams, ModelsSection};
use super::{FitData, FitError, ProgressFn};
use crate::data::NIN;
use crate::data::NJ;

/// Weights (7 × 21) and bias (7) in standardised units.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    pub w: Vec<f64>,
    pub b: [f64; NJ],
}

pub fn fit(p: &LinearParams, data: &FitData) -> Result<Linear, FitError> {
    let n = data.n();
    let k = NIN + 1;
    // normal equations on [x, 1]
    let mut xtx = vec![0.0; k * k];
    let mut xty = vec![0.0; k * NJ];
    let mut row = [0.0; NIN + 1];
    for i in 0..n {
        row[..NIN].copy_from_slice(&data.x[i * NIN..(i + 1) * NIN]);
        row[NIN] = 1.0;
        for a in 0..k {
            for c in 0..k {
                xtx[a * k + c] += row[a] * row[c];
            }
            for j in 0..NJ {
                xty[a * NJ + j] += row[a] * data.y[i * NJ + j];
            }
        }
    }
    // the ridge does not penalise the bias
    let mut reg = xtx.clone();
    for a in 0..NIN {
        reg[a * k + a] += p.ridge * n as f64;
    }
    let mut w = vec![0.0; NJ * NIN];
    let mut b = [0.0; NJ];
    for j in 0..NJ {
        let rhs: Vec<f64> = (0..k).map(|a| xty[a * NJ + j]).collect();
        let sol =
            solve_spd(&reg, &rhs, k, 0.0).or_else(|| solve_spd(&reg, &rhs, k, 1e-9 * n as f64)).ok_or_else(|| {
                FitError::Data {
                    model: "linear",
                    msg: "the inputs are linearly dependent; set models.linear.ridge > 0".into(),
                }
            })?;
        w[j * NIN..(j + 1) * NIN].copy_from_slice(&sol[..NIN]);
        b[j] = sol[NIN];
    }
    Ok(Linear { w, b })
}

impl Linear {
    /// Standardised outputs of one standardised row.
    #[inline]
    pub fn predict_row(&self, x: &[f64], out: &mut [f64]) {
        for j in 0..NJ {
            let wj = &self.w[j * NIN..(j + 1) * NIN];
            out[j] = self.b[j] + wj.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
    }
}

/// `linear`: least squares, or ridge with `ridge` > 0.
pub struct LinearKind;

impl Kind for LinearKind {
    fn name(&self) -> &'static str {
        "linear"
    }
    fn label(&self) -> &'static str {
        "Linear regression"
    }
    fn params_in(&self, me: ModelKind, models: &ModelsSection) -> ModelParams {
        ModelParams::new(me, models.linear.clone())
    }
    fn params_from_json(&self, me: ModelKind, json: &str) -> Result<ModelParams, String> {
        from_json::<LinearParams>(me, json)
    }
    fn check(&self, p: &ModelParams) -> Result<(), FitError> {
        let p: &LinearParams = hyper(p);
        if !(p.ridge.is_finite() && p.ridge >= 0.0) {
            return Err(bad("linear", "ridge", format!("expected ≥ 0, got {}", p.ridge)));
        }
        Ok(())
    }
    fn fit(
        &self,
        p: &ModelParams,
        data: &FitData,
        _: u64,
        _: usize,
        _: Option<ProgressFn>,
    ) -> Result<Fitted, FitError> {
        Ok(Fitted { inner: Box::new(fit(hyper(p), data)?), params: p.clone(), selection: None })
    }
    fn read(&self, _: &ModelParams, r: &mut Reader) -> Result<Box<dyn Learned>, String> {
        let w = r.f64s()?;
        let bv = r.f64s()?;
        if w.len() != NJ * NIN || bv.len() != NJ || w.iter().chain(&bv).any(|v| !v.is_finite()) {
            return Err("linear weights have the wrong shape".into());
        }
        Ok(Box::new(Linear { w, b: bv.try_into().expect("length checked") }))
    }
}

impl Learned for Linear {
    #[inline]
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        Linear::predict_row(self, xs, z)
    }
    fn n_params(&self) -> usize {
        self.w.len() + NJ
    }
    fn write(&self, w: &mut Writer) {
        w.f64s(&self.w);
        w.f64s(&self.b);
    }
}
