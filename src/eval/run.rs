//! `harness run`: plan → arm → training data → fitted models → closed-loop
//! tracking of the reference with every controller → report, thresholds.
//! Uses every stage below it; owns `[evaluation]` and `[output]`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Deserialize;
use serde_json::{json, Value};

use crate::control::closed_loop::ControllerSection;
use crate::control::reference::{generate_options, ReferenceSection};
use crate::control::{run_closed_loop, tracking, Feedforward, Rollout};
use crate::data::generate::{generate, rigid_body_nmse, DataSection};
use crate::data::metrics::{mean, nmse_percent, variance_per_joint};
use crate::data::{self, split_with, Dataset, SplitKind};
use crate::eval::record::Recorder;
use crate::eval::report::{check_thresholds, markdown, ThresholdSpec};
use crate::learn::params::ModelsSection;
use crate::learn::{FitData, FittedModel, ModelKind, ProgressFn};
use crate::sim::arm::{SerialArm, NJ};
use crate::sim::plant::{Plant, PlantConfig};
use crate::sim::settings::{range, Checked};

/// `[evaluation]`: offline scores next to the closed loop.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationSection {
    /// Share of the generated rows held out for the offline sim nMSE (random split).
    pub sim_test_fraction: f64,
    /// Fit and score every model on one paper-protocol split of the SARCOS data when it is found.
    pub sarcos: bool,
}

impl Default for EvaluationSection {
    fn default() -> Self {
        EvaluationSection { sim_test_fraction: 0.1, sarcos: true }
    }
}

impl EvaluationSection {
    /// Range checks, keys under `evaluation.`.
    pub fn check(&self) -> Checked {
        range("evaluation.sim_test_fraction", self.sim_test_fraction, 0.01, 0.9)
    }
}

/// `[output]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Run directory, relative to the working directory (default: runs/<name>).
    pub dir: Option<PathBuf>,
    /// Write a Rerun recording of the run.
    pub recording: bool,
    /// Where (default: recording.rrd in the run directory).
    pub recording_path: Option<PathBuf>,
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection { dir: None, recording: true, recording_path: None }
    }
}

/// Everything a run needs, resolved from a scenario (and the command line) by the caller.
pub struct RunPlan<'a> {
    /// Name used in reports and the default run directory.
    pub name: &'a str,
    /// The scenario file the plan came from.
    pub source: &'a Path,
    /// Its text, copied into the run directory and the recording.
    pub text: &'a str,
    pub seed: u64,
    pub plant: PlantConfig,
    pub data: &'a DataSection,
    pub reference: &'a ReferenceSection,
    pub controller: &'a ControllerSection,
    pub models: &'a ModelsSection,
    pub evaluation: &'a EvaluationSection,
    pub output: &'a OutputSection,
    pub thresholds: &'a [ThresholdSpec],
    /// The configured SARCOS file or directory, if any.
    pub sarcos: Option<&'a Path>,
}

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
pub fn run_dir(plan: &RunPlan, opt: &RunOptions) -> anyhow::Result<PathBuf> {
    let dir =
        opt.out.clone().or_else(|| plan.output.dir.clone()).unwrap_or_else(|| PathBuf::from("runs").join(plan.name));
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
    plan: &RunPlan,
    arm: &SerialArm,
    opt: &RunOptions,
    progress: Option<ProgressFn>,
) -> anyhow::Result<RunOutcome> {
    use anyhow::Context as _;
    let t_all = Instant::now();
    let dir = run_dir(plan, opt)?;
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    // everything is written into a fresh directory beside the target and moved into place at the end
    let tmp = tempfile::Builder::new()
        .prefix(".harness-run-")
        .tempdir_in(parent)
        .with_context(|| format!("cannot write in {}", parent.display()))?;
    // a SARCOS file that is configured but missing is reported as skipped, not an error
    let (sarcos_path, sarcos_missing) = match data::locate_sarcos(opt.sarcos.as_deref(), plan.sarcos) {
        Ok(p) => (p, None),
        Err(e) => (None, Some(e.to_string())),
    };
    // the recording opens before any work, so an unwritable path fails now
    let rrd_path = if opt.no_rrd || (!plan.output.recording && opt.rrd.is_none()) {
        None
    } else {
        Some(opt.rrd.clone().or_else(|| plan.output.recording_path.clone()))
    };
    let rrd_final = rrd_path.as_ref().map(|p| p.clone().unwrap_or_else(|| dir.join("recording.rrd")));
    let recorder = match &rrd_path {
        Some(Some(p)) => Some(Recorder::create(p)?),
        Some(None) => Some(Recorder::create(&tmp.path().join("recording.rrd"))?),
        None => None,
    };
    if let Some(r) = &recorder {
        r.text(crate::eval::record::DOC_SCENARIO, plan.text, false)?;
    }
    let mut timing: BTreeMap<String, f64> = BTreeMap::new();
    let kinds: Vec<ModelKind> = plan.models.fit.clone();
    let q = opt.quiet;

    // 1. plant and reference (an unreachable reference fails here, before any work)
    let t = Instant::now();
    let mut plant = Plant::new(arm, plan.plant.clone())?;
    let reference = crate::control::reference::build(plan.reference, plan.controller.control_rate_hz, &mut plant)
        .with_context(|| format!("reference of {}", plan.source.display()))?;
    timing.insert("reference".into(), t.elapsed().as_secs_f64());
    stage(
        q,
        &format!(
            "[1/5] reference: {} with {} samples ({:.1} s)",
            plan.reference.kind,
            reference.len(),
            reference.duration()
        ),
    );

    // 2. training data
    let t = Instant::now();
    stage(q, &format!("[2/5] generating {} rows of training data", plan.data.rows));
    let gen_opt = generate_options(plan.data, plan.reference, &mut plant, plan.data.rows, plan.seed)?;
    let ds = generate(plan.data, &mut plant, &gen_opt, &mut |_, _| {})
        .with_context(|| format!("generating data for {}", plan.source.display()))?;
    ds.write_csv(&tmp.path().join("train.csv"))?;
    timing.insert("generate".into(), t.elapsed().as_secs_f64());
    let rb = rigid_body_nmse(&mut plant, &ds);

    // 3. fit on the simulated data; offline nMSE on its held-out rows
    let sp = split_with(ds.len(), SplitKind::Random, plan.seed, 0, plan.evaluation.sim_test_fraction);
    let fd = FitData::new(&ds, &sp.train, &sp.val);
    let test = ds.subset(&sp.test);
    let train_y: Vec<f64> = sp.train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let var = variance_per_joint(&train_y);
    std::fs::create_dir_all(tmp.path().join("models"))?;
    let mut models: Vec<(ModelKind, FittedModel)> = Vec::new();
    let mut sim = serde_json::Map::new();
    for (i, &k) in kinds.iter().enumerate() {
        stage(q, &format!("[3/5] fitting {} on {} simulated rows ({}/{})", k, fd.n(), i + 1, kinds.len()));
        let t = Instant::now();
        let m = FittedModel::fit(&plan.models.params(k), &fd, plan.seed, progress)
            .with_context(|| format!("fitting {k}"))?;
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
    let sarcos = match (&sarcos_path, plan.evaluation.sarcos) {
        (Some(p), true) => {
            let sds = Dataset::from_path(p)?;
            let sp = data::split(sds.len(), SplitKind::Random, plan.seed, 0);
            let sfd = FitData::new(&sds, &sp.train, &sp.val);
            let stest = sds.subset(&sp.test);
            let ty: Vec<f64> = sp.train.iter().flat_map(|&i| sds.target(i).to_vec()).collect();
            let svar = variance_per_joint(&ty);
            let mut m = serde_json::Map::new();
            for (i, &k) in kinds.iter().enumerate() {
                stage(q, &format!("[4/5] fitting {k} on {} SARCOS rows ({}/{})", sfd.n(), i + 1, kinds.len()));
                let t = Instant::now();
                let fm = FittedModel::fit(&plan.models.params(k), &sfd, plan.seed, progress)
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
    let kp = plan.controller.kp.0;
    let kd = plan.controller.kd.0;
    let substeps = (1.0 / (plan.controller.control_rate_hz * plan.plant.timestep)).round() as usize;
    let mut controllers: Vec<(String, Feedforward)> = Vec::new();
    for b in &plan.controller.baselines {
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
        "scenario": plan.name,
        "scenario_file": plan.source.display().to_string(),
        "seed": plan.seed,
        "versions": {
            "harness": crate::VERSION,
            "mujoco": crate::sim::mujoco::version_string(),
                        "libsvm": crate::learn::libsvm::version(),
            "rerun": crate::eval::record::RERUN_VERSION,
        },
        "reference": {"kind": plan.reference.kind, "duration_s": reference.duration(), "samples": reference.len()},
        "data": {"rows": ds.len(), "train_rows": fd.n(), "validation_rows": fd.nv(), "test_rows": test.len()},
        "tracking": track,
        "improvement": improvement,
                "offline": {"sim": sim, "sarcos": sarcos, "reference": along},
        "loop_timing": loop_timing,
        "timing_s": timing,
    });
    let (results, pass) = check_thresholds(plan.thresholds, &report);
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
    write("scenario.toml", plan.text.as_bytes())?;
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
