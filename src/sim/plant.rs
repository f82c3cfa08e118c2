//! The simulated arm: MuJoCo rigid body + [`Nonlinearity`], and what the
//! controllers can ask of it:
//! 1. [`Plant::rigid_body_inverse`]: `mj_inverse` on the nominal model (no
//!    friction, no actuator model, optional parameter error);
//! 2. [`Plant::true_inverse`] and [`Plant::nonlinearity`]: the true rigid body
//!    and its effects, from which `control::oracle` builds the exact command;
//! 3. the plant itself: [`Plant::step`] with a command, then read q, qd, qdd,
//!    end-effector pose and Jacobian.

use std::sync::Arc;

use crate::sim::arm::{MjcfOptions, SerialArm, EE_SITE, NJ};
use crate::sim::effects::Nonlinearity;
use crate::sim::mujoco::{Data, Model, MujocoError, ObjKind};

pub use crate::sim::config::{NominalSection, PayloadSection, PlantConfig, RobotSection};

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
    /// The torque sensor's reading after the last step, N m.
    last_sensor: [f64; NJ],
    /// The torque loop's integral term (None until the first step after a
    /// reset: the loop starts settled at the first set-point).
    loop_integral: Option<[f64; NJ]>,
    /// SHA-256 (hex) of the simulated arm's MJCF: what keys anything that
    /// depends on the simulated arm alone (drawn references, `eval::draw_cache`).
    model_sha256: String,
}

impl Plant {
    pub fn new(arm: &SerialArm, cfg: PlantConfig) -> Result<Plant, PlantError> {
        // the true arm: the URDF's links scaled by `[robot] mass_scale` (the description keeps the URDF's)
        let urdf_arm = arm;
        let mut true_arm = arm.clone();
        for (l, k) in true_arm.links.iter_mut().zip(cfg.mass_scale) {
            l.mass *= k;
            l.inertia.iter_mut().for_each(|v| *v *= k);
        }
        let arm = &true_arm;
        let true_xml = arm.to_mjcf(&MjcfOptions {
            timestep: cfg.timestep,
            gravity: cfg.gravity,
            armature: cfg.armature,
            mass_scale: [1.0; NJ],
            joint_limits: cfg.joint_limits,
            payload: cfg.payload,
            extra_bodies: cfg.nominal_error.as_ref().map(|e| e.unmodelled.clone()).unwrap_or_default(),
        });
        let believed = match (&urdf_arm.last_unwelded, cfg.welded_in_nominal) {
            (Some(own), false) => {
                let mut a = urdf_arm.clone();
                a.links[NJ - 1] = own.clone();
                a
            }
            _ => urdf_arm.clone(),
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
        let model_sha256 = {
            use sha2::Digest as _;
            sha2::Sha256::digest(true_xml.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
        };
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
            last_sensor: [0.0; NJ],
            loop_integral: None,
            model_sha256,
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
    /// SHA-256 (hex) of the simulated arm's MJCF.
    pub fn model_sha256(&self) -> &str {
        &self.model_sha256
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
        self.last_sensor = [0.0; NJ];
        self.loop_integral = None;
    }

    /// What drives the actuator for command `u` at (q, qd): `u` itself, or
    /// with `[actuator.torque_loop]` the PI loop's output for set-point `u`
    /// against the last sensor reading (settled at the first step after a
    /// reset: the integral starts at the static inverse of the set-point).
    fn drive(&mut self, u: &[f64; NJ], q: &[f64; NJ], qd: &[f64; NJ]) -> [f64; NJ] {
        let nl = &self.cfg.nonlinearity;
        let Some(wc) = nl.torque_loop else { return *u };
        let dt = self.cfg.timestep;
        let integral: [f64; NJ] = match self.loop_integral {
            Some(i) => std::array::from_fn(|j| i[j] + wc * dt * (u[j] - self.last_sensor[j])),
            None => {
                self.last_sensor = *u;
                std::array::from_fn(|j| {
                    let fr = if nl.sensor_after_friction { nl.friction(j, qd[j]) } else { 0.0 };
                    nl.invert(j, u[j] + fr, q[j], qd[j]).0
                })
            }
        };
        // anti-windup: the integral stays within twice what the actuator can apply
        let bound: [f64; NJ] =
            std::array::from_fn(|j| 2.0 * (nl.saturation.map_or(1e4, |m| m[j]) + nl.deadzone.map_or(0.0, |d| d[j])));
        let integral: [f64; NJ] = std::array::from_fn(|j| integral[j].clamp(-bound[j], bound[j]));
        self.loop_integral = Some(integral);
        std::array::from_fn(|j| {
            let kp = nl.lag.map_or(0.0, |t| wc * t[j]);
            kp * (u[j] - self.last_sensor[j]) + integral[j]
        })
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
        let mut q = [0.0; NJ];
        let mut qd = [0.0; NJ];
        q.copy_from_slice(self.data.qpos());
        qd.copy_from_slice(self.data.qvel());
        let v = self.drive(u, &q, &qd);
        let nl = &self.cfg.nonlinearity;
        let z: [f64; NJ] = std::array::from_fn(|j| nl.deadzone(j, v[j]));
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
        let after = self.cfg.nonlinearity.sensor_after_friction;
        self.last_sensor = std::array::from_fn(|j| self.last_tau[j] - if after { self.last_friction[j] } else { 0.0 });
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
    /// The joint-torque sensor's reading of the last step (noise-free), N m:
    /// the actuator's output τ_a, or τ_a − τ_f with `[actuator.torque_sensor]
    /// site = "link"`.
    pub fn joint_torque(&self) -> [f64; NJ] {
        self.last_sensor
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

    /// The end-effector position and every link's pose at the state the last
    /// [`Plant::step`] began from, read from that step's own kinematics pass:
    /// what a pass at that state gives ([`Plant::poses_at`]), bit for bit,
    /// without a pass of their own.
    pub fn poses_before_step(&self) -> Poses {
        let mut links = [([0.0; 3], [0.0; 4]); NJ];
        poses_of(&self.data, &self.link_bodies, &mut links);
        (self.data.site_xpos(self.ee_site), links)
    }

    /// The end-effector position and every link's pose at configuration `q`
    /// (a kinematics pass on the kinematics data; the simulation is left alone).
    pub fn poses_at(&mut self, q: &[f64; NJ]) -> Poses {
        self.kin_data.qpos_mut().copy_from_slice(q);
        self.kin_data.kinematics();
        let mut links = [([0.0; 3], [0.0; 4]); NJ];
        poses_of(&self.kin_data, &self.link_bodies, &mut links);
        (self.kin_data.site_xpos(self.ee_site), links)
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

/// An end-effector position (m) and each moving link's world position (m) and quaternion (w, x, y, z).
pub type Poses = ([f64; 3], [([f64; 3], [f64; 4]); NJ]);

fn poses_of(d: &Data, bodies: &[usize], out: &mut [([f64; 3], [f64; 4]); NJ]) {
    for (o, &b) in out.iter_mut().zip(bodies) {
        *o = (d.xpos(b), d.xquat(b));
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
