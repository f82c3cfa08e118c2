//! One seed of `harness run`, as named phases: training data from the seed
//! and an episode-wise split ([`data_phase`]), the model-based baselines
//! identified on the training episodes ([`baselines_phase`]), the learned
//! models (plain and residual) fitted on the same episodes and scored on the
//! held-out ones ([`fit_phase`]), one paper-protocol split of the SARCOS data
//! ([`sarcos_phase`]), then the phases along the evaluation references in
//! [`crate::eval::loops`]: coverage and feedforward accuracy, the closed loop
//! of every controller on every reference, the scores, practice. Returns plain
//! JSON values; `aggregate` combines the seeds.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::Context as _;
use serde_json::{json, Map, Value};

use crate::control::baselines::FrictionCompensation;
use crate::control::identified::{identify_delay, DelayFit, IdentifiedModel};
use crate::control::{Base, Rollout};
use crate::data::generate::{generate, rigid_body_rows, GenerateOptions};
use crate::data::metrics::variance_per_joint;
use crate::data::split::EpisodeSplit;
use crate::data::{self, split_episodes, Dataset, SplitKind, NJ};
use crate::eval::loops;
use crate::eval::run::RunPlan;
use crate::eval::scores::{learned, nmse_json, Learned, Source};
use crate::learn::{FitData, FittedModel, Predictor, ProgressFn};
use crate::sim::arm::SerialArm;
use crate::sim::plant::Plant;

/// What one seed produced.
pub struct SeedOutcome {
    pub seed: u64,
    /// Per-seed report values (no wall times: the same seed gives the same values).
    pub values: Value,
    /// Wall times per stage, s.
    pub timing: BTreeMap<String, f64>,
    /// Closed-loop cost per controller (first reference).
    pub loop_timing: Map<String, Value>,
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
    /// Cores no other seed will use while this one runs (its closed loops
    /// then share them; the numbers do not depend on it).
    pub spare_threads: usize,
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
        log: &mut Map<String, Value>,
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
        log.insert(name.to_string(), json!(status));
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
    /// `offline.sim` entries of rigid_body, rigid_body_friction and rigid_body_identified.
    pub offline: Map<String, Value>,
    /// Whether residual models learn on top of `identified` (else the nominal model).
    pub on_identified: bool,
    /// `SeedData::ds` with the targets u − base.
    pub residual: Dataset,
    /// The base's torque on the test rows (n × 7).
    pub base_test: Vec<f64>,
}

impl Baselines {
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
    pub offline: Map<String, Value>,
    /// Their predictions on the test rows.
    pub trace: OfflineTrace,
}

/// Runs the pipeline for one seed. `references` are built once for all seeds.
pub fn run_seed(cx: &SeedContext, suite: &crate::eval::run::Suite) -> anyhow::Result<SeedOutcome> {
    let (references, sarcos) = (&suite.references[..], suite.sarcos.as_ref());
    let keep_traces = cx.keep_traces;
    let mut timing = BTreeMap::new();
    let (mut plant, error) = training_plant(cx)?;
    let d = data_phase(cx, &mut plant, &mut timing)?;
    let base = baselines_phase(cx, &mut plant, &d)?;
    let mut fit_cache = Map::new();
    let fits = fit_phase(cx, &d, &base, &suite.external, &mut timing, &mut fit_cache)?;
    let sarcos = sarcos
        .map(|s| sarcos_phase(cx, s, suite.sarcos_is_test_file, &suite.external, &mut timing, &mut fit_cache))
        .transpose()?;
    // the closed loop runs on the plant after `[evaluation.drift]` (the same plant without drift)
    let mut loop_plant = if cx.plan.evaluation.drift.enabled {
        let mut cfg = cx.plan.loop_plant.clone();
        cfg.nominal_error = error.clone();
        Plant::new(cx.arm, cfg)?
    } else {
        plant
    };
    let (all, drawn) = loops::seed_references(cx, &mut loop_plant, references, &mut timing)?;
    let named = references.len();
    let along = loops::along_references(cx, &mut loop_plant, &all, named, &d, &base, &fits)?;
    let mut closed = loops::closed_loops(cx, &mut loop_plant, &all, named, &d, &base, &fits, &mut timing)?;
    // the verdict's references: the drawn ones when there are any
    let verdict_refs = if drawn.is_empty() { 0..named } else { named..all.len() };
    let scores = loops::scores(&closed, &fits, &base, verdict_refs)?;
    let (tracking_named, improvement_named) = if drawn.is_empty() {
        (Value::Null, Value::Null)
    } else {
        let s = loops::scores(&closed, &fits, &base, 0..named)?;
        (Value::Object(s.pooled), s.improvement)
    };
    let (mut by_reference, mut coverage) = (std::mem::take(&mut closed.by_reference), along.coverage);
    let drawn_v = loops::drawn_value(&drawn, &mut by_reference, &mut coverage);
    let mut practice_trails = Vec::new();
    let practice = loops::practice_phase(cx, &mut loop_plant, references, &d, &base, &fits, &closed, &mut |t| {
        if keep_traces {
            practice_trails.push(t);
        }
    })?;
    if let Some(s) = practice.seconds {
        timing.insert("practice".into(), s);
    }
    let mut sim = base.offline;
    sim.extend(fits.offline);
    let (sarcos_v, sarcos_trace) = match sarcos {
        Some((v, t)) => (Some(v), Some(t)),
        None => (None, None),
    };
    let values = json!({
        "seed": cx.seed,
        "data": {
            "rows": d.ds.len(),
            "episodes": d.episodes.episodes,
            "train_rows": d.train().len(),
            "validation_rows": d.val().len(),
            "test_rows": d.test.len(),
            "validation_episodes": d.episodes.val_episodes,
            "test_episodes": d.episodes.test_episodes,
        },
        "tracking": scores.pooled,
        "tracking_by_reference": by_reference,
        "improvement": scores.improvement,
        "tracking_named": tracking_named,
        "improvement_named": improvement_named,
        "drawn": drawn_v,
        "offline": {"sim": sim, "sarcos": sarcos_v, "reference": along.feedforward},
        "coverage": coverage,
        "practice": practice.value,
        "ilc": std::mem::take(&mut closed.ilc),
        "identified": {
            "rigid_body_friction": serde_json::to_value(&base.friction)?,
            "rigid_body_identified": serde_json::to_value(&base.identified)?,
            "residual_base": if base.on_identified { "identified" } else { "nominal" },
            "preview": {
                "preview_s": d.preview_s,
                "auto": d.delay.is_some(),
                "delay_search": d.delay,
                "plant_lag_s": cx.plan.plant.nonlinearity.lag.map(|t| t.iter().sum::<f64>() / NJ as f64),
            },
        },
        "nominal_error": error,
        "fit_cache": fit_cache,
    });
    let traces = keep_traces.then(|| Traces {
        offline: std::iter::once(fits.trace).chain(sarcos_trace).collect(),
        practice: practice_trails,
    });
    Ok(SeedOutcome {
        seed: cx.seed,
        values,
        timing,
        loop_timing: closed.loop_timing,
        data: d.ds,
        // a null-model control fitted nothing: no model files
        models: if fits.null { Vec::new() } else { fits.models },
        rollouts: closed.first_rollouts,
        traces,
    })
}

/// The plant the seed's training data come from, with the seed's draw of
/// the nominal description's error (returned too: the loop plant gets it).
pub fn training_plant(cx: &SeedContext) -> anyhow::Result<(Plant, Option<crate::sim::nominal::NominalError>)> {
    let error = cx.plan.nominal_error.draw(cx.arm, cx.seed);
    let mut cfg = cx.plan.plant.clone();
    cfg.nominal_error = error.clone();
    Ok((Plant::new(cx.arm, cfg)?, error))
}

/// Phase 1: generate the seed's data, hold out whole episodes for test and
/// validation, compute the nominal rigid body's torque and the residual targets.
pub fn data_phase(cx: &SeedContext, plant: &mut Plant, timing: &mut BTreeMap<String, f64>) -> anyhow::Result<SeedData> {
    let (plan, seed) = (cx.plan, cx.seed);
    let t = Instant::now();
    cx.stage(&format!("generating {} rows of training data", plan.data.rows));
    let raw = generate(plan.data, plant, &GenerateOptions { rows: plan.data.rows, seed }, &mut |_, _| {})
        .with_context(|| format!("generating data for {} (seed {seed})", plan.source.display()))?;
    timing.insert("generate".into(), t.elapsed().as_secs_f64());
    let split = |ds: &Dataset| {
        split_episodes(&ds.episode, seed, plan.evaluation.sim_test_fraction)
            .with_context(|| format!("splitting the training data of {}", plan.source.display()))
    };
    let raw_episodes = split(&raw)?;
    let dt = 1.0 / plan.data.record_rate_hz;
    let c = plan.controller;
    let (preview_s, delay) = match &c.preview_s {
        crate::control::Preview::Seconds(s) => (*s, None),
        _ => {
            let t = Instant::now();
            let (desc, armature) = plant.nominal_description();
            let g = plant.config().gravity;
            let f = identify_delay(
                desc,
                armature,
                g,
                &raw,
                &raw_episodes.split.train,
                dt,
                c.friction_smoothing_velocity,
                c.identification_ridge,
                DELAY_SEARCH_ROWS,
            )
            .context("identifying the command-to-response delay for preview_s = \"auto\"")?;
            timing.insert("identify_delay".into(), t.elapsed().as_secs_f64());
            cx.stage(&format!("preview: identified delay {:.0} ms", 1e3 * f.delay_s));
            (f.delay_s, Some(f))
        }
    };
    // every row pairs the command at t with the state at t + preview; the same episodes stay out
    let (ds, episodes) = if preview_s > 0.0 {
        let ds = crate::data::align(&raw, preview_s, dt);
        let e = split(&ds)?;
        anyhow::ensure!(
            e.test_episodes == raw_episodes.test_episodes,
            "aligning the rows for the preview changed the held-out episodes"
        );
        (ds, e)
    } else {
        (raw, raw_episodes)
    };
    let sp = &episodes.split;
    let test = ds.subset(&sp.test);
    let train_y: Vec<f64> = sp.train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let var = variance_per_joint(&train_y);
    let rb_test = rigid_body_rows(plant, &test);
    Ok(SeedData { ds, episodes, test, var, rb_test, preview_s, delay })
}

/// Training rows the delay search fits on, per candidate.
const DELAY_SEARCH_ROWS: usize = 3000;

/// Phase 2: friction identified on the training rows over the nominal model
/// (`rigid_body_friction`), the rigid body's inertial parameters with friction
/// (`rigid_body_identified`); all three model-based baselines scored on the
/// held-out episodes; the residual targets.
pub fn baselines_phase(cx: &SeedContext, plant: &mut Plant, d: &SeedData) -> anyhow::Result<Baselines> {
    let c = cx.plan.controller;
    let friction = FrictionCompensation::identify(plant, &d.ds, d.train(), c.friction_smoothing_velocity)
        .context("identifying friction for rigid_body_friction")?;
    let (desc, armature) = plant.nominal_description();
    let identified = IdentifiedModel::identify(
        desc,
        armature,
        plant.config().gravity,
        &d.ds,
        d.train(),
        c.friction_smoothing_velocity,
        c.identification_ridge,
    )
    .context("identifying the rigid body's parameters for rigid_body_identified")?;
    let mut offline = Map::new();
    offline.insert("rigid_body".into(), nmse_json(&d.rb_test, &d.test.targets, &d.var));
    let mut rbf_test = d.rb_test.clone();
    for (k, &i) in d.episodes.split.test.iter().enumerate() {
        let qd: [f64; NJ] = std::array::from_fn(|j| d.ds.input(i)[NJ + j]);
        let mut tau: [f64; NJ] = std::array::from_fn(|j| d.rb_test[k * NJ + j]);
        friction.add_to(&qd, &mut tau);
        rbf_test[k * NJ..(k + 1) * NJ].copy_from_slice(&tau);
    }
    offline.insert("rigid_body_friction".into(), nmse_json(&rbf_test, &d.test.targets, &d.var));
    let all: Vec<usize> = (0..d.test.len()).collect();
    let id_test = identified.predict_rows(&d.test, &all);
    offline.insert("rigid_body_identified".into(), nmse_json(&id_test, &d.test.targets, &d.var));
    let on_identified = cx.plan.models.residual_base == "identified";
    let every: Vec<usize> = (0..d.ds.len()).collect();
    let base_all = if on_identified { identified.predict_rows(&d.ds, &every) } else { rigid_body_rows(plant, &d.ds) };
    let mut residual = d.ds.clone();
    for (t, r) in residual.targets.iter_mut().zip(&base_all) {
        *t -= r;
    }
    let base_test = if on_identified { id_test } else { d.rb_test.clone() };
    Ok(Baselines { friction, identified, offline, on_identified, residual, base_test })
}

/// Phase 3: every learned controller of the plan fitted on the training
/// episodes (residual twins on u − base) and scored on the held-out ones.
pub fn fit_phase(
    cx: &SeedContext,
    d: &SeedData,
    base: &Baselines,
    external: &crate::eval::external::Externals,
    timing: &mut BTreeMap<String, f64>,
    cache_log: &mut Map<String, Value>,
) -> anyhow::Result<Fits> {
    let (plan, seed) = (cx.plan, cx.seed);
    let list = learned(plan);
    let mut models = Vec::new();
    let mut scores = OfflineScores::new(cx, d, base);
    if plan.null_models {
        // a model that learned nothing predicts zero: a plain one leaves PD
        // alone, a residual its base (practice, if any, keeps it at zero)
        for l in &list {
            let Some(kind) = l.kind() else { continue };
            scores.add(&l.name(), vec![0.0; d.test.targets.len()], l.residual);
            models.push((l.name(), FittedModel::null(kind, plan.models.params(kind))));
        }
    } else {
        let fd = FitData::new(&d.ds, d.train(), d.val());
        let fd_res = FitData::new(&base.residual, d.train(), d.val());
        let nfit = list.iter().filter(|l| l.kind().is_some()).count();
        for (i, l) in list.iter().enumerate() {
            let Some(kind) = l.kind() else { continue };
            let name = l.name();
            cx.stage(&format!("fitting {name} on {} rows ({}/{nfit})", fd.n(), i + 1));
            let t = Instant::now();
            let m = cx
                .fit(&name, &plan.models.params(kind), if l.residual { &fd_res } else { &fd }, cache_log)
                .with_context(|| format!("fitting {name} (seed {seed})"))?;
            timing.insert(format!("fit.{name}"), t.elapsed().as_secs_f64());
            if let Some(p) = m.picked() {
                cx.stage(&format!("{name}: picked by validation {p}"));
            }
            scores.add(&name, m.predict_dataset(&d.test), l.residual);
            models.push((name, m));
        }
    }
    let external = external_phase(cx, d, external, &list, &mut scores, timing)?;
    Ok(Fits { list, models, external, null: plan.null_models, offline: scores.entries, trace: scores.trace })
}

/// The learned controllers' offline scores on the held-out episodes, added
/// one model at a time: `offline.sim` entries and, when the recording keeps
/// them, the predictions.
struct OfflineScores<'a> {
    d: &'a SeedData,
    base: &'a Baselines,
    /// What a residual model is also scored on: what it was fitted to, u −
    /// base on the held-out rows, as % of that target's variance on the
    /// training rows (a residual of zero scores ≥ 100).
    residual_test: Dataset,
    residual_var: [f64; NJ],
    keep: bool,
    entries: Map<String, Value>,
    trace: OfflineTrace,
}

impl<'a> OfflineScores<'a> {
    fn new(cx: &SeedContext, d: &'a SeedData, base: &'a Baselines) -> OfflineScores<'a> {
        let train: Vec<f64> = d.train().iter().flat_map(|&i| base.residual.target(i).to_vec()).collect();
        let truth = if cx.keep_traces { d.test.targets.clone() } else { Vec::new() };
        OfflineScores {
            d,
            base,
            residual_test: base.residual.subset(&d.episodes.split.test),
            residual_var: variance_per_joint(&train),
            keep: cx.keep_traces,
            entries: Map::new(),
            trace: OfflineTrace { source: "sim", truth, predictions: Vec::new() },
        }
    }

    /// Scores `name` from its predictions of the test rows (a residual
    /// model's without its base, which is added here).
    fn add(&mut self, name: &str, mut pred: Vec<f64>, residual: bool) {
        let own = residual.then(|| nmse_json(&pred, &self.residual_test.targets, &self.residual_var));
        if residual {
            for (p, r) in pred.iter_mut().zip(&self.base.base_test) {
                *p += r;
            }
        }
        let mut entry = nmse_json(&pred, &self.d.test.targets, &self.d.var);
        if let Some(r) = own {
            entry["residual_nmse_mean"] = r["nmse_mean"].clone();
            entry["residual_nmse_per_joint"] = r["nmse_per_joint"].clone();
        }
        self.entries.insert(name.to_string(), entry);
        if self.keep {
            self.trace.predictions.push((name.to_string(), pred));
        }
    }
}

/// The external models of `list` for this seed, scored on the held-out
/// episodes like the fitted ones; in a null-model control run they predict zero.
fn external_phase(
    cx: &SeedContext,
    d: &SeedData,
    external: &crate::eval::external::Externals,
    list: &[Learned],
    scores: &mut OfflineScores,
    timing: &mut BTreeMap<String, f64>,
) -> anyhow::Result<Vec<(String, std::sync::Arc<dyn Predictor>)>> {
    let (plan, seed) = (cx.plan, cx.seed);
    let mut ext: Vec<(String, std::sync::Arc<dyn Predictor>)> = Vec::new();
    for l in list {
        let Source::External { index, name } = &l.source else { continue };
        let m = external.model(*index, seed);
        let (model, pred): (std::sync::Arc<dyn Predictor>, Vec<f64>) = if plan.null_models {
            let kind = crate::learn::ModelKind::Linear;
            (std::sync::Arc::new(FittedModel::null(kind, plan.models.params(kind))), vec![0.0; d.test.targets.len()])
        } else {
            let t = Instant::now();
            let pred = m.try_predict_dataset(&d.test).with_context(|| format!("scoring {name} (seed {seed})"))?;
            timing.insert(format!("predict.{name}"), t.elapsed().as_secs_f64());
            if let Some(i) = pred.iter().position(|v| !v.is_finite()) {
                anyhow::bail!(
                    "external model '{name}' ({}) returned a non-finite torque for held-out row {} (seed {seed}), joint {}",
                    m.path.display(),
                    i / NJ,
                    i % NJ + 1
                );
            }
            (m.clone(), pred)
        };
        scores.add(name, pred, l.residual);
        ext.push((name.clone(), model));
    }
    Ok(ext)
}

/// The `offline.sarcos` entry of a `sarcos_onnx` model when the SARCOS file
/// is not the test file: not scored.
pub const IN_SAMPLE: &str = "refused: in-sample (the SARCOS file is not sarcos_inv_test, and sarcos_onnx models are trained on the SARCOS training file; give --sarcos .../sarcos_inv_test.mat)";

/// Phase 4: one paper-protocol random split of the SARCOS data per seed,
/// every plain kind fitted and scored (no rigid-body model of the real arm,
/// so no residual twins).
pub fn sarcos_phase(
    cx: &SeedContext,
    sds: &Dataset,
    test_file: bool,
    external: &crate::eval::external::Externals,
    timing: &mut BTreeMap<String, f64>,
    cache_log: &mut Map<String, Value>,
) -> anyhow::Result<(Value, OfflineTrace)> {
    let (plan, seed) = (cx.plan, cx.seed);
    let sp = data::split(sds.len(), SplitKind::Random, seed, 0).context("splitting the SARCOS data")?;
    let sfd = FitData::new(sds, &sp.train, &sp.val);
    let stest = sds.subset(&sp.test);
    let ty: Vec<f64> = sp.train.iter().flat_map(|&i| sds.target(i).to_vec()).collect();
    let svar = variance_per_joint(&ty);
    let mut m = Map::new();
    let truth = if cx.keep_traces { stest.targets.clone() } else { Vec::new() };
    let mut trace = OfflineTrace { source: "sarcos", truth, predictions: Vec::new() };
    for &k in &plan.models.fit {
        if plan.null_models {
            let pred = vec![0.0; stest.targets.len()];
            m.insert(k.name().into(), nmse_json(&pred, &stest.targets, &svar));
            if cx.keep_traces {
                trace.predictions.push((k.name().to_string(), pred));
            }
            continue;
        }
        cx.stage(&format!("fitting {k} on {} SARCOS rows", sfd.n()));
        let t = Instant::now();
        let fm = cx
            .fit(&format!("sarcos.{k}"), &plan.models.params(k), &sfd, cache_log)
            .with_context(|| format!("fitting {k} on SARCOS (seed {seed})"))?;
        timing.insert(format!("sarcos.{k}"), t.elapsed().as_secs_f64());
        let pred = fm.predict_dataset(&stest);
        m.insert(k.name().into(), nmse_json(&pred, &stest.targets, &svar));
        if cx.keep_traces {
            trace.predictions.push((k.name().to_string(), pred));
        }
    }
    // an external model is scored on the same rows when the entry names a SARCOS file
    for (index, e) in plan.models.external.iter().enumerate() {
        let Some(em) = external.sarcos(index, seed) else {
            m.insert(e.name.clone(), json!("not given (no sarcos_onnx)"));
            continue;
        };
        if !test_file {
            // the rows may be the very ones it was trained on
            m.insert(e.name.clone(), json!(IN_SAMPLE));
            continue;
        }
        let pred = if plan.null_models {
            vec![0.0; stest.targets.len()]
        } else {
            let p = em
                .try_predict_dataset(&stest)
                .with_context(|| format!("scoring {} on SARCOS (seed {seed})", e.name))?;
            if let Some(i) = p.iter().position(|v| !v.is_finite()) {
                anyhow::bail!(
                    "external model '{}' ({}) returned a non-finite torque for SARCOS test row {} (seed {seed})",
                    e.name,
                    em.path.display(),
                    i / NJ
                );
            }
            p
        };
        m.insert(e.name.clone(), nmse_json(&pred, &stest.targets, &svar));
        if cx.keep_traces {
            trace.predictions.push((e.name.clone(), pred));
        }
    }
    Ok((Value::Object(m), trace))
}
