//! `harness export`: each seed's training, validation and held-out episodes
//! exactly as the built-in models see them, for a model trained elsewhere.
//!
//! `OUT/seed-<N>/` holds `train.csv`, `val.csv`, `test.csv` (28 columns in
//! the SARCOS layout, no header: q 1-7 rad, qd 1-7 rad/s, qdd 1-7 rad/s²,
//! torque 1-7 N m: the command, or the joint torque with `[data] target` /
//! `--target joint_torque`), `train_residual.csv` … (7 columns: that torque
//! minus the `[models] residual_base` torque, what `target = "residual"`
//! models predict), `train_sequences.csv` … (the same rows as time series,
//! with a header: episode, time, the desired and the measured state, the
//! torque, the residual target and the history a window with `measured` or
//! `commands` reads; for a model with memory or a window) and
//! `manifest.json` (its `target` says which; `loop` says what the closed
//! loop feeds a window or a recurrent model, tick by tick). Nothing in them
//! depends on the machine or the time: the same scenario and seed export the
//! same bytes.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::json;

use super::load;
use crate::data::{write_atomic, Dataset, HIST, NJ};
use crate::eval::context::{SeedContext, SeedData};
use crate::eval::seed::{baselines_phase, data_phase, training_plant};
use crate::learn::onnx::StdFile;
use crate::learn::FitData;

pub(super) fn cmd_export(
    scenario: &Path,
    out: &Path,
    seeds: Option<usize>,
    target: Option<&str>,
    quiet: bool,
) -> Result<()> {
    let (mut sc, arm) = load(scenario)?;
    let target = super::generate::target_of(&mut sc, target)?;
    let plan = super::run::plan_of(&sc, &arm, seeds, None, None)?;
    if out.exists() && std::fs::read_dir(out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        bail!("export directory exists and is not empty (choose another --out): {}", out.display());
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create export directory {}", out.display()))?;
    let scenario_json: serde_json::Value =
        serde_json::to_value(toml::from_str::<toml::Value>(&sc.text).context("re-reading the scenario")?)?;
    for &seed in &plan.seeds {
        let (keep_traces, keep_rollouts) = (false, true);
        let cx = SeedContext {
            plan: &plan,
            arm: &arm,
            seed,
            quiet,
            progress: None,
            keep_traces,
            keep_rollouts,
            spare_threads: 0,
            loop_records: Default::default(),
        };
        let (mut plant, _) = training_plant(&cx)?;
        let mut timing = BTreeMap::new();
        let d = data_phase(&cx, &mut plant, &mut timing)?;
        let base = baselines_phase(&cx, &mut plant, &d)?;
        let dir = out.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let sp = &d.episodes.split;
        let mut splits = serde_json::Map::new();
        for (name, rows) in [("train", &sp.train), ("val", &sp.val), ("test", &sp.test)] {
            d.ds.subset(rows).write_csv(&dir.join(format!("{name}.csv")))?;
            write_residual(&base.residual, rows, &dir.join(format!("{name}_residual.csv")))?;
            write_sequences(&d, &base.residual, rows, &dir.join(format!("{name}_sequences.csv")))?;
            let mut episodes: Vec<(u32, usize)> = Vec::new();
            for &i in rows.iter() {
                match episodes.last_mut() {
                    Some((e, n)) if *e == d.ds.episode[i] => *n += 1,
                    _ => episodes.push((d.ds.episode[i], 1)),
                }
            }
            splits.insert(
                name.into(),
                json!({
                    "file": format!("{name}.csv"),
                    "residual_file": format!("{name}_residual.csv"),
                    "sequences_file": format!("{name}_sequences.csv"),
                    "rows": rows.len(),
                    "episodes": episodes.iter().map(|e| e.0).collect::<Vec<_>>(),
                    "rows_per_episode": episodes.iter().map(|e| e.1).collect::<Vec<_>>(),
                }),
            );
        }
        let fd = FitData::new(&d.ds, d.train(), d.val());
        let fd_res = FitData::new(&base.residual, d.train(), d.val());
        let manifest = json!({
            "harness_version": crate::VERSION,
            "scenario": sc.name,
            "scenario_sha256": crate::learn::cache::sha256_hex(sc.text.as_bytes()),
            "seed": seed,
            "target": target.name(),
            "columns": {
                "all": super::generate::columns_note(target),
                "inputs": "q 1-7 (rad), qd 1-7 (rad/s), qdd 1-7 (rad/s^2): the SARCOS layout, columns 1-21",
                "input_names": crate::learn::onnx::INPUT_COLUMNS.split(',').collect::<Vec<_>>(),
                "onnx_metadata": {crate::learn::onnx::INPUT_KEY: crate::learn::onnx::INPUT_COLUMNS},
                "targets": format!("{} 1-7 (N m), columns 22-28", target.name()),
                "residual_targets": format!("{} minus the residual base's torque 1-7 (N m), the *_residual.csv files", target.name()),
            },
            "residual_base": if base.on_identified { "identified (rigid_body_identified, fitted on this seed's training episodes)" } else { "nominal (the nominal rigid-body model)" },
            "splits": splits,
            "standardisation": StdFile::of(&fd.std),
            "standardisation_residual": StdFile::of(&fd_res.std),
            "standardisation_note": "fitted on the training rows (the built-in models' own standardisation); an ONNX model may take it as its `standardisation` file",
            "sequences": sequences_note(target.name()),
            "loop": loop_note(&plan, d.preview_s),
            "preview_s": d.preview_s,
            "preview_note": "every row pairs the command at t with the state at t + preview_s",
            "data": {
                "rows": d.ds.len(),
                "record_rate_hz": plan.data.record_rate_hz,
                "episodes": d.episodes.episodes,
            },
            "settings": scenario_json,
        });
        let text = serde_json::to_string_pretty(&manifest)? + "\n";
        let path = dir.join("manifest.json");
        write_atomic(&path, text.as_bytes()).map_err(|m| anyhow::anyhow!("cannot write {}: {m}", path.display()))?;
        if !quiet {
            eprintln!(
                "seed {seed}: {} training, {} validation, {} held-out rows -> {}",
                sp.train.len(),
                sp.val.len(),
                sp.test.len(),
                dir.display()
            );
        }
    }
    println!("exported {} seed(s) of {} to {}", plan.seeds.len(), sc.name, out.display());
    Ok(())
}

/// What the `*_sequences.csv` files hold.
fn sequences_note(target: &str) -> serde_json::Value {
    json!({
        "header": sequence_header(),
        "rows": "the rows of the split's csv file in the same order: each episode's rows in time order, one every 1 / record_rate_hz s",
        "episode": "the episode number (the splits' `episodes`)",
        "t_s": "time of the row's torque since the episode's first row (s); every state column is at t_s + preview_s",
        "desired": "q_des, qd_des, qdd_des: the reference the data's excitation controller tracked, at t_s + preview_s (rad, rad/s, rad/s^2)",
        "measured": "q, qd, qdd: the row's inputs as in the split's csv file (measured and processed as [data.sensors] says), at t_s + preview_s",
        "torque": format!("u: {target} at t_s (N m), the csv file's columns 22-28"),
        "residual": "r: u minus the residual base's torque of the measured state (N m), the *_residual.csv file",
        "history": "qm, qdm: q, qd measured at t_s itself (with [data.noise], unprocessed), and u_prev: the command sent at t_s minus one row period (N m, exact; 0 at an episode's first row): what a window with `measured` and `commands` reads",
    })
}

fn sequence_header() -> String {
    let mut h = vec!["episode".to_string(), "t_s".to_string()];
    for group in ["q_des", "qd_des", "qdd_des", "q", "qd", "qdd", "u", "r", "qm", "qdm", "u_prev"] {
        h.extend((1..=NJ).map(|j| format!("{group}_{j}")));
    }
    h.join(",")
}

/// What the closed loop feeds a window model and a model with memory, in
/// the terms of the exported rows, and the windows of this scenario's models.
fn loop_note(plan: &crate::eval::plan::RunPlan, preview_s: f64) -> serde_json::Value {
    let control = plan.controller.control_rate_hz;
    let record = plan.data.record_rate_hz;
    let every = crate::eval::loops::memory_every(control, record);
    let mut windows = serde_json::Map::new();
    for k in &plan.models.fit {
        if let Some(w) = k.spec().window(&plan.models.params(*k)) {
            windows.insert(k.name().into(), window_json(&w, record));
        }
    }
    for e in &plan.models.external {
        if let Some(w) = &e.window {
            windows.insert(e.name.clone(), window_json(w, record));
        }
    }
    json!({
        "control_rate_hz": control,
        "row_period_s": 1.0 / record,
        "ticks_per_row": every,
        "preview_ticks": (preview_s * control).round() as usize,
        "one_row": "at control tick k a model of one row sees the desired state at tick k + preview_ticks (time (k + preview_ticks) / control_rate_hz, the reference's last sample beyond its end): the desired columns of a row whose t_s is tick k's time",
        "window": "a window model with { past, preview, stride } sees the desired state at ticks k + preview_ticks + o * stride * ticks_per_row for o = -past ... preview, oldest first, beyond the reference's ends its first or last sample: in these files, the rows o * stride away within the episode, beyond its ends its first or last row",
        "memory": "a recurrent model starts each rollout from zeros and advances its state every ticks_per_row control ticks (once per row period), on the tick's one-row input; between, it reads its state and keeps it. Offline it advances once per row, through each episode in time order, from zeros at the episode's first row",
        "feeds": "a model of one row, a recurrent model and a window without `measured` or `commands`: the desired state only",
        "window_history": "a window with `measured` (and/or `commands`) appends to each row the measured q, qd (then the command) on the command's timeline: row offset o reads the measured q, qd at tick k + min(o, 0) * stride * ticks_per_row (the feedback's measurement, with [evaluation.sensors] noise; tick 0's before the rollout's start) and the command sent ticks_per_row ticks before that (zero before the start): in these files, the qm, qdm and u_prev columns of the row min(o, 0) * stride away within the episode (its first row before its start)",
        "windows": windows,
    })
}

fn window_json(w: &crate::learn::onnx::Window, record: f64) -> serde_json::Value {
    let offsets: Vec<isize> = w.offsets().collect();
    json!({
        "past": w.past,
        "preview": w.preview,
        "stride": w.stride,
        "row_offsets": offsets,
        "time_offsets_s": offsets.iter().map(|&o| o as f64 / record).collect::<Vec<_>>(),
        "measured": w.measured,
        "commands": w.commands,
        "row": w.row_note(),
        "row_values": w.row_len(),
    })
}

/// Each row of `rows` as a time series line (see [`sequences_note`]).
fn write_sequences(d: &SeedData, residual: &Dataset, rows: &[usize], path: &Path) -> Result<()> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(rows.len() * 58 * 22);
    s.push_str(&sequence_header());
    s.push('\n');
    for &i in rows {
        let _ = write!(s, "{},{}", d.ds.episode[i], d.t[i]);
        let values = d.desired[i * 3 * NJ..(i + 1) * 3 * NJ]
            .iter()
            .chain(d.ds.input(i))
            .chain(d.ds.target(i))
            .chain(residual.target(i))
            .chain(&d.ds.history[i * HIST..(i + 1) * HIST]);
        for v in values {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    write_atomic(path, s.as_bytes()).map_err(|m| anyhow::anyhow!("cannot write {}: {m}", path.display()))
}

/// The 7 residual targets of `rows`, one line each.
fn write_residual(ds: &Dataset, rows: &[usize], path: &Path) -> Result<()> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(rows.len() * NJ * 22);
    for &i in rows {
        for (j, v) in ds.target(i).iter().enumerate() {
            if j > 0 {
                s.push(',');
            }
            let _ = write!(s, "{v}");
        }
        s.push('\n');
    }
    write_atomic(path, s.as_bytes()).map_err(|m| anyhow::anyhow!("cannot write {}: {m}", path.display()))
}
