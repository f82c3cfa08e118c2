//! `[nominal.error]`: the nominal rigid-body model a real robot's user has —
//! a description (URDF, CAD export) whose inertial parameters are off, and
//! which lacks bodies the real arm carries (cable bundles, bolts, a tool
//! adapter). Drawn anew for every seed, around the true values:
//!
//! ```text
//! nominal mass of link i      m̂_i  = m_i · clamp(1 + σ_m n, 0.3, 3)
//! nominal centre of mass      ĉ_i  = c_i + σ_c n₃                 (each axis, m)
//! nominal rotational inertia  Î_i  = clamp(1 + σ_I n, 0.3, 3) · R(σ_R n₃) I_i R(σ_R n₃)ᵀ
//!                                    (principal axes turned by small angles: always a physical inertia)
//! nominal armature            â_j  = a_j · clamp(1 + σ_a n, 0, 3)
//! unmodelled body on link i   a point mass u_i · U(0.5, 1.5) kg at the link's centre of mass
//!                             + U(−r, r) on each axis: in the true plant, not in the description
//! ```
//!
//! with n standard normal draws (ChaCha8 seeded by the seed and a stream of
//! its own). The oracle is built from the true plant and stays exact; every
//! other controller and every residual target uses the nominal model.
//! Depends only on the arm description.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

pub use crate::sim::arm::UnmodelledBody;
use crate::sim::arm::{SerialArm, NJ};
use crate::sim::settings::{joints, range, Checked, PerJoint};

/// `[nominal.error]`: how far the description is from the true arm.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NominalErrorSection {
    /// On in harness's defaults (`src/scenario/defaults.toml`); off, the
    /// nominal model is the URDF (times `[nominal]` scales).
    pub enabled: bool,
    /// One factor on every level below (σ's and unmodelled masses): the
    /// error level a sweep varies; 0 = an exact description [-].
    pub scale: f64,
    /// Relative standard deviation of each link's mass, σ_m [-].
    pub mass: f64,
    /// Standard deviation of each centre-of-mass coordinate, σ_c [m].
    pub com: f64,
    /// Relative standard deviation of each link's rotational inertia, σ_I [-].
    pub inertia: f64,
    /// Standard deviation of the turn of each link's principal axes, σ_R [rad].
    pub inertia_axes: f64,
    /// Relative standard deviation of each joint's armature, σ_a [-].
    pub armature: f64,
    /// Mean mass of the body on each link the description lacks, u_i [kg].
    pub unmodelled_mass: PerJoint,
    /// Half-width of its offset from the link's centre of mass, r [m].
    pub unmodelled_offset: f64,
}

impl Default for NominalErrorSection {
    fn default() -> Self {
        NominalErrorSection {
            enabled: false,
            scale: 1.0,
            mass: 0.1,
            com: 0.01,
            inertia: 0.2,
            inertia_axes: 0.1,
            armature: 0.2,
            unmodelled_mass: PerJoint::all(0.0),
            unmodelled_offset: 0.05,
        }
    }
}

impl NominalErrorSection {
    /// Range checks, keys under `nominal.error.`.
    pub fn check(&self) -> Checked {
        range("nominal.error.scale", self.scale, 0.0, 10.0)?;
        range("nominal.error.mass", self.mass, 0.0, 1.0)?;
        range("nominal.error.com", self.com, 0.0, 0.5)?;
        range("nominal.error.inertia", self.inertia, 0.0, 1.0)?;
        range("nominal.error.inertia_axes", self.inertia_axes, 0.0, 1.0)?;
        range("nominal.error.armature", self.armature, 0.0, 1.0)?;
        joints("nominal.error.unmodelled_mass", &self.unmodelled_mass, 0.0, 100.0)?;
        range("nominal.error.unmodelled_offset", self.unmodelled_offset, 0.0, 1.0)
    }

    /// The error of one seed (None when off).
    pub fn draw(&self, arm: &SerialArm, seed: u64) -> Option<NominalError> {
        if !self.enabled {
            return None;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6e6f_6d69_6e61_6c00);
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let mut e = NominalError::default();
        // the same normal draws at every scale: a sweep over the level moves one error, not a new one
        let k = self.scale;
        let (sm, sc, si, sr, sa) =
            (k * self.mass, k * self.com, k * self.inertia, k * self.inertia_axes, k * self.armature);
        for i in 0..NJ {
            e.mass[i] = (1.0 + sm * n()).clamp(0.3, 3.0);
            e.com[i] = [sc * n(), sc * n(), sc * n()];
            e.inertia[i] = (1.0 + si * n()).clamp(0.3, 3.0);
            e.inertia_axes[i] = [sr * n(), sr * n(), sr * n()];
            e.armature[i] = (1.0 + sa * n()).clamp(0.0, 3.0);
        }
        for i in 0..NJ {
            let u = k * self.unmodelled_mass.0[i];
            if u <= 0.0 {
                continue;
            }
            let r = self.unmodelled_offset;
            let mass = u * rng.random_range(0.5..1.5);
            let c = arm.links[i].com.xyz;
            let mut off = || if r > 0.0 { rng.random_range(-r..r) } else { 0.0 };
            let at = [c[0] + off(), c[1] + off(), c[2] + off()];
            e.unmodelled.push(UnmodelledBody { link: i, mass, at });
        }
        Some(e)
    }
}

/// One seed's drawn error: factors and offsets applied to the true values.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct NominalError {
    /// Nominal ÷ true mass per link.
    pub mass: [f64; NJ],
    /// Nominal − true centre of mass per link, m (link frame).
    pub com: [[f64; 3]; NJ],
    /// Scale of the rotational inertia per link.
    pub inertia: [f64; NJ],
    /// Roll-pitch-yaw turn of the principal axes per link, rad.
    pub inertia_axes: [[f64; 3]; NJ],
    /// Nominal ÷ true armature per joint.
    pub armature: [f64; NJ],
    /// Bodies of the true arm the description lacks.
    pub unmodelled: Vec<UnmodelledBody>,
}

impl NominalError {
    /// The description with this error: links with the erroneous parameters.
    pub fn apply(&self, arm: &SerialArm) -> SerialArm {
        let mut a = arm.clone();
        for (i, l) in a.links.iter_mut().enumerate() {
            l.mass *= self.mass[i];
            for (x, d) in l.com.xyz.iter_mut().zip(&self.com[i]) {
                *x += d;
            }
            for v in l.inertia.iter_mut() {
                *v *= self.inertia[i];
            }
            // turning the frame the inertia is given in turns its principal axes
            let r0 = nalgebra::UnitQuaternion::from_euler_angles(l.com.rpy[0], l.com.rpy[1], l.com.rpy[2]);
            let [dr, dp, dy] = self.inertia_axes[i];
            let r = nalgebra::UnitQuaternion::from_euler_angles(dr, dp, dy) * r0;
            let (roll, pitch, yaw) = r.euler_angles();
            l.com.rpy = [roll, pitch, yaw];
        }
        a
    }

    /// The armature of the description for the true `armature`.
    pub fn apply_armature(&self, armature: &[f64; NJ]) -> [f64; NJ] {
        std::array::from_fn(|j| armature[j] * self.armature[j])
    }
}
