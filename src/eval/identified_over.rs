//! The identified baselines ([`IdentifiedResult`]) and the training data's
//! sizes ([`DataSummary`]) over seeds, field by field by the rules of
//! [`crate::eval::over_fields`]: parameters per joint as element-wise means,
//! the selection grids element by element, the delay search's curve point
//! by point, a friction form or source that validation picked differently
//! on some seed a `seeds_differ` naming the field and the seeds.

use crate::control::baselines::FrictionCompensation;
use crate::control::delay::DelayFit;
use crate::control::friction::{FrictionForm, FrictionTerms};
use crate::control::identified::{IdentifiedModel, IdentifiedSource};
use crate::control::identify::{Candidate, ConstraintEffect, Fallback, Scored, Selection};
use crate::control::physical::Projection;
use crate::data::NJ;
use crate::eval::over_fields::{Over, Path};
use crate::eval::results::{BaselineSelection, DataSummary, IdentifiedResult, PreviewResult};
use crate::over_struct;

over_struct! {
    /// [`FrictionTerms`] over seeds.
    FrictionTerms => FrictionTermsOver {
        form: FrictionForm, viscous: [f64; NJ], coulomb: [f64; NJ], stribeck: [f64; NJ],
        stribeck_velocity: f64, offset: [f64; NJ], smoothing_velocity: f64,
    }
}

over_struct! {
    /// `identified.rigid_body_friction`.
    FrictionCompensation => FrictionCompensationOver { #[flatten] terms: FrictionTerms, rows: usize }
}

over_struct! {
    /// `identified.rigid_body_identified`.
    IdentifiedModel => IdentifiedModelOver {
        source: IdentifiedSource, mass: [f64; NJ], nominal_mass: [f64; NJ], armature: [f64; NJ],
        #[flatten] friction: FrictionTerms, rows: usize, train_nmse: f64, link_consistency: [f64; NJ],
    }
}

over_struct! {
    /// A candidate of the identification's grid over seeds.
    Candidate => CandidateOver { ridge: f64, friction: FrictionForm, stribeck_velocity: Option<f64> }
}

over_struct! {
    /// A grid entry and its score over seeds.
    Scored => ScoredOver { #[flatten] candidate: Candidate, validation_nmse: f64 }
}

over_struct! {
    /// What the physical constraint changed over seeds (the links it
    /// changed: the same list on every seed, or named).
    Projection => ProjectionOver {
        #[label] links_not_physical: Vec<usize>, negative_coefficients: usize, iterations: usize,
    }
}

over_struct! {
    /// The constraint's effect over seeds.
    ConstraintEffect => ConstraintEffectOver {
        #[flatten] projection: Projection, train_nmse_unconstrained: f64, train_nmse: f64,
        validation_nmse_unconstrained: f64, validation_nmse: f64,
    }
}

over_struct! {
    /// One baseline's selection over seeds.
    Selection => SelectionOver {
        chosen: Candidate, train_nmse: f64, validation_nmse: f64, grid: Vec<Scored>,
        constraint: Option<ConstraintEffect>, train_rows: usize, validation_rows: usize,
    }
}

over_struct! {
    /// The fallback over seeds.
    Fallback => FallbackOver {
        used: bool, least_squares_validation_nmse: f64, description_with_friction_validation_nmse: f64,
        reason: String,
    }
}

over_struct! {
    /// The delay search over seeds (its curve point by point).
    DelayFit => DelayFitOver { delay_s: f64, curve: Vec<(f64, f64)>, rows: usize }
}

over_struct! {
    /// `identified.preview`.
    PreviewResult => PreviewOver {
        preview_s: f64, auto: bool, delay_search: Option<DelayFit>, plant_lag_s: Option<f64>,
    }
}

over_struct! {
    /// `identified.selection`.
    BaselineSelection => BaselineSelectionOver {
        rigid_body_friction: Selection, rigid_body_identified: Selection, fallback: Fallback,
    }
}

over_struct! {
    /// `identified` of the report.
    IdentifiedResult => IdentifiedOver {
        rigid_body_friction: FrictionCompensation, rigid_body_identified: IdentifiedModel,
        residual_base: &'static str, selection: BaselineSelection, preview: PreviewResult,
    }
}

over_struct! {
    /// `data` of the report: the sizes as means over seeds, the held-out
    /// episodes the same list on every seed or named.
    DataSummary => DataOver {
        rows: usize, episodes: usize, train_rows: usize, validation_rows: usize, test_rows: usize,
        #[label] validation_episodes: Vec<u32>, #[label] test_episodes: Vec<u32>,
    }
}

/// `identified` over the seeds `seeds` (one result each, in order).
pub fn identified_over(per_seed: &[&IdentifiedResult], seeds: &[u64]) -> IdentifiedOver {
    IdentifiedResult::over(per_seed, &Path::new("identified", seeds))
}

/// `data` over the seeds `seeds`.
pub fn data_over(per_seed: &[&DataSummary], seeds: &[u64]) -> DataOver {
    DataSummary::over(per_seed, &Path::new("data", seeds))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    const SEEDS: [u64; 2] = [7, 8];

    fn terms(form: FrictionForm, viscous: f64) -> FrictionTerms {
        FrictionTerms {
            form,
            viscous: [viscous; NJ],
            coulomb: [1.0; NJ],
            stribeck: [0.0; NJ],
            stribeck_velocity: 0.1,
            offset: [0.0; NJ],
            smoothing_velocity: 0.02,
        }
    }

    #[test]
    fn numbers_get_mean_std_and_worst_arrays_their_means_and_flattened_fields_their_place() {
        let a = FrictionCompensation { terms: terms(FrictionForm::Stribeck, 1.0), rows: 100 };
        let b = FrictionCompensation { terms: terms(FrictionForm::Stribeck, 3.0), rows: 300 };
        let v = json!(FrictionCompensation::over(&[&a, &b], &Path::new("f", &SEEDS)));
        assert_eq!(v["rows"], 200.0);
        assert_eq!(v["rows_std"], 100.0);
        assert_eq!(v["rows_worst"], 300.0);
        assert_eq!(v["viscous"], json!(vec![2.0; NJ]), "per joint: the element-wise mean alone");
        assert_eq!(v["form"], "stribeck", "a label every seed has");
        assert_eq!(v["stribeck_velocity_std"], 0.0);
        assert!(v.get("terms").is_none(), "flattened as serde flattens it per seed");
        // the same keys as a seed's own
        let mut keys: Vec<String> = v.as_object().unwrap().keys().filter(|k| !k.ends_with("_std")).cloned().collect();
        keys.retain(|k| !k.ends_with("_worst"));
        let mut own: Vec<String> = json!(a).as_object().unwrap().keys().cloned().collect();
        keys.sort();
        own.sort();
        assert_eq!(keys, own);
    }

    #[test]
    fn a_form_or_an_optional_number_that_differs_is_named_not_the_first_seeds() {
        let c = |friction, stribeck_velocity| Candidate { ridge: 0.1, friction, stribeck_velocity };
        let a = Scored { candidate: c(FrictionForm::Stribeck, Some(0.05)), validation_nmse: 1.0 };
        let b = Scored { candidate: c(FrictionForm::ViscousCoulomb, None), validation_nmse: 2.0 };
        let v = json!(Vec::<Scored>::over(&[&vec![a.clone()], &vec![b.clone()]], &Path::new("g", &SEEDS)));
        assert_eq!(v[0]["friction"]["seeds_differ"], "differs from the first seed's on seed(s) 8 (of 2 seeds)");
        assert_eq!(v[0]["friction"]["field"], "g[0].friction");
        assert_eq!(v[0]["friction"]["per_seed"], json!(["stribeck", "viscous_coulomb"]));
        assert_eq!(v[0]["stribeck_velocity"]["seeds_differ"], "not a number on seed(s) 8 (of 2 seeds)");
        assert_eq!(v[0]["stribeck_velocity"]["per_seed"], json!([0.05, null]));
        assert!(v[0].get("stribeck_velocity_std").is_none());
        assert_eq!(v[0]["validation_nmse_worst"], 2.0);
        // null on every seed stays null, without _std
        let n = Scored { candidate: c(FrictionForm::ViscousCoulomb, None), validation_nmse: 2.0 };
        let w = json!(Scored::over(&[&n, &n], &Path::new("s", &SEEDS)));
        assert_eq!(w["stribeck_velocity"], serde_json::Value::Null);
        assert!(w.get("stribeck_velocity_std").is_none());
        // grids of different lengths: named, each seed's kept
        let v = json!(Vec::<Scored>::over(&[&vec![a.clone(), a.clone()], &vec![b]], &Path::new("g", &SEEDS)));
        assert_eq!(v["seeds_differ"], "arrays of lengths 2, 1 over the seeds");
        assert_eq!(v["per_seed"].as_array().unwrap().len(), 2);
        // a gate over such a metric finds no number
        assert!(crate::eval::thresholds::lookup(&v, "0.validation_nmse").is_none());
    }

    #[test]
    fn a_delay_search_on_some_seeds_only_and_curves_point_by_point() {
        let fit = |d: f64| DelayFit { delay_s: d, curve: vec![(0.0, 2.0 * d), (0.002, d)], rows: 10 };
        let p = |delay_search| PreviewResult { preview_s: 0.01, auto: true, delay_search, plant_lag_s: None };
        let v = json!(PreviewResult::over(&[&p(Some(fit(1.0))), &p(Some(fit(3.0)))], &Path::new("p", &SEEDS)));
        assert_eq!(v["delay_search"]["curve"], json!([[0.0, 4.0], [0.002, 2.0]]));
        assert_eq!(v["delay_search"]["delay_s_worst"], 3.0);
        assert_eq!(v["plant_lag_s"], serde_json::Value::Null);
        let v = json!(PreviewResult::over(&[&p(Some(fit(1.0))), &p(None)], &Path::new("p", &SEEDS)));
        assert_eq!(v["delay_search"]["seeds_differ"], "not an object on seed(s) 8 (of 2 seeds)");
        assert_eq!(v["delay_search"]["field"], "p.delay_search");
        let v = json!(PreviewResult::over(&[&p(None), &p(Some(fit(1.0)))], &Path::new("p", &SEEDS)));
        assert_eq!(v["delay_search"]["seeds_differ"], "differs from the first seed's on seed(s) 8 (of 2 seeds)");
    }

    #[test]
    fn data_sizes_are_means_and_held_out_episodes_the_same_list_or_named() {
        let d = |rows, test_episodes: Vec<u32>| DataSummary {
            rows,
            episodes: 4,
            train_rows: rows / 2,
            validation_rows: 1,
            test_rows: 1,
            validation_episodes: vec![1],
            test_episodes,
        };
        let v = json!(data_over(&[&d(100, vec![2, 3]), &d(200, vec![2, 4])], &SEEDS));
        assert_eq!(v["rows"], 150.0, "not the first seed's 100");
        assert_eq!(v["rows_worst"], 200.0);
        assert_eq!(v["validation_episodes"], json!([1]));
        assert_eq!(v["test_episodes"]["seeds_differ"], "differs from the first seed's on seed(s) 8 (of 2 seeds)");
        assert_eq!(v["test_episodes"]["field"], "data.test_episodes");
    }
}
