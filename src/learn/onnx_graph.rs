//! The graph side of an external ONNX model: the layout of its input (one
//! row, a window of rows), the recurrent state of a model with memory, and
//! the plans tract optimises for them.

use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid as _;
use tract_onnx::tract_hir::internal::DimLike as _;

use std::sync::Arc;

use crate::data::{Dataset, HIST, NIN, NJ};

/// An optimised graph tract runs.
pub(super) type Plan = Arc<TypedRunnableModel>;

/// An error and its causes on one line.
pub(super) fn chain(e: &anyhow::Error) -> String {
    e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
}

/// The rows a window model sees for the row (or control tick) it is for:
/// `past` rows before it, the row, `preview` rows after it, `stride` rows
/// apart; rows beyond an episode's (or a reference's) ends repeat its
/// first or last row. `[[models.external]] window = { past, preview, stride,
/// measured, commands }`.
///
/// Each row of the window holds the desired state (q, qd, qdd: 21 values);
/// with `measured`, then the measured q, qd (14 values) and with `commands`
/// the command (7 values), both on the command's own timeline: a row `o`
/// rows from the one the window is for carries the measured q, qd at the
/// command's time plus min(o, 0) rows and the command sent one row before
/// that (rows ahead repeat the newest; before the episode's or rollout's
/// start the first measurement, and zero commands).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    pub past: usize,
    #[serde(default)]
    pub preview: usize,
    #[serde(default = "one")]
    pub stride: usize,
    /// Each row also carries the measured position and velocity.
    #[serde(default, skip_serializing_if = "is_false")]
    pub measured: bool,
    /// Each row also carries a past command.
    #[serde(default, skip_serializing_if = "is_false")]
    pub commands: bool,
}

fn one() -> usize {
    1
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Window {
    /// A window of the desired state alone.
    pub fn desired(past: usize, preview: usize, stride: usize) -> Window {
        Window { past, preview, stride, ..Window::default() }
    }

    /// Rows in the window, W.
    pub fn width(&self) -> usize {
        self.past + 1 + self.preview
    }

    /// Values in one row of the window, C: 21, and 14 with `measured`, 7 with `commands`.
    pub fn row_len(&self) -> usize {
        NIN + if self.measured { 2 * NJ } else { 0 } + if self.commands { NJ } else { 0 }
    }

    /// Values in one sample, W × C.
    pub fn sample_len(&self) -> usize {
        self.width() * self.row_len()
    }

    /// Whether a row carries more than the desired state.
    pub fn has_history(&self) -> bool {
        self.measured || self.commands
    }

    /// Each row's offset from the row the window is for, in rows, oldest first.
    pub fn offsets(&self) -> impl Iterator<Item = isize> + '_ {
        (-(self.past as isize)..=self.preview as isize).map(|s| s * self.stride as isize)
    }

    /// What one row holds, for messages and the manifest.
    pub fn row_note(&self) -> String {
        let mut s = "q, qd, qdd of the desired state".to_string();
        if self.measured {
            s.push_str(", then the measured q, qd");
        }
        if self.commands {
            s.push_str(", then the command one row before");
        }
        s
    }
}

/// One recurrent state input of a model with memory.
#[derive(Clone, Debug)]
pub(super) struct StateSlot {
    pub(super) name: String,
    pub(super) dt: DatumType,
    pub(super) shape: TVec<usize>,
}

/// The recurrent state of a model with memory within one rollout or
/// episode: one tensor per state input, zeros at the start.
pub struct RecurrentState(pub(super) Vec<Tensor>);

/// The state inputs of a graph with more than one input (every input after
/// the first), each with a concrete float shape.
pub(super) fn state_slots(model: &InferenceModel) -> Result<Vec<StateSlot>, String> {
    (1..model.inputs.len())
        .map(|k| {
            let name = model.node(model.inputs[k].node).name.clone();
            let fact = model.input_fact(k).map_err(|e| chain(&e))?;
            let dt = fact.datum_type.concretize().unwrap_or(f32::datum_type());
            let shape: Option<TVec<usize>> = fact
                .shape
                .concretize()
                .and_then(|dims| dims.iter().map(|d| d.to_usize().ok()).collect::<Option<TVec<usize>>>());
            let Some(shape) = shape else {
                return Err(format!(
                    "input {} (`{name}`) is taken for a recurrent state and must declare a concrete shape \
                     (e.g. [1, 1, 64]); the graph declares {}",
                    k + 1,
                    fact.format_dt_shape()
                ));
            };
            if dt != f32::datum_type() && dt != f64::datum_type() {
                return Err(format!("the state input `{name}` must be float32 or float64, the graph declares {dt:?}"));
            }
            Ok(StateSlot { name, dt, shape })
        })
        .collect()
}

/// Checks the first input's declared shape against the layout (one row
/// `[N, 21]`; a model with memory may take `[1, 1, 21]`; a window `[N, W,
/// 21]` or `[N, W·21]`): whether it has rank 3.
pub(super) fn input_layout(
    fact: &InferenceFact,
    ni: usize,
    slots: &[StateSlot],
    window: Option<Window>,
) -> Result<bool, String> {
    let declared = fact.format_dt_shape();
    if window.is_some() && !slots.is_empty() {
        return Err(format!(
            "a window model takes one input, the window; the graph has {ni} (a window model with a recurrent state is not supported)"
        ));
    }
    if let Some(w) = window {
        let (wn, c) = (w.width(), w.row_len());
        let want = format!(
            "[N, {wn}, {c}] or [N, {}] (a window of {wn} rows: {} past, the row, {} ahead, {} row{} apart)",
            wn * c,
            w.past,
            w.preview,
            w.stride,
            if w.stride == 1 { "" } else { "s" }
        );
        let dims: Option<Vec<Option<usize>>> =
            fact.shape.concretize().map(|d| d.iter().map(|x| x.to_i64().ok().map(|v| v as usize)).collect());
        let rank = fact.shape.rank().concretize();
        return match dims.as_deref() {
            Some([_, w1, l]) if w1.is_none_or(|v| v == wn) && l.is_none_or(|v| v == c) => Ok(true),
            Some([_, l]) if l.is_none_or(|v| v == wn * c) => Ok(false),
            None if rank == Some(3) => Ok(true),
            None if rank == Some(2) => Ok(false),
            _ => Err(format!(
                "its `window` expects an input of shape {want} ({} of each row), the graph declares {declared}",
                w.row_note()
            )),
        };
    }
    let mut rank3 = false;
    if let Some(rank) = fact.shape.rank().concretize() {
        let last = fact.shape.dim(rank.max(1) as usize - 1).and_then(|d| d.concretize());
        let last = last.and_then(|d| d.as_i64()).map(|v| v as usize);
        // a model with memory may take one tick as a sequence of one, [1, 1, 21]
        rank3 = rank == 3 && !slots.is_empty();
        if !(rank == 2 || rank3) || last.is_some_and(|l| l != NIN) {
            let want = if slots.is_empty() { format!("[N, {NIN}]") } else { format!("[1, {NIN}] or [1, 1, {NIN}]") };
            return Err(format!("expected an input of shape {want} (q, qd, qdd), the graph declares {declared}"));
        }
    }
    Ok(rank3)
}

/// The first input's shape for `rows` samples: [rows, 21]; a model with
/// memory's one tick as a sequence of one, [1, rows, 21]; a window's [rows,
/// W, 21] or, flattened, [rows, W·21].
pub(super) fn input_shape(window: Option<Window>, rank3: bool, rows: usize) -> TVec<usize> {
    match (window, rank3) {
        (Some(w), true) => tvec![rows, w.width(), w.row_len()],
        (Some(w), false) => tvec![rows, w.sample_len()],
        (None, true) => tvec![1, rows, NIN],
        (None, false) => tvec![rows, NIN],
    }
}

/// The graph optimised for `rows` samples of the layout (and the state
/// inputs' shapes), its outputs checked: the torques first ([rows, 7], or
/// flattened row by row), then each state's next value in its own shape.
pub(super) fn plan(
    model: &InferenceModel,
    dt: DatumType,
    rank3: bool,
    window: Option<Window>,
    slots: &[StateSlot],
    rows: usize,
) -> Result<Plan, String> {
    let x_shape = input_shape(window, rank3, rows);
    let mut m = model.clone().with_input_fact(0, InferenceFact::dt_shape(dt, x_shape)).map_err(|e| chain(&e))?;
    for (k, sl) in slots.iter().enumerate() {
        m = m.with_input_fact(k + 1, InferenceFact::dt_shape(sl.dt, sl.shape.clone())).map_err(|e| chain(&e))?;
    }
    let typed = m.into_typed().map_err(|e| chain(&e))?;
    for (k, sl) in slots.iter().enumerate() {
        let of = typed.output_fact(k + 1).map_err(|e| chain(&e))?;
        let shape = of.shape.as_concrete().map(|s| s.to_vec());
        if shape.as_deref() != Some(&sl.shape[..]) || of.datum_type != sl.dt {
            return Err(format!(
                "output {} should be the next value of the state `{}` ({:?} {:?}), got {:?} [{}]",
                k + 2,
                sl.name,
                sl.dt,
                sl.shape,
                of.datum_type,
                of.shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
            ));
        }
    }
    let of = typed.output_fact(0).map_err(|e| chain(&e))?;
    let shape = of.shape.as_concrete().map(|s| s.to_vec());
    // [rows, 7], or the same values flattened row by row ([rows·7, 1], as
    // skl2onnx writes a multi-output MLPRegressor); never joint-major
    let ok = shape.as_ref().is_some_and(|s| {
        s.iter().product::<usize>() == rows * NJ && (s.first() == Some(&rows) || s.first() == Some(&(rows * NJ)))
    });
    if !ok {
        return Err(format!(
            "for an input [{rows}, {NIN}] expected an output [{rows}, {NJ}] (torques), got [{}]",
            of.shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        ));
    }
    typed.into_optimized().map_err(|e| chain(&e))?.into_runnable().map_err(|e| chain(&e))
}

/// Each row's window of `ds` (W × C raw values, oldest first, as
/// [`Window`] says): rows `stride` apart within the row's episode, the
/// episode's first or last row repeated beyond its ends. The rows of an
/// episode are in time order. A window with `measured` or `commands` takes
/// them from `ds.history` ([`Dataset::history`]); an error if it has none.
pub fn window_samples(ds: &Dataset, w: &Window) -> Result<Vec<Vec<f64>>, String> {
    let n = ds.len();
    if w.has_history() && ds.history.len() != n * HIST {
        return Err(format!(
            "a window with the measured state or past commands needs them for every row; these {n} rows {}",
            if ds.history.is_empty() {
                "carry none (only harness's own simulated episodes do)".to_string()
            } else {
                format!("carry {} values", ds.history.len())
            }
        ));
    }
    let h = &ds.history[..];
    let mut out = Vec::with_capacity(n);
    let mut start = 0;
    while start < n {
        let mut end = start + 1;
        while end < n && ds.episode[end] == ds.episode[start] {
            end += 1;
        }
        for i in start..end {
            let mut sample = Vec::with_capacity(w.sample_len());
            for off in w.offsets() {
                let j = (i as isize + off).clamp(start as isize, end as isize - 1) as usize;
                sample.extend_from_slice(ds.input(j));
                // the command's timeline: no row ahead of the newest
                let m = (i as isize + off.min(0)).max(start as isize) as usize;
                if w.measured {
                    sample.extend_from_slice(&h[m * HIST..m * HIST + 2 * NJ]);
                }
                if w.commands {
                    sample.extend_from_slice(&h[m * HIST + 2 * NJ..(m + 1) * HIST]);
                }
            }
            out.push(sample);
        }
        start = end;
    }
    Ok(out)
}
