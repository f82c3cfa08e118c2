//! `[[marks]]` of a sweep file: points placed on the crossover heat map by
//! their coordinates on the sweep's axes, e.g. where a shipped scenario sits
//! along them:
//!
//! ```toml
//! [[marks]]
//! label = "figure8.toml"
//! note = "its other physics differ from the base scenario's"
//! at = { "nominal.error.scale" = 1.0, "data.rows" = 14000, "effects.level" = 1, "controller.preview_s" = "auto" }
//! ```
//!
//! `at` gives a value for every axis but the seed. On the heat map, the
//! mark is drawn on the panel whose fixed axes hold its values, placed along
//! the two map axes between the cells its numbers fall between (linearly in
//! the cells' order); a value outside an axis's range is named in the
//! merged report instead.

use std::path::Path;

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use toml_edit::DocumentMut;

use super::{err_at, Axis, SEED};

/// One mark: its label, a note drawn beside it, and `(axis key, value as TOML)`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Mark {
    pub label: String,
    pub note: String,
    pub at: Vec<(String, String)>,
}

/// The `[[marks]]` of a sweep file, each checked against the axes.
pub fn parse(doc: &DocumentMut, file: &Path, axes: &[Axis]) -> Result<Vec<Mark>> {
    let Some(item) = doc.get("marks") else {
        return Ok(Vec::new());
    };
    let list = item.as_array_of_tables().ok_or_else(|| err_at(file, "`marks`: expected [[marks]] tables"))?;
    let mut out = Vec::new();
    for (i, t) in list.iter().enumerate() {
        let at_err = |what: String| err_at(file, format!("[[marks]] {}: {what}", i + 1));
        for (k, _) in t.iter() {
            if !["label", "note", "at"].contains(&k) {
                bail!(at_err(format!("unknown key `{k}` (expected label, note, at)")));
            }
        }
        let text = |k: &str| t.get(k).and_then(|v| v.as_str()).map(str::to_string);
        let label = text("label").ok_or_else(|| at_err("`label`: expected a string".into()))?;
        let note = match t.get("note") {
            None => String::new(),
            Some(_) => text("note").ok_or_else(|| at_err("`note`: expected a string".into()))?,
        };
        let table = t
            .get("at")
            .and_then(|v| v.as_table_like())
            .ok_or_else(|| at_err("`at`: expected a table of axis key = value".into()))?;
        let mut at = Vec::new();
        for (k, v) in table.iter() {
            if !axes.iter().any(|a| a.key == k) {
                let names: Vec<&str> = axes.iter().map(|a| a.key.as_str()).collect();
                bail!(at_err(format!("at.\"{k}\": not an axis of this sweep (axes: {})", names.join(", "))));
            }
            let v = v.as_value().ok_or_else(|| at_err(format!("at.\"{k}\": expected a value")))?;
            at.push((k.to_string(), v.clone().decorated("", "").to_string()));
        }
        if let Some(a) = axes.iter().find(|a| a.key != SEED && !at.iter().any(|(k, _)| *k == a.key)) {
            bail!(at_err(format!("at: no value for the axis \"{}\"", a.key)));
        }
        out.push(Mark { label, note, at });
    }
    Ok(out)
}

/// Whether two axis values (TOML text, or merge's unquoted form) are the
/// same value: equal numbers or equal text, quotes aside.
pub fn same_value(a: &str, b: &str) -> bool {
    let (a, b) = (a.trim().trim_matches('"'), b.trim().trim_matches('"'));
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// Where `v` falls along an axis's values, as a fractional cell index
/// (linear between the neighbouring cells), or None when it is not a number
/// inside their range (or equal to none of them, for text).
pub fn position(values: &[String], v: &str) -> Option<f64> {
    if let Some(i) = values.iter().position(|x| same_value(x, v)) {
        return Some(i as f64);
    }
    let x: f64 = v.trim().parse().ok()?;
    let nums: Vec<f64> = values.iter().map(|s| s.trim().parse::<f64>()).collect::<Result<_, _>>().ok()?;
    nums.windows(2).enumerate().find_map(|(i, w)| {
        let (lo, hi) = (w[0].min(w[1]), w[0].max(w[1]));
        (lo < x && x < hi).then(|| i as f64 + (x - w[0]) / (w[1] - w[0]))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_between_two_cells_sits_between_them() {
        let v: Vec<String> = ["3000", "6000", "12000", "24000"].iter().map(|s| s.to_string()).collect();
        assert_eq!(position(&v, "6000"), Some(1.0));
        assert_eq!(position(&v, "14000"), Some(2.0 + 2000.0 / 12000.0));
        assert_eq!(position(&v, "48000"), None);
        // merge reads text values unquoted, a mark holds them as TOML
        let t: Vec<String> = ["auto", "0.0"].iter().map(|s| s.to_string()).collect();
        assert_eq!(position(&t, "\"auto\""), Some(0.0));
        assert_eq!(position(&t, "0"), Some(1.0));
        assert!(same_value("1", "1.0") && same_value("\"auto\"", "auto") && !same_value("auto", "0"));
    }

    #[test]
    fn a_bad_mark_is_named_by_its_number_and_key() {
        let axes: Vec<Axis> = ["data.rows", "effects.level", "seed"]
            .iter()
            .map(|k| Axis { key: k.to_string(), label: k.to_string() })
            .collect();
        let err = |text: &str| {
            let doc: DocumentMut = text.parse().unwrap();
            parse(&doc, Path::new("s.toml"), &axes).unwrap_err().to_string()
        };
        let ok: DocumentMut =
            "[[marks]]\nlabel = \"a\"\nat = { \"data.rows\" = 10, \"effects.level\" = 1 }\n".parse().unwrap();
        let m = parse(&ok, Path::new("s.toml"), &axes).unwrap();
        assert_eq!(
            m[0].at,
            [("data.rows".to_string(), "10".to_string()), ("effects.level".to_string(), "1".to_string())]
        );
        let e = err("[[marks]]\nlabel = \"a\"\nat = { \"data.rows\" = 10, \"effects.level\" = 1 }\n[[marks]]\nlabel = \"b\"\nat = { \"data.rows\" = 10, \"robot.gravity\" = 1 }\n");
        assert!(
            e.contains("[[marks]] 2") && e.contains("at.\"robot.gravity\": not an axis") && e.contains("s.toml"),
            "{e}"
        );
        let e = err("[[marks]]\nlabel = \"a\"\nat = { \"data.rows\" = 10 }\n");
        assert!(e.contains("no value for the axis \"effects.level\""), "{e}");
        let e = err("[[marks]]\nlabel = \"a\"\ncolour = 1\nat = {}\n");
        assert!(e.contains("unknown key `colour`"), "{e}");
        let e = err("[[marks]]\nat = {}\n");
        assert!(e.contains("`label`"), "{e}");
    }
}
