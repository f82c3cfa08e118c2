//! The report's tables, each rendered for the terminal and as Markdown from
//! the same cells: tracking pooled over the verdict's references (and over
//! the named ones beside), per reference, the ILC learning curve, offline
//! nMSE, coverage; and the number formats they share. Reads only finished values.

use serde_json::Value;

pub(crate) fn num(v: &Value) -> String {
    v.as_f64().map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into())
}

pub(crate) fn fmt(v: &Value, digits: usize) -> String {
    v.as_f64().map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "-".into())
}

/// The controllers in report order (by role).
pub(crate) fn controllers(report: &Value) -> Vec<String> {
    report["controllers"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_str().map(String::from)).collect())
        .unwrap_or_default()
}

/// Seconds as milliseconds (null stays null).
pub(crate) fn json_ms(v: &Value) -> Value {
    v.as_f64().map_or(Value::Null, |x| serde_json::json!(1e3 * x))
}

/// A table of the report, rendered for the terminal ([`Table::text`]) and
/// as a Markdown table ([`Table::markdown`]) from the same cells.
pub(crate) struct Table {
    title: String,
    head: Vec<String>,
    rows: Vec<Row>,
}

enum Row {
    Cells(Vec<String>),
    /// The first cell, then one note across the rest (a diverged controller).
    Note(String, String),
}

impl Table {
    fn new(title: impl Into<String>, head: &[&str]) -> Table {
        Table { title: title.into(), head: head.iter().map(|h| h.to_string()).collect(), rows: Vec::new() }
    }

    fn push(&mut self, cells: Vec<String>) {
        self.rows.push(Row::Cells(cells));
    }

    /// Fixed-width columns two spaces apart: the first left-aligned (at least
    /// 26 wide), the others right-aligned.
    pub(crate) fn text(&self) -> String {
        let mut w: Vec<usize> = self.head.iter().map(|h| h.chars().count()).collect();
        w[0] = w[0].max(26);
        for r in &self.rows {
            match r {
                Row::Cells(c) => {
                    for (k, x) in c.iter().enumerate() {
                        w[k] = w[k].max(x.chars().count());
                    }
                }
                Row::Note(first, _) => w[0] = w[0].max(first.chars().count()),
            }
        }
        let line = |c: &[String]| {
            let mut l = format!("{:<w0$}", c[0], w0 = w[0]);
            for (k, x) in c.iter().enumerate().skip(1) {
                l.push_str(&format!("  {x:>wk$}", wk = w[k]));
            }
            l.trim_end().to_string() + "\n"
        };
        let mut s = format!("{}:\n", self.title);
        s.push_str(&line(&self.head));
        for r in &self.rows {
            match r {
                Row::Cells(c) => s.push_str(&line(c)),
                Row::Note(first, note) => s.push_str(&format!("{first:<w0$}  {note}\n", w0 = w[0])),
            }
        }
        s
    }

    /// A Markdown table under a bold title; numbers right-aligned.
    pub(crate) fn markdown(&self) -> String {
        let esc = |x: &str| x.replace('|', "\\|");
        let mut s = format!(
            "**{}**\n\n| {} |\n|",
            esc(&self.title),
            self.head.iter().map(|h| esc(h)).collect::<Vec<_>>().join(" | ")
        );
        for k in 0..self.head.len() {
            s.push_str(if k == 0 { " --- |" } else { " ---: |" });
        }
        s.push('\n');
        for r in &self.rows {
            let cells: Vec<String> = match r {
                Row::Cells(c) => c.iter().map(|x| esc(x)).collect(),
                Row::Note(first, note) => {
                    let mut c = vec![esc(first), esc(note)];
                    c.resize(self.head.len(), String::new());
                    c
                }
            };
            s.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
        s
    }
}

fn references(report: &Value) -> Vec<String> {
    report["references"].as_object().map(|o| o.keys().cloned().collect()).unwrap_or_default()
}

/// The report's tables in order: tracking pooled over the verdict's
/// references (and over the named ones when those are not the verdict's),
/// per reference, the ILC learning curve, offline nMSE, coverage.
pub(crate) fn tables(report: &Value) -> Vec<Table> {
    let seeds = report["seeds"]["count"].as_u64().unwrap_or(1);
    let refs = references(report);
    let names = controllers(report);
    let seed_list = report["seeds"]["list"]
        .as_array()
        .map(|a| a.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", "))
        .unwrap_or_default();
    let seeds_text = format!("{seeds} seed{} ({seed_list})", if seeds == 1 { "" } else { "s" });
    let named_text =
        format!("{} named reference{} ({})", refs.len(), if refs.len() == 1 { "" } else { "s" }, refs.join(", "));
    let drawn = report["drawn"]["count_per_seed"].as_u64();
    let mut out = Vec::new();
    match drawn {
        Some(n) => {
            out.push(tracking_table(
                report,
                &names,
                "tracking",
                "improvement",
                format!(
                    "closed-loop tracking, pooled over {n} references drawn per seed ({}), {seeds_text}: mean ± std over seeds, worst seed",
                    drawn_kinds(report)
                ),
            ));
            out.push(tracking_table(
                report,
                &names,
                "tracking_named",
                "improvement_named",
                format!("the same, pooled over the {named_text}"),
            ));
        }
        None => out.push(tracking_table(
            report,
            &names,
            "tracking",
            "improvement",
            format!("closed-loop tracking, pooled over {named_text}, {seeds_text}: mean ± std over seeds, worst seed"),
        )),
    }
    if let Some(n) = report["shifted"]["count_per_seed"].as_u64() {
        let d = &report["shifted"]["distribution"];
        out.push(tracking_table(
            report,
            &names,
            "tracking_shifted",
            "improvement_shifted",
            format!(
                "the same, pooled over {n} references per seed shifted away from the training data (centred {}, at least {}× the training data's peak speed on some joint)",
                if d["centre_at"] == "mid_range" { "on the middle of the joint ranges".to_string() } else { format!("on {}", d["centre"]) },
                d["min_speed_ratio"]
            ),
        ));
    }
    let mut head = vec!["controller"];
    head.extend(refs.iter().map(|r| r.as_str()));
    let mut by_ref = Table::new("RMSE [rad] per reference (mean over seeds; lost: the share of seeds whose largest joint error there exceeded [evaluation] lost_rad)", &head);
    for name in &names {
        let mut row = vec![name.clone()];
        for r in &refs {
            let v = &report["tracking_by_reference"][r][name];
            row.push(if v.get("diverged").is_some() {
                "diverged".to_string()
            } else if v["lost"].as_f64().is_some_and(|l| l > 0.0) {
                format!("{} (lost on {:.0} %)", fmt(&v["rmse_rad"], 4), 100.0 * v["lost"].as_f64().unwrap_or(0.0))
            } else {
                fmt(&v["rmse_rad"], 4)
            });
        }
        by_ref.push(row);
    }
    let sar = &report["offline"]["sarcos"];
    let mut offline = Table::new(
        "offline torque nMSE [%] (sim: whole held-out episodes; SARCOS: a random 90/10 split per seed)",
        &["model", "simulated", "SARCOS"],
    );
    for name in names.iter().filter(|n| report["offline"]["sim"].get(n.as_str()).is_some()) {
        let v = &report["offline"]["sim"][name];
        let sv = match &sar[name] {
            _ if sar.is_string() => "skipped".to_string(),
            // an external model without a SARCOS file, one that could be scored in sample
            // only, or a model that needs time order: the reason up to its explanation
            Value::String(s) if s.starts_with("refused") => s.split(" (").next().unwrap_or(s).to_string(),
            Value::String(_) => "not given".to_string(),
            v => fmt(&v["nmse_mean"], 3),
        };
        offline.push(vec![name.clone(), format!("{} ± {}", fmt(&v["nmse_mean"], 3), fmt(&v["nmse_mean_std"], 3)), sv]);
    }
    let mut coverage = Table::new(
        "coverage: distance to the nearest training row (standardised inputs), median / 95th percentile; held-out training episodes for comparison; peak speed over the training data's",
        &["reference", "reference", "held-out", "speed ratio"],
    );
    for r in &refs {
        let c = &report["coverage"][r];
        coverage.push(vec![
            r.clone(),
            format!("{} / {}", fmt(&c["nn_distance_median"], 2), fmt(&c["nn_distance_p95"], 2)),
            format!("{} / {}", fmt(&c["held_out_median"], 2), fmt(&c["held_out_p95"], 2)),
            fmt(&c["speed_ratio"], 2),
        ]);
    }
    out.push(by_ref);
    out.extend(ilc_table(report, &refs));
    out.extend(gains_table(report, &names));
    out.extend([offline, coverage]);
    out
}

/// "figure8 ×14, circle ×13, …" of the drawn references, over every seed.
fn drawn_kinds(report: &Value) -> String {
    report["drawn"]["kinds"]
        .as_object()
        .map(|o| o.iter().map(|(k, v)| format!("{k} ×{v}")).collect::<Vec<_>>().join(", "))
        .unwrap_or_default()
}

/// The tracking table of `report[section]` with the ratios of `report[improvement]`.
fn tracking_table(report: &Value, names: &[String], section: &str, improvement: &str, title: String) -> Table {
    let mut tracking = Table::new(
        format!("{title}; pooled: {}", crate::eval::results::POOLED),
        &[
            "controller",
            "RMSE [rad]",
            "worst",
            "EE RMSE [mm]",
            "vs pd",
            "vs best model-based",
            "worst",
            "static headroom",
            "worst",
            "median per ref.",
            "lost",
        ],
    );
    for name in names {
        let v = &report[section][name];
        if v.is_null() {
            continue; // not run on these references (ilc on drawn ones unless asked for)
        }
        if v.get("diverged").is_some() {
            tracking.rows.push(Row::Note(
                name.clone(),
                format!(
                    "diverged{}: {}",
                    match (v["diverged_on_seeds"].as_array(), v.get("seeds_diverged")) {
                        (Some(on), _) =>
                            format!(" on seed(s) {}", on.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")),
                        (None, Some(n)) => format!(" on {n} seed(s)"),
                        (None, None) => String::new(),
                    },
                    v["message"].as_str().unwrap_or("")
                ),
            ));
            continue;
        }
        let imp = &report[improvement][name];
        let ratio = |k: &str| imp.get(k).and_then(Value::as_f64).map(|x| format!("{x:.2}×")).unwrap_or_default();
        let share = |k: &str| imp.get(k).and_then(Value::as_f64).map(percent).unwrap_or_default();
        tracking.push(vec![
            name.clone(),
            format!("{} ± {}", fmt(&v["rmse_rad"], 4), fmt(&v["rmse_rad_std"], 4)),
            fmt(&v["rmse_rad_worst"], 4),
            fmt(&v["ee_rmse_mm"], 2),
            ratio("over_pd"),
            ratio("over_best_model_based"),
            ratio("over_best_model_based_worst"),
            share("static_headroom_share"),
            share("static_headroom_share_worst"),
            ratio("over_best_model_based_median"),
            v["lost"]
                .as_f64()
                .map(|m| format!("{:.0}", m * report["seeds"]["count"].as_f64().unwrap_or(1.0)))
                .unwrap_or_default(),
        ]);
    }
    tracking
}

/// Gains at equal accuracy (`[evaluation] gain_scales`): per controller the
/// smallest scale of the PD gains at which it tracks as well as
/// rigid_body_identified at full gains, mean over seeds and worst seed.
fn gains_table(report: &Value, names: &[String]) -> Option<Table> {
    let g = &report["gains"];
    let by = g["by_controller"].as_object()?;
    let mut t = Table::new(
        format!(
            "gains at equal accuracy: the smallest PD gain scale (of {}) at which each controller tracks the verdict's references as well as rigid_body_identified at full gains ({} rad pooled), mean over seeds, worst seed (none: a seed where it did not reach it even at full gains)",
            g["scales"].as_array().map(|a| a.iter().map(|v| fmt(v, 2)).collect::<Vec<_>>().join(", ")).unwrap_or_default(),
            fmt(&g["target_rmse_rad"], 4)
        ),
        &["controller", "smallest scale", "worst"],
    );
    for name in names.iter().filter(|n| by.contains_key(n.as_str())) {
        let e = &by[name.as_str()];
        match e["seeds_not_reached"].as_u64() {
            Some(n) => t.push(vec![name.clone(), format!("none on {n} seed(s)"), String::new()]),
            None => t.push(vec![name.clone(), fmt(&e["smallest_scale"], 2), fmt(&e["smallest_scale_worst"], 2)]),
        }
    }
    Some(t)
}

/// The learning curve of `ilc`: RMSE after trials 0 (rigid_body_identified
/// alone), 1, 2, 5 and the last, per reference and pooled (None without ilc).
fn ilc_table(report: &Value, refs: &[String]) -> Option<Table> {
    let c = &report["ilc"];
    let trials = c["trials"].as_f64()? as usize;
    let mut shown: Vec<usize> = [0, 1, 2, 5, trials].into_iter().filter(|&t| t <= trials).collect();
    shown.dedup();
    let heads: Vec<String> = shown.iter().map(|t| format!("trial {t}")).collect();
    let mut head = vec!["reference"];
    head.extend(heads.iter().map(|h| h.as_str()));
    head.extend(["oracle", "last ÷ oracle"]);
    let mut t = Table::new(
        format!(
            "ilc: RMSE [mrad] after each trial of iterative learning control on rigid_body_identified (trial 0: it alone), mean over seeds, against the oracle's; gain {}, lead {} ms, Q-filter {} Hz; \"<effect> off\": the same on the seed's plant with that effect switched off ([controller.ilc] effects_off); the row \"pooled\": {}",
            fmt(&c["gain"], 2),
            fmt(&json_ms(&c["lead_s"]), 0),
            fmt(&c["cutoff_hz"], 1),
            crate::eval::results::POOLED
        ),
        &head,
    );
    let row = |name: &str, curve: &Value, oracle: &Value| {
        let mut r = vec![name.to_string()];
        let mrad = |v: &Value| fmt(&v.as_f64().map_or(Value::Null, |x| serde_json::json!(1e3 * x)), 2);
        r.extend(shown.iter().map(|&k| mrad(&curve[k])));
        r.push(mrad(oracle));
        let ratio = match (curve[trials].as_f64(), oracle.as_f64()) {
            (Some(a), Some(b)) if b > 0.0 => format!("{:.1}", a / b),
            _ => String::new(),
        };
        r.push(ratio);
        r
    };
    for name in refs {
        let e = &c["by_reference"][name];
        if let Some(k) = e["diverged_trial"].as_u64() {
            t.rows.push(Row::Note(name.clone(), format!("diverged in trial {k}")));
        } else {
            t.push(row(name, &e["rmse_rad_by_trial"], &report["tracking_by_reference"][name]["oracle"]["rmse_rad"]));
        }
    }
    t.push(row("pooled", &c["rmse_rad_by_trial"], &Value::Null));
    if let Some(off) = c["effects_off"].as_object() {
        for (effect, v) in off {
            for name in refs {
                let e = &v["by_reference"][name];
                let label = format!("{name}, {effect} off");
                if e.get("rmse_rad_by_trial").is_some() {
                    t.push(row(&label, &e["rmse_rad_by_trial"], &e["oracle_rmse_rad"]));
                } else if e.is_object() {
                    t.rows.push(Row::Note(label, "diverged".into()));
                }
            }
        }
    }
    Some(t)
}

/// A share as a percentage with its sign ("+24 %", "−5 %").
pub(crate) fn percent(x: f64) -> String {
    format!("{:+.0} %", 100.0 * x).replace('-', "−")
}
