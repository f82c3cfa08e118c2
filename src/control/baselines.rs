//! Model-based feedforward an engineer would use before a learned model: the
//! nominal rigid-body model plus per-joint friction and deadzone compensation
//! identified by linear least squares on the training rows.
//!
//! Per joint j, the part of the command the rigid-body model misses,
//! r = u − τ_RB(q, qd, qdd), is regressed on
//!
//! ```text
//! r ≈ b·qd + F_c·tanh(qd/ε) + d·tanh(τ_RB/δ_j) + c
//! ```
//!
//! (viscous b, Coulomb F_c with the smoothing ε a user picks, deadzone
//! half-width d — the deadzone adds d·sign(τ) to the needed command — and an
//! offset c). δ_j is 5 % of the standard deviation of τ_RB on the training rows.
//! Solved as minimum-norm least squares (SVD, relative tolerance 1e-9).
//! The feedforward is then τ_RB(q_d, qd_d, qdd_d) + that regression.
//! Depends on `sim` (the nominal model) and `data`.

use nalgebra::{SMatrix, SVector};
use serde::Serialize;

use crate::data::{Dataset, NJ};
use crate::sim::plant::Plant;

/// Regressors per joint.
const NP: usize = 4;

/// Identified friction and deadzone compensation, per joint.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FrictionCompensation {
    /// Viscous coefficient b, N m s/rad.
    pub viscous: [f64; NJ],
    /// Coulomb level F_c, N m.
    pub coulomb: [f64; NJ],
    /// Deadzone half-width d, N m.
    pub deadzone: [f64; NJ],
    /// Offset c, N m.
    pub offset: [f64; NJ],
    /// Smoothing velocity ε of the Coulomb term, rad/s.
    pub smoothing_velocity: f64,
    /// Smoothing torque δ_j of the deadzone term, N m.
    pub deadzone_smoothing: [f64; NJ],
    /// Rows the fit used.
    pub rows: usize,
}

fn features(qd: f64, tau_rb: f64, eps: f64, delta: f64) -> [f64; NP] {
    [qd, (qd / eps).tanh(), (tau_rb / delta).tanh(), 1.0]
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
            let x = ds.input(i);
            let q: [f64; NJ] = std::array::from_fn(|j| x[j]);
            let qd: [f64; NJ] = std::array::from_fn(|j| x[NJ + j]);
            let qdd: [f64; NJ] = std::array::from_fn(|j| x[2 * NJ + j]);
            plant.rigid_body_inverse(&q, &qd, &qdd, &mut tau_rb[k]);
        }
        let mut out = FrictionCompensation {
            viscous: [0.0; NJ],
            coulomb: [0.0; NJ],
            deadzone: [0.0; NJ],
            offset: [0.0; NJ],
            smoothing_velocity,
            deadzone_smoothing: [0.0; NJ],
            rows: rows.len(),
        };
        for j in 0..NJ {
            let n = rows.len() as f64;
            let mean = tau_rb.iter().map(|t| t[j]).sum::<f64>() / n;
            let var = tau_rb.iter().map(|t| (t[j] - mean).powi(2)).sum::<f64>() / n;
            let delta = (0.05 * var.sqrt()).max(1e-6);
            out.deadzone_smoothing[j] = delta;
            // normal equations, with columns scaled to unit RMS for conditioning
            let mut ata = SMatrix::<f64, NP, NP>::zeros();
            let mut atb = SVector::<f64, NP>::zeros();
            for (k, &i) in rows.iter().enumerate() {
                let f =
                    SVector::<f64, NP>::from(features(ds.input(i)[NJ + j], tau_rb[k][j], smoothing_velocity, delta));
                let r = ds.target(i)[j] - tau_rb[k][j];
                ata += f * f.transpose();
                atb += f * r;
            }
            let scale = SVector::<f64, NP>::from_fn(|c, _| ata[(c, c)].sqrt().max(1e-300));
            let s_inv = SMatrix::<f64, NP, NP>::from_diagonal(&scale.map(|v| 1.0 / v));
            let a = s_inv * ata * s_inv;
            // minimum-norm least squares: a regressor that does not vary on these
            // rows (e.g. the deadzone sign of a joint whose torque never changes
            // sign) shares its weight with the offset instead of failing
            let svd = a.svd(true, true);
            let tol = 1e-9 * svd.singular_values.max();
            let p = s_inv * svd.solve(&(s_inv * atb), tol).map_err(|_| IdentifyError::Singular(j + 1))?;
            if p.iter().any(|v| !v.is_finite()) {
                return Err(IdentifyError::Singular(j + 1));
            }
            out.viscous[j] = p[0];
            out.coulomb[j] = p[1];
            out.deadzone[j] = p[2];
            out.offset[j] = p[3];
        }
        Ok(out)
    }

    /// Adds the compensation for desired velocity `qd` to the rigid-body torque `tau` (in place).
    #[inline]
    pub fn add_to(&self, qd: &[f64; NJ], tau: &mut [f64; NJ]) {
        for j in 0..NJ {
            let f = features(qd[j], tau[j], self.smoothing_velocity, self.deadzone_smoothing[j]);
            tau[j] += self.viscous[j] * f[0] + self.coulomb[j] * f[1] + self.deadzone[j] * f[2] + self.offset[j] * f[3];
        }
    }
}
