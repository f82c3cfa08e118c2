//! Gains at equal accuracy (`[evaluation] gain_scales`): per controller, the
//! smallest scale of the PD gains (K_p and K_d together) from a stated grid
//! at which it still tracks the verdict's references as well as
//! `rigid_body_identified` does at full gains (pooled RMSE). A learned
//! feedforward that allows much lower gains at the same accuracy makes a
//! compliant arm safer (Reuss et al., RSS 2022): this is that second
//! verdict. Off by default (every scale is one more closed loop per
//! controller and reference).

use std::collections::BTreeMap;

use serde_json::json;

use crate::control::{run_closed_loop, tracking, LoopSettings};
use crate::data::motion::Sampled;
use crate::eval::context::{Baselines, Fits, SeedContext, SeedData};
use crate::eval::loops::{controllers, loop_settings, ClosedLoops};
use crate::eval::over_seeds::{seeds_at, Differ, Keyed};
use crate::eval::results::{GainsCurve, GainsResult};
use crate::eval::scores::pool;
use crate::sim::plant::Plant;

/// The smallest scale of `scales` (sorted from large to small) down to
/// which every scale keeps `rmse[k] <= target`; None if the first does not.
pub fn smallest_scale(scales: &[f64], rmse: &[Option<f64>], target: f64) -> Option<f64> {
    let mut out = None;
    for (s, e) in scales.iter().zip(rmse) {
        match e {
            Some(e) if *e <= target => out = Some(*s),
            _ => break,
        }
    }
    out
}

/// `gains` of a seed (None when `[evaluation] gain_scales` is empty): the
/// target (rigid_body_identified's pooled RMSE at full gains over `refs`),
/// the scales (1 first) and per controller its pooled RMSE at each scale
/// (null where a loop diverged) and its smallest scale.
#[allow(clippy::too_many_arguments)]
pub fn gains_phase(
    cx: &SeedContext,
    plant: &mut Plant,
    references: &[(String, Sampled)],
    refs: std::ops::Range<usize>,
    d: &SeedData,
    base: &Baselines,
    fits: &Fits,
    closed: &ClosedLoops,
) -> anyhow::Result<Option<GainsResult>> {
    let grid = &cx.plan.evaluation.gain_scales;
    if grid.is_empty() {
        return Ok(None);
    }
    let full = |name: &str| -> Option<f64> {
        let rs = &closed.per_controller.get(name)?[refs.clone()];
        let ts: Vec<&crate::control::Tracking> = rs.iter().map(|r| r.as_ref()?.as_ref().ok()).collect::<Option<_>>()?;
        Some(pool(&ts).rmse_rad)
    };
    let Some(target) = full("rigid_body_identified") else { return Ok(None) };
    let mut scales: Vec<f64> = std::iter::once(1.0).chain(grid.iter().copied().filter(|s| *s < 1.0)).collect();
    scales.sort_by(|a, b| b.total_cmp(a));
    scales.dedup();
    let ls = loop_settings(cx, d);
    let mut by = BTreeMap::new();
    for (name, ff) in controllers(cx, base, fits) {
        if matches!(name.as_str(), "pd" | "ilc") {
            continue;
        }
        cx.stage(&format!("gains: {name} at {} scales", scales.len() - 1));
        let mut rmse: Vec<Option<f64>> = vec![full(&name)];
        for &s in &scales[1..] {
            let scaled = LoopSettings { kp: ls.kp.map(|k| k * s), kd: ls.kd.map(|k| k * s), ..ls.clone() };
            let mut ts = Vec::new();
            for (_, r) in &references[refs.clone()] {
                let ro = run_closed_loop(plant, r, &scaled, &ff, &name);
                if ro.diverged.is_some() {
                    break;
                }
                ts.push(tracking(&ro, r));
            }
            let done = ts.len() == refs.len();
            rmse.push(done.then(|| pool(&ts.iter().collect::<Vec<_>>()).rmse_rad));
        }
        let smallest_scale = smallest_scale(&scales, &rmse, target);
        by.insert(name, GainsCurve { rmse_rad_by_scale: rmse, smallest_scale });
    }
    Ok(Some(GainsResult { target_rmse_rad: target, scales, by_controller: by }))
}

/// `gains`: one controller's smallest gain scale that keeps within the target.
#[derive(Clone, Debug, serde::Serialize)]
#[serde(untagged)]
pub enum GainsEntry {
    Reached {
        smallest_scale: f64,
        smallest_scale_worst: f64,
    },
    /// Some seed did not reach the target even at full gains: no mean.
    NotReached {
        /// null: never a mean over the seeds that did.
        smallest_scale: (),
        seeds_not_reached: usize,
        not_reached_on_seeds: Vec<u64>,
    },
    Differ(Differ),
}

/// `gains` over seeds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GainsOver {
    pub target_rmse_rad: f64,
    pub scales: Keyed<Vec<f64>>,
    pub by_controller: BTreeMap<String, GainsEntry>,
}

/// `gains`: over seeds, or where some seeds have none.
#[derive(Clone, Debug, serde::Serialize)]
#[serde(untagged)]
pub enum GainsSection {
    Over(GainsOver),
    Differ(Differ),
}

/// `gains` over seeds: the target and each controller's smallest scale as
/// the mean over seeds with the worst (largest) seed, or null with
/// `seeds_not_reached` where some seed did not reach the target even at
/// full gains (never a mean over the seeds that did); the curves per seed
/// stay in `seeds.runs[].gains`. Where some seeds have no gains (their
/// `rigid_body_identified` did not track every reference, so there was no
/// target) and others do, a `seeds_differ` naming them (`ids`: the seeds).
pub fn aggregate(per_seed: &[Option<&GainsResult>], ids: &[u64]) -> Option<GainsSection> {
    if per_seed.iter().all(Option::is_none) {
        return None;
    }
    let Some(seeds) = per_seed.iter().copied().collect::<Option<Vec<&GainsResult>>>() else {
        let why = format!(
            "no gains on {}: rigid_body_identified did not track every reference there",
            seeds_at(ids, |i| per_seed[i].is_none())
        );
        return Some(GainsSection::Differ(Differ {
            why,
            field: "gains".into(),
            per_seed: per_seed.iter().map(|s| json!(s)).collect(),
        }));
    };
    let mut names: Vec<&String> = seeds.iter().flat_map(|s| s.by_controller.keys()).collect();
    names.sort();
    names.dedup();
    let mut by = BTreeMap::new();
    for name in names {
        let curves: Vec<Option<&GainsCurve>> = seeds.iter().map(|s| s.by_controller.get(name)).collect();
        let v: Vec<Option<f64>> = curves.iter().map(|c| c.and_then(|c| c.smallest_scale)).collect();
        let entry = if curves.iter().any(Option::is_none) {
            let why = format!("missing on {}", seeds_at(ids, |i| curves[i].is_none()));
            let per_seed = curves.iter().map(|c| json!(c)).collect();
            GainsEntry::Differ(Differ { why, field: format!("gains.by_controller.{name}"), per_seed })
        } else if v.iter().any(Option::is_none) {
            let not_reached: Vec<u64> = ids.iter().zip(&v).filter(|(_, x)| x.is_none()).map(|(id, _)| *id).collect();
            GainsEntry::NotReached {
                smallest_scale: (),
                seeds_not_reached: not_reached.len(),
                not_reached_on_seeds: not_reached,
            }
        } else {
            let xs: Vec<f64> = v.into_iter().flatten().collect();
            GainsEntry::Reached {
                smallest_scale: crate::data::metrics::mean(&xs),
                smallest_scale_worst: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            }
        };
        by.insert(name.clone(), entry);
    }
    let scales = &seeds[0].scales;
    Some(GainsSection::Over(GainsOver {
        target_rmse_rad: crate::data::metrics::mean(&seeds.iter().map(|s| s.target_rmse_rad).collect::<Vec<_>>()),
        scales: if seeds.iter().all(|s| &s.scales == scales) {
            Keyed::Over(scales.clone())
        } else {
            Keyed::Differ(Differ {
                why: format!("differs from the first seed's on {}", seeds_at(ids, |i| &seeds[i].scales != scales)),
                field: "gains.scales".into(),
                per_seed: seeds.iter().map(|s| json!(s.scales)).collect(),
            })
        },
        by_controller: by,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_smallest_scale_is_the_end_of_the_run_that_stays_within_the_target() {
        let s = [1.0, 0.7, 0.5, 0.35];
        assert_eq!(smallest_scale(&s, &[Some(0.01), Some(0.02), Some(0.03), Some(0.05)], 0.03), Some(0.5));
        // a scale that misses ends the run, even if a smaller one meets the target again
        assert_eq!(smallest_scale(&s, &[Some(0.01), Some(0.04), Some(0.02), None], 0.03), Some(1.0));
        assert_eq!(smallest_scale(&s, &[Some(0.05), Some(0.01), Some(0.01), Some(0.01)], 0.03), None);
        assert_eq!(smallest_scale(&s, &[Some(0.01), None, Some(0.01), Some(0.01)], 0.03), Some(1.0));
    }

    #[test]
    fn a_seed_that_never_reached_the_target_is_said_not_averaged_away() {
        let g = |target: f64, x: Option<f64>, y: Option<f64>| GainsResult {
            target_rmse_rad: target,
            scales: vec![1.0, 0.5],
            by_controller: [("x", x), ("y", y)]
                .into_iter()
                .map(|(n, s)| {
                    (n.to_string(), GainsCurve { rmse_rad_by_scale: vec![Some(0.01), None], smallest_scale: s })
                })
                .collect(),
        };
        let (a, b) = (g(0.02, Some(0.5), Some(1.0)), g(0.04, None, Some(0.5)));
        let out = json!(aggregate(&[Some(&a), Some(&b)], &[7, 8]));
        assert_eq!(
            out["by_controller"]["x"],
            json!({"smallest_scale": null, "seeds_not_reached": 1, "not_reached_on_seeds": [8]})
        );
        assert_eq!(out["by_controller"]["y"]["smallest_scale"], 0.75);
        assert_eq!(out["by_controller"]["y"]["smallest_scale_worst"], 1.0);
        assert!((out["target_rmse_rad"].as_f64().unwrap() - 0.03).abs() < 1e-12);
        assert_eq!(out["scales"], json!([1.0, 0.5]));
        // a controller one seed lacks is named, not counted as not reaching the target
        let mut c = b.clone();
        c.by_controller.remove("y");
        let out = json!(aggregate(&[Some(&a), Some(&c)], &[7, 8]));
        assert_eq!(out["by_controller"]["y"]["seeds_differ"], "missing on seed(s) 8 (of 2 seeds)");
        assert!(aggregate(&[None], &[7]).is_none());
        // a seed without gains: named, the other seed's not reported as the run's
        for (x, y) in [(None, Some(&a)), (Some(&a), None)] {
            let out = json!(aggregate(&[x, y], &[7, 8]));
            let why = out["seeds_differ"].as_str().unwrap_or_else(|| panic!("{out}"));
            assert!(why.contains(if x.is_none() { "seed(s) 7 " } else { "seed(s) 8 " }), "{why}");
            assert!(out.get("by_controller").is_none());
            // a gate inside it fails saying why
            let spec: crate::eval::thresholds::ThresholdSpec =
                toml::from_str("metric = \"gains.by_controller.y.smallest_scale\"\nmax = 1.0").unwrap();
            let (res, pass) = crate::eval::thresholds::check_thresholds(&[spec], &json!({ "gains": out }));
            assert!(!pass);
            assert!(res[0].note.contains("no gains on seed(s)"), "{res:?}");
        }
    }
}
