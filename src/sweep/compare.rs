//! `harness compare BASE.json NEW.json`: two reports side by side, for CI
//! regression gates. Lower is better for every metric except improvement
//! factors and `feedforward_share` (higher is better).

use anyhow::{bail, Result};
use serde_json::Value;

/// Every numeric leaf under `tracking` and `offline` (and `improvement`), as dotted paths.
pub fn leaves(report: &Value) -> Vec<(String, f64)> {
    fn walk(prefix: &str, v: &Value, out: &mut Vec<(String, f64)>) {
        match v {
            Value::Object(o) => {
                for (k, x) in o {
                    walk(&format!("{prefix}.{k}"), x, out);
                }
            }
            Value::Number(n) => {
                if let Some(f) = n.as_f64() {
                    out.push((prefix.to_string(), f));
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    for top in ["tracking", "improvement", "offline"] {
        walk(top, &report[top], &mut out);
    }
    out
}

/// Whether a larger value is better for this metric.
pub fn higher_is_better(metric: &str) -> bool {
    metric.starts_with("improvement.") || metric.contains("feedforward_share")
}

/// `--max-regression`: `10%` or `0.1`.
pub fn parse_bound(s: &str) -> Result<f64> {
    let t = s.trim();
    let v = match t.strip_suffix('%') {
        Some(p) => p.trim().parse::<f64>().map(|x| x / 100.0),
        None => t.parse::<f64>(),
    };
    match v {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
        _ => bail!("--max-regression: expected a fraction or a percentage such as 10%, got {s:?}"),
    }
}

/// One compared metric.
#[derive(Debug)]
pub struct Row {
    pub metric: String,
    pub base: f64,
    pub new: f64,
    /// (new − base) / |base|.
    pub change: f64,
    /// Worse by more than the bound (only for gated metrics).
    pub regressed: bool,
}

/// Compares `base` and `new`. `gated` metrics must exist in both (else an
/// error); the others are listed when both have them and are `*_mean`-level
/// summaries (not `_std`, `_worst` or per-joint lists).
pub fn compare(base: &Value, new: &Value, gated: &[String], bound: f64) -> Result<Vec<Row>> {
    let b: std::collections::BTreeMap<String, f64> = leaves(base).into_iter().collect();
    let n: std::collections::BTreeMap<String, f64> = leaves(new).into_iter().collect();
    for g in gated {
        for (which, m) in [("BASE", &b), ("NEW", &n)] {
            if !m.contains_key(g) {
                let near: Vec<&String> =
                    m.keys().filter(|k| k.starts_with(g.split('.').next().unwrap_or(""))).take(5).collect();
                bail!("--metric {g}: not a number in {which} (e.g. {near:?})");
            }
        }
    }
    let mut rows = Vec::new();
    for (k, &bv) in &b {
        let Some(&nv) = n.get(k) else { continue };
        let is_gated = gated.contains(k);
        let summary =
            !k.ends_with("_std") && !k.ends_with("_worst") && !k.contains("per_joint") && !k.ends_with(".ticks");
        if !is_gated && !summary {
            continue;
        }
        let change = if bv != 0.0 {
            (nv - bv) / bv.abs()
        } else if nv == 0.0 {
            0.0
        } else {
            f64::INFINITY * (nv - bv).signum()
        };
        let worse = if higher_is_better(k) { -change } else { change };
        let regressed = is_gated && (worse > bound || !nv.is_finite());
        rows.push(Row { metric: k.clone(), base: bv, new: nv, change, regressed });
    }
    Ok(rows)
}

pub fn table(rows: &[Row], gated: &[String], bound: f64) -> String {
    let mut s = format!("{:<58} {:>12} {:>12} {:>9}\n", "metric", "base", "new", "change");
    for r in rows {
        let mark = if r.regressed {
            "  REGRESSED"
        } else if gated.contains(&r.metric) {
            "  ok"
        } else {
            ""
        };
        s.push_str(&format!("{:<58} {:>12.5} {:>12.5} {:>+8.1}%{mark}\n", r.metric, r.base, r.new, 100.0 * r.change));
    }
    if !gated.is_empty() {
        let bad: Vec<&str> = rows.iter().filter(|r| r.regressed).map(|r| r.metric.as_str()).collect();
        s.push_str(&format!(
            "{}: {} of {} gated metric(s) worse by more than {:.1} %{}\n",
            if bad.is_empty() { "PASS" } else { "FAIL" },
            bad.len(),
            gated.len(),
            100.0 * bound,
            if bad.is_empty() { String::new() } else { format!(": {}", bad.join(", ")) }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_regression_beyond_the_bound_is_flagged_in_the_right_direction() {
        let base = json!({"tracking": {"tucker": {"rmse_rad": 0.010, "rmse_rad_std": 1.0}}, "improvement": {"tucker": {"over_pd": 3.0}}});
        let new = json!({"tracking": {"tucker": {"rmse_rad": 0.0115, "rmse_rad_std": 9.0}}, "improvement": {"tucker": {"over_pd": 2.9}}});
        let g = vec!["tracking.tucker.rmse_rad".to_string(), "improvement.tucker.over_pd".to_string()];
        let rows = compare(&base, &new, &g, 0.10).unwrap();
        let r = |m: &str| rows.iter().find(|r| r.metric == m).unwrap();
        assert!(r("tracking.tucker.rmse_rad").regressed, "15 % worse");
        assert!(!r("improvement.tucker.over_pd").regressed, "3 % lower improvement is within 10 %");
        assert!(!rows.iter().any(|r| r.metric.ends_with("_std")));
        let rows = compare(&base, &new, &g, 0.2).unwrap();
        assert!(rows.iter().all(|r| !r.regressed));
        let rows = compare(&new, &base, &["improvement.tucker.over_pd".into()], 0.0).unwrap();
        assert!(!rows.iter().find(|r| r.metric == "improvement.tucker.over_pd").unwrap().regressed, "higher is better");
        assert!(compare(&base, &new, &["tracking.svr.rmse_rad".into()], 0.1).unwrap_err().to_string().contains("svr"));
        assert_eq!(parse_bound("10%").unwrap(), 0.1);
        assert_eq!(parse_bound("0.25").unwrap(), 0.25);
        assert!(parse_bound("ten").is_err());
    }
}
