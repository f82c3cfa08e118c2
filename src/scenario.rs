//! Scenario files (TOML): composes the settings types that each stage owns
//! (units, defaults and range checks live next to the code that uses them)
//! into one file, and maps their errors to the key and its line. Unknown keys
//! are rejected by serde (`deny_unknown_fields`), out-of-range values by each
//! section's `check`. Sits above the stages it composes; no stage imports it.
//!
//! Under every scenario lie harness's defaults (`src/scenario/defaults.toml`,
//! figure8.toml's fair fight on the calibrated arm), merged key by key like
//! a base; a key they do not list takes its section's own `Default`.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::control::closed_loop::ControllerSection;
use crate::control::reference::ReferenceSection;
use crate::data::generate::DataSection;
use crate::data::SarcosSection;
use crate::eval::run::{EvaluationSection, RunPlan};
use crate::eval::thresholds::ThresholdSpec;
use crate::learn::params::ModelsSection;
use crate::report::run::OutputSection;
use crate::sim::arm::SerialArm;
use crate::sim::effects::{ActuatorSection, FrictionSection};
use crate::sim::plant::{NominalSection, PayloadSection, PlantConfig, RobotSection};
use crate::sim::settings::{steps_per_period, SettingsError};

pub use crate::sim::settings::PerJoint;

mod layers;
pub use layers::{defaults, holds, key_at, key_line, relative, Layer, Layers, ScenarioError, DEFAULTS_TOML};

/// The whole scenario file.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// The scenario this file builds on (`layers`): read by `Layers`, never here.
    #[serde(default, skip_serializing)]
    pub base: Option<toml::Value>,
    /// Name used in reports (default: the file stem).
    pub name: Option<String>,
    /// Seed of every random choice in the run.
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub robot: RobotSection,
    #[serde(default)]
    pub nominal: NominalSection,
    #[serde(default)]
    pub friction: FrictionSection,
    #[serde(default)]
    pub actuator: ActuatorSection,
    #[serde(default)]
    pub payload: PayloadSection,
    #[serde(default)]
    pub data: DataSection,
    #[serde(default)]
    pub sarcos: SarcosSection,
    /// `[models.<kind>]`: hyperparameters of each model kind; `models.fit`: the kinds to fit.
    #[serde(default)]
    pub models: ModelsSection,
    #[serde(default)]
    pub controller: ControllerSection,
    #[serde(default)]
    pub reference: ReferenceSection,
    #[serde(default)]
    pub evaluation: EvaluationSection,
    /// `[practice]`: refit on the robot's own tracking runs (`eval::practice`).
    #[serde(default)]
    pub practice: crate::eval::practice::PracticeSection,
    /// `[[thresholds]]`: bounds on reported numbers.
    #[serde(default)]
    pub thresholds: Vec<ThresholdSpec>,
    #[serde(default)]
    pub output: OutputSection,
    /// `[effects]`: plant effects switched off by name.
    #[serde(default)]
    pub effects: EffectsSection,
}

/// `[effects]`: the level of what a rigid body with textbook friction lacks
/// (`level`, the regime axis of `scenarios/sweeps/crossover.toml`), and plant
/// effects switched off by name (`off`, the axis of the error budget,
/// `scenarios/sweeps/effects.toml`), on top of the sections that describe
/// them; `level` applies first.
///
/// `level` = L (0 to 3, default 1: the sections as written) scales every
/// amplitude of the actuator and of the unmodelled effects by L: the
/// deadzone's width, the lag's time constant, the derating's fraction, the
/// ripple's amplitude, friction's breakaway hump above the Coulomb level
/// (`stribeck = coulomb + L·(stribeck − coulomb)`) and the unmodelled bodies'
/// mass. The textbook part of friction (viscous b and Coulomb F_c), the
/// description's own error (`nominal.error.scale` is its axis), saturation
/// and the sensors stay as written. L = 0 is the rigid body with textbook
/// friction: those effects off, friction `smooth` (viscous plus Coulomb,
/// never sticking). L = 2 doubles them.
///
/// Each name of `off` stands for these keys:
///
/// | name | keys |
/// | --- | --- |
/// | lag | `actuator.lag.enabled = false` |
/// | sticking | `friction.model = "smooth"` (tanh(qd/ε): friction never holds a joint) |
/// | stribeck | `friction.stribeck = friction.coulomb` (no breakaway hump) |
/// | deadzone | `actuator.deadzone.enabled = false` |
/// | derating | `actuator.derating.enabled = false` |
/// | ripple | `actuator.ripple.enabled = false` |
/// | description_error | `nominal.error` mass, com, inertia, inertia_axes, armature = 0 |
/// | unmodelled_bodies | `nominal.error.unmodelled_mass = 0` |
/// | sensor_noise | `data.noise` q, qd, qdd, tau = 0 and `evaluation.sensors` q, qd = 0 |
/// | all | every one of them |
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EffectsSection {
    pub level: f64,
    pub off: Vec<String>,
}

impl Default for EffectsSection {
    fn default() -> Self {
        EffectsSection { level: 1.0, off: Vec::new() }
    }
}

/// The effects `[effects] off` can name, in the error budget's order.
pub const EFFECTS: [&str; 9] = [
    "lag",
    "sticking",
    "stribeck",
    "deadzone",
    "derating",
    "ripple",
    "description_error",
    "unmodelled_bodies",
    "sensor_noise",
];

impl ScenarioFile {
    /// Scales what `[effects] level` scales (see [`EffectsSection`]); an
    /// amplitude scaled past its section's range is an error naming the level.
    fn apply_effects_level(&mut self) -> Result<(), String> {
        let l = self.effects.level;
        if !(0.0..=3.0).contains(&l) {
            return Err(format!(
                "expected 0 to 3 (0: a rigid body with textbook friction, 1: the sections as written), got {l}"
            ));
        }
        if l == 1.0 {
            return Ok(());
        }
        // a section already out of range is reported under its own key by the scenario's checks
        if self.actuator.check().is_err() || self.friction.check().is_err() {
            return Ok(());
        }
        let a = &mut self.actuator;
        let f = &mut self.friction;
        if l == 0.0 {
            // off, the amplitudes left as written (a lag's time constant of 0 is no lag but out of its range)
            (a.deadzone.enabled, a.lag.enabled, a.derating.enabled, a.ripple.enabled) = (false, false, false, false);
            f.model = "smooth".into();
            f.stribeck = f.coulomb;
            self.nominal.error.unmodelled_mass = PerJoint::all(0.0);
            return Ok(());
        }
        let scale = |v: &mut PerJoint| v.0.iter_mut().for_each(|x| *x *= l);
        scale(&mut a.deadzone.width);
        scale(&mut a.lag.time_constant);
        scale(&mut a.derating.fraction);
        scale(&mut a.ripple.amplitude);
        for j in 0..f.stribeck.0.len() {
            f.stribeck.0[j] = f.coulomb.0[j] + l * (f.stribeck.0[j] - f.coulomb.0[j]);
        }
        scale(&mut self.nominal.error.unmodelled_mass);
        // the sections' own ranges, on the scaled amplitudes
        self.actuator.check().and(self.friction.check()).map_err(|e| format!("{l} scales past a bound: {e}"))
    }

    /// Switches off what `[effects] off` names (checked names).
    fn apply_effects_off(&mut self) {
        let names = std::mem::take(&mut self.effects.off);
        let off = |name: &str| names.iter().any(|e| e == "all" || e == name);
        if off("lag") {
            self.actuator.lag.enabled = false;
        }
        if off("sticking") {
            self.friction.model = "smooth".into();
        }
        if off("stribeck") {
            self.friction.stribeck = self.friction.coulomb;
        }
        if off("deadzone") {
            self.actuator.deadzone.enabled = false;
        }
        if off("derating") {
            self.actuator.derating.enabled = false;
        }
        if off("ripple") {
            self.actuator.ripple.enabled = false;
        }
        let e = &mut self.nominal.error;
        if off("description_error") {
            (e.mass, e.com, e.inertia, e.inertia_axes, e.armature) = (0.0, 0.0, 0.0, 0.0, 0.0);
        }
        if off("unmodelled_bodies") {
            e.unmodelled_mass = PerJoint::all(0.0);
        }
        if off("sensor_noise") {
            let n = &mut self.data.noise;
            (n.q, n.qd, n.qdd, n.tau) = (0.0, 0.0, 0.0, 0.0);
            self.evaluation.sensors.q = Some(0.0);
            self.evaluation.sensors.qd = Some(0.0);
        }
        self.effects.off = names;
    }
}

/// A loaded and checked scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub path: PathBuf,
    pub name: String,
    /// The text that runs: the file's own, or with a base every file merged.
    pub text: String,
    pub file: ScenarioFile,
    /// `robot.urdf` resolved against the scenario's directory.
    pub urdf: PathBuf,
    /// `sarcos.path` resolved against the scenario's directory.
    pub sarcos: Option<PathBuf>,
    /// The file and the bases it builds on, each with its own text.
    pub layers: Layers,
}

impl Scenario {
    /// Reads, parses and checks a scenario file (the URDF is not read here).
    pub fn from_path(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError::Read { path: path.to_path_buf(), msg: e.to_string() })?;
        Self::from_str_at(&text, path)
    }

    /// Parses and checks scenario text; relative paths and `base` resolve
    /// against `path`'s directory.
    pub fn from_str_at(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        let layers = Layers::load(text, path)?;
        // each file on its own first: a wrong key or type is named in the file that has it
        for l in &layers.0 {
            parse_file(&l.text, &l.path)?;
        }
        let mut file: ScenarioFile = toml::Value::Table(layers.merged()).try_into().map_err(|e: toml::de::Error| {
            ScenarioError::Syntax { path: path.to_path_buf(), line: None, msg: e.message().replace('\n', " ") }
        })?;
        if let Some(bad) = file.effects.off.iter().find(|e| *e != "all" && !EFFECTS.contains(&e.as_str())) {
            return Err(
                layers.invalid("effects.off", format!("expected any of {}, all; got '{bad}'", EFFECTS.join(", ")))
            );
        }
        file.apply_effects_level().map_err(|msg| layers.invalid("effects.level", msg))?;
        file.apply_effects_off();
        let dir = path.parent().unwrap_or(Path::new(""));
        let name = file.name.clone().unwrap_or_else(|| {
            path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scenario".into())
        });
        let sc = Scenario {
            path: path.to_path_buf(),
            name,
            text: layers.resolved_text(),
            urdf: dir.join(&file.robot.urdf),
            sarcos: file.sarcos.path.as_ref().map(|p| dir.join(p)),
            file,
            layers,
        };
        sc.check()?;
        Ok(sc)
    }

    /// Every setting of the scenario, as written (bases merged) with the
    /// defaults filled in, before `[effects]` applies.
    pub fn settings_table(&self) -> Result<toml::Table, String> {
        let file: ScenarioFile =
            toml::Value::Table(self.layers.merged()).try_into().map_err(|e: toml::de::Error| e.to_string())?;
        toml::Table::try_from(&file).map_err(|e| e.to_string())
    }

    /// An error for `key`, at the file and line that set it.
    pub fn invalid(&self, key: &str, msg: impl Into<String>) -> ScenarioError {
        self.layers.invalid(key, msg)
    }

    /// An error in `[[thresholds]]` entry `i`, at the line of its `metric`.
    fn threshold_error(&self, i: usize, msg: String) -> ScenarioError {
        self.layers.invalid(&format!("thresholds[{i}].metric"), msg)
    }

    /// The key's error with its line in this file.
    fn located(&self, e: SettingsError) -> ScenarioError {
        self.invalid(&e.key, e.msg)
    }

    fn check(&self) -> Result<(), ScenarioError> {
        let f = &self.file;
        let ts = f.robot.timestep;
        let checks = [
            f.robot.check(),
            f.nominal.check(),
            f.friction.check(),
            f.actuator.check(),
            f.actuator.check_timestep(ts),
            f.payload.check(),
            f.data.check(ts),
            f.controller.check(ts),
            f.reference.check(),
            f.evaluation.check(),
        ];
        for c in checks {
            c.map_err(|e| self.located(e))?;
        }
        if !matches!(f.models.residual_base.as_str(), "nominal" | "identified") {
            return Err(self.invalid(
                "models.residual_base",
                format!("expected nominal or identified, got '{}'", f.models.residual_base),
            ));
        }
        if !matches!(f.models.inputs.as_str(), "measured" | "desired") {
            return Err(
                self.invalid("models.inputs", format!("expected measured or desired, got '{}'", f.models.inputs))
            );
        }
        if f.models.desired_inputs() && f.practice.runs > 0 {
            return Err(self.invalid(
                "models.inputs",
                "practice refits on the measured runs; it cannot be combined with inputs = \"desired\"",
            ));
        }
        let builtin: Vec<String> = crate::control::BASELINES
            .iter()
            .map(|b| b.to_string())
            .chain(crate::learn::ModelKind::all().flat_map(|k| [k.name().to_string(), format!("{k}_residual")]))
            .collect();
        crate::eval::external::check_specs(&f.models.external, &builtin).map_err(|(k, m)| self.invalid(&k, m))?;
        let learned = crate::eval::scores::learned_of(&f.models);
        let controllers = crate::eval::scores::controller_names(&f.controller.baselines, &learned);
        let models: Vec<String> = learned.iter().map(|l| l.name()).collect();
        let residuals: Vec<String> = learned.iter().filter(|l| l.residual).map(|l| l.name()).collect();
        let references: Vec<String> = if f.evaluation.references.is_empty() {
            vec![f.reference.label().to_string()]
        } else {
            f.evaluation.references.iter().map(|r| r.label().to_string()).collect()
        };
        f.practice.check(&references).map_err(|e| self.located(e))?;
        for (i, t) in f.thresholds.iter().enumerate() {
            t.check(i).map_err(|e| self.located(e))?;
            crate::eval::thresholds::validate_metric(&t.metric, &controllers, &models, &residuals, &references)
                .map_err(|msg| self.threshold_error(i, msg))?;
            // practice refits models; an external one is never refitted
            if let Some(e) = f.models.external.iter().find(|e| t.metric.starts_with(&format!("practice.{}.", e.name))) {
                return Err(self.threshold_error(
                    i,
                    format!(
                        "`{}`: '{}' is an external model, which practice does not refit (it has no practice entry)",
                        t.metric, e.name
                    ),
                ));
            }
        }
        self.check_tuning_keys()?;
        for kind in crate::learn::ModelKind::all() {
            if let Err(crate::learn::FitError::Param { key, msg, .. }) = f.models.params(kind).check() {
                return Err(self.invalid(&format!("models.{}.{key}", kind.name()), msg));
            }
        }
        Ok(())
    }

    /// Every key `[[evaluation.tuning]]` names is a setting of this scenario.
    fn check_tuning_keys(&self) -> Result<(), ScenarioError> {
        let entries = &self.file.evaluation.tuning;
        if entries.is_empty() {
            return Ok(());
        }
        let table = self.settings_table().map_err(|m| self.invalid("evaluation.tuning", m))?;
        for (i, e) in entries.iter().enumerate() {
            if let Some(k) = e.keys.iter().find(|k| !holds(&table, k) && self.layers.origin(k).is_none()) {
                return Err(self.invalid(
                    &format!("evaluation.tuning[{i}].keys"),
                    format!("'{k}' is not a setting of this scenario (`harness scenario show` lists them)"),
                ));
            }
        }
        Ok(())
    }

    /// The arm of `[robot]`: its URDF, the chain `base_link` / `tip_link` select.
    pub fn arm(&self) -> Result<SerialArm, crate::sim::arm::RobotError> {
        SerialArm::from_path_chain(&self.urdf, &self.file.robot.chain())
    }

    /// Checks the parts of the scenario that depend on the arm (joint limits).
    pub fn check_against(&self, arm: &SerialArm) -> Result<(), ScenarioError> {
        self.file.data.excitation.check_against(arm).map_err(|e| self.located(e))
    }

    /// The plant this scenario describes for `arm`.
    pub fn plant_config(&self, arm: &SerialArm) -> PlantConfig {
        let f = &self.file;
        let mut cfg = PlantConfig::from_settings(&f.robot, &f.nominal, &f.friction, &f.actuator, arm);
        cfg.payload = f.payload.get();
        cfg.nominal_error = f.nominal.error.draw(arm, f.seed);
        cfg
    }

    /// The plan of `harness run` for this scenario on `arm`.
    pub fn run_plan<'a>(&'a self, arm: &SerialArm) -> RunPlan<'a> {
        let f = &self.file;
        RunPlan {
            name: &self.name,
            source: &self.path,
            text: &self.text,
            seed: f.seed,
            plant: self.plant_config(arm),
            loop_plant: f.evaluation.drift.apply(&self.plant_config(arm)),
            nominal_error: &f.nominal.error,
            data: &f.data,
            references: if f.evaluation.references.is_empty() {
                vec![f.reference.clone()]
            } else {
                f.evaluation.references.clone()
            },
            seeds: (0..f.evaluation.seeds as u64).map(|k| f.seed.wrapping_add(k)).collect(),
            controller: &f.controller,
            models: &f.models,
            evaluation: &f.evaluation,
            thresholds: &f.thresholds,
            sarcos: self.sarcos.as_deref(),
            sarcos_required: f.sarcos.required,
            practice: f.practice.clone(),
            null_models: None,
            cache: None,
            observer: None,
        }
    }

    /// Simulation steps per control tick of the data-collection controller.
    pub fn substeps(&self) -> usize {
        steps_per_period(self.file.data.control_rate_hz, self.file.robot.timestep)
    }
    /// Control ticks per recorded row.
    pub fn decimation(&self) -> usize {
        self.file.data.decimation()
    }
}

/// One scenario file parsed on its own, its errors located in its text.
fn parse_file(text: &str, path: &Path) -> Result<ScenarioFile, ScenarioError> {
    toml::from_str(text).map_err(|e| {
        let msg = e.message().replace('\n', " ");
        ScenarioError::Syntax {
            path: path.to_path_buf(),
            line: e.span().map(|s| layers::line_of(text, s.start)),
            // a bad value: name its key too
            msg: match e.span().and_then(|s| key_at(text, s.start)) {
                Some(k) => format!("{k}: {msg}"),
                None => msg,
            },
        }
    })
}
