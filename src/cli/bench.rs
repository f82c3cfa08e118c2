//! `harness bench`: benchmarks that print numbers (plant, generation, fit,
//! predict, and the per-tick feedforward cost in the closed loop).
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Result};

use super::load;
use crate::data::generate::{generate, GenerateOptions};
use crate::data::{self, Dataset, SplitKind, NIN, NJ};
use crate::eval::results::LoopTiming;
use crate::learn::{FitData, FittedModel, ModelKind, ModelParams};
use crate::scenario::Scenario;
use crate::sim::effects::Nonlinearity;
use crate::sim::plant::Plant;

pub(super) fn cmd_bench(
    what: &str,
    scenario: &Path,
    rows: usize,
    data_arg: Option<&Path>,
    onnx: Option<&Path>,
    rounds: usize,
) -> Result<()> {
    let all = what == "all";
    if !matches!(what, "all" | "plant" | "draw" | "fit" | "predict" | "loop") {
        bail!("bench: expected plant, draw, fit, predict, loop or all, got '{what}'");
    }
    println!(
        "harness {} bench, MuJoCo {}, on {}",
        crate::VERSION,
        crate::sim::mujoco::version_string(),
        crate::report::resources::host_line(&serde_json::json!(crate::report::resources::host()))
    );
    if all || what == "plant" {
        bench_plant(scenario, rows)?;
    }
    if all || what == "draw" {
        bench_draw(scenario, rounds.max(1))?;
    }
    if all || what == "loop" {
        bench_loop(scenario, rounds.max(1))?;
    }
    if all || what == "fit" || what == "predict" {
        let path = data::locate_sarcos(data_arg, Scenario::from_path(scenario)?.sarcos.as_deref())?
            .ok_or_else(|| anyhow::anyhow!("no SARCOS data for the fit benchmark: {}", data::SARCOS_HOWTO))?;
        let ds = Dataset::from_path(&path)?;
        let sp = data::split(ds.len(), SplitKind::Random, 0, 0)?;
        let fd = FitData::new(&ds, &sp.train, &sp.val);
        let rank30 = ModelParams::new(
            ModelKind::Tucker,
            // the paper's training: plain early stopping, no step-size drops
            crate::learn::params::TensorParams { rank: Some(30), lr_drops: 0, ..Default::default() },
        );
        if all || what == "fit" {
            // one warm-up fit, then 3 timed ones (the same seed: the same work each time)
            let mut times = Vec::new();
            let mut fitted = None;
            for run in 0..4 {
                let t0 = Instant::now();
                let m = FittedModel::fit(&rank30, &fd, 0, None)?;
                if run > 0 {
                    times.push(t0.elapsed().as_secs_f64());
                }
                fitted = Some(m);
            }
            let st = Stats::of(times);
            println!(
                "fit tucker (rank 30, λ 0, no step-size drops: the paper's; all 7 joints) on {} training rows ({} validation), 3 runs after a warm-up: {}",
                fd.n(),
                fd.nv(),
                st.show("s")
            );
            let t0 = Instant::now();
            let auto = FittedModel::fit(&ModelParams::default_for(ModelKind::Tucker), &fd, 0, None)?;
            println!(
                "fit tucker (default: rank and penalty by validation, picked {}): {:.2} s for {} candidates (one run)",
                auto.picked().unwrap_or_default(),
                t0.elapsed().as_secs_f64(),
                auto.selection.as_ref().map_or(0, |s| s.candidates.len())
            );
            bench_predict(&fitted.expect("fitted"), &ds, "rank 30");
            bench_predict(&auto, &ds, "default (picked by validation)");
        }
        if all || what == "predict" {
            // one-epoch fits: the cost of a prediction does not depend on the training
            let one_epoch = |p: &mut ModelParams| {
                if let Some(tp) = p.get_mut::<crate::learn::params::TensorParams>() {
                    tp.max_epochs = 1;
                }
                if let Some(rp) = p.get_mut::<crate::learn::params::RbfParams>() {
                    rp.max_epochs = 1;
                }
            };
            let mut list: Vec<(ModelParams, &str)> = Vec::new();
            if !all {
                list.push((rank30.clone(), "rank 30"));
            }
            for k in [
                ModelKind::Linear,
                ModelKind::Rbf,
                ModelKind::Svr,
                ModelKind::Parafac,
                ModelKind::TuckerShared,
                ModelKind::TuckerAffine,
                ModelKind::WindowRidge,
            ] {
                let mut p = ModelParams::default_for(k);
                if let Some(tp) = p.get_mut::<crate::learn::params::TensorParams>() {
                    // the fixed default ranks (40 for PARAFAC, 30 for the Tucker variants)
                    tp.rank = Some(tp.mode_ranks(k)[0]);
                }
                let what =
                    if p.get::<crate::learn::params::TensorParams>().is_some() { "default fixed ranks" } else { "" };
                list.push((p, what));
            }
            // the GP as the loop runs it: 500 inducing inputs (a short hyperparameter search)
            let gp =
                crate::learn::params::GpParams { hyper_rows: 200, iterations: 5, inducing: 500, ..Default::default() };
            list.push((ModelParams::new(ModelKind::Gp, gp), "500 inducing inputs"));
            for (mut p, what) in list {
                one_epoch(&mut p);
                let m = FittedModel::fit(&p, &fd, 0, None)?;
                bench_predict(&m, &ds, what);
            }
            if let Some(path) = onnx {
                let m = crate::learn::onnx::OnnxModel::load("onnx", path, None)?;
                bench_onnx(&m, &ds)?;
            }
        }
    }
    Ok(())
}

/// Time of one 7-joint prediction as the loop makes it per tick (`predict_to`;
/// `predict_sample` for a model with a window): warm-up, then
/// min and median of 5 runs over up to 1000 rows; and how far it lies from the
/// batched f64 path, in units of each joint's torque standard deviation.
/// A model with a window (`window_ridge`) gets each row's window as the loop
/// builds it, from the rows around it (its own file's episode ends repeated).
fn bench_predict(m: &FittedModel, ds: &Dataset, what: &str) {
    let n = ds.len().min(1000);
    let sub = ds.subset(&(0..n).collect::<Vec<_>>());
    let window = m.inner.window();
    let samples: Vec<Vec<f64>> = match window {
        Some(w) => {
            let desired = crate::learn::onnx::Window::desired(w.past, w.preview, w.stride);
            crate::learn::onnx::window_samples(&sub, &desired).expect("a desired window needs no history")
        }
        None => (0..n).map(|i| sub.input(i).to_vec()).collect(),
    };
    let predict = |x: &[f64], y: &mut [f64; NJ]| match window {
        None => m.predict_to(x.try_into().expect("21 inputs"), y),
        Some(_) => m.predict_sample(x, y),
    };
    let mut y = [0.0; NJ];
    let mut sink = 0.0;
    let mut times = Vec::new();
    for run in 0..6 {
        let t0 = Instant::now();
        for x in &samples {
            predict(x, &mut y);
            sink += y[0];
        }
        if run > 0 {
            times.push(1e6 * t0.elapsed().as_secs_f64() / n as f64);
        }
    }
    let st = Stats::of(times);
    let batch = m.predict_dataset(&sub);
    let mut worst: f64 = 0.0;
    for (i, x) in samples.iter().enumerate() {
        predict(x, &mut y);
        for j in 0..NJ {
            worst = worst.max((y[j] - batch[i * NJ + j]).abs() / m.std.y_std[j]);
        }
    }
    println!(
        "predict {}{}{} ({} parameters), one 7-joint sample, 5 runs after a warm-up: {}; max deviation from the batched f64 path {worst:.1e} torque std{}",
        m.kind.name(),
        if what.is_empty() { String::new() } else { format!(" {what}") },
        m.picked().map(|p| format!(" [{p}]")).unwrap_or_default(),
        m.n_params(),
        st.show("µs"),
        if sink.is_nan() { " (NaN)" } else { "" }
    );
}

/// Time of one external model's per-tick call (as the control loop makes
/// it: one [1, 21] input through tract), min/median/p99 over up to 1000 rows
/// after a warm-up, and of the batched path per row.
fn bench_onnx(m: &crate::learn::onnx::OnnxModel, ds: &Dataset) -> Result<()> {
    let n = ds.len().min(1000);
    let xs: Vec<[f64; NIN]> = (0..n).map(|i| ds.input(i).try_into().expect("21 inputs")).collect();
    let mut y = [0.0; NJ];
    for x in &xs {
        m.try_predict(x, &mut y)?;
    }
    let mut ticks = Vec::with_capacity(5 * n);
    for _ in 0..5 {
        for x in &xs {
            let t0 = Instant::now();
            m.try_predict(x, &mut y)?;
            ticks.push(1e6 * t0.elapsed().as_secs_f64());
        }
    }
    ticks.sort_by(f64::total_cmp);
    let q = |p: f64| ticks[((ticks.len() - 1) as f64 * p).round() as usize];
    // what 10 small heap allocations (as many as tract makes per call) cost alone
    let t0 = Instant::now();
    for _ in 0..ticks.len() {
        for k in 0..10 {
            std::hint::black_box(vec![0.0f32; 21 + k]);
        }
    }
    let alloc_us = 1e6 * t0.elapsed().as_secs_f64() / ticks.len() as f64;
    let sub = ds.subset(&(0..n).collect::<Vec<_>>());
    let t0 = Instant::now();
    m.try_predict_dataset(&sub)?;
    let batch_us = 1e6 * t0.elapsed().as_secs_f64() / n as f64;
    println!(
        "predict onnx {} (tract-onnx, one [1, 21] call per tick), {} calls after a warm-up: min {:.2} median {:.2} p99 {:.2} µs (10 small allocations alone: {alloc_us:.2} µs); batched ({}): {batch_us:.2} µs per row",
        m.path.display(),
        ticks.len(),
        q(0.0),
        q(0.5),
        q(0.99),
        if m.batched() { format!("[{}, 21] calls", crate::learn::onnx::BATCH) } else { format!("row by row: {}", m.batch_note().unwrap_or("no batch plan")) }
    );
    Ok(())
}

fn bench_plant(scenario: &Path, rows: usize) -> Result<()> {
    let (sc, arm) = load(scenario)?;
    let steps = 100_000u64;
    let every = Nonlinearity::from_settings(&sc.file.friction, &sc.file.actuator, &arm);
    let mut smooth = every.clone();
    smooth.lag = None;
    if let Some(f) = &mut smooth.friction {
        f.stick_velocity = None;
    }
    let mut every_on = every.clone();
    every_on.lag.get_or_insert([0.01; NJ]);
    if let Some(f) = &mut every_on.friction {
        f.stick_velocity.get_or_insert(1e-3);
    }
    let configs = [
        ("bare rigid body (no friction/actuator model)", Nonlinearity::none(), None),
        ("smooth friction + static actuator model (no lag, no stiction)", smooth, None),
        ("every effect (lag, stick-slip friction, payload)", every_on, Some((1.5, [0.0, 0.0, 0.05]))),
    ];
    let mut plants = Vec::new();
    for (_, nl, payload) in &configs {
        let mut cfg = sc.plant_config(&arm);
        cfg.nonlinearity = nl.clone();
        cfg.payload = *payload;
        plants.push(Plant::new(&arm, cfg)?);
    }
    let q0: [f64; NJ] = sc.file.data.excitation.centre.0;
    // a warm-up round, then 5 rounds; the configurations take turns within a
    // round, so a slow spell of the host costs all of them alike
    let mut times = vec![Vec::new(); configs.len()];
    for round in 0..6 {
        for (plant, t) in plants.iter_mut().zip(&mut times) {
            plant.reset(&q0, &[0.0; NJ]);
            let t0 = Instant::now();
            for k in 0..steps {
                // gravity compensation plus PD on slow sines: the joints move and reverse
                let tt = k as f64 * plant.timestep();
                let target: [f64; NJ] =
                    std::array::from_fn(|j| q0[j] + 0.2 * (std::f64::consts::PI * tt + j as f64).sin());
                let mut g = [0.0; NJ];
                plant.rigid_body_inverse(&target, &[0.0; NJ], &[0.0; NJ], &mut g);
                let q = plant.q();
                let qd = plant.qd();
                let u: [f64; NJ] = std::array::from_fn(|j| g[j] + 50.0 * (target[j] - q[j]) - 2.0 * qd[j]);
                plant.step(&u)?;
            }
            if round > 0 {
                t.push(1e6 * t0.elapsed().as_secs_f64() / steps as f64);
            }
        }
    }
    let stats: Vec<Stats> = times.into_iter().map(Stats::of).collect();
    for (i, ((label, _, _), st)) in configs.iter().zip(&stats).enumerate() {
        let vs = if i == 0 { String::new() } else { format!("; against bare: {}", st.against(&stats[0])) };
        println!("plant step + rigid-body command, {label}: {}{vs}", st.show("µs/step"));
    }
    let mut plant = Plant::new(&arm, sc.plant_config(&arm))?;
    bench_rollout(&sc, &mut plant)?;
    let t0 = Instant::now();
    let ds = generate(&sc.file.data, &mut plant, &GenerateOptions { rows, seed: sc.file.seed }, &mut |_, _| {})?;
    let s = t0.elapsed().as_secs_f64();
    println!(
        "generate {} rows ({:.0} s simulated, PD + rigid-body feedforward at {} Hz): {:.2} s",
        ds.len(),
        ds.len() as f64 / sc.file.data.record_rate_hz,
        sc.file.data.control_rate_hz,
        s
    );
    Ok(())
}

/// A closed-loop rollout's whole cost per control tick (PD with the nominal
/// rigid-body feedforward on the scenario's first evaluation reference): the
/// plant's steps, the feedforward, the feedback and what the rollout keeps
/// of each tick (states, commands, the end effector and link poses), over
/// 5 rounds after a warm-up.
fn bench_rollout(sc: &Scenario, plant: &mut Plant) -> Result<()> {
    use crate::control::{run_closed_loop, Feedforward, LoopSettings};
    let f = &sc.file;
    let section = f.evaluation.references.first().unwrap_or(&f.reference);
    let rate = f.controller.control_rate_hz;
    let r = crate::control::reference::build(section, rate, plant)?;
    let substeps = crate::sim::settings::steps_per_period(rate, f.robot.timestep);
    let ls = LoopSettings::exact(f.controller.kp.0, f.controller.kd.0, substeps);
    let mut t = Vec::new();
    for round in 0..6 {
        let t0 = Instant::now();
        let ro = run_closed_loop(plant, &r, &ls, &Feedforward::RigidBody, "rigid_body");
        if let Some((at, msg)) = &ro.diverged {
            bail!("bench plant: the rollout on '{}' diverged at t = {at:.3} s: {msg}", section.label());
        }
        if round > 0 {
            t.push(1e6 * t0.elapsed().as_secs_f64() / ro.len() as f64);
        }
    }
    println!(
        "closed-loop rollout, rigid_body on '{}' ({} ticks at {rate} Hz, {substeps} step(s) each), whole per tick: {}",
        section.label(),
        r.len(),
        Stats::of(t).show("µs/tick")
    );
    Ok(())
}

/// Min, median and spread of repeated timings.
struct Stats {
    min: f64,
    median: f64,
    max: f64,
}

impl Stats {
    fn of(mut t: Vec<f64>) -> Stats {
        t.sort_by(f64::total_cmp);
        Stats { min: t[0], median: t[t.len() / 2], max: t[t.len() - 1] }
    }

    fn show(&self, unit: &str) -> String {
        format!(
            "min {:.2} {unit}, median {:.2} {unit} (run-to-run spread {:.0} %)",
            self.min,
            self.median,
            100.0 * self.spread()
        )
    }

    /// (max − min) / min over the runs.
    fn spread(&self) -> f64 {
        (self.max - self.min) / self.min
    }

    /// The ratio of the minima, or a statement that the difference is within the runs' spread.
    fn against(&self, base: &Stats) -> String {
        let ratio = self.min / base.min;
        let noise = self.spread().max(base.spread());
        if (ratio - 1.0).abs() <= noise {
            format!(
                "no difference beyond the run-to-run spread ({:+.0} %, spread {:.0} %)",
                100.0 * (ratio - 1.0),
                100.0 * noise
            )
        } else {
            format!("{ratio:.2}× (beyond the spread of {:.0} %)", 100.0 * noise)
        }
    }
}

/// Drawing the scenario's near and shifted references for its first seed:
/// with the early stops `harness run` uses and with every candidate built
/// whole, the same draws either way (checked), the best of `rounds` each.
fn bench_draw(scenario: &Path, rounds: usize) -> Result<()> {
    use crate::control::drawn::{draw_with, DrawOf, Role};
    let (sc, arm) = load(scenario)?;
    let plan = super::run::plan_of(&sc, &arm, Some(1), Some(0), None)?;
    let mut plant = Plant::new(&arm, plan.loop_plant.clone())?;
    let opt = crate::data::generate::GenerateOptions { rows: plan.data.rows, seed: plan.seed };
    let ds = crate::data::generate::generate(plan.data, &mut plant, &opt, &mut |_, _| {})?;
    let peak = crate::eval::loops::train_peak_qd(&ds, &(0..ds.len()).collect::<Vec<_>>());
    let rate = plan.controller.control_rate_hz;
    println!(
        "drawing references, {} seed {} (training peak speed over all {} generated rows): s, best of {rounds}",
        sc.name,
        plan.seed,
        ds.len()
    );
    println!(
        "{:<10} {:>6} {:>9} {:>12} {:>12} {:>8}",
        "set", "drawn", "rejected", "early stops", "whole builds", "ratio"
    );
    for (name, role, s) in
        [("near", Role::Near, &plan.evaluation.drawn), ("shifted", Role::Shifted, &plan.evaluation.shifted)]
    {
        let mut best = [f64::INFINITY; 2];
        let mut results = Vec::new();
        for _ in 0..rounds {
            for (k, early) in [true, false].into_iter().enumerate() {
                let t0 = Instant::now();
                let of = DrawOf { s, role, seed: plan.seed, control_rate_hz: rate, train_peak_qd: &peak };
                let d = draw_with(&of, &mut plant, early)?;
                best[k] = best[k].min(t0.elapsed().as_secs_f64());
                results.push(d.iter().map(|x| (x.sampled.q.clone(), x.rejected)).collect::<Vec<_>>());
            }
        }
        if results.windows(2).any(|w| w[0] != w[1]) {
            bail!("bench draw: the early stops changed the {name} draws");
        }
        let rejected: usize = results[0].iter().map(|x| x.1).sum();
        println!(
            "{name:<10} {:>6} {rejected:>9} {:>12.2} {:>12.2} {:>7.2}×",
            results[0].len(),
            best[0],
            best[1],
            best[1] / best[0]
        );
    }
    Ok(())
}

/// The feedforward's wall time per control tick of every controller in the
/// scenario's closed loop (its built-in kinds and its `[[models.external]]`
/// ONNX models, whatever their layout), on the first reference of the first
/// seed: the pipeline of that seed runs as `harness run` runs it, its fits
/// from the fit cache where they are there.
fn bench_loop(scenario: &Path, rounds: usize) -> Result<()> {
    let (sc, arm) = load(scenario)?;
    let mut plan = super::run::plan_of(&sc, &arm, Some(1), Some(0), None)?;
    plan.cache = crate::report::run::resolve_cache(None, false, &sc.file.output.cache);
    let sarcos = crate::eval::run::locate_sarcos(&plan, None, false)?;
    let t0 = Instant::now();
    // the same closed loops `rounds` times: the host's slow spells differ between rounds
    let mut per: BTreeMap<String, Vec<LoopTiming>> = BTreeMap::new();
    let mut first = String::new();
    for _ in 0..rounds {
        let ev = crate::eval::run::evaluate(&plan, &arm, &sarcos, true, None, false, Instant::now())?;
        first = ev.report.references.keys().next().cloned().unwrap_or_default();
        for (name, t) in ev.report.loop_timing {
            per.entry(name).or_default().push(t);
        }
    }
    println!(
        "closed loop, {} seed {} on '{first}', {rounds} rounds ({:.0} s with the pipeline): feedforward wall time per control tick [µs], each the best round's",
        sc.name,
        plan.seed,
        t0.elapsed().as_secs_f64()
    );
    println!(
        "{:<26} {:>8} {:>8} {:>8} {:>8} {:>10} {:>14}",
        "controller", "p50", "p99", "max", "mean", "MuJoCo/tick", "p99 spread[%]"
    );
    let ticks_per_s = sc.file.controller.control_rate_hz;
    for (name, ts) in &per {
        let best = |f: fn(&LoopTiming) -> f64| ts.iter().map(f).fold(f64::INFINITY, f64::min);
        let p99 = Stats::of(ts.iter().map(|t| t.feedforward_us_p99).collect());
        println!(
            "{name:<26} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>10.1} {:>14.0}",
            best(|t| t.feedforward_us_median),
            p99.min,
            best(|t| t.feedforward_us_max),
            best(|t| t.feedforward_us_per_tick),
            1e6 * best(|t| t.mujoco_s_per_sim_s) / ticks_per_s,
            // (max − min) / min of the rounds' p99; 0 for a feedforward that costs nothing measurable
            if p99.min > 0.0 { 100.0 * p99.spread() } else { 0.0 }
        );
    }
    Ok(())
}
