//! Phases 3 and 4 of a seed: the learned controllers fitted on the training
//! episodes and scored on the held-out ones ([`fit_phase`], external models
//! too), and one paper-protocol split of the SARCOS data ([`sarcos_phase`]).
//! In a null-model control run (`--null-models`) the models are the
//! control's ([`crate::eval::null`]).

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::Context as _;

use crate::data::metrics::variance_per_joint;
use crate::data::{self, Dataset, SplitKind, NJ};
use crate::eval::context::{Baselines, Fits, OfflineTrace, SeedContext, SeedData};
use crate::eval::null::{self, NullModels};
use crate::eval::results::{SarcosScore, SimScore};
use crate::eval::scores::{learned, nmse, Learned, Source};
use crate::learn::{FitData, FittedModel, Predictor};

/// Phase 3: every learned controller of the plan fitted on the training
/// episodes (residual twins on u − base) and scored on the held-out ones.
pub fn fit_phase(
    cx: &SeedContext,
    d: &SeedData,
    base: &Baselines,
    external: &crate::eval::external::Externals,
    timing: &mut BTreeMap<String, f64>,
    cache_log: &mut BTreeMap<String, String>,
) -> anyhow::Result<Fits> {
    let (plan, seed) = (cx.plan, cx.seed);
    let list = learned(plan);
    let mut models = Vec::new();
    let mut scores = OfflineScores::new(cx, d, base);
    // the shuffled control fits on targets permuted within the training and validation rows
    let shuffle = |ds: &Dataset| null::shuffled(ds, &[d.train(), d.val()], seed);
    let rows = base.learned_rows(d);
    let shuffled =
        (plan.null_models == Some(NullModels::Shuffled)).then(|| (shuffle(rows.plain), shuffle(rows.residual)));
    let (plain, residual) = match &shuffled {
        Some((p, r)) => (p, r),
        None => (rows.plain, rows.residual),
    };
    let fd = FitData::new(plain, d.train(), d.val());
    // residual twins also get the base's torque on their rows (what a kind's `base_feature` takes)
    let fd_res = FitData::with_base(residual, rows.base_all, d.train(), d.val());
    let nfit = list.iter().filter(|l| l.kind().is_some()).count();
    for (i, l) in list.iter().enumerate() {
        let Some(kind) = l.kind() else { continue };
        let name = l.name();
        let target = if l.residual { rows.residual } else { rows.plain };
        if let Some(c) = null::constant(plan.null_models, target, d.train(), true) {
            // a model that learned nothing: a constant (practice, if any, keeps it)
            scores.add(&name, c.repeat(rows.test.len()), l.residual);
            models.push((name, FittedModel::constant(kind, plan.models.params(kind), c)));
            continue;
        }
        cx.stage(&format!("fitting {name} on {} rows ({}/{nfit})", fd.n(), i + 1));
        let t = Instant::now();
        let m = cx
            .fit(&name, &plan.models.params(kind), if l.residual { &fd_res } else { &fd }, cache_log)
            .with_context(|| format!("fitting {name} (seed {seed})"))?;
        timing.insert(format!("fit.{name}"), t.elapsed().as_secs_f64());
        let pred = m.predict_dataset_with_base(rows.test, l.residual.then_some(rows.base_test));
        scores.add(&name, pred, l.residual);
        if let Some(p) = m.picked() {
            cx.stage(&format!("{name}: picked by validation {p}"));
            scores.entries.get_mut(&name).expect("scored above").picked = Some(p);
        }
        models.push((name, m));
    }
    let external = external_phase(cx, d, base, external, &list, &mut scores, timing)?;
    Ok(Fits { list, models, external, null: plan.null_models.is_some(), offline: scores.entries, trace: scores.trace })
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
    entries: BTreeMap<String, SimScore>,
    trace: OfflineTrace,
}

impl<'a> OfflineScores<'a> {
    fn new(cx: &SeedContext, d: &'a SeedData, base: &'a Baselines) -> OfflineScores<'a> {
        let rows = base.learned_rows(d);
        let train: Vec<f64> = d.train().iter().flat_map(|&i| rows.residual.target(i).to_vec()).collect();
        let truth = if cx.keep_traces { d.test.targets.clone() } else { Vec::new() };
        OfflineScores {
            d,
            base,
            residual_test: rows.residual.subset(&d.episodes.split.test),
            residual_var: variance_per_joint(&train),
            keep: cx.keep_traces,
            entries: BTreeMap::new(),
            trace: OfflineTrace { source: "sim", truth, predictions: Vec::new() },
        }
    }

    /// Scores `name` from its predictions of the test rows (a residual
    /// model's without its base, which is added here).
    fn add(&mut self, name: &str, mut pred: Vec<f64>, residual: bool) {
        let own = residual.then(|| nmse(&pred, &self.residual_test.targets, &self.residual_var));
        if residual {
            for (p, r) in pred.iter_mut().zip(self.base.learned_rows(self.d).base_test) {
                *p += r;
            }
        }
        let mut entry = SimScore::plain(nmse(&pred, &self.d.test.targets, &self.d.var));
        if let Some(r) = own {
            entry.residual_nmse_mean = Some(r.nmse_mean);
            entry.residual_nmse_per_joint = Some(r.nmse_per_joint);
        }
        self.entries.insert(name.to_string(), entry);
        if self.keep {
            self.trace.predictions.push((name.to_string(), pred));
        }
    }
}

/// The external models of `list` for this seed, scored on the held-out
/// episodes like the fitted ones; in a null-model control run they are the control's constant.
fn external_phase(
    cx: &SeedContext,
    d: &SeedData,
    base: &Baselines,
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
        let rows = base.learned_rows(d);
        let target = if l.residual { rows.residual } else { rows.plain };
        // harness cannot refit a file: zero, else its target's training mean
        let control = null::constant(plan.null_models, target, d.train(), false);
        let (model, pred): (std::sync::Arc<dyn Predictor>, Vec<f64>) = if let Some(c) = control {
            let kind = crate::learn::ModelKind::Linear;
            (std::sync::Arc::new(FittedModel::constant(kind, plan.models.params(kind), c)), c.repeat(rows.test.len()))
        } else {
            let t = Instant::now();
            let pred = m.try_predict_dataset(rows.test).with_context(|| format!("scoring {name} (seed {seed})"))?;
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

/// The `offline.sarcos` entry of a `sarcos_onnx` model with memory or a
/// window: not scored.
pub const WITH_MEMORY: &str = "refused: memory or window (a model with memory or a window; the paper's random split of the SARCOS rows, a 10 Hz thinning, has no time order to carry a state or take a window along)";

/// Phase 4: one paper-protocol random split of the SARCOS data per seed,
/// every plain kind fitted and scored (no rigid-body model of the real arm,
/// so no residual twins).
pub fn sarcos_phase(
    cx: &SeedContext,
    sds: &Dataset,
    test_file: bool,
    external: &crate::eval::external::Externals,
    timing: &mut BTreeMap<String, f64>,
    cache_log: &mut BTreeMap<String, String>,
) -> anyhow::Result<(BTreeMap<String, SarcosScore>, OfflineTrace)> {
    let (plan, seed) = (cx.plan, cx.seed);
    let sp = data::split(sds.len(), SplitKind::Random, seed, 0).context("splitting the SARCOS data")?;
    let shuffled =
        (plan.null_models == Some(NullModels::Shuffled)).then(|| null::shuffled(sds, &[&sp.train, &sp.val], seed));
    let sfd = FitData::new(shuffled.as_ref().unwrap_or(sds), &sp.train, &sp.val);
    let stest = sds.subset(&sp.test);
    let ty: Vec<f64> = sp.train.iter().flat_map(|&i| sds.target(i).to_vec()).collect();
    let svar = variance_per_joint(&ty);
    let mut m = BTreeMap::new();
    let truth = if cx.keep_traces { stest.targets.clone() } else { Vec::new() };
    let mut trace = OfflineTrace { source: "sarcos", truth, predictions: Vec::new() };
    for &k in &plan.models.fit {
        if k.spec().window(&plan.models.params(k)).is_some() {
            m.insert(k.name().into(), SarcosScore::NotScored(WITH_MEMORY.into()));
            continue;
        }
        if let Some(c) = null::constant(plan.null_models, sds, &sp.train, true) {
            let pred = c.repeat(stest.len());
            m.insert(k.name().into(), SarcosScore::Scored(nmse(&pred, &stest.targets, &svar)));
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
        m.insert(k.name().into(), SarcosScore::Scored(nmse(&pred, &stest.targets, &svar)));
        if cx.keep_traces {
            trace.predictions.push((k.name().to_string(), pred));
        }
    }
    // an external model is scored on the same rows when the entry names a SARCOS file
    for (index, e) in plan.models.external.iter().enumerate() {
        let Some(em) = external.sarcos(index, seed) else {
            m.insert(e.name.clone(), SarcosScore::NotScored("not given (no sarcos_onnx)".into()));
            continue;
        };
        if !test_file {
            // the rows may be the very ones it was trained on
            m.insert(e.name.clone(), SarcosScore::NotScored(IN_SAMPLE.into()));
            continue;
        }
        if em.has_memory() || em.window().is_some() {
            m.insert(e.name.clone(), SarcosScore::NotScored(WITH_MEMORY.into()));
            continue;
        }
        let pred = if let Some(c) = null::constant(plan.null_models, sds, &sp.train, false) {
            c.repeat(stest.len())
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
        m.insert(e.name.clone(), SarcosScore::Scored(nmse(&pred, &stest.targets, &svar)));
        if cx.keep_traces {
            trace.predictions.push((e.name.clone(), pred));
        }
    }
    Ok((m, trace))
}
