//! The oracle controller's feedforward: the exact inverse of the true plant,
//! built from what the plant exposes — the true rigid body's inverse dynamics
//! ([`Plant::true_inverse`], with the payload) and its friction and actuator
//! model ([`Plant::nonlinearity`]: friction to move, gain and saturation,
//! deadzone, lag). The lower bound every other controller is measured against;
//! only this controller knows the true plant.

use crate::sim::arm::NJ;
use crate::sim::plant::Plant;

/// The lag output p each joint needs for the desired (q, qd, qdd) on the
/// true plant (rigid body with payload, friction, gain, saturation), and
/// whether the torque had to be clamped.
fn lag_output(plant: &mut Plant, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ]) -> ([f64; NJ], [bool; NJ]) {
    let mut tau = [0.0; NJ];
    plant.true_inverse(q, qd, qdd, &mut tau);
    let nl = plant.nonlinearity();
    let mut p = [0.0; NJ];
    let mut sat = [false; NJ];
    for j in 0..NJ {
        let (v, s) = nl.invert_gain(j, tau[j] + nl.friction_to_move(j, qd[j], qdd[j]), q[j], qd[j]);
        p[j] = v;
        sat[j] = s;
    }
    (p, sat)
}

/// The oracle with the actuator lag settled: the exact command for a
/// desired (q, qd, qdd) held still in time. Returns the saturated joints.
pub fn inverse(plant: &mut Plant, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], u: &mut [f64; NJ]) -> [bool; NJ] {
    let (p, sat) = lag_output(plant, q, qd, qdd);
    let nl = plant.nonlinearity();
    for j in 0..NJ {
        u[j] = nl.invert_deadzone(j, p[j]);
    }
    sat
}

/// The oracle along a reference: the command held for one control period
/// `dt` that moves the actuator from the lag output the previous desired
/// state `prev` needed to the one the desired state `now` needs — the
/// exact discrete inverse of the lag (the plant updates the lag, then
/// applies its output), z = p_prev + (p_now − p_prev)/(1 − exp(−dt/T)),
/// which tends to the continuous u = p + T·ṗ; then the deadzone inverted.
/// Without a lag (or with `prev` = `now`) it is [`inverse`] of `now`.
pub fn command(
    plant: &mut Plant,
    prev: (&[f64; NJ], &[f64; NJ], &[f64; NJ]),
    now: (&[f64; NJ], &[f64; NJ], &[f64; NJ]),
    dt: f64,
    u: &mut [f64; NJ],
) -> [bool; NJ] {
    let (p, sat) = lag_output(plant, now.0, now.1, now.2);
    let z = match plant.nonlinearity().lag {
        None => p,
        Some(t) => {
            let (pp, _) = lag_output(plant, prev.0, prev.1, prev.2);
            std::array::from_fn(|j| pp[j] + (p[j] - pp[j]) / (1.0 - (-dt / t[j]).exp()))
        }
    };
    let nl = plant.nonlinearity();
    for j in 0..NJ {
        u[j] = nl.invert_deadzone(j, z[j]);
    }
    sat
}
