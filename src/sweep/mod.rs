//! Stage 6, sweeps: one scenario varied along axes, each cell a complete
//! scenario file run by `harness run`'s pipeline — locally N at a time, one
//! cell per Slurm array task (or Kubernetes indexed Job), then merged into
//! one table. Uses `scenario` and `eval`; nothing below imports it.
//!
//! A sweep file:
//!
//! ```toml
//! scenario = "../ci.toml"            # relative to this file
//! name = "rank"                      # default: the file's stem
//! [axes]                             # the cartesian product, first axis outermost
//! seed = [1, 2]                      # `seed`: the cell runs that one seed (evaluation.seeds = 1)
//! "models.tucker.rank" = [10, 30]    # any scenario key by dotted path
//! [set]                              # the same in every cell (optional)
//! "output.recording" = false
//! [slurm]                            # for --slurm (optional)
//! partition = "cpu"
//! time = "00:30:00"
//! cpus_per_task = 2
//! extra = ["#SBATCH --mem=4G"]
//! ```
//!
//! or, instead of the product, an explicit list: `[[cells]]` tables of
//! `key = value` (every cell sets the same keys).
//!
//! The sweep directory holds `sweep.json` (the expansion: axes and cells in
//! order), `cells/<id>/scenario.toml` (rerun any by hand with `harness run`),
//! `cells/<id>/run/` (the cell's run directory, present only when complete:
//! `harness run` writes it in a temporary directory and renames it),
//! `cells/<id>/error.txt` (why a cell failed, removed when it succeeds) and
//! `cells/<id>/log.txt` (its output).

pub mod compare;
pub mod crossover;
mod edit;
pub mod effects;
pub mod exec;
pub mod marks;
pub mod merge;
pub mod values;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use toml_edit::{DocumentMut, Item, Value};

use edit::{line_of_key, set_path, text_has_table};

/// Slurm options of a sweep file.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SlurmSection {
    pub partition: Option<String>,
    /// Wall-time limit per task (`HH:MM:SS`).
    pub time: Option<String>,
    pub cpus_per_task: Option<u32>,
    /// Further lines of the batch script (e.g. `#SBATCH --mem=4G`, `module load …`).
    #[serde(default)]
    pub extra: Vec<String>,
}

/// One axis: a scenario key and its values (as TOML text).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Axis {
    pub key: String,
    /// The name in cell ids and table columns (the key's last part, or the
    /// whole key when two axes share it).
    pub label: String,
}

/// One cell: its id, position and the value of every axis.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Cell {
    pub id: String,
    pub index: usize,
    /// `(axis key, value as TOML)`, in axis order.
    pub values: Vec<(String, String)>,
}

/// An expanded sweep (written as `sweep.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Sweep {
    pub name: String,
    /// The sweep file, absolute.
    pub file: PathBuf,
    /// The base scenario, absolute.
    pub scenario: PathBuf,
    pub axes: Vec<Axis>,
    pub cells: Vec<Cell>,
    pub slurm: SlurmSection,
    /// `key = value` set in every cell.
    pub set: Vec<(String, String)>,
    /// Points to place on the crossover heat map (`[[marks]]`).
    #[serde(default)]
    pub marks: Vec<marks::Mark>,
}

/// The axis that picks the seed.
pub const SEED: &str = "seed";

pub(crate) fn err_at(file: &Path, what: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{what}: {}", file.display())
}

/// The items of a list-valued axis value as TOML text (`["lag", "ripple"]`
/// → lag, ripple; `[]` → none), or None for a value that is no list.
pub(crate) fn list_items(v: &str) -> Option<Vec<&str>> {
    let inner = v.trim().strip_prefix('[')?.strip_suffix(']')?;
    Some(inner.split(',').map(|x| x.trim().trim_matches('"').trim_matches('\'')).filter(|x| !x.is_empty()).collect())
}

/// Cell-id text of a value: its TOML form without quotes, `/` and spaces replaced.
/// A list's items are joined by `+` (`["lag", "ripple"]` → `lag+ripple`; `[]` → `none`).
fn id_text(v: &str) -> String {
    let text = match list_items(v) {
        Some(items) if items.is_empty() => "none".to_string(),
        Some(items) => items.join("+"),
        None => v.trim().trim_matches('"').to_string(),
    };
    text.chars().map(|c| if c.is_ascii_alphanumeric() || "._-+".contains(c) { c } else { '_' }).collect()
}

/// The `(key, item)` pairs of a top-level table of a sweep file (none when it is absent).
fn table_pairs(doc: &DocumentMut, file: &Path, key: &str) -> Result<Vec<(String, Item)>> {
    match doc.get(key) {
        None => Ok(Vec::new()),
        Some(t) => Ok(t
            .as_table_like()
            .ok_or_else(|| err_at(file, format!("`{key}`: expected a table")))?
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()),
    }
}

/// A value's TOML text, without decoration.
fn value_text(file: &Path, key: &str, v: &Item) -> Result<String> {
    let v = v.as_value().ok_or_else(|| err_at(file, format!("`{key}`: expected a value")))?;
    Ok(v.clone().decorated("", "").to_string())
}

/// The swept keys and each cell's `(key, value)` pairs: the cartesian
/// product of `[axes]` (first axis outermost), or the `[[cells]]` list.
type Rows = (Vec<String>, Vec<Vec<(String, String)>>);
fn cell_rows(doc: &DocumentMut, file: &Path) -> Result<Rows> {
    let axes_pairs = table_pairs(doc, file, "axes")?;
    match (axes_pairs.is_empty(), doc.get("cells")) {
        (false, Some(_)) => bail!(err_at(file, "give either [axes] or [[cells]], not both")),
        (true, None) => bail!(err_at(file, "no [axes] and no [[cells]]: nothing to sweep")),
        (false, None) => {
            let keys = axes_pairs.iter().map(|(k, _)| k.clone()).collect();
            let mut rows: Vec<Vec<(String, String)>> = vec![Vec::new()];
            for (k, v) in &axes_pairs {
                let arr = v
                    .as_array()
                    .filter(|a| !a.is_empty())
                    .ok_or_else(|| err_at(file, format!("axes.\"{k}\": expected a non-empty list of values")))?;
                let vals: Vec<String> = arr.iter().map(|x| x.clone().decorated("", "").to_string()).collect();
                rows = rows
                    .into_iter()
                    .flat_map(|r| {
                        vals.iter().map(move |x| {
                            let mut r = r.clone();
                            r.push((k.clone(), x.clone()));
                            r
                        })
                    })
                    .collect();
            }
            Ok((keys, rows))
        }
        (true, Some(c)) => {
            let list = c
                .as_array_of_tables()
                .filter(|a| !a.is_empty())
                .ok_or_else(|| err_at(file, "[[cells]]: expected a list of tables"))?;
            let first: Vec<String> =
                list.get(0).map(|t| t.iter().map(|(k, _)| k.to_string()).collect()).unwrap_or_default();
            let mut rows = Vec::new();
            for (i, t) in list.iter().enumerate() {
                let ks: Vec<String> = t.iter().map(|(k, _)| k.to_string()).collect();
                if ks != first {
                    bail!(err_at(
                        file,
                        format!("cells[{i}]: sets {ks:?}, cells[0] sets {first:?} (every cell sets the same keys)")
                    ));
                }
                let mut r = Vec::new();
                for (k, v) in t.iter() {
                    r.push((k.to_string(), value_text(file, &format!("cells[{i}].\"{k}\""), v)?));
                }
                rows.push(r);
            }
            Ok((first, rows))
        }
    }
}

impl Sweep {
    /// Reads and expands a sweep file; every cell's scenario is checked later by [`Sweep::write`].
    pub fn from_path(file: &Path) -> Result<Sweep> {
        let text = std::fs::read_to_string(file).map_err(|e| err_at(file, format!("cannot read sweep file: {e}")))?;
        let file = std::fs::canonicalize(file).unwrap_or_else(|_| file.to_path_buf());
        let doc: DocumentMut = text
            .parse()
            .map_err(|e: toml_edit::TomlError| err_at(&file, format!("not valid TOML: {}", e.message())))?;
        for (k, _) in doc.iter() {
            if !["scenario", "name", "axes", "cells", "set", "slurm", "marks"].contains(&k) {
                bail!(err_at(
                    &file,
                    format!("unknown key `{k}` (expected scenario, name, axes, cells, set, slurm, marks)")
                ));
            }
        }
        let scenario = doc
            .get("scenario")
            .and_then(|s| s.as_str())
            .ok_or_else(|| err_at(&file, "`scenario`: expected the base scenario's path (a string)"))?;
        let dir = file.parent().unwrap_or(Path::new("."));
        let scenario = dir.join(scenario);
        if !scenario.is_file() {
            bail!(err_at(&file, format!("`scenario`: no such file {}", scenario.display())));
        }
        let name = match doc.get("name") {
            Some(n) => n.as_str().ok_or_else(|| err_at(&file, "`name`: expected a string"))?.to_string(),
            None => file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "sweep".into()),
        };
        let mut set = Vec::new();
        for (k, v) in table_pairs(&doc, &file, "set")? {
            set.push((k.clone(), value_text(&file, &format!("set.\"{k}\""), &v)?));
        }
        let slurm: SlurmSection = match doc.get("slurm") {
            None => SlurmSection::default(),
            Some(t) => {
                let body =
                    t.as_table().map(|t| t.to_string()).ok_or_else(|| err_at(&file, "[slurm]: expected a table"))?;
                toml::from_str(&body)
                    .map_err(|e: toml::de::Error| err_at(&file, format!("[slurm]: {}", e.message())))?
            }
        };
        let (keys, rows) = cell_rows(&doc, &file)?;
        let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
        let axes: Vec<Axis> = keys
            .iter()
            .map(|k| {
                let shared = keys.iter().filter(|o| last(o) == last(k)).count() > 1;
                Axis { key: k.clone(), label: if shared { k.clone() } else { last(k) } }
            })
            .collect();
        let mut cells = Vec::new();
        for (index, values) in rows.into_iter().enumerate() {
            let id = values
                .iter()
                .zip(&axes)
                .map(|((_, v), a)| format!("{}={}", id_text(&a.label), id_text(v)))
                .collect::<Vec<_>>()
                .join(",");
            if let Some(c) = cells.iter().find(|c: &&Cell| c.id == id) {
                bail!(err_at(&file, format!("cells {} and {index} have the same id {id}", c.index)));
            }
            cells.push(Cell { id, index, values });
        }
        let marks = marks::parse(&doc, &file, &axes)?;
        let scenario = std::path::absolute(&scenario).unwrap_or(scenario);
        let sw = Sweep { name, scenario, file, axes, cells, slurm, set, marks };
        sw.check_keys(&text)?;
        Ok(sw)
    }

    /// Each `[set]` entry, then each axis value, applied alone (after
    /// `[set]`) to the base scenario and checked as a scenario: a key the
    /// scenario does not have or a bad value is an error naming the entry and
    /// its line in the sweep file (`text`) and what the scenario expected.
    fn check_keys(&self, text: &str) -> Result<()> {
        let base = std::fs::read_to_string(&self.scenario)
            .with_context(|| format!("cannot read the base scenario {}", self.scenario.display()))?;
        let check = |pairs: &[(String, String)], what: String| -> Result<()> {
            let t = self.text_of(&base, pairs, &what)?;
            match crate::scenario::Scenario::from_str_at(&t, &self.scenario) {
                Ok(_) => Ok(()),
                Err(e) => {
                    let why = match e {
                        crate::scenario::ScenarioError::Syntax { msg, .. } => msg,
                        crate::scenario::ScenarioError::Invalid { key, msg, .. } => format!("{key}: {msg}"),
                        other => other.to_string(),
                    };
                    bail!("{what}: {why} (base scenario {}): {}", self.scenario.display(), self.file.display())
                }
            }
        };
        // [set] as a whole (its entries may need each other, as `models.fit`
        // and `thresholds` do); when it fails, the first entry that breaks it
        if check(&self.set, String::new()).is_err() {
            for (i, (k, v)) in self.set.iter().enumerate() {
                let line = line_of_key(text, "set", k).map(|l| format!(" (line {l})")).unwrap_or_default();
                check(&self.set[..=i], format!("[set] \"{k}\" = {v}{line}"))?;
            }
        }
        let mut seen: Vec<&(String, String)> = Vec::new();
        for c in &self.cells {
            for kv in &c.values {
                if seen.contains(&kv) {
                    continue;
                }
                seen.push(kv);
                let (k, v) = kv;
                let table = if text_has_table(text, "axes") { "axes" } else { "cells" };
                let line = line_of_key(text, table, k).map(|l| format!(" (line {l})")).unwrap_or_default();
                let mut pairs = self.set.clone();
                pairs.push(kv.clone());
                check(&pairs, format!("[{table}] \"{k}\", value {v}{line}"))?;
            }
        }
        Ok(())
    }

    /// The text of a cell's scenario: the base with `[set]` and the cell's
    /// values applied, relative paths made absolute (the file lives elsewhere).
    pub fn cell_text(&self, cell: &Cell) -> Result<String> {
        let base = std::fs::read_to_string(&self.scenario)
            .with_context(|| format!("cannot read the base scenario {}", self.scenario.display()))?;
        let pairs: Vec<(String, String)> = self.set.iter().chain(&cell.values).cloned().collect();
        let body = self.text_of(&base, &pairs, &format!("cell {}", cell.id))?;
        let header = format!(
            "# cell {} of sweep {} ({}), from {}\n# rerun by hand: harness run <this file> --out <dir>\n",
            cell.id,
            self.name,
            self.file.display(),
            self.scenario.display()
        );
        Ok(header + &body)
    }

    /// The base scenario's text with `pairs` set (relative paths made
    /// absolute); `what` names them in errors.
    fn text_of(&self, base: &str, pairs: &[(String, String)], what: &str) -> Result<String> {
        let mut doc: DocumentMut = base
            .parse()
            .map_err(|e: toml_edit::TomlError| err_at(&self.scenario, format!("not valid TOML: {}", e.message())))?;
        let dir = self.scenario.parent().unwrap_or(Path::new("."));
        for key in ["robot.urdf", "sarcos.path"] {
            let (t, k) = key.split_once('.').expect("dotted");
            if let Some(p) = doc.get(t).and_then(|t| t.get(k)).and_then(|v| v.as_str()) {
                if Path::new(p).is_relative() {
                    let abs = dir.join(p).display().to_string();
                    doc[t][k] = toml_edit::value(abs);
                }
            }
        }
        // the scenario it builds on
        if let Some(p) = doc.get("base").and_then(|v| v.as_str()).filter(|p| Path::new(p).is_relative()) {
            doc["base"] = toml_edit::value(dir.join(p).display().to_string());
        }
        // and the files of every [[models.external]] entry
        if let Some(entries) =
            doc.get_mut("models").and_then(|m| m.get_mut("external")).and_then(|e| e.as_array_of_tables_mut())
        {
            for e in entries.iter_mut() {
                for k in ["onnx", "standardisation", "sarcos_onnx", "sarcos_standardisation"] {
                    if let Some(p) = e.get(k).and_then(|v| v.as_str()).filter(|p| Path::new(p).is_relative()) {
                        let abs = dir.join(p).display().to_string();
                        e[k] = toml_edit::value(abs);
                    }
                }
            }
        }
        let at = |k: &str| format!("{k} ({what})");
        for (k, v) in pairs {
            let value: Value =
                v.parse().map_err(|_| err_at(&self.file, format!("`{}`: not a TOML value: {v}", at(k))))?;
            if k == SEED {
                set_path(&mut doc, "seed", value).map_err(|m| err_at(&self.file, format!("`{}`: {m}", at(k))))?;
                set_path(&mut doc, "evaluation.seeds", Value::from(1i64))
                    .map_err(|m| err_at(&self.file, format!("`{}`: {m}", at(k))))?;
            } else {
                set_path(&mut doc, k, value).map_err(|m| err_at(&self.file, format!("`{}`: {m}", at(k))))?;
            }
        }
        Ok(doc.to_string())
    }

    pub fn cell_dir(dir: &Path, cell: &Cell) -> PathBuf {
        dir.join("cells").join(&cell.id)
    }

    /// Writes `sweep.json` and every cell's `scenario.toml` (each checked as a
    /// scenario first: a bad axis value fails here, naming the cell and key).
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir.join("cells")).with_context(|| format!("cannot create {}", dir.display()))?;
        for c in &self.cells {
            let text = self.cell_text(c)?;
            let cd = Self::cell_dir(dir, c);
            let path = cd.join("scenario.toml");
            crate::scenario::Scenario::from_str_at(&text, &path)
                .map_err(|e| anyhow::anyhow!("cell {} of {}: {e}", c.id, self.file.display()))?;
            std::fs::create_dir_all(&cd).with_context(|| format!("cannot create {}", cd.display()))?;
            let old = std::fs::read_to_string(&path).ok();
            if old.as_ref().is_some_and(|t| *t != text) && exec::run_dir(dir, c).exists() {
                bail!(
                    "cell {} in {} was run with another scenario than the sweep now gives: use another --out, or remove {} to run it again",
                    c.id,
                    dir.display(),
                    cd.display()
                );
            }
            if old.as_deref() != Some(text.as_str()) {
                crate::data::write_atomic(&path, text.as_bytes())
                    .map_err(|m| anyhow::anyhow!("{m}: {}", path.display()))?;
            }
        }
        let json = serde_json::to_string_pretty(self).expect("serialises");
        crate::data::write_atomic(&dir.join("sweep.json"), json.as_bytes())
            .map_err(|m| anyhow::anyhow!("{m}: {}", dir.join("sweep.json").display()))?;
        Ok(())
    }

    /// Reads `sweep.json` of a sweep directory.
    pub fn from_dir(dir: &Path) -> Result<Sweep> {
        let p = dir.join("sweep.json");
        let text = std::fs::read_to_string(&p).map_err(|e| {
            anyhow::anyhow!("not a sweep directory ({e}; `harness sweep` writes sweep.json): {}", p.display())
        })?;
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("corrupt sweep.json ({e}): {}", p.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(dir: &Path, text: &str) -> Result<Sweep> {
        let f = dir.join("s.toml");
        std::fs::write(&f, text).unwrap();
        Sweep::from_path(&f)
    }

    fn root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
    }

    #[test]
    fn axes_expand_to_the_product_in_order_with_readable_ids() {
        let d = tempfile::tempdir().unwrap();
        let base = root().join("scenarios/ci.toml");
        let s = sweep(
            d.path(),
            &format!(
                "scenario = {:?}\n[axes]\nseed = [1, 2]\n\"models.tucker.rank\" = [10, 30]\n[set]\n\"output.recording\" = false\n",
                base.display().to_string()
            ),
        )
        .unwrap();
        let ids: Vec<&str> = s.cells.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, ["seed=1,rank=10", "seed=1,rank=30", "seed=2,rank=10", "seed=2,rank=30"]);
        let text = s.cell_text(&s.cells[3]).unwrap();
        let sc = crate::scenario::Scenario::from_str_at(&text, &d.path().join("x/scenario.toml")).unwrap();
        let arm = sc.arm().unwrap();
        let plan = sc.run_plan(&arm);
        assert_eq!(plan.seeds, vec![2]);
        assert_eq!(plan.models.tucker.rank, Some(30));
        assert!(!sc.file.output.recording);
        s.write(&d.path().join("out")).unwrap();
        assert_eq!(Sweep::from_dir(&d.path().join("out")).unwrap(), s);
    }

    #[test]
    fn a_cell_keeps_finding_the_external_models_of_its_base_scenario() {
        let d = tempfile::tempdir().unwrap();
        let ci = std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap();
        let at = ci.find("[controller]").unwrap();
        let text = format!(
            "{}[[models.external]]\nname = \"mine\"\nonnx = \"nets/mine.onnx\"\nstandardisation = \"nets/mine.json\"\n\n{}",
            &ci[..at],
            &ci[at..]
        )
        .replace("../models/sarcos7.urdf", &root().join("models/sarcos7.urdf").display().to_string());
        std::fs::create_dir(d.path().join("base")).unwrap();
        let base = d.path().join("base/ext.toml");
        std::fs::write(&base, text).unwrap();
        let s =
            sweep(d.path(), &format!("scenario = {:?}\n[axes]\nseed = [1, 2]\n", base.display().to_string())).unwrap();
        let cell = s.cell_text(&s.cells[0]).unwrap();
        let sc = crate::scenario::Scenario::from_str_at(&cell, &d.path().join("out/cells/x/scenario.toml")).unwrap();
        let e = &sc.file.models.external[0];
        assert_eq!(Path::new(&e.onnx), d.path().join("base/nets/mine.onnx"));
        assert_eq!(Path::new(e.standardisation.as_deref().unwrap()), d.path().join("base/nets/mine.json"));
    }

    #[test]
    fn bad_sweeps_are_named() {
        let d = tempfile::tempdir().unwrap();
        let base = root().join("scenarios/ci.toml").display().to_string();
        let e = sweep(d.path(), &format!("scenario = {base:?}\n")).unwrap_err().to_string();
        assert!(e.contains("nothing to sweep") && e.contains("s.toml"), "{e}");
        let e = sweep(d.path(), &format!("scenario = {base:?}\n[axes]\nseed = []\n")).unwrap_err().to_string();
        assert!(e.contains("axes.\"seed\""), "{e}");
        let e = sweep(d.path(), "scenario = \"nope.toml\"\n[axes]\nseed = [1]\n").unwrap_err().to_string();
        assert!(e.contains("no such file"), "{e}");
        // a key the scenario does not have: the axis, its line in the sweep file, the keys there are
        let e = sweep(d.path(), &format!("scenario = {base:?}\n\n[axes]\nseed = [1]\n\"no.such.key\" = [1, 2]\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(
                "[axes] \"no.such.key\", value 1 (line 5): unknown field `no`, expected one of `base`, `name`, `seed`"
            ),
            "{e}"
        );
        assert!(e.ends_with("s.toml") && !e.contains("cells/"), "the user's file, not a generated one: {e}");
        let e = sweep(d.path(), &format!("scenario = {base:?}\n[axes]\n\"models.tuker.rank\" = [3]\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("(line 3): unknown field `tuker`, expected one of") && e.contains("`tucker`"), "{e}");
        // a bad value: the axis, the value and what was expected
        let e = sweep(d.path(), &format!("scenario = {base:?}\n[axes]\n\"models.tucker.rank\" = [10, -1]\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("[axes] \"models.tucker.rank\", value -1 (line 3): models.tucker.rank: expected a rank"),
            "{e}"
        );
        // [set] and [[cells]] entries alike
        let e = sweep(d.path(), &format!("scenario = {base:?}\n[axes]\nseed = [1]\n[set]\n\"controller.kpp\" = 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("[set] \"controller.kpp\" = 3 (line 5): unknown field `kpp`, expected one of"), "{e}");
        let e = sweep(d.path(), &format!("scenario = {base:?}\n[[cells]]\nseed = 1\n\"data.rowz\" = 5\n"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("[cells] \"data.rowz\", value 5 (line 4): unknown field `rowz`"), "{e}");
        let e =
            sweep(d.path(), &format!("scenario = {base:?}\nbogus = 1\n[axes]\nseed = [1]\n")).unwrap_err().to_string();
        assert!(e.contains("unknown key `bogus`"), "{e}");
    }

    #[test]
    fn the_shipped_sweeps_expand_to_valid_scenarios() {
        let d = tempfile::tempdir().unwrap();
        for e in std::fs::read_dir(root().join("scenarios/sweeps")).unwrap() {
            let f = e.unwrap().path();
            let s = Sweep::from_path(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert!(s.cells.len() >= 2, "{}", f.display());
            s.write(&d.path().join(&s.name)).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        }
    }
}
