//! The simulated arm: MuJoCo rigid body + [`Nonlinearity`], and what the
//! controllers can ask of it:
//! 1. [`Plant::rigid_body_inverse`]: `mj_inverse` on the nominal model (no
//!    friction, no actuator model, optional parameter error);
//! 2. [`Plant::true_inverse`] and [`Plant::nonlinearity`]: the true rigid body
//!    and its effects, from which `control::oracle` builds the exact command;
//! 3. the plant itself: [`Plant::step`] with a command, then read q, qd, qdd,
//!    end-effector pose and Jacobian.

use std::path::PathBuf;
use std::sync::Arc;

use crate::sim::arm::{MjcfOptions, SerialArm, EE_SITE, NJ};
use crate::sim::effects::Nonlinearity;
use crate::sim::mujoco::{Data, Model, MujocoError, ObjKind};
use serde::Deserialize;

use crate::sim::effects::{ActuatorSection, FrictionSection};
use crate::sim::settings::{invalid, joints, range, Checked, PerJoint};

#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error(transparent)]
    Mujoco(#[from] MujocoError),
    #[error("the model has {got} {what}, expected {expected}")]
    Shape { what: &'static str, expected: usize, got: usize },
    #[error("simulation diverged at step {step} (t = {time:.3} s): {what}")]
    Diverged { step: u64, time: f64, what: String },
    #[error("non-finite {what} for joint {joint} at step {step} (t = {time:.3} s)")]
    NonFiniteInput { what: &'static str, joint: usize, step: u64, time: f64 },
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
            urdf: PathBuf::from("../models/sarcos7.urdf"),
            timestep: 0.001,
            gravity: [0.0, 0.0, -9.81],
            armature: PerJoint([0.10, 0.10, 0.05, 0.05, 0.03, 0.03, 0.03]),
            base_link: None,
            tip_link: None,
            welded_in_nominal: true,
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
#[derive(Clone, Debug, Deserialize)]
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
        joints("robot.armature", &self.armature, 0.0, 10.0)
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

/// Velocities beyond this multiple of the URDF limit count as divergence.
const DIVERGE_VELOCITY_FACTOR: f64 = 20.0;

/// The simulated arm.
pub struct Plant {
    arm: SerialArm,
    /// The description the nominal model is built from (errors and `[nominal]` scales applied).
    nominal_arm: SerialArm,
    nominal_armature: [f64; NJ],
    cfg: PlantConfig,
    data: Data,
    /// Data of the true model for `true_inverse` (the oracle's `mj_inverse`).
    true_data: Data,
    nominal_data: Data,
    /// Data for kinematics queries (inverse kinematics) that leave the simulation alone.
    kin_data: Data,
    ee_site: usize,
    /// MuJoCo body id of each moving link.
    link_bodies: [usize; NJ],
    vel_bound: [f64; NJ],
    steps: u64,
    warnings_at_reset: i64,
    last_tau: [f64; NJ],
    last_friction: [f64; NJ],
    last_saturated: [bool; NJ],
    /// Lag output p per joint (None until the first step after a reset: the
    /// lag starts settled at the first command).
    lag_state: Option<[f64; NJ]>,
    /// Per-step lag factor 1 − exp(−dt/T).
    lag_alpha: [f64; NJ],
}

impl Plant {
    pub fn new(arm: &SerialArm, cfg: PlantConfig) -> Result<Plant, PlantError> {
        let true_xml = arm.to_mjcf(&MjcfOptions {
            timestep: cfg.timestep,
            gravity: cfg.gravity,
            armature: cfg.armature,
            mass_scale: [1.0; NJ],
            joint_limits: cfg.joint_limits,
            payload: cfg.payload,
            extra_bodies: cfg.nominal_error.as_ref().map(|e| e.unmodelled.clone()).unwrap_or_default(),
        });
        let believed = match (&arm.last_unwelded, cfg.welded_in_nominal) {
            (Some(own), false) => {
                let mut a = arm.clone();
                a.links[NJ - 1] = own.clone();
                a
            }
            _ => arm.clone(),
        };
        let (mut described, armature) = match &cfg.nominal_error {
            Some(e) => (e.apply(&believed), e.apply_armature(&cfg.armature)),
            None => (believed, cfg.armature),
        };
        for (l, k) in described.links.iter_mut().zip(cfg.nominal_mass_scale) {
            l.mass *= k;
            l.inertia.iter_mut().for_each(|v| *v *= k);
        }
        let nominal_armature = armature.map(|a| a * cfg.nominal_armature_scale);
        let nominal_xml = described.to_mjcf(&MjcfOptions {
            timestep: cfg.timestep,
            gravity: cfg.gravity,
            armature: nominal_armature,
            mass_scale: [1.0; NJ],
            joint_limits: cfg.joint_limits,
            payload: None,
            extra_bodies: Vec::new(),
        });
        let model = Arc::new(Model::from_xml_str(&true_xml)?);
        let nominal = Arc::new(Model::from_xml_str(&nominal_xml)?);
        for (what, expected, got) in [
            ("position coordinates", NJ, model.nq()),
            ("velocity coordinates", NJ, model.nv()),
            ("actuators", NJ, model.nu()),
        ] {
            if got != expected {
                return Err(PlantError::Shape { what, expected, got });
            }
        }
        let ee_site = model.name_to_id(ObjKind::Site, EE_SITE)?;
        let mut link_bodies = [0; NJ];
        for (b, l) in link_bodies.iter_mut().zip(&arm.links) {
            *b = model.name_to_id(ObjKind::Body, &l.name)?;
        }
        let data = Data::new(model.clone())?;
        let true_data = Data::new(model.clone())?;
        let kin_data = Data::new(model)?;
        let nominal_data = Data::new(nominal)?;
        let vel_bound = arm.velocity_limit().map(|v| v * DIVERGE_VELOCITY_FACTOR);
        let mut p = Plant {
            arm: arm.clone(),
            nominal_arm: described,
            nominal_armature,
            cfg,
            data,
            true_data,
            nominal_data,
            kin_data,
            ee_site,
            link_bodies,
            vel_bound,
            steps: 0,
            warnings_at_reset: 0,
            last_tau: [0.0; NJ],
            last_friction: [0.0; NJ],
            last_saturated: [false; NJ],
            lag_state: None,
            lag_alpha: [1.0; NJ],
        };
        if let Some(t) = p.cfg.nonlinearity.lag {
            p.lag_alpha = std::array::from_fn(|j| 1.0 - (-p.cfg.timestep / t[j]).exp());
        }
        p.reset(&[0.0; NJ], &[0.0; NJ]);
        Ok(p)
    }

    pub fn arm(&self) -> &SerialArm {
        &self.arm
    }
    /// The nominal description: links with the parameters the nominal model uses, and its armature.
    pub fn nominal_description(&self) -> (&SerialArm, &[f64; NJ]) {
        (&self.nominal_arm, &self.nominal_armature)
    }
    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }
    pub fn nonlinearity(&self) -> &Nonlinearity {
        &self.cfg.nonlinearity
    }
    pub fn timestep(&self) -> f64 {
        self.cfg.timestep
    }
    /// The MuJoCo data of the true plant (read-only).
    pub fn data(&self) -> &Data {
        &self.data
    }

    /// Sets the state, time 0, and recomputes kinematics.
    pub fn reset(&mut self, q: &[f64; NJ], qd: &[f64; NJ]) {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(q);
        self.data.qvel_mut().copy_from_slice(qd);
        self.data.forward();
        self.steps = 0;
        self.warnings_at_reset = self.data.bad_state_warnings();
        self.last_tau = [0.0; NJ];
        self.last_friction = [0.0; NJ];
        self.last_saturated = [false; NJ];
        self.lag_state = None;
    }

    /// Steps the simulation once with command `u` (N m) through the actuator
    /// model and friction. Afterwards [`Plant::qdd`] is the acceleration that
    /// the command produced from the state before the step.
    pub fn step(&mut self, u: &[f64; NJ]) -> Result<(), PlantError> {
        let time = self.data.time();
        for (j, &v) in u.iter().enumerate() {
            if !v.is_finite() {
                return Err(PlantError::NonFiniteInput { what: "command", joint: j + 1, step: self.steps, time });
            }
        }
        let nl = &self.cfg.nonlinearity;
        let mut q = [0.0; NJ];
        let mut qd = [0.0; NJ];
        q.copy_from_slice(self.data.qpos());
        qd.copy_from_slice(self.data.qvel());
        let z: [f64; NJ] = std::array::from_fn(|j| nl.deadzone(j, u[j]));
        let p = match (nl.lag, self.lag_state) {
            (None, _) => z,
            (Some(_), None) => z,
            (Some(_), Some(prev)) => std::array::from_fn(|j| prev[j] + self.lag_alpha[j] * (z[j] - prev[j])),
        };
        if nl.lag.is_some() {
            self.lag_state = Some(p);
        }
        for j in 0..NJ {
            let (t, sat) = nl.apply(j, p[j], q[j], qd[j]);
            self.last_tau[j] = t;
            self.last_saturated[j] = sat;
            self.last_friction[j] = nl.friction(j, qd[j]);
        }
        self.data.ctrl_mut().copy_from_slice(&self.last_tau);
        let fr = self.last_friction;
        for (a, f) in self.data.qfrc_applied_mut().iter_mut().zip(fr) {
            *a = -f;
        }
        match nl.stiction() {
            None => self.data.step(),
            Some((v0, breakaway)) => {
                self.data.step1();
                if qd.iter().any(|v| v.abs() < v0) {
                    self.stick(&qd, v0, &breakaway);
                }
                self.data.step2();
            }
        }
        self.steps += 1;
        self.check_state(time)
    }

    /// Stick-slip: the dry-friction torque on the joints near rest. After
    /// `mj_step1` (mass matrix, bias and passive forces known), the unconstrained
    /// acceleration a₀ = M⁻¹(τ_a − τ_f + passive − bias) is computed; the joints
    /// S with |qd| < v₀ get the torques f_S = ((M⁻¹)_SS)⁻¹ (a₀_S + qd_S/dt) that
    /// bring them to rest in this step. A joint whose |f| would exceed its
    /// breakaway level F_s breaks away instead (friction F_s·sign(f)), and the
    /// rest are solved again. Joint-limit constraints are not part of a₀.
    fn stick(&mut self, qd: &[f64; NJ], v0: f64, breakaway: &[f64; NJ]) {
        use nalgebra::{SMatrix, SVector};
        let mut m = [0.0; NJ * NJ];
        if self.data.full_mass_matrix(&mut m).is_err() {
            return;
        }
        let Some(minv) = SMatrix::<f64, NJ, NJ>::from_row_slice(&m).try_inverse() else { return };
        let dt = self.cfg.timestep;
        let force: SVector<f64, NJ> = SVector::from_fn(|j, _| {
            self.data.ctrl()[j] + self.data.qfrc_applied()[j] + self.data.qfrc_passive()[j] - self.data.qfrc_bias()[j]
        });
        let mut a0 = minv * force;
        // the stuck set as a mask; the subsystem (M⁻¹)_SS f_S = b_S is solved as a
        // 7 × 7 system with identity rows for the free joints (on the stack: the
        // control loop allocates nothing)
        let mut stuck: [bool; NJ] = std::array::from_fn(|j| qd[j].abs() < v0);
        let mut extra = [0.0; NJ];
        for _ in 0..NJ {
            if !stuck.iter().any(|s| *s) {
                break;
            }
            let a = SMatrix::<f64, NJ, NJ>::from_fn(|r, c| match (stuck[r], stuck[c]) {
                (true, true) => minv[(r, c)],
                _ if r == c => 1.0,
                _ => 0.0,
            });
            let b = SVector::<f64, NJ>::from_fn(|r, _| if stuck[r] { a0[r] + qd[r] / dt } else { 0.0 });
            let Some(f) = a.lu().solve(&b) else { return };
            // the joint that most exceeds its breakaway level slips
            let worst = (0..NJ)
                .filter(|&j| stuck[j])
                .map(|j| (j, f[j].abs() / breakaway[j].max(1e-12)))
                .filter(|(_, ratio)| *ratio > 1.0)
                .max_by(|x, y| x.1.total_cmp(&y.1));
            match worst {
                Some((j, _)) => {
                    stuck[j] = false;
                    let fj = breakaway[j] * f[j].signum();
                    extra[j] = fj;
                    a0 -= minv.column(j) * fj;
                }
                None => {
                    for j in (0..NJ).filter(|&j| stuck[j]) {
                        extra[j] = f[j];
                    }
                    break;
                }
            }
        }
        let applied = self.data.qfrc_applied_mut();
        for j in 0..NJ {
            applied[j] -= extra[j];
            self.last_friction[j] += extra[j];
        }
    }

    fn check_state(&self, time: f64) -> Result<(), PlantError> {
        let d = &self.data;
        let step = self.steps;
        if d.bad_state_warnings() != self.warnings_at_reset {
            let msg = crate::sim::mujoco::take_last_warning().unwrap_or_else(|| "bad state".into());
            return Err(PlantError::Diverged {
                step,
                time,
                what: format!("MuJoCo reported a bad state and reset the simulation ({})", msg.trim()),
            });
        }
        for (what, vals) in [("position", d.qpos()), ("velocity", d.qvel()), ("acceleration", d.qacc())] {
            if let Some(j) = vals.iter().position(|v| !v.is_finite()) {
                return Err(PlantError::Diverged { step, time, what: format!("non-finite {what} of joint {}", j + 1) });
            }
        }
        for (j, (&v, &b)) in d.qvel().iter().zip(&self.vel_bound).enumerate() {
            if v.abs() > b {
                return Err(PlantError::Diverged {
                    step,
                    time,
                    what: format!(
                        "joint {} ({}) velocity {v:.1} rad/s exceeds {DIVERGE_VELOCITY_FACTOR}× its limit",
                        j + 1,
                        self.arm.joints[j].name
                    ),
                });
            }
        }
        Ok(())
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.data.time()
    }
    /// Steps since the last reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    pub fn q(&self) -> [f64; NJ] {
        to_arr(self.data.qpos())
    }
    pub fn qd(&self) -> [f64; NJ] {
        to_arr(self.data.qvel())
    }
    /// Acceleration of the last step (computed from the state before it).
    pub fn qdd(&self) -> [f64; NJ] {
        to_arr(self.data.qacc())
    }
    /// Torque the actuators applied in the last step, N m.
    pub fn applied_torque(&self) -> [f64; NJ] {
        self.last_tau
    }
    /// Friction torque of the last step, N m.
    pub fn friction_torque(&self) -> [f64; NJ] {
        self.last_friction
    }
    /// Joints whose actuator saturated in the last step.
    pub fn saturated(&self) -> [bool; NJ] {
        self.last_saturated
    }

    /// End-effector position (m) and orientation (row-major 3×3) at the current state.
    pub fn ee_pose(&mut self) -> ([f64; 3], [f64; 9]) {
        self.data.kinematics();
        (self.data.site_xpos(self.ee_site), self.data.site_xmat(self.ee_site))
    }

    /// World pose of every moving link at the last kinematics pass (call
    /// [`Plant::ee_pose`] first): position (m) and quaternion (w, x, y, z).
    pub fn link_poses(&self, out: &mut [([f64; 3], [f64; 4]); NJ]) {
        for (o, &b) in out.iter_mut().zip(&self.link_bodies) {
            *o = (self.data.xpos(b), self.data.xquat(b));
        }
    }

    /// End-effector Jacobians (translational, rotational), each 3×7 row-major.
    pub fn ee_jacobian(&mut self, jacp: &mut [f64; 3 * NJ], jacr: &mut [f64; 3 * NJ]) -> Result<(), PlantError> {
        self.data.kinematics();
        self.data.jac_site(self.ee_site, jacp, jacr)?;
        Ok(())
    }

    /// End-effector position (m) and translational Jacobian (3×7, row-major) at
    /// configuration `q`, without touching the simulation state.
    pub fn fk_jacobian(
        &mut self,
        q: &[f64; NJ],
        pos: &mut [f64; 3],
        jacp: &mut [f64; 3 * NJ],
    ) -> Result<(), PlantError> {
        self.kin_data.qpos_mut().copy_from_slice(q);
        self.kin_data.kinematics();
        *pos = self.kin_data.site_xpos(self.ee_site);
        let mut jacr = [0.0; 3 * NJ];
        self.kin_data.jac_site(self.ee_site, jacp, &mut jacr)?;
        Ok(())
    }

    /// Total mechanical energy (potential, kinetic), J.
    pub fn energy(&mut self) -> [f64; 2] {
        self.data.energy()
    }

    /// Nominal rigid-body inverse dynamics: the torque the nominal model says
    /// produces qdd at (q, qd) — `mj_inverse` with no friction or actuator model.
    pub fn rigid_body_inverse(&mut self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &mut [f64; NJ]) {
        inverse_into(&mut self.nominal_data, q, qd, qdd, tau);
    }

    /// Inverse dynamics of the true rigid body (with the payload, without
    /// friction or the actuator model): the torque the joints must receive
    /// for qdd at (q, qd). The oracle controller builds on it.
    pub fn true_inverse(&mut self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &mut [f64; NJ]) {
        inverse_into(&mut self.true_data, q, qd, qdd, tau);
    }
}

fn inverse_into(d: &mut Data, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &mut [f64; NJ]) {
    d.qpos_mut().copy_from_slice(q);
    d.qvel_mut().copy_from_slice(qd);
    d.qacc_mut().copy_from_slice(qdd);
    d.inverse();
    tau.copy_from_slice(d.qfrc_inverse());
}

fn to_arr(s: &[f64]) -> [f64; NJ] {
    let mut a = [0.0; NJ];
    a.copy_from_slice(s);
    a
}
