//! The verdict of a run: thresholds on numbers of `report.json` by dotted
//! path, and the report as a table (stdout) and Markdown (`report.md`).
//! Reads only finished values.

use serde::Deserialize;
use serde_json::{json, Value};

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

/// A number in the report by dotted path.
pub fn lookup(report: &Value, path: &str) -> Option<f64> {
    let mut v = report;
    for part in path.split('.') {
        v = v.get(part)?;
    }
    v.as_f64()
}

/// Evaluates `[[thresholds]]`: one result per bound.
pub fn check_thresholds(thresholds: &[ThresholdSpec], report: &Value) -> (Vec<Value>, bool) {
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
            let note = if value.is_some() {
                String::new()
            } else if t.metric.starts_with("offline.sarcos") && report["offline"]["sarcos"].is_string() {
                "SARCOS evaluation skipped".into()
            } else if t.metric.starts_with("tracking.")
                && report["tracking"]
                    .get(t.metric.split('.').nth(1).unwrap_or(""))
                    .and_then(|v| v.get("diverged"))
                    .is_some()
            {
                "controller diverged".into()
            } else {
                "no such number in the report".into()
            };
            out.push(json!({"name": format!("{} {op} {limit}", t.metric), "metric": t.metric, "limit": limit, "value": value, "pass": ok, "note": note}));
        }
    }
    (out, pass)
}

fn num(v: &Value) -> String {
    v.as_f64().map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into())
}

/// The stdout table.
pub fn table(report: &Value) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "closed-loop tracking ({} reference, {:.1} s):",
        report["reference"]["kind"].as_str().unwrap_or(""),
        report["reference"]["duration_s"].as_f64().unwrap_or(0.0)
    );
    let _ = writeln!(
        s,
        "{:<16} {:>12} {:>12} {:>12} {:>12} {:>9} {:>9}",
        "controller", "RMSE [rad]", "max [rad]", "EE RMSE [mm]", "RMS u [N m]", "vs pd", "vs rigid"
    );
    if let Some(t) = report["tracking"].as_object() {
        for (name, v) in t {
            if v.get("diverged").is_some() {
                let _ = writeln!(
                    s,
                    "{name:<16} diverged at t = {:.3} s: {}",
                    v["diverged_at_s"].as_f64().unwrap_or(0.0),
                    v["message"].as_str().unwrap_or("")
                );
                continue;
            }
            let imp = &report["improvement"][name];
            let _ = writeln!(
                s,
                "{name:<16} {:>12} {:>12} {:>12} {:>12} {:>9} {:>9}",
                num(&v["rmse_rad"]),
                num(&v["max_abs_rad"]),
                v["ee_rmse_mm"].as_f64().map(|x| format!("{x:.2}")).unwrap_or_default(),
                v["rms_command_nm"].as_f64().map(|x| format!("{x:.2}")).unwrap_or_default(),
                imp.get("over_pd").map(|x| format!("{:.2}×", x.as_f64().unwrap_or(0.0))).unwrap_or_default(),
                imp.get("over_rigid_body").map(|x| format!("{:.2}×", x.as_f64().unwrap_or(0.0))).unwrap_or_default(),
            );
        }
    }
    let _ = writeln!(s, "offline torque nMSE [%]:");
    let _ = writeln!(s, "{:<16} {:>14} {:>14}", "model", "simulated", "SARCOS");
    if let Some(m) = report["offline"]["sim"].as_object() {
        for (name, v) in m {
            let sar = &report["offline"]["sarcos"];
            let sv = if sar.is_string() {
                "skipped".to_string()
            } else {
                sar[name]["nmse_mean"].as_f64().map(|x| format!("{x:.3}")).unwrap_or_else(|| "-".into())
            };
            let _ = writeln!(
                s,
                "{name:<16} {:>14} {:>14}",
                v["nmse_mean"].as_f64().map(|x| format!("{x:.3}")).unwrap_or_default(),
                sv
            );
        }
    }
    if let Some(msg) = report["offline"]["sarcos"].as_str() {
        let _ = writeln!(s, "SARCOS: {msg}");
    }
    if let Some(th) = report["thresholds"].as_array() {
        if !th.is_empty() {
            let _ = writeln!(s, "thresholds:");
        }
        for t in th {
            let _ = writeln!(
                s,
                "  {} {}  (value {}{})",
                if t["pass"].as_bool() == Some(true) { "PASS" } else { "FAIL" },
                t["name"].as_str().unwrap_or(""),
                num(&t["value"]),
                t["note"].as_str().filter(|n| !n.is_empty()).map(|n| format!(", {n}")).unwrap_or_default()
            );
        }
    }
    s
}

/// report.md
pub fn markdown(report: &Value) -> String {
    let mut s = format!(
        "# harness run: {}\n\nseed {}, harness {}, MuJoCo {}\n\n```\n",
        report["scenario"].as_str().unwrap_or(""),
        report["seed"],
        report["versions"]["harness"].as_str().unwrap_or(""),
        report["versions"]["mujoco"].as_str().unwrap_or("")
    );
    s.push_str(&table(report));
    s.push_str("```\n\n## Time per stage (s)\n\n| stage | seconds |\n| --- | --- |\n");
    if let Some(t) = report["timing_s"].as_object() {
        for (k, v) in t {
            s.push_str(&format!("| {k} | {:.2} |\n", v.as_f64().unwrap_or(0.0)));
        }
    }
    s.push_str(&format!("\n**{}**\n", if report["pass"].as_bool() == Some(true) { "PASS" } else { "FAIL" }));
    s
}
