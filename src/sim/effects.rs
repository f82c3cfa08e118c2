//! What the rigid-body model does not know: joint friction and the actuator.
//!
//! Per joint j, with commanded torque u, position q and velocity qd:
//!
//! ```text
//! friction     τ_f(qd) = b·qd + (F_c + (F_s − F_c)·exp(−(qd/v_s)²))·tanh(qd/ε)     (model = "smooth")
//!              τ_f(qd) = b·qd + (F_c + (F_s − F_c)·exp(−(qd/v_s)²))·sign(qd)    (model = "stick_slip", |qd| ≥ v_0)
//!              stuck   |qd| < v_0 and the torque that holds it is ≤ F_s: held at rest (see `Plant::step`)
//! deadzone     z(u)    = sign(u)·max(|u| − d, 0)
//! lag          T·ṗ     = z − p                            (first order, time constant T; p = z when off)
//! derating     g(qd)   = 1 − c·min(|qd|/v_max, 1)          (c: torque lost at the URDF velocity limit)
//! ripple       r(q)    = 1 + a·sin(2π·k·q + φ)
//! saturation   s(x)    = clamp(x, −τ_max, τ_max)
//! applied      τ_a     = s(g(qd)·r(q)·p)
//! on the joint τ_a − τ_f(qd)
//! ```
//!
//! The lag models a hydraulic actuator's pressure dynamics between the valve
//! command and the joint torque; it sits after the valve's deadzone. Each part
//! can be switched off (it then is the identity, or zero for friction). The
//! static map p → τ_a is inverted exactly for |τ_a| < τ_max
//! ([`Nonlinearity::invert_gain`]); beyond it the command is clamped and the
//! joint reported as saturated.

use serde::Deserialize;

use crate::sim::arm::{SerialArm, NJ};
use crate::sim::settings::{joints, range, yes, Checked, PerJoint};

/// `[friction]`: joint friction τ_f(qd), subtracted from the actuator torque.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Viscous coefficient b, N m s/rad.
    pub viscous: PerJoint,
    /// Coulomb level F_c, N m.
    pub coulomb: PerJoint,
    /// Static (breakaway) level F_s, N m.
    pub stribeck: PerJoint,
    /// Stribeck velocity v_s, rad/s.
    pub stribeck_velocity: PerJoint,
    /// Smoothing velocity ε of tanh(qd/ε), rad/s (model = "smooth").
    pub smoothing_velocity: f64,
    /// "smooth" (tanh, never sticks) or "stick_slip" (dry friction that holds
    /// a joint at rest below the breakaway level F_s).
    pub model: String,
    /// stick_slip: below this speed a joint can stick, rad/s.
    pub stick_velocity: f64,
}

impl Default for FrictionSection {
    fn default() -> Self {
        FrictionSection {
            enabled: true,
            viscous: PerJoint([1.0, 1.0, 0.6, 0.6, 0.12, 0.12, 0.12]),
            coulomb: PerJoint([2.0, 2.0, 1.2, 1.2, 0.25, 0.25, 0.25]),
            stribeck: PerJoint([3.0, 3.0, 1.8, 1.8, 0.40, 0.40, 0.40]),
            stribeck_velocity: PerJoint::all(0.15),
            smoothing_velocity: 0.05,
            model: "smooth".into(),
            stick_velocity: 1e-3,
        }
    }
}

/// `[actuator.deadzone]`
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeadzoneSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Half-width d of the deadzone, N m.
    pub width: PerJoint,
}
impl Default for DeadzoneSection {
    fn default() -> Self {
        DeadzoneSection { enabled: true, width: PerJoint([1.0, 1.0, 0.6, 0.6, 0.10, 0.10, 0.10]) }
    }
}

/// `[actuator.derating]`
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeratingSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Torque lost at the URDF velocity limit, fraction (0..0.9).
    pub fraction: PerJoint,
}
impl Default for DeratingSection {
    fn default() -> Self {
        DeratingSection { enabled: true, fraction: PerJoint::all(0.3) }
    }
}

/// `[actuator.ripple]`
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RippleSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Relative amplitude a of the ripple (0..0.5).
    pub amplitude: PerJoint,
    /// Spatial frequency k of the ripple, cycles per rad.
    pub cycles_per_rad: PerJoint,
    /// Phase φ, rad.
    pub phase: PerJoint,
}
impl Default for RippleSection {
    fn default() -> Self {
        RippleSection {
            enabled: true,
            amplitude: PerJoint::all(0.08),
            cycles_per_rad: PerJoint::all(1.0),
            phase: PerJoint([0.0, 0.9, 1.8, 2.7, 3.6, 4.5, 5.4]),
        }
    }
}

/// `[actuator.saturation]`
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaturationSection {
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Torque limit, N m (default: the URDF effort limits).
    pub limit: Option<PerJoint>,
}
impl Default for SaturationSection {
    fn default() -> Self {
        SaturationSection { enabled: true, limit: None }
    }
}

/// `[actuator.lag]`: first-order actuator dynamics T·ṗ = z − p.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LagSection {
    /// On in harness's defaults (`src/scenario/defaults.toml`); this section's own value is off.
    pub enabled: bool,
    /// Time constant T per joint, s.
    pub time_constant: PerJoint,
}
impl Default for LagSection {
    fn default() -> Self {
        LagSection { enabled: false, time_constant: PerJoint::all(0.01) }
    }
}

/// `[actuator.torque_sensor]`: the joint-torque sensor (strain gauge or load
/// cell) between the actuator's output and the link.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueSensorSection {
    /// "actuator_output" (default): the sensor reads the torque the actuator
    /// applies, τ_a, and the joint's friction acts downstream of it, so the
    /// reading holds the friction the movement overcomes (τ_a = rigid body +
    /// friction), as a load cell on a hydraulic actuator's rod does.
    /// "link": it sits after the friction (τ_a − τ_f, the rigid body's
    /// torque alone), as the output-side sensor of a geared torque-controlled
    /// arm whose friction is in the gearbox.
    pub site: String,
}
impl Default for TorqueSensorSection {
    fn default() -> Self {
        TorqueSensorSection { site: "actuator_output".into() }
    }
}

/// `[actuator.torque_loop]`: an inner joint-torque loop. The command is then
/// a joint-torque set-point τ*, tracked with the torque sensor by a PI loop
/// at the simulation rate (v = K_p e + K_i ∫e, e = τ* − τ_s, K_i = ω_c,
/// K_p = ω_c·T with T the lag's time constant, so the loop cancels the lag's
/// pole and the set-point is followed like a first-order system of
/// bandwidth ω_c = 2π·bandwidth_hz); v passes through every actuator effect.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueLoopSection {
    /// Off by default: the command drives the actuator directly.
    pub enabled: bool,
    /// Closed-loop bandwidth, Hz.
    pub bandwidth_hz: f64,
}
impl Default for TorqueLoopSection {
    fn default() -> Self {
        TorqueLoopSection { enabled: false, bandwidth_hz: 30.0 }
    }
}

/// `[actuator]`: the map from commanded torque u to applied torque.
#[derive(Clone, Debug, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorSection {
    pub deadzone: DeadzoneSection,
    pub lag: LagSection,
    pub derating: DeratingSection,
    pub ripple: RippleSection,
    pub saturation: SaturationSection,
    pub torque_sensor: TorqueSensorSection,
    pub torque_loop: TorqueLoopSection,
}

impl FrictionSection {
    /// Range checks, keys under `friction.`.
    pub fn check(&self) -> Checked {
        joints("friction.viscous", &self.viscous, 0.0, 1e3)?;
        joints("friction.coulomb", &self.coulomb, 0.0, 1e3)?;
        joints("friction.stribeck", &self.stribeck, 0.0, 1e3)?;
        joints("friction.stribeck_velocity", &self.stribeck_velocity, 1e-4, 100.0)?;
        range("friction.smoothing_velocity", self.smoothing_velocity, 1e-4, 10.0)?;
        if !matches!(self.model.as_str(), "smooth" | "stick_slip") {
            return Err(crate::sim::settings::invalid(
                "friction.model",
                format!("expected smooth or stick_slip, got '{}'", self.model),
            ));
        }
        range("friction.stick_velocity", self.stick_velocity, 1e-6, 1.0)
    }
}

impl ActuatorSection {
    /// Range checks, keys under `actuator.`.
    pub fn check(&self) -> Checked {
        joints("actuator.deadzone.width", &self.deadzone.width, 0.0, 1e3)?;
        joints("actuator.lag.time_constant", &self.lag.time_constant, 1e-4, 10.0)?;
        joints("actuator.derating.fraction", &self.derating.fraction, 0.0, 0.9)?;
        joints("actuator.ripple.amplitude", &self.ripple.amplitude, 0.0, 0.5)?;
        joints("actuator.ripple.cycles_per_rad", &self.ripple.cycles_per_rad, 0.0, 100.0)?;
        joints("actuator.ripple.phase", &self.ripple.phase, -1e3, 1e3)?;
        if let Some(l) = &self.saturation.limit {
            joints("actuator.saturation.limit", l, 1e-6, 1e6)?;
        }
        if !matches!(self.torque_sensor.site.as_str(), "actuator_output" | "link") {
            return Err(crate::sim::settings::invalid(
                "actuator.torque_sensor.site",
                format!("expected actuator_output or link, got '{}'", self.torque_sensor.site),
            ));
        }
        range("actuator.torque_loop.bandwidth_hz", self.torque_loop.bandwidth_hz, 0.1, 1e4)
    }

    /// The torque loop against the simulation step: ω_c·dt ≤ 0.25 keeps the
    /// discrete loop (with its one-step sensor delay) well damped.
    pub fn check_timestep(&self, timestep: f64) -> Checked {
        let l = &self.torque_loop;
        let max = 0.25 / (std::f64::consts::TAU * timestep);
        if l.enabled && l.bandwidth_hz > max {
            return Err(crate::sim::settings::invalid(
                "actuator.torque_loop.bandwidth_hz",
                format!(
                    "expected at most {max:.1} Hz at robot.timestep = {timestep} s (ω_c·dt ≤ 0.25), got {}",
                    l.bandwidth_hz
                ),
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Friction {
    pub viscous: [f64; NJ],
    pub coulomb: [f64; NJ],
    pub stribeck: [f64; NJ],
    pub stribeck_velocity: [f64; NJ],
    pub smoothing_velocity: f64,
    /// Some(v_0): stick-slip dry friction (sign instead of tanh above v_0,
    /// the plant holds joints below it); None: smooth.
    pub stick_velocity: Option<f64>,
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
    /// Actuator lag time constants, s.
    pub lag: Option<[f64; NJ]>,
    /// The torque sensor reads after the friction (`link`) instead of the actuator's output.
    pub sensor_after_friction: bool,
    /// The inner torque loop's bandwidth ω_c, rad/s (None: no torque loop).
    pub torque_loop: Option<f64>,
}

impl Nonlinearity {
    /// Everything off: the plant is the rigid body.
    pub fn none() -> Nonlinearity {
        Nonlinearity {
            friction: None,
            deadzone: None,
            derating: None,
            ripple: None,
            saturation: None,
            lag: None,
            sensor_after_friction: false,
            torque_loop: None,
        }
    }

    /// The model a scenario's `[friction]` and `[actuator]` describe for `arm`.
    pub fn from_settings(f: &FrictionSection, a: &ActuatorSection, arm: &SerialArm) -> Nonlinearity {
        Nonlinearity {
            friction: f.enabled.then_some(Friction {
                viscous: f.viscous.0,
                coulomb: f.coulomb.0,
                stribeck: f.stribeck.0,
                stribeck_velocity: f.stribeck_velocity.0,
                smoothing_velocity: f.smoothing_velocity,
                stick_velocity: (f.model == "stick_slip").then_some(f.stick_velocity),
            }),
            deadzone: a.deadzone.enabled.then_some(a.deadzone.width.0),
            derating: a.derating.enabled.then(|| (a.derating.fraction.0, arm.velocity_limit())),
            ripple: a.ripple.enabled.then_some(Ripple {
                amplitude: a.ripple.amplitude.0,
                cycles_per_rad: a.ripple.cycles_per_rad.0,
                phase: a.ripple.phase.0,
            }),
            saturation: a.saturation.enabled.then(|| a.saturation.limit.map(|l| l.0).unwrap_or_else(|| arm.effort())),
            lag: a.lag.enabled.then_some(a.lag.time_constant.0),
            sensor_after_friction: a.torque_sensor.site == "link",
            torque_loop: a.torque_loop.enabled.then_some(std::f64::consts::TAU * a.torque_loop.bandwidth_hz),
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
                match f.stick_velocity {
                    None => f.viscous[j] * qd + level * (qd / f.smoothing_velocity).tanh(),
                    // near rest the plant decides between sticking and breaking away
                    Some(v0) if qd.abs() < v0 => 0.0,
                    Some(_) => f.viscous[j] * qd + level * qd.signum(),
                }
            }
        }
    }

    /// The friction torque a desired movement must overcome: [`Nonlinearity::friction`],
    /// except that with stick-slip friction the oracle blends linearly through
    /// the window |qd| < v_0, F_s·qd/v_0 (the discontinuity of the dry friction
    /// cannot be inverted exactly from a reference: a desired and an actual
    /// velocity that cross zero one tick apart would get a 2·F_s kick).
    #[inline]
    pub fn friction_to_move(&self, j: usize, qd: f64, _qdd: f64) -> f64 {
        match self.stiction() {
            Some((v0, fs)) if qd.abs() < v0 => fs[j] * qd / v0,
            _ => self.friction(j, qd),
        }
    }

    /// Stick-slip friction: (stick velocity v_0, breakaway levels F_s) when on.
    pub fn stiction(&self) -> Option<(f64, [f64; NJ])> {
        let f = self.friction.as_ref()?;
        f.stick_velocity.map(|v| (v, f.stribeck))
    }

    /// Gain g(qd)·r(q) between the lag output and the applied torque.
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

    /// The valve's deadzone z(u).
    #[inline]
    pub fn deadzone(&self, j: usize, u: f64) -> f64 {
        match &self.deadzone {
            Some(d) => u.signum() * (u.abs() - d[j]).max(0.0),
            None => u,
        }
    }

    /// Applied torque of joint j for the lag output p, and whether it saturated.
    #[inline]
    pub fn apply(&self, j: usize, p: f64, q: f64, qd: f64) -> (f64, bool) {
        let t = self.gain(j, q, qd) * p;
        match &self.saturation {
            Some(m) if t.abs() > m[j] => (t.clamp(-m[j], m[j]), true),
            _ => (t, false),
        }
    }

    /// Applied torque τ_a of joint j for command u with the lag settled (static map), N m.
    #[inline]
    pub fn actuate(&self, j: usize, u: f64, q: f64, qd: f64) -> f64 {
        self.apply(j, self.deadzone(j, u), q, qd).0
    }

    /// The lag output p that makes joint j apply torque `tau`, and whether
    /// `tau` had to be clamped to the saturation limit.
    #[inline]
    pub fn invert_gain(&self, j: usize, tau: f64, q: f64, qd: f64) -> (f64, bool) {
        let (t, saturated) = match &self.saturation {
            Some(m) if tau.abs() >= m[j] => (tau.clamp(-m[j], m[j]), true),
            _ => (tau, false),
        };
        (t / self.gain(j, q, qd), saturated)
    }

    /// The command u whose deadzone output is z.
    #[inline]
    pub fn invert_deadzone(&self, j: usize, z: f64) -> f64 {
        match &self.deadzone {
            Some(d) if z != 0.0 => z + d[j] * z.signum(),
            _ => z,
        }
    }

    /// The command u that makes joint j apply torque `tau` with the lag
    /// settled, and whether `tau` had to be clamped to the saturation limit.
    #[inline]
    pub fn invert(&self, j: usize, tau: f64, q: f64, qd: f64) -> (f64, bool) {
        let (p, saturated) = self.invert_gain(j, tau, q, qd);
        (self.invert_deadzone(j, p), saturated)
    }
}
