//! What the rigid-body model does not know: joint friction and the actuator.
//!
//! Per joint j, with commanded torque u, position q and velocity qd:
//!
//! ```text
//! friction     τ_f(qd) = b·qd + (F_c + (F_s − F_c)·exp(−(qd/v_s)²))·tanh(qd/ε)
//! deadzone     z(u)    = sign(u)·max(|u| − d, 0)
//! derating     g(qd)   = 1 − c·min(|qd|/v_max, 1)          (c: torque lost at the URDF velocity limit)
//! ripple       r(q)    = 1 + a·sin(2π·k·q + φ)
//! saturation   s(x)    = clamp(x, −τ_max, τ_max)
//! applied      τ_a     = s(g(qd)·r(q)·z(u))
//! on the joint τ_a − τ_f(qd)
//! ```
//!
//! Each part can be switched off (it then is the identity, or zero for friction).
//! The map u → τ_a is inverted exactly for |τ_a| < τ_max ([`Nonlinearity::invert`]);
//! beyond it the command is clamped and the joint reported as saturated.

use crate::sim::arm::{SerialArm, NJ};
use crate::scenario::Scenario;

#[derive(Clone, Debug, PartialEq)]
pub struct Friction {
    pub viscous: [f64; NJ],
    pub coulomb: [f64; NJ],
    pub stribeck: [f64; NJ],
    pub stribeck_velocity: [f64; NJ],
    pub smoothing_velocity: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Ripple {
    pub amplitude: [f64; NJ],
    pub cycles_per_rad: [f64; NJ],
    pub phase: [f64; NJ],
}

/// The full nonlinearity model of the plant. `None` means switched off.
#[derive(Clone, Debug, PartialEq)]
pub struct Nonlinearity {
    pub friction: Option<Friction>,
    pub deadzone: Option<[f64; NJ]>,
    /// (fraction c, velocity limit v_max)
    pub derating: Option<([f64; NJ], [f64; NJ])>,
    pub ripple: Option<Ripple>,
    pub saturation: Option<[f64; NJ]>,
}

impl Nonlinearity {
    /// Everything off: the plant is the rigid body.
    pub fn none() -> Nonlinearity {
        Nonlinearity { friction: None, deadzone: None, derating: None, ripple: None, saturation: None }
    }

    pub fn from_scenario(sc: &Scenario, arm: &SerialArm) -> Nonlinearity {
        let f = &sc.file.friction;
        let a = &sc.file.actuator;
        Nonlinearity {
            friction: f.enabled.then_some(Friction {
                viscous: f.viscous.0,
                coulomb: f.coulomb.0,
                stribeck: f.stribeck.0,
                stribeck_velocity: f.stribeck_velocity.0,
                smoothing_velocity: f.smoothing_velocity,
            }),
            deadzone: a.deadzone.enabled.then_some(a.deadzone.width.0),
            derating: a.derating.enabled.then(|| (a.derating.fraction.0, arm.velocity_limit())),
            ripple: a.ripple.enabled.then_some(Ripple {
                amplitude: a.ripple.amplitude.0,
                cycles_per_rad: a.ripple.cycles_per_rad.0,
                phase: a.ripple.phase.0,
            }),
            saturation: a.saturation.enabled.then(|| a.saturation.limit.map(|l| l.0).unwrap_or_else(|| arm.effort())),
        }
    }

    /// Friction torque τ_f of joint j at velocity qd (opposes motion), N m.
    #[inline]
    pub fn friction(&self, j: usize, qd: f64) -> f64 {
        match &self.friction {
            None => 0.0,
            Some(f) => {
                let vs = f.stribeck_velocity[j];
                let level = f.coulomb[j] + (f.stribeck[j] - f.coulomb[j]) * (-(qd / vs) * (qd / vs)).exp();
                f.viscous[j] * qd + level * (qd / f.smoothing_velocity).tanh()
            }
        }
    }

    /// Gain g(qd)·r(q) between the deadzone output and the applied torque.
    #[inline]
    fn gain(&self, j: usize, q: f64, qd: f64) -> f64 {
        let mut k = 1.0;
        if let Some((c, vmax)) = &self.derating {
            k *= 1.0 - c[j] * (qd.abs() / vmax[j]).min(1.0);
        }
        if let Some(r) = &self.ripple {
            k *= 1.0 + r.amplitude[j] * (std::f64::consts::TAU * r.cycles_per_rad[j] * q + r.phase[j]).sin();
        }
        k
    }

    /// Applied torque τ_a of joint j for command u, N m.
    #[inline]
    pub fn actuate(&self, j: usize, u: f64, q: f64, qd: f64) -> f64 {
        let z = match &self.deadzone {
            Some(d) => u.signum() * (u.abs() - d[j]).max(0.0),
            None => u,
        };
        let t = self.gain(j, q, qd) * z;
        match &self.saturation {
            Some(m) => t.clamp(-m[j], m[j]),
            None => t,
        }
    }

    /// The command u that makes joint j apply torque `tau`, and whether `tau`
    /// had to be clamped to the saturation limit.
    #[inline]
    pub fn invert(&self, j: usize, tau: f64, q: f64, qd: f64) -> (f64, bool) {
        let (t, saturated) = match &self.saturation {
            Some(m) if tau.abs() >= m[j] => (tau.clamp(-m[j], m[j]), true),
            _ => (tau, false),
        };
        let z = t / self.gain(j, q, qd);
        let u = match &self.deadzone {
            Some(d) if z != 0.0 => z + d[j] * z.signum(),
            _ => z,
        };
        (u, saturated)
    }
}
