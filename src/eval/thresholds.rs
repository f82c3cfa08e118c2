//! The verdict of a run: thresholds on numbers of `report.json` by dotted
//! path, checked before any work (`validate_metric`) and after it
//! (`check_thresholds`). Reads only finished values.

use serde::Deserialize;
use serde_json::Value;

use crate::sim::settings::{invalid, Checked};

/// One `[[thresholds]]` entry: a reported number and its bound(s).
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThresholdSpec {
    /// Dotted path of a number in report.json, e.g. `tracking.tucker.rmse_rad`,
    /// `improvement.tucker.over_pd`, `offline.sim.tucker.nmse_mean`.
    pub metric: String,
    /// Upper bound (pass when value ≤ max).
    pub max: Option<f64>,
    /// Lower bound (pass when value ≥ min).
    pub min: Option<f64>,
}

impl ThresholdSpec {
    /// Checks entry `i` of `[[thresholds]]`.
    pub fn check(&self, i: usize) -> Checked {
        let key = format!("thresholds[{i}]");
        if self.max.is_none() && self.min.is_none() {
            return Err(invalid("thresholds", format!("{key} (`{}`): give max, min or both", self.metric)));
        }
        if self.max.iter().chain(&self.min).any(|v| !v.is_finite()) {
            return Err(invalid("thresholds", format!("{key} (`{}`): bounds must be finite", self.metric)));
        }
        Ok(())
    }
}

/// A value in the report by dotted path.
pub fn lookup_value<'a>(report: &'a Value, path: &str) -> Option<&'a Value> {
    let mut v = report;
    for part in path.split('.') {
        v = v.get(part)?;
    }
    Some(v)
}

/// A number in the report by dotted path.
pub fn lookup(report: &Value, path: &str) -> Option<f64> {
    lookup_value(report, path)?.as_f64()
}

/// One bound of a `[[thresholds]]` entry, checked (`thresholds[]` of report.json).
#[derive(Clone, Debug, serde::Serialize)]
pub struct ThresholdResult {
    /// "<metric> <= <limit>" or "<metric> >= <limit>".
    pub name: String,
    pub metric: String,
    pub limit: f64,
    /// None where the report has no number there (`note` says why).
    pub value: Option<f64>,
    pub pass: bool,
    pub note: String,
}

/// Evaluates `[[thresholds]]` on report.json's document: one result per bound.
pub fn check_thresholds(thresholds: &[ThresholdSpec], report: &Value) -> (Vec<ThresholdResult>, bool) {
    let mut out = Vec::new();
    let mut pass = true;
    for t in thresholds {
        let value = lookup(report, &t.metric);
        for (op, limit) in [("<=", t.max), (">=", t.min)] {
            let Some(limit) = limit else { continue };
            let ok = match value {
                Some(v) => (op == "<=" && v <= limit) || (op == ">=" && v >= limit),
                None => false,
            };
            pass &= ok;
            let parts: Vec<&str> = t.metric.split('.').collect();
            // a `_std` or `_worst` of a number the seeds differ on, or a path
            // inside a section they differ on: the seeds_differ says why
            let differ = |p: &str| lookup_value(report, p).filter(|v| v.get("seeds_differ").is_some());
            let found = lookup_value(report, &t.metric)
                .or_else(|| differ(t.metric.strip_suffix("_std").or_else(|| t.metric.strip_suffix("_worst"))?))
                .or_else(|| {
                    let mut p = t.metric.as_str();
                    while let Some((parent, _)) = p.rsplit_once('.') {
                        if let Some(v) = differ(parent) {
                            return Some(v);
                        }
                        p = parent;
                    }
                    None
                });
            let note = if value.is_some() {
                String::new()
            } else if let Some(why) = found.and_then(|v| v["seeds_differ"].as_str()) {
                format!("the seeds differ: {why}")
            } else if found.is_some_and(Value::is_null) {
                "metric is NaN".into()
            } else if t.metric.starts_with("offline.sarcos") && report["offline"]["sarcos"].is_string() {
                "SARCOS evaluation skipped".into()
            } else if let Some(why) = parts
                .get(2)
                .and_then(|m| report["offline"]["sarcos"][*m].as_str())
                .filter(|_| parts[..2] == ["offline", "sarcos"])
            {
                // an external model's SARCOS entry: not given, or refused as in-sample
                why.to_string()
            } else if let Some(why) = diverged(report, &parts) {
                why
            } else {
                "no such number in the report".into()
            };
            out.push(ThresholdResult {
                name: format!("{} {op} {limit}", t.metric),
                metric: t.metric.clone(),
                limit,
                value,
                pass: ok,
                note,
            });
        }
    }
    (out, pass)
}

/// Where the controller a tracking/improvement path names diverged: the
/// note that says on which seeds and why.
fn diverged(report: &Value, parts: &[&str]) -> Option<String> {
    let v = match parts {
        ["tracking" | "improvement", c, ..] => &report["tracking"][c],
        ["tracking_named" | "improvement_named", c, ..] => &report["tracking_named"][c],
        ["tracking_shifted" | "improvement_shifted", c, ..] => &report["tracking_shifted"][c],
        ["tracking_by_reference", r, c, ..] => &report["tracking_by_reference"][r][c],
        _ => return None,
    };
    v.get("diverged")?;
    let on = v["diverged_on_seeds"]
        .as_array()
        .map(|a| format!(" on seed(s) {}", a.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")))
        .unwrap_or_default();
    Some(format!("controller diverged{on}: {}", v["message"].as_str().unwrap_or("")))
}

/// Number fields of a tracking entry.
pub const TRACKING_FIELDS: [&str; 11] = [
    "saturated_fraction",
    "rmse_rad",
    "max_abs_rad",
    "ee_rmse_mm",
    "ee_max_mm",
    "rms_command_nm",
    "feedforward_share",
    "ticks",
    "seeds_diverged",
    "lost",
    "rmse_rad_kept",
];
/// Improvement keys.
pub const IMPROVEMENT_FIELDS: [&str; 15] = [
    "over_pd",
    "over_gravity",
    "over_rigid_body",
    "over_rigid_body_friction",
    "over_rigid_body_identified",
    "over_rigid_body_identified_median",
    "over_rigid_body_identified_geomean",
    "over_rigid_body_identified_kept",
    "over_best_model_based",
    "over_best_model_based_median",
    "over_best_model_based_geomean",
    "over_best_model_based_kept",
    "over_base",
    "oracle_ratio",
    "static_headroom_share",
];
/// Coverage keys.
/// `practice.<model>.<field>` (see `eval::practice::aggregate`).
pub const PRACTICE_FIELDS: [&str; 4] =
    ["runs_to_beat_best_model_based", "improvement_over_best_model_based", "practised_change", "held_out_change"];
pub const COVERAGE_FIELDS: [&str; 7] = [
    "nn_distance_median",
    "nn_distance_p95",
    "held_out_median",
    "held_out_p95",
    "speed_ratio",
    "acceleration_ratio",
    "samples",
];

/// Checks before a run that a threshold's dotted path can match a number of
/// the report: known section, controller, reference and field names (a field
/// may end in `_std` or `_worst`). `controllers` and `models` list the names
/// the run will have, `residuals` which of the models learn a residual,
/// `references` the evaluation references.
pub fn validate_metric(
    metric: &str,
    controllers: &[String],
    models: &[String],
    residuals: &[String],
    references: &[String],
) -> Result<(), String> {
    let parts: Vec<&str> = metric.split('.').collect();
    let field_ok = |f: &str, known: &[&str]| {
        let base = f.strip_suffix("_std").or_else(|| f.strip_suffix("_worst")).unwrap_or(f);
        known.contains(&base)
    };
    let one_of = |what: &str, v: &str, list: &[String]| {
        if list.iter().any(|x| x == v) {
            Ok(())
        } else {
            Err(format!("`{metric}`: no {what} '{v}' in this run (expected one of {})", list.join(", ")))
        }
    };
    let field = |f: &str, known: &[&str]| {
        if field_ok(f, known) {
            Ok(())
        } else {
            Err(format!(
                "`{metric}`: unknown field '{f}' (expected one of {}, optionally with _std or _worst)",
                known.join(", ")
            ))
        }
    };
    let mut offline_models: Vec<String> = models.to_vec();
    offline_models.extend(["rigid_body".to_string(), "rigid_body_friction".to_string()]);
    match parts.as_slice() {
        ["tracking" | "tracking_named", c, f] => one_of("controller", c, controllers).and(field(f, &TRACKING_FIELDS)),
        ["tracking_by_reference", r, c, f] => {
            one_of("reference", r, references)?;
            one_of("controller", c, controllers).and(field(f, &TRACKING_FIELDS))
        }
        ["improvement" | "improvement_named", c, f] => {
            one_of("controller", c, controllers).and(field(f, &IMPROVEMENT_FIELDS))
        }
        ["offline", "sim", m, f] if f.starts_with("residual_") => {
            if !residuals.iter().any(|r| r == m) {
                return Err(format!(
                    "`{metric}`: '{f}' is a residual model's score, and '{m}' is not one (<kind>_residual or an external model with target = \"residual\")"
                ));
            }
            one_of("model", m, models).and(field(f, &["residual_nmse_mean"]))
        }
        ["offline", "sim", m, f] => one_of("model", m, &offline_models).and(field(f, &["nmse_mean"])),
        ["offline", "sarcos", m, f] => one_of("model", m, models).and(field(f, &["nmse_mean"])),
        ["offline", "reference", r, m, f] => {
            one_of("reference", r, references)?;
            one_of("model", m, &offline_models).and(field(f, &["nmse_mean"]))
        }
        ["coverage", r, f] => one_of("reference", r, references).and(field(f, &COVERAGE_FIELDS)),
        ["practice", m, f] => one_of("model", m, models).and(field(f, &PRACTICE_FIELDS)),
        ["timing_s", ..] | ["loop_timing", ..] | ["identified", ..] | ["seeds", ..] | ["ilc", ..] | ["verdict", ..] => {
            Ok(())
        }
        _ => Err(format!(
            "`{metric}`: expected tracking.<controller>.<field>, tracking_by_reference.<reference>.<controller>.<field>, improvement.<model>.<field>, offline.{{sim,sarcos}}.<model>.nmse_mean, offline.reference.<reference>.<model>.nmse_mean coverage.<reference>.<field> or practice.<model>.<field>"
        )),
    }
}
