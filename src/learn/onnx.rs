//! External inverse-dynamics models in ONNX, run with `tract-onnx` (pure
//! Rust). A model takes one input of shape [N, 21] — q (rad), qd (rad/s),
//! qdd (rad/s²) in the SARCOS column order — and returns one output of shape
//! [N, 7], torques in N m. Either both sides are in physical units, or a
//! standardisation file beside the model says how the network's inputs and
//! outputs were scaled (JSON: `x_mean`, `x_std` of 21 values, `y_mean`,
//! `y_std` of 7: the network sees (x − x_mean)/x_std and its output z means
//! z·y_std + y_mean), the layout of `harness export`'s `standardisation`.
//!
//! The graph is optimised twice when loaded: for a [1, 21] input (the
//! control loop's per-tick call) and for a [`BATCH`, 21] input (offline
//! scoring; the last chunk is padded). The batch plan is checked when loaded:
//! a batch of rows that differ must give each row the torques that row gives
//! alone, so an output flattened joint by joint (`[7·N, 1]`, the same as row
//! by row for one row) is caught. A model whose batch plan does not build or
//! fails that check is scored row by row, and [`OnnxModel::batch_note`] says
//! why (the run prints it as a warning naming the file). Float32 and float64
//! inputs are accepted (the model's declared type; float32 when it declares
//! none). A graph with more than one output is refused. tract runs under a
//! panic guard: a panic while reading or running a model is an error naming
//! the file.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid as _;

use super::onnx_graph::{chain, input_layout, input_shape, plan, state_slots, Plan, StateSlot};
pub use super::onnx_graph::{window_samples, RecurrentState, Window};
use super::{onnx_ml, Standardizer};
use crate::data::{Dataset, NIN, NJ};

/// Rows per call of the batch plan.
pub const BATCH: usize = 256;

/// The ONNX metadata key (`metadata_props`) under which a model may declare
/// the order of its 21 input columns, comma-separated; a declaration other
/// than [`INPUT_COLUMNS`] is refused. `harness export`'s manifest names it.
pub const INPUT_KEY: &str = "harness_inputs";

/// The input columns in the order harness feeds them: the SARCOS layout.
pub const INPUT_COLUMNS: &str = "q1,q2,q3,q4,q5,q6,q7,qd1,qd2,qd3,qd4,qd5,qd6,qd7,qdd1,qdd2,qdd3,qdd4,qdd5,qdd6,qdd7";

/// The declared input order of a model's properties, if it declares one.
fn declared_inputs(model: &InferenceModel) -> Option<String> {
    let t = model.properties.get(&format!("onnx.metadata_props.{INPUT_KEY}"))?;
    t.try_as_plain_ram().ok()?.as_slice::<String>().ok()?.first().cloned()
}

#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error("model '{name}': cannot read {path}: {msg}")]
    Read { name: String, path: PathBuf, msg: String },
    #[error("model '{name}': {path} is not a usable ONNX model: {msg}")]
    NotOnnx { name: String, path: PathBuf, msg: String },
    #[error("model '{name}': {path} uses {what}, which harness does not run; of the {domain} operators (what skl2onnx writes for a scikit-learn pipeline) it runs {supported}")]
    Operator { name: String, path: PathBuf, what: String, domain: &'static str, supported: String },
    #[error("model '{name}': {path}: {msg}")]
    Shape { name: String, path: PathBuf, msg: String },
    #[error("model '{name}': standardisation {path}: {msg}")]
    Standardisation { name: String, path: PathBuf, msg: String },
    #[error("model '{name}': running {path} failed: {msg}")]
    Run { name: String, path: PathBuf, msg: String },
}

type State = TypedSimpleState;

/// A loaded ONNX model: raw inputs (q, qd, qdd) → raw torques.
pub struct OnnxModel {
    pub name: String,
    pub path: PathBuf,
    /// Input element type the network takes (f32 or f64).
    dt: DatumType,
    tick: Plan,
    /// Idle per-tick states (one per thread that used the model at once).
    states: Mutex<Vec<State>>,
    batch: Option<Plan>,
    /// Why there is no batch plan (it did not build, or its rows came out in
    /// another order than row by row).
    batch_note: Option<String>,
    /// Around the network (the identity without a standardisation file).
    std: Standardizer,
    /// The input is one tick as a sequence of one, [1, 1, 21] (else [N, 21]);
    /// with a window, [N, W, 21] (else flattened, [N, W·21]).
    rank3: bool,
    /// A model of a window of rows around the one it is for.
    window: Option<Window>,
    /// A model with memory: its recurrent state's inputs 2, 3, ... (the
    /// outputs 2, 3, ... are their next values); empty for a static model.
    slots: Vec<StateSlot>,
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel").field("name", &self.name).field("path", &self.path).finish()
    }
}

/// What a caught panic said.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default()
}

/// Runs tract under a panic guard: a panic becomes an error message.
fn guarded<T>(f: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|p| Err(format!("tract panicked: {}", panic_text(&*p))))
}

/// Rows that differ in every column, for the batch plan's check.
fn probe_rows() -> Vec<[f64; NIN]> {
    (0..BATCH).map(|k| std::array::from_fn(|i| 0.45 * (0.37 * k as f64 + 1.1 * i as f64).sin())).collect()
}

impl OnnxModel {
    /// Loads `path` for the controller `name`, with the standardisation file
    /// `std_path` if given. Checks that the graph takes [N, 21] and returns [N, 7].
    pub fn load(name: &str, path: &Path, std_path: Option<&Path>) -> Result<OnnxModel, OnnxError> {
        OnnxModel::load_with(name, path, std_path, None)
    }

    /// As [`OnnxModel::load`], for a model of a window of rows when `window`
    /// is given (input [N, W, 21] or [N, W·21]).
    pub fn load_with(
        name: &str,
        path: &Path,
        std_path: Option<&Path>,
        window: Option<Window>,
    ) -> Result<OnnxModel, OnnxError> {
        let bytes = std::fs::read(path).map_err(|e| OnnxError::Read {
            name: name.into(),
            path: path.into(),
            msg: e.to_string(),
        })?;
        OnnxModel::from_bytes(name, path, &bytes, std_path, window)
    }

    /// As [`OnnxModel::load_with`], from the file's bytes (`path` only names it).
    pub fn from_bytes(
        name: &str,
        path: &Path,
        bytes: &[u8],
        std_path: Option<&Path>,
        window: Option<Window>,
    ) -> Result<OnnxModel, OnnxError> {
        let read =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| Self::read(name, path, bytes, std_path, window)));
        read.unwrap_or_else(|p| {
            Err(OnnxError::NotOnnx {
                name: name.into(),
                path: path.into(),
                msg: format!("tract panicked while reading it: {}", panic_text(&*p)),
            })
        })
    }

    fn read(
        name: &str,
        path: &Path,
        bytes: &[u8],
        std_path: Option<&Path>,
        window: Option<Window>,
    ) -> Result<OnnxModel, OnnxError> {
        let shape_err = |msg: String| OnnxError::Shape { name: name.into(), path: path.into(), msg };
        let not_onnx = |e: anyhow::Error| OnnxError::NotOnnx { name: name.into(), path: path.into(), msg: chain(&e) };
        let refused = onnx_ml::unsupported(bytes).map_err(not_onnx)?;
        if !refused.is_empty() {
            let what = refused
                .iter()
                .map(|(op, node)| if node.is_empty() { format!("`{op}`") } else { format!("`{op}` (node \"{node}\")") })
                .collect::<Vec<_>>()
                .join(", ");
            return Err(OnnxError::Operator {
                name: name.into(),
                path: path.into(),
                what: format!("the {} operator{} {what}", onnx_ml::ML_DOMAIN, if refused.len() > 1 { "s" } else { "" }),
                domain: onnx_ml::ML_DOMAIN,
                supported: onnx_ml::SUPPORTED.join(", "),
            });
        }
        let model = onnx_ml::model_for_bytes(bytes, path).map_err(not_onnx)?;
        if let Some(d) = declared_inputs(&model) {
            let names: Vec<&str> = d.split(',').map(str::trim).collect();
            if names != INPUT_COLUMNS.split(',').collect::<Vec<_>>() {
                return Err(shape_err(format!(
                    "declares its input columns (metadata {INPUT_KEY}) as \"{d}\"; harness feeds \"{INPUT_COLUMNS}\" in that order"
                )));
            }
        }
        let (ni, no) = (model.inputs.len(), model.outputs.len());
        if ni == 1 && no != 1 {
            return Err(shape_err(format!("expected one output [N, {NJ}] (torques), the graph has {no}")));
        }
        let slots = if ni > 1 { state_slots(&model).map_err(shape_err)? } else { Vec::new() };
        if ni > 1 && no != ni {
            return Err(shape_err(format!(
                "its inputs after the first ({}) are taken for a recurrent state, which a model with memory returns \
                 advanced, in the same order, after the torques: expected {ni} outputs, the graph has {no}",
                slots.iter().map(|s| format!("`{}`", s.name)).collect::<Vec<_>>().join(", ")
            )));
        }
        let fact = model.input_fact(0).map_err(|e| shape_err(chain(&e)))?.clone();
        let dt = fact.datum_type.concretize().unwrap_or(f32::datum_type());
        if dt != f32::datum_type() && dt != f64::datum_type() {
            return Err(shape_err(format!("expected a float32 or float64 input, the graph declares {dt:?}")));
        }
        let rank3 = input_layout(&fact, ni, &slots, window).map_err(shape_err)?;
        let plan_for = |rows: usize| plan(&model, dt, rank3, window, &slots, rows);
        let tick = plan_for(1).map_err(shape_err)?;
        let (batch, batch_note) = if !slots.is_empty() {
            (None, Some("a model with memory runs through each episode in time order, one row at a time".to_string()))
        } else {
            match plan_for(BATCH) {
                Ok(p) => (Some(p), None),
                Err(e) => (None, Some(format!("no [{BATCH}, {NIN}] batch plan ({e})"))),
            }
        };
        let std = match std_path {
            Some(p) if window.is_some_and(|w| w.has_history()) => {
                return Err(OnnxError::Standardisation {
                    name: name.into(),
                    path: p.into(),
                    msg: "a window with `measured` or `commands` takes no standardisation file (its rows hold more \
                          than the file's 21 columns): scale inside the graph (e.g. a scikit-learn StandardScaler, \
                          which skl2onnx writes as a Scaler node)"
                        .into(),
                });
            }
            Some(p) => read_standardisation(name, p)?,
            None => Standardizer::identity(),
        };
        let states = Mutex::new(Vec::new());
        let mut m = OnnxModel {
            name: name.into(),
            path: path.into(),
            dt,
            rank3,
            window,
            slots,
            tick,
            states,
            batch,
            batch_note,
            std,
        };
        // one call proves the plan runs
        let mut y = [0.0; NJ];
        m.try_predict(&[0.0; NIN], &mut y)?;
        if let Some(why) = m.batch_disagrees()? {
            m.batch = None;
            m.batch_note = Some(why);
        }
        Ok(m)
    }

    /// Why the batch plan cannot be trusted (None: it gives every row of a
    /// batch of differing rows the torques that row gives alone, to 1e-4
    /// relative, as f32 arithmetic in another order allows).
    fn batch_disagrees(&self) -> Result<Option<String>, OnnxError> {
        let Some(batch) = &self.batch else { return Ok(None) };
        let rows = probe_rows();
        // each probe sample: `width` consecutive probe rows (cyclically), a history from the rows too
        let (w, c, rows) = (self.width(), self.row_len(), &rows);
        let samples: Vec<Vec<f64>> = (0..rows.len())
            .map(|k| (0..w).flat_map(|s| (0..c).map(move |i| rows[(k + s + i / NIN) % rows.len()][i % NIN])).collect())
            .collect();
        let mut z = vec![0.0; BATCH * NJ];
        if let Err(e) = self.run_batch(batch, samples.len(), |k| &samples[k][..], &mut z) {
            return Ok(Some(format!("its [{BATCH}, {NIN}] batch plan fails ({e})")));
        }
        for (k, x) in samples.iter().enumerate() {
            let mut y = [0.0; NJ];
            self.try_predict_sample(x, &mut y)?;
            for j in 0..NJ {
                let b = z[k * NJ + j];
                let same = (b - y[j]).abs() <= 1e-4 * (1.0 + y[j].abs()) || (b.is_nan() && y[j].is_nan());
                if !same {
                    return Ok(Some(format!(
                        "a [{BATCH}, {NIN}] batch of differing rows gives row {k} another torque than that row alone \
                         (joint {}: {b} against {}): its batched output is not row by row (flattened joint by joint?)",
                        j + 1,
                        y[j]
                    )));
                }
            }
        }
        Ok(None)
    }

    /// Why offline scoring runs row by row, when it does.
    pub fn batch_note(&self) -> Option<&str> {
        self.batch_note.as_deref()
    }

    /// Raw rows through the batch plan in chunks of [`BATCH`] (the last padded), raw torques into `out`.
    fn run_batch<'r>(
        &self,
        batch: &Plan,
        rows: usize,
        row: impl Fn(usize) -> &'r [f64],
        out: &mut [f64],
    ) -> Result<(), OnnxError> {
        let len = self.sample_len();
        let mut xs = vec![0.0; BATCH * len];
        let mut z = vec![0.0; BATCH * NJ];
        for start in (0..rows).step_by(BATCH) {
            let n = (rows - start).min(BATCH);
            xs.fill(0.0);
            for k in 0..n {
                self.standardise(row(start + k), &mut xs[k * len..(k + 1) * len]);
            }
            let input = self.input(BATCH, &xs)?;
            let r = guarded(|| batch.run(tvec![input]).map_err(|e| chain(&e))).map_err(|m| self.run_err(m))?;
            self.output(&r[0], &mut z)?;
            for k in 0..n {
                self.std.y_from(&z[k * NJ..(k + 1) * NJ], &mut out[(start + k) * NJ..(start + k + 1) * NJ]);
            }
        }
        Ok(())
    }

    fn run_err(&self, msg: String) -> OnnxError {
        OnnxError::Run { name: self.name.clone(), path: self.path.clone(), msg }
    }

    fn input(&self, rows: usize, x: &[f64]) -> Result<TValue, OnnxError> {
        let shape = &input_shape(self.window, self.rank3, rows)[..];
        let t = if self.dt == f64::datum_type() {
            Tensor::from_shape(shape, x)
        } else {
            let v: Vec<f32> = x.iter().map(|&v| v as f32).collect();
            Tensor::from_shape(shape, &v)
        };
        t.map(TValue::from).map_err(|e| self.run_err(chain(&e)))
    }

    fn output(&self, out: &TValue, y: &mut [f64]) -> Result<(), OnnxError> {
        let n = y.len();
        let t = out.cast_to::<f64>().map_err(|e| self.run_err(chain(&e)))?;
        let view = t.try_as_plain_ram().map_err(|e| self.run_err(chain(&e)))?;
        let v = view.as_slice::<f64>().map_err(|e| self.run_err(chain(&e)))?;
        if v.len() != n {
            return Err(self.run_err(format!("expected {n} output values, got {}", v.len())));
        }
        y.copy_from_slice(v);
        Ok(())
    }

    /// Torques (N m) for one raw input row; an error if tract fails. A model
    /// with memory answers from its fresh (zero) state.
    /// (tract allocates the input and output tensors of every call.)
    pub fn try_predict(&self, x: &[f64; NIN], y: &mut [f64; NJ]) -> Result<(), OnnxError> {
        if let Some(w) = self.window {
            // the window of a state held still: measured there, no command sent
            let mut row = x.to_vec();
            if w.measured {
                row.extend_from_slice(&x[..2 * NJ]);
            }
            if w.commands {
                row.extend_from_slice(&[0.0; NJ]);
            }
            let sample: Vec<f64> = (0..self.width()).flat_map(|_| row.iter().copied()).collect();
            return self.try_predict_sample(&sample, y);
        }
        match self.fresh_state() {
            Some(mut s) => self.try_step(x, &mut s, false, y),
            None => self.try_step(x, &mut RecurrentState(Vec::new()), false, y),
        }
    }

    /// A model with memory: its state at the start of a rollout or episode
    /// (every state tensor zero). None for a static model.
    pub fn fresh_state(&self) -> Option<RecurrentState> {
        if self.slots.is_empty() {
            return None;
        }
        Some(RecurrentState(
            self.slots.iter().map(|sl| Tensor::zero_dt(sl.dt, &sl.shape).expect("float shape")).collect(),
        ))
    }

    /// Rows per sample: the window's W, else 1.
    pub fn width(&self) -> usize {
        self.window.map_or(1, |w| w.width())
    }

    /// The window a window model sees (None: one row).
    pub fn window(&self) -> Option<Window> {
        self.window
    }

    /// Values in one row of a sample: the window's C, else 21.
    fn row_len(&self) -> usize {
        self.window.map_or(NIN, |w| w.row_len())
    }

    /// Values in one sample: W × C, else 21.
    fn sample_len(&self) -> usize {
        self.window.map_or(NIN, |w| w.sample_len())
    }

    /// Each row of a raw sample (W × 21 values) standardised into `out`; a
    /// window with a history has no standardisation (refused at load).
    fn standardise(&self, sample: &[f64], out: &mut [f64]) {
        if self.row_len() != NIN {
            out.copy_from_slice(sample);
            return;
        }
        for (r, o) in sample.chunks_exact(NIN).zip(out.chunks_exact_mut(NIN)) {
            self.std.x_to(r, o);
        }
    }

    /// Torques for one raw sample of a static model: W × C values (the
    /// window's rows, oldest first, as [`Window`] says; 21 without a window).
    pub fn try_predict_sample(&self, sample: &[f64], y: &mut [f64; NJ]) -> Result<(), OnnxError> {
        let len = self.sample_len();
        if sample.len() != len {
            return Err(self.run_err(format!("expected {len} input values, got {}", sample.len())));
        }
        let mut xs = vec![0.0; len];
        self.standardise(sample, &mut xs);
        let r = self.run_tick_plan(tvec![self.input(1, &xs)?])?;
        let mut z = [0.0; NJ];
        self.output(&r[0], &mut z)?;
        self.std.y_from(&z, y);
        Ok(())
    }

    /// The per-tick plan on `inputs`, with an idle plan state of the pool.
    fn run_tick_plan(&self, inputs: TVec<TValue>) -> Result<TVec<TValue>, OnnxError> {
        let mut state = match self.states.lock().unwrap_or_else(|e| e.into_inner()).pop() {
            Some(s) => s,
            None => self.tick.spawn().map_err(|e| self.run_err(chain(&e)))?,
        };
        let r = guarded(|| state.run(inputs).map_err(|e| chain(&e))).map_err(|m| self.run_err(m));
        if r.is_ok() {
            // a state that failed (or panicked) mid-run is not used again
            self.states.lock().unwrap_or_else(|e| e.into_inner()).push(state);
        }
        r
    }

    /// Whether the model carries a recurrent state from tick to tick.
    pub fn has_memory(&self) -> bool {
        !self.slots.is_empty()
    }

    /// One tick of a model with memory: the torques for `x` from the state
    /// `s`, which takes the graph's next state when `advance` (a static
    /// model's state is empty).
    pub fn try_step(
        &self,
        x: &[f64; NIN],
        s: &mut RecurrentState,
        advance: bool,
        y: &mut [f64; NJ],
    ) -> Result<(), OnnxError> {
        let mut xs = [0.0; NIN];
        self.std.x_to(x, &mut xs);
        let mut inputs: TVec<TValue> = tvec![self.input(1, &xs)?];
        inputs.extend(s.0.iter().map(|t| TValue::from(t.clone())));
        let r = self.run_tick_plan(inputs)?;
        let mut z = [0.0; NJ];
        self.output(&r[0], &mut z)?;
        self.std.y_from(&z, y);
        if advance {
            for (k, t) in s.0.iter_mut().enumerate() {
                *t = r[k + 1].clone().into_tensor();
            }
        }
        Ok(())
    }

    /// Torques for every row of `ds` (n × 7, row-major), in chunks of
    /// [`BATCH`]. A model with memory runs through the rows in their order,
    /// its state fresh at each episode's first row and advanced every row.
    pub fn try_predict_dataset(&self, ds: &Dataset) -> Result<Vec<f64>, OnnxError> {
        let n = ds.len();
        let mut out = vec![0.0; n * NJ];
        if self.has_memory() {
            let mut s = self.fresh_state().expect("memory");
            for i in 0..n {
                if i > 0 && ds.episode[i] != ds.episode[i - 1] {
                    s = self.fresh_state().expect("memory");
                }
                let x: [f64; NIN] = ds.input(i).try_into().expect("21 inputs");
                let mut y = [0.0; NJ];
                self.try_step(&x, &mut s, true, &mut y)?;
                out[i * NJ..(i + 1) * NJ].copy_from_slice(&y);
            }
            return Ok(out);
        }
        // a window model's samples are gathered once; a static model's are the rows
        let windows = match self.window {
            Some(w) => Some(window_samples(ds, &w).map_err(|m| self.run_err(m))?),
            None => None,
        };
        let sample = |i: usize| -> &[f64] { windows.as_ref().map_or_else(|| ds.input(i), |s| &s[i][..]) };
        let Some(batch) = &self.batch else {
            for i in 0..n {
                let mut y = [0.0; NJ];
                self.try_predict_sample(sample(i), &mut y)?;
                out[i * NJ..(i + 1) * NJ].copy_from_slice(&y);
            }
            return Ok(out);
        };
        self.run_batch(batch, n, sample, &mut out)?;
        Ok(out)
    }

    /// Whether offline scoring runs in batches (else row by row).
    pub fn batched(&self) -> bool {
        self.batch.is_some()
    }
}

/// The standardisation JSON beside a model: `x_mean`, `x_std` (21 values),
/// `y_mean`, `y_std` (7), every std > 0.
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct StdFile {
    pub x_mean: Vec<f64>,
    pub x_std: Vec<f64>,
    pub y_mean: Vec<f64>,
    pub y_std: Vec<f64>,
}

impl StdFile {
    pub fn of(s: &Standardizer) -> StdFile {
        StdFile {
            x_mean: s.x_mean.to_vec(),
            x_std: s.x_std.to_vec(),
            y_mean: s.y_mean.to_vec(),
            y_std: s.y_std.to_vec(),
        }
    }
}

fn read_standardisation(name: &str, path: &Path) -> Result<Standardizer, OnnxError> {
    let err = |msg: String| OnnxError::Standardisation { name: name.into(), path: path.into(), msg };
    let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
    let f: StdFile = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
    for (key, v, n) in
        [("x_mean", &f.x_mean, NIN), ("x_std", &f.x_std, NIN), ("y_mean", &f.y_mean, NJ), ("y_std", &f.y_std, NJ)]
    {
        if v.len() != n {
            return Err(err(format!("`{key}`: expected {n} values, got {}", v.len())));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite() || (key.ends_with("std") && *x <= 0.0)) {
            return Err(err(format!(
                "`{key}`[{i}]: expected a finite value{}, got {}",
                if key.ends_with("std") { " > 0" } else { "" },
                v[i]
            )));
        }
    }
    Standardizer::from_slice(&[f.x_mean, f.x_std, f.y_mean, f.y_std].concat())
        .ok_or_else(|| err("not a valid standardisation".into()))
}
