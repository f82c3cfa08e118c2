//! The README's figures come from a file a run wrote: its answer table, the
//! shares, distances and timing it quotes must equal docs/results/figure8.md
//! (the report.md of `harness run scenarios/figure8.toml`), and it stays short.

use std::collections::BTreeMap;

use crate::common::*;

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Per controller of the Markdown table under the bold title that starts
/// with `title`: (RMSE mean, worst, ratio over the best model-based, its worst).
fn tracking_rows(report: &str, title: &str) -> BTreeMap<String, [String; 4]> {
    table_cells(report, title)
        .into_iter()
        .map(|(name, c)| {
            let mean = c[1].split(" ±").next().unwrap_or("").to_string();
            (name, [mean, c[2].clone(), c[5].clone(), c[6].clone()])
        })
        .collect()
}

#[test]
fn the_readme_answer_table_is_the_committed_run_and_the_readme_is_short() {
    let readme = read("README.md");
    let report = read("docs/results/figure8.md");
    assert!(readme.lines().count() <= 200, "README.md has {} lines (at most 200)", readme.lines().count());
    let tables = [
        tracking_rows(&report, "closed-loop tracking, pooled over 6 references drawn per seed"),
        tracking_rows(&report, "the same, pooled over the 4 named references"),
        tracking_rows(&report, "the same, pooled over 6 references per seed shifted"),
    ];
    let section = &readme[readme.find("## The answer today").expect("the answer section")..];
    let mut rows = 0;
    for line in section.lines().skip_while(|l| !l.starts_with("| controller")).skip(2) {
        if !line.starts_with('|') {
            break;
        }
        let c: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let name = c[0].split(' ').next().unwrap();
        let name = if name == "ilc," { "ilc" } else { name };
        for (k, t) in tables.iter().enumerate() {
            let want = match t.get(name) {
                None => "–".to_string(),
                Some([m, w, r, rw]) if r.is_empty() => format!("{m} ({w})"),
                Some([m, w, r, rw]) => format!("{m} ({w}), {r} ({rw})"),
            };
            assert_eq!(
                c[k + 1],
                want,
                "README answer table, {name}, column {}: docs/results/figure8.md says {want}",
                k + 1
            );
        }
        rows += 1;
    }
    assert!(rows >= 6, "the answer table has {rows} rows");
    // the shares, distances and timing the README quotes
    let shares: Vec<String> = report
        .match_indices("captured +")
        .map(|(i, _)| {
            let s = &report[i + "captured +".len()..];
            let a: String = s.chars().take_while(char::is_ascii_digit).collect();
            let w = &s[s.find("(+").expect("worst share") + 2..];
            let b: String = w.chars().take_while(char::is_ascii_digit).collect();
            format!("{a} % ({b} %)")
        })
        .collect();
    let near_share = shares[0].replacen(" (", " of the static headroom near\nthe data (", 1);
    assert!(readme.contains(&near_share.replace(" %)", " % on the worst seed)")), "near share {}", shares[0]);
    assert!(readme.contains(&format!("and {} shifted", shares[2])), "shifted share {}", shares[2]);
    let num_after = |key: &str, nth: usize| -> String {
        let (i, _) = report.match_indices(key).nth(nth).unwrap_or_else(|| panic!("'{key}' #{nth} in the report"));
        report[i + key.len()..].chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect()
    };
    let near_d = num_after("median distance to the nearest training row ", 0);
    let shifted_d = num_after("median distance to the nearest training row ", 1);
    let held = num_after("a held-out training episode: ", 0);
    assert!(readme.contains(&format!("distance of {shifted_d} against {near_d} near")), "{shifted_d} / {near_d}");
    assert!(readme.contains(&format!("at {held}.")), "held-out {held}");
    let res = report.lines().find(|l| l.starts_with("wall ")).expect("the report's resources line");
    let wall = res.trim_start_matches("wall ").split(' ').next().unwrap();
    assert!(readme.contains(&format!("PASS in {wall} s")), "the README's timing is the run's: {res}");
}

/// The cells of every row of the Markdown table under the bold title that starts with `title`, by controller.
fn table_cells(report: &str, title: &str) -> BTreeMap<String, Vec<String>> {
    let start = report.find(&format!("**{title}")).unwrap_or_else(|| panic!("no table '{title}' in the report"));
    let mut out = BTreeMap::new();
    for line in report[start..].lines().skip(2) {
        if !line.starts_with('|') {
            if !out.is_empty() {
                break;
            }
            continue;
        }
        let c: Vec<String> = line.trim_matches('|').split('|').map(|s| s.trim().to_string()).collect();
        if c[0] != "controller" && !c[0].starts_with("---") {
            out.insert(c[0].clone(), c);
        }
    }
    out
}

/// docs/findings.md's table of the verdict's scale (seeds 7-11) is the
/// committed report.md of `harness run scenarios/figure8_tuning.toml`.
#[test]
fn the_findings_scale_table_is_the_committed_tuning_run() {
    let findings = read("docs/findings.md");
    let report = read("docs/results/figure8_tuning.md");
    let mrad = |v: &str| format!("{:.1}", v.split(" ±").next().unwrap().parse::<f64>().unwrap() * 1000.0);
    let expect = |title: &str, ilc: bool| -> Vec<String> {
        let t = table_cells(&report, title);
        let pair = |c: &str| format!("{} ({})", mrad(&t[c][1]), mrad(&t[c][2]));
        let share = |c: &str| format!("{} ({})", t[c][7].trim_start_matches('+'), t[c][8].trim_start_matches('+'));
        vec![
            pair("rigid_body_identified"),
            pair("gp_residual"),
            share("gp_residual"),
            format!("{}, {}", pair("tucker_affine_residual"), share("tucker_affine_residual")),
            pair("static_oracle"),
            if ilc { pair("ilc") } else { "–".to_string() },
            pair("oracle"),
        ]
    };
    for (row, title, ilc) in [
        ("6 drawn per seed (the verdict)", "closed-loop tracking, pooled over 6 references drawn per seed", false),
        ("4 named", "the same, pooled over the 4 named references", true),
    ] {
        let line = findings
            .lines()
            .find(|l| l.starts_with(&format!("| {row} |")))
            .unwrap_or_else(|| panic!("docs/findings.md has no row '{row}'"));
        let cells: Vec<String> = line.trim_matches('|').split('|').skip(1).map(|s| s.trim().to_string()).collect();
        assert_eq!(cells, expect(title, ilc), "docs/findings.md, row '{row}', against docs/results/figure8_tuning.md");
    }
}

/// docs/findings.md's table of the feedforward posture, both ways on two
/// sets of seeds, is the committed report.md of each of its four runs.
#[test]
fn the_findings_posture_table_is_the_four_committed_runs() {
    let findings = read("docs/findings.md");
    let mrad = |v: &str| format!("{:.1}", v.split(" ±").next().unwrap().parse::<f64>().unwrap() * 1000.0);
    let title = "closed-loop tracking, pooled over 6 references drawn per seed";
    let mut rows = 0;
    for line in findings.lines().filter(|l| l.starts_with("| measured") || l.starts_with("| desired")) {
        let c: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let file = match (c[0].split(' ').next().unwrap(), c[1]) {
            ("measured", "7–11") => "docs/results/figure8_tuning.md",
            ("measured", "201–205") => "docs/results/figure8_201.md",
            ("desired", "7–11") => "docs/results/figure8_desired.md",
            ("desired", "201–205") => "docs/results/figure8_desired_201.md",
            other => panic!("docs/findings.md: a posture row of no committed run: {other:?}"),
        };
        let t = table_cells(&read(file), title);
        let pair = |k: &str| format!("{} ({})", mrad(&t[k][1]), mrad(&t[k][2]));
        let mb = ["rigid_body", "rigid_body_friction", "rigid_body_identified"];
        let mut want: Vec<String> = mb.iter().map(|k| pair(k)).collect();
        want.push(mb.iter().map(|k| t[*k][10].clone()).collect::<Vec<_>>().join(", "));
        let g = &t["gp_residual"];
        want.push(format!("{} ({})", g[5], g[6]));
        want.push(g[9].clone());
        let got: Vec<String> = c[2..].iter().map(|s| s.to_string()).collect();
        assert_eq!(got, want, "docs/findings.md, row '{} {}', against {file}", c[0], c[1]);
        rows += 1;
    }
    assert_eq!(rows, 4, "the posture table has {rows} rows");
}

/// The README's cold-cache timing is the committed report.md of figure8.toml
/// run with an empty fit cache, and that run printed the same numbers as the
/// warm one (docs/results/figure8.md): every line before its resources but
/// the fit cache's count.
#[test]
fn the_cold_run_gives_the_warm_runs_numbers_and_the_readmes_timing() {
    let readme = read("README.md");
    let (warm, cold) = (read("docs/results/figure8.md"), read("docs/results/figure8_cold.md"));
    let body = |r: &str| -> Vec<String> {
        r.lines()
            .take_while(|l| !l.starts_with("## Resources"))
            .filter(|l| !l.starts_with("fit cache"))
            .map(str::to_string)
            .collect()
    };
    let (w, c) = (body(&warm), body(&cold));
    assert!(w.len() > 100, "the warm report has {} lines", w.len());
    for (k, (a, b)) in w.iter().zip(&c).enumerate() {
        assert_eq!(a, b, "line {} differs between the warm and the cold run", k + 1);
    }
    assert_eq!(w.len(), c.len());
    let fits = cold.lines().find(|l| l.starts_with("fit cache")).expect("the cold run's fit-cache line");
    assert!(fits.contains(": 0 of "), "the cold run started from an empty cache: {fits}");
    let res = cold.lines().find(|l| l.starts_with("wall ")).expect("the cold report's resources line");
    let quoted = format!("PASS in {}", res.trim_start_matches("wall ").replacen(", CPU", " (CPU", 1));
    assert!(readme.contains(&format!("{quoted})")), "the README's cold timing is the run's: {res}");
    // and names the machine both runs were on, as their reports do
    for r in [&warm, &cold] {
        let on = r.lines().find(|l| l.starts_with("on ")).expect("a report's host line");
        assert!(readme.contains(on.trim_start_matches("on ")), "the README names the host: {on}");
    }
}
