//! The command-to-response delay of the plant, identified on the training
//! rows for `[controller] preview_s = "auto"`: the realignment of command
//! and state that the identified rigid body explains best, each candidate
//! fitted with one fixed setting ([`IdentifiedModel::identify`]).

use serde::Serialize;

use crate::control::friction::FrictionForm;
use crate::control::identified::{IdentifiedModel, IdentifiedSource, Kinematics, NPHI};
use crate::control::identify::{prior_of, solve, Candidate, Freed, Gram, IdentifyError, Layout};
use crate::data::{Dataset, NJ};
use crate::sim::arm::SerialArm;

impl IdentifiedModel {
    /// Least squares on `rows` of `ds` with one fixed setting, unconstrained:
    /// ridge `ridge` towards the nominal description `nominal` (its armature
    /// `armature`), viscous and Coulomb friction with smoothing `smoothing_velocity`
    /// and an offset. What the delay search fits; `harness run` picks its
    /// settings on validation ([`crate::control::identify`]).
    pub fn identify(
        nominal: &SerialArm,
        armature: &[f64; NJ],
        gravity: [f64; 3],
        ds: &Dataset,
        rows: &[usize],
        smoothing_velocity: f64,
        ridge: f64,
    ) -> Result<IdentifiedModel, IdentifyError> {
        let min_rows = (NPHI + 4 * NJ).div_ceil(NJ);
        if rows.len() < min_rows {
            return Err(IdentifyError::TooFewRows(min_rows, rows.len()));
        }
        let kin = Kinematics::new(nominal, gravity);
        let layout = Layout { vs: Vec::new(), eps: smoothing_velocity };
        let g = Gram::of(&kin, &layout, ds, rows);
        let prior = prior_of(nominal, armature, &layout);
        let cand = Candidate { ridge, friction: FrictionForm::ViscousCoulombOffset, stribeck_velocity: None };
        let s = solve(&g, &layout, &prior, &cand, Freed::All, false)?;
        let truth: Vec<f64> = rows.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
        let var = crate::data::metrics::variance_per_joint(&truth);
        Ok(Self::of_solution(
            nominal,
            gravity,
            IdentifiedSource::LeastSquares,
            &s.theta,
            &layout,
            &cand,
            rows.len(),
            g.nmse(&s.theta, &var),
        ))
    }
}

/// The command-to-response delay identified on training rows: the preview
/// whose realigned rows the identified model explains best.
#[derive(Clone, Debug, Serialize)]
pub struct DelayFit {
    /// The identified delay, s.
    pub delay_s: f64,
    /// (candidate s, training-row nMSE % of the identified model), the curve it was picked from.
    pub curve: Vec<(f64, f64)>,
    /// Rows each candidate's fit used.
    pub rows: usize,
}

/// Step of the delay search, s.
pub const DELAY_STEP_S: f64 = 2e-3;
/// Candidates of the delay search, in steps: 0 to 40 ms.
pub const DELAY_STEPS: std::ops::RangeInclusive<u32> = 0..=20;

/// Picks the delay (see [`DelayFit`]) on the training episodes `train` of `ds`
/// (rows every `dt` s), fitting `rigid_body_identified` on at most
/// `max_rows` of each realignment.
#[allow(clippy::too_many_arguments)]
pub fn identify_delay(
    nominal: &SerialArm,
    armature: &[f64; NJ],
    gravity: [f64; 3],
    ds: &Dataset,
    train: &[usize],
    dt: f64,
    smoothing_velocity: f64,
    ridge: f64,
    max_rows: usize,
) -> Result<DelayFit, IdentifyError> {
    let sub = ds.subset(train);
    let mut curve = Vec::new();
    let mut rows = 0;
    for c in DELAY_STEPS {
        let s = DELAY_STEP_S * c as f64;
        let aligned = crate::data::align(&sub, s, dt);
        let stride = aligned.len().div_ceil(max_rows.max(1)).max(1);
        let idx: Vec<usize> = (0..aligned.len()).step_by(stride).collect();
        rows = idx.len();
        let m = IdentifiedModel::identify(nominal, armature, gravity, &aligned, &idx, smoothing_velocity, ridge)?;
        curve.push((s, m.train_nmse));
    }
    let best = curve.iter().copied().fold((0.0, f64::INFINITY), |b, c| if c.1 < b.1 { c } else { b });
    Ok(DelayFit { delay_s: best.0, curve, rows })
}
