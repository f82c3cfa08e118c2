//! The typed results a seed's phases hand on: each controller's closed loop
//! on one reference ([`RefScore`]) and pooled over a set of references
//! ([`Pooled`]), the RMSE ratios between controllers ([`Improvement`]), the
//! drawn references' part ([`DrawnSet`]) and the seed's whole result
//! ([`SeedResult`], `seeds.runs[]` of report.json).
//! [`crate::eval::over_seeds`], [`crate::eval::offline_over`] and
//! [`crate::eval::ilc_over`] aggregate them over seeds, and
//! [`crate::eval::identified_over`] the identification's parameters
//! ([`IdentifiedResult`]) and the data's sizes field by field.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::control::Tracking;
use crate::data::NJ;
use crate::eval::coverage::Coverage;

/// What "pooled" means wherever a report says it: one controller's RMSE over
/// a set of references is the root of the tick-weighted mean of their mean
/// squares, per seed; a ratio of two controllers is the ratio of their
/// pooled RMSE, per seed, then the mean (and worst) over seeds.
pub const POOLED: &str =
    "the RMSE over the references (root of their tick-weighted mean square) per seed; a ratio is of two pooled RMSEs per seed, then the mean over seeds";

/// Why a closed loop stopped: the plant diverged.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Diverged {
    /// Always true: what a reader tells a divergence by.
    pub diverged: bool,
    pub message: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diverged_at_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticks_completed: Option<usize>,
}

/// One controller's closed loop on one reference
/// (`tracking_by_reference.<reference>.<controller>`).
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum RefScore {
    Tracked {
        #[serde(flatten)]
        tracking: Tracking,
        /// 1 when its largest joint error exceeded `[evaluation] lost_rad`
        /// (over seeds: the share of seeds that lost it).
        lost: u8,
    },
    Diverged(Diverged),
}

/// One controller pooled over a set of references (`tracking.<controller>`,
/// and `tracking_named`, `tracking_shifted`): see [`POOLED`].
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum Pooled {
    Tracked {
        #[serde(flatten)]
        tracking: Tracking,
        /// References it lost (largest joint error above `lost_rad`).
        lost: usize,
        lost_references: Vec<String>,
        /// Pooled RMSE over the references it did not lose (None: it lost all).
        rmse_rad_kept: Option<f64>,
    },
    Diverged(Diverged),
}

impl Pooled {
    pub fn rmse_rad(&self) -> Option<f64> {
        match self {
            Pooled::Tracked { tracking, .. } => Some(tracking.rmse_rad),
            Pooled::Diverged(_) => None,
        }
    }
    pub fn diverged(&self) -> Option<&Diverged> {
        match self {
            Pooled::Diverged(d) => Some(d),
            Pooled::Tracked { .. } => None,
        }
    }
}

impl RefScore {
    pub fn diverged(&self) -> Option<&Diverged> {
        match self {
            RefScore::Diverged(d) => Some(d),
            RefScore::Tracked { .. } => None,
        }
    }
}

/// A controller's RMSE ratios over others, bigger is better
/// (`improvement.<controller>`; see `scores::improvements`). A ratio the
/// controller's role does not give is None (absent from the report).
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct Improvement {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_pd: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_gravity: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_rigid_body: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_rigid_body_friction: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_rigid_body_identified: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_best_model_based: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_base: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub oracle_ratio: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub static_headroom_share: Option<f64>,
    /// Per-reference ratios (`crate::eval::robust`): median, geometric
    /// mean, and the pooled ratio without lost movements (Some(None): none left).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_best_model_based_median: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_best_model_based_geomean: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_best_model_based_kept: Option<Option<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_rigid_body_identified_median: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_rigid_body_identified_geomean: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_rigid_body_identified_kept: Option<Option<f64>>,
}

/// Controller name → its figures.
pub type ByController<T> = BTreeMap<String, T>;
/// Reference name → controller name → its closed loop there.
pub type ByReference = BTreeMap<String, ByController<RefScore>>;

/// The tracking and ratios over one set of references.
#[derive(Clone, Debug, Default)]
pub struct Scored {
    pub tracking: ByController<Pooled>,
    pub improvement: ByController<Improvement>,
}

/// The drawn (or shifted) references of a seed: each one's description,
/// its closed loops and its coverage (`drawn`, `shifted` of a seed).
#[derive(Clone, Debug, Serialize)]
pub struct DrawnSet {
    pub references: BTreeMap<String, crate::control::drawn::Described>,
    pub tracking_by_reference: ByReference,
    pub coverage: BTreeMap<String, Coverage>,
}

impl DrawnSet {
    /// A seed's drawn (or shifted) references, each one's description, and
    /// its closed loops and coverage moved out of `by_reference` and
    /// `coverage` (which keep the named ones); None without drawn references.
    pub fn take(
        drawn: &[crate::control::drawn::Drawn],
        by_reference: &mut ByReference,
        coverage: &mut BTreeMap<String, Coverage>,
    ) -> Option<DrawnSet> {
        if drawn.is_empty() {
            return None;
        }
        let mut set =
            DrawnSet { references: BTreeMap::new(), tracking_by_reference: BTreeMap::new(), coverage: BTreeMap::new() };
        for dr in drawn {
            set.references.insert(dr.name.clone(), crate::control::drawn::describe(dr));
            set.tracking_by_reference.extend(by_reference.remove(&dr.name).map(|v| (dr.name.clone(), v)));
            set.coverage.extend(coverage.remove(&dr.name).map(|v| (dr.name.clone(), v)));
        }
        Some(set)
    }
}

/// The sizes of a seed's training data and its split.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DataSummary {
    pub rows: usize,
    pub episodes: usize,
    pub train_rows: usize,
    pub validation_rows: usize,
    pub test_rows: usize,
    pub validation_episodes: Vec<u32>,
    pub test_episodes: Vec<u32>,
}

/// One model's offline score on held-out rows: nMSE as % of the target's
/// variance on the training rows, mean over the joints and per joint.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Nmse {
    pub nmse_mean: f64,
    pub nmse_per_joint: [f64; NJ],
}

/// One model on the simulated held-out episodes (`offline.sim.<model>`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SimScore {
    #[serde(flatten)]
    pub nmse: Nmse,
    /// A residual model's score on what it was fitted to (u − base).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub residual_nmse_mean: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub residual_nmse_per_joint: Option<[f64; NJ]>,
    /// The setting its validation picked (a kind that chooses).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub picked: Option<String>,
}

impl SimScore {
    pub fn plain(nmse: Nmse) -> SimScore {
        SimScore { nmse, residual_nmse_mean: None, residual_nmse_per_joint: None, picked: None }
    }
}

/// One model on the real SARCOS split (`offline.sarcos.<model>`): its
/// score, or why it was not scored.
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(untagged)]
pub enum SarcosScore {
    Scored(Nmse),
    NotScored(String),
}

/// A seed's offline scores (`offline` of a seed).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct OfflineResult {
    pub sim: BTreeMap<String, SimScore>,
    /// None: the run has no SARCOS file (or does not score on it).
    pub sarcos: Option<BTreeMap<String, SarcosScore>>,
    /// Each named reference's feedforward against the oracle's command.
    pub reference: BTreeMap<String, BTreeMap<String, Nmse>>,
}

/// How the residual models' base and the preview were had (`identified.preview`).
#[derive(Clone, Debug, Serialize)]
pub struct PreviewResult {
    pub preview_s: f64,
    /// Whether the delay was searched (`preview = "auto"`).
    pub auto: bool,
    pub delay_search: Option<crate::control::delay::DelayFit>,
    /// The plant's mean actuator lag, when it has one.
    pub plant_lag_s: Option<f64>,
}

/// How both identified baselines were picked on validation, what the
/// physical constraint changed, and whether the fallback was used
/// (`identified.selection`).
#[derive(Clone, Debug, Serialize)]
pub struct BaselineSelection {
    pub rigid_body_friction: crate::control::identify::Selection,
    pub rigid_body_identified: crate::control::identify::Selection,
    pub fallback: crate::control::identify::Fallback,
}

/// A seed's identified model-based baselines (`identified` of a seed).
#[derive(Clone, Debug, Serialize)]
pub struct IdentifiedResult {
    pub rigid_body_friction: crate::control::baselines::FrictionCompensation,
    pub rigid_body_identified: crate::control::identified::IdentifiedModel,
    /// "identified" or "nominal": what the residual models learn on top of.
    pub residual_base: &'static str,
    pub selection: BaselineSelection,
    pub preview: PreviewResult,
}

/// The closed loop's cost of one controller on the first reference of the
/// first seed (`loop_timing.<controller>`).
#[derive(Clone, Debug, Serialize)]
pub struct LoopTiming {
    pub mujoco_s_per_sim_s: f64,
    pub feedforward_s_per_sim_s: f64,
    pub feedforward_us_per_tick: f64,
    pub feedforward_us_min: f64,
    pub feedforward_us_median: f64,
    pub feedforward_us_p99: f64,
    pub feedforward_us_max: f64,
}

/// Everything one seed measured (`seeds.runs[]` of report.json).
#[derive(Clone, Debug, Serialize)]
pub struct SeedResult {
    pub seed: u64,
    pub data: DataSummary,
    /// Over the verdict's references (the near drawn ones when there are any).
    pub tracking: ByController<Pooled>,
    pub tracking_by_reference: ByReference,
    pub improvement: ByController<Improvement>,
    /// Over the named references, when the verdict's are drawn ones.
    pub tracking_named: Option<ByController<Pooled>>,
    pub improvement_named: Option<ByController<Improvement>>,
    pub drawn: Option<DrawnSet>,
    pub tracking_shifted: Option<ByController<Pooled>>,
    pub improvement_shifted: Option<ByController<Improvement>>,
    pub shifted: Option<DrawnSet>,
    /// The named references' coverage.
    pub coverage: BTreeMap<String, Coverage>,
    pub offline: OfflineResult,
    /// None without practice.
    pub practice: Option<PracticeResult>,
    /// None without ILC.
    pub ilc: Option<IlcResult>,
    /// None without `[evaluation] gain_scales` (or without a target).
    pub gains: Option<GainsResult>,
    pub identified: IdentifiedResult,
    pub nominal_error: Option<crate::sim::nominal::NominalError>,
    /// Per model: how its fit was had (cached, fitted, refitted).
    pub fit_cache: BTreeMap<String, String>,
    /// Loop figures (rollouts, `offline.reference` nMSEs) and how many were read from loop records.
    pub loop_figures: usize,
    pub loop_records_read: usize,
}

/// One point of a learner's practice curve: after `after_runs` practice runs
/// and the refit, its RMSE on every evaluation reference.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PracticePoint {
    pub after_runs: usize,
    pub rows_added: usize,
    pub refit_s: f64,
    pub rmse_rad: BTreeMap<String, f64>,
    /// Pooled over the practised references (None: one of them has no loop).
    pub practised_rmse_rad: Option<f64>,
    /// Pooled over the others (None: there are none, or one has no loop).
    pub held_out_rmse_rad: Option<f64>,
}

/// One learner's practice (`practice.<model>` of a seed).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Practised {
    pub curve: Vec<PracticePoint>,
    /// The first point whose practised RMSE beats the best model-based
    /// baseline's (None: none did).
    pub runs_to_beat_best_model_based: Option<usize>,
    /// The best model-based RMSE over the last point's, practised.
    pub improvement_over_best_model_based: Option<f64>,
    /// Relative RMSE change from before practice to the last point.
    pub practised_change: Option<f64>,
    pub held_out_change: Option<f64>,
    /// Why the practice stopped early (a loop diverged).
    pub stopped: Option<String>,
}

/// A seed's practice (`practice` of a seed): what was practised, and each learner's curve.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PracticeResult {
    pub runs: usize,
    pub references: Vec<String>,
    pub held_out_references: Vec<String>,
    /// Pooled over the practised references (infinite, written null: no model-based baseline ran).
    pub best_model_based_rmse_rad: f64,
    #[serde(flatten)]
    pub learners: BTreeMap<String, Practised>,
}

/// One reference's ILC learning curve (`ilc.by_reference.<reference>`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct IlcCurve {
    /// RMSE after each trial (trial 0: `rigid_body_identified` alone).
    pub rmse_rad_by_trial: Vec<f64>,
    pub diverged_trial: Option<usize>,
}

/// ILC and the oracle on one named reference with one effect switched off
/// (`ilc.effects_off.<effect>.by_reference.<reference>`).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(untagged)]
pub enum EffectOffScore {
    Tracked { rmse_rad_by_trial: Vec<f64>, oracle_rmse_rad: f64, over_oracle: f64 },
    Diverged { diverged_trial: Option<usize>, oracle_diverged: bool },
}

/// One effect switched off (`ilc.effects_off.<effect>`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EffectOff {
    pub by_reference: BTreeMap<String, EffectOffScore>,
}

/// A seed's `ilc`: its settings, the curves pooled and per reference, and
/// with `[controller.ilc] effects_off` the same with each effect off.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct IlcResult {
    pub trials: usize,
    pub gain: f64,
    pub lead_s: f64,
    pub cutoff_hz: f64,
    /// Pooled over the verdict's references (None: one of them diverged).
    pub rmse_rad_by_trial: Option<Vec<f64>>,
    /// Pooled over the named references.
    pub named_rmse_rad_by_trial: Option<Vec<f64>>,
    pub by_reference: BTreeMap<String, IlcCurve>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effects_off: Option<BTreeMap<String, EffectOff>>,
}

/// One controller's pooled RMSE at each gain scale and the smallest scale
/// that keeps the target (`gains.by_controller.<controller>` of a seed).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct GainsCurve {
    /// None where a loop diverged at that scale.
    pub rmse_rad_by_scale: Vec<Option<f64>>,
    /// None: it missed the target even at full gains.
    pub smallest_scale: Option<f64>,
}

/// A seed's `gains` (`[evaluation] gain_scales`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct GainsResult {
    /// rigid_body_identified's pooled RMSE at full gains.
    pub target_rmse_rad: f64,
    /// The scales, 1 first, then from large to small.
    pub scales: Vec<f64>,
    pub by_controller: BTreeMap<String, GainsCurve>,
}
