//! Model-based feedforward an engineer would use before a learned model: the
//! nominal rigid-body model plus per-joint friction identified by linear
//! least squares on the training rows (`rigid_body_friction`).
//!
//! Per joint j, the part of the command the rigid-body model misses,
//! r = u − τ_RB(q, qd, qdd), is regressed on the friction model of
//! [`crate::control::friction`] (viscous, Coulomb with the smoothing ε a
//! user picks, optionally the Stribeck excess and an offset). In `harness
//! run` the form, Stribeck velocity and ridge are picked on the validation
//! episodes and the coefficients kept non-negative
//! ([`crate::control::identify`]); [`FrictionCompensation::identify`] is the
//! plain fit of one form (minimum-norm least squares, SVD, relative
//! tolerance 1e-9). The feedforward is then τ_RB(q_d, qd_d, qdd_d) + that
//! regression. What the plant has that this model does not: sticking at
//! rest, the actuator's deadzone, velocity derating, position ripple and
//! lag. The full identification of the inertial parameters with the same
//! friction model is [`crate::control::identified`]. Depends on `sim` (the
//! nominal model) and `data`.

use nalgebra::{SMatrix, SVector};
use serde::Serialize;

use crate::control::friction::{FrictionForm, FrictionTerms};
use crate::data::{Dataset, NJ};
use crate::sim::plant::Plant;

/// Regressors per joint.
const NP: usize = 3;

/// Identified friction compensation, per joint.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FrictionCompensation {
    /// The friction terms.
    #[serde(flatten)]
    pub terms: FrictionTerms,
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
    /// Least squares on `rows` of `ds` (training rows only) with one fixed
    /// form: viscous, Coulomb and an offset, unconstrained; `harness run`
    /// picks the form and keeps it physical ([`crate::control::identify`]).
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
            terms: FrictionTerms::none(FrictionForm::ViscousCoulombOffset, smoothing_velocity, 0.1),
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
            out.terms.viscous[j] = p[0];
            out.terms.coulomb[j] = p[1];
            out.terms.offset[j] = p[2];
        }
        Ok(out)
    }

    /// Adds the compensation for desired velocity `qd` to the rigid-body torque `tau` (in place).
    #[inline]
    pub fn add_to(&self, qd: &[f64; NJ], tau: &mut [f64; NJ]) {
        for j in 0..NJ {
            tau[j] += self.terms.torque(j, qd[j]);
        }
    }
}
