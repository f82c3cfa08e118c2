//! `harness merge`: one table over a sweep's cells (CSV, JSON, Markdown), grouped
//! means ± std over seeds, and a PNG of chosen metrics against each axis.
//! Missing and failed cells are listed, never dropped silently.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use serde_json::{json, Value};

use super::exec::{run_dir, status, Status};
pub use super::values::lookup;
use super::values::{mean_std, value_of};
use super::{Sweep, SEED};

/// The metrics a merged table shows by default, in a stable order.
pub fn default_metrics(report: &Value) -> Vec<String> {
    let mut m = Vec::new();
    let names = |v: &Value| -> Vec<String> { v.as_object().map(|o| o.keys().cloned().collect()).unwrap_or_default() };
    let controllers: Vec<String> = report["controllers"]
        .as_array()
        .map(|a| a.iter().filter_map(|c| c.as_str().map(String::from)).collect())
        .unwrap_or_else(|| names(&report["tracking"]));
    for c in &controllers {
        m.push(format!("tracking.{c}.rmse_rad"));
    }
    for c in &controllers {
        if report["improvement"][c].get("over_best_model_based").is_some() {
            m.push(format!("improvement.{c}.over_best_model_based"));
        }
    }
    for src in ["sim", "sarcos"] {
        for k in names(&report["offline"][src]) {
            if report["offline"][src][&k].get("nmse_mean").is_some() {
                m.push(format!("offline.{src}.{k}.nmse_mean"));
            }
        }
    }
    m.push("pass".into());
    m
}

/// A plotted metric: `(name, (x, mean, std) per axis value)`.
type Points = (String, Vec<(f64, f64, f64)>);

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        String::new()
    }
}

/// The merged sweep (what `merged.json` holds).
pub struct Merged {
    pub json: Value,
    pub csv: String,
    pub markdown: String,
    /// `(file name, PNG)`.
    pub plots: Vec<(String, Vec<u8>)>,
}

/// The cells of a sweep as they stand: each one's report (complete cells
/// only), status, and the failed and missing ones.
struct Cells {
    reports: Vec<Option<Value>>,
    states: Vec<&'static str>,
    failed: Vec<(String, String)>,
    missing: Vec<String>,
}

fn read_cells(dir: &Path, sw: &Sweep) -> Result<Cells> {
    let mut c = Cells { reports: Vec::new(), states: Vec::new(), failed: Vec::new(), missing: Vec::new() };
    for cell in &sw.cells {
        let st = status(dir, cell);
        c.states.push(match st {
            Status::Complete => "complete",
            Status::Failed(_) => "failed",
            Status::Missing => "missing",
        });
        let report = match st {
            Status::Complete => {
                let p = run_dir(dir, cell).join("report.json");
                let text = std::fs::read_to_string(&p)
                    .map_err(|e| anyhow::anyhow!("cannot read report ({e}): {}", p.display()))?;
                let v: Value = serde_json::from_str(&text)
                    .map_err(|e| anyhow::anyhow!("corrupt report ({e}): {}", p.display()))?;
                Some(v)
            }
            Status::Failed(e) => {
                c.failed.push((cell.id.clone(), e));
                None
            }
            Status::Missing => {
                c.missing.push(cell.id.clone());
                None
            }
        };
        c.reports.push(report);
    }
    Ok(c)
}

fn json_num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// A row per cell: the CSV, the JSON entries and the metric values (NaN where missing).
fn cell_rows(sw: &Sweep, cells: &Cells, metrics: &[String]) -> (String, Vec<Value>, Vec<Vec<f64>>) {
    let labels: Vec<&str> = sw.axes.iter().map(|a| a.label.as_str()).collect();
    let mut csv = format!("id,status,{},{}\n", labels.join(","), metrics.join(","));
    let mut cells_json = Vec::new();
    let mut values: Vec<Vec<f64>> = Vec::new();
    for ((c, r), st) in sw.cells.iter().zip(&cells.reports).zip(&cells.states) {
        let vals: Vec<f64> =
            metrics.iter().map(|m| r.as_ref().and_then(|r| lookup(r, m)).unwrap_or(f64::NAN)).collect();
        let axes: Vec<String> = sw.axes.iter().map(|a| value_of(c, &a.key)).collect();
        csv.push_str(&format!(
            "{},{st},{},{}\n",
            c.id,
            axes.join(","),
            vals.iter().map(|v| num(*v)).collect::<Vec<_>>().join(",")
        ));
        cells_json.push(json!({
            "id": c.id,
            "index": c.index,
            "status": st,
            "axes": labels.iter().zip(&axes).map(|(l, v)| (l.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
            "metrics": metrics.iter().zip(&vals).map(|(m, v)| (m.clone(), json_num(*v))).collect::<serde_json::Map<_, _>>(),
        }));
        values.push(vals);
    }
    (csv, cells_json, values)
}

/// The cells grouped by every axis but `seed`, in first-seen order, with
/// each metric's mean and std over the group's complete cells.
struct Groups<'a> {
    axes: Vec<&'a super::Axis>,
    rows: Vec<GroupRow>,
    json: Vec<Value>,
}

/// One group: its name ("rank=10", or "all cells"), complete and member
/// cells, and per metric (mean, std) over the complete ones.
struct GroupRow {
    name: String,
    complete: usize,
    members: usize,
    stats: Vec<(f64, f64)>,
}

fn groups<'a>(sw: &'a Sweep, cells: &Cells, metrics: &[String], values: &[Vec<f64>]) -> Groups<'a> {
    let axes: Vec<&super::Axis> = sw.axes.iter().filter(|a| a.key != SEED).collect();
    let mut members: BTreeMap<Vec<String>, Vec<usize>> = BTreeMap::new();
    let mut order: Vec<Vec<String>> = Vec::new();
    for (i, c) in sw.cells.iter().enumerate() {
        let key: Vec<String> = axes.iter().map(|a| value_of(c, &a.key)).collect();
        if !members.contains_key(&key) {
            order.push(key.clone());
        }
        members.entry(key).or_default().push(i);
    }
    let mut g = Groups { axes, rows: Vec::new(), json: Vec::new() };
    for key in order {
        let m = &members[&key];
        let complete: Vec<usize> = m.iter().copied().filter(|&i| cells.reports[i].is_some()).collect();
        let stats: Vec<(f64, f64)> =
            (0..metrics.len()).map(|k| mean_std(&complete.iter().map(|&i| values[i][k]).collect::<Vec<_>>())).collect();
        g.json.push(json!({
            "axes": g.axes.iter().zip(&key).map(|(a, v)| (a.label.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
            "cells": m.len(),
            "complete": complete.len(),
            "mean": metrics.iter().zip(&stats).map(|(m, s)| (m.clone(), json_num(s.0))).collect::<serde_json::Map<_, _>>(),
            "std": metrics.iter().zip(&stats).map(|(m, s)| (m.clone(), json_num(s.1))).collect::<serde_json::Map<_, _>>(),
        }));
        let name = if key.is_empty() {
            "all cells".into()
        } else {
            g.axes.iter().zip(&key).map(|(a, v)| format!("{}={v}", a.label)).collect::<Vec<_>>().join(", ")
        };
        g.rows.push(GroupRow { name, complete: complete.len(), members: m.len(), stats });
    }
    g
}

/// `merged.md`: what is not in the means, the grouped means (a row per
/// metric, a column per group) and every cell.
fn markdown(
    sw: &Sweep,
    cells: &Cells,
    metrics: &[String],
    g: &Groups,
    cells_json: &[Value],
    values: &[Vec<f64>],
) -> String {
    let mut md = format!("# sweep {}\n\n{} cells from {}\n\n", sw.name, sw.cells.len(), sw.file.display());
    if !cells.failed.is_empty() || !cells.missing.is_empty() {
        md.push_str("## Not in the means\n\n");
        for (id, e) in &cells.failed {
            md.push_str(&format!("- FAILED `{id}`: {e}\n"));
        }
        for id in &cells.missing {
            md.push_str(&format!("- missing `{id}` (not run, or interrupted)\n"));
        }
        md.push('\n');
    }
    md.push_str(&format!(
        "## Mean ± std over {}\n\n",
        if sw.axes.iter().any(|a| a.key == SEED) { "seeds" } else { "cells" }
    ));
    md.push_str(&format!(
        "| metric | {} |\n| {} |\n| complete cells | {} |\n",
        g.rows.iter().map(|r| r.name.as_str()).collect::<Vec<_>>().join(" | "),
        vec!["---"; g.rows.len() + 1].join(" | "),
        g.rows.iter().map(|r| format!("{}/{}", r.complete, r.members)).collect::<Vec<_>>().join(" | ")
    ));
    let cell = |v: f64, text: String| if v.is_finite() { text } else { "–".into() };
    for (mi, m) in metrics.iter().enumerate() {
        md.push_str(&format!(
            "| {m} | {} |\n",
            g.rows
                .iter()
                .map(|r| cell(r.stats[mi].0, format!("{:.4} ± {:.4}", r.stats[mi].0, r.stats[mi].1)))
                .collect::<Vec<_>>()
                .join(" | ")
        ));
    }
    md.push_str(&format!(
        "\n## Cells\n\n| id | status | {} |\n| {} |\n",
        metrics.join(" | "),
        vec!["---"; 2 + metrics.len()].join(" | ")
    ));
    for (cj, vals) in cells_json.iter().zip(values) {
        md.push_str(&format!(
            "| {} | {} | {} |\n",
            cj["id"].as_str().unwrap_or(""),
            cj["status"].as_str().unwrap_or(""),
            vals.iter().map(|v| cell(*v, format!("{v:.4}"))).collect::<Vec<_>>().join(" | ")
        ));
    }
    md
}

/// Each plotted metric against one axis: mean ± std over the cells with each value.
fn axis_plot(sw: &Sweep, cells: &Cells, a: &super::Axis, plot: &[String]) -> Result<Option<(String, Vec<u8>)>> {
    let mut xs: Vec<String> = Vec::new();
    for c in &sw.cells {
        let v = value_of(c, &a.key);
        if !xs.contains(&v) {
            xs.push(v);
        }
    }
    let numeric: Option<Vec<f64>> = xs.iter().map(|x| x.parse::<f64>().ok()).collect();
    let xpos: Vec<f64> = numeric.clone().unwrap_or_else(|| (0..xs.len()).map(|i| i as f64).collect());
    let point = |m: &str, x: &str, px: f64| {
        let v: Vec<f64> = sw
            .cells
            .iter()
            .zip(&cells.reports)
            .filter(|(c, r)| r.is_some() && value_of(c, &a.key) == x)
            .map(|(_, r)| r.as_ref().and_then(|r| lookup(r, m)).unwrap_or(f64::NAN))
            .collect();
        let (mean, std) = mean_std(&v);
        (px, mean, std)
    };
    let series: Vec<Points> = plot
        .iter()
        .map(|m| {
            (m.clone(), xs.iter().zip(&xpos).map(|(x, &px)| point(m, x, px)).filter(|p| p.1.is_finite()).collect())
        })
        .filter(|(_, p): &Points| !p.is_empty())
        .collect();
    if series.is_empty() {
        return Ok(None);
    }
    let pal = crate::report::style::palette();
    let colour = |m: &str| pal.controller(m.split('.').nth(1).unwrap_or(m));
    let sref: Vec<crate::report::plot::SpreadSeries> =
        series.iter().map(|(m, p)| (m.as_str(), colour(m), p.as_slice())).collect();
    let xlabel = if numeric.is_some() { a.key.clone() } else { format!("{} (0 = {}, …)", a.key, xs.join(", ")) };
    let ys: Vec<f64> = series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)).collect();
    let (ymin, ymax) = ys.iter().fold((f64::INFINITY, 0.0f64), |a, &y| (a.0.min(y), a.1.max(y)));
    let log_y = ymin > 0.0 && ymax / ymin > 10.0;
    let png = crate::report::plot::spread_plot(
        &sref,
        &format!("sweep {}: mean ± std over the cells with each {}", sw.name, a.label),
        &xlabel,
        if plot.iter().all(|m| m.ends_with(".rmse_rad")) { "tracking RMSE [rad]" } else { "value" },
        log_y,
    )
    .map_err(|m| anyhow::anyhow!("{m}"))?;
    Ok(Some((format!("plot_{}.png", super::id_text(&a.label)), png)))
}

/// Merges the cells of a sweep directory. `metrics` empty: the defaults of
/// the first complete cell; `plot` empty: its `tracking.*.rmse_rad`.
pub fn merge(dir: &Path, metrics: &[String], plot: &[String]) -> Result<Merged> {
    let sw = Sweep::from_dir(dir)?;
    let cells = read_cells(dir, &sw)?;
    let first = cells.reports.iter().flatten().next();
    let metrics: Vec<String> =
        if metrics.is_empty() { first.map(default_metrics).unwrap_or_default() } else { metrics.to_vec() };
    let plot: Vec<String> = if plot.is_empty() {
        metrics.iter().filter(|m| m.starts_with("tracking.") && m.ends_with(".rmse_rad")).cloned().collect()
    } else {
        plot.to_vec()
    };
    let (csv, cells_json, values) = cell_rows(&sw, &cells, &metrics);
    let g = groups(&sw, &cells, &metrics, &values);
    let mut md = markdown(&sw, &cells, &metrics, &g, &cells_json, &values);
    // plots against every axis but the seed (every axis when the seed is the only one)
    let plot_axes: Vec<&super::Axis> = if g.axes.is_empty() { sw.axes.iter().collect() } else { g.axes.clone() };
    let mut plots = Vec::new();
    for a in plot_axes {
        plots.extend(axis_plot(&sw, &cells, a, &plot)?);
    }
    let cross = super::crossover::crossover(&sw, &cells.reports)?;
    if let Some(c) = &cross {
        md.push_str(&c.markdown);
        plots.extend(c.plots.iter().cloned());
    }
    let budget = super::effects::budget(&sw, &cells.reports)?;
    if let Some(b) = &budget {
        md.push_str(&b.markdown);
        plots.push(b.plot.clone());
    }
    for (f, _) in &plots {
        md.push_str(&format!("\n![{f}]({f})\n"));
    }
    let json = json!({
        "sweep": sw.name,
        "file": sw.file.display().to_string(),
        "axes": sw.axes.iter().map(|a| json!({"key": a.key, "label": a.label})).collect::<Vec<_>>(),
        "metrics": metrics,
        "cells": cells_json,
        "groups": g.json,
        "failed": cells.failed.iter().map(|(id, e)| json!({"id": id, "error": e})).collect::<Vec<_>>(),
        "missing": cells.missing,
        "crossover": cross.map(|c| c.json),
        "effects": budget.map(|b| b.json),
    });
    Ok(Merged { json, csv, markdown: md, plots })
}
