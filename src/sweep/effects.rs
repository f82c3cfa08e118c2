//! The error budget of a merged sweep whose axis is `effects.off`
//! (`scenarios/sweeps/effects.toml`): what each plant effect costs each
//! controller, as the tracking RMSE with every effect on minus the RMSE with
//! that effect off (the rest on). Positive: the effect makes that controller
//! track worse by that much; the row of `all` is the cost of every effect
//! together, and the sum of the single rows beside it says how far the
//! effects interact. Draws with `report::budget`.

use serde_json::{json, Value};

use super::values::{lookup, value_of};
use super::Sweep;

/// The axis this view reads.
pub const AXIS: &str = "effects.off";

/// What the budget adds to a merge.
pub struct Budget {
    pub plot: (String, Vec<u8>),
    pub markdown: String,
    pub json: Value,
}

/// The effect names of an axis value (`["lag", "ripple"]` → "lag, ripple"; `[]` → "").
fn label(v: &str) -> String {
    super::list_items(v).unwrap_or_default().join(", ")
}

/// The budget, when the sweep has an `effects.off` axis and its all-on cell (`[]`) completed.
pub fn budget(sw: &Sweep, reports: &[Option<Value>]) -> anyhow::Result<Option<Budget>> {
    if !sw.axes.iter().any(|a| a.key == AXIS) {
        return Ok(None);
    }
    let rows: Vec<(String, &Value)> =
        sw.cells.iter().zip(reports).filter_map(|(c, r)| r.as_ref().map(|r| (label(&value_of(c, AXIS)), r))).collect();
    let Some((_, base)) = rows.iter().find(|(l, _)| l.is_empty()) else {
        return Ok(None);
    };
    let mut controllers: Vec<String> = vec!["rigid_body_identified".into()];
    for role in ["best_learned", "best_residual"] {
        if let Some(n) = base["verdict"][role]["name"].as_str() {
            if !controllers.iter().any(|c| c == n) {
                controllers.push(n.to_string());
            }
        }
    }
    controllers.extend(["static_oracle", "ilc", "oracle"].iter().map(|s| s.to_string()));
    controllers.retain(|c| lookup(base, &format!("tracking.{c}.rmse_rad")).is_some());
    let rmse = |r: &Value, c: &str| lookup(r, &format!("tracking.{c}.rmse_rad")).unwrap_or(f64::NAN);
    let on: Vec<f64> = controllers.iter().map(|c| rmse(base, c)).collect();
    let mut effects = Vec::new();
    let mut cost: Vec<Vec<f64>> = Vec::new();
    for (l, r) in rows.iter().filter(|(l, _)| !l.is_empty()) {
        effects.push(l.clone());
        cost.push(controllers.iter().zip(&on).map(|(c, o)| o - rmse(r, c)).collect());
    }
    let singles: Vec<usize> =
        (0..effects.len()).filter(|&i| !effects[i].contains(',') && effects[i] != "all").collect();
    let sum: Vec<f64> = (0..controllers.len()).map(|k| singles.iter().map(|&i| cost[i][k]).sum()).collect();
    let mut md = String::from(
        "\n## Error budget: what each effect costs each controller\n\n\
         Tracking RMSE with every effect on minus with that effect off (mrad, mean over the cell's seeds; \
         positive: the effect makes the controller track worse). `all`: every effect off at once; \
         the sum of the single effects beside it shows how far they interact.\n\n",
    );
    md.push_str(&format!(
        "| effect off | {} |\n| --- |{}\n",
        controllers.join(" | "),
        " ---: |".repeat(controllers.len())
    ));
    md.push_str(&format!(
        "| none (RMSE with all on) | {} |\n",
        on.iter().map(|v| format!("{:.2}", 1e3 * v)).collect::<Vec<_>>().join(" | ")
    ));
    let cells = |row: &[f64]| {
        row.iter()
            .map(|v| if v.is_finite() { format!("{:+.2}", 1e3 * v) } else { "–".into() })
            .collect::<Vec<_>>()
            .join(" | ")
    };
    for (e, row) in effects.iter().zip(&cost) {
        md.push_str(&format!("| {e} | {} |\n", cells(row)));
    }
    md.push_str(&format!("| sum of the single effects | {} |\n", cells(&sum)));
    let pal = crate::report::style::palette();
    let colours: Vec<_> = controllers.iter().map(|c| pal.controller(c)).collect();
    let png = crate::report::budget::budget_chart(
        &format!("sweep {}: what each plant effect costs each controller", sw.name),
        &effects,
        &controllers,
        &colours,
        &cost,
    )
    .map_err(|m| anyhow::anyhow!("{m}"))?;
    let json = json!({
        "axis": AXIS,
        "controllers": controllers,
        "rmse_all_on_rad": on,
        "cost_rad": effects.iter().zip(&cost).map(|(e, row)| json!({"off": e, "cost": row})).collect::<Vec<_>>(),
        "sum_of_single_effects_rad": sum,
    });
    Ok(Some(Budget { plot: ("budget.png".into(), png), markdown: md, json }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::{Axis, Cell, SlurmSection};

    #[test]
    fn axis_values_become_effect_names() {
        assert_eq!(label("[]"), "");
        assert_eq!(label("[\"lag\"]"), "lag");
        assert_eq!(label("[\"lag\", \"ripple\"]"), "lag, ripple");
    }

    fn report(id: f64, learned: f64, so: f64) -> Value {
        json!({
            "tracking": {
                "rigid_body_identified": {"rmse_rad": id},
                "tucker_residual": {"rmse_rad": learned},
                "static_oracle": {"rmse_rad": so},
                "oracle": {"rmse_rad": 0.001},
            },
            "verdict": {"best_learned": {"name": "tucker_residual"}, "best_residual": {"name": "tucker_residual"}},
        })
    }

    #[test]
    fn the_budget_is_all_on_minus_each_effect_off() {
        let values = ["[]", "[\"lag\"]", "[\"ripple\"]", "[\"all\"]"];
        let sw = Sweep {
            name: "effects".into(),
            file: "e.toml".into(),
            scenario: "s.toml".into(),
            axes: vec![Axis { key: AXIS.into(), label: "off".into() }],
            cells: values
                .iter()
                .enumerate()
                .map(|(index, v)| Cell { id: format!("c{index}"), index, values: vec![(AXIS.into(), v.to_string())] })
                .collect(),
            slurm: SlurmSection::default(),
            set: Vec::new(),
            marks: Vec::new(),
        };
        let reports = vec![
            Some(report(0.020, 0.016, 0.006)),
            Some(report(0.018, 0.015, 0.004)),
            None, // a cell that did not complete is left out
            Some(report(0.010, 0.011, 0.001)),
        ];
        let b = budget(&sw, &reports).unwrap().expect("an effects axis with its all-on cell");
        assert!(b.plot.1.starts_with(b"\x89PNG"));
        let c = &b.json["controllers"];
        assert_eq!(c, &json!(["rigid_body_identified", "tucker_residual", "static_oracle", "oracle"]));
        let rows = b.json["cost_rad"].as_array().unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0]["off"], "lag");
        let lag: Vec<f64> = rows[0]["cost"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        for (got, want) in lag.iter().zip([0.002, 0.001, 0.002, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{lag:?}");
        }
        assert_eq!(rows[1]["off"], "all");
        // `all` is no single effect: the sum is over lag alone here
        assert!((b.json["sum_of_single_effects_rad"][0].as_f64().unwrap() - 0.002).abs() < 1e-12);
        assert!(b.markdown.contains("| lag | +2.00 | +1.00 | +2.00 | +0.00 |"), "{}", b.markdown);
        // without the all-on cell there is nothing to subtract from
        let mut no_base = reports.clone();
        no_base[0] = None;
        assert!(budget(&sw, &no_base).unwrap().is_none());
    }
}
