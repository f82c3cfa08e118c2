//! Combines the per-seed report values of a run: every number becomes the
//! mean over seeds, with `<key>_std` (population standard deviation) and
//! `<key>_worst` beside it — the largest value for errors, the smallest for
//! improvements (`improvement.*`). Number arrays become element-wise means. A
//! controller that diverged on any seed stays marked as diverged, with the
//! number of seeds it diverged on. Strings and other values are taken from the
//! first seed. Reads only finished values.

use serde_json::{json, Map, Value};

use crate::data::metrics::mean;

/// Aggregates `values` (one per seed, same shape). `smaller_is_worse` picks
/// the direction of `_worst`.
pub fn aggregate(values: &[&Value], smaller_is_worse: bool) -> Value {
    let Some(first) = values.first() else { return Value::Null };
    if values.iter().all(|v| v.is_number()) {
        let xs: Vec<f64> = values.iter().filter_map(|v| v.as_f64()).collect();
        return json!(mean(&xs));
    }
    if let Some(arr) = first.as_array() {
        let n = arr.len();
        let all_numeric =
            values.iter().all(|v| v.as_array().is_some_and(|a| a.len() == n && a.iter().all(Value::is_number)));
        if all_numeric && n > 0 {
            let out: Vec<f64> =
                (0..n).map(|i| mean(&values.iter().filter_map(|v| v[i].as_f64()).collect::<Vec<_>>())).collect();
            return json!(out);
        }
        return (*first).clone();
    }
    if first.is_object() {
        let diverged: Vec<&&Value> = values.iter().filter(|v| v.get("diverged").is_some()).collect();
        if !diverged.is_empty() {
            let mut d = (**diverged[0]).clone();
            d["seeds_diverged"] = json!(diverged.len());
            return d;
        }
        let mut out = Map::new();
        let obj = first.as_object().expect("object");
        for k in obj.keys() {
            let children: Vec<&Value> = values.iter().filter_map(|v| v.get(k)).collect();
            if children.len() != values.len() {
                out.insert(k.clone(), obj[k].clone());
                continue;
            }
            out.insert(k.clone(), aggregate(&children, smaller_is_worse));
            if children.iter().all(|v| v.is_number()) {
                let xs: Vec<f64> = children.iter().filter_map(|v| v.as_f64()).collect();
                let m = mean(&xs);
                let std = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
                let worst = if smaller_is_worse {
                    xs.iter().copied().fold(f64::INFINITY, f64::min)
                } else {
                    xs.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                };
                out.insert(format!("{k}_std"), json!(std));
                out.insert(format!("{k}_worst"), json!(worst));
            }
        }
        return Value::Object(out);
    }
    (*first).clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_get_mean_std_and_worst() {
        let a = json!({"x": {"rmse": 1.0, "v": [1.0, 3.0]}, "s": "a"});
        let b = json!({"x": {"rmse": 3.0, "v": [3.0, 5.0]}, "s": "b"});
        let g = aggregate(&[&a, &b], false);
        assert_eq!(g["x"]["rmse"], 2.0);
        assert_eq!(g["x"]["rmse_std"], 1.0);
        assert_eq!(g["x"]["rmse_worst"], 3.0);
        assert_eq!(g["x"]["v"], json!([2.0, 4.0]));
        assert_eq!(g["s"], "a");
        let g = aggregate(&[&a, &b], true);
        assert_eq!(g["x"]["rmse_worst"], 1.0);
    }

    #[test]
    fn a_divergence_on_any_seed_is_kept() {
        let a = json!({"c": {"rmse": 1.0}});
        let b = json!({"c": {"diverged": true, "message": "m"}});
        let g = aggregate(&[&a, &b], false);
        assert_eq!(g["c"]["diverged"], true);
        assert_eq!(g["c"]["seeds_diverged"], 1);
    }
}
