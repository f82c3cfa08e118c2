//! Combines the one typed per-seed section aggregated in its JSON shape
//! (identified: parameters, grids and curves whose shape is the report's;
//! the other sections go through [`crate::eval::over_seeds`],
//! [`crate::eval::offline_over`] and [`crate::eval::ilc_over`]) by the same rules: every number becomes the mean over seeds, with
//! `<key>_std` (population standard deviation) and `<key>_worst` beside it
//! — the largest value for errors, the smallest for improvements. Number
//! arrays become element-wise means, other arrays are combined element by
//! element. A controller that diverged on any seed stays marked as
//! diverged, with the number of seeds it diverged on and which. A string, boolean or
//! null is kept where every seed has the same. Where the seeds' values
//! differ — a number on some seeds and not on others, arrays of different
//! lengths, a key some seeds lack, a label that is not the same on every
//! seed — nothing is substituted: the value is `{"seeds_differ": "<why,
//! naming the seeds>", "field": "<its path>", "per_seed": [each seed's
//! value]}`, which a gate reads as no number (and names). Reads only
//! finished values.

use serde_json::{json, Map, Value};

use crate::data::metrics::mean;
use crate::eval::over_seeds::{seeds_at, At, Differ, Worse};

/// The value put where the seeds' values differ: why, where, and each
/// seed's value (null where it has none).
fn seeds_differ(why: String, at: At, values: &[Option<&Value>]) -> Value {
    let per_seed = values.iter().map(|v| v.cloned().unwrap_or(Value::Null)).collect();
    json!(Differ { why, field: at.field.to_string(), per_seed })
}

fn some<'a>(values: &[&'a Value]) -> Vec<Option<&'a Value>> {
    values.iter().map(|v| Some(*v)).collect()
}

/// The seeds (their numbers) for which `has` is false.
fn seeds_where(values: &[&Value], at: At, has: impl Fn(&Value) -> bool) -> String {
    seeds_at(at.seeds, |i| !has(values[i]))
}

/// Aggregates `values` (one per seed of `at.seeds`, same shape) found at
/// `at.field`; `at.worse` picks the direction of `_worst`.
pub fn aggregate(values: &[&Value], at: At) -> Value {
    let Some(first) = values.first() else { return Value::Null };
    let child = |name: &str| format!("{}.{name}", at.field);
    if values.iter().all(|v| v.is_number()) {
        let xs: Vec<f64> = values.iter().filter_map(|v| v.as_f64()).collect();
        return json!(mean(&xs));
    }
    if values.iter().any(|v| v.is_number()) {
        return seeds_differ(
            format!("not a number on {}", seeds_where(values, at, Value::is_number)),
            at,
            &some(values),
        );
    }
    if let Some(arr) = first.as_array() {
        let n = arr.len();
        if values.iter().any(|v| v.as_array().is_none_or(|a| a.len() != n)) {
            let lens: Vec<String> =
                values.iter().map(|v| v.as_array().map_or("-".to_string(), |a| a.len().to_string())).collect();
            return seeds_differ(format!("arrays of lengths {} over the seeds", lens.join(", ")), at, &some(values));
        }
        let all_numeric = values.iter().all(|v| v.as_array().is_some_and(|a| a.iter().all(Value::is_number)));
        if all_numeric {
            let out: Vec<f64> =
                (0..n).map(|i| mean(&values.iter().filter_map(|v| v[i].as_f64()).collect::<Vec<_>>())).collect();
            return json!(out);
        }
        return Value::Array(
            (0..n)
                .map(|i| {
                    let field = format!("{}[{i}]", at.field);
                    aggregate(&values.iter().map(|v| &v[i]).collect::<Vec<_>>(), At { field: &field, ..at })
                })
                .collect(),
        );
    }
    if first.is_object() {
        let diverged: Vec<(&&Value, &u64)> =
            values.iter().zip(at.seeds).filter(|(v, _)| v.get("diverged").is_some()).collect();
        if let Some((first_diverged, _)) = diverged.first() {
            let mut d = (**first_diverged).clone();
            d["seeds_diverged"] = json!(diverged.len());
            d["diverged_on_seeds"] = json!(diverged.iter().map(|(_, id)| **id).collect::<Vec<_>>());
            return d;
        }
        if values.iter().any(|v| !v.is_object()) {
            return seeds_differ(
                format!("not an object on {}", seeds_where(values, at, Value::is_object)),
                at,
                &some(values),
            );
        }
        let mut out = Map::new();
        let mut keys: Vec<&String> = values.iter().flat_map(|v| v.as_object().expect("objects").keys()).collect();
        keys.sort();
        keys.dedup();
        for k in keys {
            let field = child(k);
            let at_k = At { field: &field, ..at };
            let children: Vec<&Value> = values.iter().filter_map(|v| v.get(k)).collect();
            if children.len() != values.len() {
                let why = format!("missing on {}", seeds_where(values, at, |v| v.get(k).is_some()));
                out.insert(k.clone(), seeds_differ(why, at_k, &values.iter().map(|v| v.get(k)).collect::<Vec<_>>()));
                continue;
            }
            out.insert(k.clone(), aggregate(&children, at_k));
            if children.iter().all(|v| v.is_number()) {
                let xs: Vec<f64> = children.iter().filter_map(|v| v.as_f64()).collect();
                let m = mean(&xs);
                let std = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
                let worst = match at.worse {
                    Worse::Smaller => xs.iter().copied().fold(f64::INFINITY, f64::min),
                    Worse::Larger => xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                };
                out.insert(format!("{k}_std"), json!(std));
                out.insert(format!("{k}_worst"), json!(worst));
            }
        }
        return Value::Object(out);
    }
    // a string, boolean or null: the same on every seed, or named
    if values.iter().all(|v| v == first) {
        return (*first).clone();
    }
    seeds_differ(
        format!("differs from the first seed's on {}", seeds_where(values, at, |v| v == *first)),
        at,
        &some(values),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEEDS: [u64; 2] = [7, 8];

    fn at(worse: Worse) -> At<'static> {
        At { field: "ilc", seeds: &SEEDS, worse }
    }

    #[test]
    fn numbers_get_mean_std_and_worst() {
        let a = json!({"x": {"rmse": 1.0, "v": [1.0, 3.0]}, "s": "a"});
        let b = json!({"x": {"rmse": 3.0, "v": [3.0, 5.0]}, "s": "a"});
        let g = aggregate(&[&a, &b], at(Worse::Larger));
        assert_eq!(g["x"]["rmse"], 2.0);
        assert_eq!(g["x"]["rmse_std"], 1.0);
        assert_eq!(g["x"]["rmse_worst"], 3.0);
        assert_eq!(g["x"]["v"], json!([2.0, 4.0]));
        assert_eq!(g["s"], "a", "a label every seed has");
        let g = aggregate(&[&a, &b], at(Worse::Smaller));
        assert_eq!(g["x"]["rmse_worst"], 1.0);
    }

    #[test]
    fn a_label_that_differs_is_named_not_the_first_seeds() {
        // the old aggregation wrote seed 7's friction form as the run's
        let a = json!({"form": "stribeck", "grid": [{"friction": "viscous", "score": 1.0}], "on": true});
        let b = json!({"form": "viscous", "grid": [{"friction": "viscous", "score": 3.0}], "on": true});
        let g = aggregate(&[&a, &b], at(Worse::Larger));
        assert_eq!(g["form"]["seeds_differ"], "differs from the first seed's on seed(s) 8 (of 2 seeds)");
        assert_eq!(g["form"]["field"], "ilc.form");
        assert_eq!(g["form"]["per_seed"], json!(["stribeck", "viscous"]));
        assert_eq!(g["on"], true);
        // arrays of objects element by element
        assert_eq!(g["grid"][0]["friction"], "viscous");
        assert_eq!(g["grid"][0]["score"], 2.0);
        assert_eq!(g["grid"][0]["score_worst"], 3.0);
    }

    #[test]
    fn a_divergence_on_any_seed_is_kept() {
        let a = json!({"c": {"rmse": 1.0}});
        let b = json!({"c": {"diverged": true, "message": "m"}});
        let g = aggregate(&[&a, &b], at(Worse::Larger));
        assert_eq!(g["c"]["diverged"], true);
        assert_eq!(g["c"]["seeds_diverged"], 1);
        assert_eq!(g["c"]["diverged_on_seeds"], json!([8]));
    }

    #[test]
    fn seeds_of_different_shapes_are_named_not_substituted() {
        let a = json!({"x": 1.0, "c": [1.0, 2.0], "k": 3.0, "o": {"y": 1.0}});
        let b = json!({"x": null, "c": [1.0], "o": {"y": 2.0, "z": 5.0}});
        let g = aggregate(&[&a, &b], at(Worse::Larger));
        assert_eq!(g["x"]["seeds_differ"], "not a number on seed(s) 8 (of 2 seeds)");
        assert_eq!(g["x"]["field"], "ilc.x");
        assert!(g["x_std"].is_null() && g["x_worst"].is_null());
        assert_eq!(g["c"]["seeds_differ"], "arrays of lengths 2, 1 over the seeds");
        assert_eq!(g["k"]["seeds_differ"], "missing on seed(s) 8 (of 2 seeds)");
        assert_eq!(g["o"]["z"]["field"], "ilc.o.z");
        assert_eq!(g["k"]["per_seed"], json!([3.0, null]), "each seed's value kept");
        assert_eq!(g["c"]["per_seed"], json!([[1.0, 2.0], [1.0]]));
        assert_eq!(g["o"]["y"], 1.5);
        assert_eq!(g["o"]["z"]["seeds_differ"], "missing on seed(s) 7 (of 2 seeds)", "a key only a later seed has");
        // a gate over such a metric finds no number
        assert!(crate::eval::thresholds::lookup(&g, "x").is_none());
    }
}
