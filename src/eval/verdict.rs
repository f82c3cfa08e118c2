//! The run's answer in one place (`verdict` of report.json), from the typed
//! tracking and ratios over seeds ([`crate::eval::over_seeds`]): the best
//! learned, best residual and best model-based controller by pooled mean
//! RMSE, and the ratios of their RMSEs (`*_over_model_based_rmse` < 1: the
//! learned one tracks better).

use std::collections::BTreeMap;

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;

use crate::eval::over_seeds::{Agg, ImprovementOver, Keyed, LoopOver};

/// Controller name → its closed loop over seeds (`tracking` of the report).
pub type TrackingMap = BTreeMap<String, Keyed<LoopOver>>;
/// Controller name → its ratios over seeds (`improvement` of the report).
pub type ImprovementMap = BTreeMap<String, Keyed<ImprovementOver>>;

/// One controller of the verdict: its pooled RMSE over seeds, what it lost,
/// and its ratios over the best model-based controller and its base.
#[derive(Clone, Debug)]
pub struct Entry {
    pub name: String,
    pub tracking: crate::eval::over_seeds::TrackingOver,
    pub lost: Agg,
    pub rmse_rad_kept: Option<Agg>,
    pub improvement: Option<ImprovementOver>,
}

impl Serialize for Entry {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("name", &self.name)?;
        let (mean, std, worst) = match self.tracking.rmse_rad {
            Agg::Stat { mean, std, worst } => (Some(mean), Some(std), Some(worst)),
            _ => (None, None, None),
        };
        m.serialize_entry("rmse_rad", &mean)?;
        m.serialize_entry("rmse_rad_std", &std)?;
        m.serialize_entry("rmse_rad_worst", &worst)?;
        self.lost.write_mean_worst("lost", &mut m)?;
        if let Some(k) = &self.rmse_rad_kept {
            k.write_mean_worst("rmse_rad_kept", &mut m)?;
        }
        if let Some(i) = &self.improvement {
            i.over_best_model_based.write_mean_worst("over_best_model_based", &mut m)?;
            i.over_best_model_based_median.write_mean_worst("over_best_model_based_median", &mut m)?;
            i.over_best_model_based_geomean.write_mean_worst("over_best_model_based_geomean", &mut m)?;
            i.over_best_model_based_kept.write_mean_worst("over_best_model_based_kept", &mut m)?;
            i.over_base.write_mean_worst("over_base", &mut m)?;
            i.static_headroom_share.write_mean_worst("static_headroom_share", &mut m)?;
        }
        m.end()
    }
}

/// The verdict over one set of references.
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    pub best_learned: Option<Entry>,
    pub best_residual: Option<Entry>,
    pub best_model_based: Option<Entry>,
    /// The bounds' pooled RMSE, its mean over seeds (null where one did not
    /// run or has no number; where the seeds differ, why).
    pub oracle_rmse_rad: Agg,
    pub static_oracle_rmse_rad: Agg,
    pub ilc_rmse_rad: Agg,
    pub learned_over_model_based_rmse: Option<f64>,
    pub residual_over_model_based_rmse: Option<f64>,
}

fn rmse(t: &TrackingMap, c: &str) -> Option<f64> {
    t.get(c)?.get()?.rmse_rad().filter(|v| v.is_finite())
}

/// The controller of `names` with the smallest pooled mean RMSE (the first
/// such), of those that have one.
pub fn best(t: &TrackingMap, names: impl Iterator<Item = String>) -> Option<String> {
    names.filter_map(|c| rmse(t, &c).map(|v| (v, c))).min_by(|a, b| a.0.total_cmp(&b.0)).map(|(_, c)| c)
}

/// A bound's pooled RMSE over seeds (written as its mean alone).
fn bound(t: &TrackingMap, c: &str) -> Agg {
    match t.get(c).and_then(Keyed::get) {
        Some(LoopOver::Tracked { tracking, .. }) => tracking.rmse_rad.clone(),
        _ => Agg::Absent,
    }
}

/// The verdict over one set of references: `tracking` and `improvement`
/// over seeds (None: the run has no such set), `learned` the learned
/// controllers, `residual` those of them that learn a residual.
pub fn verdict(
    tracking: Option<&TrackingMap>,
    improvement: Option<&ImprovementMap>,
    learned: &[String],
    residual: &[String],
) -> Verdict {
    let empty = const { &BTreeMap::new() };
    let t: &TrackingMap = tracking.unwrap_or(empty);
    let present = |c: &&&str| t.contains_key(**c);
    let mb = best(t, crate::control::MODEL_BASED.iter().filter(present).map(|s| s.to_string()));
    let bl = best(t, learned.iter().cloned());
    let br = best(t, residual.iter().cloned());
    let entry = |c: &Option<String>| {
        let name = c.clone()?;
        // `best` picks only controllers that tracked on every seed
        let LoopOver::Tracked { tracking, lost, rmse_rad_kept, .. } = t.get(&name)?.get()? else { return None };
        let improvement = improvement.and_then(|i| i.get(&name)).and_then(Keyed::get).cloned();
        Some(Entry {
            name,
            tracking: (**tracking).clone(),
            lost: lost.clone(),
            rmse_rad_kept: rmse_rad_kept.clone(),
            improvement,
        })
    };
    let ratio = |a: &Option<String>| match (a.as_ref().and_then(|a| rmse(t, a)), mb.as_ref().and_then(|m| rmse(t, m))) {
        (Some(x), Some(y)) if y > 0.0 => Some(x / y),
        _ => None,
    };
    Verdict {
        best_learned: entry(&bl),
        best_residual: entry(&br),
        best_model_based: entry(&mb),
        oracle_rmse_rad: bound(t, "oracle"),
        static_oracle_rmse_rad: bound(t, "static_oracle"),
        ilc_rmse_rad: bound(t, "ilc"),
        learned_over_model_based_rmse: ratio(&bl),
        residual_over_model_based_rmse: ratio(&br),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Tracking;
    use crate::data::NJ;
    use crate::eval::over_seeds::{improvement_over, pooled_over, At, Worse};
    use crate::eval::results::{ByController, Diverged, Improvement, Pooled};
    use serde_json::{json, Value};

    const SEEDS: [u64; 2] = [1, 2];

    fn pooled(rmse: f64) -> Pooled {
        let tracking = Tracking {
            rmse_rad: rmse,
            rmse_rad_per_joint: [rmse; NJ],
            max_abs_rad: rmse,
            ee_rmse_mm: 1.0,
            ee_max_mm: 1.0,
            rms_command_nm: 1.0,
            rms_command_nm_per_joint: [1.0; NJ],
            feedforward_share: 0.5,
            ticks: 10,
            saturated_fraction: 0.0,
        };
        Pooled::Tracked { tracking, lost: 0, lost_references: Vec::new(), rmse_rad_kept: Some(rmse) }
    }

    #[test]
    fn the_best_of_each_side_and_the_ratio_of_their_rmse() {
        let diverged = Pooled::Diverged(Diverged {
            diverged: true,
            message: "m".into(),
            diverged_at_s: None,
            ticks_completed: None,
        });
        let seed = |k: f64| -> ByController<Pooled> {
            [
                ("rigid_body".to_string(), pooled(0.04 * k)),
                ("rigid_body_identified".to_string(), pooled(0.02 * k)),
                ("gp".to_string(), pooled(0.03 * k)),
                ("gp_residual".to_string(), pooled(0.01 * k)),
                ("tucker".to_string(), if k > 1.0 { diverged.clone() } else { pooled(0.001) }),
                ("oracle".to_string(), pooled(0.001 * k)),
            ]
            .into()
        };
        let (a, b) = (seed(1.0), seed(3.0));
        let at = At { field: "tracking", seeds: &SEEDS, worse: Worse::Larger };
        let t = pooled_over(&[&a, &b], at);
        let imp = |x: f64| -> ByController<Improvement> {
            [("gp_residual".to_string(), Improvement { over_best_model_based: Some(x), ..Improvement::default() })]
                .into()
        };
        let i = improvement_over(&[&imp(2.0), &imp(3.0)], at);
        let learned: Vec<String> = ["gp", "gp_residual", "tucker"].map(String::from).into();
        let v = json!(verdict(Some(&t), Some(&i), &learned, &["gp_residual".to_string()]));
        assert_eq!(v["best_model_based"]["name"], "rigid_body_identified");
        assert_eq!(v["best_learned"]["name"], "gp_residual", "tucker diverged on a seed: no RMSE to compare");
        assert!((v["best_learned"]["rmse_rad"].as_f64().unwrap() - 0.02).abs() < 1e-12);
        assert!((v["best_learned"]["rmse_rad_worst"].as_f64().unwrap() - 0.03).abs() < 1e-12);
        assert_eq!(v["best_learned"]["over_best_model_based"], 2.5);
        assert_eq!(v["best_learned"]["over_best_model_based_worst"], 2.0);
        assert!(v["best_learned"].get("over_best_model_based_std").is_none());
        assert!(v["best_learned"].get("over_base").is_none(), "a ratio it does not have");
        assert!((v["learned_over_model_based_rmse"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        assert!((v["oracle_rmse_rad"].as_f64().unwrap() - 0.002).abs() < 1e-12);
        assert_eq!(v["ilc_rmse_rad"], Value::Null, "a bound that did not run");
        let none = json!(verdict(None, None, &learned, &[]));
        assert_eq!(none["best_learned"], Value::Null);
        assert_eq!(none["learned_over_model_based_rmse"], Value::Null);
    }
}
