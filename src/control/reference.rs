//! Evaluation references, sampled at the control rate: a figure-eight of the
//! end effector (lemniscate of Gerono, see [`crate::data::motion`]) turned into
//! joints by inverse kinematics, or joint-space sines. Depends on `data`
//! (movement types) and `sim` (kinematics).

use serde::Deserialize;

use crate::data::excitation::{Reference, Sine, SineSum};
use crate::data::generate::{DataSection, GenerateError, GenerateOptions};
pub use crate::data::motion::{figure8_path, Figure8, ReferenceError, Sampled};
use crate::sim::arm::NJ;
use crate::sim::plant::{Plant, PlantError};
use crate::sim::settings::{invalid, joints, range, Checked, PerJoint};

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

impl ReferenceSection {
    /// Range checks, keys under `reference.`.
    pub fn check(&self) -> Checked {
        let rf = self;
        if !matches!(rf.kind.as_str(), "figure8" | "joint_sines") {
            return Err(invalid("reference.kind", format!("expected figure8 or joint_sines, got '{}'", rf.kind)));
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
                return Err(invalid(
                    if i < 3 { "reference.plane_rpy" } else { "reference.centre" },
                    format!("value {v} is not finite"),
                ));
            }
        }
        Ok(())
    }
}

/// Builds the reference of `[reference]` at the controller rate.
pub fn build(rf: &ReferenceSection, control_rate_hz: f64, plant: &mut Plant) -> Result<Sampled, ReferenceError> {
    let dt = 1.0 / control_rate_hz;
    let arm = plant.arm().clone();
    let out = match rf.kind.as_str() {
        "joint_sines" => {
            let duration = rf.cycles * rf.period_s;
            let r = SineSum {
                centre: rf.posture.0,
                sines: std::array::from_fn(|j| {
                    vec![Sine { a: rf.amplitude.0[j], w: std::f64::consts::TAU * rf.frequency_hz.0[j], phi: 0.0 }]
                }),
                ramp: rf.ramp_s,
                duration,
            };
            let n = (duration / dt).round() as usize + 1;
            let mut s = Sampled { dt, ..Default::default() };
            let (mut q, mut qd, mut qdd) = ([0.0; NJ], [0.0; NJ], [0.0; NJ]);
            let (mut p, mut jac) = ([0.0; 3], [0.0; 3 * NJ]);
            for k in 0..n {
                r.sample(k as f64 * dt, &mut q, &mut qd, &mut qdd);
                plant.fk_jacobian(&q, &mut p, &mut jac)?;
                s.q.push(q);
                s.qd.push(qd);
                s.qdd.push(qdd);
                s.ee.push(p);
            }
            s
        }
        _ => figure8_path(&figure8_of(rf, plant)?, plant, dt, None)?,
    };
    // limits
    for (k, (q, qd)) in out.q.iter().zip(&out.qd).enumerate() {
        for (j, jt) in arm.joints.iter().enumerate() {
            let time = k as f64 * dt;
            let err = |what, value, limit| ReferenceError::Limit {
                time,
                joint: j + 1,
                name: jt.name.clone(),
                what,
                value,
                limit,
            };
            if q[j] < jt.lower {
                return Err(err("lower position", q[j], jt.lower));
            }
            if q[j] > jt.upper {
                return Err(err("upper position", q[j], jt.upper));
            }
            if qd[j].abs() > jt.velocity {
                return Err(err("velocity", qd[j], jt.velocity));
            }
        }
    }
    Ok(out)
}

/// The figure-eight of `[reference]`; its centre defaults to the end effector at the posture.
pub fn figure8_of(rf: &ReferenceSection, plant: &mut Plant) -> Result<Figure8, PlantError> {
    let (mut p, mut jac) = ([0.0; 3], [0.0; 3 * NJ]);
    plant.fk_jacobian(&rf.posture.0, &mut p, &mut jac)?;
    Ok(Figure8 {
        centre: rf.centre.unwrap_or(p),
        width: rf.width,
        height: rf.height,
        plane_rpy: rf.plane_rpy,
        period_s: rf.period_s,
        phase_duration_s: rf.cycles * rf.period_s,
        ramp_s: rf.ramp_s,
        posture: rf.posture.0,
        ik_damping: rf.ik_damping,
    })
}

/// Options for [`crate::data::generate::generate`]: `rows` rows from `seed`,
/// with the figure-eight of `[reference]` as the base of the randomised
/// figure-eight episodes (when `data.excitation.figure8_fraction` > 0).
pub fn generate_options(
    data: &DataSection,
    rf: &ReferenceSection,
    plant: &mut Plant,
    rows: usize,
    seed: u64,
) -> Result<GenerateOptions, GenerateError> {
    let figure8_base = if data.excitation.figure8_fraction > 0.0 {
        Some(figure8_of(rf, plant).map_err(|source| GenerateError { episode: 0, source })?)
    } else {
        None
    };
    Ok(GenerateOptions { rows, seed, figure8_base })
}
