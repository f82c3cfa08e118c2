//! What the phases of one seed read and produce: the seed's context, its
//! data, baselines and fits as typed values, what it hands back, and the
//! suite every seed shares. The phases ([`crate::eval::seed`],
//! [`crate::eval::fits`], [`crate::eval::loops`]) import these types and
//! never each other's.

use std::collections::BTreeMap;

use crate::control::baselines::FrictionCompensation;
use crate::control::delay::DelayFit;
use crate::control::identified::IdentifiedModel;
use crate::control::{Base, Rollout};
use crate::data::motion::Sampled;
use crate::data::split::EpisodeSplit;
use crate::data::{Dataset, NJ};
use crate::eval::plan::RunPlan;
use crate::eval::scores::Learned;
use crate::learn::{FitData, FittedModel, Predictor, ProgressFn};
use crate::sim::arm::SerialArm;

/// What one seed produced.
pub struct SeedOutcome {
    pub seed: u64,
    /// Per-seed report values (no wall times: the same seed gives the same values).
    pub values: crate::eval::results::SeedResult,
    /// Wall times per stage, s.
    pub timing: BTreeMap<String, f64>,
    /// Closed-loop cost per controller (first reference).
    pub loop_timing: BTreeMap<String, crate::eval::results::LoopTiming>,
    /// The training data and fitted models (saved for the first seed).
    pub data: Dataset,
    pub models: Vec<(String, FittedModel)>,
    /// Rollouts on the first reference, one per controller.
    pub rollouts: Vec<Rollout>,
    /// What the recording shows besides the rollouts (kept when asked for).
    pub traces: Option<Traces>,
}

/// Held-out predictions and practice paths of one seed, for the recording.
#[derive(Default)]
pub struct Traces {
    /// Per data set ("sim", then "sarcos"): the true torques (n × 7) and each model's predictions.
    pub offline: Vec<OfflineTrace>,
    /// Every practice run's end-effector path.
    pub practice: Vec<PracticeTrace>,
}

/// Predicted against true torques of one data set's held-out rows.
pub struct OfflineTrace {
    /// "sim" or "sarcos".
    pub source: &'static str,
    pub truth: Vec<f64>,
    /// (model, predictions n × 7), in fit order.
    pub predictions: Vec<(String, Vec<f64>)>,
}

/// The end-effector path of one practice run.
pub struct PracticeTrace {
    pub model: String,
    /// Practice run number, from 1.
    pub run: usize,
    pub reference: String,
    pub ee: Vec<[f64; 3]>,
}

/// What every phase of a seed reads.
pub struct SeedContext<'a> {
    pub plan: &'a RunPlan<'a>,
    pub arm: &'a SerialArm,
    pub seed: u64,
    pub quiet: bool,
    pub progress: Option<ProgressFn<'a>>,
    /// Keep what the recording shows ([`Traces`]; the first seed's, when recording).
    pub keep_traces: bool,
    /// Keep the first reference's rollouts (the first seed's: the figures,
    /// the recording and `loop_timing` show them), so they run even where
    /// loop records hold their figures.
    pub keep_rollouts: bool,
    /// Cores no other seed will use while this one runs (its closed loops
    /// then share them; the numbers do not depend on it).
    pub spare_threads: usize,
    /// How many of the seed's loop figures there were and how many came from loop records.
    pub loop_records: LoopRecordCount,
}

/// The loop figures of a seed (rollouts, `offline.reference` nMSEs) and how
/// many of them were read from loop records ([`crate::eval::loop_cache`]).
#[derive(Debug, Default)]
pub struct LoopRecordCount {
    pub figures: std::sync::atomic::AtomicUsize,
    pub read: std::sync::atomic::AtomicUsize,
}

impl SeedContext<'_> {
    /// A progress line naming the seed (nothing with `--quiet`), or the
    /// plan's observer told.
    pub fn stage(&self, msg: &str) {
        match self.plan.observer {
            Some(o) => o.stage(self.seed, msg),
            None if !self.quiet => eprintln!("[seed {}] {msg}", self.seed),
            None => {}
        }
    }

    /// A warning naming the seed, shown even with `--quiet`.
    pub fn warn(&self, msg: &str) {
        match self.plan.observer {
            Some(o) => o.warn(self.seed, msg),
            None => eprintln!("[seed {}] warning: {msg}", self.seed),
        }
    }

    /// Fits `name` through the plan's fit cache (if any), says where the
    /// model came from, and records it in `log` (`fit_cache` of the seed's
    /// values). A cache that cannot be written or an entry that does not
    /// read back is said even with `--quiet`; neither stops the run.
    pub fn fit(
        &self,
        name: &str,
        params: &crate::learn::ModelParams,
        data: &FitData,
        log: &mut std::collections::BTreeMap<String, String>,
    ) -> Result<FittedModel, crate::learn::FitError> {
        use crate::learn::cache::{fit_with, Source};
        let (m, src) = fit_with(self.plan.cache.as_ref(), params, data, self.seed, self.progress)?;
        let warn = |msg: String| self.warn(&msg);
        let status = match src {
            Source::Uncached => "fitted".to_string(),
            Source::Cached => {
                self.stage(&format!("{name}: from the fit cache"));
                "cached".to_string()
            }
            Source::Fitted { stored: Ok(()) } => "fitted, stored in the cache".to_string(),
            Source::Fitted { stored: Err(e) } => {
                warn(format!("{name}: not stored in the fit cache: {e}"));
                format!("fitted, not stored: {e}")
            }
            Source::Refitted { corrupt, stored } => {
                warn(format!("{name}: the fit-cache entry was unusable ({corrupt}); refitted"));
                match stored {
                    Ok(()) => format!("refitted, entry unusable ({corrupt}) and replaced"),
                    Err(e) => format!("refitted, entry unusable ({corrupt}), not stored: {e}"),
                }
            }
        };
        log.insert(name.to_string(), status);
        Ok(m)
    }
}

/// Phase 1: the seed's training data, aligned for the feedforward's preview
/// (state at t + preview, command at t) and split by whole episodes, with the
/// nominal rigid body's torque of the test rows.
pub struct SeedData {
    pub ds: Dataset,
    pub episodes: EpisodeSplit,
    /// The held-out test episodes' rows.
    pub test: Dataset,
    /// Per-joint variance of the training targets (the nMSE's denominator).
    pub var: [f64; NJ],
    /// Nominal rigid-body torque of the test rows (n × 7).
    pub rb_test: Vec<f64>,
    /// The preview every feedforward uses, s (`[controller] preview_s`, resolved).
    pub preview_s: f64,
    /// How "auto" picked it.
    pub delay: Option<DelayFit>,
    /// The desired state at each row's state time (n × 21, realigned like
    /// the inputs): what the excitation controller tracked there.
    pub desired: Vec<f64>,
    /// Each row's time (its command's) since its episode's first row, s.
    pub t: Vec<f64>,
}

impl SeedData {
    pub fn train(&self) -> &[usize] {
        &self.episodes.split.train
    }
    pub fn val(&self) -> &[usize] {
        &self.episodes.split.val
    }
}

/// Phase 2: the model-based baselines identified on the training episodes,
/// with their offline scores on the held-out episodes, and the residual
/// models' targets u minus the `[models] residual_base`.
pub struct Baselines {
    pub friction: FrictionCompensation,
    pub identified: IdentifiedModel,
    /// `identified.selection`: how both were picked on validation, what the
    /// physical constraint changed, and whether the fallback was used.
    pub selection: crate::eval::results::BaselineSelection,
    /// `offline.sim` entries of rigid_body, rigid_body_friction and rigid_body_identified.
    pub offline: BTreeMap<String, crate::eval::results::SimScore>,
    /// Whether residual models learn on top of `identified` (else the nominal model).
    pub on_identified: bool,
    /// `SeedData::ds` with the targets u − base.
    pub residual: Dataset,
    /// The base's torque on the test rows (n × 7).
    pub base_test: Vec<f64>,
    /// The base's torque on every row of `residual` (n × 7).
    pub base_all: Vec<f64>,
    /// With `[models] inputs = "desired"`: the rows with the desired state as inputs.
    pub desired: Option<DesiredRows>,
}

/// The rows of [`SeedData::ds`] with the desired state as their inputs
/// (`[models] inputs = "desired"`): what the learned kinds fit and are scored on.
pub struct DesiredRows {
    /// Desired inputs, the torques u.
    pub ds: Dataset,
    /// Desired inputs, u − the base's torque at the desired state.
    pub residual: Dataset,
    /// The held-out rows of `ds`.
    pub test: Dataset,
    /// The base's torque at the desired state of the held-out rows (n × 7).
    pub base_test: Vec<f64>,
    /// The base's torque at the desired state of every row (n × 7).
    pub base_all: Vec<f64>,
}

/// What the learned models fit on and are scored on ([`Baselines::learned_rows`]).
pub struct LearnedRows<'a> {
    /// The rows with the torques u.
    pub plain: &'a Dataset,
    /// The rows with u − base.
    pub residual: &'a Dataset,
    /// The held-out rows of `plain`.
    pub test: &'a Dataset,
    /// The base's torque on `test` (n × 7).
    pub base_test: &'a [f64],
    /// The base's torque on every row of `residual` (n × 7).
    pub base_all: &'a [f64],
}

impl Baselines {
    /// The rows the learned models fit on and are scored on: the measured
    /// state's, or with `[models] inputs = "desired"` the desired state's.
    pub fn learned_rows<'a>(&'a self, d: &'a SeedData) -> LearnedRows<'a> {
        match &self.desired {
            Some(v) => LearnedRows {
                plain: &v.ds,
                residual: &v.residual,
                test: &v.test,
                base_test: &v.base_test,
                base_all: &v.base_all,
            },
            None => LearnedRows {
                plain: &d.ds,
                residual: &self.residual,
                test: &d.test,
                base_test: &self.base_test,
                base_all: &self.base_all,
            },
        }
    }
    /// What the residual models learn on top of.
    pub fn base(&self) -> Base<'_> {
        if self.on_identified {
            Base::Identified(&self.identified)
        } else {
            Base::Nominal
        }
    }
}

/// Phase 3: the learned controllers, fitted, with their offline scores.
pub struct Fits {
    pub list: Vec<Learned>,
    /// (name, model) of the fitted kinds, in the order of `list` (which
    /// names them first); models that predict zero in a null-model control run.
    pub models: Vec<(String, FittedModel)>,
    /// (name, model) of the external models, in the order of `list`.
    pub external: Vec<(String, std::sync::Arc<dyn Predictor>)>,
    /// A null-model control run: `models` predict zero, nothing was fitted (nor refitted in practice).
    pub null: bool,
    /// `offline.sim` entries of the learned models.
    pub offline: BTreeMap<String, crate::eval::results::SimScore>,
    /// Their predictions on the test rows.
    pub trace: OfflineTrace,
}

/// Phase 1: the evaluation suite, built once for every seed, and the SARCOS data.
pub struct Suite {
    /// The named references, in the scenario's order.
    pub references: Vec<(String, Sampled)>,
    pub sarcos: Option<Dataset>,
    /// Whether the SARCOS file is the paper's test file (`sarcos_inv_test.*`):
    /// only then can a `sarcos_onnx` model, trained on the training file as
    /// docs/models.md says, be scored on its rows out of sample.
    pub sarcos_is_test_file: bool,
    /// `[[models.external]]`, loaded.
    pub external: crate::eval::external::Externals,
    /// Wall time of building the references, s.
    pub seconds: f64,
}
