//! Scenario files (TOML). The structs mirror the file; every field has a
//! documented unit and default (see `scenarios/figure8.toml`). Unknown keys are
//! rejected by serde (`deny_unknown_fields`), out-of-range values by
//! [`Scenario::check`]; both errors name the key and its line.

use std::path::{Path, PathBuf};

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;

use crate::sim::arm::{SerialArm, NJ};

/// Errors in a scenario file. The file path comes last in each message.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario: {msg}: {path}")]
    Read { path: PathBuf, msg: String },
    #[error("scenario is not valid TOML{}: {msg}: {path}", line_suffix(*.line))]
    Syntax { path: PathBuf, line: Option<usize>, msg: String },
    #[error("scenario key `{key}`{}: {msg}: {path}", line_suffix(*.line))]
    Invalid { path: PathBuf, key: String, line: Option<usize>, msg: String },
}

fn line_suffix(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}

/// A per-joint value: one number for all joints, or an array of exactly 7.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerJoint(pub [f64; NJ]);

impl PerJoint {
    pub const fn all(v: f64) -> PerJoint {
        PerJoint([v; NJ])
    }
}

impl<'de> Deserialize<'de> for PerJoint {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = PerJoint;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "a number or an array of {NJ} numbers")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<PerJoint, E> {
                Ok(PerJoint::all(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<PerJoint, E> {
                Ok(PerJoint::all(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<PerJoint, E> {
                Ok(PerJoint::all(v as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<PerJoint, A::Error> {
                let mut out = [0.0; NJ];
                let mut n = 0;
                while let Some(v) = seq.next_element::<f64>()? {
                    if n < NJ {
                        out[n] = v;
                    }
                    n += 1;
                }
                if n != NJ {
                    return Err(de::Error::invalid_length(n, &self));
                }
                Ok(PerJoint(out))
            }
        }
        d.deserialize_any(V)
    }
}

fn yes() -> bool {
    true
}

/// `[robot]`: the arm and the simulation.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// URDF of a 7-DoF serial arm, relative to the scenario file.
    pub urdf: PathBuf,
    /// Simulation step, s.
    pub timestep: f64,
    /// Gravity, m/s².
    pub gravity: [f64; 3],
    /// Reflected rotor inertia per joint, kg m².
    pub armature: PerJoint,
}

impl Default for RobotSection {
    fn default() -> Self {
        RobotSection {
            urdf: PathBuf::from("../models/sarcos7.urdf"),
            timestep: 0.001,
            gravity: [0.0, 0.0, -9.81],
            armature: PerJoint([0.10, 0.10, 0.05, 0.05, 0.03, 0.03, 0.03]),
        }
    }
}

/// `[nominal]`: the rigid-body model the controllers believe in.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NominalSection {
    /// Scale of each moving link's mass and inertia in the nominal model (1 = exact).
    pub mass_scale: PerJoint,
    /// Scale of the armature in the nominal model (1 = exact).
    pub armature_scale: f64,
}

impl Default for NominalSection {
    fn default() -> Self {
        NominalSection { mass_scale: PerJoint::all(1.0), armature_scale: 1.0 }
    }
}

/// `[friction]`: joint friction τ_f(qd), subtracted from the actuator torque.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Viscous coefficient b, N m s/rad.
    pub viscous: PerJoint,
    /// Coulomb level F_c, N m.
    pub coulomb: PerJoint,
    /// Static (breakaway) level F_s, N m.
    pub stribeck: PerJoint,
    /// Stribeck velocity v_s, rad/s.
    pub stribeck_velocity: PerJoint,
    /// Smoothing velocity ε of tanh(qd/ε), rad/s.
    pub smoothing_velocity: f64,
}

impl Default for FrictionSection {
    fn default() -> Self {
        FrictionSection {
            enabled: true,
            viscous: PerJoint([1.0, 1.0, 0.6, 0.6, 0.12, 0.12, 0.12]),
            coulomb: PerJoint([2.0, 2.0, 1.2, 1.2, 0.25, 0.25, 0.25]),
            stribeck: PerJoint([3.0, 3.0, 1.8, 1.8, 0.40, 0.40, 0.40]),
            stribeck_velocity: PerJoint::all(0.15),
            smoothing_velocity: 0.05,
        }
    }
}

/// `[actuator.deadzone]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeadzoneSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Half-width d of the deadzone, N m.
    pub width: PerJoint,
}
impl Default for DeadzoneSection {
    fn default() -> Self {
        DeadzoneSection { enabled: true, width: PerJoint([1.0, 1.0, 0.6, 0.6, 0.10, 0.10, 0.10]) }
    }
}

/// `[actuator.derating]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeratingSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Torque lost at the URDF velocity limit, fraction (0..0.9).
    pub fraction: PerJoint,
}
impl Default for DeratingSection {
    fn default() -> Self {
        DeratingSection { enabled: true, fraction: PerJoint::all(0.3) }
    }
}

/// `[actuator.ripple]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RippleSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Relative amplitude a of the ripple (0..0.5).
    pub amplitude: PerJoint,
    /// Spatial frequency k of the ripple, cycles per rad.
    pub cycles_per_rad: PerJoint,
    /// Phase φ, rad.
    pub phase: PerJoint,
}
impl Default for RippleSection {
    fn default() -> Self {
        RippleSection {
            enabled: true,
            amplitude: PerJoint::all(0.08),
            cycles_per_rad: PerJoint::all(1.0),
            phase: PerJoint([0.0, 0.9, 1.8, 2.7, 3.6, 4.5, 5.4]),
        }
    }
}

/// `[actuator.saturation]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaturationSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Torque limit, N m (default: the URDF effort limits).
    pub limit: Option<PerJoint>,
}
impl Default for SaturationSection {
    fn default() -> Self {
        SaturationSection { enabled: true, limit: None }
    }
}

/// `[actuator]`: the map from commanded torque u to applied torque.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorSection {
    pub deadzone: DeadzoneSection,
    pub derating: DeratingSection,
    pub ripple: RippleSection,
    pub saturation: SaturationSection,
}

/// `[data.excitation]`: the seeded training movements.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExcitationSection {
    /// Sines per joint in a multi-sine episode.
    pub sines: usize,
    /// Lowest sine frequency, Hz.
    pub freq_min_hz: f64,
    /// Highest sine frequency, Hz.
    pub freq_max_hz: f64,
    /// Centre of the movement per joint, rad.
    pub centre: PerJoint,
    /// Largest excursion from the centre per joint, rad.
    pub amplitude: PerJoint,
    /// Random spread of each episode's centre around `centre`, rad.
    pub centre_jitter: PerJoint,
    /// Peak velocity bound as a fraction of the URDF velocity limit.
    pub velocity_fraction: f64,
    /// Peak acceleration bound per joint, rad/s².
    pub acceleration_limit: PerJoint,
    /// Smooth start of each episode (quintic ramp), s.
    pub ramp_s: f64,
    /// Fraction of episodes that are joint-space Lissajous (figure-eight-like) movements.
    pub lissajous_fraction: f64,
    /// Fraction of episodes that are task-space figure-eights by IK, randomised
    /// around the scenario's reference (size and period ×0.5–1.5, centre ±6 cm,
    /// plane ±0.4 rad): like the evaluation movement, never the same one.
    pub figure8_fraction: f64,
    /// Each multi-sine or Lissajous episode runs at a random speed factor in
    /// [speed_min, 1] (all its frequencies scaled), so slow movements near rest
    /// are in the data too.
    pub speed_min: f64,
}
impl Default for ExcitationSection {
    fn default() -> Self {
        ExcitationSection {
            sines: 4,
            freq_min_hz: 0.2,
            freq_max_hz: 1.5,
            centre: PerJoint([0.0, -0.4, 0.0, 1.4, 0.0, 0.0, 0.1]),
            amplitude: PerJoint([0.7, 0.45, 0.5, 0.6, 0.7, 0.5, 0.5]),
            centre_jitter: PerJoint([0.2, 0.1, 0.15, 0.2, 0.2, 0.1, 0.1]),
            velocity_fraction: 0.8,
            acceleration_limit: PerJoint([30.0, 25.0, 25.0, 40.0, 35.0, 25.0, 35.0]),
            ramp_s: 1.0,
            lissajous_fraction: 0.25,
            figure8_fraction: 0.0,
            speed_min: 1.0,
        }
    }
}

/// `[data.noise]`: Gaussian sensor noise added to the recorded values (std).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSection {
    /// rad
    pub q: f64,
    /// rad/s
    pub qd: f64,
    /// rad/s²
    pub qdd: f64,
    /// N m
    pub tau: f64,
}

/// `[data]`: training data generation.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataSection {
    /// Rows to record.
    pub rows: usize,
    /// Recording rate, Hz (SARCOS: 100).
    pub record_rate_hz: f64,
    /// Controller rate, Hz.
    pub control_rate_hz: f64,
    /// Length of one episode, s.
    pub episode_s: f64,
    /// Proportional gains of the data-collection controller, N m/rad.
    pub kp: PerJoint,
    /// Derivative gains of the data-collection controller, N m s/rad.
    pub kd: PerJoint,
    pub excitation: ExcitationSection,
    pub noise: NoiseSection,
}
impl Default for DataSection {
    fn default() -> Self {
        DataSection {
            rows: 12_000,
            record_rate_hz: 100.0,
            control_rate_hz: 1000.0,
            episode_s: 10.0,
            kp: PerJoint([400.0, 400.0, 200.0, 200.0, 40.0, 40.0, 40.0]),
            kd: PerJoint([30.0, 30.0, 15.0, 15.0, 1.5, 1.5, 1.5]),
            excitation: ExcitationSection::default(),
            noise: NoiseSection::default(),
        }
    }
}

/// `[sarcos]`: where the real SARCOS data is.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SarcosSection {
    /// A SARCOS `.mat`/`.csv` file or a directory holding one, relative to the
    /// scenario file. When absent, `--sarcos` or `HARNESS_SARCOS` is used.
    pub path: Option<PathBuf>,
}

/// The whole scenario file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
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
    pub data: DataSection,
    #[serde(default)]
    pub sarcos: SarcosSection,
    /// `[models.<kind>]`: hyperparameters of each model kind; `models.fit`: the kinds to fit.
    #[serde(default)]
    pub models: crate::learn::params::ModelsSection,
    #[serde(default)]
    pub controller: ControllerSection,
    #[serde(default)]
    pub reference: ReferenceSection,
    #[serde(default)]
    pub evaluation: EvaluationSection,
    /// `[[thresholds]]`: bounds on reported numbers.
    #[serde(default)]
    pub thresholds: Vec<ThresholdSpec>,
    #[serde(default)]
    pub output: OutputSection,
}

/// `[controller]`: the evaluation controllers (same PD gains for all).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSection {
    /// Control rate, Hz (a whole number of simulation steps).
    pub control_rate_hz: f64,
    /// Proportional gains, N m/rad.
    pub kp: PerJoint,
    /// Derivative gains, N m s/rad.
    pub kd: PerJoint,
    /// Controllers without a learned model to run: any of pd, rigid_body, oracle.
    pub baselines: Vec<String>,
}

impl Default for ControllerSection {
    fn default() -> Self {
        ControllerSection {
            control_rate_hz: 1000.0,
            kp: PerJoint([60.0, 60.0, 30.0, 30.0, 6.0, 6.0, 6.0]),
            kd: PerJoint([6.0, 6.0, 3.0, 3.0, 0.3, 0.3, 0.3]),
            baselines: vec!["pd".into(), "rigid_body".into(), "oracle".into()],
        }
    }
}

/// `[reference]`: what the arm tracks.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceSection {
    /// figure8 (end-effector lemniscate of Gerono, by inverse kinematics) or joint_sines.
    pub kind: String,
    /// Centre of the figure-eight in the base frame, m (default: the end effector at `posture`).
    pub centre: Option<[f64; 3]>,
    /// Width of the figure-eight, m.
    pub width: f64,
    /// Height of the figure-eight, m.
    pub height: f64,
    /// Orientation (roll, pitch, yaw) of the figure's plane; 0 = the x–z plane, rad.
    pub plane_rpy: [f64; 3],
    /// Time of one cycle, s.
    pub period_s: f64,
    /// Number of cycles.
    pub cycles: f64,
    /// Smooth start (quintic ramp of the phase rate), s.
    pub ramp_s: f64,
    /// Posture the inverse kinematics is drawn to (null-space term), rad.
    pub posture: PerJoint,
    /// Damping λ of the damped least squares, m.
    pub ik_damping: f64,
    /// joint_sines: amplitude per joint, rad.
    pub amplitude: PerJoint,
    /// joint_sines: frequency per joint, Hz.
    pub frequency_hz: PerJoint,
}

impl Default for ReferenceSection {
    fn default() -> Self {
        ReferenceSection {
            kind: "figure8".into(),
            centre: None,
            width: 0.24,
            height: 0.14,
            plane_rpy: [0.0; 3],
            period_s: 4.0,
            cycles: 2.0,
            ramp_s: 1.0,
            posture: PerJoint([0.3, -0.5, 0.0, 1.3, 0.0, 0.0, 0.1]),
            ik_damping: 1e-3,
            amplitude: PerJoint([0.3, 0.15, 0.2, 0.3, 0.3, 0.2, 0.2]),
            frequency_hz: PerJoint([0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55]),
        }
    }
}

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

/// One `[[thresholds]]` entry: a reported number and its bound(s).
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThresholdSpec {
    /// Dotted path of a number in report.json, e.g. `tracking.tucker.rmse_rad`,
    /// `improvement.tucker.over_pd`, `offline.sim.tucker.nmse_mean`.
    pub metric: String,
    /// Upper bound (pass when value ≤ max).
    pub max: Option<f64>,
    /// Lower bound (pass when value ≥ min).
    pub min: Option<f64>,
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

/// A loaded and checked scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub path: PathBuf,
    pub name: String,
    pub text: String,
    pub file: ScenarioFile,
    /// `robot.urdf` resolved against the scenario's directory.
    pub urdf: PathBuf,
    /// `sarcos.path` resolved against the scenario's directory.
    pub sarcos: Option<PathBuf>,
}

impl Scenario {
    /// Reads, parses and checks a scenario file (the URDF is not read here).
    pub fn from_path(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError::Read { path: path.to_path_buf(), msg: e.to_string() })?;
        Self::from_str_at(&text, path)
    }

    /// Parses and checks scenario text; relative paths resolve against `path`'s directory.
    pub fn from_str_at(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| ScenarioError::Syntax {
            path: path.to_path_buf(),
            line: e.span().map(|s| line_of(text, s.start)),
            msg: e.message().replace('\n', " "),
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let name = file.name.clone().unwrap_or_else(|| {
            path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scenario".into())
        });
        let sc = Scenario {
            path: path.to_path_buf(),
            name,
            text: text.to_string(),
            urdf: dir.join(&file.robot.urdf),
            sarcos: file.sarcos.path.as_ref().map(|p| dir.join(p)),
            file,
        };
        sc.check()?;
        Ok(sc)
    }

    /// An error for `key`, with the line it is on (when it is in the file).
    pub fn invalid(&self, key: &str, msg: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.clone(),
            key: key.to_string(),
            line: key_line(&self.text, key),
            msg: msg.into(),
        }
    }

    fn check(&self) -> Result<(), ScenarioError> {
        let f = &self.file;
        let range = |key: &str, v: f64, lo: f64, hi: f64| -> Result<(), ScenarioError> {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(self.invalid(key, format!("expected a value in [{lo}, {hi}], got {v}")))
            }
        };
        let positive = |key: &str, v: f64| -> Result<(), ScenarioError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(self.invalid(key, format!("expected a positive number, got {v}")))
            }
        };
        let joints = |key: &str, v: &PerJoint, lo: f64, hi: f64| -> Result<(), ScenarioError> {
            for (i, &x) in v.0.iter().enumerate() {
                if !(x.is_finite() && x >= lo && x <= hi) {
                    return Err(self.invalid(
                        key,
                        format!("joint {} (index {i}): expected a value in [{lo}, {hi}], got {x}", i + 1),
                    ));
                }
            }
            Ok(())
        };
        let r = &f.robot;
        range("robot.timestep", r.timestep, 1e-5, 0.01)?;
        for (i, g) in r.gravity.iter().enumerate() {
            if !g.is_finite() || g.abs() > 100.0 {
                return Err(self.invalid("robot.gravity", format!("component {i}: expected |g| ≤ 100 m/s², got {g}")));
            }
        }
        joints("robot.armature", &r.armature, 0.0, 10.0)?;
        joints("nominal.mass_scale", &f.nominal.mass_scale, 0.01, 10.0)?;
        range("nominal.armature_scale", f.nominal.armature_scale, 0.0, 10.0)?;
        let fr = &f.friction;
        joints("friction.viscous", &fr.viscous, 0.0, 1e3)?;
        joints("friction.coulomb", &fr.coulomb, 0.0, 1e3)?;
        joints("friction.stribeck", &fr.stribeck, 0.0, 1e3)?;
        joints("friction.stribeck_velocity", &fr.stribeck_velocity, 1e-4, 100.0)?;
        range("friction.smoothing_velocity", fr.smoothing_velocity, 1e-4, 10.0)?;
        let a = &f.actuator;
        joints("actuator.deadzone.width", &a.deadzone.width, 0.0, 1e3)?;
        joints("actuator.derating.fraction", &a.derating.fraction, 0.0, 0.9)?;
        joints("actuator.ripple.amplitude", &a.ripple.amplitude, 0.0, 0.5)?;
        joints("actuator.ripple.cycles_per_rad", &a.ripple.cycles_per_rad, 0.0, 100.0)?;
        joints("actuator.ripple.phase", &a.ripple.phase, -1e3, 1e3)?;
        if let Some(l) = &a.saturation.limit {
            joints("actuator.saturation.limit", l, 1e-6, 1e6)?;
        }
        let d = &f.data;
        if d.rows < 10 || d.rows > 10_000_000 {
            return Err(self.invalid("data.rows", format!("expected 10 to 10000000 rows, got {}", d.rows)));
        }
        positive("data.control_rate_hz", d.control_rate_hz)?;
        positive("data.record_rate_hz", d.record_rate_hz)?;
        let sub = 1.0 / (d.control_rate_hz * r.timestep);
        if (sub - sub.round()).abs() > 1e-6 || sub.round() < 1.0 {
            return Err(self.invalid(
                "data.control_rate_hz",
                format!(
                    "the control period must be a whole number of simulation steps (robot.timestep = {} s), got {} steps",
                    r.timestep, sub
                ),
            ));
        }
        let dec = d.control_rate_hz / d.record_rate_hz;
        if (dec - dec.round()).abs() > 1e-6 || dec.round() < 1.0 {
            return Err(self.invalid(
                "data.record_rate_hz",
                format!("must divide data.control_rate_hz = {} evenly, got ratio {dec}", d.control_rate_hz),
            ));
        }
        let e = &d.excitation;
        range("data.excitation.ramp_s", e.ramp_s, 0.0, 60.0)?;
        range("data.episode_s", d.episode_s, 0.1, 3600.0)?;
        if d.episode_s <= e.ramp_s {
            return Err(
                self.invalid("data.episode_s", format!("must be longer than data.excitation.ramp_s = {}", e.ramp_s))
            );
        }
        joints("data.kp", &d.kp, 0.0, 1e5)?;
        joints("data.kd", &d.kd, 0.0, 1e4)?;
        if e.sines == 0 || e.sines > 32 {
            return Err(self.invalid("data.excitation.sines", format!("expected 1 to 32, got {}", e.sines)));
        }
        range("data.excitation.freq_min_hz", e.freq_min_hz, 1e-3, 20.0)?;
        range("data.excitation.freq_max_hz", e.freq_max_hz, e.freq_min_hz, 20.0)?;
        joints("data.excitation.centre", &e.centre, -100.0, 100.0)?;
        joints("data.excitation.amplitude", &e.amplitude, 0.0, 10.0)?;
        joints("data.excitation.centre_jitter", &e.centre_jitter, 0.0, 10.0)?;
        range("data.excitation.velocity_fraction", e.velocity_fraction, 1e-3, 1.0)?;
        joints("data.excitation.acceleration_limit", &e.acceleration_limit, 1e-3, 1e4)?;
        range("data.excitation.lissajous_fraction", e.lissajous_fraction, 0.0, 1.0)?;
        range("data.excitation.figure8_fraction", e.figure8_fraction, 0.0, 1.0)?;
        range("data.excitation.speed_min", e.speed_min, 0.01, 1.0)?;
        if e.lissajous_fraction + e.figure8_fraction > 1.0 + 1e-12 {
            return Err(self.invalid(
                "data.excitation.figure8_fraction",
                "lissajous_fraction + figure8_fraction must not exceed 1",
            ));
        }
        let n = &d.noise;
        range("data.noise.q", n.q, 0.0, 1.0)?;
        range("data.noise.qd", n.qd, 0.0, 10.0)?;
        range("data.noise.qdd", n.qdd, 0.0, 100.0)?;
        range("data.noise.tau", n.tau, 0.0, 100.0)?;
        let c = &f.controller;
        positive("controller.control_rate_hz", c.control_rate_hz)?;
        let sub = 1.0 / (c.control_rate_hz * r.timestep);
        if (sub - sub.round()).abs() > 1e-6 || sub.round() < 1.0 {
            return Err(self.invalid("controller.control_rate_hz", format!("the control period must be a whole number of simulation steps (robot.timestep = {} s), got {sub} steps", r.timestep)));
        }
        joints("controller.kp", &c.kp, 0.0, 1e5)?;
        joints("controller.kd", &c.kd, 0.0, 1e4)?;
        for b in &c.baselines {
            if !matches!(b.as_str(), "pd" | "rigid_body" | "oracle") {
                return Err(
                    self.invalid("controller.baselines", format!("expected pd, rigid_body or oracle, got '{b}'"))
                );
            }
        }
        let rf = &f.reference;
        if !matches!(rf.kind.as_str(), "figure8" | "joint_sines") {
            return Err(self.invalid("reference.kind", format!("expected figure8 or joint_sines, got '{}'", rf.kind)));
        }
        range("reference.width", rf.width, 0.0, 2.0)?;
        range("reference.height", rf.height, 0.0, 2.0)?;
        range("reference.period_s", rf.period_s, 0.1, 1000.0)?;
        range("reference.cycles", rf.cycles, 0.1, 1000.0)?;
        range("reference.ramp_s", rf.ramp_s, 0.0, 100.0)?;
        range("reference.ik_damping", rf.ik_damping, 1e-9, 1.0)?;
        joints("reference.posture", &rf.posture, -100.0, 100.0)?;
        joints("reference.amplitude", &rf.amplitude, 0.0, 10.0)?;
        joints("reference.frequency_hz", &rf.frequency_hz, 0.0, 20.0)?;
        for (i, v) in rf.plane_rpy.iter().chain(rf.centre.iter().flatten()).enumerate() {
            if !v.is_finite() {
                return Err(self.invalid(
                    if i < 3 { "reference.plane_rpy" } else { "reference.centre" },
                    format!("value {v} is not finite"),
                ));
            }
        }
        range("evaluation.sim_test_fraction", f.evaluation.sim_test_fraction, 0.01, 0.9)?;
        for (i, t) in f.thresholds.iter().enumerate() {
            let key = format!("thresholds[{i}]");
            if t.max.is_none() && t.min.is_none() {
                return Err(self.invalid("thresholds", format!("{key} (`{}`): give max, min or both", t.metric)));
            }
            if t.max.iter().chain(&t.min).any(|v| !v.is_finite()) {
                return Err(self.invalid("thresholds", format!("{key} (`{}`): bounds must be finite", t.metric)));
            }
        }
        for kind in crate::learn::ModelKind::ALL {
            if let Err(crate::learn::FitError::Param { key, msg, .. }) = f.models.params(kind).check() {
                return Err(self.invalid(&format!("models.{}.{key}", kind.name()), msg));
            }
        }
        Ok(())
    }

    /// Checks the parts of the scenario that depend on the arm (joint limits).
    pub fn check_against(&self, arm: &SerialArm) -> Result<(), ScenarioError> {
        let e = &self.file.data.excitation;
        for (i, j) in arm.joints.iter().enumerate() {
            let lo = e.centre.0[i] - e.centre_jitter.0[i] - e.amplitude.0[i];
            let hi = e.centre.0[i] + e.centre_jitter.0[i] + e.amplitude.0[i];
            if lo < j.lower || hi > j.upper {
                return Err(self.invalid(
                    "data.excitation.amplitude",
                    format!(
                        "joint {} ({}): centre ± centre_jitter ± amplitude spans [{lo:.3}, {hi:.3}] rad, outside the joint limits [{}, {}] of {}",
                        i + 1,
                        j.name,
                        j.lower,
                        j.upper,
                        arm.source.display()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Simulation steps per control tick.
    pub fn substeps(&self) -> usize {
        (1.0 / (self.file.data.control_rate_hz * self.file.robot.timestep)).round() as usize
    }
    /// Control ticks per recorded row.
    pub fn decimation(&self) -> usize {
        (self.file.data.control_rate_hz / self.file.data.record_rate_hz).round() as usize
    }
}

/// 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// The line of a dotted key (`data.excitation.rows`) in the TOML text, if present.
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let parts: Vec<&str> = key.split('.').collect();
    let mut table: &dyn toml_edit::TableLike = doc.as_table();
    for (i, part) in parts.iter().enumerate() {
        let (k, item) = table.get_key_value(part)?;
        if i + 1 == parts.len() {
            let span = k.span().or_else(|| item.span())?;
            return Some(line_of(text, span.start));
        }
        table = item.as_table_like()?;
    }
    None
}
