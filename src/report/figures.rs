//! What a run shows besides its numbers: which controllers to feature, the
//! PNG figures of the run directory, and the self-contained `report.html`.

use std::collections::BTreeMap;

use serde_json::Value;

use crate::control::Rollout;
use crate::data::motion::Sampled;
use crate::report::plot::{self, Panel, PathRun};

/// The tracking figure of the first seed on the recorded reference.
pub const TRACKING_PNG: &str = "tracking.png";
/// RMSE per controller per reference.
pub const IMPROVEMENT_PNG: &str = "improvement.png";
/// The learning curve of `[practice]`.
pub const PRACTICE_PNG: &str = "practice.png";
/// The learning curve of `ilc`.
pub const ILC_PNG: &str = "ilc.png";

fn rmse(v: &Value) -> f64 {
    v["rmse_rad"].as_f64().unwrap_or(f64::NAN)
}

/// `(best model-based baseline, best learned controller)` by pooled mean
/// RMSE: the verdict's.
pub fn bests(report: &Value) -> (Option<String>, Option<String>) {
    let name = |k: &str| report["verdict"][k]["name"].as_str().map(String::from);
    (name("best_model_based"), name("best_learned"))
}

/// The controllers a figure or view shows by default: the best model-based
/// baseline, the best learned one, the oracle (those that ran), else every controller.
pub fn featured(report: &Value) -> Vec<String> {
    let (mb, bl) = bests(report);
    let mut v: Vec<String> = [mb, bl].into_iter().flatten().collect();
    if report["tracking"].get("oracle").is_some() {
        v.push("oracle".into());
    }
    if v.is_empty() {
        v = report["controllers"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|c| c.as_str().map(String::from))
            .collect();
    }
    v
}

/// The panels of the improvement figure: one per reference, then the pool.
pub fn improvement_panels(report: &Value) -> Vec<Panel> {
    let controllers: Vec<String> =
        report["controllers"].as_array().into_iter().flatten().filter_map(|c| c.as_str().map(String::from)).collect();
    let runs: Vec<&Value> = report["seeds"]["runs"].as_array().map(|r| r.iter().collect()).unwrap_or_default();
    let spread = |pick: &dyn Fn(&Value) -> f64| -> (f64, f64) {
        let v: Vec<f64> = runs.iter().map(|r| pick(r)).filter(|x| x.is_finite()).collect();
        (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
    };
    let mut panels = Vec::new();
    if let Some(refs) = report["tracking_by_reference"].as_object() {
        for (name, by) in refs {
            let bars = controllers
                .iter()
                .map(|c| {
                    let (lo, hi) = spread(&|r| rmse(&r["tracking_by_reference"][name][c]));
                    (c.clone(), rmse(&by[c]), lo, hi)
                })
                .collect();
            panels.push(Panel { title: format!("reference {name}"), bars });
        }
    }
    if panels.len() != 1 {
        let bars = controllers
            .iter()
            .map(|c| {
                let (lo, hi) = spread(&|r| rmse(&r["tracking"][c]));
                (c.clone(), rmse(&report["tracking"][c]), lo, hi)
            })
            // a controller not run on these references (ilc on drawn ones) has no bar
            .filter(|b| b.1.is_finite() || report["tracking"][&b.0].get("diverged").is_some())
            .collect();
        let title =
            if report["drawn"].is_object() { "pooled over the drawn references" } else { "pooled over the references" };
        panels.push(Panel { title: title.into(), bars });
    }
    panels
}

/// What a figure shows (the image's alt text and caption).
pub fn caption(file: &str) -> &'static str {
    match file {
        TRACKING_PNG => "end-effector path of the featured controllers against the reference, and the end-effector error over time (first seed, first reference)",
        IMPROVEMENT_PNG => "tracking RMSE per controller per reference (mean over seeds; whiskers from the best to the worst seed)",
        ILC_PNG => "iterative learning control on rigid_body_identified: tracking RMSE after each trial of the same motion, per named reference and pooled (mean ± std over seeds), against the static oracle and the oracle pooled",
        PRACTICE_PNG => "learning curve: RMSE on the practised references (and on those held out) after each practice run, mean ± std over seeds, against the best model-based baseline",
        _ => "",
    }
}

/// Renders the run's figures: `(file name, PNG bytes)`.
pub fn render(
    report: &Value,
    reference: Option<(&str, &Sampled)>,
    rollouts: &[Rollout],
) -> Result<Vec<(String, Vec<u8>)>, String> {
    let mut out = Vec::new();
    if let Some((name, r)) = reference {
        let show = featured(report);
        let mut runs: Vec<PathRun> = Vec::new();
        // pd and the plain rigid body first (they are drawn under the better ones)
        for c in ["pd", "rigid_body"].iter().map(|s| s.to_string()).chain(show) {
            if let Some(ro) = rollouts.iter().find(|ro| ro.controller == c) {
                if !runs.iter().any(|p| p.name == c) && !ro.ee.is_empty() {
                    runs.push(PathRun { name: &ro.controller, ee: &ro.ee, dt: ro.dt });
                }
            }
        }
        if !runs.is_empty() {
            out.push((TRACKING_PNG.to_string(), plot::tracking_png(name, &r.ee, &runs)?));
        }
    }
    if let Some(png) = practice_png(report)? {
        out.push((PRACTICE_PNG.to_string(), png));
    }
    if let Some(png) = ilc_png(report)? {
        out.push((ILC_PNG.to_string(), png));
    }
    let panels = improvement_panels(report);
    if !panels.is_empty() {
        let seeds = report["seeds"]["count"].as_u64().unwrap_or(1) as usize;
        out.push((IMPROVEMENT_PNG.to_string(), plot::improvement_png(&panels, seeds)?));
    }
    Ok(out)
}

/// A plotted curve: label, colour, (x, mean, std) points.
type Curve = (String, crate::report::style::Rgb, Vec<(f64, f64, f64)>);

/// The learning-curve figure, when the run practised.
fn practice_png(report: &Value) -> Result<Option<Vec<u8>>, String> {
    let p = &report["practice"];
    let Some(obj) = p.as_object() else { return Ok(None) };
    let runs: Vec<&Value> = report["seeds"]["runs"].as_array().map(|r| r.iter().collect()).unwrap_or_default();
    let n = p["runs"].as_u64().unwrap_or(0) as usize;
    let mut series: Vec<Curve> = Vec::new();
    for (name, v) in obj {
        let Some(curve) = v["curve"].as_array() else { continue };
        let col = crate::report::style::palette().controller(name);
        for (key, label, c) in [
            ("practised_rmse_rad", "practised", col),
            ("held_out_rmse_rad", "held out", col.map(|x| (x as u16 + 255).div_ceil(2) as u8)),
        ] {
            let pts: Vec<(f64, f64, f64)> = curve
                .iter()
                .enumerate()
                .filter_map(|(k, c)| {
                    let m = c[key].as_f64().filter(|x| x.is_finite())?;
                    let xs: Vec<f64> =
                        runs.iter().filter_map(|r| r["practice"][name]["curve"][k][key].as_f64()).collect();
                    let sd = mean_sd(&xs).1;
                    Some((k as f64, m, sd))
                })
                .collect();
            if !pts.is_empty() {
                series.push((format!("{name} ({label})"), c, pts));
            }
        }
    }
    if let Some(b) = p["best_model_based_rmse_rad"].as_f64().filter(|x| x.is_finite()) {
        let c = crate::report::style::palette().controller("rigid_body_friction");
        series.push(("best model-based (practised)".into(), c, (0..=n).map(|k| (k as f64, b, 0.0)).collect()));
    }
    if series.is_empty() {
        return Ok(None);
    }
    let refs: Vec<&Value> = p["references"].as_array().map(|a| a.iter().collect()).unwrap_or_default();
    let refs: Vec<&str> = refs.iter().filter_map(|v| v.as_str()).collect();
    let s: Vec<crate::report::plot::SpreadSeries> =
        series.iter().map(|(l, c, p)| (l.as_str(), *c, p.as_slice())).collect();
    crate::report::plot::spread_plot(
        &s,
        &format!("learning from practice on {}", refs.join(", ")),
        "practice runs",
        "tracking RMSE [rad]",
        true,
    )
    .map(Some)
}

/// Mean and sample std.
fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len().max(1) as f64;
    let mu = xs.iter().sum::<f64>() / n;
    let sd = if xs.len() > 1 { (xs.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (mu, sd)
}

/// The ILC figure: RMSE after each trial per named reference and pooled,
/// the static oracle and the oracle as flat lines (pooled over the same references).
fn ilc_png(report: &Value) -> Result<Option<Vec<u8>>, String> {
    let c = &report["ilc"];
    let Some(trials) = c["trials"].as_f64().map(|t| t as usize) else { return Ok(None) };
    let runs: Vec<&Value> = report["seeds"]["runs"].as_array().map(|r| r.iter().collect()).unwrap_or_default();
    let pal = crate::report::style::palette();
    let base = pal.controller("ilc");
    let curve = |pick: &dyn Fn(&Value) -> &Value| -> Vec<(f64, f64, f64)> {
        (0..=trials)
            .filter_map(|t| {
                let xs: Vec<f64> = runs.iter().filter_map(|r| pick(&r["ilc"])[t].as_f64()).collect();
                (!xs.is_empty()).then(|| {
                    let (m, s) = mean_sd(&xs);
                    (t as f64, m, s)
                })
            })
            .collect()
    };
    let mut series: Vec<Curve> = Vec::new();
    let refs: Vec<String> = report["references"].as_object().map(|o| o.keys().cloned().collect()).unwrap_or_default();
    // the references in the fallback colours (the joints' would repeat the oracle's green)
    let colours = &pal.fallback;
    for (i, name) in refs.iter().enumerate() {
        let pts = curve(&|v: &Value| &v["by_reference"][name.as_str()]["rmse_rad_by_trial"]);
        if !pts.is_empty() {
            series.push((name.clone(), colours[i % colours.len()], pts));
        }
    }
    let drawn = report["drawn"].is_object();
    let (key, section, label) = if drawn {
        ("named_rmse_rad_by_trial", "tracking_named", "pooled (named)")
    } else {
        ("rmse_rad_by_trial", "tracking", "pooled")
    };
    let pooled = curve(&|v: &Value| &v[key]);
    if pooled.is_empty() {
        return Ok(None);
    }
    series.push((label.into(), base, pooled));
    for b in ["static_oracle", "oracle"] {
        if let Some(v) = report[section][b]["rmse_rad"].as_f64() {
            series.push((
                format!("{b} (pooled)"),
                pal.controller(b),
                (0..=trials).map(|t| (t as f64, v, 0.0)).collect(),
            ));
        }
    }
    let s: Vec<crate::report::plot::SpreadSeries> =
        series.iter().map(|(l, c, p)| (l.as_str(), *c, p.as_slice())).collect();
    crate::report::plot::spread_plot(
        &s,
        "ilc: RMSE trial after trial of the same motion",
        "trial (0: rigid_body_identified alone)",
        "tracking RMSE [rad]",
        false,
    )
    .map(Some)
}

/// The report as one HTML file: the Markdown report rendered, its images
/// inline as data URIs, no external resources.
pub fn html(report: &Value, images: &BTreeMap<String, Vec<u8>>) -> String {
    use base64::Engine as _;
    let md = crate::report::text::markdown_with(report, &|file: &str| {
        images
            .get(file)
            .map(|b| format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(b)))
    });
    let mut body = String::new();
    let opts = pulldown_cmark::Options::ENABLE_TABLES;
    pulldown_cmark::html::push_html(&mut body, pulldown_cmark::Parser::new_ext(&md, opts));
    let title = report["scenario"].as_str().unwrap_or("run");
    let esc = |s: &str| s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>harness run: {}</title>\n<style>\n\
         body {{ font-family: sans-serif; max-width: 1440px; margin: 2em auto; padding: 0 1em; color: #111; }}\n\
         pre {{ background: #f4f4f4; padding: 0.8em; overflow-x: auto; font-size: 13px; }}\n\
         table {{ border-collapse: collapse; }} td, th {{ border: 1px solid #ccc; padding: 0.2em 0.6em; }}\n\
         img {{ max-width: 100%; }}\n</style>\n</head>\n<body>\n{body}</body>\n</html>\n",
        esc(title)
    )
}
