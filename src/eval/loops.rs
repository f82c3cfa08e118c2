//! The phases of a seed along the evaluation references, after the fits
//! and coverage ([`crate::eval::along`]): the closed loop of every controller
//! on every reference ([`closed_loops`]), the pooled scores and improvements
//! ([`scores`]), and learning from practice ([`practice_phase`]).

use std::collections::BTreeMap;
use std::time::Instant;

use crate::control::{run_closed_loop, Feedforward, LoopSettings, Rollout, Tracking};
use crate::data::motion::Sampled;
use crate::data::NJ;
use crate::eval::context::{Baselines, Fits, PracticeTrace, SeedContext, SeedData};
use crate::eval::loop_cache::{identity, ilc_identity, Records, Reduced, Source, What};
use crate::eval::practice::{self, Learner, Loop, Training};
use crate::eval::results::{ByController, ByReference, Diverged, Improvement, LoopTiming, Pooled, RefScore, Scored};
use crate::eval::scores::{improvements, pool};
use crate::sim::plant::Plant;
use crate::sim::settings::steps_per_period;

/// `loop_timing` of one rollout: the MuJoCo and feedforward time per
/// simulated second, and the feedforward's per-tick wall time (µs).
fn loop_timing(ro: &Rollout, dt: f64) -> LoopTiming {
    let sim_s = (ro.len().max(1) as f64) * dt;
    let (min, median, p99, max) = ro.feedforward_quantiles_us();
    LoopTiming {
        mujoco_s_per_sim_s: ro.mujoco_seconds / sim_s,
        feedforward_s_per_sim_s: ro.feedforward_seconds / sim_s,
        feedforward_us_per_tick: 1e6 * ro.feedforward_seconds / ro.len().max(1) as f64,
        feedforward_us_min: min,
        feedforward_us_median: median,
        feedforward_us_p99: p99,
        feedforward_us_max: max,
    }
}

/// Every reference of a seed in suite order (named, then drawn near, then
/// drawn shifted) and the drawn ones of each distribution.
pub struct SeedReferences {
    pub all: Vec<(String, Sampled)>,
    pub drawn: Vec<crate::control::drawn::Drawn>,
    pub shifted: Vec<crate::control::drawn::Drawn>,
}

impl SeedReferences {
    /// The indices of the near drawn references in `all`.
    pub fn near_range(&self, named: usize) -> std::ops::Range<usize> {
        named..named + self.drawn.len()
    }
    /// The indices of the shifted ones.
    pub fn shifted_range(&self, named: usize) -> std::ops::Range<usize> {
        named + self.drawn.len()..self.all.len()
    }
}

/// Each joint's peak |qd| in the training rows.
pub fn train_peak_qd(ds: &crate::data::Dataset, train: &[usize]) -> [f64; NJ] {
    let mut peak = [0.0f64; NJ];
    for &i in train {
        for (j, p) in peak.iter_mut().enumerate() {
            *p = p.max(ds.input(i)[NJ + j].abs());
        }
    }
    peak
}

/// The references of a seed: the named ones, then those `[evaluation.drawn]`
/// and `[evaluation.shifted]` draw for it (none when off).
pub fn seed_references(
    cx: &SeedContext,
    plant: &mut Plant,
    references: &[(String, Sampled)],
    train_peak: &[f64; NJ],
    timing: &mut BTreeMap<String, f64>,
) -> anyhow::Result<SeedReferences> {
    use crate::control::drawn::Role;
    use crate::eval::draw_cache::draw_for_seed;
    let t = Instant::now();
    let plan = cx.plan;
    let drawn = draw_for_seed(cx, &plan.evaluation.drawn, Role::Near, plant, train_peak)?;
    let shifted = draw_for_seed(cx, &plan.evaluation.shifted, Role::Shifted, plant, train_peak)?;
    if !drawn.is_empty() || !shifted.is_empty() {
        timing.insert("draw_references".into(), t.elapsed().as_secs_f64());
    }
    let mut all: Vec<(String, Sampled)> = references.to_vec();
    all.extend(drawn.iter().chain(&shifted).map(|d| (d.name.clone(), d.sampled.clone())));
    Ok(SeedReferences { all, drawn, shifted })
}

/// Phase 6: every controller's closed loop on every reference.
pub struct ClosedLoops {
    /// `tracking_by_reference.<reference>.<controller>`.
    pub by_reference: ByReference,
    /// Per controller, per reference in suite order: its tracking or why it
    /// diverged (None: not run there, as `ilc` on drawn references unless asked for).
    pub per_controller: BTreeMap<String, Vec<Option<Result<Tracking, String>>>>,
    /// The controllers in report order.
    pub names: Vec<String>,
    /// Closed-loop cost per controller on the first reference.
    pub loop_timing: BTreeMap<String, LoopTiming>,
    /// Rollouts on the first reference, one per controller.
    pub first_rollouts: Vec<Rollout>,
    /// `ilc`: the learning curve per reference and pooled (None without ilc).
    pub ilc: Option<crate::eval::results::IlcResult>,
    /// The named references are the first this many (the drawn ones follow).
    pub named: usize,
    /// Every reference's name, in suite order.
    pub reference_names: Vec<String>,
    /// `[evaluation] lost_rad`.
    pub lost_rad: f64,
}

/// The controllers of a seed, by role: the configured model-based
/// baselines, the learned ones, the bounds. `ilc` stands in the list with
/// its first trial's feedforward (`rigid_body_identified`); its trials run
/// in [`closed_loops`].
pub(crate) fn controllers<'a>(cx: &SeedContext, base: &'a Baselines, fits: &'a Fits) -> Vec<(String, Feedforward<'a>)> {
    let baselines = &cx.plan.controller.baselines;
    let mut v: Vec<(String, Feedforward)> = Vec::new();
    for b in crate::control::BASELINES {
        if !baselines.iter().any(|x| x == b) || crate::control::BOUNDS.contains(&b) {
            continue;
        }
        let ff = match b {
            "pd" => Feedforward::None,
            "gravity" => Feedforward::Gravity,
            "rigid_body" => Feedforward::RigidBody,
            "rigid_body_identified" => Feedforward::RigidBodyIdentified(&base.identified),
            _ => Feedforward::RigidBodyFriction(&base.friction),
        };
        v.push((b.to_string(), ff));
    }
    // the fitted kinds come first in the list, then the external models
    let fitted = fits.models.iter().map(|(n, m)| (n, m as &dyn crate::learn::Predictor));
    let external = fits.external.iter().map(|(n, m)| (n, &**m));
    for ((name, m), l) in fitted.chain(external).zip(&fits.list) {
        v.push((name.clone(), if l.residual { Feedforward::Residual(m, base.base()) } else { Feedforward::Model(m) }));
    }
    for b in crate::control::BOUNDS.iter().filter(|b| baselines.iter().any(|x| x == *b)) {
        let ff = match *b {
            "static_oracle" => Feedforward::StaticOracle,
            "ilc" => Feedforward::RigidBodyIdentified(&base.identified),
            _ => Feedforward::Oracle,
        };
        v.push((b.to_string(), ff));
    }
    v
}

/// Control ticks between two steps of a model with memory: the loop's rate
/// over the rate of the rows it learned from (at least 1).
pub(crate) fn memory_every(control_rate_hz: f64, record_rate_hz: f64) -> usize {
    ((control_rate_hz / record_rate_hz).round() as usize).max(1)
}

/// The evaluation's loop, the same for every controller: PD gains, plant
/// steps per control tick, the preview (the seed's, in control ticks) and the
/// feedback's sensors (`[evaluation.sensors]`, else the data's noise; seeded by the seed).
pub(crate) fn loop_settings(cx: &SeedContext, d: &SeedData) -> LoopSettings {
    let (plan, c) = (cx.plan, cx.plan.controller);
    let s = &plan.evaluation.sensors;
    LoopSettings {
        kp: c.kp.0,
        kd: c.kd.0,
        substeps: steps_per_period(c.control_rate_hz, plan.plant.timestep),
        preview: (d.preview_s * c.control_rate_hz).round() as usize,
        noise_q: s.q.unwrap_or(plan.data.noise.q),
        noise_qd: s.qd.unwrap_or(plan.data.noise.qd),
        noise_seed: cx.seed,
        memory_every: memory_every(c.control_rate_hz, plan.data.record_rate_hz),
        posture: c.feedforward_posture,
    }
}

#[allow(clippy::too_many_arguments)]
pub fn closed_loops(
    cx: &SeedContext,
    plant: &mut Plant,
    references: &[(String, Sampled)],
    named: usize,
    d: &SeedData,
    base: &Baselines,
    fits: &Fits,
    timing: &mut BTreeMap<String, f64>,
) -> anyhow::Result<ClosedLoops> {
    let settings = loop_settings(cx, d);
    let controllers = controllers(cx, base, fits);
    let ilc = &cx.plan.controller.ilc;
    let lead = ilc.lead_ticks(settings.preview, 1.0 / cx.plan.controller.control_rate_hz);
    // every (reference, controller) rollout starts from a reset plant, so they
    // can run on plants of their own: on a core no other seed uses, half of
    // them run on a second copy of the plant (the numbers are the same)
    let skip = |ri: usize, ci: usize| ri >= named && controllers[ci].0 == "ilc" && !ilc.on_drawn;
    let tasks: Vec<(usize, usize)> = (0..references.len())
        .flat_map(|ri| (0..controllers.len()).map(move |ci| (ri, ci)))
        .filter(|&(ri, ci)| !skip(ri, ci))
        .collect();
    // a rollout is reduced to its tracking figures where it ran, read from its
    // loop record when it has one; only the first reference's rollouts are kept
    // (the first seed's: the figures, the recording and loop timing), so they run
    let records = Records::new(cx.plan.cache.as_ref(), plant, &settings);
    let ilc_id = ilc_identity("ilc", &base.identified, ilc, lead);
    let id = |(n, ff): &(String, Feedforward)| if n == "ilc" { Some(ilc_id) } else { identity(n, ff, &fits.models) };
    let ids: Vec<_> = controllers.iter().map(id).collect();
    let run = |plant: &mut Plant, (ri, ci): (usize, usize)| -> anyhow::Result<Done> {
        let (rname, r) = &references[ri];
        let name = &controllers[ci].0;
        let t = Instant::now();
        let live = |plant: &mut Plant| {
            if name == "ilc" {
                let o = crate::control::ilc::run_ilc(plant, r, &settings, &base.identified, ilc, lead, name);
                (o.last, Some((o.rmse_by_trial, o.diverged_trial)))
            } else {
                (run_closed_loop(plant, r, &settings, &controllers[ci].1, name), None)
            }
        };
        let (reduced, first, source) = match (&records, &ids[ci]) {
            (Some(rec), Some(id)) if ri > 0 || !cx.keep_rollouts => {
                let (red, source) = rec.recorded(&rec.address(What::Rollout, r, id), || {
                    let (ro, curve) = live(plant);
                    Reduced::of(&ro, r, curve)
                });
                (red, None, source)
            }
            _ => {
                let (ro, curve) = live(plant);
                (Reduced::of(&ro, r, curve), (ri == 0).then_some(ro), Source::Uncached)
            }
        };
        let secs = t.elapsed().as_secs_f64();
        let (entry, value) = scored(rname, reduced.outcome, cx.plan.evaluation.lost_rad);
        Ok(Done { ri, ci, secs, entry, value, first, curve: reduced.curve, source })
    };
    let mut done: Vec<Done> = Vec::with_capacity(tasks.len());
    if cx.spare_threads > 0 && tasks.len() > 1 {
        let mut second = Plant::new(cx.arm, plant.config().clone())?;
        let (mine, theirs): (Vec<_>, Vec<_>) = tasks.iter().enumerate().partition(|(k, _)| k % 2 == 0);
        std::thread::scope(|s| -> anyhow::Result<()> {
            let h =
                s.spawn(|| theirs.into_iter().map(|(_, &t)| run(&mut second, t)).collect::<anyhow::Result<Vec<_>>>());
            for (_, &t) in mine {
                done.push(run(plant, t)?);
            }
            done.extend(h.join().expect("a closed-loop thread panicked")?);
            Ok(())
        })?;
        done.sort_by_key(|d| (d.ri, d.ci));
    } else {
        for &t in &tasks {
            done.push(run(plant, t)?);
        }
    }
    let mut out = ClosedLoops {
        by_reference: BTreeMap::new(),
        per_controller: BTreeMap::new(),
        names: controllers.iter().map(|(n, _)| n.clone()).collect(),
        loop_timing: BTreeMap::new(),
        first_rollouts: Vec::new(),
        ilc: None,
        named,
        reference_names: references.iter().map(|(n, _)| n.clone()).collect(),
        lost_rad: cx.plan.evaluation.lost_rad,
    };
    for (name, _) in &controllers {
        out.per_controller.insert(name.clone(), vec![None; references.len()]);
    }
    crate::eval::loop_cache::say(cx, "closed loops", done.iter().map(|d| &d.source));
    let mut track: BTreeMap<usize, ByController<RefScore>> = BTreeMap::new();
    let mut curves: Vec<super::ilc::Curve> = Vec::new();
    for d in done {
        let (rname, r) = &references[d.ri];
        let name = &controllers[d.ci].0;
        *timing.entry(format!("rollout.{name}")).or_insert(0.0) += d.secs;
        if let Some((c, div)) = d.curve {
            curves.push((rname.clone(), r.len(), c, div));
        }
        out.per_controller.get_mut(name).expect("every controller")[d.ri] = Some(d.entry);
        track.entry(d.ri).or_default().insert(name.clone(), d.value);
        if let Some(ro) = d.first {
            out.loop_timing.insert(name.clone(), loop_timing(&ro, r.dt));
            out.first_rollouts.push(ro);
        }
    }
    for (ri, t) in track {
        out.by_reference.insert(references[ri].0.clone(), t);
    }
    if !curves.is_empty() {
        let rs = &references[..named];
        out.ilc =
            Some(super::ilc::ilc_value(cx, plant.config(), rs, &settings, &base.identified, (&curves, lead), timing)?);
    }
    Ok(out)
}

/// A rollout's entry in `per_controller` and `tracking_by_reference`.
fn scored(
    rname: &str,
    outcome: Result<Tracking, crate::eval::loop_cache::Divergence>,
    lost_rad: f64,
) -> (Result<Tracking, String>, RefScore) {
    match outcome {
        Err(d) => (
            Err(format!("{rname}: diverged at t = {:.3} s: {}", d.at_s, d.message)),
            RefScore::Diverged(Diverged {
                diverged: true,
                message: d.message,
                diverged_at_s: Some(d.at_s),
                ticks_completed: Some(d.ticks),
            }),
        ),
        Ok(tr) => {
            // 1: lost (the largest joint error above `[evaluation] lost_rad`); over seeds, the share that lost it
            let lost = u8::from(tr.max_abs_rad > lost_rad);
            (Ok(tr.clone()), RefScore::Tracked { tracking: tr, lost })
        }
    }
}

/// One (reference, controller) rollout reduced to what the report keeps.
struct Done {
    ri: usize,
    ci: usize,
    secs: f64,
    entry: Result<Tracking, String>,
    value: RefScore,
    /// The rollout itself, on the first reference only.
    first: Option<Rollout>,
    /// ILC: RMSE per trial and the trial that diverged.
    curve: Option<(Vec<f64>, Option<usize>)>,
    /// Whether its figures came from a loop record.
    source: Source,
}

/// Phase 7: pooled over the references (a controller that diverged on one is
/// marked diverged), and the RMSE ratios between controllers.
pub type Scores = Scored;

/// `base` is the residual twins' base controller (see `Baselines::on_identified`);
/// `refs` the indices of the references pooled (in suite order).
pub fn scores(
    closed: &ClosedLoops,
    fits: &Fits,
    base: &Baselines,
    refs: std::ops::Range<usize>,
) -> anyhow::Result<Scores> {
    let mut pooled = ByController::new();
    let mut pooled_rmse: BTreeMap<String, Option<f64>> = BTreeMap::new();
    for name in &closed.names {
        let rs: Vec<&Result<Tracking, String>> = closed.per_controller[name][refs.clone()].iter().flatten().collect();
        if rs.is_empty() {
            continue; // not run on these references
        }
        let v = if let Some(Err(msg)) = rs.iter().find(|r| r.is_err()) {
            pooled_rmse.insert(name.clone(), None);
            Pooled::Diverged(Diverged {
                diverged: true,
                message: msg.clone(),
                diverged_at_s: None,
                ticks_completed: None,
            })
        } else {
            let ts: Vec<&Tracking> = rs.iter().filter_map(|r| r.as_ref().ok()).collect();
            let p = pool(&ts);
            pooled_rmse.insert(name.clone(), Some(p.rmse_rad));
            Pooled::Tracked { tracking: p, lost: 0, lost_references: Vec::new(), rmse_rad_kept: None }
        };
        pooled.insert(name.clone(), v);
    }
    let base_name = if base.on_identified { "rigid_body_identified" } else { "rigid_body" };
    let names: Vec<String> = fits.list.iter().map(|l| l.name()).collect();
    let residual: Vec<String> = fits.list.iter().filter(|l| l.residual).map(|l| l.name()).collect();
    let mut improvement = improvements(&pooled_rmse, &names, &residual, base_name);
    robust_scores(closed, refs, &pooled_rmse, &names, &mut pooled, &mut improvement);
    Ok(Scored { tracking: pooled, improvement })
}

/// Lost movements per controller (`tracking.<c>.lost`, `lost_references`,
/// `rmse_rad_kept`) and, per learned controller, the per-reference ratios
/// over the best model-based controller and over `rigid_body_identified`
/// (`improvement.<c>.over_*_median`, `_geomean`, `_kept`): see [`crate::eval::robust`].
fn robust_scores(
    closed: &ClosedLoops,
    refs: std::ops::Range<usize>,
    pooled_rmse: &BTreeMap<String, Option<f64>>,
    learned: &[String],
    pooled: &mut ByController<Pooled>,
    improvement: &mut ByController<Improvement>,
) {
    use crate::eval::robust::{kept_rmse, ratios, Outcome};
    let outcomes = |name: &str| -> Vec<Option<Outcome>> {
        closed.per_controller.get(name).map_or(Vec::new(), |v| {
            v[refs.clone()].iter().map(|r| r.as_ref()?.as_ref().ok().map(|t| Outcome::of(t, closed.lost_rad))).collect()
        })
    };
    for (name, v) in pooled.iter_mut() {
        let Pooled::Tracked { lost: n_lost, lost_references, rmse_rad_kept, .. } = v else { continue };
        let o = outcomes(name);
        let lost: Vec<&String> = o
            .iter()
            .zip(&closed.reference_names[refs.clone()])
            .filter(|(o, _)| o.is_some_and(|o| o.lost))
            .map(|(_, n)| n)
            .collect();
        *n_lost = lost.len();
        *lost_references = lost.into_iter().cloned().collect();
        *rmse_rad_kept = kept_rmse(&o);
    }
    let best_mb = crate::control::MODEL_BASED
        .iter()
        .filter_map(|n| pooled_rmse.get(*n).copied().flatten().map(|v| (v, *n)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, n)| n);
    for l in learned {
        if pooled_rmse.get(l).copied().flatten().is_none() {
            continue;
        }
        let me = outcomes(l);
        let e = improvement.entry(l.clone()).or_default();
        for (key, base) in
            [("over_best_model_based", best_mb), ("over_rigid_body_identified", Some("rigid_body_identified"))]
        {
            let Some(b) = base.filter(|b| pooled_rmse.get(*b).copied().flatten().is_some()) else { continue };
            if let Some(r) = ratios(&outcomes(b), &me) {
                let (median, geomean, kept) = if key == "over_best_model_based" {
                    (
                        &mut e.over_best_model_based_median,
                        &mut e.over_best_model_based_geomean,
                        &mut e.over_best_model_based_kept,
                    )
                } else {
                    (
                        &mut e.over_rigid_body_identified_median,
                        &mut e.over_rigid_body_identified_geomean,
                        &mut e.over_rigid_body_identified_kept,
                    )
                };
                (*median, *geomean, *kept) = (Some(r.median), Some(r.geomean), Some(r.kept));
            }
        }
    }
}

/// Phase 8: the `practice` result (None without practice) and its wall time.
pub struct Practice {
    pub value: Option<crate::eval::results::PracticeResult>,
    pub seconds: Option<f64>,
}

/// Refits every learned model on the robot's own runs and tracks again
/// (`[practice]`); `on_trace` receives every practice run's end-effector path.
#[allow(clippy::too_many_arguments)]
pub fn practice_phase(
    cx: &SeedContext,
    plant: &mut Plant,
    references: &[(String, Sampled)],
    d: &SeedData,
    base: &Baselines,
    fits: &Fits,
    closed: &ClosedLoops,
    on_trace: &mut dyn FnMut(PracticeTrace),
) -> anyhow::Result<Practice> {
    let plan = cx.plan;
    if plan.practice.runs == 0 || fits.models.is_empty() {
        return Ok(Practice { value: None, seconds: None });
    }
    let t = Instant::now();
    // the first evaluation, per controller and reference
    let first: BTreeMap<String, BTreeMap<String, Tracking>> = closed
        .per_controller
        .iter()
        .map(|(c, rs)| {
            let by: BTreeMap<String, Tracking> = references
                .iter()
                .zip(rs)
                .filter_map(|((n, _), r)| r.as_ref()?.as_ref().ok().map(|t| (n.clone(), t.clone())))
                .collect();
            (c.clone(), by)
        })
        .collect();
    let learners: Vec<Learner> = fits
        .models
        .iter()
        .zip(&fits.list)
        .map(|((name, m), l)| Learner {
            name: name.clone(),
            residual: l.residual,
            params: plan.models.params(l.kind().expect("the fitted kinds come first")),
            model: m,
            null: fits.null,
            cache: cx.plan.cache.as_ref(),
        })
        .collect();
    cx.stage(&format!("practice: {} run(s) per learned controller", plan.practice.runs));
    let mut lp = Loop { plant, settings: loop_settings(cx, d) };
    let training = Training {
        data: plan.data,
        plain: &d.ds,
        residual: &base.residual,
        base: base.base(),
        base_all: &base.base_all,
        preview_s: d.preview_s,
        train: d.train(),
        val: d.val(),
    };
    let value = practice::practise(
        &plan.practice,
        &training,
        references,
        &first,
        &learners,
        &mut lp,
        cx.seed,
        &mut |model, k, rname, ro| {
            on_trace(PracticeTrace { model: model.into(), run: k, reference: rname.into(), ee: ro.ee.clone() });
            Ok(())
        },
    )?;
    Ok(Practice { value: Some(value), seconds: Some(t.elapsed().as_secs_f64()) })
}
