//! `harness calibrate --fit`, the actuator: from a log with the command u
//! and the joint torque τ (docs/logs.md), each joint's deadzone d, lag time
//! constant T, speed derating c and torque ripple (a, φ, k), fitted by
//! replaying the logged commands through the plant's own actuator model
//! (`sim::effects::Nonlinearity`, stepped as `Plant::step` steps it).
//!
//! With the sensor at the actuator's output (`[actuator.torque_sensor] site =
//! "actuator_output"`) τ is the actuator's output alone, whatever the links
//! and the friction do: τ_r = g(qd_r)·r(q_r)·p_r, p the lag's state at row
//! r, driven by z(u) = sign(u)·max(|u| − d, 0) at every simulation step
//! between the rows (the command between two rows interpolated linearly;
//! each segment starts with the lag settled, as a reset plant does). Per
//! joint, the six parameters are fitted by Levenberg–Marquardt on the
//! residuals of τ with analytic derivatives (the lag's carried through its
//! recursion). The ripple's spatial frequency and phase make the problem
//! multimodal: the ripple is first fitted from a grid of starts with d and
//! T held, and the whole fit starts from the best of them.
//!
//! Rows do not enter a joint's fit within [`SETTLE_S`] of a segment's start
//! (the lag's state before the log began is not known) or where the logged
//! torque is within [`SATURATION_SHARE`] of the saturation limit. The
//! uncertainty is the spread over the link fit's block-bootstrap resamples.

use nalgebra::{DMatrix, DVector};

use crate::data::log::Log;
use crate::eval::plant_fit::{Param, MAX_SPREAD};
use crate::sim::arm::NJ;
use crate::sim::effects::Nonlinearity;

/// The parameter groups `--params` names, in the overlay's order.
pub const GROUPS: [&str; NP] = [
    "actuator.deadzone.width",
    "actuator.lag.time_constant",
    "actuator.derating.fraction",
    "actuator.ripple.amplitude",
    "actuator.ripple.phase",
    "actuator.ripple.cycles_per_rad",
];
const NP: usize = 6;
const DZ: usize = 0;
const LAG: usize = 1;
const DER: usize = 2;
const AMP: usize = 3;
const PHASE: usize = 4;
const FREQ: usize = 5;

/// Rows this close to a segment's start do not enter the fit, s.
pub const SETTLE_S: f64 = 0.05;
/// A row whose logged torque reaches this share of the saturation limit does not enter the fit.
pub const SATURATION_SHARE: f64 = 0.99;
/// The bounds each parameter is held in while fitting (the ripple's amplitude
/// may change sign there: a negative one is the positive one half a cycle on).
/// The ripple's frequency stays at or above 0.2 cycles per rad: slower, it is
/// a gain offset across a logged motion of a few rad, not a ripple.
const BOUNDS: [(f64, f64); NP] = [(0.0, 1e3), (1e-4, 10.0), (0.0, 0.9), (-0.5, 0.5), (-1e6, 1e6), (0.2, 100.0)];
/// The size under which a spread is judged against this floor instead, per parameter.
/// (The deadzone's is at least [`DEADZONE_FLOOR`] of the joint's torque spread.)
const FLOOR: [f64; NP] = [0.01, 1e-3, 0.05, 0.01, std::f64::consts::PI, 0.1];
/// A deadzone is judged against at least this share of the joint's logged torque std.
const DEADZONE_FLOOR: f64 = 0.01;
/// The effects whose parameter 0 means "absent": the deadzone, the derating and the ripple's amplitude.
const ABSENT_AT_ZERO: [usize; 3] = [DZ, DER, AMP];
/// The ripple's starts: spatial frequencies (times the scenario's) and phases (plus the scenario's, in quarter cycles).
const FREQ_STARTS: [f64; 5] = [0.5, 0.75, 1.0, 1.5, 2.0];
const PHASE_STARTS: usize = 4;
const MAX_ITER: usize = 200;

/// The actuator part of a log's fit.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ActuatorFit {
    pub params: Vec<Param>,
    /// Rows per joint's fit.
    pub rows_used: [usize; NJ],
    /// The logged torque against the replayed commands, nMSE % per joint:
    /// the scenario's actuator and the fitted one.
    pub nmse_scenario: [f64; NJ],
    pub nmse_fitted: [f64; NJ],
    pub notes: Vec<String>,
}

/// One joint's side of the log.
struct Joint {
    u: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    /// Per row: simulation steps since the previous row and their length (0 steps: a segment starts).
    steps: Vec<(usize, f64)>,
    used: Vec<bool>,
    vmax: f64,
    /// Which parameters the scenario's actuator has (its effect switched on).
    on: [bool; NP],
}

/// The lag's state per row for (d, T), with its derivatives by d and by T.
struct LagPass {
    p: Vec<f64>,
    by_d: Vec<f64>,
    by_t: Vec<f64>,
}

impl Joint {
    fn lag_pass(&self, th: &[f64; NP]) -> LagPass {
        let (d, t) = (th[DZ], th[LAG]);
        let (dz_on, lag_on) = (self.on[DZ], self.on[LAG]);
        let z = |u: f64| if dz_on { u.signum() * (u.abs() - d).max(0.0) } else { u };
        let dz = |u: f64| if dz_on && u.abs() > d { -u.signum() } else { 0.0 };
        let n = self.u.len();
        let mut out = LagPass { p: vec![0.0; n], by_d: vec![0.0; n], by_t: vec![0.0; n] };
        let (mut p, mut pd, mut pt) = (0.0, 0.0, 0.0);
        for r in 0..n {
            let (m, h) = self.steps[r];
            if m == 0 || !lag_on {
                // settled: a segment's start, or no lag
                (p, pd, pt) = (z(self.u[r]), dz(self.u[r]), 0.0);
            } else {
                let e = (-h / t).exp();
                let (a, da) = (1.0 - e, -e * h / (t * t));
                for i in 1..=m {
                    let ui = self.u[r - 1] + (self.u[r] - self.u[r - 1]) * i as f64 / m as f64;
                    let zi = z(ui);
                    pt = (1.0 - a) * pt + (zi - p) * da;
                    pd += a * (dz(ui) - pd);
                    p += a * (zi - p);
                }
            }
            (out.p[r], out.by_d[r], out.by_t[r]) = (p, pd, pt);
        }
        out
    }

    /// Row r's predicted torque and its derivatives by the six parameters.
    fn row(&self, lag: &LagPass, r: usize, th: &[f64; NP]) -> (f64, [f64; NP]) {
        let p = lag.p[r];
        let s = (self.qd[r].abs() / self.vmax).min(1.0);
        let g = if self.on[DER] { 1.0 - th[DER] * s } else { 1.0 };
        let angle = std::f64::consts::TAU * th[FREQ] * self.q[r] + th[PHASE];
        let (sin, cos) = angle.sin_cos();
        let ripple = self.on[AMP];
        let rr = if ripple { 1.0 + th[AMP] * sin } else { 1.0 };
        let gr = g * rr;
        let j = [
            gr * lag.by_d[r],
            gr * lag.by_t[r],
            -s * rr * p,
            g * sin * p,
            g * th[AMP] * cos * p,
            g * th[AMP] * cos * std::f64::consts::TAU * self.q[r] * p,
        ];
        (gr * p, j)
    }

    /// Weighted SSE of the residuals at `th`.
    fn sse(&self, lag: &LagPass, th: &[f64; NP], w: &[f64]) -> f64 {
        (0..self.u.len()).filter(|&r| w[r] > 0.0).map(|r| w[r] * (self.tau[r] - self.row(lag, r, th).0).powi(2)).sum()
    }

    /// Levenberg–Marquardt from `th0` over the `free` parameters, rows weighted by `w`.
    fn lm(&self, th0: &[f64; NP], free: &[bool; NP], w: &[f64]) -> ([f64; NP], f64) {
        let idx: Vec<usize> = (0..NP).filter(|&k| free[k]).collect();
        let moves_lag = free[DZ] || free[LAG];
        let mut th = *th0;
        let mut lag = self.lag_pass(&th);
        let mut sse = self.sse(&lag, &th, w);
        if idx.is_empty() {
            return (th, sse);
        }
        let mut lambda = 1e-3;
        for _ in 0..MAX_ITER {
            let nf = idx.len();
            let (mut jtj, mut jtr) = (DMatrix::<f64>::zeros(nf, nf), DVector::<f64>::zeros(nf));
            for r in (0..self.u.len()).filter(|&r| w[r] > 0.0) {
                let (pred, jac) = self.row(&lag, r, &th);
                let res = self.tau[r] - pred;
                for (a, &ka) in idx.iter().enumerate() {
                    jtr[a] += w[r] * jac[ka] * res;
                    for (b, &kb) in idx.iter().enumerate().skip(a) {
                        jtj[(a, b)] += w[r] * jac[ka] * jac[kb];
                    }
                }
            }
            for a in 0..nf {
                for b in 0..a {
                    jtj[(a, b)] = jtj[(b, a)];
                }
            }
            let mut improved = false;
            while lambda < 1e12 {
                let mut m = jtj.clone();
                for a in 0..nf {
                    m[(a, a)] += lambda * jtj[(a, a)].max(1e-300) + 1e-300;
                }
                let Some(step) = m.cholesky().map(|c| c.solve(&jtr)) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut next = th;
                for (a, &k) in idx.iter().enumerate() {
                    next[k] = (th[k] + step[a]).clamp(BOUNDS[k].0, BOUNDS[k].1);
                }
                let next_lag = moves_lag.then(|| self.lag_pass(&next));
                let s = self.sse(next_lag.as_ref().unwrap_or(&lag), &next, w);
                if s < sse {
                    let gain = (sse - s) / sse.max(1e-300);
                    if let Some(l) = next_lag {
                        lag = l;
                    }
                    (th, sse) = (next, s);
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = gain > 1e-12;
                    break;
                }
                lambda *= 4.0;
            }
            if !improved {
                break;
            }
        }
        (th, sse)
    }

    /// The fit from the scenario's values: the ripple from a grid of starts with
    /// the deadzone and lag held, then every free parameter from the best.
    fn fit(&self, th0: &[f64; NP], free: &[bool; NP], w: &[f64]) -> [f64; NP] {
        let mut start = *th0;
        if free[PHASE] || free[FREQ] {
            let gain_free: [bool; NP] = std::array::from_fn(|k| free[k] && k >= DER);
            let mut best = (f64::INFINITY, start);
            for f in FREQ_STARTS {
                for i in 0..PHASE_STARTS {
                    let mut s = *th0;
                    if free[FREQ] {
                        s[FREQ] = th0[FREQ] * f;
                    }
                    if free[PHASE] {
                        s[PHASE] = th0[PHASE] + i as f64 * std::f64::consts::FRAC_PI_2;
                    }
                    let (t, sse) = self.lm(&s, &gain_free, w);
                    if sse < best.0 {
                        best = (sse, t);
                    }
                }
            }
            start = best.1;
        }
        normalise(self.lm(&start, free, w).0, th0)
    }

    /// The std of the logged torque over the rows used, N m.
    fn tau_std(&self) -> f64 {
        let rows: Vec<f64> = (0..self.u.len()).filter(|&r| self.used[r]).map(|r| self.tau[r]).collect();
        let m = rows.iter().sum::<f64>() / rows.len().max(1) as f64;
        (rows.iter().map(|t| (t - m).powi(2)).sum::<f64>() / rows.len().max(1) as f64).sqrt()
    }

    /// nMSE % of the logged torque against the replay at `th`, over the rows used.
    fn nmse(&self, th: &[f64; NP]) -> f64 {
        let lag = self.lag_pass(th);
        let rows: Vec<usize> = (0..self.u.len()).filter(|&r| self.used[r]).collect();
        let m = rows.iter().map(|&r| self.tau[r]).sum::<f64>() / rows.len().max(1) as f64;
        let var = rows.iter().map(|&r| (self.tau[r] - m).powi(2)).sum::<f64>();
        let se = rows.iter().map(|&r| (self.tau[r] - self.row(&lag, r, th).0).powi(2)).sum::<f64>();
        100.0 * se / var.max(1e-300)
    }
}

/// A negative ripple amplitude as the positive one half a cycle on, and the
/// phase within half a cycle of the scenario's.
fn normalise(mut th: [f64; NP], th0: &[f64; NP]) -> [f64; NP] {
    if th[AMP] < 0.0 {
        th[AMP] = -th[AMP];
        th[PHASE] += std::f64::consts::PI;
    }
    th[PHASE] = th0[PHASE] + wrap(th[PHASE] - th0[PHASE]);
    th
}

/// An angle in (−π, π].
fn wrap(x: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let y = x.rem_euclid(TAU);
    if y > PI {
        y - TAU
    } else {
        y
    }
}

/// The scenario's actuator values (zero or one where an effect is off) and which effects are on.
fn scenario_values(nl: &Nonlinearity, j: usize) -> ([f64; NP], [bool; NP]) {
    let (rip_a, rip_phi, rip_k) =
        nl.ripple.as_ref().map_or((0.0, 0.0, 1.0), |r| (r.amplitude[j], r.phase[j], r.cycles_per_rad[j]));
    let th = [
        nl.deadzone.map_or(0.0, |d| d[j]),
        nl.lag.map_or(0.01, |t| t[j]),
        nl.derating.map_or(0.0, |(c, _)| c[j]),
        rip_a,
        rip_phi,
        rip_k,
    ];
    let ripple = nl.ripple.is_some();
    (th, [nl.deadzone.is_some(), nl.lag.is_some(), nl.derating.is_some(), ripple, ripple, ripple])
}

/// Why the actuator cannot be fitted from this log on this scenario, if it cannot.
fn refusal(nl: &Nonlinearity, log: &Log) -> Option<String> {
    if log.u.is_none() {
        return Some("the actuator (deadzone, lag, derating, ripple): the log has no command (u1-u7)".into());
    }
    if log.tau.is_none() {
        return Some("the actuator: the log has no joint torque (tau1-tau7)".into());
    }
    if nl.torque_loop.is_some() {
        return Some("the actuator: [actuator.torque_loop] is on, so u is a torque set-point the inner loop tracks, not what drives the actuator".into());
    }
    if nl.sensor_after_friction {
        return Some("the actuator: [actuator.torque_sensor] site = \"link\" reads after the friction, so the actuator's output is not in the log".into());
    }
    None
}

/// Fits the `groups` asked for (of [`GROUPS`]) to `log`. `resamples` are the
/// bootstrap's resamples (`plant_fit::resamples`: each its rows, a row may repeat).
pub fn fit(
    nl: &Nonlinearity,
    vmax: &[f64; NJ],
    timestep: f64,
    log: &Log,
    groups: &[String],
    resamples: &[Vec<usize>],
) -> ActuatorFit {
    let mut out = ActuatorFit::default();
    let resamples: Vec<Vec<f64>> = resamples
        .iter()
        .map(|rows| {
            let mut c = vec![0.0; log.len()];
            rows.iter().for_each(|&r| c[r] += 1.0);
            c
        })
        .collect();
    if !groups.iter().any(|g| GROUPS.contains(&g.as_str())) {
        return out;
    }
    if let Some(why) = refusal(nl, log) {
        out.notes.push(why);
        return out;
    }
    for (name, on) in [("deadzone", nl.deadzone.is_some()), ("lag", nl.lag.is_some())]
        .into_iter()
        .chain([("derating", nl.derating.is_some()), ("ripple", nl.ripple.is_some())])
    {
        if !on {
            out.notes.push(format!("[actuator.{name}] is off in the scenario: switch it on to fit it"));
        }
    }
    let joints: Vec<Joint> = (0..NJ).map(|j| joint(nl, vmax[j], timestep, log, j)).collect();
    let per_joint = crate::learn::parallel_map(NJ, crate::learn::default_threads(), &|j| {
        fit_joint(&joints[j], &scenario_values(nl, j), groups, &resamples)
    });
    for (j, (params, th0, th_kept)) in per_joint.into_iter().enumerate() {
        out.rows_used[j] = joints[j].used.iter().filter(|u| **u).count();
        out.nmse_scenario[j] = joints[j].nmse(&th0);
        out.nmse_fitted[j] = joints[j].nmse(&th_kept);
        out.params.extend(params.into_iter().map(|mut p| {
            p.joint = j;
            p
        }));
    }
    out.params.sort_by_key(|p| (GROUPS.iter().position(|g| *g == p.group), p.joint));
    out
}

/// Joint j's side of the log.
fn joint(nl: &Nonlinearity, vmax: f64, timestep: f64, log: &Log, j: usize) -> Joint {
    let (u, tau) = (log.u.as_ref().expect("checked"), log.tau.as_ref().expect("checked"));
    let n = log.len();
    let limit = nl.saturation.map_or(f64::INFINITY, |m| m[j]);
    let mut seg_start = 0.0;
    let mut steps = Vec::with_capacity(n);
    let mut used = Vec::with_capacity(n);
    for r in 0..n {
        let starts = r == 0 || log.segment[r] != log.segment[r - 1];
        if starts {
            seg_start = log.t[r];
            steps.push((0, 0.0));
        } else {
            let dt = log.t[r] - log.t[r - 1];
            let m = ((dt / timestep).round() as usize).max(1);
            steps.push((m, dt / m as f64));
        }
        used.push(log.t[r] - seg_start >= SETTLE_S && tau[r][j].abs() < SATURATION_SHARE * limit);
    }
    Joint {
        u: u.iter().map(|x| x[j]).collect(),
        q: log.q.iter().map(|x| x[j]).collect(),
        qd: log.qd.iter().map(|x| x[j]).collect(),
        tau: tau.iter().map(|x| x[j]).collect(),
        steps,
        used,
        vmax: vmax.max(1e-9),
        on: scenario_values(nl, j).1,
    }
}

/// One joint's parameters (joint index filled in by the caller), the
/// scenario's values and the values kept.
fn fit_joint(
    jd: &Joint,
    (th0, on): &([f64; NP], [bool; NP]),
    groups: &[String],
    resamples: &[Vec<f64>],
) -> (Vec<Param>, [f64; NP], [f64; NP]) {
    let free: [bool; NP] = std::array::from_fn(|k| on[k] && groups.iter().any(|g| g == GROUPS[k]));
    let w: Vec<f64> = jd.used.iter().map(|&u| if u { 1.0 } else { 0.0 }).collect();
    let th = jd.fit(th0, &free, &w);
    let draws: Vec<[f64; NP]> = resamples
        .iter()
        .map(|m| {
            let wb: Vec<f64> = m.iter().zip(&w).map(|(a, b)| a * b).collect();
            normalise(jd.lm(&th, &free, &wb).0, &th)
        })
        .collect();
    let spread: [f64; NP] = std::array::from_fn(|k| {
        let d: Vec<f64> = draws.iter().map(|x| if k == PHASE { wrap(x[k] - th[k]) } else { x[k] - th[k] }).collect();
        let m = d.iter().sum::<f64>() / d.len().max(1) as f64;
        (d.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (d.len().max(2) - 1) as f64).sqrt()
    });
    let mut params = Vec::new();
    let mut kept = *th0;
    for k in (0..NP).filter(|&k| on[k]) {
        let floor = if k == DZ { FLOOR[k].max(DEADZONE_FLOOR * jd.tau_std()) } else { FLOOR[k] };
        let size = th[k].abs().max(floor);
        let (lo, hi) = if k == AMP { (0.0, BOUNDS[k].1) } else { BOUNDS[k] };
        let mut value = th[k];
        let (fitted, reason) = if !free[k] {
            (false, "not asked for (--params)".to_string())
        } else if !th[k].is_finite() || th[k] < lo || th[k] > hi || (k != PHASE && th[k] == hi) {
            (false, format!("fitted {:.4}: not physical", th[k]))
        } else if spread[k] > MAX_SPREAD * size && ABSENT_AT_ZERO.contains(&k) && th[k].abs() <= 2.0 * spread[k] {
            // within two spreads of none: the log shows no such effect
            value = 0.0;
            (true, format!("none: the fit {:.4} ± {:.4} is within two spreads of 0", th[k], spread[k]))
        } else if spread[k] > MAX_SPREAD * size {
            let pct = 100.0 * MAX_SPREAD;
            (false, format!("spread ±{:.4} over bootstrap resamples, over {pct:.0} % of {size:.4}", spread[k]))
        } else {
            (true, String::new())
        };
        params.push(Param {
            group: GROUPS[k].to_string(),
            joint: 0,
            scenario: th0[k],
            value,
            spread: spread[k],
            fitted,
            reason,
        });
    }
    // a ripple at the frequency's lower bound is a gain offset, not a ripple: none
    if free[FREQ] && th[FREQ] <= BOUNDS[FREQ].0 {
        if let Some(p) = params.iter_mut().find(|p| p.group == GROUPS[AMP]) {
            (p.fitted, p.value) = (true, 0.0);
            p.reason = format!(
                "none: the fit ({:.4} at {} cycles per rad, the bound) is a gain offset, not a ripple",
                th[AMP], BOUNDS[FREQ].0
            );
        }
    }
    // the ripple's phase and frequency mean nothing without its amplitude
    let amp = params.iter().find(|p| p.group == GROUPS[AMP]).map(|p| (p.fitted, p.value));
    for p in params.iter_mut().filter(|p| (p.group == GROUPS[PHASE] || p.group == GROUPS[FREQ]) && p.fitted) {
        match amp {
            Some((true, a)) if a > 0.0 => {}
            Some((true, _)) => {
                (p.fitted, p.reason) = (false, "no ripple in this log (its amplitude fitted as none)".into())
            }
            _ => (p.fitted, p.reason) = (false, "the ripple's amplitude is not identified from this log".into()),
        }
    }
    for p in params.iter().filter(|p| p.fitted) {
        let k = GROUPS.iter().position(|g| *g == p.group).expect("a group");
        kept[k] = p.value;
    }
    (params, *th0, kept)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::effects::Ripple;

    /// An actuator with every effect on, per joint scaled from `k`.
    fn actuator(k: f64) -> Nonlinearity {
        let mut nl = Nonlinearity::none();
        nl.deadzone = Some([0.8 * k; NJ]);
        nl.lag = Some([0.01 * k; NJ]);
        nl.derating = Some(([0.3 * k; NJ], [2.0; NJ]));
        nl.ripple = Some(Ripple { amplitude: [0.08 * k; NJ], cycles_per_rad: [k; NJ], phase: [0.5 * k; NJ] });
        nl
    }

    /// A 100-Hz log of `nl` driven by smooth commands, simulated at 1 kHz the
    /// way `Plant::step` steps the actuator (deadzone, lag, then the gains).
    fn log_of(nl: &Nonlinearity, rows: usize) -> Log {
        let mut log = Log::default();
        let mut p = [0.0; NJ];
        for tick in 0..rows * 10 {
            let t = tick as f64 * 1e-3;
            let u: [f64; NJ] = std::array::from_fn(|j| 6.0 * (1.3 * t + j as f64).sin() + 2.0 * (4.1 * t).cos());
            let q: [f64; NJ] = std::array::from_fn(|j| 0.9 * (0.7 * t + 0.3 * j as f64).sin());
            let qd: [f64; NJ] = std::array::from_fn(|j| 0.63 * (0.7 * t + 0.3 * j as f64).cos());
            let a = 1.0 - (-1e-3 / nl.lag.unwrap()[0]).exp();
            for j in 0..NJ {
                let z = nl.deadzone(j, u[j]);
                p[j] = if tick == 0 { z } else { p[j] + a * (z - p[j]) };
            }
            if tick % 10 == 0 {
                log.t.push(t);
                log.q.push(q);
                log.qd.push(qd);
                log.u.get_or_insert_with(Vec::new).push(u);
                log.tau.get_or_insert_with(Vec::new).push(std::array::from_fn(|j| nl.apply(j, p[j], q[j], qd[j]).0));
                log.segment.push(0);
            }
        }
        log
    }

    fn groups() -> Vec<String> {
        GROUPS.iter().map(|g| g.to_string()).collect()
    }

    #[test]
    fn the_replay_recovers_every_actuator_parameter() {
        let truth = actuator(1.2);
        let log = log_of(&truth, 3000);
        let fit = fit(&actuator(1.0), &[2.0; NJ], 1e-3, &log, &groups(), &[]);
        assert_eq!(fit.params.len(), 6 * NJ);
        for p in &fit.params {
            let k = GROUPS.iter().position(|g| *g == p.group).unwrap();
            let want = scenario_values(&truth, p.joint).0[k];
            assert!(
                (p.value - want).abs() <= 0.02 * want.abs(),
                "{} joint {}: {} vs {want}",
                p.group,
                p.joint,
                p.value
            );
        }
        for j in 0..NJ {
            assert!(fit.nmse_fitted[j] < 1e-3 && fit.nmse_scenario[j] > 0.1, "{j}: {fit:?}");
        }
    }

    #[test]
    fn an_effect_the_log_does_not_have_is_fitted_as_none() {
        let mut truth = actuator(1.0);
        truth.deadzone = Some([0.0; NJ]);
        if let Some(r) = &mut truth.ripple {
            r.amplitude = [0.0; NJ];
        }
        let fit = fit(&actuator(1.0), &[2.0; NJ], 1e-3, &log_of(&truth, 3000), &groups(), &[]);
        for p in fit.params.iter().filter(|p| p.group == GROUPS[DZ] || p.group == GROUPS[AMP]) {
            assert!(p.fitted && p.value.abs() < 2e-3, "{} joint {}: {} ({})", p.group, p.joint, p.value, p.reason);
        }
        // the scenario's ripple is not kept: what the replay keeps is (nearly) no ripple
        for j in 0..NJ {
            assert!(fit.nmse_fitted[j] < 1e-3, "joint {j}: {} %", fit.nmse_fitted[j]);
        }
    }

    #[test]
    fn an_actuator_the_log_cannot_show_is_not_fitted_and_says_why() {
        let log = log_of(&actuator(1.0), 300);
        let mut no_u = log.clone();
        no_u.u = None;
        let mut looped = actuator(1.0);
        looped.torque_loop = Some(100.0);
        let mut linked = actuator(1.0);
        linked.sensor_after_friction = true;
        for (nl, l, why) in
            [(actuator(1.0), &no_u, "no command"), (looped, &log, "torque_loop"), (linked, &log, "site = \"link\"")]
        {
            let f = fit(&nl, &[2.0; NJ], 1e-3, l, &groups(), &[]);
            assert!(f.params.is_empty() && f.notes.iter().any(|n| n.contains(why)), "{why}: {:?}", f.notes);
        }
        // an effect switched off is not fitted, and said so
        let mut off = actuator(1.0);
        off.ripple = None;
        let f = fit(&off, &[2.0; NJ], 1e-3, &log, &groups(), &[]);
        assert_eq!(f.params.len(), 3 * NJ);
        assert!(f.notes.iter().any(|n| n.contains("[actuator.ripple] is off")), "{:?}", f.notes);
    }
}
