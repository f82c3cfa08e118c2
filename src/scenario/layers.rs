//! Scenario files that inherit: `base = "figure8.toml"` (relative to the
//! file) takes that scenario and overrides what this file sets. Tables merge
//! key by key; any other value, arrays and arrays of tables included, is
//! replaced whole. A base may have its own base. The layers keep each file's
//! text, so an error names the file and line that set the key, and
//! `harness scenario show` says where every value came from.
//!
//! Relative paths in a base (`robot.urdf`, `sarcos.path`, the files of
//! `[[models.external]]`) stay relative to the base's directory: they are
//! rewritten against the inheriting file's directory when the two differ.

use std::path::{Component, Path, PathBuf};

/// Errors in a scenario file. The file path comes last in each message.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario: {msg}: {path}")]
    Read { path: PathBuf, msg: String },
    #[error("scenario is not valid TOML{}: {msg}: {path}", line_suffix(*.line))]
    Syntax { path: PathBuf, line: Option<usize>, msg: String },
    #[error("scenario key `{key}`{}: {msg}: {path}", line_suffix(*.line))]
    Invalid { path: PathBuf, key: String, line: Option<usize>, msg: String },
}

fn line_suffix(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}

/// Keys whose values are paths relative to the file that sets them.
const PATH_KEYS: [&str; 2] = ["robot.urdf", "sarcos.path"];
/// The same, in each `[[models.external]]` entry.
const EXTERNAL_PATH_KEYS: [&str; 4] = ["onnx", "standardisation", "sarcos_onnx", "sarcos_standardisation"];

/// One file of a scenario: its path, text and table (`base` removed).
#[derive(Clone, Debug)]
pub struct Layer {
    pub path: PathBuf,
    pub text: String,
    pub table: toml::Table,
}

/// A scenario's files, the deepest base first and the file itself last.
#[derive(Clone, Debug)]
pub struct Layers(pub Vec<Layer>);

impl Layers {
    /// Reads `text` (the file at `path`) and the chain of bases it names.
    pub fn load(text: &str, path: &Path) -> Result<Layers, ScenarioError> {
        let mut chain = Vec::new();
        let mut seen: Vec<PathBuf> = Vec::new();
        let (mut text, mut path) = (text.to_string(), path.to_path_buf());
        loop {
            let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| ScenarioError::Syntax {
                path: path.clone(),
                line: e.span().map(|s| line_of(&text, s.start)),
                msg: e.message().replace('\n', " "),
            })?;
            seen.push(std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone()));
            let base = table.remove("base");
            let layer = Layer { path: path.clone(), text: text.clone(), table };
            let Some(base) = base else {
                chain.push(layer);
                break;
            };
            let invalid = |l: &Layer, msg: String| ScenarioError::Invalid {
                path: l.path.clone(),
                key: "base".into(),
                line: key_line(&l.text, "base"),
                msg,
            };
            let Some(rel) = base.as_str() else {
                let msg = format!(
                    "expected the path of the scenario this file builds on (a string), got {} {base}",
                    base.type_str()
                );
                return Err(invalid(&layer, msg));
            };
            let next = normal(&layer.path.parent().unwrap_or(Path::new("")).join(rel));
            let read = std::fs::canonicalize(&next).and_then(|c| Ok((c, std::fs::read_to_string(&next)?)));
            let (canon, next_text) = match read {
                Ok(r) => r,
                Err(e) => {
                    return Err(invalid(&layer, format!("the base scenario {} cannot be read: {e}", next.display())))
                }
            };
            if seen.contains(&canon) {
                let mut names: Vec<String> = chain.iter().map(|l: &Layer| l.path.display().to_string()).collect();
                names.push(layer.path.display().to_string());
                names.push(next.display().to_string());
                return Err(invalid(&layer, format!("a cycle of bases: {}", names.join(" → "))));
            }
            chain.push(layer);
            (text, path) = (next_text, next);
        }
        chain.reverse();
        let top = chain.last().expect("the file itself").path.clone();
        for layer in chain.iter_mut() {
            rebase_paths(&mut layer.table, &layer.path, &top);
        }
        Ok(Layers(chain))
    }

    /// The file itself.
    pub fn top(&self) -> &Layer {
        self.0.last().expect("at least the file itself")
    }

    /// Whether the scenario has a base.
    pub fn inherits(&self) -> bool {
        self.0.len() > 1
    }

    /// Every layer merged over harness's defaults ([`defaults`]), the file
    /// itself last. When `[[evaluation.tuning]]` is the defaults' own (where
    /// their values were chosen), a key some file sets is dropped from it:
    /// that value is the file's choice, not the defaults'.
    pub fn merged(&self) -> toml::Table {
        let mut out = defaults().clone();
        for l in &self.0 {
            merge(&mut out, l.table.clone());
        }
        if self.origin("evaluation.tuning").is_none() {
            let entries = out.get_mut("evaluation").and_then(|e| e.get_mut("tuning")).and_then(|t| t.as_array_mut());
            for e in entries.into_iter().flatten() {
                if let Some(keys) = e.get_mut("keys").and_then(|k| k.as_array_mut()) {
                    keys.retain(|k| k.as_str().is_some_and(|k| self.origin(k).is_none()));
                }
            }
            if let Some(t) = out.get_mut("evaluation").and_then(|e| e.get_mut("tuning")).and_then(|t| t.as_array_mut())
            {
                t.retain(|e| e.get("keys").and_then(|k| k.as_array()).is_some_and(|k| !k.is_empty()));
            }
        }
        out
    }

    /// The file that sets `key` (dotted, `evaluation.references[1].width`):
    /// the last layer holding it or the array it is in; `None` for a default.
    pub fn origin(&self, key: &str) -> Option<&Layer> {
        self.0.iter().rev().find(|l| holds(&l.table, key))
    }

    /// An error for `key` at the file and line that set it (the file itself
    /// when no file does: the value is a default).
    pub fn invalid(&self, key: &str, msg: impl Into<String>) -> ScenarioError {
        let layer = self.origin(key).unwrap_or(self.top());
        ScenarioError::Invalid {
            path: layer.path.clone(),
            key: key.to_string(),
            line: key_line(&layer.text, key),
            msg: msg.into(),
        }
    }

    /// The text of the scenario that runs: the file's own text, or with a
    /// base, every layer merged (a header names the files).
    pub fn resolved_text(&self) -> String {
        if !self.inherits() {
            return self.top().text.clone();
        }
        let files: Vec<String> = self.0.iter().rev().map(|l| l.path.display().to_string()).collect();
        let body = toml::to_string(&self.merged()).unwrap_or_default();
        format!("# resolved scenario: {}\n{body}", files.join(" on base "))
    }
}

/// harness's defaults (`src/scenario/defaults.toml`, built in): the bottom
/// of every scenario, merged like a base. A key they do not list takes its
/// section's own value.
pub fn defaults() -> &'static toml::Table {
    static DEFAULTS: std::sync::OnceLock<toml::Table> = std::sync::OnceLock::new();
    DEFAULTS.get_or_init(|| {
        DEFAULTS_TOML.parse().expect("src/scenario/defaults.toml is valid TOML (a unit test checks it)")
    })
}

/// The text of [`defaults`].
pub const DEFAULTS_TOML: &str = include_str!("defaults.toml");

/// Whether `table` holds `key`, or the array `key` indexes into.
pub fn holds(table: &toml::Table, key: &str) -> bool {
    let mut t = table;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let (name, indexed) = match part.split_once('[') {
            Some((n, _)) => (n, true),
            None => (*part, false),
        };
        let Some(v) = t.get(name) else { return false };
        if indexed || i + 1 == parts.len() {
            return true;
        }
        match v.as_table() {
            Some(next) => t = next,
            None => return true,
        }
    }
    false
}

/// Merges `over` into `into`: tables key by key, anything else replaced.
pub fn merge(into: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

/// Rewrites the relative paths `layer` (at `file`) sets so that they hold
/// from `top`'s directory.
fn rebase_paths(table: &mut toml::Table, file: &Path, top: &Path) {
    let from = dir_of(file);
    let to = dir_of(top);
    if from == to {
        return;
    }
    let fix = |v: &mut toml::Value| {
        if let Some(p) = v.as_str().filter(|p| Path::new(p).is_relative()) {
            *v = toml::Value::String(relative(&to, &from.join(p)).display().to_string());
        }
    };
    for key in PATH_KEYS {
        let (t, k) = key.split_once('.').expect("dotted");
        if let Some(v) = table.get_mut(t).and_then(|t| t.as_table_mut()).and_then(|t| t.get_mut(k)) {
            fix(v);
        }
    }
    let entries = table
        .get_mut("models")
        .and_then(|m| m.as_table_mut())
        .and_then(|m| m.get_mut("external"))
        .and_then(|e| e.as_array_mut());
    for e in entries.into_iter().flatten().filter_map(|e| e.as_table_mut()) {
        for k in EXTERNAL_PATH_KEYS {
            if let Some(v) = e.get_mut(k) {
                fix(v);
            }
        }
    }
}

/// The absolute, lexically normal directory of a file.
fn dir_of(file: &Path) -> PathBuf {
    let dir = file.parent().unwrap_or(Path::new(""));
    let abs = std::fs::canonicalize(if dir.as_os_str().is_empty() { Path::new(".") } else { dir })
        .unwrap_or_else(|_| dir.to_path_buf());
    normal(&abs)
}

/// `path` without `.` and with `..` folded into the component before it.
fn normal(path: &Path) -> PathBuf {
    let mut out: Vec<Component> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out.iter().collect()
}

/// `target` (absolute) as seen from directory `from` (absolute).
pub fn relative(from: &Path, target: &Path) -> PathBuf {
    let target = normal(target);
    let (a, b): (Vec<Component>, Vec<Component>) = (from.components().collect(), target.components().collect());
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..a.len() {
        out.push("..");
    }
    for c in &b[common..] {
        out.push(c);
    }
    out
}

/// 1-based line of a byte offset.
pub fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// The dotted key (`models.tucker.rank`, `evaluation.references[1].width`) whose
/// value covers byte `offset` of the TOML text, if any.
pub fn key_at(text: &str, offset: usize) -> Option<String> {
    fn walk(t: &dyn toml_edit::TableLike, prefix: &str, offset: usize) -> Option<String> {
        for (k, item) in t.iter() {
            let path = if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
            match item {
                toml_edit::Item::Value(v) => {
                    let inside = v.span().is_some_and(|s| s.contains(&offset));
                    if let (true, Some(it)) = (inside, v.as_inline_table()) {
                        if let Some(p) = walk(it, &path, offset) {
                            return Some(p);
                        }
                    }
                    if inside {
                        return Some(path);
                    }
                }
                toml_edit::Item::Table(tb) => {
                    if let Some(p) = walk(tb, &path, offset) {
                        return Some(p);
                    }
                }
                toml_edit::Item::ArrayOfTables(a) => {
                    for (ix, tb) in a.iter().enumerate() {
                        if let Some(p) = walk(tb, &format!("{path}[{ix}]"), offset) {
                            return Some(p);
                        }
                    }
                }
                toml_edit::Item::None => {}
            }
        }
        None
    }
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    walk(doc.as_table(), "", offset)
}

/// The line of a dotted key (`data.excitation.rows`, `evaluation.references[1].width`)
/// in the TOML text, if present.
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let parts: Vec<&str> = key.split('.').collect();
    let mut table: &dyn toml_edit::TableLike = doc.as_table();
    for (i, part) in parts.iter().enumerate() {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (*part, None),
        };
        let (k, item) = table.get_key_value(name)?;
        let last = i + 1 == parts.len();
        match index {
            Some(ix) => {
                // an element of a plain array (`references = ["a", "b"]`): the element's line
                if let (true, Some(a)) = (last, item.as_array()) {
                    let span = a.get(ix).and_then(|v| v.span()).or_else(|| k.span())?;
                    return Some(line_of(text, span.start));
                }
                let entry = item.as_array_of_tables()?.get(ix)?;
                if last {
                    return entry.span().map(|s| line_of(text, s.start));
                }
                table = entry;
            }
            None => {
                if last {
                    let span = k.span().or_else(|| item.span())?;
                    return Some(line_of(text, span.start));
                }
                table = item.as_table_like()?;
            }
        }
    }
    None
}
