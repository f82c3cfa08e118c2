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
/// whether the torque had to be clamped. With `[actuator.torque_loop]` the
/// loop's set-point instead: the torque the sensor must read (friction
/// included unless the sensor sits after it), clamped at saturation.
fn lag_output(plant: &mut Plant, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ]) -> ([f64; NJ], [bool; NJ]) {
    let mut tau = [0.0; NJ];
    plant.true_inverse(q, qd, qdd, &mut tau);
    let nl = plant.nonlinearity();
    let mut p = [0.0; NJ];
    let mut sat = [false; NJ];
    for j in 0..NJ {
        let fr = nl.friction_to_move(j, qd[j], qdd[j]);
        let (v, s) = match nl.torque_loop {
            None => nl.invert_gain(j, tau[j] + fr, q[j], qd[j]),
            Some(_) => {
                let limit = nl.saturation.map_or(f64::INFINITY, |m| m[j]);
                // the applied torque τ + friction stays within the limit
                let t = (tau[j] + fr).clamp(-limit, limit);
                let reading = if nl.sensor_after_friction { t - fr } else { t };
                (reading, (tau[j] + fr).abs() >= limit)
            }
        };
        p[j] = v;
        sat[j] = s;
    }
    (p, sat)
}

/// The command for lag output (or set-point) z: the deadzone inverted, or
/// z itself with a torque loop (the loop works through the deadzone).
fn command_for(plant: &Plant, j: usize, z: f64) -> f64 {
    match plant.nonlinearity().torque_loop {
        Some(_) => z,
        None => plant.nonlinearity().invert_deadzone(j, z),
    }
}

/// The time constants between command and applied torque: the actuator's
/// lag, or with a torque loop its closed-loop response 1/ω_c (a first-order
/// approximation of the discrete loop).
fn response_time(plant: &Plant) -> Option<[f64; NJ]> {
    let nl = plant.nonlinearity();
    match nl.torque_loop {
        Some(wc) => Some([1.0 / wc; NJ]),
        None => nl.lag,
    }
}

/// The oracle with the actuator lag settled: the exact command for a
/// desired (q, qd, qdd) held still in time. Returns the saturated joints.
pub fn inverse(plant: &mut Plant, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], u: &mut [f64; NJ]) -> [bool; NJ] {
    let (p, sat) = lag_output(plant, q, qd, qdd);
    for j in 0..NJ {
        u[j] = command_for(plant, j, p[j]);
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
    let z = match response_time(plant) {
        None => p,
        Some(t) => {
            let (pp, _) = lag_output(plant, prev.0, prev.1, prev.2);
            std::array::from_fn(|j| pp[j] + (p[j] - pp[j]) / (1.0 - (-dt / t[j]).exp()))
        }
    };
    for j in 0..NJ {
        u[j] = command_for(plant, j, z[j]);
    }
    sat
}
