//! A model kind behind one trait. Each kind's file implements [`Kind`]
//! (name, its `[models.<kind>]` table, parameter checks, fit, reading its
//! fitted arrays back) and [`Learned`] for what it fits (allocation-free
//! per-row predict, batched predict, parameter count, writing its arrays);
//! the registry ([`crate::learn::registry`]) lists them, one line each.
//! Everything else — the run, the fit cache, model files, the tables — goes
//! through these two traits and [`ModelKind`], an index into the registry.

use std::any::Any;
use std::fmt;

use serde::{Deserialize, Serialize};

pub use super::id::{Hyper, ModelKind, ModelParams};
use super::params::ModelsSection;
use super::{FitData, FitError, ProgressFn};
use crate::data::{NIN, NJ};

/// What harness does with a model kind.
pub trait Kind: Sync {
    /// Name in scenarios, tables and model files, e.g. "tucker".
    fn name(&self) -> &'static str;
    /// Human-readable label for tables.
    fn label(&self) -> &'static str;
    /// The kind's hyperparameters in a scenario's `[models]` (its
    /// `[models.<name>]` table, or the defaults).
    fn params_in(&self, me: ModelKind, models: &ModelsSection) -> ModelParams;
    /// Its hyperparameters from a model file's JSON.
    fn params_from_json(&self, me: ModelKind, json: &str) -> Result<ModelParams, String>;
    /// Range checks, errors naming the key.
    fn check(&self, p: &ModelParams) -> Result<(), FitError>;
    /// Worker threads the parameters ask for (0 = all cores).
    fn threads(&self, _p: &ModelParams) -> usize {
        1
    }
    /// Fits on the standardised rows of `data`.
    fn fit(
        &self,
        p: &ModelParams,
        data: &FitData,
        seed: u64,
        threads: usize,
        progress: Option<ProgressFn>,
    ) -> Result<Fitted, FitError>;
    /// Reads what [`Learned::write`] wrote, checked for shape and finiteness.
    fn read(&self, p: &ModelParams, r: &mut Reader) -> Result<Box<dyn Learned>, String>;
    /// The window of rows a model of these parameters sees (None: one row).
    fn window(&self, _p: &ModelParams) -> Option<crate::learn::onnx::Window> {
        None
    }
    /// The hyperparameters picked by validation, as text (tensor kinds add what they averaged).
    fn picked(&self, _p: &ModelParams, sel: &Selection) -> String {
        sel.candidates[sel.picked].label.clone()
    }
}

/// What a fit returns: the learned part, the parameters as fitted (the
/// picked ones where the kind chose by validation) and how it chose.
pub struct Fitted {
    pub inner: Box<dyn Learned>,
    pub params: ModelParams,
    pub selection: Option<Selection>,
}

/// What every [`Learned`] type gets for free (from `Clone`).
pub trait LearnedBase {
    fn clone_box(&self) -> Box<dyn Learned>;
    /// For tests that look inside a kind.
    fn as_any(&self) -> &dyn Any;
}

impl<T: Learned + Clone + 'static> LearnedBase for T {
    fn clone_box(&self) -> Box<dyn Learned> {
        Box::new(self.clone())
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// The learned part of a fitted model, in standardised units.
pub trait Learned: LearnedBase + Send + Sync + fmt::Debug {
    /// Standardised outputs for one standardised row. Allocates nothing.
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]);
    /// Standardised outputs (n × 7) for n standardised rows (batched where the kind can).
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        let mut zr = [0.0; NJ];
        for (x, out) in xs.chunks_exact(NIN).zip(z.chunks_exact_mut(NJ)) {
            self.predict_row(x, &mut zr);
            out.copy_from_slice(&zr);
        }
    }
    /// The window of rows it sees (None: one row). A window model's `xs` is
    /// one standardised window, W rows of 21, oldest first.
    fn window(&self) -> Option<crate::learn::onnx::Window> {
        None
    }
    /// Whether it takes the residual base's torque as 7 more inputs
    /// (`base_feature`): its `xs` are then 28 wide, the 21 standardised
    /// inputs and the 7 standardised base torques.
    fn takes_base(&self) -> bool {
        false
    }
    /// Number of learned parameters.
    fn n_params(&self) -> usize;
    /// Its arrays in the model-file layout ([`Kind::read`] reads them back).
    fn write(&self, w: &mut Writer);
}

impl Clone for Box<dyn Learned> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// The average of models fitted with different seeds or hyperparameters
/// (tensor kinds' `ensemble` and `blend`). Written as its members one after
/// another; the kind knows how many from its parameters.
#[derive(Clone, Debug)]
pub struct Ensemble(pub Vec<Box<dyn Learned>>);

impl Learned for Ensemble {
    fn predict_row(&self, xs: &[f64], z: &mut [f64; NJ]) {
        let mut sum = [0.0; NJ];
        let mut zm = [0.0; NJ];
        for m in &self.0 {
            m.predict_row(xs, &mut zm);
            for j in 0..NJ {
                sum[j] += zm[j];
            }
        }
        let k = self.0.len() as f64;
        for j in 0..NJ {
            z[j] = sum[j] / k;
        }
    }
    fn predict_rows(&self, xs: &[f64], z: &mut [f64]) {
        let mut sum = vec![0.0; z.len()];
        let mut zm = vec![0.0; z.len()];
        for m in &self.0 {
            m.predict_rows(xs, &mut zm);
            sum.iter_mut().zip(&zm).for_each(|(a, b)| *a += b);
        }
        let k = self.0.len() as f64;
        z.iter_mut().zip(&sum).for_each(|(a, b)| *a = b / k);
    }
    fn n_params(&self) -> usize {
        self.0.iter().map(|m| m.n_params()).sum()
    }
    fn write(&self, w: &mut Writer) {
        for m in &self.0 {
            m.write(w);
        }
    }
}

/// The members averaged, or the one member alone.
pub fn averaged(mut members: Vec<Box<dyn Learned>>) -> Box<dyn Learned> {
    if members.len() == 1 {
        members.pop().expect("one member")
    } else {
        Box::new(Ensemble(members))
    }
}

/// Writes the model-file layout: little-endian u64 and length-prefixed f64 arrays.
#[derive(Default)]
pub struct Writer(pub Vec<u8>);

impl Writer {
    pub fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
}

/// Reads what [`Writer`] wrote, every length checked against what is left.
pub struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub fn new(b: &'a [u8]) -> Reader<'a> {
        Reader { b, at: 0 }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.b.len() - self.at < n {
            return Err("payload ends early".into());
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn len(&mut self, max: usize) -> Result<usize, String> {
        let n = self.u64()? as usize;
        if n > max {
            return Err(format!("array length {n} exceeds {max}"));
        }
        Ok(n)
    }
    pub fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len((self.b.len() - self.at) / 8)?;
        let raw = self.take(n * 8)?;
        Ok(raw.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }
    pub fn str(&mut self) -> Result<String, String> {
        let n = self.len(self.b.len() - self.at)?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "text is not UTF-8".to_string())
    }
    /// Whether everything was read.
    pub fn at_end(&self) -> bool {
        self.at == self.b.len()
    }
}

/// `p`'s parameters as the kind's type `T`; a kind's code calls this on
/// parameters that [`Kind::params_in`] or [`Kind::params_from_json`] made.
pub fn hyper<T: 'static>(p: &ModelParams) -> &T {
    p.get::<T>().unwrap_or_else(|| panic!("{} was given another kind's parameters", p.kind()))
}

/// A kind's parameters from a model file's JSON, as type `T`.
pub fn from_json<T: Hyper + serde::de::DeserializeOwned>(kind: ModelKind, json: &str) -> Result<ModelParams, String> {
    serde_json::from_str::<T>(json).map(|p| ModelParams::new(kind, p)).map_err(|e| e.to_string())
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
