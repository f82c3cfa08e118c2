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
//! L e        = M̂(q_d) ë + Kp e + Kd ė        (e = q_d − q̃, ė = qd_d − q̃d, measured)
//! ```
//!
//! L is the inverse of the PD loop around the identified rigid body's mass
//! matrix M̂ (a model-inversion learning filter: L·T ≈ 1 below the loop's
//! bandwidth and above it), γ the learning gain, λ the lead that
//! compensates the actuator's delay, and Q a zero-phase low-pass (a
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
use crate::control::{run_closed_loop, tracking, Feedforward, LoopSettings, Preview, Rollout};
use crate::data::motion::Sampled;
use crate::data::sensors::{zero_phase_derivative, zero_phase_lowpass, Butterworth2};
use crate::sim::arm::NJ;
use crate::sim::plant::Plant;
use crate::sim::settings::{invalid, range, Checked};

/// `[controller.ilc]`: the learning-control bound.
#[derive(Clone, Debug, Deserialize, PartialEq)]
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
}

impl Default for IlcSection {
    fn default() -> Self {
        IlcSection { trials: 10, gain: 0.5, lead_s: Preview::Named("auto".into()), cutoff_hz: 10.0, on_drawn: false }
    }
}

impl IlcSection {
    /// Range checks, keys under `controller.ilc.`.
    pub fn check(&self, control_rate_hz: f64) -> Checked {
        if self.trials == 0 || self.trials > 200 {
            return Err(invalid("controller.ilc.trials", format!("expected 1 to 200 trials, got {}", self.trials)));
        }
        range("controller.ilc.gain", self.gain, 1e-3, 2.0)?;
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
    for (k, sk) in signal.iter_mut().enumerate() {
        let acc: [f64; NJ] = std::array::from_fn(|j| edd[j][k]);
        // M̂(q_d) ë as a difference of the identified model at rest (friction and offset cancel)
        model.torque(&r.q[k], &[0.0; NJ], &acc, &mut a);
        model.torque(&r.q[k], &[0.0; NJ], &[0.0; NJ], &mut b);
        for j in 0..NJ {
            let e = r.q[k][j] - ro.q_meas[k][j];
            let ed = r.qd[k][j] - ro.qd_meas[k][j];
            sk[j] = gain * ((a[j] - b[j]) + ls.kp[j] * e + ls.kd[j] * ed);
        }
    }
    for j in 0..NJ {
        let raw: Vec<f64> = (0..delta.len()).map(|k| delta[k][j] + signal[(k + lead).min(n - 1)][j]).collect();
        for (d, v) in delta.iter_mut().zip(zero_phase_lowpass(&raw, q, pad)) {
            d[j] = v;
        }
    }
}
