//! `rigid_body_identified`: the practitioner's model-based baseline — the
//! rigid body's inertial parameters identified by linear least squares on the
//! training rows (Atkeson, An & Hollerbach 1986), with per-joint viscous and
//! Coulomb friction and an offset, starting from the (erroneous) nominal
//! description.
//!
//! Inverse dynamics is linear in the ten inertial parameters of every link,
//! φ_i = (m, m·c_x, m·c_y, m·c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz) with the
//! inertia about the link's origin in its frame, and in the armature a_j:
//!
//! ```text
//! u_j = Y_j(q, qd, qdd) φ + a_j qdd_j + b_j qd_j + F_c,j tanh(qd_j/ε) + c_j
//! ```
//!
//! Y comes from the Newton–Euler recursion in spatial vectors (Featherstone's
//! notation): each link's spatial force f_i = I_i a_i + v_i ×* I_i v_i is
//! linear in φ_i (a 6×10 matrix of its velocity and acceleration), and the
//! backward pass carries those matrices to the joints. Not every parameter
//! is identifiable (only base-parameter combinations are); the problem is
//! made well posed by a ridge towards the nominal description, scaled by each
//! column's own energy:
//!
//! ```text
//! θ = argmin ‖A θ − u‖² + λ Σ_k (AᵀA)_kk (θ_k − θ_nominal,k)²
//! ```
//!
//! so directions the data do not excite keep the nominal values
//! (friction and offset priors: 0). Solved by Cholesky. Depends on `sim`
//! (the arm) and `data`.

use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::control::baselines::features;
use crate::data::{Dataset, NJ};
use crate::sim::arm::SerialArm;

/// Inertial parameters per link.
pub const NPL: usize = 10;
/// Inertial parameters of the arm.
pub const NPHI: usize = NPL * NJ;
/// Unknowns: inertial parameters, armature, friction (b, F_c, c) per joint.
pub const NTHETA: usize = NPHI + NJ + 3 * NJ;

/// The arm's kinematics as the recursion needs them.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// Rotation of each joint's frame at q = 0 in its parent's frame.
    origin_rot: [Matrix3<f64>; NJ],
    /// Joint origin in the parent's frame, m.
    origin_pos: [Vector3<f64>; NJ],
    /// Joint axis in the link's frame (unit).
    axis: [Vector3<f64>; NJ],
    /// Gravity in the base frame, m/s².
    gravity: Vector3<f64>,
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// L(w) with L(w)·(I_xx, I_xy, I_xz, I_yy, I_yz, I_zz) = I·w.
fn inertia_map(w: &Vector3<f64>) -> nalgebra::SMatrix<f64, 3, 6> {
    nalgebra::SMatrix::<f64, 3, 6>::from_row_slice(&[
        w.x, w.y, w.z, 0.0, 0.0, 0.0, //
        0.0, w.x, 0.0, w.y, w.z, 0.0, //
        0.0, 0.0, w.x, 0.0, w.y, w.z,
    ])
}

/// Per-link motion of one sample, in link coordinates: rotation from the
/// parent (E), angular and linear velocity and spatial acceleration.
struct Motion {
    e: [Matrix3<f64>; NJ],
    w: [Vector3<f64>; NJ],
    v: [Vector3<f64>; NJ],
    alpha: [Vector3<f64>; NJ],
    a: [Vector3<f64>; NJ],
}

impl Kinematics {
    pub fn new(arm: &SerialArm, gravity: [f64; 3]) -> Kinematics {
        Kinematics {
            origin_rot: std::array::from_fn(|i| {
                let r = arm.joints[i].origin.rpy;
                *UnitQuaternion::from_euler_angles(r[0], r[1], r[2]).to_rotation_matrix().matrix()
            }),
            origin_pos: std::array::from_fn(|i| Vector3::from(arm.joints[i].origin.xyz)),
            axis: std::array::from_fn(|i| Vector3::from(arm.joints[i].axis).normalize()),
            gravity: Vector3::from(gravity),
        }
    }

    fn forward(&self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ]) -> Motion {
        let z = Vector3::zeros();
        let mut m = Motion { e: [Matrix3::identity(); NJ], w: [z; NJ], v: [z; NJ], alpha: [z; NJ], a: [z; NJ] };
        // the base: at rest, accelerating against gravity
        let (mut w, mut v, mut al, mut a) = (z, z, z, -self.gravity);
        for i in 0..NJ {
            let rj = *nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(self.axis[i]), q[i]).matrix();
            let e = (self.origin_rot[i] * rj).transpose();
            let p = self.origin_pos[i];
            let s = self.axis[i];
            let wi = e * w + s * qd[i];
            let vi = e * (v + w.cross(&p));
            let ali = e * al + s * qdd[i] + wi.cross(&(s * qd[i]));
            let ai = e * (a - p.cross(&al)) + vi.cross(&(s * qd[i]));
            m.e[i] = e;
            (m.w[i], m.v[i], m.alpha[i], m.a[i]) = (wi, vi, ali, ai);
            (w, v, al, a) = (wi, vi, ali, ai);
        }
        m
    }

    /// The 6×10 map from a link's parameters to its spatial force (rows: n, f).
    fn link_force_map(w: &Vector3<f64>, v: &Vector3<f64>, al: &Vector3<f64>, a: &Vector3<f64>) -> [[f64; NPL]; 6] {
        let (sw, sv, sal, sa) = (skew(w), skew(v), skew(al), skew(a));
        let li = inertia_map(al) + sw * inertia_map(w);
        let lh = -sa - sw * sv + sv * sw;
        let fm = a + w.cross(v);
        let fh = sal + sw * sw;
        let mut out = [[0.0; NPL]; 6];
        for r in 0..3 {
            for c in 0..3 {
                out[r][1 + c] = lh[(r, c)];
                out[3 + r][1 + c] = fh[(r, c)];
            }
            for c in 0..6 {
                out[r][4 + c] = li[(r, c)];
            }
            out[3 + r][0] = fm[r];
        }
        out
    }

    /// The regressor Y (7 × 70, row-major) of one sample: τ_RB = Y φ.
    pub fn regressor(&self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], y: &mut [f64]) {
        debug_assert_eq!(y.len(), NJ * NPHI);
        y.iter_mut().for_each(|v| *v = 0.0);
        let m = self.forward(q, qd, qdd);
        // backward: F (6 × 70) of the subtree at link i, carried to the parent's frame
        let mut f = [[0.0; NPHI]; 6];
        for i in (0..NJ).rev() {
            let a = Self::link_force_map(&m.w[i], &m.v[i], &m.alpha[i], &m.a[i]);
            for (r, row) in a.iter().enumerate() {
                f[r][i * NPL..(i + 1) * NPL].copy_from_slice(row);
            }
            let s = self.axis[i];
            for c in i * NPL..NPHI {
                y[i * NPHI + c] = s.x * f[0][c] + s.y * f[1][c] + s.z * f[2][c];
            }
            if i > 0 {
                // n_p = Eᵀ n + p × (Eᵀ f), f_p = Eᵀ f
                let et = m.e[i].transpose();
                let p = self.origin_pos[i];
                for c in i * NPL..NPHI {
                    let n = et * Vector3::new(f[0][c], f[1][c], f[2][c]);
                    let fl = et * Vector3::new(f[3][c], f[4][c], f[5][c]);
                    let n = n + p.cross(&fl);
                    for r in 0..3 {
                        f[r][c] = n[r];
                        f[3 + r][c] = fl[r];
                    }
                }
            }
        }
    }
}

/// The ten parameters of each link of `arm` (about the link's origin).
pub fn link_parameters(arm: &SerialArm) -> [f64; NPHI] {
    let mut phi = [0.0; NPHI];
    for (i, l) in arm.links.iter().enumerate() {
        let c = Vector3::from(l.com.xyz);
        let [xx, yy, zz, xy, xz, yz] = l.body_frame_inertia();
        let ic = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
        let io = ic + l.mass * (Matrix3::identity() * c.dot(&c) - c * c.transpose());
        phi[i * NPL..(i + 1) * NPL].copy_from_slice(&[
            l.mass,
            l.mass * c.x,
            l.mass * c.y,
            l.mass * c.z,
            io[(0, 0)],
            io[(0, 1)],
            io[(0, 2)],
            io[(1, 1)],
            io[(1, 2)],
            io[(2, 2)],
        ]);
    }
    phi
}

/// The identified model.
#[derive(Clone, Debug, Serialize)]
pub struct IdentifiedModel {
    #[serde(skip)]
    kin: Kinematics,
    /// Identified mass per link, kg (the first of each link's parameters).
    pub mass: [f64; NJ],
    /// The nominal description's mass per link, kg.
    pub nominal_mass: [f64; NJ],
    /// Armature per joint, kg m².
    pub armature: [f64; NJ],
    /// Viscous coefficient b, N m s/rad.
    pub viscous: [f64; NJ],
    /// Coulomb level F_c, N m.
    pub coulomb: [f64; NJ],
    /// Offset c, N m.
    pub offset: [f64; NJ],
    /// Smoothing velocity ε of the Coulomb term, rad/s.
    pub smoothing_velocity: f64,
    /// The ridge λ.
    pub ridge: f64,
    /// Rows the fit used.
    pub rows: usize,
    /// Training-row torque nMSE, % (mean over joints).
    pub train_nmse: f64,
    #[serde(skip)]
    theta: Vec<f64>,
}

/// Errors of the identification.
#[derive(Debug, thiserror::Error)]
pub enum IdentifiedError {
    #[error("inertial identification needs at least {0} training rows, got {1}")]
    TooFewRows(usize, usize),
    #[error("inertial identification: the normal equations are not positive definite (non-finite data?)")]
    NotDefinite,
}

impl IdentifiedModel {
    /// Least squares on `rows` of `ds`, from the nominal description `nominal`
    /// (its armature `armature`), with gravity `gravity`.
    pub fn identify(
        nominal: &SerialArm,
        armature: &[f64; NJ],
        gravity: [f64; 3],
        ds: &Dataset,
        rows: &[usize],
        smoothing_velocity: f64,
        ridge: f64,
    ) -> Result<IdentifiedModel, IdentifiedError> {
        let min_rows = NTHETA.div_ceil(NJ);
        if rows.len() < min_rows {
            return Err(IdentifiedError::TooFewRows(min_rows, rows.len()));
        }
        let kin = Kinematics::new(nominal, gravity);
        let phi0 = link_parameters(nominal);
        let mut prior = vec![0.0; NTHETA];
        prior[..NPHI].copy_from_slice(&phi0);
        prior[NPHI..NPHI + NJ].copy_from_slice(armature);
        let mut ata = DMatrix::<f64>::zeros(NTHETA, NTHETA);
        let mut atb = DVector::<f64>::zeros(NTHETA);
        let mut y = vec![0.0; NJ * NPHI];
        let mut row = vec![0.0; NTHETA];
        let mut nz: Vec<usize> = Vec::with_capacity(NTHETA);
        for &i in rows {
            let (q, qd, qdd) = ds.state(i);
            kin.regressor(&q, &qd, &qdd, &mut y);
            for j in 0..NJ {
                row.iter_mut().for_each(|v| *v = 0.0);
                row[..NPHI].copy_from_slice(&y[j * NPHI..(j + 1) * NPHI]);
                row[NPHI + j] = qdd[j];
                let fr = features(qd[j], smoothing_velocity);
                row[NPHI + NJ + 3 * j..NPHI + NJ + 3 * j + 3].copy_from_slice(&fr);
                let u = ds.target(i)[j];
                // rank-one update on the non-zero columns only
                nz.clear();
                nz.extend((0..NTHETA).filter(|&c| row[c] != 0.0));
                for &a in &nz {
                    atb[a] += row[a] * u;
                    for &b in &nz {
                        ata[(a, b)] += row[a] * row[b];
                    }
                }
            }
        }
        let dmax = (0..NTHETA).map(|k| ata[(k, k)]).fold(0.0, f64::max).max(1e-300);
        let mut lhs = ata.clone();
        let mut rhs = atb.clone();
        for k in 0..NTHETA {
            let d = ata[(k, k)].max(1e-12 * dmax);
            lhs[(k, k)] += ridge * d;
            rhs[k] += ridge * d * prior[k];
        }
        // scale to unit diagonal for a well-conditioned Cholesky
        let s: Vec<f64> = (0..NTHETA).map(|k| 1.0 / lhs[(k, k)].sqrt()).collect();
        let scaled = DMatrix::from_fn(NTHETA, NTHETA, |a, b| lhs[(a, b)] * s[a] * s[b]);
        let chol = scaled.cholesky().ok_or(IdentifiedError::NotDefinite)?;
        let z = chol.solve(&DVector::from_fn(NTHETA, |k, _| rhs[k] * s[k]));
        let theta: Vec<f64> = (0..NTHETA).map(|k| z[k] * s[k]).collect();
        if theta.iter().any(|v| !v.is_finite()) {
            return Err(IdentifiedError::NotDefinite);
        }
        let mut m = IdentifiedModel {
            kin,
            mass: std::array::from_fn(|i| theta[i * NPL]),
            nominal_mass: std::array::from_fn(|i| phi0[i * NPL]),
            armature: std::array::from_fn(|j| theta[NPHI + j]),
            viscous: std::array::from_fn(|j| theta[NPHI + NJ + 3 * j]),
            coulomb: std::array::from_fn(|j| theta[NPHI + NJ + 3 * j + 1]),
            offset: std::array::from_fn(|j| theta[NPHI + NJ + 3 * j + 2]),
            smoothing_velocity,
            ridge,
            rows: rows.len(),
            train_nmse: 0.0,
            theta,
        };
        let pred = m.predict_rows(ds, rows);
        let truth: Vec<f64> = rows.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
        let var = crate::data::metrics::variance_per_joint(&truth);
        m.train_nmse = crate::data::metrics::mean(&crate::data::metrics::nmse_percent(&pred, &truth, &var));
        Ok(m)
    }

    /// The feedforward for (q, qd, qdd).
    pub fn torque(&self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &mut [f64; NJ]) {
        let mut y = [0.0; NJ * NPHI];
        self.kin.regressor(q, qd, qdd, &mut y);
        for j in 0..NJ {
            let yr = &y[j * NPHI..(j + 1) * NPHI];
            let mut t: f64 = yr.iter().zip(&self.theta[..NPHI]).map(|(a, b)| a * b).sum();
            t += self.armature[j] * qdd[j];
            let fr = features(qd[j], self.smoothing_velocity);
            t += self.viscous[j] * fr[0] + self.coulomb[j] * fr[1] + self.offset[j] * fr[2];
            tau[j] = t;
        }
    }

    /// Predictions for `rows` of `ds` (n × 7).
    pub fn predict_rows(&self, ds: &Dataset, rows: &[usize]) -> Vec<f64> {
        let mut out = Vec::with_capacity(rows.len() * NJ);
        let mut tau = [0.0; NJ];
        for &i in rows {
            let (q, qd, qdd) = ds.state(i);
            self.torque(&q, &qd, &qdd, &mut tau);
            out.extend_from_slice(&tau);
        }
        out
    }
}

/// The command-to-response delay identified on training rows: the preview
/// whose realigned rows the identified model explains best.
#[derive(Clone, Debug, Serialize)]
pub struct DelayFit {
    /// The identified delay, s.
    pub delay_s: f64,
    /// (candidate s, training-row nMSE % of the identified model), the curve it was picked from.
    pub curve: Vec<(f64, f64)>,
    /// Rows each candidate's fit used.
    pub rows: usize,
}

/// Step of the delay search, s.
pub const DELAY_STEP_S: f64 = 2e-3;
/// Candidates of the delay search, in steps: 0 to 40 ms.
pub const DELAY_STEPS: std::ops::RangeInclusive<u32> = 0..=20;

/// Picks the delay (see [`DelayFit`]) on the training episodes `train` of `ds`
/// (rows every `dt` s), fitting `rigid_body_identified` on at most
/// `max_rows` of each realignment.
#[allow(clippy::too_many_arguments)]
pub fn identify_delay(
    nominal: &SerialArm,
    armature: &[f64; NJ],
    gravity: [f64; 3],
    ds: &Dataset,
    train: &[usize],
    dt: f64,
    smoothing_velocity: f64,
    ridge: f64,
    max_rows: usize,
) -> Result<DelayFit, IdentifiedError> {
    let sub = ds.subset(train);
    let mut curve = Vec::new();
    let mut rows = 0;
    for c in DELAY_STEPS {
        let s = DELAY_STEP_S * c as f64;
        let aligned = crate::data::align(&sub, s, dt);
        let stride = aligned.len().div_ceil(max_rows.max(1)).max(1);
        let idx: Vec<usize> = (0..aligned.len()).step_by(stride).collect();
        rows = idx.len();
        let m = IdentifiedModel::identify(nominal, armature, gravity, &aligned, &idx, smoothing_velocity, ridge)?;
        curve.push((s, m.train_nmse));
    }
    let best = curve.iter().copied().fold((0.0, f64::INFINITY), |b, c| if c.1 < b.1 { c } else { b });
    Ok(DelayFit { delay_s: best.0, curve, rows })
}
