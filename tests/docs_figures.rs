//! Figures cannot go stale: every figure README.md and docs/ quote from a
//! run (a ratio "N×", a share or nMSE "N %", an error "N mrad") sits in a
//! section that names the file the run wrote (`docs/results/NAME.md`, a
//! run's report.md, or `docs/results/NAME.csv`, what `harness sarcos`
//! wrote), and each such figure is a number of that file (as printed, or
//! rounded from it; "N mrad" also from a value in rad). A section that names
//! no such file may quote no ratio or share with decimals and no error in
//! mrad. Every file under docs/results/ is named by some page.

use std::collections::BTreeSet;

use crate::common::*;

/// A figure quoted in a page: its number as written and its unit.
#[derive(Debug)]
struct Figure {
    number: String,
    unit: &'static str,
}

const UNITS: [&str; 3] = ["×", "%", "mrad"];

/// The text without fenced code blocks and inline code spans.
fn prose(text: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced {
            let mut code = false;
            for ch in line.chars() {
                if ch == '`' {
                    code = !code;
                } else if !code {
                    out.push(ch);
                }
            }
            out.push('\n');
        }
    }
    out
}

/// A number (digits, optionally a decimal part) starting at byte `i` of
/// `s`, not part of a longer word or number; its end.
fn number_at(s: &str, i: usize) -> Option<usize> {
    let b = s.as_bytes();
    if !b[i].is_ascii_digit() {
        return None;
    }
    if let Some(prev) = s[..i].chars().next_back() {
        if prev.is_alphanumeric() || prev == '.' || prev == '_' || prev == '·' {
            return None;
        }
    }
    let mut j = i;
    while j < b.len() && b[j].is_ascii_digit() {
        j += 1;
    }
    if j + 1 < b.len() && b[j] == b'.' && b[j + 1].is_ascii_digit() {
        j += 1;
        while j < b.len() && b[j].is_ascii_digit() {
            j += 1;
        }
    }
    Some(j)
}

/// Every figure of a section: a number (or a range "a–b") followed by ×, %
/// or mrad, with at most one space between.
fn figures(section: &str) -> Vec<Figure> {
    let s = prose(section);
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let Some(mut end) = number_at(&s, i) else {
            i += s[i..].chars().next().map_or(1, char::len_utf8);
            continue;
        };
        let mut numbers = vec![s[i..end].to_string()];
        if let Some(rest) = s[end..].strip_prefix('–') {
            let k = end + '–'.len_utf8();
            if let Some(e2) = rest.chars().next().filter(char::is_ascii_digit).and_then(|_| number_at(&s, k)) {
                numbers.push(s[k..e2].to_string());
                end = e2;
            }
        }
        let after = s[end..].strip_prefix(' ').unwrap_or(&s[end..]);
        if let Some(unit) = UNITS
            .iter()
            .find(|u| after.starts_with(**u) && !after[u.len()..].chars().next().is_some_and(|c| c.is_alphanumeric()))
        {
            out.extend(numbers.into_iter().map(|number| Figure { number, unit }));
        }
        i = end;
    }
    out
}

/// Every number printed in a file.
fn numbers_of(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        match number_at(text, i) {
            Some(end) => {
                out.push(text[i..end].to_string());
                i = end;
            }
            None => i += text[i..].chars().next().map_or(1, char::len_utf8),
        }
    }
    out
}

fn decimals(n: &str) -> usize {
    n.split('.').nth(1).map_or(0, str::len)
}

/// Whether the figure is one of the source's numbers, as printed or rounded
/// from one with more decimals, or ("mrad") a value in rad times 1000.
fn backed(f: &Figure, source: &[String]) -> bool {
    let want: f64 = f.number.parse().unwrap();
    let d = decimals(&f.number);
    let tol = 0.5 * 10f64.powi(-(d as i32)) + 1e-9;
    source.iter().any(|t| {
        let v: f64 = t.parse().unwrap_or(f64::NAN);
        *t == f.number
            || (decimals(t) > d && (v - want).abs() <= tol)
            || (f.unit == "mrad" && decimals(t) >= 4 && (v * 1000.0 - want).abs() <= tol)
    })
}

/// The files under docs/results/ a section names.
fn sources(section: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in section.match_indices("results/") {
        let name: String = section[i + "results/".len()..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || matches!(c, '_' | '-' | '.'))
            .collect();
        let name = name.trim_end_matches('.');
        if name.ends_with(".md") || name.ends_with(".csv") {
            out.insert(name.to_string());
        }
    }
    out
}

fn pages() -> Vec<(String, String)> {
    let mut names = vec!["README.md".to_string()];
    let mut docs: Vec<String> = std::fs::read_dir(root().join("docs"))
        .expect("docs/")
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
        .filter(|n| n.ends_with(".md"))
        .map(|n| format!("docs/{n}"))
        .collect();
    docs.sort();
    names.extend(docs);
    names
        .into_iter()
        .map(|n| {
            let text = std::fs::read_to_string(root().join(&n)).unwrap_or_else(|e| panic!("{n}: {e}"));
            (n, text)
        })
        .collect()
}

/// A page's sections: the heading line that opens each and its text.
fn sections(text: &str) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = vec![("(top)".into(), String::new())];
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        }
        if !fenced && line.starts_with('#') {
            out.push((line.to_string(), String::new()));
        }
        let last = out.last_mut().unwrap();
        last.1.push_str(line);
        last.1.push('\n');
    }
    out
}

#[test]
fn every_figure_the_docs_quote_is_a_number_of_the_file_a_run_wrote() {
    let results = root().join("docs/results");
    let mut problems = Vec::new();
    let mut cited = BTreeSet::new();
    let mut checked = 0;
    for (page, text) in pages() {
        for (heading, body) in sections(&text) {
            let names = sources(&body);
            let mut source = Vec::new();
            for n in &names {
                match std::fs::read_to_string(results.join(n)) {
                    Ok(t) => source.extend(numbers_of(&t)),
                    Err(e) => {
                        problems.push(format!("{page}, {heading}: names docs/results/{n}, which cannot be read: {e}"))
                    }
                }
                cited.insert(n.clone());
            }
            for f in figures(&body) {
                let quoted = format!("{} {}", f.number, f.unit);
                if names.is_empty() {
                    if f.unit == "mrad" || f.number.contains('.') {
                        problems.push(format!("{page}, {heading}: '{quoted}' names no file a run wrote"));
                    }
                } else {
                    checked += 1;
                    if !backed(&f, &source) {
                        problems.push(format!("{page}, {heading}: '{quoted}' is no number of {names:?}"));
                    }
                }
            }
        }
    }
    for e in std::fs::read_dir(&results).expect("docs/results") {
        let n = e.unwrap().file_name().to_string_lossy().to_string();
        if (n.ends_with(".md") || n.ends_with(".csv")) && !cited.contains(&n) {
            problems.push(format!("docs/results/{n} is named by no page"));
        }
    }
    assert!(problems.is_empty(), "{} stale or unbacked figures:\n{}", problems.len(), problems.join("\n"));
    assert!(checked > 100, "only {checked} figures checked against their files");
}

/// The checker itself: it finds figures and ranges, skips code, and tells a
/// figure its file printed (or rounded, or in rad) from one it did not.
#[test]
fn the_figure_checker_reads_figures_and_their_files() {
    let f = figures("x 2.54× (2.36× worst), 1.35–1.67× and 63 % `0.5 %` ×1.6 rbf2 % 26.4 mrad; 10 s");
    let got: Vec<String> = f.iter().map(|f| format!("{}{}", f.number, f.unit)).collect();
    assert_eq!(got, ["2.54×", "2.36×", "1.35×", "1.67×", "63%", "26.4mrad"]);
    let source = numbers_of("| gp | 0.0264 ± 0.0011 | 2.544× | +63 % | x2.36 |");
    let fig = |n: &str, unit| Figure { number: n.into(), unit };
    assert!(backed(&fig("2.54", "×"), &source));
    assert!(backed(&fig("26.4", "mrad"), &source));
    assert!(backed(&fig("63", "%"), &source));
    assert!(!backed(&fig("2.55", "×"), &source), "2.544 does not round to 2.55");
    assert!(!backed(&fig("2.36", "×"), &source), "a number inside a word is not printed");
    assert!(!backed(&fig("26.5", "mrad"), &source));
    assert_eq!(
        sources("see [r](results/figure8.md) and docs/results/sarcos.csv."),
        BTreeSet::from(["figure8.md".to_string(), "sarcos.csv".to_string()])
    );
}

/// The overlays under docs/results/ that ran the committed reports load, and
/// each report names the scenario beside it.
#[test]
fn every_overlay_beside_a_committed_report_loads_and_ran_it() {
    let results = root().join("docs/results");
    let mut n = 0;
    for e in std::fs::read_dir(&results).expect("docs/results") {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "toml") {
            let sc =
                harness::scenario::Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let report = path.with_extension("md");
            let text = std::fs::read_to_string(&report).unwrap_or_else(|e| panic!("{}: {e}", report.display()));
            assert!(
                text.starts_with(&format!("# harness run: {} ", sc.name)),
                "{} is not the report of {}",
                report.display(),
                path.display()
            );
            n += 1;
        }
    }
    assert!(n >= 5, "{n} overlays under docs/results");
}
