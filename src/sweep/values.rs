//! What the sweep's views read from the cells: a report's metric by dotted
//! path, a cell's value on an axis, mean and std over seeds.

use serde_json::Value;

use super::Cell;

/// A metric's value in a report by dotted path (`tracking.tucker.rmse_rad`); booleans count 1/0.
pub fn lookup(report: &Value, path: &str) -> Option<f64> {
    let mut v = report;
    for p in path.split('.') {
        v = v.get(p)?;
    }
    v.as_f64().or_else(|| v.as_bool().map(|b| if b { 1.0 } else { 0.0 }))
}

/// Mean and sample std of the finite values (NaN, NaN when none).
pub(super) fn mean_std(v: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (m, s)
}

/// The value a cell gives an axis key (quotes of strings removed).
pub(super) fn value_of(c: &Cell, k: &str) -> String {
    c.values.iter().find(|(key, _)| key == k).map(|(_, v)| v.trim_matches('"').to_string()).unwrap_or_default()
}
