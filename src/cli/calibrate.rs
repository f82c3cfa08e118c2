//! `harness calibrate`: the scenario's arm against the real SARCOS sample on
//! the sample's protocol (`eval::calibration`). Exit 0 when every band holds,
//! 1 when one is missed, 2 on errors.
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::{load, parse_kinds, CalibrateArgs, Progress, TrainProgress};
use crate::data::sensors::Target;
use crate::data::{self, Dataset, SplitKind, NJ};
use crate::eval::calibration::{self, Bands, Calibration, Setup, DATASETS};
use crate::sim::plant::Plant;

pub(super) fn cmd_calibrate(scenario: &Path, a: &CalibrateArgs) -> Result<ExitCode> {
    match (&a.fit, a.params.is_empty()) {
        (Some(log), _) => super::calibrate_fit::cmd_fit_plant(scenario, log, a),
        (None, false) => bail!("--params names what --fit fits: pass --fit LOG too"),
        _ => compare(scenario, a),
    }
}

/// The scenario's arm against the real sample (without `--fit`).
fn compare(scenario: &Path, a: &CalibrateArgs) -> Result<ExitCode> {
    let (mut sc, arm) = load(scenario)?;
    let kinds = split_kinds(&sc, a)?;
    // one fixed setting per model, the same on every data set
    let (models, settings): (Vec<(String, crate::learn::ModelParams)>, Vec<String>) = parse_kinds(&a.models)?
        .into_iter()
        .map(|k| {
            let (p, text) = calibration::fixed_setting(k, sc.file.models.params(k));
            ((k.label_for(&p), p), text)
        })
        .unzip();
    let path = data::locate_sarcos(a.sarcos.as_deref(), sc.sarcos.as_deref())?
        .ok_or_else(|| anyhow::anyhow!("no SARCOS data to calibrate against: {}", data::SARCOS_HOWTO))?;
    let real = Dataset::from_path(&path)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create output directory {}", a.out.display()))?;
    let files = [
        "calibration.json",
        "calibration.png",
        "calibration.md",
        "recording_command.csv",
        "recording_joint_torque.csv",
    ]
    .map(|f| a.out.join(f));
    for f in &files {
        if f.exists() && !a.force {
            bail!("output exists (pass --force to replace it): {}", f.display());
        }
    }
    // the scenario's seed: the description's error is drawn from it too, as in `harness run`
    let seed = a.seed.unwrap_or(sc.file.seed);
    sc.file.seed = seed;
    let t0 = Instant::now();
    let mut recorded = Vec::new();
    let mut keep = 1;
    for target in [Target::Command, Target::JointTorque] {
        let mut plant = Plant::new(&arm, sc.plant_config(&arm))?;
        let mut prog = Progress::new(a.quiet);
        let (ds, k) =
            calibration::record_like(&sc.file.data, &mut plant, real.len(), seed, target, a.episode_s, &mut |d, t| {
                prog.update(&format!("recording ({})", target.name()), d, t)
            })
            .with_context(|| format!("recording {} like the SARCOS sample", sc.path.display()))?;
        keep = k;
        recorded.push(ds);
    }
    let prog = TrainProgress::new(a.quiet);
    let bands = Bands { std_band: a.std_band, nmse_factor: a.nmse_factor, ..Bands::default() };
    let setup = Setup { models: &models, splits: a.splits, split_kinds: &kinds, split_seed: a.split_seed, bands };
    let sets: Vec<(&str, &Dataset)> = DATASETS.iter().copied().zip([&real, &recorded[0], &recorded[1]]).collect();
    let (nmse, std) = calibration::run(
        &sets,
        &setup,
        &mut |set, m, s| prog.line(&format!("{set}, split {}/{}: {m}", s + 1, a.splits)),
        Some(&|p| prog.report(p)),
    )?;
    prog.line("");
    let checks = calibration::checks(&nmse, &std, &setup.bands);
    let pass = checks.iter().all(|c| c.pass);
    let c = Calibration {
        sample: path.display().to_string(),
        rows: real.len(),
        seed,
        split_seed: a.split_seed,
        splits: a.splits,
        keep_every: keep,
        recorded_s: (real.len() * keep) as f64 / sc.file.data.record_rate_hz,
        episode_s: a.episode_s.unwrap_or(sc.file.data.episode_s),
        models: models.iter().map(|(l, _)| l.clone()).collect(),
        settings,
        nmse,
        std,
        bands: setup.bands.clone(),
        checks,
        pass,
    };
    let header = format!(
        "{} against the SARCOS sample {} ({} rows at {} Hz: {:.0} s of motion in episodes of {} s recorded at {} Hz, every {}th row kept; seed {seed})",
        sc.name,
        path.display(),
        c.rows,
        calibration::SAMPLE_RATE_HZ,
        c.recorded_s,
        c.episode_s,
        sc.file.data.record_rate_hz,
        keep
    );
    let text = format!("{header}\n{}", calibration::table(&c));
    print!("{text}");
    let mut json = serde_json::to_value(&c)?;
    json["harness"] = serde_json::json!(crate::VERSION);
    json["scenario"] = serde_json::json!(sc.path.display().to_string());
    json["scenario_sha256"] = serde_json::json!(crate::learn::cache::sha256_hex(sc.text.as_bytes()));
    data::write_atomic(&files[0], (serde_json::to_string_pretty(&json)? + "\n").as_bytes())
        .map_err(|m| anyhow::anyhow!("cannot write {}: {m}", files[0].display()))?;
    let png = figure(&c).map_err(|m| anyhow::anyhow!("{m}: {}", files[1].display()))?;
    data::write_atomic(&files[1], &png).map_err(|m| anyhow::anyhow!("cannot write {}: {m}", files[1].display()))?;
    // the table as printed, and the recordings compared (SARCOS layout: a
    // recording can stand in for the sample with --sarcos)
    let md = format!("# harness calibrate: {}\n\n```\n{text}```\n", sc.name);
    data::write_atomic(&files[2], md.as_bytes())
        .map_err(|m| anyhow::anyhow!("cannot write {}: {m}", files[2].display()))?;
    for (ds, f) in recorded.iter().zip(&files[3..]) {
        ds.write_csv(f)?;
    }
    println!(
        "total {:.1} s; wrote {} (calibration.json, .png, .md, the recordings)",
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(if pass { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// The flags' values checked, and the split kinds asked for.
fn split_kinds(sc: &crate::scenario::Scenario, a: &CalibrateArgs) -> Result<Vec<SplitKind>> {
    if a.splits == 0 || a.splits > 100 {
        bail!("--splits: expected 1 to 100, got {}", a.splits);
    }
    if let Some(e) = a.episode_s {
        if !(e > sc.file.data.excitation.ramp_s && e <= 3600.0) {
            bail!(
                "--episode-s: expected more than data.excitation.ramp_s = {} s and at most 3600 s, got {e}",
                sc.file.data.excitation.ramp_s
            );
        }
    }
    if !(a.std_band > 0.0 && a.std_band < 1.0) {
        bail!("--std-band: expected a share between 0 and 1, got {}", a.std_band);
    }
    if !(a.nmse_factor >= 1.0 && a.nmse_factor.is_finite()) {
        bail!("--nmse-factor: expected a factor of at least 1, got {}", a.nmse_factor);
    }
    let mut kinds = Vec::new();
    for s in &a.split {
        kinds.push(match s.trim() {
            "random" => SplitKind::Random,
            "contiguous" => SplitKind::Contiguous,
            other => bail!("--split: expected random and/or contiguous, got '{other}'"),
        });
    }
    if kinds.is_empty() {
        bail!("--split: expected random and/or contiguous");
    }
    Ok(kinds)
}

fn figure(c: &Calibration) -> Result<Vec<u8>, String> {
    let random = |set: &str| c.nmse.get(set).and_then(|m| m.get("random"));
    let nmse: Vec<[f64; 3]> = (0..c.models.len())
        .map(|k| DATASETS.map(|set| random(set).and_then(|v| v.get(k)).map_or(f64::NAN, |r| r.nmse_mean)))
        .collect();
    let mut ratios = Vec::new();
    if let (Some(r), Some(s)) = (c.std.get("real"), c.std.get("joint_torque")) {
        for (k, name) in ["q", "qd", "qdd", "joint torque"].iter().enumerate() {
            ratios.push((name.to_string(), std::array::from_fn::<f64, NJ, _>(|j| s[k * NJ + j] / r[k * NJ + j])));
        }
    }
    let title = format!(
        "simulated arm against the real SARCOS sample ({} rows, {} split(s)): {}",
        c.rows,
        c.splits,
        if c.pass { "every band holds" } else { "bands missed" }
    );
    let names: Vec<String> = match random("real") {
        Some(v) => v.iter().map(|r| r.model.clone()).collect(),
        None => c.models.clone(),
    };
    crate::report::calibration::calibration_png(&title, &names, &nmse, &ratios, c.bands.std_band)
}
