//! What a run is asked to do: `[evaluation]` (the suite, the seeds, the
//! offline scores, the drift between training and evaluation) and the
//! resolved [`RunPlan`] every phase reads.

use std::path::Path;

use serde::Deserialize;

use crate::control::closed_loop::ControllerSection;
use crate::control::reference::ReferenceSection;
use crate::data::generate::DataSection;
use crate::data::motion::Sampled;
use crate::eval::thresholds::ThresholdSpec;
use crate::learn::params::ModelsSection;
use crate::sim::plant::PlantConfig;
use crate::sim::settings::{invalid, range, Checked, SettingsError};

/// `[evaluation]`: the evaluation suite, the seeds and the offline scores.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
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
    /// `[evaluation.sensors]`: what the closed loop's feedback measures.
    pub sensors: FeedbackSensorsSection,
    /// `[evaluation.drawn]`: references drawn per seed from a stated
    /// distribution; when on, the verdict, the shares and the gates are over them.
    pub drawn: crate::control::drawn::DrawnSection,
    /// `[evaluation.shifted]`: a second drawn distribution, away from the
    /// training excitation (the middle of the joint ranges, faster than the
    /// training data's peak speed); reported beside the verdict's.
    pub shifted: crate::control::drawn::DrawnSection,
    /// A movement is lost by a controller whose largest joint error on it
    /// exceeds this, rad: named per reference and counted, not averaged.
    pub lost_rad: f64,
    /// Gains at equal accuracy: scales (0 < s < 1) of the PD gains at which
    /// every controller is also run on the verdict's references
    /// ([`crate::eval::gains`]); empty: off.
    pub gain_scales: Vec<f64>,
    /// `[[evaluation.tuning]]`: the settings chosen by looking at results,
    /// and the seeds they were chosen on ([`crate::eval::tuning`]).
    pub tuning: Vec<crate::eval::tuning::TuningEntry>,
}

/// `[evaluation.sensors]`: Gaussian noise (std) on the joint position and
/// velocity the PD feedback (and gravity compensation) of every controller
/// reads; the same draw for every controller. Unset: the data's
/// `[data.noise] q` and `qd`, as on the robot the data came from.
#[derive(Clone, Debug, Default, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FeedbackSensorsSection {
    /// rad
    pub q: Option<f64>,
    /// rad/s
    pub qd: Option<f64>,
}

impl Default for EvaluationSection {
    fn default() -> Self {
        EvaluationSection {
            references: Vec::new(),
            seeds: 1,
            sim_test_fraction: 0.1,
            sarcos: true,
            drift: DriftSection::default(),
            sensors: FeedbackSensorsSection::default(),
            drawn: crate::control::drawn::DrawnSection::default(),
            shifted: crate::control::drawn::DrawnSection::default(),
            lost_rad: 0.3,
            gain_scales: Vec::new(),
            tuning: Vec::new(),
        }
    }
}

/// `[evaluation.drift]`: scales applied to the plant of the closed loop only
/// (the training data and every identified or learned model see the plant as
/// it was): "does the model still help when the robot warmed up or picked up a tool?"
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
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
        range("evaluation.lost_rad", self.lost_rad, 1e-4, 10.0)?;
        for &g in &self.gain_scales {
            range("evaluation.gain_scales", g, 0.01, 1.0)?;
        }
        self.drift.check()?;
        self.drawn.check(crate::control::drawn::Role::Near)?;
        self.shifted.check(crate::control::drawn::Role::Shifted)?;
        crate::eval::tuning::check(&self.tuning)?;
        if let Some(v) = self.sensors.q {
            range("evaluation.sensors.q", v, 0.0, 1.0)?;
        }
        if let Some(v) = self.sensors.qd {
            range("evaluation.sensors.qd", v, 0.0, 10.0)?;
        }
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
    /// `[nominal.error]`, drawn anew for every seed into both plants.
    pub nominal_error: &'a crate::sim::nominal::NominalErrorSection,
    pub data: &'a DataSection,
    /// The evaluation suite (at least one reference, names unique).
    pub references: Vec<ReferenceSection>,
    /// The seeds to run (the scenario's seed first).
    pub seeds: Vec<u64>,
    pub controller: &'a ControllerSection,
    pub models: &'a ModelsSection,
    pub evaluation: &'a EvaluationSection,
    pub thresholds: &'a [ThresholdSpec],
    /// The configured SARCOS file or directory, if any.
    pub sarcos: Option<&'a Path>,
    /// `[sarcos] required`.
    pub sarcos_required: bool,
    /// `[practice]` (`--practice N` sets its runs).
    pub practice: PracticeSection,
    /// A null-model control run (`--null-models[=KIND]`, see
    /// [`crate::eval::null`]): the learned models are the control's and
    /// everything else is as in the real run. None: the real run.
    pub null_models: Option<crate::eval::null::NullModels>,
    /// The fit cache (`[output] cache`, `--cache`, `--no-cache`); None: fit everything.
    pub cache: Option<crate::learn::cache::FitCache>,
    /// Who shows what each seed is doing (None: plain `[seed N]` lines on stderr).
    pub observer: Option<&'a dyn SeedObserver>,
}

/// What each seed of a run is doing, for a progress display: every call
/// names its seed; calls come from the seeds' threads at once.
pub trait SeedObserver: Sync {
    /// The seed entered a stage ("fitting tucker on 11820 rows (2/6)").
    fn stage(&self, seed: u64, msg: &str);
    /// Something the user must see even with `--quiet`.
    fn warn(&self, seed: u64, msg: &str);
    /// A fit's progress (epoch, validation score).
    fn fit(&self, seed: u64, p: &crate::learn::Progress);
    /// The seed is done (`ok`: without an error).
    fn done(&self, seed: u64, ok: bool);
}

/// `[practice]`.
#[derive(Clone, Debug, Default, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PracticeSection {
    /// Practice runs per learned controller (0: no practice; `--practice N` overrides).
    pub runs: usize,
    /// The evaluation references practised, by name (default: every evaluation
    /// reference, i.e. task learning; name a subset to measure transfer and forgetting).
    pub references: Vec<String>,
}

impl PracticeSection {
    pub fn check(&self, references: &[String]) -> Result<(), SettingsError> {
        if self.runs > 50 {
            return Err(SettingsError {
                key: "practice.runs".into(),
                msg: format!("expected 0 to 50, got {}", self.runs),
            });
        }
        for (i, r) in self.references.iter().enumerate() {
            if !references.contains(r) {
                return Err(SettingsError {
                    key: format!("practice.references[{i}]"),
                    msg: format!("no evaluation reference '{r}' (expected one of {})", references.join(", ")),
                });
            }
        }
        Ok(())
    }

    /// The practised references' names.
    pub fn practised<'a>(&'a self, all: &'a [(String, Sampled)]) -> Vec<&'a str> {
        if self.references.is_empty() {
            all.iter().map(|(n, _)| n.as_str()).collect()
        } else {
            self.references.iter().map(String::as_str).collect()
        }
    }
}
