//! The crossover view of a merged sweep: where a learned controller tracks
//! better than the best model-based one. Uses the `verdict` of each cell's
//! report (`eval::scores::verdict`); draws with `report::crossover`.

use serde_json::{json, Value};

use super::values::{lookup, mean_std, value_of};
use super::{Axis, Sweep, SEED};
use crate::report::crossover::{heat_map, role_panels, HeatAxes, HeatPanel, RoleSeries};

/// The heat map's metric: best learned RMSE ÷ best model-based RMSE.
pub const RATIO: &str = "verdict.learned_over_model_based_rmse";

/// The lines of the per-axis figures: `(label, verdict entry, controller
/// whose colour it takes)`. (The oracle, an order of magnitude below, is in
/// the title; on the same axis it would flatten the lines that cross.)
const ROLES: [(&str, &str, &str); 3] = [
    ("best learned", "verdict.best_learned", "tucker_affine"),
    ("best residual", "verdict.best_residual", "tucker_residual"),
    ("best model-based", "verdict.best_model_based", "rigid_body_identified"),
];

/// What the crossover view adds to a merge: figures, a Markdown section, JSON.
pub struct Crossover {
    pub plots: Vec<(String, Vec<u8>)>,
    pub markdown: String,
    pub json: Value,
}

/// Each axis's values in first-seen order.
fn values(sw: &Sweep, a: &Axis) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for c in &sw.cells {
        let x = value_of(c, &a.key);
        if !v.contains(&x) {
            v.push(x);
        }
    }
    v
}

/// Every combination of the axes' values, first axis outermost.
fn product(axes: &[&Axis], vals: &[Vec<String>]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for (a, v) in axes.iter().zip(vals) {
        out = out
            .into_iter()
            .flat_map(|p| {
                v.iter().map(move |x| {
                    let mut q = p.clone();
                    q.push((a.key.clone(), x.clone()));
                    q
                })
            })
            .collect();
    }
    out
}

fn title(fixed: &[(String, String)], axes: &[&Axis]) -> String {
    if fixed.is_empty() {
        return "all cells".into();
    }
    fixed
        .iter()
        .map(|(k, v)| format!("{}={v}", axes.iter().find(|a| &a.key == k).map_or(k.as_str(), |a| a.label.as_str())))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Mean and std over the complete cells that match every `(key, value)`;
/// one cell: its own seed std from `std_metric`.
fn stat(
    sw: &Sweep,
    reports: &[Option<Value>],
    fixed: &[(String, String)],
    metric: &str,
    std_metric: Option<&str>,
) -> (f64, f64) {
    let hits: Vec<&Value> = sw
        .cells
        .iter()
        .zip(reports)
        .filter(|(c, _)| fixed.iter().all(|(k, v)| &value_of(c, k) == v))
        .filter_map(|(_, r)| r.as_ref())
        .collect();
    let v: Vec<f64> = hits.iter().filter_map(|r| lookup(r, metric)).filter(|x| x.is_finite()).collect();
    let (m, s) = mean_std(&v);
    match (v.len(), hits.first()) {
        (1, Some(only)) => (m, std_metric.and_then(|k| lookup(only, k)).unwrap_or(0.0)),
        _ => (m, s),
    }
}

/// The marks of the panel whose fixed axes hold `fixed`, as `(x, y, label)`
/// in cell indices; each mark's place (or that it lies outside) said in `md`.
fn panel_marks(
    sw: &Sweep,
    axes: &[&Axis],
    vals: &[Vec<String>],
    fixed: &[(String, String)],
    md: &mut String,
) -> Vec<(f64, f64, String)> {
    let mut marks = Vec::new();
    for m in &sw.marks {
        let at = |k: &str| m.at.iter().find(|(a, _)| a == k).map(|(_, v)| v.as_str()).unwrap_or("");
        if !fixed.iter().all(|(k, v)| super::marks::same_value(at(k), v)) {
            continue;
        }
        let (xv, yv) = (at(&axes[1].key), at(&axes[0].key));
        match (super::marks::position(&vals[1], xv), super::marks::position(&vals[0], yv)) {
            (Some(x), Some(y)) => {
                let note = if m.note.is_empty() { String::new() } else { format!(" ({})", m.note) };
                md.push_str(&format!(
                    "Marked ○ {}: {} = {yv}, {} = {xv}{note}.\n\n",
                    m.label, axes[0].key, axes[1].key
                ));
                marks.push((x, y, m.label.clone()));
            }
            _ => md.push_str(&format!(
                "Not marked: {} ({} = {yv}, {} = {xv}) lies outside this map's axes.\n\n",
                m.label, axes[0].key, axes[1].key
            )),
        }
    }
    marks
}

/// The crossover view, when the cells report a verdict (else None).
pub fn crossover(sw: &Sweep, reports: &[Option<Value>]) -> anyhow::Result<Option<Crossover>> {
    if !reports.iter().flatten().any(|r| lookup(r, RATIO).is_some()) {
        return Ok(None);
    }
    let axes: Vec<&Axis> = sw.axes.iter().filter(|a| a.key != SEED).collect();
    if axes.is_empty() {
        return Ok(None);
    }
    let vals: Vec<Vec<String>> = axes.iter().map(|a| values(sw, a)).collect();
    let pal = crate::report::style::palette();
    let mut plots = Vec::new();
    let mut md =
        String::from("\n## Crossover: best learned RMSE ÷ best model-based RMSE (< 1: learning tracks better)\n\n");
    let mut panels_json = Vec::new();
    // the heat map over the first two axes, a panel per value of the others
    if axes.len() >= 2 {
        let rest = product(&axes[2..], &vals[2..]);
        let mut panels = Vec::new();
        for fixed in &rest {
            let values: Vec<Vec<f64>> = vals[0]
                .iter()
                .map(|y| {
                    vals[1]
                        .iter()
                        .map(|x| {
                            let mut f = fixed.clone();
                            f.push((axes[0].key.clone(), y.clone()));
                            f.push((axes[1].key.clone(), x.clone()));
                            stat(sw, reports, &f, RATIO, None).0
                        })
                        .collect()
                })
                .collect();
            let t = title(fixed, &axes);
            md.push_str(&format!(
                "{t}\n\n| {} \\ {} | {} |\n| {} |\n",
                axes[0].key,
                axes[1].key,
                vals[1].join(" | "),
                vec!["---"; vals[1].len() + 1].join(" | ")
            ));
            for (y, row) in vals[0].iter().zip(&values) {
                md.push_str(&format!(
                    "| {y} | {} |\n",
                    row.iter()
                        .map(|v| if v.is_finite() { format!("{v:.2}") } else { "–".into() })
                        .collect::<Vec<_>>()
                        .join(" | ")
                ));
            }
            md.push('\n');
            panels_json.push(json!({"title": t, "values": values.iter().map(|r| r.iter().map(|v| if v.is_finite() { json!(v) } else { Value::Null }).collect::<Vec<_>>()).collect::<Vec<_>>()}));
            let marks = panel_marks(sw, &axes, &vals, fixed, &mut md);
            panels.push(HeatPanel { title: t, values, marks });
        }
        let png = heat_map(
            &format!("sweep {}: where learning pays off", sw.name),
            &HeatAxes { x: (&axes[1].key, &vals[1]), y: (&axes[0].key, &vals[0]) },
            &panels,
        )
        .map_err(|m| anyhow::anyhow!("{m}"))?;
        plots.push(("crossover.png".to_string(), png));
    }
    // the three best controllers' RMSE against each axis, a panel per value of the others
    for (i, a) in axes.iter().enumerate() {
        let others: Vec<&Axis> = axes.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, a)| *a).collect();
        let ovals: Vec<Vec<String>> =
            vals.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, v)| v.clone()).collect();
        let panels: Vec<(String, Vec<RoleSeries>)> = product(&others, &ovals)
            .into_iter()
            .map(|fixed| {
                let series = ROLES
                    .iter()
                    .map(|(label, path, colour)| {
                        let (metric, std) = (format!("{path}.rmse_rad"), Some(format!("{path}.rmse_rad_std")));
                        let pts = vals[i]
                            .iter()
                            .enumerate()
                            .map(|(xi, x)| {
                                let mut f = fixed.clone();
                                f.push((a.key.clone(), x.clone()));
                                let (m, s) = stat(sw, reports, &f, &metric, std.as_deref());
                                (xi, m, s)
                            })
                            .collect();
                        (label.to_string(), pal.controller(colour), pts)
                    })
                    .collect();
                (title(&fixed, &others), series)
            })
            .collect();
        let oracle = stat(sw, reports, &[], "verdict.oracle_rmse_rad", None).0;
        let png = role_panels(
            &format!(
                "sweep {}: tracking RMSE of the best controller of each kind against {} (mean ± std over seeds; the oracle: {:.4} rad)",
                sw.name, a.key, oracle
            ),
            &a.key,
            &vals[i],
            "tracking RMSE [rad]",
            &panels,
        )
        .map_err(|m| anyhow::anyhow!("{m}"))?;
        plots.push((format!("crossover_{}.png", super::id_text(&a.label)), png));
    }
    let json = json!({
        "metric": RATIO,
        "y_axis": axes[0].key,
        "x_axis": axes.get(1).map(|a| a.key.clone()),
        "panels": panels_json,
    });
    Ok(Some(Crossover { plots, markdown: md, json }))
}
