//! `harness bench`: benchmarks that print numbers (plant, generation, fit, predict).
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Result};

use super::load;
use crate::data::generate::{generate, GenerateOptions};
use crate::data::{self, Dataset, SplitKind, NIN, NJ};
use crate::learn::{FitData, FittedModel, ModelKind, ModelParams};
use crate::scenario::Scenario;
use crate::sim::effects::Nonlinearity;
use crate::sim::plant::Plant;

pub(super) fn cmd_bench(what: &str, scenario: &Path, rows: usize, data_arg: Option<&Path>) -> Result<()> {
    let all = what == "all";
    if !matches!(what, "all" | "plant" | "fit" | "predict") {
        bail!("bench: expected plant, fit, predict or all, got '{what}'");
    }
    println!(
        "harness {} bench, MuJoCo {}, {} threads",
        crate::VERSION,
        crate::sim::mujoco::version_string(),
        crate::learn::default_threads()
    );
    if all || what == "plant" {
        bench_plant(scenario, rows)?;
    }
    if all || what == "fit" || what == "predict" {
        let path = data::locate_sarcos(data_arg, Scenario::from_path(scenario)?.sarcos.as_deref())?
            .ok_or_else(|| anyhow::anyhow!("no SARCOS data for the fit benchmark: {}", data::SARCOS_HOWTO))?;
        let ds = Dataset::from_path(&path)?;
        let sp = data::split(ds.len(), SplitKind::Random, 0, 0)?;
        let fd = FitData::new(&ds, &sp.train, &sp.val);
        let kinds: &[ModelKind] = if all || what == "fit" { &[ModelKind::Tucker] } else { &[] };
        for &k in kinds {
            let p = ModelParams::default_for(k);
            let t0 = Instant::now();
            let m = FittedModel::fit(&p, &fd, 0, None)?;
            println!(
                "fit {} (rank {:?}, all 7 joints) on {} training rows ({} validation): {:.2} s",
                k.name(),
                match &p {
                    ModelParams::Tensor(k, tp) => tp.mode_ranks(*k),
                    _ => [0; 3],
                },
                fd.n(),
                fd.nv(),
                t0.elapsed().as_secs_f64()
            );
            bench_predict(&m, &ds);
        }
        if all || what == "predict" {
            // `all` timed the fitted rank-30 Tucker above; `predict` alone takes a one-epoch one
            let tucker: &[ModelKind] = if all { &[] } else { &[ModelKind::Tucker] };
            for &k in tucker.iter().chain(&[
                ModelKind::Linear,
                ModelKind::Svr,
                ModelKind::Parafac,
                ModelKind::TuckerShared,
                ModelKind::TuckerAffine,
            ]) {
                let mut p = ModelParams::default_for(k);
                if let ModelParams::Tensor(_, tp) = &mut p {
                    tp.max_epochs = 1;
                }
                let m = FittedModel::fit(&p, &fd, 0, None)?;
                bench_predict(&m, &ds);
            }
        }
    }
    Ok(())
}

/// Time of one 7-joint `predict_to` (the cost per control tick): warm-up, then
/// min and median of 5 runs over up to 1000 rows; and how far it lies from the
/// batched f64 path, in units of each joint's torque standard deviation.
fn bench_predict(m: &FittedModel, ds: &Dataset) {
    let n = ds.len().min(1000);
    let xs: Vec<[f64; NIN]> = (0..n).map(|i| ds.input(i).try_into().expect("21 inputs")).collect();
    let mut y = [0.0; NJ];
    let mut sink = 0.0;
    let mut times = Vec::new();
    for run in 0..6 {
        let t0 = Instant::now();
        for x in &xs {
            m.predict_to(x, &mut y);
            sink += y[0];
        }
        if run > 0 {
            times.push(1e6 * t0.elapsed().as_secs_f64() / n as f64);
        }
    }
    times.sort_by(f64::total_cmp);
    let batch = m.predict_dataset(&ds.subset(&(0..n).collect::<Vec<_>>()));
    let mut worst: f64 = 0.0;
    for (i, x) in xs.iter().enumerate() {
        m.predict_to(x, &mut y);
        for j in 0..NJ {
            worst = worst.max((y[j] - batch[i * NJ + j]).abs() / m.std.y_std[j]);
        }
    }
    println!(
        "predict_to {} ({} parameters), one 7-joint sample: min {:.2} µs, median {:.2} µs; max deviation from the batched f64 path {worst:.1e} torque std{}",
        m.kind.name(),
        m.n_params(),
        times[0],
        times[times.len() / 2],
        if sink.is_nan() { " (NaN)" } else { "" }
    );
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
    for (label, nl, payload) in [
        ("bare rigid body (no friction/actuator model)", Nonlinearity::none(), None),
        ("smooth friction + static actuator model (no lag, no stiction)", smooth, None),
        ("every effect (lag, stick-slip friction, payload)", every_on, Some((1.5, [0.0, 0.0, 0.05]))),
    ] {
        let mut cfg = sc.plant_config(&arm);
        cfg.nonlinearity = nl;
        cfg.payload = payload;
        let mut plant = Plant::new(&arm, cfg)?;
        let q0: [f64; NJ] = sc.file.data.excitation.centre.0;
        // warm-up run, then 5 timed runs: min and median
        let mut times = Vec::new();
        for run in 0..6 {
            plant.reset(&q0, &[0.0; NJ]);
            let t0 = Instant::now();
            for k in 0..steps {
                // gravity compensation plus PD on slow sines: the joints move and reverse
                let t = k as f64 * plant.timestep();
                let target: [f64; NJ] =
                    std::array::from_fn(|j| q0[j] + 0.2 * (std::f64::consts::PI * t + j as f64).sin());
                let mut g = [0.0; NJ];
                plant.rigid_body_inverse(&target, &[0.0; NJ], &[0.0; NJ], &mut g);
                let q = plant.q();
                let qd = plant.qd();
                let u: [f64; NJ] = std::array::from_fn(|j| g[j] + 50.0 * (target[j] - q[j]) - 2.0 * qd[j]);
                plant.step(&u)?;
            }
            if run > 0 {
                times.push(t0.elapsed().as_secs_f64() / steps as f64);
            }
        }
        times.sort_by(f64::total_cmp);
        println!(
            "plant step + rigid-body command, {label}: min {:.2} µs/step, median {:.2} µs/step ({:.0} steps/s)",
            1e6 * times[0],
            1e6 * times[times.len() / 2],
            1.0 / times[times.len() / 2]
        );
    }
    let mut plant = Plant::new(&arm, sc.plant_config(&arm))?;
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
