//! Learning from practice (`[practice]`): after the first evaluation, every
//! learned controller tracks the practice references `runs` times; after each
//! run its own measured samples (q, qd, qdd as the data pipeline measures
//! them — `data::sensors::Measurement` — and the command u) join that
//! model's training set and the model is refitted; then every evaluation
//! reference is tracked again. The curve says how many runs a model needs to
//! beat the best model-based baseline on the practised task and what it does
//! to the references it did not practise.
//!
//! Protocol: each practice run is one episode, whole: every 4th run (counted
//! over the practice references, in order) joins the validation set that
//! stops the fit early, the others the training set; the generated data keep
//! their split. Refits start from scratch with the seed (no warm start: the
//! tensor models' Adam state and the RBF centres are not kept, so a refit is
//! the same fit a user gets from the grown data set; the time is reported).
//! Noise of practice run k is seeded by (seed, practice stream, k).
//!
//! Per model: `practised_change` and `held_out_change` are the relative RMSE
//! change from before practice to after the last run on the practised and on
//! the other references (negative: better); over seeds see
//! [`crate::eval::practice_over`].

use std::collections::BTreeMap;
use std::time::Instant;

use crate::control::{run_closed_loop, tracking, Base, Feedforward, LoopSettings, Tracking};
use crate::data::generate::DataSection;
use crate::data::motion::Sampled;
use crate::data::sensors::Measurement;
use crate::data::{rng_for, Dataset};
pub use crate::eval::plan::PracticeSection;
use crate::eval::results::{PracticePoint, PracticeResult, Practised};
use crate::learn::{FitData, FittedModel};
use crate::sim::arm::NJ;
use crate::sim::plant::Plant;

/// Every 4th practice run validates.
pub const VALIDATION_EVERY: usize = 4;
const PRACTICE_STREAM: u64 = 100;

/// The rows a rollout adds, measured as the data pipeline measures (every
/// `decimation`-th tick, like generated data).
pub fn measure_rollout(d: &DataSection, ro: &crate::control::Rollout, seed: u64, run: u64, episode: u32) -> Dataset {
    let target = d.target();
    let (q, qd, qdd) = (&ro.q, &ro.qd, &ro.qdd);
    let u = match target {
        crate::data::sensors::Target::Command => &ro.u,
        crate::data::sensors::Target::JointTorque => &ro.tau_joint,
    };
    let mut m = Measurement::new(
        &d.noise,
        &d.sensors,
        target,
        d.control_rate_hz,
        rng_for(seed.wrapping_add(run), PRACTICE_STREAM),
    );
    let dec = d.decimation().max(1);
    let mut out = Dataset::with_capacity(q.len() / dec + 1);
    if q.is_empty() {
        return out;
    }
    m.start(&qd[0]);
    for k in 0..q.len() {
        m.tick(&qd[k]);
        if k % dec == 0 {
            let v = m.record(&q[k], &qd[k], &qdd[k], &u[k]);
            out.push(&v[0], &v[1], &v[2], &v[3], episode);
        }
    }
    m.finish(&mut out);
    out
}

/// What one learned controller needs to practise.
pub struct Learner<'a> {
    pub name: String,
    pub residual: bool,
    pub params: crate::learn::ModelParams,
    pub model: &'a FittedModel,
    /// A null-model control run: never refitted, it stays at zero.
    pub null: bool,
    /// The run's fit cache (refits on the same grown data are cached too).
    pub cache: Option<&'a crate::learn::cache::FitCache>,
}

/// The generated training data as the first evaluation used them.
pub struct Training<'a> {
    pub data: &'a DataSection,
    pub plain: &'a Dataset,
    /// `plain` with the residual base's torque subtracted (the residual models' targets).
    pub residual: &'a Dataset,
    /// What the residual models learn on top of.
    pub base: Base<'a>,
    /// Its torque on every row of `residual` (n × 7).
    pub base_all: &'a [f64],
    /// The preview the rows are aligned for (state at t + preview, command at t), s.
    pub preview_s: f64,
    pub train: &'a [usize],
    pub val: &'a [usize],
}

/// The closed loop as the evaluation runs it.
pub struct Loop<'a> {
    pub plant: &'a mut Plant,
    pub settings: LoopSettings,
}

fn pooled_rmse(ts: &[&Tracking]) -> f64 {
    crate::eval::scores::pool(ts).rmse_rad
}

/// What every learner practises: the practised and held-out references and
/// the best model-based baseline's RMSE on the practised ones (from the first evaluation).
struct Task<'a> {
    section: &'a PracticeSection,
    training: &'a Training<'a>,
    references: &'a [(String, Sampled)],
    practised: Vec<&'a str>,
    others: Vec<&'a str>,
    best_mb: f64,
}

impl Task<'_> {
    /// One point of the curve after `after` runs.
    fn point(&self, after: usize, rows_added: usize, refit_s: f64, by: &BTreeMap<&str, Tracking>) -> PracticePoint {
        let pooled_over = |names: &[&str]| -> Option<f64> {
            let ts: Option<Vec<&Tracking>> = names.iter().map(|r| by.get(r)).collect();
            ts.filter(|ts| !ts.is_empty()).map(|ts| pooled_rmse(&ts))
        };
        PracticePoint {
            after_runs: after,
            rows_added,
            refit_s,
            rmse_rad: by.iter().map(|(r, t)| (r.to_string(), t.rmse_rad)).collect(),
            practised_rmse_rad: pooled_over(&self.practised),
            held_out_rmse_rad: pooled_over(&self.others),
        }
    }

    /// Whether an RMSE on the practised references beats the best model-based
    /// baseline (never, without a model-based baseline in the run).
    fn beats(&self, r: Option<f64>) -> bool {
        self.best_mb.is_finite() && r.is_some_and(|r| r < self.best_mb)
    }
}

/// A learner's training set as it grows by its practice runs.
struct Grown {
    data: Dataset,
    /// A residual learner's base torque on every row of `data` (n × 7; empty for a plain one).
    base: Vec<f64>,
    train: Vec<usize>,
    val: Vec<usize>,
    /// The next episode id.
    episode: u32,
    /// Practice runs so far (every `VALIDATION_EVERY`-th validates).
    runs: usize,
    rows_added: usize,
}

impl Grown {
    fn new(l: &Learner, t: &Training) -> Grown {
        Grown {
            data: if l.residual { t.residual.clone() } else { t.plain.clone() },
            base: if l.residual { t.base_all.to_vec() } else { Vec::new() },
            train: t.train.to_vec(),
            val: t.val.to_vec(),
            episode: t.plain.episode.iter().copied().max().map_or(0, |e| e + 1),
            runs: 0,
            rows_added: 0,
        }
    }

    /// Adds a practice run's measured rows as one episode, aligned for the
    /// preview like the generated rows (residual learners get u minus the base).
    fn add(&mut self, l: &Learner, training: &Training, ro: &crate::control::Rollout, plant: &mut Plant, seed: u64) {
        self.runs += 1;
        let measured = measure_rollout(training.data, ro, seed, self.runs as u64, self.episode);
        let rows = crate::data::align(&measured, training.preview_s, 1.0 / training.data.record_rate_hz);
        let start = self.data.len();
        let mut b = [0.0; NJ];
        for i in 0..rows.len() {
            let (q, qd, qdd) = rows.state(i);
            let mut t: [f64; NJ] = rows.target(i).try_into().expect("7 targets");
            if l.residual {
                training.base.torque(plant, &q, &qd, &qdd, &mut b);
                for j in 0..NJ {
                    t[j] -= b[j];
                }
                self.base.extend_from_slice(&b);
            }
            self.data.push(&q, &qd, &qdd, &t, self.episode);
        }
        let idx = start..self.data.len();
        if self.runs.is_multiple_of(VALIDATION_EVERY) {
            self.val.extend(idx);
        } else {
            self.train.extend(idx);
        }
        self.rows_added += rows.len();
        self.episode += 1;
    }
}

/// Practises every learner (see the module docs); `on_run(model, run,
/// reference, rollout)` sees every practice run.
#[allow(clippy::too_many_arguments)]
pub fn practise(
    section: &PracticeSection,
    training: &Training,
    references: &[(String, Sampled)],
    first: &BTreeMap<String, BTreeMap<String, Tracking>>,
    learners: &[Learner],
    lp: &mut Loop,
    seed: u64,
    on_run: &mut dyn FnMut(&str, usize, &str, &crate::control::Rollout) -> anyhow::Result<()>,
) -> anyhow::Result<PracticeResult> {
    let practised = section.practised(references);
    let others: Vec<&str> = references.iter().map(|(n, _)| n.as_str()).filter(|n| !practised.contains(n)).collect();
    let best_mb = crate::control::MODEL_BASED
        .iter()
        .filter_map(|b| {
            let ts: Option<Vec<&Tracking>> = practised.iter().map(|r| first.get(*b).and_then(|m| m.get(*r))).collect();
            ts.map(|ts| pooled_rmse(&ts))
        })
        .fold(f64::INFINITY, f64::min);
    let task = Task { section, training, references, practised, others, best_mb };
    let mut learned = BTreeMap::new();
    for l in learners {
        let initial: BTreeMap<&str, Tracking> = references
            .iter()
            .filter_map(|(n, _)| first.get(&l.name).and_then(|m| m.get(n)).map(|t| (n.as_str(), t.clone())))
            .collect();
        learned.insert(l.name.clone(), practise_one(&task, l, &initial, lp, seed, on_run)?);
    }
    Ok(PracticeResult {
        runs: section.runs,
        references: task.practised.iter().map(|r| r.to_string()).collect(),
        held_out_references: task.others.iter().map(|r| r.to_string()).collect(),
        best_model_based_rmse_rad: best_mb,
        learners: learned,
    })
}

/// One learner's practice: `runs` rounds of practice runs, refit, evaluation
/// on every reference; stops at a divergence. Returns its curve and summary.
fn practise_one(
    task: &Task,
    l: &Learner,
    initial: &BTreeMap<&str, Tracking>,
    lp: &mut Loop,
    seed: u64,
    on_run: &mut dyn FnMut(&str, usize, &str, &crate::control::Rollout) -> anyhow::Result<()>,
) -> anyhow::Result<Practised> {
    let mut grown = Grown::new(l, task.training);
    let mut model: Option<FittedModel> = None;
    let mut curve = vec![task.point(0, 0, 0.0, initial)];
    let mut beat = if task.beats(curve[0].practised_rmse_rad) { Some(0) } else { None };
    let mut stopped: Option<String> = None;
    'runs: for k in 1..=task.section.runs {
        // practice: track each practised reference with the current model, keep what was measured
        for rname in &task.practised {
            let (_, r) = task.references.iter().find(|(n, _)| n == rname).expect("checked name");
            let m = model.as_ref().unwrap_or(l.model);
            let ff = if l.residual { Feedforward::Residual(m, task.training.base) } else { Feedforward::Model(m) };
            let ro = run_closed_loop(lp.plant, r, &lp.settings, &ff, &l.name);
            on_run(&l.name, k, rname, &ro)?;
            if let Some((at, msg)) = &ro.diverged {
                stopped = Some(format!("practice run {k} on {rname} diverged at t = {at:.3} s: {msg}"));
                break 'runs;
            }
            grown.add(l, task.training, &ro, lp.plant, seed);
        }
        let t = Instant::now();
        let m = if l.null {
            l.model.clone()
        } else {
            let fd = if l.residual {
                FitData::with_base(&grown.data, &grown.base, &grown.train, &grown.val)
            } else {
                FitData::new(&grown.data, &grown.train, &grown.val)
            };
            crate::learn::cache::fit_with(l.cache, &l.params, &fd, seed, None)
                .map(|(m, _)| m)
                .map_err(|e| anyhow::anyhow!("refitting {} after practice run {k} (seed {seed}): {e}", l.name))?
        };
        let refit_s = t.elapsed().as_secs_f64();
        let m = model.insert(m);
        // evaluate on every reference
        let ff = if l.residual { Feedforward::Residual(m, task.training.base) } else { Feedforward::Model(m) };
        let mut by: BTreeMap<&str, Tracking> = BTreeMap::new();
        for (n, r) in task.references {
            let ro = run_closed_loop(lp.plant, r, &lp.settings, &ff, &l.name);
            if let Some((at, msg)) = &ro.diverged {
                stopped = Some(format!("after practice run {k}, {n} diverged at t = {at:.3} s: {msg}"));
                break 'runs;
            }
            by.insert(n.as_str(), tracking(&ro, r));
        }
        let pk = task.point(k, grown.rows_added, refit_s, &by);
        if beat.is_none() && task.beats(pk.practised_rmse_rad) {
            beat = Some(k);
        }
        curve.push(pk);
    }
    Ok(summary(task, curve, beat, stopped))
}

/// A learner's curve with its summary: runs to beat the best model-based
/// baseline, the final improvement, the change on the practised and held-out references.
fn summary(task: &Task, curve: Vec<PracticePoint>, beat: Option<usize>, stopped: Option<String>) -> Practised {
    let (first, last) = (&curve[0], curve.last().expect("the point before practice"));
    let change = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if a > 0.0 && curve.len() > 1 => Some(b / a - 1.0),
        _ => None,
    };
    Practised {
        runs_to_beat_best_model_based: beat,
        improvement_over_best_model_based: last.practised_rmse_rad.map(|r| task.best_mb / r).filter(|x| x.is_finite()),
        practised_change: change(first.practised_rmse_rad, last.practised_rmse_rad),
        held_out_change: change(first.held_out_rmse_rad, last.held_out_rmse_rad),
        stopped,
        curve,
    }
}
