//! ILC's results ([`crate::eval::results::IlcResult`]) over seeds, by the
//! rules of [`crate::eval::over_seeds`]: its settings and the oracle's
//! figures are an [`Agg`] each (mean, `_std`, `_worst`: the largest), a
//! learning curve is the element-wise mean of the seeds' curves, and where
//! the seeds differ — curves of different lengths, a curve some seeds lack,
//! a reference or effect some seed did not run, a loop that diverged on some
//! seeds only — a [`Differ`] names the field and the seeds.

use std::collections::BTreeMap;

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;
use serde_json::Value;

use crate::eval::over_seeds::{over_maps, seeds_at, Agg, At, Cell, Differ, Keyed, ToCell};
use crate::eval::results::{EffectOff, EffectOffScore, IlcCurve, IlcResult};

/// A learning curve over seeds: the element-wise mean, none on any seed
/// (null), or where the seeds' curves differ.
#[derive(Clone, Debug)]
pub enum CurveOver {
    Mean(Vec<f64>),
    Null,
    Differ(Differ),
}

impl Serialize for CurveOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            CurveOver::Mean(c) => c.serialize(s),
            CurveOver::Null => s.serialize_none(),
            CurveOver::Differ(d) => d.serialize(s),
        }
    }
}

impl CurveOver {
    pub fn of(curves: &[Option<&Vec<f64>>], field: &str, seeds: &[u64]) -> CurveOver {
        if curves.iter().all(Option::is_none) {
            return CurveOver::Null;
        }
        let n = curves.first().copied().flatten().map_or(0, Vec::len);
        if curves.iter().all(|c| c.is_some_and(|c| c.len() == n)) {
            let cs: Vec<&Vec<f64>> = curves.iter().flatten().copied().collect();
            return CurveOver::Mean((0..n).map(|i| cs.iter().map(|c| c[i]).sum::<f64>() / cs.len() as f64).collect());
        }
        let lens: Vec<String> = curves.iter().map(|c| c.map_or("-".to_string(), |c| c.len().to_string())).collect();
        CurveOver::Differ(Differ {
            why: format!("arrays of lengths {} over {}", lens.join(", "), seeds_at(seeds, |_| true)),
            field: field.to_string(),
            per_seed: curves.iter().map(|c| serde_json::json!(c)).collect(),
        })
    }
}

/// A trial index that may be none (null on that seed).
impl ToCell for Option<usize> {
    fn cell(&self) -> Cell {
        self.map_or(Cell::Null, |x| Cell::Num(x as f64))
    }
}

/// [`IlcCurve`] over seeds.
#[derive(Clone, Debug)]
pub struct IlcCurveOver {
    pub rmse_rad_by_trial: CurveOver,
    pub diverged_trial: Agg,
}

impl IlcCurveOver {
    fn of(xs: &[&IlcCurve], at: At) -> IlcCurveOver {
        IlcCurveOver {
            rmse_rad_by_trial: curve(xs.iter().map(|x| Some(&x.rmse_rad_by_trial)).collect(), at, "rmse_rad_by_trial"),
            diverged_trial: at.agg("diverged_trial", xs.iter().map(|x| x.diverged_trial.cell()).collect()),
        }
    }
}

impl Serialize for IlcCurveOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        self.diverged_trial.write("diverged_trial", &mut m)?;
        m.serialize_entry("rmse_rad_by_trial", &self.rmse_rad_by_trial)?;
        m.end()
    }
}

fn curve(curves: Vec<Option<&Vec<f64>>>, at: At, name: &str) -> CurveOver {
    CurveOver::of(&curves, &format!("{}.{name}", at.field), at.seeds)
}

/// One reference with an effect off, over seeds: tracked on every seed,
/// diverged on every seed, or where they differ.
#[derive(Clone, Debug)]
pub enum EffectOffOver {
    Tracked { rmse_rad_by_trial: CurveOver, oracle_rmse_rad: Agg, over_oracle: Agg },
    Diverged { diverged_trial: Agg, oracle_diverged: Value },
    Differ(Differ),
}

impl EffectOffOver {
    fn of(xs: &[&EffectOffScore], at: At) -> EffectOffOver {
        let tracked: Vec<(&Vec<f64>, f64, f64)> = xs
            .iter()
            .filter_map(|x| match x {
                EffectOffScore::Tracked { rmse_rad_by_trial, oracle_rmse_rad, over_oracle } => {
                    Some((rmse_rad_by_trial, *oracle_rmse_rad, *over_oracle))
                }
                EffectOffScore::Diverged { .. } => None,
            })
            .collect();
        if tracked.len() == xs.len() {
            return EffectOffOver::Tracked {
                rmse_rad_by_trial: curve(tracked.iter().map(|t| Some(t.0)).collect(), at, "rmse_rad_by_trial"),
                oracle_rmse_rad: at.agg("oracle_rmse_rad", tracked.iter().map(|t| t.1.cell()).collect()),
                over_oracle: at.agg("over_oracle", tracked.iter().map(|t| t.2.cell()).collect()),
            };
        }
        if tracked.is_empty() {
            let (trials, oracle): (Vec<Cell>, Vec<bool>) = xs
                .iter()
                .filter_map(|x| match x {
                    EffectOffScore::Diverged { diverged_trial, oracle_diverged } => {
                        Some((diverged_trial.cell(), *oracle_diverged))
                    }
                    EffectOffScore::Tracked { .. } => None,
                })
                .unzip();
            let oracle_diverged = if oracle.iter().all(|o| *o == oracle[0]) {
                Value::Bool(oracle[0])
            } else {
                serde_json::json!(Differ {
                    why: format!("differs from the first seed's on {}", seeds_at(at.seeds, |i| oracle[i] != oracle[0])),
                    field: format!("{}.oracle_diverged", at.field),
                    per_seed: oracle.iter().map(|o| Value::Bool(*o)).collect(),
                })
            };
            return EffectOffOver::Diverged { diverged_trial: at.agg("diverged_trial", trials), oracle_diverged };
        }
        EffectOffOver::Differ(Differ {
            why: format!(
                "diverged on {}, not on the others",
                seeds_at(at.seeds, |i| matches!(xs[i], EffectOffScore::Diverged { .. }))
            ),
            field: at.field.to_string(),
            per_seed: xs.iter().map(|x| serde_json::json!(x)).collect(),
        })
    }
}

impl Serialize for EffectOffOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if let EffectOffOver::Differ(d) = self {
            return d.serialize(s);
        }
        let mut m = s.serialize_map(None)?;
        match self {
            EffectOffOver::Tracked { rmse_rad_by_trial, oracle_rmse_rad, over_oracle } => {
                oracle_rmse_rad.write("oracle_rmse_rad", &mut m)?;
                over_oracle.write("over_oracle", &mut m)?;
                m.serialize_entry("rmse_rad_by_trial", rmse_rad_by_trial)?;
            }
            EffectOffOver::Diverged { diverged_trial, oracle_diverged } => {
                diverged_trial.write("diverged_trial", &mut m)?;
                m.serialize_entry("oracle_diverged", oracle_diverged)?;
            }
            EffectOffOver::Differ(_) => unreachable!("serialized above"),
        }
        m.end()
    }
}

/// `ilc.effects_off.<effect>` over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct EffectOffOverSeeds {
    pub by_reference: BTreeMap<String, Keyed<EffectOffOver>>,
}

/// `ilc` of the report.
#[derive(Clone, Debug)]
pub struct IlcOver {
    pub trials: Agg,
    pub gain: Agg,
    pub lead_s: Agg,
    pub cutoff_hz: Agg,
    pub rmse_rad_by_trial: CurveOver,
    pub named_rmse_rad_by_trial: CurveOver,
    pub by_reference: BTreeMap<String, Keyed<IlcCurveOver>>,
    /// None where no seed switched effects off.
    pub effects_off: Option<Keyed<BTreeMap<String, Keyed<EffectOffOverSeeds>>>>,
}

impl Serialize for IlcOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("by_reference", &self.by_reference)?;
        self.cutoff_hz.write("cutoff_hz", &mut m)?;
        if let Some(e) = &self.effects_off {
            m.serialize_entry("effects_off", e)?;
        }
        self.gain.write("gain", &mut m)?;
        self.lead_s.write("lead_s", &mut m)?;
        m.serialize_entry("named_rmse_rad_by_trial", &self.named_rmse_rad_by_trial)?;
        m.serialize_entry("rmse_rad_by_trial", &self.rmse_rad_by_trial)?;
        self.trials.write("trials", &mut m)?;
        m.end()
    }
}

/// `ilc` over seeds: null where no seed ran ILC, a [`Differ`] where some did not.
pub fn ilc_over(per_seed: &[Option<&IlcResult>], at: At) -> Keyed<Option<IlcOver>> {
    if per_seed.iter().all(Option::is_none) {
        return Keyed::Over(None);
    }
    if per_seed.iter().any(Option::is_none) {
        return Keyed::Differ(Differ {
            why: format!("missing on {}", seeds_at(at.seeds, |i| per_seed[i].is_none())),
            field: at.field.to_string(),
            per_seed: per_seed.iter().map(|x| serde_json::json!(x)).collect(),
        });
    }
    let xs: Vec<&IlcResult> = per_seed.iter().flatten().copied().collect();
    let num = |name: &str, f: fn(&IlcResult) -> f64| at.agg(name, xs.iter().map(|x| f(x).cell()).collect());
    let effects: Vec<Option<&BTreeMap<String, EffectOff>>> = xs.iter().map(|x| x.effects_off.as_ref()).collect();
    let field = format!("{}.effects_off", at.field);
    let effects_off = if effects.iter().all(Option::is_none) {
        None
    } else if effects.iter().all(Option::is_some) {
        let maps: Vec<&BTreeMap<String, EffectOff>> = effects.iter().flatten().copied().collect();
        Some(Keyed::Over(over_maps(&maps, At { field: &field, ..at }, |es, at| {
            let refs: Vec<&BTreeMap<String, EffectOffScore>> = es.iter().map(|e| &e.by_reference).collect();
            let f = format!("{}.by_reference", at.field);
            EffectOffOverSeeds { by_reference: over_maps(&refs, At { field: &f, ..at }, EffectOffOver::of) }
        })))
    } else {
        Some(Keyed::Differ(Differ {
            why: format!("missing on {}", seeds_at(at.seeds, |i| effects[i].is_none())),
            field,
            per_seed: effects.iter().map(|x| serde_json::json!(x)).collect(),
        }))
    };
    let by_ref: Vec<&BTreeMap<String, IlcCurve>> = xs.iter().map(|x| &x.by_reference).collect();
    Keyed::Over(Some(IlcOver {
        trials: num("trials", |x| x.trials as f64),
        gain: num("gain", |x| x.gain),
        lead_s: num("lead_s", |x| x.lead_s),
        cutoff_hz: num("cutoff_hz", |x| x.cutoff_hz),
        rmse_rad_by_trial: curve(xs.iter().map(|x| x.rmse_rad_by_trial.as_ref()).collect(), at, "rmse_rad_by_trial"),
        named_rmse_rad_by_trial: curve(
            xs.iter().map(|x| x.named_rmse_rad_by_trial.as_ref()).collect(),
            at,
            "named_rmse_rad_by_trial",
        ),
        by_reference: over_maps(&by_ref, At { field: &format!("{}.by_reference", at.field), ..at }, IlcCurveOver::of),
        effects_off,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::over_seeds::Worse;
    use serde_json::json;

    const SEEDS: [u64; 2] = [7, 8];

    fn at() -> At<'static> {
        At { field: "ilc", seeds: &SEEDS, worse: Worse::Larger }
    }

    fn seed(curve: Vec<f64>, effect: Option<EffectOffScore>) -> IlcResult {
        IlcResult {
            trials: curve.len() - 1,
            gain: 0.5,
            lead_s: 0.01,
            cutoff_hz: 10.0,
            rmse_rad_by_trial: Some(curve.clone()),
            named_rmse_rad_by_trial: None,
            by_reference: BTreeMap::from([(
                "circle".to_string(),
                IlcCurve { rmse_rad_by_trial: curve, diverged_trial: None },
            )]),
            effects_off: effect.map(|e| {
                BTreeMap::from([(
                    "sticking".to_string(),
                    EffectOff { by_reference: BTreeMap::from([("circle".to_string(), e)]) },
                )])
            }),
        }
    }

    fn tracked(x: f64) -> EffectOffScore {
        EffectOffScore::Tracked { rmse_rad_by_trial: vec![x, x / 2.0], oracle_rmse_rad: x / 10.0, over_oracle: 5.0 }
    }

    #[test]
    fn curves_are_element_wise_means_and_settings_numbers() {
        let (a, b) = (seed(vec![1.0, 0.5], Some(tracked(1.0))), seed(vec![3.0, 1.5], Some(tracked(3.0))));
        let v = json!(ilc_over(&[Some(&a), Some(&b)], at()));
        assert_eq!(v["rmse_rad_by_trial"], json!([2.0, 1.0]));
        assert_eq!(v["named_rmse_rad_by_trial"], Value::Null);
        assert_eq!(v["trials"], 1.0);
        assert_eq!(v["gain_std"], 0.0);
        assert_eq!(v["by_reference"]["circle"]["rmse_rad_by_trial"], json!([2.0, 1.0]));
        assert_eq!(v["by_reference"]["circle"]["diverged_trial"], Value::Null);
        let e = &v["effects_off"]["sticking"]["by_reference"]["circle"];
        assert_eq!(e["oracle_rmse_rad_worst"], 0.3);
        assert_eq!(e["rmse_rad_by_trial"], json!([2.0, 1.0]));
    }

    #[test]
    fn seeds_that_differ_are_named_not_substituted() {
        // the old aggregation took the first seed's curve when lengths differed
        let diverged = EffectOffScore::Diverged { diverged_trial: Some(3), oracle_diverged: false };
        let (a, b) = (seed(vec![1.0, 0.5], Some(tracked(1.0))), seed(vec![3.0, 1.5, 1.0], Some(diverged)));
        let v = json!(ilc_over(&[Some(&a), Some(&b)], at()));
        assert_eq!(v["rmse_rad_by_trial"]["seeds_differ"], "arrays of lengths 2, 3 over seed(s) 7, 8 (of 2 seeds)");
        assert_eq!(v["rmse_rad_by_trial"]["field"], "ilc.rmse_rad_by_trial");
        assert_eq!(v["trials_worst"], 2.0);
        let e = &v["effects_off"]["sticking"]["by_reference"]["circle"];
        assert_eq!(e["seeds_differ"], "diverged on seed(s) 8 (of 2 seeds), not on the others");
        assert_eq!(e["field"], "ilc.effects_off.sticking.by_reference.circle");
        assert!(crate::eval::thresholds::lookup(&v, "effects_off.sticking.by_reference.circle.over_oracle").is_none());
        // a seed without ILC, and one without the effects switched off
        let c = seed(vec![1.0, 0.5], None);
        let v = json!(ilc_over(&[Some(&a), None], at()));
        assert_eq!(v["seeds_differ"], "missing on seed(s) 8 (of 2 seeds)");
        let v = json!(ilc_over(&[Some(&a), Some(&c)], at()));
        assert_eq!(v["effects_off"]["seeds_differ"], "missing on seed(s) 8 (of 2 seeds)");
        assert_eq!(json!(ilc_over(&[None, None], at())), Value::Null);
    }
}
