//! Scoring shared by the phases of a seed: which controllers a run has (by
//! role), the pooled tracking figures over references, the RMSE ratios
//! between controllers, and the offline nMSE entry of the report.

use std::collections::BTreeMap;

use crate::control::Tracking;
use crate::data::metrics::{mean, nmse_percent};
use crate::data::NJ;
use crate::eval::plan::RunPlan;
use crate::eval::results::{ByController, Improvement, Nmse};
use crate::learn::ModelKind;

/// A learned controller: a kind fitted here or an external model, and
/// whether it learns the residual over the parametric base.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Learned {
    pub source: Source,
    pub residual: bool,
}

/// Where a learned controller's model comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// A kind fitted by the harness on the seed's training episodes.
    Fitted(ModelKind),
    /// `[[models.external]]` entry `index`, named `name`.
    External { index: usize, name: String },
}

impl Learned {
    pub fn name(&self) -> String {
        match &self.source {
            Source::External { name, .. } => name.clone(),
            Source::Fitted(kind) if self.residual => format!("{}_residual", kind.name()),
            Source::Fitted(kind) => kind.name().to_string(),
        }
    }

    /// The fitted kind (None for an external model).
    pub fn kind(&self) -> Option<ModelKind> {
        match self.source {
            Source::Fitted(k) => Some(k),
            Source::External { .. } => None,
        }
    }
}

/// The learned controllers of a plan, in report order (plain kinds, then
/// residuals, then external models).
pub fn learned(plan: &RunPlan) -> Vec<Learned> {
    learned_of(plan.models)
}

/// The learned controllers of a `[models]` section, in report order.
pub fn learned_of(models: &crate::learn::params::ModelsSection) -> Vec<Learned> {
    let fit = &models.fit;
    let mut v: Vec<Learned> = fit.iter().map(|&k| Learned { source: Source::Fitted(k), residual: false }).collect();
    if models.residual {
        v.extend(fit.iter().map(|&k| Learned { source: Source::Fitted(k), residual: true }));
    }
    v.extend(models.external.iter().enumerate().map(|(index, e)| Learned {
        source: Source::External { index, name: e.name.clone() },
        residual: e.residual(),
    }));
    v
}

/// Every controller of a plan, by role: pd, gravity, rigid_body,
/// rigid_body_friction, rigid_body_identified (those configured), the
/// learned ones, then the bounds static_oracle, ilc, oracle (those configured).
pub fn controller_names(baselines: &[String], learned: &[Learned]) -> Vec<String> {
    let on = |b: &&str| baselines.iter().any(|x| x == *b);
    let bound = |b: &&str| crate::control::BOUNDS.contains(b);
    let mut v: Vec<String> =
        crate::control::BASELINES.iter().filter(|b| on(b) && !bound(b)).map(|b| b.to_string()).collect();
    v.extend(learned.iter().map(Learned::name));
    v.extend(crate::control::BOUNDS.iter().filter(|b| on(b)).map(|b| b.to_string()));
    v
}

/// The offline score of predictions against targets (% of `var`).
pub fn nmse(pred: &[f64], target: &[f64], var: &[f64; NJ]) -> Nmse {
    let n = nmse_percent(pred, target, var);
    Nmse { nmse_mean: mean(&n), nmse_per_joint: n }
}

/// Pools per-reference tracking figures (weighted by ticks).
pub fn pool(ts: &[&Tracking]) -> Tracking {
    let n: f64 = ts.iter().map(|t| t.ticks as f64).sum::<f64>().max(1.0);
    let ms = |f: &dyn Fn(&Tracking) -> f64| (ts.iter().map(|t| t.ticks as f64 * f(t).powi(2)).sum::<f64>() / n).sqrt();
    Tracking {
        rmse_rad: ms(&|t| t.rmse_rad),
        rmse_rad_per_joint: std::array::from_fn(|j| ms(&|t| t.rmse_rad_per_joint[j])),
        max_abs_rad: ts.iter().map(|t| t.max_abs_rad).fold(0.0, f64::max),
        ee_rmse_mm: ms(&|t| t.ee_rmse_mm),
        ee_max_mm: ts.iter().map(|t| t.ee_max_mm).fold(0.0, f64::max),
        rms_command_nm: ms(&|t| t.rms_command_nm),
        rms_command_nm_per_joint: std::array::from_fn(|j| ms(&|t| t.rms_command_nm_per_joint[j])),
        feedforward_share: ts.iter().map(|t| t.ticks as f64 * t.feedforward_share).sum::<f64>() / n,
        saturated_fraction: ts.iter().map(|t| t.ticks as f64 * t.saturated_fraction).sum::<f64>() / n,
        ticks: ts.iter().map(|t| t.ticks).sum(),
    }
}

/// RMSE ratios (bigger is better) of every controller over the baselines; a
/// controller that diverged on any reference gets 0 (it did not track). A
/// learned `<kind>_residual` also gets `over_base`: over `residual_base`, the
/// controller whose feedforward it adds to (1 exactly for a residual of zero).
/// Every learned controller gets `static_headroom_share`, the share of the
/// static headroom it captured: (RMSE_base − RMSE) / (RMSE_base −
/// RMSE_static_oracle), base = `residual_base` for a residual,
/// `rigid_body_identified` for a plain model (1: as good as the true static
/// inverse, 0: no better than its base, negative: worse than it; absent
/// when the static oracle does not beat the base or a controller diverged).
/// The bounds static_oracle and ilc get `over_rigid_body_identified` only.
/// `learned` names the learned controllers, `residual` those of them that
/// learn on top of `residual_base`.
pub fn improvements(
    rmse: &BTreeMap<String, Option<f64>>,
    learned: &[String],
    residual: &[String],
    residual_base: &str,
) -> ByController<Improvement> {
    let base = |n: &str| rmse.get(n).copied().flatten();
    let best_model_based = crate::control::MODEL_BASED
        .iter()
        .filter_map(|n| base(n))
        .fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.min(v))));
    let mut out = ByController::new();
    for (name, me) in rmse {
        if name == "pd" || name == "oracle" {
            continue;
        }
        let mut e = Improvement::default();
        if crate::control::BOUNDS.contains(&name.as_str()) {
            if let (Some(b), Some(m)) = (base("rigid_body_identified"), me) {
                e.over_rigid_body_identified = Some(b / m);
            }
            out.insert(name.clone(), e);
            continue;
        }
        let is_learned = learned.contains(name);
        // a controller that diverged improves on nothing: 0
        let ratio = |b: Option<f64>| b.map(|b| me.map_or(0.0, |m| b / m));
        e.over_pd = ratio(base("pd"));
        e.over_gravity = ratio(base("gravity"));
        if is_learned || name == "rigid_body_friction" || name == "rigid_body_identified" {
            e.over_rigid_body = ratio(base("rigid_body"));
        }
        if is_learned {
            e.over_rigid_body_friction = ratio(base("rigid_body_friction"));
            e.over_rigid_body_identified = ratio(base("rigid_body_identified"));
            e.over_best_model_based = ratio(best_model_based);
            if residual.contains(name) {
                e.over_base = ratio(base(residual_base));
            }
            if let (Some(o), Some(m)) = (base("oracle"), me) {
                e.oracle_ratio = Some(m / o);
            }
            let own_base = if residual.contains(name) { residual_base } else { "rigid_body_identified" };
            e.static_headroom_share = headroom_share(base(own_base), *me, base("static_oracle"));
        }
        out.insert(name.clone(), e);
    }
    out
}

/// (RMSE_base − RMSE) / (RMSE_base − RMSE_static_oracle), when the static
/// oracle beats the base and every figure is there.
pub fn headroom_share(base: Option<f64>, me: Option<f64>, static_oracle: Option<f64>) -> Option<f64> {
    let (b, m, s) = (base?, me?, static_oracle?);
    (b - s > 0.0).then(|| (b - m) / (b - s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_diverged_controller_improves_on_nothing_and_ratios_are_rmse_over_rmse() {
        let rmse: BTreeMap<String, Option<f64>> = [
            ("pd", Some(0.2)),
            ("gravity", Some(0.05)),
            ("rigid_body", Some(0.04)),
            ("rigid_body_friction", Some(0.02)),
            ("tucker", None),
            ("linear", Some(0.01)),
            ("linear_residual", Some(0.008)),
            ("oracle", Some(0.002)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let v = improvements(
            &rmse,
            &["tucker".into(), "linear".into(), "linear_residual".into()],
            &["linear_residual".into()],
            "rigid_body",
        );
        let t = &v["tucker"];
        for (k, r) in [
            ("over_pd", t.over_pd),
            ("over_gravity", t.over_gravity),
            ("over_rigid_body", t.over_rigid_body),
            ("over_rigid_body_friction", t.over_rigid_body_friction),
            ("over_best_model_based", t.over_best_model_based),
        ] {
            assert_eq!(r, Some(0.0), "diverged tucker: {k}");
        }
        assert!(t.oracle_ratio.is_none(), "no oracle ratio for a controller that did not track");
        let l = &v["linear"];
        assert!((l.over_pd.unwrap() - 20.0).abs() < 1e-12);
        assert!((l.over_best_model_based.unwrap() - 2.0).abs() < 1e-12, "the better of rb and rbf");
        assert!((l.oracle_ratio.unwrap() - 5.0).abs() < 1e-12);
        assert!(l.over_base.is_none(), "a plain model has no base");
        assert!((v["linear_residual"].over_base.unwrap() - 5.0).abs() < 1e-12, "over rigid_body, its base");
        // baselines get only the ratios that describe them; pd and the oracle none
        assert!(v["rigid_body"].over_best_model_based.is_none());
        assert!((v["rigid_body_friction"].over_rigid_body.unwrap() - 2.0).abs() < 1e-12);
        assert!(!v.contains_key("pd") && !v.contains_key("oracle"));
    }
}
