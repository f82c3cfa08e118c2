//! `harness run` end to end: the protocol of [`crate::eval::run`] between
//! the run directory's set-up and its files. Phases: the run directory staged
//! beside the target ([`Staging`]) → the SARCOS data located → the recording
//! opened (an unwritable path fails before any work) → [`evaluate`] → the
//! first seed's data and models, the figures, the recording, the report files
//! → the directory moved into place. Owns `[output]`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use serde::Deserialize;
use serde_json::Value;

use crate::control::Rollout;
use crate::data;
use crate::eval::report::{FigureInfo, RecordingInfo};
use crate::eval::run::{evaluate, locate_sarcos, Evaluation, RunPlan};
use crate::eval::scores::{controller_names, learned};
use crate::learn::ProgressFn;
use crate::report::blueprint::{self, Layout, OfflineSet, PracticeLayout};
use crate::report::figures;
use crate::report::record::{Recorder, DOC_PRACTICE, DOC_REPORT, DOC_SCENARIO, RERUN_VERSION};
use crate::report::text::{markdown, markdown_with, practice_markdown};
use crate::sim::arm::{SerialArm, SARCOS_JOINTS};

/// `[output]`
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Run directory, relative to the working directory (default: runs/<name>).
    pub dir: Option<PathBuf>,
    /// Write a Rerun recording of the run.
    pub recording: bool,
    /// Where (default: recording.rrd in the run directory).
    pub recording_path: Option<PathBuf>,
    /// The fit cache: `true` (the default directory), `false` (off) or a directory.
    pub cache: CacheSetting,
}

/// `[output] cache`: on or off, or a directory (relative to the working directory).
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(untagged)]
pub enum CacheSetting {
    On(bool),
    Dir(PathBuf),
}

/// The fit cache of a run: `off` (`--no-cache`) or `[output] cache = false`
/// turn it off; else `dir` (`--cache`), `[output] cache = "DIR"`, the
/// default directory (`learn::cache::default_dir`).
pub fn resolve_cache(dir: Option<&Path>, off: bool, setting: &CacheSetting) -> Option<crate::learn::cache::FitCache> {
    if off || matches!(setting, CacheSetting::On(false)) {
        return None;
    }
    let dir = match (dir, setting) {
        (Some(d), _) => d.to_path_buf(),
        (None, CacheSetting::Dir(d)) => d.clone(),
        (None, CacheSetting::On(_)) => match crate::learn::cache::default_dir() {
            Some(d) => d,
            None => {
                eprintln!("warning: no fit cache (neither XDG_CACHE_HOME nor HOME is set; give --cache DIR)");
                return None;
            }
        },
    };
    Some(crate::learn::cache::FitCache::new(dir))
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection { dir: None, recording: true, recording_path: None, cache: CacheSetting::On(true) }
    }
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
pub fn run_dir(plan: &RunPlan, output: &OutputSection, opt: &RunOptions) -> anyhow::Result<PathBuf> {
    let dir = opt.out.clone().or_else(|| output.dir.clone()).unwrap_or_else(|| PathBuf::from("runs").join(plan.name));
    if dir.exists() && !opt.force {
        anyhow::bail!("run directory exists (pass --force to replace it): {}", dir.display());
    }
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("run directory is a file: {}", dir.display());
    }
    Ok(dir)
}

/// A fresh directory beside the target that everything is written into,
/// moved into place at the end (removed if the run fails or is interrupted).
struct Staging {
    dir: PathBuf,
    parent: PathBuf,
    tmp: tempfile::TempDir,
    _unfinished: Unfinished,
}

impl Staging {
    fn new(dir: PathBuf) -> anyhow::Result<Staging> {
        let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
        std::fs::create_dir_all(&parent).with_context(|| format!("cannot create {}", parent.display()))?;
        let tmp = tempfile::Builder::new()
            .prefix(".harness-run-")
            .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o777))
            .tempdir_in(&parent)
            .with_context(|| format!("cannot write in {}", parent.display()))?;
        let _unfinished = Unfinished::new(tmp.path());
        Ok(Staging { dir, parent, tmp, _unfinished })
    }

    fn path(&self) -> &Path {
        self.tmp.path()
    }

    fn write(&self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        data::write_atomic(&self.path().join(name), bytes).map_err(|m| anyhow::anyhow!("{m}: {name}"))
    }

    /// Moves the staged directory into place; an old one (only with --force) goes last.
    fn commit(self) -> anyhow::Result<PathBuf> {
        let (dir, parent) = (self.dir, self.parent);
        let tmp_path = self.tmp.keep();
        if dir.exists() {
            let old = parent.join(format!(".harness-old-{}", std::process::id()));
            std::fs::rename(&dir, &old).with_context(|| format!("cannot replace {}", dir.display()))?;
            std::fs::rename(&tmp_path, &dir).with_context(|| format!("cannot move the run into {}", dir.display()))?;
            let _ = std::fs::remove_dir_all(&old);
        } else {
            std::fs::rename(&tmp_path, &dir).with_context(|| format!("cannot move the run into {}", dir.display()))?;
        }
        Ok(dir)
    }
}

/// Opens the recording before any work, so an unwritable path fails now;
/// returns it with the path it will have in the end.
fn open_recording(
    output: &OutputSection,
    opt: &RunOptions,
    staging: &Staging,
    text: &str,
) -> anyhow::Result<(Option<Recorder>, Option<PathBuf>)> {
    if opt.no_rrd || (!output.recording && opt.rrd.is_none()) {
        return Ok((None, None));
    }
    let (at, final_path) = match opt.rrd.clone().or_else(|| output.recording_path.clone()) {
        Some(p) => (p.clone(), p),
        None => (staging.path().join("recording.rrd"), staging.dir.join("recording.rrd")),
    };
    let r = Recorder::create(&at)?;
    r.text(DOC_SCENARIO, text, false)?;
    Ok((Some(r), Some(final_path)))
}

/// Runs a plan end to end and writes its run directory. `progress` receives
/// training progress.
pub fn run(
    plan: &RunPlan,
    output: &OutputSection,
    arm: &SerialArm,
    opt: &RunOptions,
    progress: Option<ProgressFn>,
) -> anyhow::Result<RunOutcome> {
    let started = Instant::now();
    let staging = Staging::new(run_dir(plan, output, opt)?)?;
    let sarcos = locate_sarcos(plan, opt.sarcos.as_deref(), opt.require_sarcos)?;
    let (recorder, rrd_final) = open_recording(output, opt, &staging, plan.text)?;
    let mut ev = evaluate(plan, arm, &sarcos, opt.quiet, progress, recorder.is_some(), started)?;
    ev.report.versions.rerun = Some(RERUN_VERSION);
    write_first_seed(&staging, &ev)?;
    let figures = draw_figures(&mut ev);
    for (f, bytes) in &figures {
        staging.write(f, bytes)?;
    }
    if let Some(r) = recorder {
        let t = Instant::now();
        record(&r, &ev.report.to_json(), &ev, plan, arm)?;
        r.finish()?;
        ev.report.timing_s.insert("recording".into(), t.elapsed().as_secs_f64());
    }
    if let Some(p) = &rrd_final {
        ev.report.recording = Some(RecordingInfo {
            path: p.display().to_string(),
            rerun: RERUN_VERSION,
            contents: "the first seed's rollouts on the first evaluation reference",
        });
    }
    ev.report.resources = Some(super::resources::resources(started));
    // report.json's document: what report.md, report.html and the printout render
    let report = ev.report.to_json();
    write_report(&staging, &report, figures, plan.text)?;
    let dir = staging.commit()?;
    let rollouts = ev.seeds.into_iter().next().map(|s| s.rollouts).unwrap_or_default();
    Ok(RunOutcome { pass: ev.pass, report, dir, rollouts })
}

/// The first seed's training data and fitted models.
fn write_first_seed(staging: &Staging, ev: &Evaluation) -> anyhow::Result<()> {
    let first = &ev.seeds[0];
    first.data.write_csv(&staging.path().join("train.csv"))?;
    std::fs::create_dir_all(staging.path().join("models"))?;
    for (name, m) in &first.models {
        crate::learn::file::save(m, &staging.path().join("models").join(format!("{name}.model")))?;
    }
    Ok(())
}

/// The PNG figures; a figure that cannot be drawn never costs the run its
/// numbers (`figures_skipped` says why).
fn draw_figures(ev: &mut Evaluation) -> Vec<(String, Vec<u8>)> {
    let t = Instant::now();
    let first_ref = ev.suite.references.first().map(|(name, r)| (name.as_str(), r));
    let figures = match figures::render(&ev.report.to_json(), first_ref, &ev.seeds[0].rollouts) {
        Ok(f) => f,
        Err(m) => {
            eprintln!("warning: the figures are skipped: {m}");
            ev.report.figures_skipped = Some(m);
            Vec::new()
        }
    };
    ev.report.figures = Some(
        figures.iter().map(|(f, _)| FigureInfo { file: f.clone(), caption: figures::caption(f).to_string() }).collect(),
    );
    ev.report.timing_s.insert("figures".into(), t.elapsed().as_secs_f64());
    figures
}

/// report.json, report.md, report.html and the scenario as run.
fn write_report(
    staging: &Staging,
    report: &Value,
    figures: Vec<(String, Vec<u8>)>,
    scenario_text: &str,
) -> anyhow::Result<()> {
    staging.write("report.json", serde_json::to_string_pretty(report)?.as_bytes())?;
    staging.write("report.md", markdown(report).as_bytes())?;
    let images: BTreeMap<String, Vec<u8>> = figures.into_iter().collect();
    staging.write("report.html", figures::html(report, &images).as_bytes())?;
    staging.write("scenario.toml", scenario_text.as_bytes())
}

/// The recording: the first seed's rollouts on the first reference, its
/// held-out predictions and practice paths, the reference, the threshold
/// events, the report, the learning curve and the blueprint.
fn record(r: &Recorder, report: &Value, ev: &Evaluation, plan: &RunPlan, arm: &SerialArm) -> anyhow::Result<()> {
    let first = &ev.seeds[0];
    if let Some((_, r0)) = ev.suite.references.first() {
        for ro in &first.rollouts {
            r.rollout(arm, ro, r0)?;
        }
        r.reference(arm, r0)?;
    }
    if let Some(tr) = &first.traces {
        for set in &tr.offline {
            let joints: Vec<&str> = if set.source == "sim" { arm.joint_names() } else { SARCOS_JOINTS.to_vec() };
            for (model, pred) in &set.predictions {
                r.offline(set.source, model, &joints, &set.truth, pred)?;
            }
        }
        for p in &tr.practice {
            r.practice_run(&p.model, p.run, &p.reference, &p.ee)?;
        }
    }
    record_events(r, ev)?;
    r.text(DOC_REPORT, &markdown_with(report, &|_| None), true)?;
    if report["practice"].is_object() {
        r.practice_curve(&report["practice"])?;
        r.text(DOC_PRACTICE, &practice_markdown(report), true)?;
    }
    r.blueprint(blueprint::build(&layout(report, ev, plan, arm)))?;
    Ok(())
}

/// Every threshold result as an event at the end of the recorded reference.
fn record_events(r: &Recorder, ev: &Evaluation) -> anyhow::Result<()> {
    let t_end = ev.suite.references.first().map(|(_, r0)| r0.duration()).unwrap_or(0.0);
    let results = &ev.report.thresholds;
    if results.is_empty() {
        r.event("INFO", "no thresholds in this scenario: nothing is gated", t_end)?;
    }
    for t in results {
        r.event(
            if t.pass { "INFO" } else { "WARN" },
            &format!(
                "{} {} (value {})",
                if t.pass { "PASS" } else { "FAIL" },
                t.name,
                t.value.map_or_else(|| "null".to_string(), |v| format!("{v:.4}"))
            ),
            t_end,
        )?;
    }
    Ok(())
}

/// The viewer layout for this run: its controllers, which of them to
/// feature, the offline sets, the practice tab and the camera.
fn layout(report: &Value, ev: &Evaluation, plan: &RunPlan, arm: &SerialArm) -> Layout {
    let learned_names: Vec<String> = learned(plan).iter().map(|l| l.name()).collect();
    let sarcos_models: Vec<String> = plan.models.fit.iter().map(|k| k.name().to_string()).collect();
    let mut offline_sets = vec![OfflineSet {
        source: "sim".into(),
        label: "simulated held-out episodes".into(),
        models: ranked(&report["offline"]["sim"], &learned_names),
    }];
    if ev.suite.sarcos.is_some() {
        offline_sets.push(OfflineSet {
            source: "sarcos".into(),
            label: "SARCOS test rows".into(),
            models: ranked(&report["offline"]["sarcos"], &sarcos_models),
        });
    }
    offline_sets.retain(|s| !s.models.is_empty());
    let first_ref = ev.suite.references.first();
    Layout {
        reference: first_ref.map(|(n, _)| n.clone()).unwrap_or_default(),
        joints: arm.joint_names().iter().map(|j| j.to_string()).collect(),
        controllers: controller_names(&plan.controller.baselines, &learned(plan)),
        featured: figures::featured(report),
        best_learned: figures::bests(report).1,
        offline: offline_sets,
        practice: practice_layout(report, plan.practice.runs),
        eye: match (first_ref, ev.seeds[0].rollouts.first()) {
            (Some((_, r0)), Some(ro)) if !ro.links.is_empty() => blueprint::eye_for(ro.links[0][0].0, &r0.ee),
            _ => None,
        },
    }
}

/// The Practice tab's contents, when the run practised.
fn practice_layout(report: &Value, runs: usize) -> Option<PracticeLayout> {
    let p = report["practice"].as_object()?;
    Some(PracticeLayout {
        models: p.iter().filter(|(_, v)| v.get("curve").is_some()).map(|(k, _)| k.clone()).collect(),
        references: report["practice"]["references"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_str().map(String::from)).collect())
            .unwrap_or_default(),
        runs,
        best: p
            .iter()
            .filter_map(|(k, v)| {
                let last = v["curve"].as_array()?.last()?["practised_rmse_rad"].as_f64()?;
                Some((last, k.clone()))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|x| x.1),
    })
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
