//! Evaluation references, sampled at the control rate: a figure-eight or a
//! circle of the end effector (see [`crate::data::motion`]) turned into joints
//! by inverse kinematics, minimum-jerk point-to-point moves between random
//! postures with rests, or joint-space sines. Depends on `data`
//! (movement types) and `sim` (kinematics).

use rand::Rng as _;
use serde::Deserialize;

use crate::data::excitation::{Reference, Sine, SineSum};
use crate::data::motion::{figure8_path_within, Bounds, Figure8, PathShape, ReferenceError, Sampled};
use crate::sim::arm::{SerialArm, NJ};
use crate::sim::plant::{Plant, PlantError};
use crate::sim::settings::{invalid, joints, range, Checked, PerJoint};

/// One evaluation reference: `[reference]`, or an entry of
/// `[[evaluation.references]]` (then `name` is required and unique).
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceSection {
    /// Name in reports (`tracking_by_reference.<name>`); default: the kind.
    pub name: Option<String>,
    /// figure8 (end-effector lemniscate of Gerono by inverse kinematics),
    /// circle (end-effector circle/ellipse by inverse kinematics),
    /// point_to_point (minimum-jerk moves between random postures, with rests)
    /// or joint_sines.
    pub kind: String,
    /// figure8, circle: centre in the base frame, m (default: the end effector at `posture`).
    pub centre: Option<[f64; 3]>,
    /// figure8, circle: width of the figure (circle: diameter), m.
    pub width: f64,
    /// figure8, circle: height of the figure (circle: diameter), m.
    pub height: f64,
    /// figure8, circle: orientation (roll, pitch, yaw) of the figure's plane; 0 = the x–z plane, rad.
    pub plane_rpy: [f64; 3],
    /// figure8, circle, joint_sines: time of one cycle, s.
    pub period_s: f64,
    /// figure8, circle, joint_sines: number of cycles.
    pub cycles: f64,
    /// figure8, circle, joint_sines: smooth start (quintic ramp), s.
    pub ramp_s: f64,
    /// Posture: IK null-space target (figure8, circle), centre (joint_sines),
    /// first posture and centre of the random ones (point_to_point), rad.
    pub posture: PerJoint,
    /// Damping λ of the damped least squares, m.
    pub ik_damping: f64,
    /// joint_sines: amplitude per joint, rad.
    pub amplitude: PerJoint,
    /// joint_sines: frequency per joint, Hz.
    pub frequency_hz: PerJoint,
    /// point_to_point: number of moves.
    pub moves: usize,
    /// point_to_point: duration of one move, s.
    pub move_s: f64,
    /// point_to_point: rest before each move and at the end, s.
    pub rest_s: f64,
    /// point_to_point: postures are drawn uniformly in `posture` ± `spread`
    /// (kept 0.05 rad inside the joint limits), rad.
    pub spread: PerJoint,
    /// point_to_point: seed of the posture draw (the reference is the same for
    /// every scenario seed, so seeds vary the training data, not the task).
    pub seed: u64,
}

impl Default for ReferenceSection {
    fn default() -> Self {
        ReferenceSection {
            name: None,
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
            moves: 6,
            move_s: 1.2,
            rest_s: 0.5,
            spread: PerJoint([0.6, 0.3, 0.4, 0.4, 0.6, 0.4, 0.4]),
            seed: 0,
        }
    }
}

/// The reference kinds.
pub const KINDS: [&str; 4] = ["figure8", "circle", "point_to_point", "joint_sines"];

impl ReferenceSection {
    /// The name in reports.
    pub fn label(&self) -> &str {
        self.name.as_deref().unwrap_or(&self.kind)
    }

    /// Range checks, keys under `reference.`.
    pub fn check(&self) -> Checked {
        self.check_at("reference")
    }

    /// Range checks with keys under `prefix` (e.g. `evaluation.references[1]`).
    pub fn check_at(&self, prefix: &str) -> Checked {
        let rf = self;
        let k = |name: &str| format!("{prefix}.{name}");
        if !KINDS.contains(&rf.kind.as_str()) {
            return Err(invalid(&k("kind"), format!("expected one of {}, got '{}'", KINDS.join(", "), rf.kind)));
        }
        if let Some(n) = &rf.name {
            if n.trim().is_empty() || n.contains(['.', '/', '[', ']']) || n.trim() != n {
                return Err(invalid(
                    &k("name"),
                    format!("expected a non-empty name without '.', '/', '[', ']' or outer spaces, got '{n}'"),
                ));
            }
        }
        range(&k("width"), rf.width, 0.0, 2.0)?;
        range(&k("height"), rf.height, 0.0, 2.0)?;
        range(&k("period_s"), rf.period_s, 0.1, 1000.0)?;
        range(&k("cycles"), rf.cycles, 0.1, 1000.0)?;
        range(&k("ramp_s"), rf.ramp_s, 0.0, 100.0)?;
        range(&k("ik_damping"), rf.ik_damping, 1e-9, 1.0)?;
        joints(&k("posture"), &rf.posture, -100.0, 100.0)?;
        joints(&k("amplitude"), &rf.amplitude, 0.0, 10.0)?;
        joints(&k("frequency_hz"), &rf.frequency_hz, 0.0, 20.0)?;
        if rf.moves == 0 || rf.moves > 1000 {
            return Err(invalid(&k("moves"), format!("expected 1 to 1000 moves, got {}", rf.moves)));
        }
        range(&k("move_s"), rf.move_s, 0.05, 100.0)?;
        range(&k("rest_s"), rf.rest_s, 0.0, 100.0)?;
        joints(&k("spread"), &rf.spread, 0.0, 10.0)?;
        for (i, v) in rf.plane_rpy.iter().chain(rf.centre.iter().flatten()).enumerate() {
            if !v.is_finite() {
                return Err(invalid(
                    &if i < 3 { k("plane_rpy") } else { k("centre") },
                    format!("value {v} is not finite"),
                ));
            }
        }
        Ok(())
    }
}

/// Postures of a point-to-point reference: `posture`, then `moves` draws.
pub fn point_postures(rf: &ReferenceSection, arm: &SerialArm) -> Vec<[f64; NJ]> {
    let mut rng = crate::data::rng_for(rf.seed, crate::data::stream::POINT_TO_POINT);
    let mut out = vec![rf.posture.0];
    for _ in 0..rf.moves {
        out.push(std::array::from_fn(|j| {
            let (lo, hi) = (arm.joints[j].lower + 0.05, arm.joints[j].upper - 0.05);
            let c = rf.posture.0[j];
            let s = rf.spread.0[j];
            let v = if s > 0.0 { rng.random_range(c - s..=c + s) } else { c };
            v.clamp(lo.min(hi), hi.max(lo))
        }));
    }
    out
}

/// Builds the reference of `[reference]` at the controller rate.
pub fn build(rf: &ReferenceSection, control_rate_hz: f64, plant: &mut Plant) -> Result<Sampled, ReferenceError> {
    build_within(rf, control_rate_hz, plant, None)
}

/// [`build`]; an end-effector path stops as soon as it moves faster than
/// `bounds` (a drawn reference that would be rejected for it).
pub fn build_within(
    rf: &ReferenceSection,
    control_rate_hz: f64,
    plant: &mut Plant,
    bounds: Option<&Bounds>,
) -> Result<Sampled, ReferenceError> {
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
        "point_to_point" => point_to_point(&point_postures(rf, &arm), rf.move_s, rf.rest_s, dt, plant)?,
        _ => figure8_path_within(&figure8_of(rf, plant)?, plant, dt, None, bounds)?,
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
        shape: if rf.kind == "circle" { PathShape::Circle } else { PathShape::Figure8 },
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

/// Minimum-jerk blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives in τ.
fn min_jerk(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let (t2, t3) = (t * t, t * t * t);
    (
        10.0 * t3 - 15.0 * t3 * t + 6.0 * t3 * t2,
        30.0 * t2 - 60.0 * t3 + 30.0 * t3 * t,
        60.0 * t - 180.0 * t2 + 120.0 * t3,
    )
}

/// Point-to-point movement: a rest of `rest_s` at each posture, then a
/// minimum-jerk move of `move_s` to the next (q, qd, qdd exact; zero velocity
/// and acceleration at every rest), sampled every `dt`; ends with a rest.
pub fn point_to_point(
    postures: &[[f64; NJ]],
    move_s: f64,
    rest_s: f64,
    dt: f64,
    plant: &mut Plant,
) -> Result<Sampled, PlantError> {
    let mut s = Sampled { dt, ..Default::default() };
    if postures.is_empty() {
        return Ok(s);
    }
    let seg = move_s + rest_s;
    let total = rest_s + seg * (postures.len() - 1) as f64;
    let n = (total / dt).round() as usize + 1;
    let (mut p, mut jac) = ([0.0; 3], [0.0; 3 * NJ]);
    for k in 0..n {
        let t = k as f64 * dt;
        // segment i moves from posture i to i + 1 after the rest at posture i
        let i = (((t - rest_s).max(0.0)) / seg).floor() as usize;
        let (q, qd, qdd) = if i + 1 >= postures.len() {
            (*postures.last().expect("non-empty"), [0.0; NJ], [0.0; NJ])
        } else {
            let local = t - rest_s - i as f64 * seg;
            let (a, b) = (postures[i], postures[i + 1]);
            let (sv, ds, dds) = min_jerk(local / move_s);
            let on = local < move_s;
            (
                std::array::from_fn(|j| if on { a[j] + (b[j] - a[j]) * sv } else { b[j] }),
                std::array::from_fn(|j| if on { (b[j] - a[j]) * ds / move_s } else { 0.0 }),
                std::array::from_fn(|j| if on { (b[j] - a[j]) * dds / (move_s * move_s) } else { 0.0 }),
            )
        };
        plant.fk_jacobian(&q, &mut p, &mut jac)?;
        s.q.push(q);
        s.qd.push(qd);
        s.qdd.push(qdd);
        s.ee.push(p);
    }
    Ok(s)
}
