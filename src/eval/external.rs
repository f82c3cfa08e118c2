//! `[[models.external]]`: the ONNX models of a run, loaded once before any
//! seed runs (a missing or unusable file stops the run there, exit 2), one
//! per seed where the path has `{seed}`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::eval::plan::RunPlan;
use crate::learn::onnx::{OnnxModel, Window};
use crate::learn::params::ExternalSpec;

/// One entry's models for one seed: the loop model and the SARCOS model, if named.
type Pair = (Arc<OnnxModel>, Option<Arc<OnnxModel>>);

/// The loaded external models, by entry and seed.
#[derive(Default)]
pub struct Externals {
    /// Per `[[models.external]]` entry: seed → its models.
    entries: Vec<BTreeMap<u64, Pair>>,
}

/// `path` of a scenario entry with `{seed}` replaced, against the scenario's directory.
pub fn resolve(scenario: &Path, path: &str, seed: u64) -> PathBuf {
    let dir = scenario.parent().unwrap_or(Path::new("."));
    dir.join(path.replace("{seed}", &seed.to_string()))
}

impl Externals {
    /// Loads every entry of the plan for every seed (a file shared by seeds once).
    pub fn load(plan: &RunPlan) -> anyhow::Result<Externals> {
        // by model name (errors name it) and files
        let mut loaded: BTreeMap<(String, PathBuf, Option<PathBuf>), Arc<OnnxModel>> = BTreeMap::new();
        let mut get = |name: &str,
                       onnx: &str,
                       std: Option<&String>,
                       window: Option<Window>,
                       seed: u64|
         -> anyhow::Result<Arc<OnnxModel>> {
            let p = resolve(plan.source, onnx, seed);
            let s = std.map(|s| resolve(plan.source, s, seed));
            let key = (name.to_string(), p, s);
            if let Some(m) = loaded.get(&key) {
                return Ok(m.clone());
            }
            let m = Arc::new(OnnxModel::load_with(name, &key.1, key.2.as_deref(), window)?);
            if let Some(why) = m.batch_note() {
                // loud even with --quiet: the offline score is slower, not wrong
                eprintln!("warning: model '{name}' ({}): offline scoring runs row by row: {why}", key.1.display());
            }
            loaded.insert(key, m.clone());
            Ok(m)
        };
        let mut entries = Vec::new();
        for e in &plan.models.external {
            let mut per = BTreeMap::new();
            for &seed in &plan.seeds {
                let m = get(&e.name, &e.onnx, e.standardisation.as_ref(), e.window, seed)?;
                let sarcos = match &e.sarcos_onnx {
                    Some(f) => Some(get(
                        &format!("{} (SARCOS)", e.name),
                        f,
                        e.sarcos_standardisation.as_ref(),
                        e.window,
                        seed,
                    )?),
                    None => None,
                };
                per.insert(seed, (m, sarcos));
            }
            entries.push(per);
        }
        Ok(Externals { entries })
    }

    /// The loop model of entry `index` for `seed`.
    pub fn model(&self, index: usize, seed: u64) -> &Arc<OnnxModel> {
        &self.entries[index][&seed].0
    }

    /// The SARCOS model of entry `index` for `seed`, if the entry names one.
    pub fn sarcos(&self, index: usize, seed: u64) -> Option<&Arc<OnnxModel>> {
        self.entries[index][&seed].1.as_ref()
    }
}

/// The longest window of `[[models.external]] window`, past + preview rows.
pub const MAX_WINDOW: usize = 1000;

/// Checks a scenario's external entries without loading them: names unique
/// and not a built-in controller's, targets known. `(key, message)` on error.
pub fn check_specs(specs: &[ExternalSpec], taken: &[String]) -> Result<(), (String, String)> {
    for (i, e) in specs.iter().enumerate() {
        let key = |k: &str| format!("models.external[{i}].{k}");
        let ok = !e.name.is_empty() && e.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok {
            return Err((key("name"), format!("expected letters, digits, '_' or '-', got '{}'", e.name)));
        }
        if taken.contains(&e.name) || specs[..i].iter().any(|o| o.name == e.name) {
            return Err((key("name"), format!("'{}' is already a controller's name in this scenario", e.name)));
        }
        if !matches!(e.target.as_str(), "command" | "residual") {
            return Err((key("target"), format!("expected command or residual, got '{}'", e.target)));
        }
        if e.onnx.is_empty() {
            return Err((key("onnx"), "expected the path of an ONNX file".into()));
        }
        if e.sarcos_standardisation.is_some() && e.sarcos_onnx.is_none() {
            return Err((key("sarcos_standardisation"), "given without sarcos_onnx".into()));
        }
        if let Some(w) = e.window {
            if w.stride == 0 || w.past + w.preview > MAX_WINDOW {
                return Err((
                    key("window"),
                    format!(
                        "expected stride >= 1 and past + preview <= {MAX_WINDOW} rows, got past {}, preview {}, stride {}",
                        w.past, w.preview, w.stride
                    ),
                ));
            }
            if w.has_history() && w.past * w.stride > MAX_WINDOW {
                return Err((
                    key("window"),
                    format!(
                        "a window with `measured` or `commands` reaches at most {MAX_WINDOW} rows back, got past {} x stride {}",
                        w.past, w.stride
                    ),
                ));
            }
        }
    }
    Ok(())
}
