//! `rigid_body_identified`: the practitioner's model-based baseline — the
//! rigid body's inertial parameters identified by linear least squares on the
//! training rows (Atkeson, An & Hollerbach 1986), with per-joint friction
//! ([`crate::control::friction`]), starting from the (erroneous) nominal
//! description; its settings are picked on validation and its parameters
//! kept physical by [`crate::control::identify`].
//!
//! Inverse dynamics is linear in the ten inertial parameters of every link,
//! φ_i = (m, m·c_x, m·c_y, m·c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz) with the
//! inertia about the link's origin in its frame, and in the armature a_j:
//!
//! ```text
//! u_j = Y_j(q, qd, qdd) φ + a_j qdd_j + τ_f,j(qd_j)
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
//! (friction and offset priors: 0). Depends on `sim` (the arm) and `data`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::control::friction::FrictionTerms;
use crate::data::{Dataset, NJ};
use crate::sim::arm::SerialArm;

/// Inertial parameters per link.
pub const NPL: usize = 10;
/// Inertial parameters of the arm.
pub const NPHI: usize = NPL * NJ;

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

    /// The rigid body's torque Y φ for parameters `phi`, by the same
    /// recursion with each link's spatial force contracted with its φ_i
    /// before the backward pass (Newton–Euler: O(n) instead of the
    /// regressor's O(n²·10)); equal to the regressor's Y φ up to rounding.
    pub fn inverse(&self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], phi: &[f64]) -> [f64; NJ] {
        debug_assert_eq!(phi.len(), NPHI);
        let m = self.forward(q, qd, qdd);
        let mut out = [0.0; NJ];
        // the wrench (n, f) the links beyond i exert, in link i's frame
        let (mut n, mut f) = (Vector3::zeros(), Vector3::zeros());
        for i in (0..NJ).rev() {
            let a = Self::link_force_map(&m.w[i], &m.v[i], &m.alpha[i], &m.a[i]);
            let ph = &phi[i * NPL..(i + 1) * NPL];
            let own = |r: usize| a[r].iter().zip(ph).map(|(x, p)| x * p).sum::<f64>();
            let ni = n + Vector3::new(own(0), own(1), own(2));
            let fi = f + Vector3::new(own(3), own(4), own(5));
            out[i] = self.axis[i].dot(&ni);
            if i > 0 {
                // n_p = Eᵀ n + p × (Eᵀ f), f_p = Eᵀ f
                let et = m.e[i].transpose();
                f = et * fi;
                n = et * ni + self.origin_pos[i].cross(&f);
            }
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

/// Where `rigid_body_identified`'s parameters came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IdentifiedSource {
    /// Least squares on every parameter.
    LeastSquares,
    /// The description's inertial parameters and armature with the friction
    /// identified over it (the least-squares fit scored worse on validation).
    DescriptionWithFriction,
}

/// The identified model.
#[derive(Clone, Debug, Serialize)]
pub struct IdentifiedModel {
    #[serde(skip)]
    kin: Kinematics,
    /// Where the parameters came from.
    pub source: IdentifiedSource,
    /// Identified mass per link, kg (the first of each link's parameters).
    pub mass: [f64; NJ],
    /// The nominal description's mass per link, kg.
    pub nominal_mass: [f64; NJ],
    /// Armature per joint, kg m².
    pub armature: [f64; NJ],
    /// Friction per joint.
    #[serde(flatten)]
    pub friction: FrictionTerms,
    /// Rows the fit used.
    pub rows: usize,
    /// Training-row torque nMSE, % (mean over joints).
    pub train_nmse: f64,
    /// Each link's smallest pseudo-inertia eigenvalue over its largest
    /// (negative: no rigid body has these parameters).
    pub link_consistency: [f64; NJ],
    #[serde(skip)]
    phi: Vec<f64>,
}

impl IdentifiedModel {
    /// A model of link parameters `phi` (70), `armature` and `friction` on
    /// the kinematics of `nominal`.
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        nominal: &SerialArm,
        gravity: [f64; 3],
        source: IdentifiedSource,
        phi: &[f64],
        armature: [f64; NJ],
        friction: FrictionTerms,
        rows: usize,
        train_nmse: f64,
    ) -> IdentifiedModel {
        let phi0 = link_parameters(nominal);
        IdentifiedModel {
            kin: Kinematics::new(nominal, gravity),
            source,
            mass: std::array::from_fn(|i| phi[i * NPL]),
            nominal_mass: std::array::from_fn(|i| phi0[i * NPL]),
            armature,
            friction,
            rows,
            train_nmse,
            link_consistency: std::array::from_fn(|i| {
                crate::control::physical::consistency(&phi[i * NPL..(i + 1) * NPL])
            }),
            phi: phi.to_vec(),
        }
    }

    /// The feedforward for (q, qd, qdd): the rigid body by
    /// [`Kinematics::inverse`], the armature and the friction.
    pub fn torque(&self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &mut [f64; NJ]) {
        let rb = self.kin.inverse(q, qd, qdd, &self.phi);
        for j in 0..NJ {
            tau[j] = rb[j] + self.armature[j] * qdd[j] + self.friction.torque(j, qd[j]);
        }
    }

    /// [`IdentifiedModel::torque`] through the regressor, Y φ summed in
    /// parameter order: what the residual models' targets are computed with
    /// (their fits are cached under them), equal to `torque` up to rounding.
    fn torque_by_regressor(&self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &mut [f64; NJ]) {
        let mut y = [0.0; NJ * NPHI];
        self.kin.regressor(q, qd, qdd, &mut y);
        for j in 0..NJ {
            let yr = &y[j * NPHI..(j + 1) * NPHI];
            let mut t: f64 = yr.iter().zip(&self.phi).map(|(a, b)| a * b).sum();
            t += self.armature[j] * qdd[j];
            t += self.friction.torque(j, qd[j]);
            tau[j] = t;
        }
    }

    /// Predictions for `rows` of `ds` (n × 7), through the regressor.
    pub fn predict_rows(&self, ds: &Dataset, rows: &[usize]) -> Vec<f64> {
        let mut out = Vec::with_capacity(rows.len() * NJ);
        let mut tau = [0.0; NJ];
        for &i in rows {
            let (q, qd, qdd) = ds.state(i);
            self.torque_by_regressor(&q, &qd, &qdd, &mut tau);
            out.extend_from_slice(&tau);
        }
        out
    }
}
