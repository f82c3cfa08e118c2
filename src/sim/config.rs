//! The plant's settings: `[robot]`, `[nominal]`, `[payload]` and the
//! [`PlantConfig`] a plant is built from.

use std::path::PathBuf;

use serde::Deserialize;

use crate::sim::arm::{SerialArm, NJ};
use crate::sim::effects::{ActuatorSection, FrictionSection, Nonlinearity};
use crate::sim::settings::{invalid, joints, range, Checked, PerJoint};

/// The default arm: the calibrated SARCOS-like arm shipped with harness
/// (`models/sarcos7_calibrated.urdf` of the checkout it was built from).
pub const CALIBRATED_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/sarcos7_calibrated.urdf");

/// `[robot]`: the arm and the simulation.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// URDF of a 7-DoF serial arm, relative to the scenario file (default
    /// [`CALIBRATED_URDF`]).
    pub urdf: PathBuf,
    /// Simulation step, s.
    pub timestep: f64,
    /// Gravity, m/s².
    pub gravity: [f64; 3],
    /// Reflected rotor inertia per joint, kg m².
    pub armature: PerJoint,
    /// Scale of each moving link's mass and inertia in the true arm, on top
    /// of the URDF (the description keeps the URDF's): what `harness
    /// calibrate --fit` identifies from a robot's log [-].
    pub mass_scale: PerJoint,
    /// The link the arm starts at (fixed to the world; default: the URDF's root).
    pub base_link: Option<String>,
    /// The link the arm ends at: what hangs beyond it (a hand, fingers,
    /// sensors) is welded to it, its mass kept in the plant. Needed when the
    /// URDF is not one serial chain.
    pub tip_link: Option<String>,
    /// Whether the nominal rigid-body model knows the welded parts' mass
    /// (true) or believes in the tip link alone (false).
    pub welded_in_nominal: bool,
}

impl RobotSection {
    /// The chain `base_link` / `tip_link` select.
    pub fn chain(&self) -> crate::sim::arm::ChainSelect {
        crate::sim::arm::ChainSelect { base_link: self.base_link.clone(), tip_link: self.tip_link.clone() }
    }
}

impl Default for RobotSection {
    fn default() -> Self {
        RobotSection {
            urdf: PathBuf::from(CALIBRATED_URDF),
            timestep: 0.001,
            gravity: [0.0, 0.0, -9.81],
            armature: PerJoint([0.10, 0.10, 0.05, 0.05, 0.03, 0.03, 0.03]),
            mass_scale: PerJoint::all(1.0),
            base_link: None,
            tip_link: None,
            welded_in_nominal: true,
        }
    }
}

/// `[nominal]`: the rigid-body model the controllers believe in.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct NominalSection {
    /// Scale of each moving link's mass and inertia in the nominal model (1 = exact).
    pub mass_scale: PerJoint,
    /// Scale of the armature in the nominal model (1 = exact).
    pub armature_scale: f64,
    /// `[nominal.error]`: per-seed parameter errors and unmodelled bodies.
    pub error: crate::sim::nominal::NominalErrorSection,
}

impl Default for NominalSection {
    fn default() -> Self {
        NominalSection {
            mass_scale: PerJoint::all(1.0),
            armature_scale: 1.0,
            error: crate::sim::nominal::NominalErrorSection::default(),
        }
    }
}

/// `[payload]`: a point mass at the tool, unknown to the nominal model.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PayloadSection {
    /// Off by default (`scenarios/payload_drift.toml` switches it on).
    pub enabled: bool,
    /// Mass, kg.
    pub mass: f64,
    /// Offset of the mass from the tool point, in the tool frame, m.
    pub offset: [f64; 3],
}

impl Default for PayloadSection {
    fn default() -> Self {
        PayloadSection { enabled: false, mass: 1.0, offset: [0.0, 0.0, 0.0] }
    }
}

impl PayloadSection {
    /// Range checks, keys under `payload.`.
    pub fn check(&self) -> Checked {
        range("payload.mass", self.mass, 1e-6, 100.0)?;
        for (i, v) in self.offset.iter().enumerate() {
            if !v.is_finite() || v.abs() > 2.0 {
                return Err(invalid("payload.offset", format!("component {i}: expected |offset| ≤ 2 m, got {v}")));
            }
        }
        Ok(())
    }
    /// The payload for [`PlantConfig::payload`].
    pub fn get(&self) -> Option<(f64, [f64; 3])> {
        self.enabled.then_some((self.mass, self.offset))
    }
}

impl RobotSection {
    /// Range checks, keys under `robot.`.
    pub fn check(&self) -> Checked {
        range("robot.timestep", self.timestep, 1e-5, 0.01)?;
        for (i, g) in self.gravity.iter().enumerate() {
            if !g.is_finite() || g.abs() > 100.0 {
                return Err(invalid("robot.gravity", format!("component {i}: expected |g| ≤ 100 m/s², got {g}")));
            }
        }
        joints("robot.armature", &self.armature, 0.0, 10.0)?;
        joints("robot.mass_scale", &self.mass_scale, 0.01, 10.0)
    }
}

impl NominalSection {
    /// Range checks, keys under `nominal.`.
    pub fn check(&self) -> Checked {
        joints("nominal.mass_scale", &self.mass_scale, 0.01, 10.0)?;
        range("nominal.armature_scale", self.armature_scale, 0.0, 10.0)?;
        self.error.check()
    }
}

/// Physical parameters for building a plant (from a scenario or by hand).
#[derive(Clone, Debug)]
pub struct PlantConfig {
    pub timestep: f64,
    pub gravity: [f64; 3],
    pub armature: [f64; NJ],
    /// `[robot] mass_scale`: each link's mass and inertia in the true arm.
    pub mass_scale: [f64; NJ],
    pub nonlinearity: Nonlinearity,
    /// Mass/inertia scale of each link in the nominal model.
    pub nominal_mass_scale: [f64; NJ],
    /// Armature scale in the nominal model.
    pub nominal_armature_scale: f64,
    /// Joint limits as MuJoCo constraints (on for every real use; tests turn
    /// them off to check conservation laws on free swings).
    pub joint_limits: bool,
    /// Point mass (kg) at an offset (m, tool frame) from the tool point, in
    /// the true plant only (the nominal model does not know it).
    pub payload: Option<(f64, [f64; 3])>,
    /// One seed's `[nominal.error]` draw (None: the nominal model is the
    /// URDF times the `[nominal]` scales). Its unmodelled bodies are in the
    /// true plant, its parameter errors in the nominal model.
    pub nominal_error: Option<crate::sim::nominal::NominalError>,
    /// `[robot] welded_in_nominal`: the nominal model includes what is welded beyond the tip.
    pub welded_in_nominal: bool,
}

impl PlantConfig {
    /// The plant a scenario's `[robot]`, `[nominal]`, `[friction]` and `[actuator]` describe.
    pub fn from_settings(
        robot: &RobotSection,
        nominal: &NominalSection,
        friction: &FrictionSection,
        actuator: &ActuatorSection,
        arm: &SerialArm,
    ) -> PlantConfig {
        PlantConfig {
            timestep: robot.timestep,
            gravity: robot.gravity,
            armature: robot.armature.0,
            mass_scale: robot.mass_scale.0,
            nonlinearity: Nonlinearity::from_settings(friction, actuator, arm),
            nominal_mass_scale: nominal.mass_scale.0,
            nominal_armature_scale: nominal.armature_scale,
            joint_limits: true,
            payload: None,
            nominal_error: None,
            welded_in_nominal: robot.welded_in_nominal,
        }
    }
}
