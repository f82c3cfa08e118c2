//! The report as text: the terminal table (stdout), the learning-curve
//! table of `[practice]`, and Markdown (`report.md`). Reads only finished values.

use serde_json::Value;

use crate::report::tables::{fmt, json_ms, num, percent, tables};

/// The learning curve of `[practice]`, formatted for both tables.
struct PracticeView {
    runs: usize,
    references: String,
    held_out: String,
    best_model_based: String,
    rows: Vec<PracticeRow>,
}

struct PracticeRow {
    name: String,
    /// Practised RMSE after 0..runs runs.
    curve: Vec<String>,
    vs_best: String,
    beats: String,
    practised: String,
    held: String,
    rows_added: String,
    stopped: Option<String>,
}

fn practice_view(report: &Value) -> Option<PracticeView> {
    let p = &report["practice"];
    let obj = p.as_object()?;
    let runs = p["runs"].as_u64().unwrap_or(0) as usize;
    let list = |k: &str| {
        p[k].as_array().map(|a| a.iter().filter_map(|v| v.as_str()).collect::<Vec<_>>().join(", ")).unwrap_or_default()
    };
    let held_out = list("held_out_references");
    let mut rows = Vec::new();
    for (name, v) in obj {
        let Some(curve) = v["curve"].as_array() else { continue };
        let pct = |k: &str| v[k].as_f64().map(|x| format!("{:+.1} %", 100.0 * x)).unwrap_or_else(|| "-".into());
        rows.push(PracticeRow {
            name: name.clone(),
            curve: (0..=runs)
                .map(|k| curve.get(k).map(|c| num(&c["practised_rmse_rad"])).unwrap_or_else(|| "-".into()))
                .collect(),
            vs_best: format!("{}×", fmt(&v["improvement_over_best_model_based"], 2)),
            beats: v["runs_to_beat_best_model_based"]
                .as_u64()
                .map(|k| format!("{k} run(s)"))
                .unwrap_or_else(|| "never".into()),
            practised: pct("practised_change"),
            held: pct("held_out_change"),
            rows_added: curve.last().map(|c| fmt(&c["rows_added"], 0)).unwrap_or_default(),
            stopped: v["stopped"]
                .as_array()
                .filter(|a| !a.is_empty())
                .map(|st| st.iter().filter_map(|x| x.as_str()).collect::<Vec<_>>().join("; ")),
        });
    }
    Some(PracticeView {
        runs,
        references: list("references"),
        held_out: if held_out.is_empty() { "none".into() } else { held_out },
        best_model_based: num(&p["best_model_based_rmse_rad"]),
        rows,
    })
}

/// The learning curve of `[practice]` (empty without practice).
pub fn practice_table(report: &Value) -> String {
    use std::fmt::Write as _;
    let Some(pv) = practice_view(report) else { return String::new() };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "practice: RMSE [rad] on the practised references ({}) after 0..{} practice runs, mean over seeds; held out: {}; best model-based there {}:",
        pv.references, pv.runs, pv.held_out, pv.best_model_based
    );
    let mut head = format!("{:<28}", "model");
    for k in 0..=pv.runs {
        head.push_str(&format!(" {:>9}", format!("run {k}")));
    }
    let _ = writeln!(
        s,
        "{head} {:>10} {:>12} {:>10} {:>10} {:>9}",
        "vs best", "beats after", "practised", "held out", "rows"
    );
    for r in &pv.rows {
        let mut line = format!("{:<28}", r.name);
        for c in &r.curve {
            line.push_str(&format!(" {c:>9}"));
        }
        let _ = writeln!(
            s,
            "{line} {:>10} {:>12} {:>10} {:>10} {:>9}",
            r.vs_best, r.beats, r.practised, r.held, r.rows_added
        );
        if let Some(st) = &r.stopped {
            let _ = writeln!(s, "  stopped early: {st}");
        }
    }
    s
}

/// The learning curve as a Markdown table (the recording's practice document).
pub fn practice_markdown(report: &Value) -> String {
    let Some(pv) = practice_view(report) else { return String::new() };
    let mut s = format!(
        "# Practice: the learning curve\n\nRMSE [rad] on the practised references ({}) after 0..{} practice runs, \
         mean over seeds. Best model-based baseline there: {}. Held out from practice: {}.\n\n| model |",
        pv.references, pv.runs, pv.best_model_based, pv.held_out
    );
    for k in 0..=pv.runs {
        s.push_str(&format!(" run {k} |"));
    }
    s.push_str(" vs best model-based | beats it after | practised change | held-out change |\n|---|");
    s.push_str(&"---|".repeat(pv.runs + 5));
    s.push('\n');
    for r in &pv.rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.name,
            r.curve.join(" | "),
            r.vs_best,
            r.beats,
            r.practised,
            r.held
        ));
    }
    s
}

/// The run's answer in two lines: the verdict of the gates, and the best
/// learned controller against the best model-based one, with its share of
/// the static headroom and the bounds (static oracle, ILC, oracle).
pub fn verdict_lines(report: &Value) -> Vec<String> {
    let th = report["thresholds"].as_array().map(|a| a.as_slice()).unwrap_or(&[]);
    let failed: Vec<&str> = th.iter().filter(|t| t["pass"] != true).filter_map(|t| t["name"].as_str()).collect();
    let pass = report["pass"].as_bool() == Some(true);
    let mut out = vec![if th.is_empty() {
        format!("{}: this scenario gates nothing", if pass { "PASS" } else { "FAIL" })
    } else if failed.is_empty() {
        format!("PASS: all {} gates hold", th.len())
    } else {
        format!("FAIL: {} of {} gates fail ({})", failed.len(), th.len(), failed.join("; "))
    }];
    let over = if report["verdict"]["over"] == "drawn" { "over the drawn references: " } else { "" };
    out.extend(verdict_line(&report["verdict"]).map(|l| format!("{over}{l}")));
    out.extend(verdict_line(&report["verdict_named"]).map(|l| format!("over the named references: {l}")));
    out.extend(verdict_line(&report["verdict_shifted"]).map(|l| format!("over the shifted references: {l}")));
    out.extend(near_and_shifted(report));
    out.extend(crate::eval::tuning::line(&report["seeds"]["tuning"]));
    out
}

/// The verdict's best learned controller near the training data (the drawn
/// references) and away from it (the shifted ones), each distribution with
/// its coverage; says so when it wins only near the data.
pub fn near_and_shifted(report: &Value) -> Option<String> {
    let name = report["verdict"]["best_learned"]["name"].as_str()?;
    let (near, shifted) = (&report["improvement"][name], &report["improvement_shifted"][name]);
    let (n, s) = (near["over_best_model_based"].as_f64()?, shifted["over_best_model_based"].as_f64()?);
    let worst = |v: &Value| v["over_best_model_based_worst"].as_f64().map(|w| format!("{w:.2}")).unwrap_or("-".into());
    let cov = |key: &str| {
        let c = &report[key]["coverage"];
        match (c["nn_distance_median"].as_f64(), c["speed_ratio"].as_f64()) {
            (Some(d), Some(r)) => {
                format!("median distance to the nearest training row {d:.2}, peak speed {r:.2}× the training data's")
            }
            _ => "coverage not measured".into(),
        }
    };
    let held = report["drawn"]["coverage"]["held_out_median"]
        .as_f64()
        .or(report["shifted"]["coverage"]["held_out_median"].as_f64())
        .map(|h| format!("; a held-out training episode: {h:.2}"))
        .unwrap_or_default();
    let near_text = if report["drawn"].is_null() {
        "the named references".to_string()
    } else {
        format!("the references drawn near the training data ({})", cov("drawn"))
    };
    let tail = match (n > 1.0, s > 1.0) {
        (true, false) => "; it wins only near the training data",
        (true, true) => "; it wins on both",
        _ => "",
    };
    Some(format!(
        "near and shifted: {name} over the best model-based controller {n:.2}× (worst seed {}) on {near_text} and {s:.2}× ({}) on the references shifted away from it ({}{held}){tail}",
        worst(near),
        worst(shifted),
        cov("shifted"),
    ))
}

/// The best learned controller against the best model-based one, its share
/// of the static headroom and the bounds, from a `verdict` block.
fn verdict_line(v: &Value) -> Option<String> {
    let (bl, mb) = (&v["best_learned"], &v["best_model_based"]);
    let (Some(l), Some(m)) = (bl["name"].as_str(), mb["name"].as_str()) else { return None };
    {
        let share = match (bl["static_headroom_share"].as_f64(), bl["static_headroom_share_worst"].as_f64()) {
            (Some(s), Some(w)) => format!(
                "; it captured {} of the static headroom over its base ({} on the worst seed)",
                percent(s),
                percent(w)
            ),
            _ => String::new(),
        };
        let bounds: Vec<String> =
            [("static_oracle", "static_oracle_rmse_rad"), ("ilc", "ilc_rmse_rad"), ("oracle", "oracle_rmse_rad")]
                .iter()
                .filter_map(|(n, k)| v[*k].as_f64().map(|x| format!("{n} {x:.4}")))
                .collect();
        let per_reference = match (bl["over_best_model_based_median"].as_f64(), bl["over_best_model_based_geomean"].as_f64()) {
            (Some(md), Some(g)) => format!(
                "; per reference: median {md:.2}× (worst seed {}), geometric mean {g:.2}× (worst seed {}), pooled without lost movements {}×",
                fmt(&bl["over_best_model_based_median_worst"], 2),
                fmt(&bl["over_best_model_based_geomean_worst"], 2),
                fmt(&bl["over_best_model_based_kept"], 2),
            ),
            _ => String::new(),
        };
        let lost = |e: &Value| match (e["lost"].as_f64(), e["lost_worst"].as_f64()) {
            (Some(m), Some(w)) => format!("{:.1} per seed (worst {w:.0})", m),
            _ => "?".into(),
        };
        Some(format!(
            "best learned {l} {} rad (worst seed {}) vs best model-based {m} {} rad: {}× (the ratio of their RMSE pooled over the references, per seed, mean over seeds), {}× on the worst seed{per_reference}; movements lost (largest joint error above the bound): {l} {}, {m} {}{share}{}",
            fmt(&bl["rmse_rad"], 4),
            fmt(&bl["rmse_rad_worst"], 4),
            fmt(&mb["rmse_rad"], 4),
            fmt(&bl["over_best_model_based"], 2),
            fmt(&bl["over_best_model_based_worst"], 2),
            lost(bl),
            lost(mb),
            if bounds.is_empty() { String::new() } else { format!("; bounds: {} rad", bounds.join(", ")) }
        ))
    }
}

/// The stdout table.
pub fn table(report: &Value) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    if let Some(note) = report["control"]["note"].as_str() {
        let kind = report["control"]["null_models"].as_str().unwrap_or("zero");
        let _ = writeln!(s, "CONTROL RUN (--null-models={kind}): {note}");
    }
    for t in tables(report) {
        s.push_str(&t.text());
    }
    if let Some(msg) = report["offline"]["sarcos"].as_str() {
        let _ = writeln!(s, "SARCOS: {msg}");
    }
    let _ = writeln!(s, "{}", preview_line(report));
    if let Some(line) = cache_line(report) {
        let _ = writeln!(s, "{line}");
    }
    s.push_str(&practice_table(report));
    for line in verdict_lines(report).iter().skip(1) {
        let _ = writeln!(s, "verdict: {line}");
    }
    match report["thresholds"].as_array() {
        Some(th) if !th.is_empty() => {
            let _ = writeln!(s, "thresholds:");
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
        _ => {
            let _ = writeln!(s, "thresholds: none (this scenario gates nothing)");
        }
    }
    s
}

/// report.md
pub fn markdown(report: &Value) -> String {
    markdown_with(report, &|file: &str| Some(file.to_string()))
}

/// Where the fits came from (None for a run that fitted nothing).
fn cache_line(report: &Value) -> Option<String> {
    let c = &report["fit_cache"];
    let n = c["fits"].as_u64().filter(|&n| n > 0)?;
    let Some(dir) = c["dir"].as_str() else {
        return Some(format!("fit cache: off, {n} fits"));
    };
    let mut parts = vec![format!("{} of {n} fits cached", c["cached"].as_u64().unwrap_or(0))];
    let not_stored = c["not_stored"].as_u64().unwrap_or(0);
    for (k, what) in [("fitted", "fitted"), ("refitted", "refitted (entry unusable)")] {
        let v = c[k].as_u64().unwrap_or(0);
        if v > 0 {
            parts.push(format!("{v} {what}{}", if not_stored == 0 && k == "fitted" { " and stored" } else { "" }));
        }
    }
    if not_stored > 0 {
        parts.push(format!("{not_stored} not stored"));
    }
    let loops = c["loop_figures"].as_u64().unwrap_or(0);
    if loops > 0 {
        let read = c["loop_records_read"].as_u64().unwrap_or(0);
        parts.push(format!("{read} of {loops} loop figures from their records"));
    }
    Some(format!("fit cache ({dir}): {}", parts.join(", ")))
}

/// The preview every feedforward used, next to the plant's actuator lag.
fn preview_line(report: &Value) -> String {
    let pv = &report["identified"]["preview"];
    let mean = pv["preview_s"].as_f64().unwrap_or(f64::NAN);
    let worst = pv["preview_s_worst"].as_f64().filter(|w| (w - mean).abs() > 5e-5);
    format!(
        "preview of every feedforward but the oracle's: {} ms{}{}; the plant's actuator lag: {}",
        fmt(&json_ms(&pv["preview_s"]), 1),
        if pv["auto"].as_bool() == Some(true) {
            " (\"auto\": identified on each seed's training rows"
        } else {
            " (set"
        },
        worst.map_or(")".to_string(), |w| format!(", mean over seeds; largest {:.1} ms)", 1e3 * w)),
        pv["plant_lag_s"].as_f64().map_or("none".to_string(), |t| format!("{:.1} ms", 1e3 * t))
    )
}

/// The report in Markdown with the figures of `report["figures"]` embedded
/// where `image` gives their address (`None`: left out).
pub fn markdown_with(report: &Value, image: &dyn Fn(&str) -> Option<String>) -> String {
    let verdict = verdict_lines(report);
    let mut s = format!("# harness run: {} — {}\n\n", report["scenario"].as_str().unwrap_or(""), verdict[0]);
    if let Some(note) = report["control"]["note"].as_str() {
        let kind = report["control"]["null_models"].as_str().unwrap_or("zero");
        s.push_str(&format!("**Control run (`--null-models={kind}`)**: {note}.\n\n"));
    }
    for line in &verdict[1..] {
        let mut c = line.chars();
        let cap: String = c.next().map(|f| f.to_uppercase().chain(c).collect()).unwrap_or_default();
        s.push_str(&format!("{cap}\n\n"));
    }
    s.push_str(&format!(
        "seed {} ({} seed(s)), harness {}, MuJoCo {}\n\n",
        report["seed"],
        report["seeds"]["count"],
        report["versions"]["harness"].as_str().unwrap_or(""),
        report["versions"]["mujoco"].as_str().unwrap_or("")
    ));
    if let Some(th) = report["thresholds"].as_array().filter(|t| !t.is_empty()) {
        s.push_str("| gate | value | |\n| --- | ---: | --- |\n");
        for t in th {
            let note = t["note"].as_str().filter(|n| !n.is_empty()).map(|n| format!(" ({n})")).unwrap_or_default();
            s.push_str(&format!(
                "| `{}` | {} | {}{note} |\n",
                t["name"].as_str().unwrap_or(""),
                num(&t["value"]),
                if t["pass"].as_bool() == Some(true) { "PASS" } else { "**FAIL**" }
            ));
        }
        s.push('\n');
    }
    for t in tables(report) {
        s.push_str(&t.markdown());
        s.push('\n');
    }
    if let Some(msg) = report["offline"]["sarcos"].as_str() {
        s.push_str(&format!("SARCOS: {msg}\n\n"));
    }
    if let Some(line) = cache_line(report) {
        s.push_str(&format!("{line}\n\n"));
    }
    let practice = practice_markdown(report);
    if !practice.is_empty() {
        s.push_str(&practice.replacen("# Practice", "## Practice", 1));
        s.push('\n');
    }
    for f in report["figures"].as_array().into_iter().flatten() {
        if let Some(src) = f["file"].as_str().and_then(image) {
            s.push_str(&format!("![{}]({src})\n\n", f["caption"].as_str().unwrap_or("")));
        }
    }
    s.push_str("## Identified model-based baselines (mean over seeds)\n\n");
    let id = &report["identified"]["rigid_body_friction"];
    let ii = &report["identified"]["rigid_body_identified"];
    s.push_str("rigid_body_friction: friction over the nominal model; rigid_body_identified: inertial parameters, armature and friction by least squares.\n\n");
    s.push_str("| joint | friction: viscous [N m s/rad] | Coulomb [N m] | offset [N m] | identified: viscous | Coulomb | offset | armature [kg m²] | link mass [kg], nominal → identified |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    for j in 0..7 {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} → {} |\n",
            j + 1,
            fmt(&id["viscous"][j], 3),
            fmt(&id["coulomb"][j], 3),
            fmt(&id["offset"][j], 3),
            fmt(&ii["viscous"][j], 3),
            fmt(&ii["coulomb"][j], 3),
            fmt(&ii["offset"][j], 3),
            fmt(&ii["armature"][j], 3),
            fmt(&ii["nominal_mass"][j], 2),
            fmt(&ii["mass"][j], 2)
        ));
    }
    s.push_str(&format!("\n{}\n", preview_line(report)));
    if report["resources"].is_object() {
        let r = &report["resources"];
        let wall = r["wall_s"].as_f64().unwrap_or(0.0);
        s.push_str(&format!("\n## Resources\n\nwall {wall:.1} s, {}\n", crate::report::resources::line(r)));
        if r["host"].is_object() {
            s.push_str(&format!("\non {}\n", crate::report::resources::host_line(&r["host"])));
        }
    }
    s.push_str("\n## Time per stage (s, summed over seeds)\n\n| stage | seconds |\n| --- | --- |\n");
    if let Some(t) = report["timing_s"].as_object() {
        for (k, v) in t {
            s.push_str(&format!("| {k} | {:.2} |\n", v.as_f64().unwrap_or(0.0)));
        }
    }
    s.push_str(&format!("\n**{}**\n", if report["pass"].as_bool() == Some(true) { "PASS" } else { "FAIL" }));
    s
}

/// Where the time went, one line: report.json's `timing_s` by stage group
/// (the part of a stage's name before its first dot: every `rollout.*`
/// together), the largest first, each with its largest stage.
pub fn timing_line(report: &Value) -> String {
    let Some(t) = report["timing_s"].as_object() else { return String::new() };
    let mut groups: Vec<(String, f64, String, f64)> = Vec::new();
    for (k, v) in t.iter().filter(|(k, _)| k.as_str() != "total") {
        let x = v.as_f64().unwrap_or(0.0);
        let g = k.split('.').next().unwrap_or(k).to_string();
        match groups.iter_mut().find(|e| e.0 == g) {
            Some(e) => {
                e.1 += x;
                if x > e.3 {
                    (e.2, e.3) = (k.clone(), x);
                }
            }
            None => groups.push((g, x, k.clone(), x)),
        }
    }
    groups.sort_by(|a, b| b.1.total_cmp(&a.1));
    let parts: Vec<String> = groups
        .iter()
        .filter(|g| g.1 >= 0.05)
        .map(
            |(g, x, top, y)| {
                if top == g {
                    format!("{g} {x:.1}")
                } else {
                    format!("{g} {x:.1} (largest {top} {y:.1})")
                }
            },
        )
        .collect();
    format!(
        "time per stage (s, each seed's wall time summed over seeds; report.md lists every stage): {}\n",
        parts.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(near: f64, shifted: f64) -> Value {
        serde_json::json!({
            "verdict": {"best_learned": {"name": "gp_residual"}},
            "improvement": {"gp_residual": {"over_best_model_based": near, "over_best_model_based_worst": near - 0.1}},
            "improvement_shifted": {"gp_residual": {"over_best_model_based": shifted, "over_best_model_based_worst": shifted - 0.1}},
            "drawn": {"coverage": {"nn_distance_median": 2.5, "speed_ratio": 0.3, "held_out_median": 3.2}},
            "shifted": {"coverage": {"nn_distance_median": 4.0, "speed_ratio": 1.3}},
        })
    }

    #[test]
    fn the_near_and_shifted_line_says_when_a_model_wins_only_near_the_data() {
        let l = near_and_shifted(&report(2.0, 0.8)).unwrap();
        assert!(
            l.contains("2.00×") && l.contains("0.80×") && l.ends_with("it wins only near the training data"),
            "{l}"
        );
        assert!(
            l.contains("distance to the nearest training row 2.50") && l.contains("4.00") && l.contains("3.20"),
            "{l}"
        );
        assert!(near_and_shifted(&report(2.0, 1.5)).unwrap().ends_with("it wins on both"));
        assert!(!near_and_shifted(&report(0.9, 0.8)).unwrap().contains("wins"));
        let mut off = report(2.0, 0.8);
        off["improvement_shifted"] = Value::Null;
        assert!(near_and_shifted(&off).is_none(), "no line without shifted references");
    }
}
