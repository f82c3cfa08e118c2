//! PD + feedforward control of the simulated arm along a sampled reference.
//!
//! u_k = u_FF(q_d, qd_d, qdd_d at t_k + preview) + Kp·(q_d,k − q̃_k) + Kd·(qd_d,k − q̃d_k),
//! held for one control period, where q̃, q̃d are the measured joint state
//! (`[evaluation.sensors]` noise, the same draw for every controller). The
//! feedforward is none (PD alone), nominal gravity compensation g(q̃), the
//! nominal rigid-body model (alone or with identified friction
//! compensation), the identified rigid body (`rigid_body_identified`), a
//! fitted model (`predict_to`, no allocation), a fitted residual on top of a
//! parametric base (nominal or identified), or one of the bounds: the
//! static oracle (the true plant's static inverse, the best any model of
//! (q, qd, qdd) can do), ILC (`rigid_body_identified` plus a correction
//! learned over trials of the same motion, [`crate::control::ilc`]) and the
//! oracle (the exact inverse of the true plant with its lag, at t_k: it
//! needs no preview). Every feedforward but the oracle's and gravity's reads
//! the reference `preview` ticks ahead. The loop writes into buffers
//! reserved up front.

use std::time::Instant;

use serde::Deserialize;

use crate::control::baselines::FrictionCompensation;
use crate::control::identified::IdentifiedModel;
use crate::sim::settings::{invalid, joints, range, whole_steps, Checked, PerJoint};

use crate::data::motion::Sampled;
use crate::learn::Predictor;

use super::tick_memory::window_of;
pub use super::tick_memory::{TickHistory, TickMemory};
use crate::sim::arm::NJ;
use crate::sim::plant::{Plant, Poses};

/// `[controller]`: the evaluation controllers (same PD gains for all).
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSection {
    /// Control rate, Hz (a whole number of simulation steps).
    pub control_rate_hz: f64,
    /// Proportional gains, N m/rad.
    pub kp: PerJoint,
    /// Derivative gains, N m s/rad.
    pub kd: PerJoint,
    /// Controllers without a learned model to run: any of pd, gravity,
    /// rigid_body, rigid_body_friction, rigid_body_identified (the
    /// model-based side) and the bounds static_oracle, ilc, oracle.
    pub baselines: Vec<String>,
    /// Smoothing velocity ε of the Coulomb term tanh(qd/ε) that
    /// `rigid_body_friction` and `rigid_body_identified` identify (a user's
    /// choice, not the plant's), rad/s.
    pub friction_smoothing_velocity: f64,
    /// `[controller.identification]`: the grid the model-based baselines'
    /// settings are picked from on validation, the physical constraint, the fallback.
    pub identification: crate::control::identify::IdentificationSection,
    /// How far ahead every feedforward reads the reference: seconds, or
    /// "auto" (the command-to-response delay identified on the training rows).
    pub preview_s: Preview,
    /// Where every feedforward but the oracle's reads the position: the
    /// previewed reference ("desired": PD plus feedforward) or the previewed
    /// reference moved by the measured tracking error ("measured": the
    /// PD+ structure, gravity's stiffness cancelled by the model's).
    pub feedforward_posture: Posture,
    /// `[controller.ilc]`: the learning-control bound `ilc`.
    pub ilc: crate::control::ilc::IlcSection,
}

/// `[controller] feedforward_posture`.
///
/// With every term at the desired state (PD plus feedforward) the loop's
/// stiffness against a position error is K_p + ∂g/∂q, which gravity makes
/// smaller than K_p wherever a link hangs above its joint: the loop needs
/// λ_min(K_p) above the gravity's largest negative stiffness (Kelly,
/// Santibáñez & Loría 2005, ch. 9), and a feedforward error there moves the
/// arm far. Read at the measured position (Paden & Panja's PD+, 1988),
/// the model's own ∂g/∂q cancels the plant's, so the margin is the model's
/// accuracy of that derivative instead.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Posture {
    /// q_d(k + preview).
    #[default]
    Desired,
    /// q_d(k + preview) + q̃(k) − q_d(k).
    Measured,
}

/// `[controller] preview_s`: a number of seconds or "auto".
#[derive(Clone, Debug, PartialEq, Deserialize, serde::Serialize)]
#[serde(untagged)]
pub enum Preview {
    Seconds(f64),
    Named(String),
}

impl Preview {
    pub fn is_auto(&self) -> bool {
        matches!(self, Preview::Named(s) if s == "auto")
    }
}

impl Default for ControllerSection {
    fn default() -> Self {
        ControllerSection {
            control_rate_hz: 1000.0,
            kp: PerJoint([60.0, 60.0, 30.0, 30.0, 6.0, 6.0, 6.0]),
            kd: PerJoint([6.0, 6.0, 3.0, 3.0, 0.3, 0.3, 0.3]),
            baselines: BASELINES.iter().map(|s| s.to_string()).collect(),
            friction_smoothing_velocity: 0.02,
            identification: Default::default(),
            preview_s: Preview::Seconds(0.0),
            feedforward_posture: Posture::Desired,
            ilc: crate::control::ilc::IlcSection::default(),
        }
    }
}

impl ControllerSection {
    /// Range checks, keys under `controller.`; `timestep` is the simulation step.
    pub fn check(&self, timestep: f64) -> Checked {
        let c = self;
        whole_steps("controller.control_rate_hz", c.control_rate_hz, timestep)?;
        joints("controller.kp", &c.kp, 0.0, 1e5)?;
        joints("controller.kd", &c.kd, 0.0, 1e4)?;
        for (i, b) in c.baselines.iter().enumerate() {
            if !BASELINES.contains(&b.as_str()) {
                return Err(invalid(
                    "controller.baselines",
                    format!("expected any of {}, got '{b}'", BASELINES.join(", ")),
                ));
            }
            if c.baselines[..i].contains(b) {
                return Err(invalid("controller.baselines", format!("'{b}' is listed twice")));
            }
        }
        range("controller.friction_smoothing_velocity", c.friction_smoothing_velocity, 1e-4, 10.0)?;
        c.identification.check()?;
        c.ilc.check(c.control_rate_hz)?;
        match &c.preview_s {
            Preview::Seconds(v) => range("controller.preview_s", *v, 0.0, MAX_PREVIEW_S),
            Preview::Named(s) if s == "auto" => Ok(()),
            Preview::Named(s) => Err(invalid(
                "controller.preview_s",
                format!("expected seconds (0 to {MAX_PREVIEW_S}) or \"auto\", got '{s}'"),
            )),
        }
    }
}

/// The largest preview, s.
pub const MAX_PREVIEW_S: f64 = 0.2;

/// The parametric model a residual learner learns on top of.
#[derive(Clone, Copy, Debug)]
pub enum Base<'a> {
    /// The nominal rigid-body model τ_RB.
    Nominal,
    /// The identified rigid body with friction (`rigid_body_identified`).
    Identified(&'a IdentifiedModel),
}

impl Base<'_> {
    /// The base torque for (q, qd, qdd).
    #[inline]
    pub fn torque(&self, plant: &mut Plant, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &mut [f64; NJ]) {
        match self {
            Base::Nominal => plant.rigid_body_inverse(q, qd, qdd, tau),
            Base::Identified(m) => m.torque(q, qd, qdd, tau),
        }
    }
}

/// The feedforward of one controller.
pub enum Feedforward<'a> {
    /// PD alone.
    None,
    /// Nominal gravity compensation g(q̃) at the measured position.
    Gravity,
    /// Nominal rigid-body inverse dynamics of the desired movement.
    RigidBody,
    /// Nominal rigid body plus identified friction compensation.
    RigidBodyFriction(&'a FrictionCompensation),
    /// Identified inertial parameters, armature and friction.
    RigidBodyIdentified(&'a IdentifiedModel),
    /// The exact inverse of the true plant with its lag (the lower bound).
    Oracle,
    /// The true plant's static inverse at the previewed desired state: rigid
    /// body with every body, friction's sliding form, deadzone, derating,
    /// ripple and saturation, the lag settled and no stick state — the best
    /// any model of (q, qd, qdd) at one instant can do.
    StaticOracle,
    /// ILC: the identified rigid body plus a learned correction per tick.
    Ilc(&'a IdentifiedModel, &'a [[f64; NJ]]),
    /// A learned model of the whole command (fitted here or an external ONNX model).
    Model(&'a dyn Predictor),
    /// Semi-parametric: a parametric base plus a learned model of the rest.
    Residual(&'a dyn Predictor, Base<'a>),
}

impl Feedforward<'_> {
    /// A fresh memory for one rollout: the learned model's own, if it has one,
    /// stepped every `every` control ticks.
    pub fn fresh_memory(&self, every: usize) -> TickMemory {
        let every = every.max(1);
        let (mem, window, history) = match self {
            Feedforward::Model(m) | Feedforward::Residual(m, _) => (
                m.memory(),
                m.window().map_or(Vec::new(), |w| vec![0.0; w.sample_len()]),
                m.window().filter(|w| w.has_history()).map(|w| TickHistory::new(w.past * w.stride, every)),
            ),
            _ => (None, Vec::new(), None),
        };
        TickMemory { mem, every, window, history }
    }

    /// The feedforward at tick `k` of `r`: the reference read `preview` ticks
    /// ahead (the oracle at `k`), gravity at the measured position `q_meas`
    /// (None: tracking exactly, the reference's own). With `posture` =
    /// [`Posture::Measured`] every feedforward but the oracle's reads the
    /// previewed position moved by the tracking error at `k`,
    /// q_d(k + preview) + q̃(k) − q_d(k); velocities and accelerations stay the reference's.
    /// `x` and `res` are scratch; `mem` is the rollout's memory
    /// ([`Feedforward::fresh_memory`]), advanced at every `mem.every`-th tick.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn at(
        &self,
        plant: &mut Plant,
        r: &Sampled,
        k: usize,
        preview: usize,
        posture: Posture,
        q_meas: Option<&[f64; NJ]>,
        x: &mut [f64; 3 * NJ],
        res: &mut [f64; NJ],
        mem: &mut TickMemory,
        uff: &mut [f64; NJ],
    ) {
        let kp = (k + preview).min(r.len() - 1);
        let shifted: [f64; NJ];
        let (qr, qdr, qddr) = match q_meas.filter(|_| posture == Posture::Measured) {
            // the previewed posture moved by the tracking error now
            Some(qm) => {
                let now = &r.q[k.min(r.len() - 1)];
                shifted = std::array::from_fn(|j| r.q[kp][j] + qm[j] - now[j]);
                (&shifted, &r.qd[kp], &r.qdd[kp])
            }
            None => (&r.q[kp], &r.qd[kp], &r.qdd[kp]),
        };
        let q_meas = q_meas.unwrap_or(&r.q[k.min(r.len() - 1)]);
        let input = |x: &mut [f64; 3 * NJ]| {
            x[..NJ].copy_from_slice(qr);
            x[NJ..2 * NJ].copy_from_slice(qdr);
            x[2 * NJ..].copy_from_slice(qddr);
        };
        match self {
            Feedforward::None => *uff = [0.0; NJ],
            Feedforward::Gravity => plant.rigid_body_inverse(q_meas, &[0.0; NJ], &[0.0; NJ], uff),
            Feedforward::RigidBody => plant.rigid_body_inverse(qr, qdr, qddr, uff),
            Feedforward::RigidBodyFriction(fc) => {
                plant.rigid_body_inverse(qr, qdr, qddr, uff);
                fc.add_to(qdr, uff);
            }
            Feedforward::RigidBodyIdentified(m) => m.torque(qr, qdr, qddr, uff),
            Feedforward::Oracle => {
                let k0 = k.saturating_sub(1);
                crate::control::oracle::command(
                    plant,
                    (&r.q[k0], &r.qd[k0], &r.qdd[k0]),
                    (&r.q[k], &r.qd[k], &r.qdd[k]),
                    r.dt,
                    uff,
                );
            }
            Feedforward::StaticOracle => {
                crate::control::oracle::inverse(plant, qr, qdr, qddr, uff);
            }
            Feedforward::Ilc(m, delta) => {
                m.torque(qr, qdr, qddr, uff);
                let d = delta[k.min(delta.len() - 1)];
                for j in 0..NJ {
                    uff[j] += d[j];
                }
            }
            Feedforward::Model(m) => {
                if let Some(w) = m.window() {
                    window_of(r, k, k + preview, &w, mem);
                    m.predict_sample(&mem.window, uff);
                } else {
                    input(x);
                    m.predict_step(x, &mut mem.mem, k.is_multiple_of(mem.every), uff);
                }
            }
            Feedforward::Residual(m, base) => {
                base.torque(plant, qr, qdr, qddr, uff);
                if let Some(w) = m.window() {
                    window_of(r, k, k + preview, &w, mem);
                    m.predict_sample(&mem.window, res);
                } else if m.takes_base() {
                    input(x);
                    m.predict_with_base(x, uff, res);
                } else {
                    input(x);
                    m.predict_step(x, &mut mem.mem, k.is_multiple_of(mem.every), res);
                }
                for j in 0..NJ {
                    uff[j] += res[j];
                }
            }
        }
    }
}

/// The baseline controllers (no learned model): the model-based side, then
/// the bounds ([`BOUNDS`], listed after the learned controllers in reports).
pub const BASELINES: [&str; 8] =
    ["pd", "gravity", "rigid_body", "rigid_body_friction", "rigid_body_identified", "static_oracle", "ilc", "oracle"];

/// The bounds: never a learned or a model-based controller. The static
/// oracle knows the true plant's parameters (no model of (q, qd, qdd) does
/// better), ILC has practised the very motion, the oracle inverts the
/// plant with its history (lag).
pub const BOUNDS: [&str; 3] = ["static_oracle", "ilc", "oracle"];

/// Model-based baselines: the best of them is what a learned model must beat.
pub const MODEL_BASED: [&str; 3] = ["rigid_body", "rigid_body_friction", "rigid_body_identified"];

/// What every controller's loop shares: the PD gains, plant steps per
/// control tick, the preview of the feedforward and the feedback's sensors.
#[derive(Clone, Debug)]
pub struct LoopSettings {
    pub kp: [f64; NJ],
    pub kd: [f64; NJ],
    pub substeps: usize,
    /// Feedforward preview, control ticks.
    pub preview: usize,
    /// Noise std of the measured position (rad) and velocity (rad/s) the feedback uses.
    pub noise_q: f64,
    pub noise_qd: f64,
    /// Seed of the feedback noise: the same sequence for every controller and reference.
    pub noise_seed: u64,
    /// Control ticks between two steps of a model with memory: the control
    /// rate over the rate of the rows it learned from (1: every tick).
    pub memory_every: usize,
    /// Where the feedforward reads the position (`[controller] feedforward_posture`).
    pub posture: Posture,
}

impl LoopSettings {
    /// Exact feedback, no preview.
    pub fn exact(kp: [f64; NJ], kd: [f64; NJ], substeps: usize) -> LoopSettings {
        LoopSettings {
            kp,
            kd,
            substeps,
            preview: 0,
            noise_q: 0.0,
            noise_qd: 0.0,
            noise_seed: 0,
            memory_every: 1,
            posture: Posture::Desired,
        }
    }
}

/// Everything one closed-loop run produced, one entry per control tick.
#[derive(Clone, Debug, Default)]
pub struct Rollout {
    pub controller: String,
    pub dt: f64,
    pub q: Vec<[f64; NJ]>,
    pub qd: Vec<[f64; NJ]>,
    /// MuJoCo's exact acceleration after the tick's first physics step (the
    /// last tick, which is not stepped, repeats the one before).
    pub qdd: Vec<[f64; NJ]>,
    /// The measured position and velocity the feedback read (with `[evaluation.sensors]` noise).
    pub q_meas: Vec<[f64; NJ]>,
    pub qd_meas: Vec<[f64; NJ]>,
    pub u_ff: Vec<[f64; NJ]>,
    pub u_fb: Vec<[f64; NJ]>,
    pub u: Vec<[f64; NJ]>,
    /// The joint-torque sensor's reading after the tick's first physics step
    /// (noise-free; the last tick repeats the one before, like `qdd`).
    pub tau_joint: Vec<[f64; NJ]>,
    /// Actual end-effector position, m.
    pub ee: Vec<[f64; 3]>,
    /// World pose of every link: position (m), quaternion (w, x, y, z).
    pub links: Vec<[([f64; 3], [f64; 4]); NJ]>,
    /// Time and message when the simulation diverged (the run stops there).
    pub diverged: Option<(f64, String)>,
    /// Wall time spent in MuJoCo steps, s.
    pub mujoco_seconds: f64,
    /// Wall time spent computing the feedforward, s.
    pub feedforward_seconds: f64,
    /// The feedforward's wall time of every tick, ns.
    pub feedforward_ns: Vec<u32>,
    /// Control ticks in which some joint's actuator saturated.
    pub saturated_ticks: usize,
}

impl Rollout {
    /// The feedforward's per-tick wall time: (min, median, p99, max), µs.
    pub fn feedforward_quantiles_us(&self) -> (f64, f64, f64, f64) {
        let mut v = self.feedforward_ns.clone();
        if v.is_empty() {
            return (0.0, 0.0, 0.0, 0.0);
        }
        v.sort_unstable();
        let at = |q: f64| 1e-3 * v[((v.len() - 1) as f64 * q).round() as usize] as f64;
        (at(0.0), at(0.5), at(0.99), at(1.0))
    }

    /// Ticks completed.
    pub fn len(&self) -> usize {
        self.q.len()
    }
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
}

/// Runs the closed loop along `r` from its first sample; `substeps` simulation
/// steps per control tick.
pub fn run_closed_loop(plant: &mut Plant, r: &Sampled, ls: &LoopSettings, ff: &Feedforward, name: &str) -> Rollout {
    use rand::SeedableRng as _;
    use rand_distr::Distribution as _;
    let (kp, kd, substeps) = (&ls.kp, &ls.kd, ls.substeps);
    let n = r.len();
    let mut out = Rollout {
        controller: name.to_string(),
        dt: r.dt,
        q: Vec::with_capacity(n),
        qd: Vec::with_capacity(n),
        qdd: Vec::with_capacity(n),
        q_meas: Vec::with_capacity(n),
        qd_meas: Vec::with_capacity(n),
        u_ff: Vec::with_capacity(n),
        u_fb: Vec::with_capacity(n),
        u: Vec::with_capacity(n),
        tau_joint: Vec::with_capacity(n),
        ee: Vec::with_capacity(n),
        links: Vec::with_capacity(n),
        feedforward_ns: Vec::with_capacity(n),
        ..Default::default()
    };
    if n == 0 {
        return out;
    }
    plant.reset(&r.q[0], &r.qd[0]);
    let mut uff = [0.0; NJ];
    let mut res = [0.0; NJ];
    let mut x = [0.0; 3 * NJ];
    let mut mem = ff.fresh_memory(ls.memory_every);
    // the feedback's sensors: one stream per seed, the same for every controller
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ls.noise_seed ^ 0x6665_6564_6261_636b);
    let nq = rand_distr::Normal::new(0.0, ls.noise_q).expect("checked std");
    let nqd = rand_distr::Normal::new(0.0, ls.noise_qd).expect("checked std");
    let noisy = ls.noise_q > 0.0 || ls.noise_qd > 0.0;
    for k in 0..n {
        let q = plant.q();
        let qd = plant.qd();
        let (mut qm, mut qdm) = (q, qd);
        if noisy {
            for j in 0..NJ {
                qm[j] += nq.sample(&mut rng);
                qdm[j] += nqd.sample(&mut rng);
            }
        }
        let (qr, qdr) = (&r.q[k], &r.qd[k]);
        mem.observe(&qm, &qdm);
        let t0 = Instant::now();
        ff.at(plant, r, k, ls.preview, ls.posture, Some(&qm), &mut x, &mut res, &mut mem, &mut uff);
        let spent = t0.elapsed();
        out.feedforward_seconds += spent.as_secs_f64();
        out.feedforward_ns.push(spent.as_nanos().min(u32::MAX as u128) as u32);
        // a model that returns NaN or inf stops the run here (the tick is kept, without feedforward)
        let bad = uff.iter().position(|v| !v.is_finite());
        if bad.is_some() {
            uff = [0.0; NJ];
        }
        let ufb: [f64; NJ] = std::array::from_fn(|j| kp[j] * (qr[j] - qm[j]) + kd[j] * (qdr[j] - qdm[j]));
        let u: [f64; NJ] = std::array::from_fn(|j| uff[j] + ufb[j]);
        mem.send(&u);
        // the poses at q: the step's own kinematics pass below gives them, a tick not stepped its own
        if bad.is_some() || k + 1 == n {
            push_poses(&mut out, plant.poses_at(&q));
        }
        out.q.push(q);
        out.qd.push(qd);
        out.q_meas.push(qm);
        out.qd_meas.push(qdm);
        out.u_ff.push(uff);
        out.u_fb.push(ufb);
        out.u.push(u);
        if let Some(j) = bad {
            let t = k as f64 * r.dt;
            out.diverged =
                Some((t, format!("the feedforward returned a non-finite torque on joint {} at t = {t:.3} s", j + 1)));
            out.qdd.push([0.0; NJ]);
            out.tau_joint.push([0.0; NJ]);
            return out;
        }
        if k + 1 == n {
            let last = out.qdd.last().copied().unwrap_or([0.0; NJ]);
            out.qdd.push(last);
            let last = out.tau_joint.last().copied().unwrap_or([0.0; NJ]);
            out.tau_joint.push(last);
            break;
        }
        let t1 = Instant::now();
        let mut saturated = false;
        for s in 0..substeps {
            if let Err(e) = plant.step(&u) {
                if s == 0 {
                    push_poses(&mut out, plant.poses_at(&q));
                }
                out.diverged = Some((plant.time(), e.to_string()));
                out.mujoco_seconds += t1.elapsed().as_secs_f64();
                if out.qdd.len() < out.q.len() {
                    out.qdd.push([0.0; NJ]);
                    out.tau_joint.push([0.0; NJ]);
                }
                return out;
            }
            if s == 0 {
                out.qdd.push(plant.qdd());
                out.tau_joint.push(plant.joint_torque());
                push_poses(&mut out, plant.poses_before_step());
            }
            saturated |= plant.saturated().iter().any(|s| *s);
        }
        out.saturated_ticks += saturated as usize;
        out.mujoco_seconds += t1.elapsed().as_secs_f64();
    }
    out
}

fn push_poses(out: &mut Rollout, (ee, links): Poses) {
    out.ee.push(ee);
    out.links.push(links);
}

/// Tracking metrics of a rollout against its reference.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Tracking {
    /// RMS joint error over all joints and ticks, rad.
    pub rmse_rad: f64,
    pub rmse_rad_per_joint: [f64; NJ],
    /// Largest absolute joint error, rad.
    pub max_abs_rad: f64,
    /// RMS end-effector position error, mm.
    pub ee_rmse_mm: f64,
    /// Largest end-effector position error, mm.
    pub ee_max_mm: f64,
    /// RMS total command over all joints, N m.
    pub rms_command_nm: f64,
    pub rms_command_nm_per_joint: [f64; NJ],
    /// Share of the command's mean square that came from the feedforward.
    pub feedforward_share: f64,
    /// Control ticks the figures cover (the weight when pooling references).
    pub ticks: usize,
    /// Share of the control ticks in which some joint's actuator saturated.
    pub saturated_fraction: f64,
}

pub fn tracking(ro: &Rollout, r: &Sampled) -> Tracking {
    let n = ro.len().max(1) as f64;
    let mut se = [0.0; NJ];
    let mut max_abs: f64 = 0.0;
    let mut ee2 = 0.0;
    let mut ee_max: f64 = 0.0;
    let mut u2 = [0.0; NJ];
    let (mut ff2, mut all2) = (0.0, 0.0);
    for k in 0..ro.len() {
        for j in 0..NJ {
            let e = r.q[k][j] - ro.q[k][j];
            se[j] += e * e;
            max_abs = max_abs.max(e.abs());
            u2[j] += ro.u[k][j] * ro.u[k][j];
            ff2 += ro.u_ff[k][j] * ro.u_ff[k][j];
            all2 += ro.u[k][j] * ro.u[k][j];
        }
        let d: f64 = (0..3).map(|i| (r.ee[k][i] - ro.ee[k][i]).powi(2)).sum();
        ee2 += d;
        ee_max = ee_max.max(d.sqrt());
    }
    let per: [f64; NJ] = std::array::from_fn(|j| (se[j] / n).sqrt());
    Tracking {
        rmse_rad: (se.iter().sum::<f64>() / (n * NJ as f64)).sqrt(),
        rmse_rad_per_joint: per,
        max_abs_rad: max_abs,
        ee_rmse_mm: 1e3 * (ee2 / n).sqrt(),
        ee_max_mm: 1e3 * ee_max,
        rms_command_nm: (u2.iter().sum::<f64>() / (n * NJ as f64)).sqrt(),
        rms_command_nm_per_joint: std::array::from_fn(|j| (u2[j] / n).sqrt()),
        feedforward_share: if all2 > 0.0 { ff2 / all2 } else { 0.0 },
        ticks: ro.len(),
        saturated_fraction: ro.saturated_ticks as f64 / n,
    }
}
