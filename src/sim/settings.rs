//! Building blocks every stage's settings type uses: the per-joint value of a
//! scenario file and the range checks that name the offending key. The
//! scenario module maps a [`SettingsError`] to the key's line in the file.
//! Depends on nothing in the crate but the joint count.

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;

use crate::sim::arm::NJ;

/// A settings value out of range: the dotted key and what was expected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("`{key}`: {msg}")]
pub struct SettingsError {
    /// Dotted key in the scenario file, e.g. `friction.viscous`.
    pub key: String,
    pub msg: String,
}

/// The result of a settings check.
pub type Checked = Result<(), SettingsError>;

/// An error for `key`.
pub fn invalid(key: &str, msg: impl Into<String>) -> SettingsError {
    SettingsError { key: key.to_string(), msg: msg.into() }
}

/// `v` is finite and in [lo, hi].
pub fn range(key: &str, v: f64, lo: f64, hi: f64) -> Checked {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(invalid(key, format!("expected a value in [{lo}, {hi}], got {v}")))
    }
}

/// `v` is finite and > 0.
pub fn positive(key: &str, v: f64) -> Checked {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("expected a positive number, got {v}")))
    }
}

/// Every joint's value is finite and in [lo, hi].
pub fn joints(key: &str, v: &PerJoint, lo: f64, hi: f64) -> Checked {
    for (i, &x) in v.0.iter().enumerate() {
        if !(x.is_finite() && x >= lo && x <= hi) {
            return Err(invalid(
                key,
                format!("joint {} (index {i}): expected a value in [{lo}, {hi}], got {x}", i + 1),
            ));
        }
    }
    Ok(())
}

/// A control rate whose period is a whole number of simulation steps.
pub fn whole_steps(key: &str, rate_hz: f64, timestep: f64) -> Checked {
    positive(key, rate_hz)?;
    let sub = 1.0 / (rate_hz * timestep);
    if (sub - sub.round()).abs() > 1e-6 || sub.round() < 1.0 {
        return Err(invalid(
            key,
            format!(
                "the control period must be a whole number of simulation steps (robot.timestep = {timestep} s), got {sub} steps"
            ),
        ));
    }
    Ok(())
}

/// Simulation steps per control period (checked by [`whole_steps`]).
pub fn steps_per_period(rate_hz: f64, timestep: f64) -> usize {
    (1.0 / (rate_hz * timestep)).round() as usize
}

/// serde default for `enabled` switches.
pub(crate) fn yes() -> bool {
    true
}

/// A per-joint value: one number for all joints, or an array of exactly 7
/// (written as the array).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PerJoint(pub [f64; NJ]);

impl PerJoint {
    pub const fn all(v: f64) -> PerJoint {
        PerJoint([v; NJ])
    }
}

impl<'de> Deserialize<'de> for PerJoint {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = PerJoint;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "a number or an array of {NJ} numbers")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<PerJoint, E> {
                Ok(PerJoint::all(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<PerJoint, E> {
                Ok(PerJoint::all(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<PerJoint, E> {
                Ok(PerJoint::all(v as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<PerJoint, A::Error> {
                let mut out = [0.0; NJ];
                let mut n = 0;
                while let Some(v) = seq.next_element::<f64>()? {
                    if n < NJ {
                        out[n] = v;
                    }
                    n += 1;
                }
                if n != NJ {
                    return Err(de::Error::invalid_length(n, &self));
                }
                Ok(PerJoint(out))
            }
        }
        d.deserialize_any(V)
    }
}
