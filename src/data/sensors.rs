//! What the data pipeline measures: accelerations either exact (MuJoCo's
//! acceleration for the recorded state and command) or, as for the real
//! SARCOS data, differentiated from the measured velocity and low-pass
//! filtered:
//!
//! ```text
//! d_k    = (qd_meas,k − qd_meas,k−1) / Δ            (backward difference at the control rate, Δ = 1/f_ctrl)
//! qdd_k  = H(z) d_k,  H = 2nd-order Butterworth low-pass, cutoff f_c (bilinear transform, prewarped)
//! ```
//!
//! qd_meas carries the `[data.noise] qd` noise drawn at every control tick, so
//! the differentiation amplifies it as on a real robot. With `filter =
//! "causal"` the filter's lag (group delay ≈ √2/(2π f_c) at low frequency,
//! 11 ms at 20 Hz) stays in the data, as in an estimate made online. With
//! `filter = "zero_phase"` (how recorded data are processed offline) each
//! episode's measured velocity is differentiated by central differences and
//! filtered forward and backward with the same Butterworth (scipy's
//! `filtfilt`: |H|², no phase, −6 dB at f_c), after an odd reflection of
//! [`PAD_S`] at both ends.
//!
//! ```text
//! d_k    = (qd_meas,k+1 − qd_meas,k−1) / 2Δ        (one-sided at the ends)
//! qdd    = reverse(H reverse(H d))
//! ```

use rand_distr::{Distribution, Normal};
use serde::Deserialize;

use crate::sim::arm::NJ;

use crate::sim::settings::{invalid, range, Checked};

/// `[data.sensors]`
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsSection {
    /// "exact" (default) or "differentiated" (from measured velocity, filtered).
    pub acceleration: String,
    /// Cutoff of the Butterworth low-pass on the differentiated velocity, Hz.
    pub cutoff_hz: f64,
    /// "causal" (default: the filter runs forward, with its lag) or
    /// "zero_phase" (offline: central differences, filtered forward and backward).
    pub filter: String,
}

impl Default for SensorsSection {
    fn default() -> Self {
        SensorsSection { acceleration: "exact".into(), cutoff_hz: 20.0, filter: "causal".into() }
    }
}

/// Reflected padding at each end of an episode before zero-phase filtering, s
/// (ten time constants of a 20 Hz Butterworth).
pub const PAD_S: f64 = 0.1;

impl SensorsSection {
    /// Range checks, keys under `data.sensors.`; `rate_hz` is the rate the filter runs at.
    pub fn check(&self, rate_hz: f64) -> Checked {
        if !matches!(self.acceleration.as_str(), "exact" | "differentiated") {
            return Err(invalid(
                "data.sensors.acceleration",
                format!("expected exact or differentiated, got '{}'", self.acceleration),
            ));
        }
        if !matches!(self.filter.as_str(), "causal" | "zero_phase") {
            return Err(invalid(
                "data.sensors.filter",
                format!("expected causal or zero_phase, got '{}'", self.filter),
            ));
        }
        range("data.sensors.cutoff_hz", self.cutoff_hz, 0.1, 0.45 * rate_hz)
    }
    pub fn differentiated(&self) -> bool {
        self.acceleration == "differentiated"
    }
    pub fn zero_phase(&self) -> bool {
        self.filter == "zero_phase"
    }
}

/// Zero-phase low-pass of the derivative of `v` (one signal, sampled every
/// `dt`): central differences, then [`zero_phase_lowpass`].
pub fn zero_phase_derivative(v: &[f64], dt: f64, f: &Butterworth2, pad: usize) -> Vec<f64> {
    let n = v.len();
    if n < 2 {
        return vec![0.0; n];
    }
    let d: Vec<f64> = (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            (v[b] - v[a]) / ((b - a) as f64 * dt)
        })
        .collect();
    zero_phase_lowpass(&d, f, pad)
}

/// `f` run forward and backward over `d` (no phase lag, gain |H|²), the
/// signal padded by odd reflection of `pad` samples at both ends, which
/// keeps value and slope continuous there.
pub fn zero_phase_lowpass(d: &[f64], f: &Butterworth2, pad: usize) -> Vec<f64> {
    let n = d.len();
    if n < 2 {
        return d.to_vec();
    }
    let pad = pad.min(n - 1);
    let mut x = Vec::with_capacity(n + 2 * pad);
    x.extend((1..=pad).rev().map(|k| 2.0 * d[0] - d[k]));
    x.extend_from_slice(d);
    x.extend((1..=pad).map(|k| 2.0 * d[n - 1] - d[n - 1 - k]));
    let mut g = *f;
    g.reset(x[0]);
    for v in x.iter_mut() {
        *v = g.update(*v);
    }
    g.reset(x[x.len() - 1]);
    for v in x.iter_mut().rev() {
        *v = g.update(*v);
    }
    x[pad..pad + n].to_vec()
}

/// A second-order Butterworth low-pass (direct form I).
#[derive(Clone, Copy, Debug)]
pub struct Butterworth2 {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl Butterworth2 {
    /// Cutoff `fc` (Hz) at sample rate `fs` (Hz).
    pub fn new(fc: f64, fs: f64) -> Butterworth2 {
        let k = (std::f64::consts::PI * fc / fs).tan();
        let r2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + r2 * k + k * k);
        let b0 = k * k * norm;
        Butterworth2 {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - r2 * k + k * k) * norm],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }
    /// Starts from a steady input `v`.
    pub fn reset(&mut self, v: f64) {
        self.x = [v; 2];
        self.y = [v; 2];
    }
    pub fn update(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [x, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
    /// Frequency response H(e^{jωΔ}) at `f` Hz for sample rate `fs`: (gain, phase in rad).
    pub fn response(&self, f: f64, fs: f64) -> (f64, f64) {
        let w = std::f64::consts::TAU * f / fs;
        let (c1, s1, c2, s2) = (w.cos(), -w.sin(), (2.0 * w).cos(), -(2.0 * w).sin());
        let num = (self.b[0] + self.b[1] * c1 + self.b[2] * c2, self.b[1] * s1 + self.b[2] * s2);
        let den = (1.0 + self.a[0] * c1 + self.a[1] * c2, self.a[0] * s1 + self.a[1] * s2);
        let g = (num.0.hypot(num.1)) / (den.0.hypot(den.1));
        (g, num.1.atan2(num.0) - den.1.atan2(den.0))
    }
}

/// `[data.noise]`: Gaussian sensor noise added to the recorded values (std).
#[derive(Clone, Debug, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSection {
    /// rad
    pub q: f64,
    /// rad/s
    pub qd: f64,
    /// rad/s²
    pub qdd: f64,
    /// On the recorded command (`[data] target = "command"`), N m.
    pub tau: f64,
    /// The joint-torque sensor's noise on the recorded joint torque
    /// (`[data] target = "joint_torque"`), N m.
    pub joint_torque: f64,
}

/// What a recorded row's torque columns hold (`[data] target`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// The controller's command u (what the feedforward sends).
    Command,
    /// The joint-torque sensor's reading (`Plant::joint_torque`), as in the SARCOS data.
    JointTorque,
}

impl Target {
    pub fn parse(s: &str) -> Option<Target> {
        match s {
            "command" => Some(Target::Command),
            "joint_torque" => Some(Target::JointTorque),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Target::Command => "command",
            Target::JointTorque => "joint_torque",
        }
    }
}

/// What the sensors make of the arm's motion, tick by tick: noise on q and
/// the command, and (when `[sensors]` differentiates) the velocity measured
/// with noise and the acceleration differentiated from it and low-pass
/// filtered; else noise on the exact velocity and acceleration. The same for
/// generated data and for the rows a practice run adds (`eval::practice`).
pub struct Measurement {
    noise: [Normal<f64>; 4],
    noisy: [bool; 4],
    rng: rand_chacha::ChaCha8Rng,
    differentiated: bool,
    zero_phase: bool,
    dt: f64,
    filters: [Butterworth2; NJ],
    /// zero phase: this episode's measured velocity at every tick, and the tick of each recorded row
    episode_qd: Vec<[f64; NJ]>,
    recorded_ticks: Vec<usize>,
    qd_prev: [f64; NJ],
    qd_meas: [f64; NJ],
    qdd_meas: [f64; NJ],
}

impl Measurement {
    pub fn new(
        n: &NoiseSection,
        sensors: &SensorsSection,
        target: Target,
        control_rate_hz: f64,
        rng: rand_chacha::ChaCha8Rng,
    ) -> Measurement {
        let tau = match target {
            Target::Command => n.tau,
            Target::JointTorque => n.joint_torque,
        };
        Measurement {
            noise: [n.q, n.qd, n.qdd, tau].map(|s| Normal::new(0.0, s).expect("std checked non-negative")),
            noisy: [n.q, n.qd, n.qdd, tau].map(|s| s > 0.0),
            rng,
            differentiated: sensors.differentiated(),
            zero_phase: sensors.differentiated() && sensors.zero_phase(),
            dt: 1.0 / control_rate_hz,
            filters: [Butterworth2::new(sensors.cutoff_hz, control_rate_hz); NJ],
            episode_qd: Vec::new(),
            recorded_ticks: Vec::new(),
            qd_prev: [0.0; NJ],
            qd_meas: [0.0; NJ],
            qdd_meas: [0.0; NJ],
        }
    }

    /// A new episode, starting at rest: the filters settle at zero acceleration.
    pub fn start(&mut self, qd0: &[f64; NJ]) {
        self.episode_qd.clear();
        self.recorded_ticks.clear();
        if self.differentiated {
            for f in &mut self.filters {
                f.reset(0.0);
            }
            self.qd_prev = *qd0;
        }
    }

    /// Every control tick: the measured velocity, differentiated and filtered.
    pub fn tick(&mut self, qd: &[f64; NJ]) {
        if !self.differentiated {
            return;
        }
        self.qd_meas = *qd;
        if self.noisy[1] {
            for v in self.qd_meas.iter_mut() {
                *v += self.noise[1].sample(&mut self.rng);
            }
        }
        if self.zero_phase {
            // the acceleration is computed over the whole episode in `finish`
            self.episode_qd.push(self.qd_meas);
            return;
        }
        for j in 0..NJ {
            self.qdd_meas[j] = self.filters[j].update((self.qd_meas[j] - self.qd_prev[j]) / self.dt);
        }
        self.qd_prev = self.qd_meas;
    }

    /// A recorded row `[q, qd, qdd, tau]` (tau: the command or the joint torque) as measured at this tick (after
    /// [`Measurement::tick`]). With zero-phase processing its qdd is a
    /// placeholder until [`Measurement::finish`] ends the episode.
    pub fn record(&mut self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], u: &[f64; NJ]) -> [[f64; NJ]; 4] {
        if self.zero_phase {
            self.recorded_ticks.push(self.episode_qd.len().saturating_sub(1));
        }
        let mut vals = if self.differentiated { [*q, self.qd_meas, self.qdd_meas, *u] } else { [*q, *qd, *qdd, *u] };
        for (k, v) in vals.iter_mut().enumerate() {
            // measured velocities and accelerations already carry their noise
            if self.noisy[k] && !(self.differentiated && (k == 1 || k == 2)) {
                for x in v.iter_mut() {
                    *x += self.noise[k].sample(&mut self.rng);
                }
            }
        }
        vals
    }

    /// The end of an episode whose recorded rows are the last ones of `ds`:
    /// with zero-phase processing, their accelerations from the whole episode's
    /// measured velocity; otherwise nothing to do.
    pub fn finish(&mut self, ds: &mut crate::data::Dataset) {
        if !self.zero_phase || self.recorded_ticks.is_empty() {
            return;
        }
        let pad = (PAD_S / self.dt).round() as usize;
        let first = ds.len() - self.recorded_ticks.len();
        for j in 0..NJ {
            let v: Vec<f64> = self.episode_qd.iter().map(|r| r[j]).collect();
            let a = zero_phase_derivative(&v, self.dt, &self.filters[j], pad);
            for (r, &t) in self.recorded_ticks.iter().enumerate() {
                ds.inputs[(first + r) * crate::data::NIN + 2 * NJ + j] = a[t];
            }
        }
        self.recorded_ticks.clear();
        self.episode_qd.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_phase_differentiation_has_no_lag() {
        // the derivative of a 2 Hz sine: the causal filter lags it, the zero-phase one does not
        let (fs, freq) = (1000.0, 2.0);
        let w = std::f64::consts::TAU * freq;
        let v: Vec<f64> = (0..3000).map(|k| (w * k as f64 / fs).sin()).collect();
        let f = Butterworth2::new(20.0, fs);
        let a = zero_phase_derivative(&v, 1.0 / fs, &f, 100);
        let (gain, _) = f.response(freq, fs);
        let mut max_err: f64 = 0.0;
        let mut causal = f;
        causal.reset(w);
        let mut max_causal: f64 = 0.0;
        for k in 1..v.len() {
            let want = w * (w * k as f64 / fs).cos();
            let c = causal.update((v[k] - v[k - 1]) * fs);
            if k > 200 && k < 2800 {
                max_err = max_err.max((a[k] - gain * gain * want).abs());
                max_causal = max_causal.max((c - want).abs());
            }
        }
        assert!(max_err < 2e-3 * w, "zero-phase error {max_err}");
        // 11 ms of lag at 2 Hz is ~0.14 rad of phase: an error of ~14 % of the amplitude
        assert!(max_causal > 0.1 * w, "causal error {max_causal}");
    }

    #[test]
    fn zero_phase_rows_get_the_acceleration_of_the_tick_they_were_recorded_at() {
        // every 10th tick of 1 kHz recorded; the velocity a 1 Hz sine per joint (phase by joint),
        // whose derivative is known: a row one tick off would be w²·dt ≈ 0.6 % of the amplitude wrong
        let sensors =
            SensorsSection { acceleration: "differentiated".into(), cutoff_hz: 20.0, filter: "zero_phase".into() };
        let rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
        let mut m = Measurement::new(&NoiseSection::default(), &sensors, Target::Command, 1000.0, rng);
        let (w, dt) = (std::f64::consts::TAU, 1e-3);
        let mut ds = crate::data::Dataset::with_capacity(300);
        let mut ticks = Vec::new();
        for episode in 0..2 {
            for k in 0..1500 {
                let t = k as f64 * dt;
                let qd: [f64; NJ] = std::array::from_fn(|j| (w * t + 0.7 * j as f64).sin());
                m.tick(&qd);
                if k % 10 == 3 {
                    let row = m.record(&[0.0; NJ], &qd, &[f64::NAN; NJ], &[0.0; NJ]);
                    ds.push(&row[0], &row[1], &row[2], &row[3], episode);
                    ticks.push(t);
                }
            }
            m.finish(&mut ds);
        }
        assert_eq!(ds.len(), 300);
        let (gain, _) = Butterworth2::new(20.0, 1000.0).response(1.0, 1000.0);
        let mut worst: f64 = 0.0;
        // away from the episode's ends, whose odd reflection the scipy test (tests/protocol.rs) checks
        for (r, &t) in ticks.iter().enumerate().filter(|(_, &t)| (0.2..1.3).contains(&t)) {
            for j in 0..NJ {
                let want = gain * gain * w * (w * t + 0.7 * j as f64).cos();
                worst = worst.max((ds.input(r)[2 * NJ + j] - want).abs());
            }
        }
        // central differences of a 1 Hz sine at 1 kHz are exact to ~1e-5 of the amplitude w
        assert!(worst < 1e-4 * w, "largest error {worst} (a tick off would be ~{:.3})", w * w * dt);
    }

    #[test]
    fn the_filter_has_the_butterworth_response() {
        let fs = 1000.0;
        let f = Butterworth2::new(20.0, fs);
        // −3 dB at the cutoff, unity at DC, −40 dB/decade far above
        assert!((f.response(20.0, fs).0 - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-9);
        assert!((f.response(1e-6, fs).0 - 1.0).abs() < 1e-9);
        assert!(f.response(200.0, fs).0 < 0.012);
        // a sine comes out with the predicted gain and phase
        let mut g = f;
        let freq = 5.0;
        let (gain, phase) = f.response(freq, fs);
        let mut max_err: f64 = 0.0;
        for k in 0..4000 {
            let t = k as f64 / fs;
            let y = g.update((std::f64::consts::TAU * freq * t).sin());
            if k > 2000 {
                let want = gain * (std::f64::consts::TAU * freq * t + phase).sin();
                max_err = max_err.max((y - want).abs());
            }
        }
        assert!(max_err < 1e-6, "{max_err}");
    }
}
