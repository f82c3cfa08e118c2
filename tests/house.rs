//! House rules on the sources themselves: every file in `src/` at most 600
//! lines, every function at most 120, and no import circle among the files
//! of one stage (`src/<stage>/`), read from their `use` paths.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 600;
const MAX_FN_LINES: usize = 120;
/// Generated bindings, kept whole.
const EXEMPT: [&str; 1] = ["src/sim/mujoco/sys.rs"];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap().to_string_lossy().replace('\\', "/")
}

/// (name, first line, length) of every function longer than `max` lines in
/// rustfmt-formatted `text`: a `fn` line and the closing brace at its
/// indentation (a function without one is reported with length `usize::MAX`).
fn long_functions(text: &str, max: usize) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let indent = l.len() - t.len();
        let is_fn = [
            "fn ",
            "pub fn ",
            "pub(crate) fn ",
            "pub(super) fn ",
            "const fn ",
            "pub const fn ",
            "unsafe fn ",
            "pub unsafe fn ",
        ]
        .iter()
        .any(|p| t.starts_with(p));
        if !is_fn || t.ends_with(';') {
            continue;
        }
        let close = format!("{}}}", " ".repeat(indent));
        let name = t.split("fn ").nth(1).unwrap_or("").split(['(', '<']).next().unwrap_or("").to_string();
        let Some(end) = (i..lines.len()).find(|&k| lines[k] == close || (k == i && t.ends_with('}'))) else {
            // no closing brace at its indentation: not measurable, so not passed (run cargo fmt)
            out.push((format!("{name} (no closing brace at its indentation)"), i + 1, usize::MAX));
            continue;
        };
        let n = end - i + 1;
        if n > max {
            out.push((name, i + 1, n));
        }
    }
    out
}

#[test]
fn no_source_file_or_function_is_too_long() {
    let mut files = Vec::new();
    sources(&root().join("src"), &mut files);
    let mut bad = Vec::new();
    for f in &files {
        let r = rel(f);
        if EXEMPT.contains(&r.as_str()) {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let n = text.lines().count();
        if n > MAX_FILE_LINES {
            bad.push(format!("{r}: {n} lines (at most {MAX_FILE_LINES})"));
        }
        for (name, at, len) in long_functions(&text, MAX_FN_LINES) {
            bad.push(match len {
                usize::MAX => format!("{r}:{at}: fn {name}: its length cannot be measured"),
                _ => format!("{r}:{at}: fn {name} is {len} lines (at most {MAX_FN_LINES})"),
            });
        }
    }
    assert!(files.len() > 50, "{} source files found", files.len());
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// The text of a file without its comments and its `mod tests`.
fn code_of(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests {") {
        Some(i) => &text[..i],
        None => text,
    };
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// The modules of stage `dir` (paths like `tensor::kind`; "" for mod.rs) and
/// the other modules of the stage each one names in a path.
fn stage_graph(dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let stage = dir.file_name().unwrap().to_string_lossy().to_string();
    let mut files = Vec::new();
    sources(dir, &mut files);
    let module = |f: &Path| -> Vec<String> {
        let r = f.strip_prefix(dir).unwrap().with_extension("");
        let mut parts: Vec<String> = r.iter().map(|s| s.to_string_lossy().to_string()).collect();
        if parts.last().is_some_and(|p| p == "mod") {
            parts.pop();
        }
        parts
    };
    let names: BTreeSet<String> = files.iter().map(|f| module(f).join("::")).collect();
    let resolve = |path: &[&str]| -> Option<String> {
        (1..=path.len()).rev().map(|k| path[..k].join("::")).find(|c| names.contains(c))
    };
    let ident = |s: &str| -> Vec<String> {
        s.split("::")
            .map(|p| p.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>())
            .take_while(|p| !p.is_empty())
            .collect()
    };
    let mut g = BTreeMap::new();
    for f in &files {
        let me = module(f);
        let code = code_of(&std::fs::read_to_string(f).unwrap());
        let mut deps = BTreeSet::new();
        let prefix = format!("crate::{stage}::");
        for (i, _) in code.match_indices(&prefix) {
            let p = ident(&code[i + prefix.len()..]);
            if let Some(t) = resolve(&p.iter().map(String::as_str).collect::<Vec<_>>()) {
                deps.insert(t);
            }
        }
        let bytes = code.as_bytes();
        for (i, _) in code.match_indices("super::") {
            if i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_' || bytes[i - 1] == b':') {
                continue;
            }
            let mut rest = &code[i..];
            let mut ups = 0;
            while let Some(r) = rest.strip_prefix("super::") {
                ups += 1;
                rest = r;
            }
            // `super` in a module is its parent, whatever the file layout; beyond the stage: skip
            if ups > me.len() {
                continue;
            }
            let mut path: Vec<String> = me[..me.len() - ups].to_vec();
            path.extend(ident(rest));
            if let Some(t) = resolve(&path.iter().map(String::as_str).collect::<Vec<_>>()) {
                deps.insert(t);
            }
        }
        let name = me.join("::");
        deps.remove(&name);
        g.insert(name, deps);
    }
    g
}

/// The import circles of a graph: its strongly connected components of more than one module.
fn circles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    // Kosaraju: order by finish time, then walk the reversed graph
    fn visit(v: &str, g: &BTreeMap<String, BTreeSet<String>>, seen: &mut BTreeSet<String>, order: &mut Vec<String>) {
        if !seen.insert(v.to_string()) {
            return;
        }
        for w in g.get(v).into_iter().flatten() {
            visit(w, g, seen, order);
        }
        order.push(v.to_string());
    }
    let mut seen = BTreeSet::new();
    let mut order = Vec::new();
    for v in g.keys() {
        visit(v, g, &mut seen, &mut order);
    }
    let mut rev: BTreeMap<String, BTreeSet<String>> = g.keys().map(|k| (k.clone(), BTreeSet::new())).collect();
    for (v, ws) in g {
        for w in ws {
            rev.entry(w.clone()).or_default().insert(v.clone());
        }
    }
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for v in order.iter().rev() {
        let mut comp = Vec::new();
        visit(v, &rev, &mut seen, &mut comp);
        if comp.len() > 1 {
            comp.sort();
            out.push(comp);
        }
    }
    out
}

#[test]
fn no_stage_imports_in_a_circle() {
    let mut stages = 0;
    let mut bad = Vec::new();
    for e in std::fs::read_dir(root().join("src")).unwrap() {
        let dir = e.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        stages += 1;
        let g = stage_graph(&dir);
        for c in circles(&g) {
            bad.push(format!("src/{}: {}", dir.file_name().unwrap().to_string_lossy(), c.join(" ↔ ")));
        }
    }
    assert!(stages >= 7, "{stages} stages");
    assert!(bad.is_empty(), "import circles:\n{}", bad.join("\n"));
}

#[test]
fn the_circle_finder_finds_a_circle_through_super_and_crate_paths() {
    let d = tempfile::tempdir().unwrap();
    let stage = d.path().join("st");
    std::fs::create_dir_all(stage.join("sub")).unwrap();
    std::fs::write(stage.join("mod.rs"), "pub mod a;\npub mod b;\npub mod sub;\n").unwrap();
    std::fs::write(stage.join("a.rs"), "use super::b::Thing; // super::c is a comment\n").unwrap();
    std::fs::write(stage.join("b.rs"), "use crate::st::sub::x::Y;\n").unwrap();
    std::fs::write(stage.join("sub/mod.rs"), "pub mod x;\n").unwrap();
    std::fs::write(
        stage.join("sub/x.rs"),
        "use super::super::a::Z;\n#[cfg(test)]\nmod tests {\nuse crate::st::b::W;\n}\n",
    )
    .unwrap();
    let g = stage_graph(&stage);
    assert_eq!(g["a"], BTreeSet::from(["b".to_string()]));
    assert_eq!(g["b"], BTreeSet::from(["sub::x".to_string()]));
    assert_eq!(g["sub::x"], BTreeSet::from(["a".to_string()]), "the test module is not an import");
    assert_eq!(circles(&g), vec![vec!["a".to_string(), "b".to_string(), "sub::x".to_string()]]);
    // without the back edge, no circle
    std::fs::write(stage.join("sub/x.rs"), "pub struct Z;\n").unwrap();
    assert!(circles(&stage_graph(&stage)).is_empty());
    assert_eq!(long_functions("fn a() {\n    1\n}\n", 2), vec![("a".to_string(), 1, 3)]);
    assert!(long_functions("fn a() {\n    1\n}\n", 3).is_empty());
    // a function whose closing brace is not at its indentation is reported, not skipped
    let odd = long_functions("fn a() {\n    1\n  }\n", 120);
    assert_eq!(odd.len(), 1, "{odd:?}");
    assert!(odd[0].0.starts_with("a (no closing brace"), "{odd:?}");
}

/// The crates Cargo.toml builds at opt-level 0 on the ground that none of
/// their code is in the binary: the `[profile.release.package.X]` sections
/// whose line says so.
fn unoptimised_as_absent() -> Vec<String> {
    let toml = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let lines: Vec<&str> = toml.lines().collect();
    let mut out = Vec::new();
    for w in lines.windows(2) {
        if let Some(name) = w[0].strip_prefix("[profile.release.package.").and_then(|r| r.strip_suffix(']')) {
            if w[1].contains("absent from the binary") {
                assert!(
                    w[1].starts_with("opt-level = 0"),
                    "Cargo.toml: {name} is marked absent but not at opt-level 0"
                );
                out.push(name.to_string());
            }
        }
    }
    out
}

/// Whether a demangled symbol names an item of crate `ident`: `ident::` at the
/// start of a path, not as a module of another crate (`re_types_core::arrow_string::`).
fn names_crate(sym: &str, ident: &str) -> bool {
    let pat = format!("{ident}::");
    sym.match_indices(&pat)
        .any(|(i, _)| i == 0 || !matches!(sym.as_bytes()[i - 1], b'a'..=b'z' | b'A'..=b'Z' | b'0'..=b'9' | b'_' | b':'))
}

#[test]
fn the_crates_built_unoptimised_have_no_code_in_the_binary() {
    let bin = env!("CARGO_BIN_EXE_harness");
    let out = std::process::Command::new("nm")
        .args(["-C", bin])
        .output()
        .expect("`nm` runs (binutils, part of the C toolchain Rust links with: apt-get install -y binutils)");
    assert!(out.status.success(), "nm -C {bin}: {}", String::from_utf8_lossy(&out.stderr));
    let syms = String::from_utf8_lossy(&out.stdout);
    let sym_lines: Vec<&str> = syms.lines().collect();
    assert!(sym_lines.len() > 10_000, "{bin} has {} symbols: stripped?", sym_lines.len());
    // The same reading finds crates whose code is there.
    for used in ["tract_core", "arrow_select", "re_types_core", "nalgebra", "harness"] {
        assert!(sym_lines.iter().any(|l| names_crate(l, used)), "no symbol of {used} found in {bin}");
    }
    let absent = unoptimised_as_absent();
    assert!(absent.len() >= 20, "Cargo.toml lists {} crates as absent from the binary", absent.len());
    let mut found = Vec::new();
    for c in &absent {
        let ident = c.replace('-', "_");
        if let Some(l) = sym_lines.iter().find(|l| names_crate(l, &ident)) {
            found.push(format!("{c}: {l}"));
        }
    }
    assert!(
        found.is_empty(),
        "crates Cargo.toml builds at opt-level 0 as absent from the binary have code in it (give them back their \
         optimisation):\n{}",
        found.join("\n")
    );
}

/// The top-level fields of `eval::report::Report` (report.json's keys), read from its source.
fn report_keys() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("src/eval/report.rs")).unwrap();
    let start = text.find("pub struct Report {").expect("src/eval/report.rs declares `pub struct Report`");
    let body = &text[start..start + text[start..].find("\n}").expect("the struct's closing brace")];
    body.lines()
        .filter_map(|l| l.trim().strip_prefix("pub ")?.split_once(':').map(|(k, _)| k.trim().to_string()))
        .collect()
}

#[test]
fn every_report_json_key_is_documented_in_docs_run_md() {
    let keys = report_keys();
    assert!(keys.len() > 30 && keys.contains(&"verdict".to_string()), "read {keys:?}");
    let doc = std::fs::read_to_string(root().join("docs/run.md")).unwrap();
    let table: String = doc.lines().filter(|l| l.starts_with("| `")).collect::<Vec<_>>().join("\n");
    let missing: Vec<&String> =
        keys.iter().filter(|k| !table.contains(&format!("`{k}`")) && !table.contains(&format!("`{k}."))).collect();
    assert!(missing.is_empty(), "report.json keys missing from docs/run.md's key table: {missing:?}");
}
