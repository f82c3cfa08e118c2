//! Model-based feedforward an engineer would use before a learned model: the
//! nominal rigid-body model plus per-joint friction identified by linear
//! least squares on the training rows (`rigid_body_friction`).
//!
//! Per joint j, the part of the command the rigid-body model misses,
//! r = u − τ_RB(q, qd, qdd), is regressed on the textbook friction model
//!
//! ```text
//! r ≈ b·qd + F_c·tanh(qd/ε) + c
//! ```
//!
//! (viscous b, Coulomb F_c with the smoothing ε a user picks, offset c).
//! Solved as minimum-norm least squares (SVD, relative tolerance 1e-9).
//! The feedforward is then τ_RB(q_d, qd_d, qdd_d) + that regression. What the
//! plant has that this model does not: the Stribeck hump and sticking at rest,
//! the actuator's deadzone, velocity derating, position ripple and lag. The
//! full identification of the inertial parameters with the same friction
//! model is [`crate::control::identified`]. Depends on `sim` (the nominal
//! model) and `data`.

use nalgebra::{SMatrix, SVector};
use serde::Serialize;

use crate::data::{Dataset, NJ};
use crate::sim::plant::Plant;

/// Regressors per joint.
const NP: usize = 3;

/// Identified friction compensation, per joint.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FrictionCompensation {
    /// Viscous coefficient b, N m s/rad.
    pub viscous: [f64; NJ],
    /// Coulomb level F_c, N m.
    pub coulomb: [f64; NJ],
    /// Offset c, N m.
    pub offset: [f64; NJ],
    /// Smoothing velocity ε of the Coulomb term, rad/s.
    pub smoothing_velocity: f64,
    /// Rows the fit used.
    pub rows: usize,
}

/// The friction regressors of one joint: qd, tanh(qd/ε), 1.
#[inline]
pub fn features(qd: f64, eps: f64) -> [f64; NP] {
    [qd, (qd / eps).tanh(), 1.0]
}

/// Errors of the identification.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error("friction identification needs at least {NP} training rows, got {0}")]
    TooFewRows(usize),
    #[error(
        "friction identification of joint {0}: the regressors are linearly dependent on these rows (no movement?)"
    )]
    Singular(usize),
}

impl FrictionCompensation {
    /// Least squares on `rows` of `ds` (training rows only).
    pub fn identify(
        plant: &mut Plant,
        ds: &Dataset,
        rows: &[usize],
        smoothing_velocity: f64,
    ) -> Result<FrictionCompensation, IdentifyError> {
        if rows.len() < NP {
            return Err(IdentifyError::TooFewRows(rows.len()));
        }
        let mut tau_rb = vec![[0.0; NJ]; rows.len()];
        for (k, &i) in rows.iter().enumerate() {
            let (q, qd, qdd) = ds.state(i);
            plant.rigid_body_inverse(&q, &qd, &qdd, &mut tau_rb[k]);
        }
        let mut out = FrictionCompensation {
            viscous: [0.0; NJ],
            coulomb: [0.0; NJ],
            offset: [0.0; NJ],
            smoothing_velocity,
            rows: rows.len(),
        };
        for j in 0..NJ {
            // normal equations, with columns scaled to unit RMS for conditioning
            let mut ata = SMatrix::<f64, NP, NP>::zeros();
            let mut atb = SVector::<f64, NP>::zeros();
            for (k, &i) in rows.iter().enumerate() {
                let f = SVector::<f64, NP>::from(features(ds.input(i)[NJ + j], smoothing_velocity));
                let r = ds.target(i)[j] - tau_rb[k][j];
                ata += f * f.transpose();
                atb += f * r;
            }
            let scale = SVector::<f64, NP>::from_fn(|c, _| ata[(c, c)].sqrt().max(1e-300));
            let s_inv = SMatrix::<f64, NP, NP>::from_diagonal(&scale.map(|v| 1.0 / v));
            let a = s_inv * ata * s_inv;
            // minimum-norm least squares: a regressor that does not vary on these
            // rows (a joint that never reverses) shares its weight with the
            // offset instead of failing
            let svd = a.svd(true, true);
            let tol = 1e-9 * svd.singular_values.max();
            let p = s_inv * svd.solve(&(s_inv * atb), tol).map_err(|_| IdentifyError::Singular(j + 1))?;
            if p.iter().any(|v| !v.is_finite()) {
                return Err(IdentifyError::Singular(j + 1));
            }
            out.viscous[j] = p[0];
            out.coulomb[j] = p[1];
            out.offset[j] = p[2];
        }
        Ok(out)
    }

    /// Adds the compensation for desired velocity `qd` to the rigid-body torque `tau` (in place).
    #[inline]
    pub fn add_to(&self, qd: &[f64; NJ], tau: &mut [f64; NJ]) {
        for j in 0..NJ {
            let f = features(qd[j], self.smoothing_velocity);
            tau[j] += self.viscous[j] * f[0] + self.coulomb[j] * f[1] + self.offset[j] * f[2];
        }
    }
}
