//! The GP's length scales chosen on the validation episodes
//! (`[models.gp] scale_factors`): the posterior mean of each factor on the
//! marginal likelihood's length scales scored on the validation rows, per
//! joint, and what the report says of it.

use super::kind::{Candidate, Selection};
use super::params::GpParams;
use super::FitData;
use crate::data::NJ;

/// What the length-scale factors (and with `mean_candidate` the training
/// mean) scored on the validation rows (nMSE % of each joint's validation
/// variance, mean over joints): one candidate per choice for every joint
/// alike, and the per-joint picks, which are kept.
pub(super) fn scale_selection(p: &GpParams, scores: &[Vec<f64>], data: &FitData) -> Selection {
    let nmse = |pick: &dyn Fn(usize) -> usize| data.validation_nmse_of(&std::array::from_fn(|j| scores[j][pick(j)]));
    let factors: &[f64] = if p.scale_factors.len() > 1 { &p.scale_factors } else { &[1.0] };
    let mut labels: Vec<String> = factors.iter().map(|f| format!("ℓ × {f}")).collect();
    if p.mean_candidate {
        labels.push("mean".into());
    }
    let mut candidates: Vec<Candidate> = labels
        .iter()
        .enumerate()
        .map(|(k, label)| Candidate { label: label.clone(), val_nmse: nmse(&|_| k), fit_s: 0.0 })
        .collect();
    // the GP's best factor, then the mean where it is not worse (as the fit keeps them)
    let picks: Vec<usize> = (0..NJ)
        .map(|j| {
            let f = (0..factors.len()).min_by(|&a, &b| scores[j][a].total_cmp(&scores[j][b])).expect("a factor");
            if p.mean_candidate && data.nv() > 0 && scores[j][factors.len()] <= scores[j][f] {
                factors.len()
            } else {
                f
            }
        })
        .collect();
    let short = |k: usize| if k == factors.len() { "mean".to_string() } else { factors[k].to_string() };
    candidates.push(Candidate {
        label: format!("ℓ × {} per joint", picks.iter().map(|&k| short(k)).collect::<Vec<_>>().join("·")),
        val_nmse: nmse(&|j| picks[j]),
        fit_s: 0.0,
    });
    let picked = candidates.len() - 1;
    Selection { candidates, picked, averaged: vec![picked] }
}

/// Mean squared error of joint `j`'s posterior mean (weights `alpha` on
/// the stored inputs `x`, length scales 1/ℓ² `inv_l2`, signal variance
/// `sf2`) on the validation rows `val` (standardised units; infinite
/// without validation rows).
pub(super) fn val_mse(x: &[f64], alpha: &[f64], inv_l2: &[f64], sf2: f64, val: &[f64], yv: &[f64], j: usize) -> f64 {
    let w = inv_l2.len();
    let nv = val.len() / w;
    if nv == 0 {
        return f64::INFINITY;
    }
    let mut se = 0.0;
    for (i, v) in val.chunks_exact(w).enumerate() {
        let mut mu = 0.0;
        for (a, z) in alpha.iter().zip(x.chunks_exact(w)) {
            let d2: f64 = (0..w).map(|t| (v[t] - z[t]).powi(2) * inv_l2[t]).sum();
            mu += a * (-0.5 * d2).exp();
        }
        se += (sf2 * mu - yv[i * NJ + j]).powi(2);
    }
    let e = se / nv as f64;
    if e.is_finite() {
        e
    } else {
        f64::INFINITY
    }
}
