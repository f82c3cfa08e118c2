//! One seed of `harness run`, as named phases: training data from the seed
//! and an episode-wise split ([`data_phase`]), the model-based baselines
//! identified on the training episodes ([`baselines_phase`]), the learned
//! models fitted and the SARCOS split scored ([`crate::eval::fits`]), then the
//! phases along the evaluation references in [`crate::eval::loops`]: coverage
//! and feedforward accuracy, the closed loop of every controller on every
//! reference, the scores, practice. The values they pass are the types of
//! [`crate::eval::context`]. Returns a typed [`SeedResult`];
//! `over_seeds` combines the seeds.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::Context as _;

use crate::control::delay::identify_delay;
use crate::control::identify::identify_baselines_with;
use crate::data::generate::{generate_recorded, rigid_body_rows, GenerateOptions};
use crate::data::metrics::variance_per_joint;
use crate::data::{split_episodes, Dataset, NJ};
use crate::eval::context::{Baselines, SeedContext, SeedData, SeedOutcome, Suite, Traces};
use crate::eval::fits::{fit_phase, sarcos_phase};
use crate::eval::identify_cache::IdentificationRecords;
use crate::eval::loops;
use crate::eval::results::{
    BaselineSelection, DataSummary, DrawnSet, IdentifiedResult, OfflineResult, PreviewResult, SeedResult, SimScore,
};
use crate::eval::scores::nmse;
use crate::sim::plant::Plant;

/// Runs the pipeline for one seed. `references` are built once for all seeds.
pub fn run_seed(cx: &SeedContext, suite: &Suite) -> anyhow::Result<SeedOutcome> {
    let (references, sarcos) = (&suite.references[..], suite.sarcos.as_ref());
    let keep_traces = cx.keep_traces;
    let mut timing = BTreeMap::new();
    let (mut plant, error) = training_plant(cx)?;
    let d = data_phase(cx, &mut plant, &mut timing)?;
    let t = Instant::now();
    let base = baselines_phase(cx, &mut plant, &d)?;
    timing.insert("identify_baselines".into(), t.elapsed().as_secs_f64());
    let mut fit_cache = BTreeMap::new();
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
    let train_peak = loops::train_peak_qd(&d.ds, d.train());
    let refs = loops::seed_references(cx, &mut loop_plant, references, &train_peak, &mut timing)?;
    let (all, drawn, named) = (&refs.all, &refs.drawn, references.len());
    let t = Instant::now();
    let along = crate::eval::along::along_references(cx, &mut loop_plant, all, named, &d, &base, &fits)?;
    timing.insert("along_references".into(), t.elapsed().as_secs_f64());
    let mut closed = loops::closed_loops(cx, &mut loop_plant, all, named, &d, &base, &fits, &mut timing)?;
    // the verdict's references: the drawn ones (near the training data) when there are any
    let verdict_refs = if drawn.is_empty() { 0..named } else { refs.near_range(named) };
    let scores = loops::scores(&closed, &fits, &base, verdict_refs.clone())?;
    let t_gains = Instant::now();
    let gains = crate::eval::gains::gains_phase(cx, &mut loop_plant, all, verdict_refs, &d, &base, &fits, &closed)?;
    if gains.is_some() {
        timing.insert("gains".into(), t_gains.elapsed().as_secs_f64());
    }
    let (tracking_named, improvement_named) = if drawn.is_empty() {
        (None, None)
    } else {
        let s = loops::scores(&closed, &fits, &base, 0..named)?;
        (Some(s.tracking), Some(s.improvement))
    };
    let (tracking_shifted, improvement_shifted) = if refs.shifted.is_empty() {
        (None, None)
    } else {
        let s = loops::scores(&closed, &fits, &base, refs.shifted_range(named))?;
        (Some(s.tracking), Some(s.improvement))
    };
    let (mut by_reference, mut coverage) = (std::mem::take(&mut closed.by_reference), along.coverage);
    let drawn_v = DrawnSet::take(drawn, &mut by_reference, &mut coverage);
    let shifted_v = DrawnSet::take(&refs.shifted, &mut by_reference, &mut coverage);
    let mut practice_trails = Vec::new();
    let practice = loops::practice_phase(cx, &mut loop_plant, references, &d, &base, &fits, &closed, &mut |t| {
        if keep_traces {
            practice_trails.push(t);
        }
    })?;
    if let Some(s) = practice.seconds {
        timing.insert("practice".into(), s);
    }
    let identified = identified_result(cx, &base, &d);
    let mut sim = base.offline;
    sim.extend(fits.offline);
    let (sarcos_v, sarcos_trace) = match sarcos {
        Some((v, t)) => (Some(v), Some(t)),
        None => (None, None),
    };
    let values = SeedResult {
        seed: cx.seed,
        data: DataSummary {
            rows: d.ds.len(),
            episodes: d.episodes.episodes,
            train_rows: d.train().len(),
            validation_rows: d.val().len(),
            test_rows: d.test.len(),
            validation_episodes: d.episodes.val_episodes.clone(),
            test_episodes: d.episodes.test_episodes.clone(),
        },
        tracking: scores.tracking,
        tracking_by_reference: by_reference,
        improvement: scores.improvement,
        tracking_named,
        improvement_named,
        drawn: drawn_v,
        tracking_shifted,
        improvement_shifted,
        shifted: shifted_v,
        offline: OfflineResult { sim, sarcos: sarcos_v, reference: along.feedforward },
        coverage,
        practice: practice.value,
        ilc: std::mem::take(&mut closed.ilc),
        gains,
        identified,
        nominal_error: error,
        fit_cache,
        loop_figures: cx.loop_records.figures.load(std::sync::atomic::Ordering::Relaxed),
        loop_records_read: cx.loop_records.read.load(std::sync::atomic::Ordering::Relaxed),
    };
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

/// `identified` of a seed: both model-based baselines, how they were picked, the preview.
fn identified_result(cx: &SeedContext, base: &Baselines, d: &SeedData) -> IdentifiedResult {
    IdentifiedResult {
        rigid_body_friction: base.friction.clone(),
        rigid_body_identified: base.identified.clone(),
        residual_base: if base.on_identified { "identified" } else { "nominal" },
        selection: base.selection.clone(),
        preview: PreviewResult {
            preview_s: d.preview_s,
            auto: d.delay.is_some(),
            delay_search: d.delay.clone(),
            plant_lag_s: cx.plan.plant.nonlinearity.lag.map(|t| t.iter().sum::<f64>() / NJ as f64),
        },
    }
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
    let g = generate_recorded(plan.data, plant, &GenerateOptions { rows: plan.data.rows, seed }, &mut |_, _| {})
        .with_context(|| format!("generating data for {} (seed {seed})", plan.source.display()))?;
    let mut raw = g.ds;
    // what a window with the measured state or past commands reads, at each row's command time
    raw.record_history(&g.command);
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
                DELAY_SEARCH_RIDGE,
                DELAY_SEARCH_ROWS,
            )
            .context("identifying the command-to-response delay for preview_s = \"auto\"")?;
            timing.insert("identify_delay".into(), t.elapsed().as_secs_f64());
            cx.stage(&format!("preview: identified delay {:.0} ms", 1e3 * f.delay_s));
            (f.delay_s, Some(f))
        }
    };
    // every row pairs the command at t with the state at t + preview; the same episodes stay out
    let desired = crate::data::align_columns(&g.desired, 3 * NJ, &raw.episode, preview_s, dt);
    let t = crate::data::aligned_times(&raw.episode, preview_s, dt);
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
    Ok(SeedData { ds, episodes, test, var, rb_test, preview_s, delay, desired, t })
}

/// Training rows the delay search fits on, per candidate.
const DELAY_SEARCH_ROWS: usize = 3000;
/// Ridge of the delay search's fits (one fixed setting: the search compares
/// realignments, not settings).
const DELAY_SEARCH_RIDGE: f64 = 1e-4;

/// Phase 2: friction identified on the training rows over the nominal model
/// (`rigid_body_friction`), the rigid body's inertial parameters with friction
/// (`rigid_body_identified`); all three model-based baselines scored on the
/// held-out episodes; the residual targets.
pub fn baselines_phase(cx: &SeedContext, plant: &mut Plant, d: &SeedData) -> anyhow::Result<Baselines> {
    let c = cx.plan.controller;
    let (desc, armature) = plant.nominal_description();
    let store = IdentificationRecords::new(cx.plan.cache.as_ref());
    let ib = identify_baselines_with(
        desc,
        armature,
        plant.config().gravity,
        &d.ds,
        d.train(),
        d.val(),
        c.friction_smoothing_velocity,
        &c.identification,
        &store,
    )
    .context("identifying the model-based baselines (rigid_body_friction, rigid_body_identified)")?;
    let (grids, read) = (store.grids.into_inner(), store.read.into_inner());
    if read > 0 {
        cx.stage(&format!("identification: {read} of {grids} grids from their records"));
    }
    for p in store.problems.into_inner().expect("not poisoned") {
        cx.warn(&format!("identification record {p}"));
    }
    let selection = BaselineSelection {
        rigid_body_friction: ib.friction_selection,
        rigid_body_identified: ib.identified_selection,
        fallback: ib.fallback,
    };
    let (friction, identified) = (ib.friction, ib.identified);
    let mut offline = BTreeMap::new();
    offline.insert("rigid_body".into(), SimScore::plain(nmse(&d.rb_test, &d.test.targets, &d.var)));
    let mut rbf_test = d.rb_test.clone();
    for (k, &i) in d.episodes.split.test.iter().enumerate() {
        let qd: [f64; NJ] = std::array::from_fn(|j| d.ds.input(i)[NJ + j]);
        let mut tau: [f64; NJ] = std::array::from_fn(|j| d.rb_test[k * NJ + j]);
        friction.add_to(&qd, &mut tau);
        rbf_test[k * NJ..(k + 1) * NJ].copy_from_slice(&tau);
    }
    offline.insert("rigid_body_friction".into(), SimScore::plain(nmse(&rbf_test, &d.test.targets, &d.var)));
    let all: Vec<usize> = (0..d.test.len()).collect();
    let id_test = identified.predict_rows(&d.test, &all);
    offline.insert("rigid_body_identified".into(), SimScore::plain(nmse(&id_test, &d.test.targets, &d.var)));
    let on_identified = cx.plan.models.residual_base == "identified";
    let every: Vec<usize> = (0..d.ds.len()).collect();
    let base_all = if on_identified { identified.predict_rows(&d.ds, &every) } else { rigid_body_rows(plant, &d.ds) };
    let mut residual = d.ds.clone();
    for (t, r) in residual.targets.iter_mut().zip(&base_all) {
        *t -= r;
    }
    let base_test = if on_identified { id_test } else { d.rb_test.clone() };
    let desired = cx.plan.models.desired_inputs().then(|| {
        let ds = Dataset {
            inputs: d.desired.clone(),
            targets: d.ds.targets.clone(),
            episode: d.ds.episode.clone(),
            history: d.ds.history.clone(),
        };
        let base_all = if on_identified { identified.predict_rows(&ds, &every) } else { rigid_body_rows(plant, &ds) };
        let mut residual = ds.clone();
        for (t, r) in residual.targets.iter_mut().zip(&base_all) {
            *t -= r;
        }
        let test = ds.subset(&d.episodes.split.test);
        let base_test = d.episodes.split.test.iter().flat_map(|&i| base_all[i * NJ..(i + 1) * NJ].to_vec()).collect();
        crate::eval::context::DesiredRows { ds, residual, test, base_test, base_all }
    });
    Ok(Baselines { friction, identified, selection, offline, on_identified, residual, base_test, base_all, desired })
}
