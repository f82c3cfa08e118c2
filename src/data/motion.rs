//! Movements sampled at a fixed rate, the currency between the stages that
//! make movements (training excitation here, evaluation references in
//! `control::reference`) and the closed loop: [`Sampled`] q, qd, qdd (+
//! end-effector targets); task-space figure-eights and circles turned into
//! joints by damped least-squares inverse kinematics with a posture term (the
//! training excitation draws such paths across the workspace, the evaluation
//! suite names its own).
//!
//! Figure-eight: p(φ) = c + R·(w/2·sin φ, 0, h/2·sin 2φ) (circle:
//! c + R·(w/2·sin φ, 0, h/2·(1 − cos φ))) with the phase
//! φ = 2π·τ(t)/T, where the phase time τ ramps in smoothly (τ̇ goes 0 → 1 with a
//! quintic over `ramp_s`), so the movement starts at rest. q comes from IK at
//! every sample (warm-started), qd and qdd from central differences of q.
//! Depends on `sim` (kinematics of the plant).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::sim::arm::NJ;
use crate::sim::plant::{Plant, PlantError};

#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error("reference unreachable at t = {time:.3} s: end-effector target ({:.3}, {:.3}, {:.3}) m, inverse kinematics residual {residual_mm:.2} mm (shrink or move the figure: reference.width/height/centre)", target[0], target[1], target[2])]
    Unreachable { time: f64, target: [f64; 3], residual_mm: f64 },
    #[error(
        "reference leaves the {what} limit of joint {joint} ({name}) at t = {time:.3} s: {value:.3}, limit {limit:.3}"
    )]
    Limit { time: f64, joint: usize, name: String, what: &'static str, value: f64, limit: f64 },
    #[error("joint {joint} {what} {value:.2} over {limit:.2} at t = {time:.3} s")]
    TooFast { time: f64, joint: usize, what: &'static str, value: f64, limit: f64 },
    #[error(transparent)]
    Plant(#[from] PlantError),
}

/// A reference sampled every `dt` seconds.
#[derive(Clone, Debug, Default)]
pub struct Sampled {
    pub dt: f64,
    pub q: Vec<[f64; NJ]>,
    pub qd: Vec<[f64; NJ]>,
    pub qdd: Vec<[f64; NJ]>,
    /// Desired end-effector position, m.
    pub ee: Vec<[f64; 3]>,
}

impl Sampled {
    pub fn len(&self) -> usize {
        self.q.len()
    }
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
    pub fn duration(&self) -> f64 {
        self.len().saturating_sub(1) as f64 * self.dt
    }
}

/// Phase time τ(t) of a quintic ramp of the phase rate over `r` seconds.
fn phase_time(t: f64, r: f64) -> f64 {
    if r <= 0.0 {
        return t;
    }
    if t >= r {
        return r / 2.0 + (t - r);
    }
    let s = t / r;
    r * s.powi(4) * (2.5 - 3.0 * s + s * s)
}

/// The curve an end-effector path follows in its plane (local x, z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PathShape {
    /// Lemniscate of Gerono: (w/2·sin φ, h/2·sin 2φ); passes the centre at φ = 0.
    Figure8,
    /// Ellipse through the centre: (w/2·sin φ, h/2·(1 − cos φ)); a circle when w = h.
    Circle,
}

/// A closed end-effector path (figure-eight or circle) in a plane.
#[derive(Clone, Debug)]
pub struct Figure8 {
    pub shape: PathShape,
    pub centre: [f64; 3],
    pub width: f64,
    pub height: f64,
    pub plane_rpy: [f64; 3],
    pub period_s: f64,
    /// Length in phase time (cycles × period), s.
    pub phase_duration_s: f64,
    pub ramp_s: f64,
    pub posture: [f64; NJ],
    pub ik_damping: f64,
}

/// Whether the middle of three samples `dt` apart moves faster than `b`.
fn beyond(b: &Bounds, q: &[[f64; NJ]], dt: f64, time: f64) -> Result<(), ReferenceError> {
    for j in 0..NJ {
        let v = (q[2][j] - q[0][j]) / (2.0 * dt);
        let a = (q[2][j] - 2.0 * q[1][j] + q[0][j]) / (dt * dt);
        for (what, value, limit) in [("speed", v, b.speed[j]), ("acceleration", a, b.acceleration[j])] {
            if value.abs() > limit {
                return Err(ReferenceError::TooFast { time, joint: j + 1, what, value: value.abs(), limit });
            }
        }
    }
    Ok(())
}

/// Per joint, the largest |qd| (rad/s) and |qdd| (rad/s²) a path may have.
#[derive(Clone, Copy, Debug)]
pub struct Bounds {
    pub speed: [f64; NJ],
    pub acceleration: [f64; NJ],
}

/// Samples the path by inverse kinematics every `dt` seconds; `max_s`
/// cuts it short (training episodes).
pub fn figure8_path(rf: &Figure8, plant: &mut Plant, dt: f64, max_s: Option<f64>) -> Result<Sampled, ReferenceError> {
    figure8_path_within(rf, plant, dt, max_s, None)
}

/// [`figure8_path`], stopped at the first interior sample whose central
/// differences (the same ones the path's qd and qdd hold) exceed `bounds`.
pub fn figure8_path_within(
    rf: &Figure8,
    plant: &mut Plant,
    dt: f64,
    max_s: Option<f64>,
    bounds: Option<&Bounds>,
) -> Result<Sampled, ReferenceError> {
    let posture = rf.posture;
    let (mut p, mut jac) = ([0.0; 3], [0.0; 3 * NJ]);
    let centre = Vector3::from(rf.centre);
    let rot = UnitQuaternion::from_euler_angles(rf.plane_rpy[0], rf.plane_rpy[1], rf.plane_rpy[2]);
    let tau_end = rf.phase_duration_s;
    let t_end = if rf.ramp_s > 0.0 { tau_end + rf.ramp_s / 2.0 } else { tau_end };
    let t_end = max_s.map(|m| m.min(t_end)).unwrap_or(t_end);
    let n = (t_end / dt).round() as usize + 1;
    let lambda2 = rf.ik_damping * rf.ik_damping;
    let mut q = posture;
    let mut s = Sampled { dt, ..Default::default() };
    for k in 0..n {
        let t = k as f64 * dt;
        let phi = std::f64::consts::TAU * phase_time(t, rf.ramp_s).min(tau_end) / rf.period_s;
        let local = match rf.shape {
            PathShape::Figure8 => Vector3::new(rf.width / 2.0 * phi.sin(), 0.0, rf.height / 2.0 * (2.0 * phi).sin()),
            PathShape::Circle => Vector3::new(rf.width / 2.0 * phi.sin(), 0.0, rf.height / 2.0 * (1.0 - phi.cos())),
        };
        let target = centre + rot * local;
        let mut residual = f64::INFINITY;
        for _ in 0..2000 {
            plant.fk_jacobian(&q, &mut p, &mut jac)?;
            let e = target - Vector3::from(p);
            residual = e.norm();
            let j = nalgebra::SMatrix::<f64, 3, NJ>::from_row_slice(&jac);
            let jjt = j * j.transpose();
            // damped step for the task; the (nearly) exact projector for the posture
            // term, so the posture pull cannot leave an end-effector offset behind
            let (Some(inv), Some(inv0)) = (
                (jjt + Matrix3::identity() * lambda2).try_inverse(),
                (jjt + Matrix3::identity() * 1e-12).try_inverse(),
            ) else {
                break;
            };
            let task = j.transpose() * inv * e;
            let post = nalgebra::SVector::<f64, NJ>::from_fn(|i, _| posture[i] - q[i]);
            let null = (nalgebra::SMatrix::<f64, NJ, NJ>::identity() - j.transpose() * inv0 * j) * post * 0.5;
            let dq = task + null;
            for i in 0..NJ {
                q[i] += dq[i];
            }
            if dq.norm() < 1e-12 {
                plant.fk_jacobian(&q, &mut p, &mut jac)?;
                residual = (target - Vector3::from(p)).norm();
                break;
            }
        }
        if residual.is_nan() || residual >= 1e-4 {
            return Err(ReferenceError::Unreachable {
                time: t,
                target: [target.x, target.y, target.z],
                residual_mm: 1e3 * residual,
            });
        }
        s.q.push(q);
        s.ee.push([target.x, target.y, target.z]);
        if let Some(b) = bounds.filter(|_| k >= 2) {
            beyond(b, &s.q[k - 2..=k], dt, (k - 1) as f64 * dt)?;
        }
    }
    // derivatives by central differences (one-sided at the ends)
    let m = s.q.len();
    for k in 0..m {
        let (a, b) = (k.saturating_sub(1), (k + 1).min(m - 1));
        let span = (b - a) as f64 * dt;
        let qd: [f64; NJ] = std::array::from_fn(|j| if span > 0.0 { (s.q[b][j] - s.q[a][j]) / span } else { 0.0 });
        let qdd: [f64; NJ] = if k == 0 || k + 1 == m {
            [0.0; NJ]
        } else {
            std::array::from_fn(|j| (s.q[k + 1][j] - 2.0 * s.q[k][j] + s.q[k - 1][j]) / (dt * dt))
        };
        s.qd.push(qd);
        s.qdd.push(qdd);
    }
    if m > 2 {
        s.qdd[0] = s.qdd[1];
        s.qdd[m - 1] = s.qdd[m - 2];
    }
    Ok(s)
}
