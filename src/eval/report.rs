//! The report of a run as a typed structure ([`Report`]): what
//! [`crate::eval::run::aggregate_report`] assembles from the typed
//! aggregates over seeds, what the gates are checked on, and what the
//! presentation stage (`report::run`) completes (figures, recording,
//! resources) and writes as report.json, whose keys are its fields'.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;

use crate::control::drawn::DrawnSection;
use crate::eval::gains::GainsSection;
use crate::eval::identified_over::{DataOver, IdentifiedOver};
use crate::eval::ilc_over::IlcOver;
use crate::eval::offline_over::OfflineOver;
use crate::eval::over_seeds::{CoverageOver, Differ, Keyed, LoopOver};
use crate::eval::practice_over::PracticeOver;
use crate::eval::results::{LoopTiming, SeedResult};
use crate::eval::thresholds::ThresholdResult;
use crate::eval::tuning::TuningSummary;
use crate::eval::verdict::{ImprovementMap, TrackingMap, Verdict};
use crate::learn::cache::Identity;

/// What was run with what.
#[derive(Clone, Debug, Serialize)]
pub struct Versions {
    pub harness: &'static str,
    pub mujoco: String,
    pub libsvm: i32,
    /// Set by the presentation stage, which writes the recording.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rerun: Option<&'static str>,
}

/// One evaluation reference as built (`references.<name>`).
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceInfo {
    pub kind: String,
    pub duration_s: f64,
    pub samples: usize,
}

/// How the generated data were split (`split`).
#[derive(Clone, Debug, Serialize)]
pub struct SplitInfo {
    pub kind: &'static str,
    pub note: &'static str,
    pub test_fraction: f64,
}

/// The drawn references' coverage (`drawn.coverage`): per seed the median
/// over its references, then the mean over seeds (null where a seed lacks one).
#[derive(Clone, Debug, Serialize)]
pub struct DrawnCoverage {
    pub nn_distance_median: Option<f64>,
    pub held_out_median: Option<f64>,
    pub speed_ratio: Option<f64>,
    pub note: &'static str,
}

/// `drawn` (or `shifted`): the distribution the references were drawn
/// from (`centre_at` and `min_speed_ratio` as they acted), how many per
/// seed, the kinds drawn over every seed and the coverage.
#[derive(Clone, Debug, Serialize)]
pub struct DrawnSummary {
    pub count_per_seed: usize,
    pub kinds: BTreeMap<String, usize>,
    pub distribution: DrawnSection,
    pub coverage: DrawnCoverage,
    pub note: &'static str,
}

/// `practice`: over seeds, or where some seeds practised and others did not.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum PracticeSection {
    Over(Option<PracticeOver>),
    Differ(Differ),
}

/// `seeds`.
#[derive(Clone, Debug, Serialize)]
pub struct SeedsSection {
    pub count: usize,
    pub list: Vec<u64>,
    pub tuning: TuningSummary,
    pub runs: Vec<SeedResult>,
}

/// `control`: the null-model control the run is (null for a normal run).
#[derive(Clone, Debug, Serialize)]
pub struct NullControl {
    pub kind: &'static str,
    pub null_models: &'static str,
    pub note: String,
}

/// `fit_cache`: the directory and how many of the run's fits came from it.
#[derive(Clone, Debug, Serialize)]
pub struct FitCacheSummary {
    pub dir: Option<String>,
    pub identity: Option<Identity>,
    pub fits: usize,
    pub cached: usize,
    pub fitted: usize,
    pub refitted: usize,
    pub not_stored: usize,
    /// Loop figures (each rollout's, each `offline.reference` nMSE), over seeds.
    pub loop_figures: usize,
    /// How many of them were read from loop records.
    pub loop_records_read: usize,
}

/// `verdict`: the verdict over the verdict's references and which they are.
#[derive(Clone, Debug, Serialize)]
pub struct MainVerdict {
    #[serde(flatten)]
    pub verdict: Verdict,
    /// "drawn" or "named".
    pub over: &'static str,
}

/// One figure written beside the report.
#[derive(Clone, Debug, Serialize)]
pub struct FigureInfo {
    pub file: String,
    pub caption: String,
}

/// `recording`: where the Rerun recording is and what it holds.
#[derive(Clone, Debug, Serialize)]
pub struct RecordingInfo {
    pub path: String,
    pub rerun: &'static str,
    pub contents: &'static str,
}

/// `resources`: what the run cost the machine (null where `getrusage` failed).
#[derive(Clone, Debug, Serialize)]
pub struct Resources {
    pub wall_s: f64,
    pub cpu_s: Option<f64>,
    pub peak_rss_mb: Option<f64>,
    /// The machine it ran on.
    pub host: Host,
}

/// `resources.host`: the machine a run's times were measured on.
#[derive(Clone, Debug, Serialize)]
pub struct Host {
    /// /proc/cpuinfo's model name, with its family and model.
    pub cpu: String,
    /// Threads this process may use.
    pub threads: usize,
    /// The widest vector unit the kernels dispatch to: AVX-512, AVX2+FMA, SSE4.2.
    pub simd: String,
    /// CPU 0's level-2 cache (KB), from sysfs.
    pub l2_kb_per_core: Option<u64>,
    /// CPU 0's level-3 cache (KB), shared.
    pub l3_kb: Option<u64>,
}

/// The whole report (report.json; docs/run.md lists its keys).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub scenario: String,
    pub scenario_file: String,
    pub seed: u64,
    pub versions: Versions,
    pub references: BTreeMap<String, ReferenceInfo>,
    pub split: SplitInfo,
    pub controllers: Vec<String>,
    pub data: DataOver,
    pub tracking: Option<Keyed<TrackingMap>>,
    pub tracking_by_reference: BTreeMap<String, Keyed<BTreeMap<String, Keyed<LoopOver>>>>,
    pub improvement: Option<Keyed<ImprovementMap>>,
    pub tracking_named: Option<Keyed<TrackingMap>>,
    pub improvement_named: Option<Keyed<ImprovementMap>>,
    pub drawn: Option<DrawnSummary>,
    pub tracking_shifted: Option<Keyed<TrackingMap>>,
    pub improvement_shifted: Option<Keyed<ImprovementMap>>,
    pub shifted: Option<DrawnSummary>,
    pub offline: OfflineOver,
    pub coverage: BTreeMap<String, Keyed<CoverageOver>>,
    pub practice: PracticeSection,
    pub ilc: Keyed<Option<IlcOver>>,
    pub gains: Option<GainsSection>,
    pub identified: IdentifiedOver,
    pub seeds: SeedsSection,
    pub loop_timing: BTreeMap<String, LoopTiming>,
    pub control: Option<NullControl>,
    pub fit_cache: FitCacheSummary,
    pub verdict: MainVerdict,
    /// With drawn references: the same verdict over the named references.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub verdict_named: Option<Verdict>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub verdict_shifted: Option<Verdict>,
    pub thresholds: Vec<ThresholdResult>,
    pub pass: bool,
    /// Wall seconds per stage, summed over seeds (`total`: the run's).
    pub timing_s: BTreeMap<String, f64>,
    /// The presentation stage's: the figures written, or why none could be drawn.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub figures: Option<Vec<FigureInfo>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub figures_skipped: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingInfo>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resources: Option<Resources>,
}

impl Report {
    /// report.json's document (keys sorted, as every report has been written).
    pub fn to_json(&self) -> Value {
        crate::eval::over_seeds::json_of(self)
    }
}
