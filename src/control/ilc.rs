//! `ilc`, the learning-control bound: iterative learning control on top of
//! `rigid_body_identified`, per reference (Bristow, Tharayil & Alleyne,
//! "A survey of iterative learning control", IEEE Control Systems Magazine
//! 26(3), 2006). The same motion is tracked `trials` times from the same
//! start; after each trial the feedforward correction δ is updated from the
//! trial's measured error:
//!
//! ```text
//! u_ff,t(k)  = τ_identified(q_d, qd_d, qdd_d at k + preview) + δ_t(k)
//! δ_{t+1}(k) = Q[ δ_t(k) + γ · L e_t(k + λ) ]
//! L e        = τ̂(q_d, qd_d, qdd_d) − τ̂(q_d − e_p, qd_d − ė, qdd_d − ë) − dry + Kp e + Kd ė
//! ```
//!
//! with e = q_d − q̃, ė = qd_d − q̃d (measured). L is the inverse of the loop
//! around the identified model τ̂ (a model-inversion learning filter: L·T ≈ 1
//! below the loop's bandwidth and above it): the model's torque along the
//! reference less its torque along the motion the arm made — M̂ ë, the
//! Coriolis and viscous terms' change with ė, and, where the feedforward
//! reads the desired posture (e_p = e), gravity's stiffness; where it reads
//! the measured posture (e_p = 0) the model's position term moves with the
//! arm and cancels the plant's. `dry` takes the identified Coulomb and
//! Stribeck terms' change out again: their secant across a velocity reversal
//! or a stuck joint is no slope of the plant, and with it in, the trials on
//! the stick-slip plant stop converging (docs/run.md, "What stops ILC").
//! γ is the learning gain, λ the lead that compensates the actuator's delay
//! (the identified preview by default), and Q a zero-phase low-pass (a
//! second-order Butterworth run forward and backward) that keeps the
//! iteration from learning what it cannot (noise, the lag's phase at high
//! frequencies). ë is the zero-phase filtered derivative of the measured
//! velocity error. Trial 0 (`rigid_body_identified` alone) and the last
//! trial, which `ilc` reports, see the same draw of the feedback's sensor
//! noise as every other controller; the trials between see fresh draws (a
//! real arm's noise does not repeat). It is a bound: what a feedforward that has practised this very
//! motion reaches; it knows nothing that carries to another motion.

use serde::Deserialize;

use crate::control::identified::IdentifiedModel;
use crate::control::{run_closed_loop, tracking, Feedforward, LoopSettings, Posture, Preview, Rollout};
use crate::data::motion::Sampled;
use crate::data::sensors::{zero_phase_derivative, zero_phase_lowpass, Butterworth2};
use crate::sim::arm::NJ;
use crate::sim::plant::Plant;
use crate::sim::settings::{invalid, range, Checked};

/// `[controller.ilc]`: the learning-control bound.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IlcSection {
    /// Learning trials after the first (which is `rigid_body_identified`
    /// alone); `ilc` reports the last one [-].
    pub trials: usize,
    /// Learning gain γ [-] (1: the whole measured error corrected at once where L·T = 1).
    pub gain: f64,
    /// Lead λ of the learning signal: seconds, or "auto" (the preview every feedforward uses).
    pub lead_s: Preview,
    /// Cutoff of the zero-phase Q-filter (and of the differentiated velocity error), Hz.
    pub cutoff_hz: f64,
    /// Also practise the drawn references (`[evaluation.drawn]`; off: ILC runs on the named ones only).
    pub on_drawn: bool,
    /// Effects of the plant switched off, one at a time, for a second run of
    /// ILC and the oracle on the named references (what stops ILC; see
    /// `eval::ilc`): sticking, stribeck, deadzone, derating, ripple, lag, sensor_noise.
    pub effects_off: Vec<String>,
}

impl Default for IlcSection {
    fn default() -> Self {
        IlcSection {
            trials: 10,
            gain: 0.5,
            lead_s: Preview::Named("auto".into()),
            cutoff_hz: 10.0,
            on_drawn: false,
            effects_off: Vec::new(),
        }
    }
}

impl IlcSection {
    /// Range checks, keys under `controller.ilc.`.
    pub fn check(&self, control_rate_hz: f64) -> Checked {
        if self.trials == 0 || self.trials > 200 {
            return Err(invalid("controller.ilc.trials", format!("expected 1 to 200 trials, got {}", self.trials)));
        }
        range("controller.ilc.gain", self.gain, 1e-3, 2.0)?;
        if let Some(bad) = self.effects_off.iter().find(|e| !EFFECTS_OFF.contains(&e.as_str())) {
            return Err(invalid(
                "controller.ilc.effects_off",
                format!("expected effects of {}, got '{bad}'", EFFECTS_OFF.join(", ")),
            ));
        }
        range("controller.ilc.cutoff_hz", self.cutoff_hz, 0.1, 0.45 * control_rate_hz)?;
        match &self.lead_s {
            Preview::Seconds(v) => range("controller.ilc.lead_s", *v, 0.0, 0.2),
            Preview::Named(s) if s == "auto" => Ok(()),
            Preview::Named(s) => {
                Err(invalid("controller.ilc.lead_s", format!("expected seconds (0 to 0.2) or \"auto\", got '{s}'")))
            }
        }
    }

    /// The lead in control ticks, given the loop's preview (ticks) and control period.
    pub fn lead_ticks(&self, preview: usize, dt: f64) -> usize {
        match self.lead_s {
            Preview::Seconds(s) => (s / dt).round() as usize,
            Preview::Named(_) => preview,
        }
    }
}

/// The effects `[controller.ilc] effects_off` can name: each a switch of
/// the plant (or of the feedback's sensors) that leaves what was identified as it is.
pub const EFFECTS_OFF: [&str; 7] = ["sticking", "stribeck", "deadzone", "derating", "ripple", "lag", "sensor_noise"];

/// What the trials of one reference produced.
pub struct IlcOutcome {
    /// The last trial (or the one that diverged).
    pub last: Rollout,
    /// Tracking RMSE of trial 0 (`rigid_body_identified`), 1, …, `trials`, rad.
    pub rmse_by_trial: Vec<f64>,
    /// The trial that diverged, if one did (learning stops there).
    pub diverged_trial: Option<usize>,
}

/// Noise seed of learning trial `t` (between the first and the last): a stream of its own per trial.
fn trial_noise_seed(seed: u64, t: usize) -> u64 {
    seed ^ (0x696c_635f_7472_6961u64.wrapping_mul(t as u64 + 1))
}

/// Runs the trials along `r`: the feedforward of trial t is the identified
/// rigid body plus δ_t; `lead` in control ticks.
pub fn run_ilc(
    plant: &mut Plant,
    r: &Sampled,
    ls: &LoopSettings,
    model: &IdentifiedModel,
    s: &IlcSection,
    lead: usize,
    name: &str,
) -> IlcOutcome {
    let n = r.len();
    let mut delta = vec![[0.0; NJ]; n];
    let mut rmse = Vec::with_capacity(s.trials + 1);
    let q = Butterworth2::new(s.cutoff_hz, 1.0 / r.dt);
    let pad = ((1.0 / s.cutoff_hz) / r.dt).round() as usize;
    for t in 0..=s.trials {
        let mut lst = ls.clone();
        if t > 0 && t < s.trials {
            lst.noise_seed = trial_noise_seed(ls.noise_seed, t);
        }
        let ro = run_closed_loop(plant, r, &lst, &Feedforward::Ilc(model, &delta), name);
        if ro.diverged.is_some() {
            return IlcOutcome { last: ro, rmse_by_trial: rmse, diverged_trial: Some(t) };
        }
        rmse.push(tracking(&ro, r).rmse_rad);
        if t == s.trials {
            return IlcOutcome { last: ro, rmse_by_trial: rmse, diverged_trial: None };
        }
        update(&mut delta, &ro, r, ls, model, s.gain, lead, &q, pad);
    }
    unreachable!("the last trial returns")
}

/// δ ← Q[δ + γ·L e(· + lead)] from one trial's measured error.
#[allow(clippy::too_many_arguments)]
fn update(
    delta: &mut [[f64; NJ]],
    ro: &Rollout,
    r: &Sampled,
    ls: &LoopSettings,
    model: &IdentifiedModel,
    gain: f64,
    lead: usize,
    q: &Butterworth2,
    pad: usize,
) {
    let n = delta.len().min(ro.len());
    // the measured velocity error's filtered derivative, per joint
    let edd: Vec<Vec<f64>> = (0..NJ)
        .map(|j| {
            let ed: Vec<f64> = (0..n).map(|k| r.qd[k][j] - ro.qd_meas[k][j]).collect();
            zero_phase_derivative(&ed, r.dt, q, pad)
        })
        .collect();
    let mut signal = vec![[0.0; NJ]; n];
    let (mut a, mut b) = ([0.0; NJ], [0.0; NJ]);
    let measured = ls.posture == Posture::Measured;
    for (k, sk) in signal.iter_mut().enumerate() {
        let e: [f64; NJ] = std::array::from_fn(|j| r.q[k][j] - ro.q_meas[k][j]);
        let ed: [f64; NJ] = std::array::from_fn(|j| r.qd[k][j] - ro.qd_meas[k][j]);
        // the state the arm was in, as the identified model sees it: where the
        // feedforward reads the measured posture, its position term moves with
        // the arm and cancels the plant's, so only velocity and acceleration differ
        let q: [f64; NJ] = std::array::from_fn(|j| if measured { r.q[k][j] } else { r.q[k][j] - e[j] });
        let qd: [f64; NJ] = std::array::from_fn(|j| r.qd[k][j] - ed[j]);
        let qdd: [f64; NJ] = std::array::from_fn(|j| r.qdd[k][j] - edd[j][k]);
        // the identified model's torque along the reference less along the
        // motion the arm made: its inverse of the error (M̂ ë, the Coriolis and
        // friction change with ė, gravity's stiffness times e where it does not cancel)
        model.torque(&r.q[k], &r.qd[k], &r.qdd[k], &mut a);
        model.torque(&q, &qd, &qdd, &mut b);
        let f = &model.friction;
        for j in 0..NJ {
            // dry friction's secant is not a slope at a reversal or where a
            // joint sticks: the learning filter takes the viscous part only
            let dry = (f.torque(j, r.qd[k][j]) - f.torque(j, qd[j])) - f.viscous[j] * ed[j];
            sk[j] = gain * ((a[j] - b[j] - dry) + ls.kp[j] * e[j] + ls.kd[j] * ed[j]);
        }
    }
    for j in 0..NJ {
        let raw: Vec<f64> = (0..delta.len()).map(|k| delta[k][j] + signal[(k + lead).min(n - 1)][j]).collect();
        for (d, v) in delta.iter_mut().zip(zero_phase_lowpass(&raw, q, pad)) {
            d[j] = v;
        }
    }
}
