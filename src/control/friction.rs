//! The friction model the model-based baselines identify, per joint j:
//!
//! ```text
//! τ_f,j(qd) = b_j qd + F_c,j tanh(qd/ε) + F_s,j tanh(qd/ε) exp(−(qd/v_s)²) + c_j
//! ```
//!
//! viscous b ≥ 0, Coulomb F_c ≥ 0, the Stribeck excess F_s ≥ 0 (the
//! breakaway level above F_c, falling off over the Stribeck velocity v_s),
//! and an offset c. Which terms a fit has is its [`FrictionForm`]; ε is the
//! user's smoothing (`[controller] friction_smoothing_velocity`), v_s is
//! picked from `[controller.identification] stribeck_velocity`.
//!
//! The offset's role: a constant torque per joint stands for a bias of the
//! actuator or the torque reading, nothing else. A gravity error of the
//! description is a function of the posture, not a constant: a constant
//! fitted to it matches the training movements' mean posture and is wrong
//! elsewhere (the full identification models gravity through the links'
//! parameters). Whether an offset helps is decided on the validation
//! episodes, like every other choice of the identification.

use serde::{Deserialize, Serialize};

use crate::sim::arm::NJ;

/// Which friction terms an identification fits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionForm {
    /// b qd + F_c tanh(qd/ε).
    ViscousCoulomb,
    /// b qd + F_c tanh(qd/ε) + c.
    ViscousCoulombOffset,
    /// Viscous, Coulomb and the Stribeck excess.
    Stribeck,
    /// Viscous, Coulomb, the Stribeck excess and an offset.
    StribeckOffset,
}

impl FrictionForm {
    /// Every form, in the order of the default grid.
    pub const ALL: [FrictionForm; 4] = [
        FrictionForm::ViscousCoulomb,
        FrictionForm::ViscousCoulombOffset,
        FrictionForm::Stribeck,
        FrictionForm::StribeckOffset,
    ];

    pub fn stribeck(self) -> bool {
        matches!(self, FrictionForm::Stribeck | FrictionForm::StribeckOffset)
    }
    pub fn offset(self) -> bool {
        matches!(self, FrictionForm::ViscousCoulombOffset | FrictionForm::StribeckOffset)
    }
    pub fn name(self) -> &'static str {
        match self {
            FrictionForm::ViscousCoulomb => "viscous_coulomb",
            FrictionForm::ViscousCoulombOffset => "viscous_coulomb_offset",
            FrictionForm::Stribeck => "stribeck",
            FrictionForm::StribeckOffset => "stribeck_offset",
        }
    }
}

/// Identified friction per joint (terms the form lacks are 0).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrictionTerms {
    /// Which terms were fitted.
    pub form: FrictionForm,
    /// Viscous coefficient b, N m s/rad.
    pub viscous: [f64; NJ],
    /// Coulomb level F_c, N m.
    pub coulomb: [f64; NJ],
    /// Stribeck excess F_s (above F_c at rest), N m.
    pub stribeck: [f64; NJ],
    /// Stribeck velocity v_s, rad/s (its terms are 0 unless the form has them).
    pub stribeck_velocity: f64,
    /// Offset c, N m.
    pub offset: [f64; NJ],
    /// Smoothing velocity ε of tanh(qd/ε), rad/s.
    pub smoothing_velocity: f64,
}

impl FrictionTerms {
    /// No friction (every term 0).
    pub fn none(form: FrictionForm, smoothing_velocity: f64, stribeck_velocity: f64) -> FrictionTerms {
        FrictionTerms {
            form,
            viscous: [0.0; NJ],
            coulomb: [0.0; NJ],
            stribeck: [0.0; NJ],
            stribeck_velocity,
            offset: [0.0; NJ],
            smoothing_velocity,
        }
    }

    /// The friction torque of joint `j` at velocity `qd`.
    #[inline]
    pub fn torque(&self, j: usize, qd: f64) -> f64 {
        let t = (qd / self.smoothing_velocity).tanh();
        let mut f = self.viscous[j] * qd + self.coulomb[j] * t + self.offset[j];
        if self.stribeck[j] != 0.0 {
            let x = qd / self.stribeck_velocity;
            f += self.stribeck[j] * t * (-x * x).exp();
        }
        f
    }
}

/// The regressors of one joint's friction block at velocity `qd`, for
/// Stribeck velocities `vs`: qd, tanh(qd/ε), tanh(qd/ε) exp(−(qd/v_s)²) per
/// v_s, then 1 (the offset). `out` has 3 + vs.len() entries.
pub fn block_features(qd: f64, eps: f64, vs: &[f64], out: &mut [f64]) {
    let t = (qd / eps).tanh();
    out[0] = qd;
    out[1] = t;
    for (k, v) in vs.iter().enumerate() {
        let x = qd / v;
        out[2 + k] = t * (-x * x).exp();
    }
    out[2 + vs.len()] = 1.0;
}
