//! `harness run`: scenario → arm → training data → fitted models → closed-loop
//! tracking of the reference with every controller → report, thresholds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::{json, Value};

use crate::control::{run_closed_loop, tracking, Feedforward, Rollout};
use crate::data::{self, split_with, Dataset, SplitKind};
use crate::eval::offline::subset;
use crate::data::generate::{generate, GenerateOptions};
use crate::learn::{FitData, FittedModel, ModelKind, ProgressFn};
use crate::data::metrics::{mean, nmse_percent, variance_per_joint};
use crate::sim::plant::{Plant, PlantConfig};
use crate::eval::record::Recorder;
use crate::sim::arm::{SerialArm, NJ};
use crate::scenario::Scenario;

/// Options from the command line.
pub struct RunOptions {
    pub out: Option<PathBuf>,
    /// Recording path (overrides the scenario's).
    pub rrd: Option<PathBuf>,
    /// No recording.
    pub no_rrd: bool,
    pub force: bool,
    pub sarcos: Option<PathBuf>,
    pub quiet: bool,
}

/// What a run produced.
pub struct RunOutcome {
    pub report: Value,
    pub dir: PathBuf,
    pub pass: bool,
    pub rollouts: Vec<Rollout>,
}

/// Where the run's files go, checked before any work.
pub fn run_dir(sc: &Scenario, opt: &RunOptions) -> anyhow::Result<PathBuf> {
    let dir =
        opt.out.clone().or_else(|| sc.file.output.dir.clone()).unwrap_or_else(|| PathBuf::from("runs").join(&sc.name));
    if dir.exists() && !opt.force {
        anyhow::bail!("run directory exists (pass --force to replace it): {}", dir.display());
    }
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("run directory is a file: {}", dir.display());
    }
    Ok(dir)
}

fn stage(quiet: bool, msg: &str) {
    if !quiet {
        eprintln!("{msg}");
    }
}

/// Runs a scenario end to end. `progress` receives training progress.
pub fn run(
    sc: &Scenario,
    arm: &SerialArm,
    opt: &RunOptions,
    progress: Option<ProgressFn>,
) -> anyhow::Result<RunOutcome> {
    use anyhow::Context as _;
    let t_all = Instant::now();
    let dir = run_dir(sc, opt)?;
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    // everything is written into a fresh directory beside the target and moved into place at the end
    let tmp = tempfile::Builder::new()
        .prefix(".harness-run-")
        .tempdir_in(parent)
        .with_context(|| format!("cannot write in {}", parent.display()))?;
    // a SARCOS file that is configured but missing is reported as skipped, not an error
    let (sarcos_path, sarcos_missing) = match data::locate_sarcos(opt.sarcos.as_deref(), sc.sarcos.as_deref()) {
        Ok(p) => (p, None),
        Err(e) => (None, Some(e.to_string())),
    };
    let f = &sc.file;
    // the recording opens before any work, so an unwritable path fails now
    let rrd_path = if opt.no_rrd || (!f.output.recording && opt.rrd.is_none()) {
        None
    } else {
        Some(opt.rrd.clone().or_else(|| f.output.recording_path.clone()))
    };
    let rrd_final = rrd_path.as_ref().map(|p| p.clone().unwrap_or_else(|| dir.join("recording.rrd")));
    let recorder = match &rrd_path {
        Some(Some(p)) => Some(Recorder::create(p)?),
        Some(None) => Some(Recorder::create(&tmp.path().join("recording.rrd"))?),
        None => None,
    };
    if let Some(r) = &recorder {
        r.text(crate::eval::record::DOC_SCENARIO, &sc.text, false)?;
    }
    let mut timing: BTreeMap<String, f64> = BTreeMap::new();
    let kinds: Vec<ModelKind> = f.models.fit.clone();
    let q = opt.quiet;

    // 1. plant and reference (an unreachable reference fails here, before any work)
    let t = Instant::now();
    let mut plant = Plant::new(arm, PlantConfig::from_scenario(sc, arm))?;
    let reference =
        crate::control::reference::build(sc, &mut plant).with_context(|| format!("reference of {}", sc.path.display()))?;
    timing.insert("reference".into(), t.elapsed().as_secs_f64());
    stage(
        q,
        &format!(
            "[1/5] reference: {} with {} samples ({:.1} s)",
            f.reference.kind,
            reference.len(),
            reference.duration()
        ),
    );

    // 2. training data
    let t = Instant::now();
    stage(q, &format!("[2/5] generating {} rows of training data", f.data.rows));
    let ds = generate(sc, &mut plant, &GenerateOptions { rows: f.data.rows, seed: f.seed }, &mut |_, _| {})
        .with_context(|| format!("generating data for {}", sc.path.display()))?;
    ds.write_csv(&tmp.path().join("train.csv"))?;
    timing.insert("generate".into(), t.elapsed().as_secs_f64());
    let rb = plant.rigid_body_nmse(&ds);

    // 3. fit on the simulated data; offline nMSE on its held-out rows
    let sp = split_with(ds.len(), SplitKind::Random, f.seed, 0, f.evaluation.sim_test_fraction);
    let fd = FitData::new(&ds, &sp.train, &sp.val);
    let test = subset(&ds, &sp.test);
    let train_y: Vec<f64> = sp.train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let var = variance_per_joint(&train_y);
    std::fs::create_dir_all(tmp.path().join("models"))?;
    let mut models: Vec<(ModelKind, FittedModel)> = Vec::new();
    let mut sim = serde_json::Map::new();
    for (i, &k) in kinds.iter().enumerate() {
        stage(q, &format!("[3/5] fitting {} on {} simulated rows ({}/{})", k, fd.n(), i + 1, kinds.len()));
        let t = Instant::now();
        let m = FittedModel::fit(&f.models.params(k), &fd, f.seed, progress).with_context(|| format!("fitting {k}"))?;
        timing.insert(format!("fit.{k}"), t.elapsed().as_secs_f64());
        let pred = m.predict_dataset(&test);
        if let Some(r) = &recorder {
            r.offline("sim", k.name(), &arm.joint_names(), &test.targets, &pred)?;
        }
        let nmse = nmse_percent(&pred, &test.targets, &var);
        sim.insert(k.name().into(), json!({"nmse_mean": mean(&nmse), "nmse_per_joint": nmse}));
        crate::learn::file::save(&m, &tmp.path().join("models").join(format!("{k}.model")))?;
        models.push((k, m));
    }
    sim.insert("rigid_body".into(), json!({"nmse_mean": mean(&rb), "nmse_per_joint": rb}));

    // 4. offline on SARCOS: one paper-protocol split
    let sarcos = match (&sarcos_path, f.evaluation.sarcos) {
        (Some(p), true) => {
            let sds = Dataset::from_path(p)?;
            let sp = data::split(sds.len(), SplitKind::Random, f.seed, 0);
            let sfd = FitData::new(&sds, &sp.train, &sp.val);
            let stest = subset(&sds, &sp.test);
            let ty: Vec<f64> = sp.train.iter().flat_map(|&i| sds.target(i).to_vec()).collect();
            let svar = variance_per_joint(&ty);
            let mut m = serde_json::Map::new();
            for (i, &k) in kinds.iter().enumerate() {
                stage(q, &format!("[4/5] fitting {k} on {} SARCOS rows ({}/{})", sfd.n(), i + 1, kinds.len()));
                let t = Instant::now();
                let fm = FittedModel::fit(&f.models.params(k), &sfd, f.seed, progress)
                    .with_context(|| format!("fitting {k} on {}", p.display()))?;
                timing.insert(format!("sarcos.{k}"), t.elapsed().as_secs_f64());
                let pred = fm.predict_dataset(&stest);
                if let Some(r) = &recorder {
                    r.offline("sarcos", k.name(), &crate::sim::arm::SARCOS_JOINTS, &stest.targets, &pred)?;
                }
                let nmse = nmse_percent(&pred, &stest.targets, &svar);
                m.insert(k.name().into(), json!({"nmse_mean": mean(&nmse), "nmse_per_joint": nmse}));
            }
            m.insert("file".into(), json!(p.display().to_string()));
            Value::Object(m)
        }
        (None, true) => json!(match &sarcos_missing {
            Some(e) => format!("skipped: {e}"),
            None => format!("skipped: no SARCOS file ({})", data::SARCOS_HOWTO),
        }),
        (_, false) => json!("skipped: evaluation.sarcos = false"),
    };

    // feedforward along the reference against the oracle's (the exact command)
    let mut oracle_ff = Vec::with_capacity(reference.len() * NJ);
    let mut rb_ff = Vec::with_capacity(reference.len() * NJ);
    let mut u = [0.0; NJ];
    for k in 0..reference.len() {
        plant.oracle_inverse(&reference.q[k], &reference.qd[k], &reference.qdd[k], &mut u);
        oracle_ff.extend_from_slice(&u);
        plant.rigid_body_inverse(&reference.q[k], &reference.qd[k], &reference.qdd[k], &mut u);
        rb_ff.extend_from_slice(&u);
    }
    let ovar = variance_per_joint(&oracle_ff);
    let mut along = serde_json::Map::new();
    let rbn = nmse_percent(&rb_ff, &oracle_ff, &ovar);
    along.insert("rigid_body".into(), json!({"nmse_mean": mean(&rbn), "nmse_per_joint": rbn}));
    for (k, m) in &models {
        let mut pred = Vec::with_capacity(oracle_ff.len());
        let mut x = [0.0; 3 * NJ];
        for i in 0..reference.len() {
            x[..NJ].copy_from_slice(&reference.q[i]);
            x[NJ..2 * NJ].copy_from_slice(&reference.qd[i]);
            x[2 * NJ..].copy_from_slice(&reference.qdd[i]);
            m.predict_to(&x, &mut u);
            pred.extend_from_slice(&u);
        }
        let nm = nmse_percent(&pred, &oracle_ff, &ovar);
        along.insert(k.name().into(), json!({"nmse_mean": mean(&nm), "nmse_per_joint": nm}));
    }

    // 5. closed loop
    let kp = f.controller.kp.0;
    let kd = f.controller.kd.0;
    let substeps = (1.0 / (f.controller.control_rate_hz * f.robot.timestep)).round() as usize;
    let mut controllers: Vec<(String, Feedforward)> = Vec::new();
    for b in &f.controller.baselines {
        let ff = match b.as_str() {
            "pd" => Feedforward::None,
            "rigid_body" => Feedforward::RigidBody,
            _ => Feedforward::Oracle,
        };
        controllers.push((b.clone(), ff));
    }
    for (k, m) in &models {
        controllers.push((k.name().to_string(), Feedforward::Model(m)));
    }
    let mut rollouts = Vec::new();
    let mut track = serde_json::Map::new();
    let mut loop_timing = serde_json::Map::new();
    for (i, (name, ff)) in controllers.iter().enumerate() {
        stage(q, &format!("[5/5] closed loop: {name} ({}/{})", i + 1, controllers.len()));
        let t = Instant::now();
        let ro = run_closed_loop(&mut plant, &reference, &kp, &kd, ff, substeps, name);
        timing.insert(format!("rollout.{name}"), t.elapsed().as_secs_f64());
        if let Some(r) = &recorder {
            let t = Instant::now();
            r.rollout(arm, &ro, &reference)?;
            *timing.entry("recording".into()).or_insert(0.0) += t.elapsed().as_secs_f64();
        }
        let tr = tracking(&ro, &reference);
        let mut v = serde_json::to_value(&tr)?;
        if let Some((at, msg)) = &ro.diverged {
            v = json!({"diverged": true, "diverged_at_s": at, "message": msg, "ticks_completed": ro.len()});
        }
        track.insert(name.clone(), v);
        let sim_s = (ro.len().max(1) as f64) * reference.dt;
        loop_timing.insert(
            name.clone(),
            json!({
                "mujoco_s_per_sim_s": ro.mujoco_seconds / sim_s,
                "feedforward_s_per_sim_s": ro.feedforward_seconds / sim_s,
                "feedforward_us_per_tick": 1e6 * ro.feedforward_seconds / ro.len().max(1) as f64,
            }),
        );
        rollouts.push(ro);
    }
    // improvements: RMSE ratios (bigger is better)
    let rmse = |name: &str| track.get(name).and_then(|v| v.get("rmse_rad")).and_then(Value::as_f64);
    let mut improvement = serde_json::Map::new();
    for (k, _) in &models {
        let mut e = serde_json::Map::new();
        if let Some(me) = rmse(k.name()) {
            for (base, key) in [("pd", "over_pd"), ("rigid_body", "over_rigid_body")] {
                if let Some(b) = rmse(base) {
                    e.insert(key.into(), json!(b / me));
                }
            }
            if let Some(o) = rmse("oracle") {
                e.insert("oracle_ratio".into(), json!(me / o));
            }
        }
        improvement.insert(k.name().into(), Value::Object(e));
    }
    for (base, key) in [("pd", "over_pd")] {
        if let (Some(b), Some(r)) = (rmse(base), rmse("rigid_body")) {
            improvement.insert("rigid_body".into(), json!({ key: b / r }));
        }
    }
    timing.insert("total".into(), t_all.elapsed().as_secs_f64());
    let mut report = json!({
        "scenario": sc.name,
        "scenario_file": sc.path.display().to_string(),
        "seed": f.seed,
        "versions": {
            "harness": crate::VERSION,
            "mujoco": crate::sim::mujoco::version_string(),
                        "libsvm": crate::learn::libsvm::version(),
            "rerun": crate::eval::record::RERUN_VERSION,
        },
        "reference": {"kind": f.reference.kind, "duration_s": reference.duration(), "samples": reference.len()},
        "data": {"rows": ds.len(), "train_rows": fd.n(), "validation_rows": fd.nv(), "test_rows": test.len()},
        "tracking": track,
        "improvement": improvement,
                "offline": {"sim": sim, "sarcos": sarcos, "reference": along},
        "loop_timing": loop_timing,
        "timing_s": timing,
    });
    let (results, pass) = check_thresholds(sc, &report);
    report["thresholds"] = json!(results);
    report["pass"] = json!(pass);
    if let Some(r) = recorder {
        let t = Instant::now();
        r.reference(&reference)?;
        for t in &results {
            let ok = t["pass"].as_bool() == Some(true);
            r.event(
                if ok { "INFO" } else { "WARN" },
                &format!(
                    "{} {} (value {})",
                    if ok { "PASS" } else { "FAIL" },
                    t["name"].as_str().unwrap_or(""),
                    t["value"]
                ),
            )?;
        }
        r.text(crate::eval::record::DOC_REPORT, &markdown(&report), true)?;
        r.finish()?;
        *timing.entry("recording".into()).or_insert(0.0) += t.elapsed().as_secs_f64();
        report["timing_s"]["recording"] = json!(timing["recording"]);
    }
    if let Some(p) = &rrd_final {
        report["recording"] = json!({"path": p.display().to_string(), "rerun": crate::eval::record::RERUN_VERSION});
    }
    // files
    let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        data::write_atomic(&tmp.path().join(name), bytes).map_err(|m| anyhow::anyhow!("{m}: {name}"))
    };
    write("report.json", serde_json::to_string_pretty(&report)?.as_bytes())?;
    write("report.md", markdown(&report).as_bytes())?;
    write("scenario.toml", sc.text.as_bytes())?;
    // move into place: the old directory (only with --force) goes last
    let tmp_path = tmp.keep();
    if dir.exists() {
        let old = parent.join(format!(".harness-old-{}", std::process::id()));
        std::fs::rename(&dir, &old).with_context(|| format!("cannot replace {}", dir.display()))?;
        std::fs::rename(&tmp_path, &dir).with_context(|| format!("cannot move the run into {}", dir.display()))?;
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(&tmp_path, &dir).with_context(|| format!("cannot move the run into {}", dir.display()))?;
    }
    Ok(RunOutcome { report, dir, pass, rollouts })
}

/// A number in the report by dotted path.
pub fn lookup(report: &Value, path: &str) -> Option<f64> {
    let mut v = report;
    for part in path.split('.') {
        v = v.get(part)?;
    }
    v.as_f64()
}

/// Evaluates `[[thresholds]]`: one result per bound.
pub fn check_thresholds(sc: &Scenario, report: &Value) -> (Vec<Value>, bool) {
    let mut out = Vec::new();
    let mut pass = true;
    for t in &sc.file.thresholds {
        let value = lookup(report, &t.metric);
        for (op, limit) in [("<=", t.max), (">=", t.min)] {
            let Some(limit) = limit else { continue };
            let ok = match value {
                Some(v) => (op == "<=" && v <= limit) || (op == ">=" && v >= limit),
                None => false,
            };
            pass &= ok;
            let note = if value.is_some() {
                String::new()
            } else if t.metric.starts_with("offline.sarcos") && report["offline"]["sarcos"].is_string() {
                "SARCOS evaluation skipped".into()
            } else if t.metric.starts_with("tracking.")
                && report["tracking"]
                    .get(t.metric.split('.').nth(1).unwrap_or(""))
                    .and_then(|v| v.get("diverged"))
                    .is_some()
            {
                "controller diverged".into()
            } else {
                "no such number in the report".into()
            };
            out.push(json!({"name": format!("{} {op} {limit}", t.metric), "metric": t.metric, "limit": limit, "value": value, "pass": ok, "note": note}));
        }
    }
    (out, pass)
}

fn num(v: &Value) -> String {
    v.as_f64().map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into())
}

/// The stdout table.
pub fn table(report: &Value) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "closed-loop tracking ({} reference, {:.1} s):",
        report["reference"]["kind"].as_str().unwrap_or(""),
        report["reference"]["duration_s"].as_f64().unwrap_or(0.0)
    );
    let _ = writeln!(
        s,
        "{:<16} {:>12} {:>12} {:>12} {:>12} {:>9} {:>9}",
        "controller", "RMSE [rad]", "max [rad]", "EE RMSE [mm]", "RMS u [N m]", "vs pd", "vs rigid"
    );
    if let Some(t) = report["tracking"].as_object() {
        for (name, v) in t {
            if v.get("diverged").is_some() {
                let _ = writeln!(
                    s,
                    "{name:<16} diverged at t = {:.3} s: {}",
                    v["diverged_at_s"].as_f64().unwrap_or(0.0),
                    v["message"].as_str().unwrap_or("")
                );
                continue;
            }
            let imp = &report["improvement"][name];
            let _ = writeln!(
                s,
                "{name:<16} {:>12} {:>12} {:>12} {:>12} {:>9} {:>9}",
                num(&v["rmse_rad"]),
                num(&v["max_abs_rad"]),
                v["ee_rmse_mm"].as_f64().map(|x| format!("{x:.2}")).unwrap_or_default(),
                v["rms_command_nm"].as_f64().map(|x| format!("{x:.2}")).unwrap_or_default(),
                imp.get("over_pd").map(|x| format!("{:.2}×", x.as_f64().unwrap_or(0.0))).unwrap_or_default(),
                imp.get("over_rigid_body").map(|x| format!("{:.2}×", x.as_f64().unwrap_or(0.0))).unwrap_or_default(),
            );
        }
    }
    let _ = writeln!(s, "offline torque nMSE [%]:");
    let _ = writeln!(s, "{:<16} {:>14} {:>14}", "model", "simulated", "SARCOS");
    if let Some(m) = report["offline"]["sim"].as_object() {
        for (name, v) in m {
            let sar = &report["offline"]["sarcos"];
            let sv = if sar.is_string() {
                "skipped".to_string()
            } else {
                sar[name]["nmse_mean"].as_f64().map(|x| format!("{x:.3}")).unwrap_or_else(|| "-".into())
            };
            let _ = writeln!(
                s,
                "{name:<16} {:>14} {:>14}",
                v["nmse_mean"].as_f64().map(|x| format!("{x:.3}")).unwrap_or_default(),
                sv
            );
        }
    }
    if let Some(msg) = report["offline"]["sarcos"].as_str() {
        let _ = writeln!(s, "SARCOS: {msg}");
    }
    if let Some(th) = report["thresholds"].as_array() {
        if !th.is_empty() {
            let _ = writeln!(s, "thresholds:");
        }
        for t in th {
            let _ = writeln!(
                s,
                "  {} {}  (value {}{})",
                if t["pass"].as_bool() == Some(true) { "PASS" } else { "FAIL" },
                t["name"].as_str().unwrap_or(""),
                num(&t["value"]),
                t["note"].as_str().filter(|n| !n.is_empty()).map(|n| format!(", {n}")).unwrap_or_default()
            );
        }
    }
    s
}

/// report.md
pub fn markdown(report: &Value) -> String {
    let mut s = format!(
        "# harness run: {}\n\nseed {}, harness {}, MuJoCo {}\n\n```\n",
        report["scenario"].as_str().unwrap_or(""),
        report["seed"],
        report["versions"]["harness"].as_str().unwrap_or(""),
        report["versions"]["mujoco"].as_str().unwrap_or("")
    );
    s.push_str(&table(report));
    s.push_str("```\n\n## Time per stage (s)\n\n| stage | seconds |\n| --- | --- |\n");
    if let Some(t) = report["timing_s"].as_object() {
        for (k, v) in t {
            s.push_str(&format!("| {k} | {:.2} |\n", v.as_f64().unwrap_or(0.0)));
        }
    }
    s.push_str(&format!("\n**{}**\n", if report["pass"].as_bool() == Some(true) { "PASS" } else { "FAIL" }));
    s
}
