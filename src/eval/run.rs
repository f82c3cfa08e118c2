//! `harness run`, the protocol, as named phases: the SARCOS data located
//! ([`locate_sarcos`]) → the evaluation suite built ([`build_suite`]) → every
//! seed (training data, baselines, fits, closed loops, scores, practice;
//! [`run_seeds`], one seed in [`crate::eval::seed`]) → the aggregate over
//! seeds with the thresholds ([`aggregate_report`]). [`evaluate`] runs them
//! in that order; the presentation stage (`report::run`) writes the files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use serde::Serialize;

use crate::control::drawn::Role;
use crate::control::reference::build;
use crate::data::{self, Dataset};
use crate::eval::context::{SeedContext, SeedOutcome, Suite};
use crate::eval::coverage::Coverage;
use crate::eval::identified_over::{data_over, identified_over};
use crate::eval::ilc_over::ilc_over;
use crate::eval::offline_over::OfflineOver;
use crate::eval::over_seeds::{
    by_reference_over, coverage_over, improvement_over, json_of, pooled_over, seeds_at, At, Differ, Keyed, Worse,
};
use crate::eval::practice_over::practice_over;
use crate::eval::report::{
    DrawnCoverage, DrawnSummary, FitCacheSummary, MainVerdict, NullControl, PracticeSection, ReferenceInfo, Report,
    SeedsSection, SplitInfo, Versions,
};
use crate::eval::results::{ByController, DrawnSet, Improvement, OfflineResult, Pooled, SeedResult};
use crate::eval::scores::{controller_names, learned};
use crate::eval::seed::run_seed;
use crate::eval::thresholds::check_thresholds;
use crate::eval::verdict::{ImprovementMap, TrackingMap, Verdict};
use crate::learn::ProgressFn;
use crate::sim::arm::SerialArm;
use crate::sim::plant::Plant;

pub use crate::eval::plan::{DriftSection, EvaluationSection, RunPlan};

/// Where the SARCOS data comes from, or why its column is skipped.
pub struct SarcosSource {
    pub path: Option<PathBuf>,
    /// Why the configured data was not found.
    pub missing: Option<String>,
}

/// Phase 0: the SARCOS file (`--sarcos`, `[sarcos] path`, `HARNESS_SARCOS`).
/// A file that is configured but missing skips the SARCOS column with a
/// warning (loud even with `--quiet`), or is an error when it is required.
pub fn locate_sarcos(plan: &RunPlan, cli: Option<&Path>, require: bool) -> anyhow::Result<SarcosSource> {
    let (path, missing) = match data::locate_sarcos(cli, plan.sarcos) {
        Ok(p) => (p, None),
        Err(e) => (None, Some(e.to_string())),
    };
    if path.is_none() && plan.evaluation.sarcos {
        let why = missing.clone().unwrap_or_else(|| format!("no SARCOS file configured ({})", data::SARCOS_HOWTO));
        if require || plan.sarcos_required {
            anyhow::bail!("the SARCOS data is required ([sarcos] required or --require-sarcos) but {why}");
        }
        // loud even with --quiet: a skipped column is easy to miss in CI
        eprintln!("warning: the SARCOS scores are skipped: {why}");
    }
    Ok(SarcosSource { path, missing })
}

/// Builds every reference (an unreachable one fails here, before any work)
/// and loads the SARCOS data when it is scored.
pub fn build_suite(plan: &RunPlan, arm: &SerialArm, sarcos: &SarcosSource, quiet: bool) -> anyhow::Result<Suite> {
    let t = Instant::now();
    let mut plant = Plant::new(arm, plan.plant.clone())?;
    let mut references = Vec::new();
    for rf in &plan.references {
        let name = rf.label().to_string();
        let r = build(rf, plan.controller.control_rate_hz, &mut plant)
            .with_context(|| format!("evaluation reference '{name}' of {}", plan.source.display()))?;
        if !quiet {
            eprintln!("reference {name}: {} with {} samples ({:.1} s)", rf.kind, r.len(), r.duration());
        }
        references.push((name, r));
    }
    let seconds = t.elapsed().as_secs_f64();
    let sarcos_path = sarcos.path.clone();
    let sarcos = match (&sarcos.path, plan.evaluation.sarcos) {
        (Some(p), true) => Some(Dataset::from_path(p)?),
        _ => None,
    };
    let external = crate::eval::external::Externals::load(plan)
        .with_context(|| format!("loading the external models of {}", plan.source.display()))?;
    let sarcos_is_test_file = sarcos_path.as_deref().is_some_and(data::is_sarcos_test_file);
    Ok(Suite { references, sarcos, sarcos_is_test_file, external, seconds })
}

/// Phase 2: every seed of the plan, in parallel where cores allow (the
/// numbers do not depend on it), in seed order. The first seed keeps the
/// traces the recording shows when `keep_traces`.
pub fn run_seeds(
    plan: &RunPlan,
    arm: &SerialArm,
    suite: &Suite,
    quiet: bool,
    progress: Option<ProgressFn>,
    keep_traces: bool,
) -> anyhow::Result<Vec<SeedOutcome>> {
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
                        let keep_traces = keep_traces && i == 0;
                        // the last seeds leave workers idle: give them the spare cores
                        let spare_threads = crate::learn::default_threads().saturating_sub(n - i);
                        let seed = plan.seeds[i];
                        // with an observer, a fit's progress is told with its seed
                        let told = plan.observer.map(|o| move |p: &crate::learn::Progress| o.fit(seed, p));
                        let progress: Option<ProgressFn> = match &told {
                            Some(f) => Some(f),
                            None => progress,
                        };
                        let (keep_rollouts, loop_records) = (i == 0, Default::default());
                        let cx = SeedContext {
                            plan,
                            arm,
                            seed,
                            quiet,
                            progress,
                            keep_traces,
                            keep_rollouts,
                            spare_threads,
                            loop_records,
                        };
                        let o = run_seed(&cx, suite);
                        if let Some(obs) = plan.observer {
                            obs.done(seed, o.is_ok());
                        }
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
    outcomes.into_iter().map(|o| o.expect("every seed ran")).collect()
}

/// `offline` over seeds ([`crate::eval::offline_over`]), with the SARCOS
/// file or why it was skipped.
fn offline_over(plan: &RunPlan, suite: &Suite, sarcos: &SarcosSource, per_seed: &[&SeedResult], at: At) -> OfflineOver {
    let skipped = suite.sarcos.is_none().then(|| match (&sarcos.missing, plan.evaluation.sarcos) {
        (_, false) => "skipped: evaluation.sarcos = false".to_string(),
        (Some(e), true) => format!("skipped: {e}"),
        (None, true) => format!("skipped: no SARCOS file ({})", data::SARCOS_HOWTO),
    });
    let file = sarcos.path.as_ref().map(|p| p.display().to_string());
    let offline: Vec<&OfflineResult> = per_seed.iter().map(|s| &s.offline).collect();
    crate::eval::offline_over::offline_over(&offline, at, skipped, file)
}

/// Phase 3: the report — every per-seed number as mean, std and worst over
/// seeds, the per-seed values, the thresholds and the verdict. `started` is
/// when the run began (for `timing_s.total`).
pub fn aggregate_report(
    plan: &RunPlan,
    suite: &Suite,
    sarcos: &SarcosSource,
    seeds: &[SeedOutcome],
    started: Instant,
) -> Report {
    let per_seed: Vec<&SeedResult> = seeds.iter().map(|s| &s.values).collect();
    let ids: Vec<u64> = per_seed.iter().map(|s| s.seed).collect();
    let at = |field: &'static str| At { field, seeds: &ids, worse: Worse::Larger };
    type Of<'a, T> = &'a dyn Fn(&SeedResult) -> Option<&ByController<T>>;
    let set = |fields: [&'static str; 2], t: Of<Pooled>, i: Of<Improvement>| SetOver {
        tracking: some_seeds(&per_seed, fields[0], t, |v| pooled_over(v, at(fields[0]))),
        improvement: some_seeds(&per_seed, fields[1], i, |v| improvement_over(v, at(fields[1]))),
    };
    let verdict_set = set(["tracking", "improvement"], &|s| Some(&s.tracking), &|s| Some(&s.improvement));
    let named =
        set(["tracking_named", "improvement_named"], &|s| s.tracking_named.as_ref(), &|s| s.improvement_named.as_ref());
    let shifted = set(["tracking_shifted", "improvement_shifted"], &|s| s.tracking_shifted.as_ref(), &|s| {
        s.improvement_shifted.as_ref()
    });
    let mut timing: BTreeMap<String, f64> = BTreeMap::new();
    timing.insert("reference".into(), suite.seconds);
    for s in seeds {
        for (k, v) in &s.timing {
            *timing.entry(k.clone()).or_insert(0.0) += v;
        }
    }
    let learned_names: Vec<String> = learned(plan).iter().map(|l| l.name()).collect();
    let residual_names: Vec<String> = learned(plan).iter().filter(|l| l.residual).map(|l| l.name()).collect();
    let drawn_on = plan.evaluation.drawn.count > 0;
    let mut report = Report {
        scenario: plan.name.to_string(),
        scenario_file: plan.source.display().to_string(),
        seed: plan.seed,
        versions: Versions {
            harness: crate::VERSION,
            mujoco: crate::sim::mujoco::version_string(),
            libsvm: crate::learn::libsvm::version(),
            rerun: None,
        },
        references: suite
            .references
            .iter()
            .zip(&plan.references)
            .map(|((name, r), rf)| {
                (name.clone(), ReferenceInfo { kind: rf.kind.clone(), duration_s: r.duration(), samples: r.len() })
            })
            .collect(),
        split: SplitInfo {
            kind: "episodes",
            note: "the offline sim test set and the early-stopping validation set are whole held-out episodes of the generated data",
            test_fraction: plan.evaluation.sim_test_fraction,
        },
        controllers: controller_names(&plan.controller.baselines, &learned(plan)),
        data: data_over(&of_seeds(&per_seed, |s| &s.data), &ids),
        tracking_by_reference: by_reference_over(&of_seeds(&per_seed, |s| &s.tracking_by_reference), at("tracking_by_reference")),
        drawn: drawn_summary(plan, &per_seed, Role::Near),
        shifted: drawn_summary(plan, &per_seed, Role::Shifted),
        offline: offline_over(plan, suite, sarcos, &per_seed, at("offline")),
        coverage: coverage_over(&of_seeds(&per_seed, |s| &s.coverage), at("coverage")),
        practice: match practice_over(&per_seed.iter().map(|s| s.practice.as_ref()).collect::<Vec<_>>(), &plan.seeds) {
            Ok(p) => PracticeSection::Over(p),
            Err(d) => PracticeSection::Differ(d),
        },
        ilc: ilc_over(&per_seed.iter().map(|s| s.ilc.as_ref()).collect::<Vec<_>>(), at("ilc")),
        gains: crate::eval::gains::aggregate(&per_seed.iter().map(|s| s.gains.as_ref()).collect::<Vec<_>>(), &ids),
        identified: identified_over(&of_seeds(&per_seed, |s| &s.identified), &ids),
        seeds: SeedsSection {
            count: seeds.len(),
            list: plan.seeds.clone(),
            tuning: crate::eval::tuning::summary(&plan.evaluation.tuning, &plan.seeds),
            runs: per_seed.iter().map(|s| (*s).clone()).collect(),
        },
        loop_timing: seeds[0].loop_timing.clone(),
        control: plan.null_models.map(|null| NullControl {
            kind: "null_models",
            null_models: null.name(),
            note: format!("{}; a gate that holds here does not tell a model that learned from one that did not", null.note()),
        }),
        fit_cache: fit_cache_summary(plan, &per_seed),
        verdict: MainVerdict {
            verdict: verdict_set.verdict(&learned_names, &residual_names),
            over: if drawn_on { "drawn" } else { "named" },
        },
        // with drawn references, the same verdict on the named references beside it
        verdict_named: drawn_on.then(|| named.verdict(&learned_names, &residual_names)),
        verdict_shifted: (plan.evaluation.shifted.count > 0).then(|| shifted.verdict(&learned_names, &residual_names)),
        tracking: verdict_set.tracking,
        improvement: verdict_set.improvement,
        tracking_named: named.tracking,
        improvement_named: named.improvement,
        tracking_shifted: shifted.tracking,
        improvement_shifted: shifted.improvement,
        thresholds: Vec::new(),
        pass: false,
        timing_s: BTreeMap::new(),
        figures: None,
        figures_skipped: None,
        recording: None,
        resources: None,
    };
    // the gates read report.json's document: their metrics are its paths
    let (results, pass) = check_thresholds(plan.thresholds, &report.to_json());
    report.thresholds = results;
    report.pass = pass;
    timing.insert("total".into(), started.elapsed().as_secs_f64());
    report.timing_s = timing;
    report
}

/// One section of every seed's result, in seed order.
fn of_seeds<'a, T>(per_seed: &[&'a SeedResult], f: impl Fn(&'a SeedResult) -> &'a T) -> Vec<&'a T> {
    per_seed.iter().map(|s| f(s)).collect()
}

/// `drawn` (or `shifted`) of the report: the distribution the references
/// were drawn from, how many per seed (each seed's in `seeds.runs[].drawn`),
/// and how far they lie from the training data (coverage, mean over seeds of
/// each seed's median over its references); None when off.
fn drawn_summary(plan: &RunPlan, per_seed: &[&SeedResult], role: Role) -> Option<DrawnSummary> {
    let (s, of): (_, fn(&SeedResult) -> Option<&DrawnSet>) = match role {
        Role::Near => (&plan.evaluation.drawn, |r| r.drawn.as_ref()),
        Role::Shifted => (&plan.evaluation.shifted, |r| r.shifted.as_ref()),
    };
    if s.count == 0 {
        return None;
    }
    let kinds: BTreeMap<String, usize> =
        per_seed.iter().filter_map(|v| of(v)).flat_map(|o| o.references.values()).fold(BTreeMap::new(), |mut m, r| {
            *m.entry(r.kind.clone()).or_insert(0) += 1;
            m
        });
    // per seed: the median over its references of a coverage figure; then the mean over seeds
    let over_seeds = |field: fn(&Coverage) -> f64| -> Option<f64> {
        let per: Vec<f64> = per_seed
            .iter()
            .filter_map(|v| of(v))
            .map(|c| {
                let v: Vec<f64> = c.coverage.values().map(field).collect();
                crate::eval::coverage::quantile(&v, 0.5)
            })
            .collect();
        if per.is_empty() || per.len() != per_seed.len() || per.iter().any(|x| !x.is_finite()) {
            return None;
        }
        Some(per.iter().sum::<f64>() / per.len() as f64)
    };
    // the distribution as it acted: the role's defaults filled in
    let mut distribution = s.clone();
    distribution.centre_at = Some(s.centre_at(role).to_string());
    distribution.min_speed_ratio = Some(s.min_speed_ratio(role));
    Some(DrawnSummary {
        count_per_seed: s.count,
        kinds,
        distribution,
        coverage: DrawnCoverage {
            nn_distance_median: over_seeds(|c| c.nn_distance_median),
            held_out_median: over_seeds(|c| c.held_out_median),
            speed_ratio: over_seeds(|c| c.speed_ratio),
            note: "per seed the median over its references, then the mean over seeds: the distance to the nearest training row (standardised inputs), a held-out training episode's for comparison, and the peak speed over the training data's (worst joint)",
        },
        note: match role {
            Role::Near => "references drawn per seed from their own random stream (never from the training data's generator); the verdict, the shares and the gates are over them, the named references are reported beside them (tracking_named, improvement_named, verdict_named)",
            Role::Shifted => "references drawn per seed away from the training excitation (centre_at, min_speed_ratio), from a random stream of their own; reported beside the verdict (tracking_shifted, improvement_shifted, verdict_shifted), not gated unless a threshold names them",
        },
    })
}

/// `fit_cache` of the report: the directory and how many of the run's fits
/// came from it (per seed and model in `seeds.runs[].fit_cache`).
fn fit_cache_summary(plan: &RunPlan, per_seed: &[&SeedResult]) -> FitCacheSummary {
    let statuses: Vec<&str> = per_seed.iter().flat_map(|s| s.fit_cache.values().map(String::as_str)).collect();
    let count = |p: &str| statuses.iter().filter(|s| s.starts_with(p)).count();
    FitCacheSummary {
        dir: plan.cache.as_ref().map(|c| c.dir.display().to_string()),
        identity: plan.cache.as_ref().map(|c| c.identity.clone()),
        fits: statuses.len(),
        cached: count("cached"),
        fitted: count("fitted"),
        refitted: count("refitted"),
        not_stored: statuses.iter().filter(|s| s.contains("not stored")).count(),
        loop_figures: per_seed.iter().map(|s| s.loop_figures).sum(),
        loop_records_read: per_seed.iter().map(|s| s.loop_records_read).sum(),
    }
}

/// `f` of every seed aggregated by `over`; None when no seed has it, and
/// the seeds that lack it named when only some do.
fn some_seeds<T: Serialize + ?Sized, A>(
    per_seed: &[&SeedResult],
    field: &str,
    f: &dyn Fn(&SeedResult) -> Option<&T>,
    over: impl Fn(&[&T]) -> A,
) -> Option<Keyed<A>> {
    let v: Vec<&T> = per_seed.iter().filter_map(|s| f(s)).collect();
    if v.is_empty() {
        return None;
    }
    if v.len() < per_seed.len() {
        let ids: Vec<u64> = per_seed.iter().map(|s| s.seed).collect();
        return Some(Keyed::Differ(Differ {
            why: format!("missing on {}", seeds_at(&ids, |i| f(per_seed[i]).is_none())),
            field: field.to_string(),
            per_seed: per_seed.iter().map(|s| json_of(&f(s))).collect(),
        }));
    }
    Some(Keyed::Over(over(&v)))
}

/// One set of references' tracking and ratios over seeds, and its verdict.
struct SetOver {
    tracking: Option<Keyed<TrackingMap>>,
    improvement: Option<Keyed<ImprovementMap>>,
}

impl SetOver {
    fn verdict(&self, learned: &[String], residual: &[String]) -> Verdict {
        let t = self.tracking.as_ref().and_then(Keyed::get);
        let i = self.improvement.as_ref().and_then(Keyed::get);
        crate::eval::verdict::verdict(t, i, learned, residual)
    }
}

/// What the protocol produced: the report (verdict included), the suite and every seed.
pub struct Evaluation {
    pub report: Report,
    pub pass: bool,
    pub suite: Suite,
    pub seeds: Vec<SeedOutcome>,
}

/// The phases in order, from a located SARCOS source to the verdict.
pub fn evaluate(
    plan: &RunPlan,
    arm: &SerialArm,
    sarcos: &SarcosSource,
    quiet: bool,
    progress: Option<ProgressFn>,
    keep_traces: bool,
    started: Instant,
) -> anyhow::Result<Evaluation> {
    let suite = build_suite(plan, arm, sarcos, quiet)?;
    let seeds = run_seeds(plan, arm, &suite, quiet, progress, keep_traces)?;
    let report = aggregate_report(plan, &suite, sarcos, &seeds, started);
    let pass = report.pass;
    Ok(Evaluation { report, pass, suite, seeds })
}
