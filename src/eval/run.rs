//! `harness run`: plan → evaluation suite → per seed (training data, fitted
//! models, closed-loop tracking of every reference by every controller) →
//! aggregate over seeds → report, thresholds.
//! Uses every stage below it; owns `[evaluation]` and `[output]`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Deserialize;
use serde_json::{json, Value};

use crate::control::closed_loop::ControllerSection;
use crate::control::reference::{build, ReferenceSection};
use crate::control::Rollout;
use crate::data::generate::DataSection;
use crate::data::motion::Sampled;
use crate::data::{self, Dataset};
use crate::eval::aggregate::aggregate;
use crate::eval::seed::{controller_names, learned, run_seed, SeedOutcome};
use crate::eval::thresholds::{check_thresholds, ThresholdSpec};
use crate::learn::params::ModelsSection;
use crate::learn::ProgressFn;
use crate::report::record::Recorder;
use crate::report::text::markdown;
use crate::sim::arm::SerialArm;
use crate::sim::plant::{Plant, PlantConfig};
use crate::sim::settings::{invalid, range, Checked};

/// `[evaluation]`: the evaluation suite, the seeds and the offline scores.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationSection {
    /// `[[evaluation.references]]`: the named references every controller
    /// tracks (each a `[reference]` table with a `name`). Empty: `[reference]` alone.
    pub references: Vec<ReferenceSection>,
    /// How many seeds the whole pipeline (data, fits, closed loop) runs with:
    /// the scenario's `seed`, `seed + 1`, …; reports give mean, std and worst.
    pub seeds: usize,
    /// Share of the generated episodes held out (whole) for the offline sim nMSE.
    pub sim_test_fraction: f64,
    /// Fit and score every model on one paper-protocol split of the SARCOS data when it is found.
    pub sarcos: bool,
    /// `[evaluation.drift]`: the robot changed between training and evaluation.
    pub drift: DriftSection,
}

impl Default for EvaluationSection {
    fn default() -> Self {
        EvaluationSection {
            references: Vec::new(),
            seeds: 1,
            sim_test_fraction: 0.1,
            sarcos: true,
            drift: DriftSection::default(),
        }
    }
}

/// `[evaluation.drift]`: scales applied to the plant of the closed loop only
/// (the training data and every identified or learned model see the plant as
/// it was): "does the model still help when the robot warmed up or picked up a tool?"
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriftSection {
    pub enabled: bool,
    /// Multiplies viscous, Coulomb and breakaway friction, [-].
    pub friction_scale: f64,
    /// Multiplies the payload mass (needs `[payload] enabled`), [-].
    pub payload_scale: f64,
    /// Multiplies the actuator lag time constants (needs `[actuator.lag] enabled`), [-].
    pub lag_scale: f64,
}

impl Default for DriftSection {
    fn default() -> Self {
        DriftSection { enabled: false, friction_scale: 1.0, payload_scale: 1.0, lag_scale: 1.0 }
    }
}

impl DriftSection {
    /// The drifted plant (unchanged when off).
    pub fn apply(&self, cfg: &PlantConfig) -> PlantConfig {
        let mut c = cfg.clone();
        if !self.enabled {
            return c;
        }
        if let Some(f) = &mut c.nonlinearity.friction {
            for j in 0..crate::sim::arm::NJ {
                f.viscous[j] *= self.friction_scale;
                f.coulomb[j] *= self.friction_scale;
                f.stribeck[j] *= self.friction_scale;
            }
        }
        if let Some((m, _)) = &mut c.payload {
            *m *= self.payload_scale;
        }
        if let Some(t) = &mut c.nonlinearity.lag {
            for v in t.iter_mut() {
                *v *= self.lag_scale;
            }
        }
        c
    }

    /// Range checks, keys under `evaluation.drift.`.
    pub fn check(&self) -> Checked {
        range("evaluation.drift.friction_scale", self.friction_scale, 0.0, 100.0)?;
        range("evaluation.drift.payload_scale", self.payload_scale, 0.0, 100.0)?;
        range("evaluation.drift.lag_scale", self.lag_scale, 0.01, 100.0)
    }
}

impl EvaluationSection {
    /// Range checks, keys under `evaluation.`.
    pub fn check(&self) -> Checked {
        range("evaluation.sim_test_fraction", self.sim_test_fraction, 0.01, 0.9)?;
        self.drift.check()?;
        if self.seeds == 0 || self.seeds > 1000 {
            return Err(invalid("evaluation.seeds", format!("expected 1 to 1000 seeds, got {}", self.seeds)));
        }
        for (i, r) in self.references.iter().enumerate() {
            let key = format!("evaluation.references[{i}]");
            let Some(name) = &r.name else {
                return Err(invalid(&key, "every evaluation reference needs a `name`"));
            };
            r.check_at(&key)?;
            if self.references[..i].iter().any(|o| o.name.as_deref() == Some(name)) {
                return Err(invalid(&format!("{key}.name"), format!("the name '{name}' is used twice")));
            }
        }
        Ok(())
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
    /// The plant the training data comes from.
    pub plant: PlantConfig,
    /// The plant of the closed loop: `plant` with `[evaluation.drift]` applied.
    pub loop_plant: PlantConfig,
    pub data: &'a DataSection,
    /// The evaluation suite (at least one reference, names unique).
    pub references: Vec<ReferenceSection>,
    /// The seeds to run (the scenario's seed first).
    pub seeds: Vec<u64>,
    pub controller: &'a ControllerSection,
    pub models: &'a ModelsSection,
    pub evaluation: &'a EvaluationSection,
    pub output: &'a OutputSection,
    pub thresholds: &'a [ThresholdSpec],
    /// The configured SARCOS file or directory, if any.
    pub sarcos: Option<&'a Path>,
    /// `[sarcos] required`.
    pub sarcos_required: bool,
    /// `[practice]` (`--practice N` sets its runs).
    pub practice: crate::eval::practice::PracticeSection,
}

/// Run directories being written (removed by the CLI's signal handler on Ctrl-C/SIGTERM).
static UNFINISHED: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Takes the run directories that are still being written.
pub fn take_unfinished() -> Vec<PathBuf> {
    std::mem::take(&mut *UNFINISHED.lock().unwrap_or_else(|e| e.into_inner()))
}

/// Registers a directory as unfinished for as long as it lives.
struct Unfinished(PathBuf);
impl Unfinished {
    fn new(p: &Path) -> Unfinished {
        UNFINISHED.lock().unwrap_or_else(|e| e.into_inner()).push(p.to_path_buf());
        Unfinished(p.to_path_buf())
    }
}
impl Drop for Unfinished {
    fn drop(&mut self) {
        UNFINISHED.lock().unwrap_or_else(|e| e.into_inner()).retain(|p| p != &self.0);
    }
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
    /// Fail instead of skipping the SARCOS scores when the data is missing.
    pub require_sarcos: bool,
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

/// Runs a plan end to end: every seed (in parallel where cores allow; the
/// numbers do not depend on it), then the aggregate, thresholds and files.
/// `progress` receives training progress.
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
        .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o777))
        .tempdir_in(parent)
        .with_context(|| format!("cannot write in {}", parent.display()))?;
    let _unfinished = Unfinished::new(tmp.path());
    // a SARCOS file that is configured but missing is reported as skipped, not an error
    let (sarcos_path, sarcos_missing) = match data::locate_sarcos(opt.sarcos.as_deref(), plan.sarcos) {
        Ok(p) => (p, None),
        Err(e) => (None, Some(e.to_string())),
    };
    if sarcos_path.is_none() && plan.evaluation.sarcos {
        let why =
            sarcos_missing.clone().unwrap_or_else(|| format!("no SARCOS file configured ({})", data::SARCOS_HOWTO));
        if opt.require_sarcos || plan.sarcos_required {
            anyhow::bail!("the SARCOS data is required ([sarcos] required or --require-sarcos) but {why}");
        }
        // loud even with --quiet: a skipped column is easy to miss in CI
        eprintln!("warning: the SARCOS scores are skipped: {why}");
    }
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
        r.text(crate::report::record::DOC_SCENARIO, plan.text, false)?;
    }
    let q = opt.quiet;

    // 1. the evaluation suite (an unreachable reference fails here, before any work)
    let t = Instant::now();
    let mut plant = Plant::new(arm, plan.plant.clone())?;
    let mut references: Vec<(String, Sampled)> = Vec::new();
    for rf in &plan.references {
        let name = rf.label().to_string();
        let r = build(rf, plan.controller.control_rate_hz, &mut plant)
            .with_context(|| format!("evaluation reference '{name}' of {}", plan.source.display()))?;
        stage(q, &format!("reference {name}: {} with {} samples ({:.1} s)", rf.kind, r.len(), r.duration()));
        references.push((name, r));
    }
    let t_ref = t.elapsed().as_secs_f64();
    let sarcos_ds = match (&sarcos_path, plan.evaluation.sarcos) {
        (Some(p), true) => Some(Dataset::from_path(p)?),
        _ => None,
    };

    // 2. every seed: data, fits, offline scores, closed loop
    let n = plan.seeds.len();
    let workers = n.min(crate::learn::default_threads()).max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut outcomes: Vec<Option<anyhow::Result<SeedOutcome>>> = (0..n).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        if i >= n {
                            break;
                        }
                        let rec = if i == 0 { recorder.as_ref() } else { None };
                        let o = run_seed(plan, arm, plan.seeds[i], &references, sarcos_ds.as_ref(), rec, q, progress);
                        done.push((i, o));
                    }
                    done
                })
            })
            .collect();
        for h in handles {
            for (i, o) in h.join().expect("a seed's thread panicked") {
                outcomes[i] = Some(o);
            }
        }
    });
    let mut seeds: Vec<SeedOutcome> = Vec::with_capacity(n);
    for o in outcomes {
        seeds.push(o.expect("every seed ran")?);
    }

    // 3. aggregate over seeds
    let per_seed: Vec<&Value> = seeds.iter().map(|s| &s.values).collect();
    let part = |key: &str, smaller_is_worse: bool| {
        let v: Vec<&Value> = per_seed.iter().map(|s| &s[key]).collect();
        aggregate(&v, smaller_is_worse)
    };
    let mut offline = part("offline", false);
    if sarcos_ds.is_none() {
        offline["sarcos"] = json!(match (&sarcos_missing, plan.evaluation.sarcos) {
            (_, false) => "skipped: evaluation.sarcos = false".to_string(),
            (Some(e), true) => format!("skipped: {e}"),
            (None, true) => format!("skipped: no SARCOS file ({})", data::SARCOS_HOWTO),
        });
    } else if let Some(p) = &sarcos_path {
        offline["sarcos"]["file"] = json!(p.display().to_string());
    }
    let mut timing: BTreeMap<String, f64> = BTreeMap::new();
    timing.insert("reference".into(), t_ref);
    for s in &seeds {
        for (k, v) in &s.timing {
            *timing.entry(k.clone()).or_insert(0.0) += v;
        }
    }
    let first = &seeds[0];
    let mut report = json!({
        "scenario": plan.name,
        "scenario_file": plan.source.display().to_string(),
        "seed": plan.seed,
        "versions": {
            "harness": crate::VERSION,
            "mujoco": crate::sim::mujoco::version_string(),
            "libsvm": crate::learn::libsvm::version(),
            "rerun": crate::report::record::RERUN_VERSION,
        },
        "references": references.iter().zip(&plan.references).map(|((name, r), rf)| {
            (name.clone(), json!({"kind": rf.kind, "duration_s": r.duration(), "samples": r.len()}))
        }).collect::<serde_json::Map<_, _>>(),
        "split": {
            "kind": "episodes",
            "note": "the offline sim test set and the early-stopping validation set are whole held-out episodes of the generated data",
            "test_fraction": plan.evaluation.sim_test_fraction,
        },
        "controllers": controller_names(&plan.controller.baselines, &learned(plan)),
        "data": first.values["data"],
        "tracking": part("tracking", false),
        "tracking_by_reference": part("tracking_by_reference", false),
        "improvement": part("improvement", true),
        "offline": offline,
        "coverage": part("coverage", false),
        "practice": if plan.practice.runs > 0 {
            crate::eval::practice::aggregate(&per_seed.iter().map(|s| &s["practice"]).collect::<Vec<_>>())
        } else {
            Value::Null
        },
        "identified": part("identified", false),
        "seeds": {
            "count": n,
            "list": plan.seeds,
            "runs": per_seed,
        },
        "loop_timing": first.loop_timing,
    });
    let (results, pass) = check_thresholds(plan.thresholds, &report);
    report["thresholds"] = json!(results);
    report["pass"] = json!(pass);
    timing.insert("total".into(), t_all.elapsed().as_secs_f64());
    report["timing_s"] = json!(timing);

    // 4. files: the first seed's data and models, the report
    let t = Instant::now();
    first.data.write_csv(&tmp.path().join("train.csv"))?;
    std::fs::create_dir_all(tmp.path().join("models"))?;
    for (name, m) in &first.models {
        crate::learn::file::save(m, &tmp.path().join("models").join(format!("{name}.model")))?;
    }
    let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        data::write_atomic(&tmp.path().join(name), bytes).map_err(|m| anyhow::anyhow!("{m}: {name}"))
    };
    let learned_names: Vec<String> = learned(plan).iter().map(|l| l.name()).collect();
    let t_fig = Instant::now();
    let figures = crate::report::figures::render(
        &report,
        references.first().map(|(name, r)| (name.as_str(), r)),
        &first.rollouts,
        &learned_names,
    );
    let figures = match figures {
        Ok(f) => f,
        Err(m) => {
            // a picture that cannot be drawn never costs the run its numbers
            eprintln!("warning: the figures are skipped: {m}");
            report["figures_skipped"] = json!(m);
            Vec::new()
        }
    };
    report["figures"] = json!(figures
        .iter()
        .map(|(f, _)| json!({"file": f, "caption": crate::report::figures::caption(f)}))
        .collect::<Vec<_>>());
    for (f, bytes) in &figures {
        write(f, bytes)?;
    }
    report["timing_s"]["figures"] = json!(t_fig.elapsed().as_secs_f64());
    if let Some(r) = recorder {
        let t_end = references.first().map(|(_, r0)| r0.duration()).unwrap_or(0.0);
        if let Some((_, r0)) = references.first() {
            r.reference(arm, r0)?;
        }
        if results.is_empty() {
            r.event("INFO", "no thresholds in this scenario: nothing is gated", t_end)?;
        }
        for t in &results {
            let ok = t["pass"].as_bool() == Some(true);
            r.event(
                if ok { "INFO" } else { "WARN" },
                &format!(
                    "{} {} (value {})",
                    if ok { "PASS" } else { "FAIL" },
                    t["name"].as_str().unwrap_or(""),
                    t["value"].as_f64().map(|v| format!("{v:.4}")).unwrap_or_else(|| t["value"].to_string())
                ),
                t_end,
            )?;
        }
        r.text(crate::report::record::DOC_REPORT, &crate::report::text::markdown_with(&report, &|_| None), true)?;
        if report["practice"].is_object() {
            r.practice_curve(&report["practice"])?;
            r.text(crate::report::record::DOC_PRACTICE, &crate::report::text::practice_markdown(&report), true)?;
        }
        let sarcos_models: Vec<String> = plan.models.fit.iter().map(|k| k.name().to_string()).collect();
        let mut offline_sets = vec![crate::report::blueprint::OfflineSet {
            source: "sim".into(),
            label: "simulated held-out episodes".into(),
            models: ranked(&report["offline"]["sim"], &learned_names),
        }];
        if sarcos_ds.is_some() {
            offline_sets.push(crate::report::blueprint::OfflineSet {
                source: "sarcos".into(),
                label: "SARCOS test rows".into(),
                models: ranked(&report["offline"]["sarcos"], &sarcos_models),
            });
        }
        offline_sets.retain(|s| !s.models.is_empty());
        let layout = crate::report::blueprint::Layout {
            reference: references.first().map(|(n, _)| n.clone()).unwrap_or_default(),
            joints: arm.joint_names().iter().map(|j| j.to_string()).collect(),
            controllers: controller_names(&plan.controller.baselines, &learned(plan)),
            featured: crate::report::figures::featured(&report, &learned_names),
            best_learned: crate::report::figures::bests(&report, &learned_names).1,
            offline: offline_sets,
            practice: report["practice"].as_object().map(|p| crate::report::blueprint::PracticeLayout {
                models: p.iter().filter(|(_, v)| v.get("curve").is_some()).map(|(k, _)| k.clone()).collect(),
                references: report["practice"]["references"]
                    .as_array()
                    .map(|a| a.iter().filter_map(|x| x.as_str().map(String::from)).collect())
                    .unwrap_or_default(),
                runs: plan.practice.runs,
                best: p
                    .iter()
                    .filter_map(|(k, v)| {
                        let last = v["curve"].as_array()?.last()?["practised_rmse_rad"].as_f64()?;
                        Some((last, k.clone()))
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|x| x.1),
            }),
            eye: match (references.first(), first.rollouts.first()) {
                (Some((_, r0)), Some(ro)) if !ro.links.is_empty() => {
                    crate::report::blueprint::eye_for(ro.links[0][0].0, &r0.ee)
                }
                _ => None,
            },
        };
        r.blueprint(crate::report::blueprint::build(&layout))?;
        r.finish()?;
        report["timing_s"]["recording"] =
            json!(timing.get("recording").copied().unwrap_or(0.0) + t.elapsed().as_secs_f64());
    }
    if let Some(p) = &rrd_final {
        report["recording"] = json!({
            "path": p.display().to_string(),
            "rerun": crate::report::record::RERUN_VERSION,
            "contents": "the first seed's rollouts on the first evaluation reference",
        });
    }
    write("report.json", serde_json::to_string_pretty(&report)?.as_bytes())?;
    write("report.md", markdown(&report).as_bytes())?;
    let images: BTreeMap<String, Vec<u8>> = figures.into_iter().collect();
    write("report.html", crate::report::figures::html(&report, &images).as_bytes())?;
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
    let rollouts = seeds.into_iter().next().map(|s| s.rollouts).unwrap_or_default();
    Ok(RunOutcome { report, dir, pass, rollouts })
}

/// The models of an offline table (`{model: {nmse_mean, …}}`) among `names`, lowest mean nMSE first.
fn ranked(table: &Value, names: &[String]) -> Vec<String> {
    let mut v: Vec<(f64, String)> = names
        .iter()
        .filter(|n| table.get(n.as_str()).is_some())
        .map(|n| (table[n.as_str()]["nmse_mean"].as_f64().unwrap_or(f64::INFINITY), n.clone()))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v.into_iter().map(|(_, n)| n).collect()
}
