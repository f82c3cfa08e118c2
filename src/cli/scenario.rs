//! `harness scenario show FILE`: the scenario that runs, key by key, each
//! value with the file it comes from (or `default`).
use std::path::Path;

use anyhow::Result;

use crate::scenario::Scenario;

/// Prints every key of the resolved scenario with its origin.
pub fn cmd_show(file: &Path) -> Result<()> {
    let sc = Scenario::from_path(file)?;
    let table = sc.settings_table().map_err(|e| anyhow::anyhow!("listing the settings of {}: {e}", file.display()))?;
    let mut rows = Vec::new();
    flatten("", &toml::Value::Table(table), &mut rows);
    let origin = |key: &str| match sc.layers.origin(key) {
        None => "default".to_string(),
        Some(l) if std::ptr::eq(l, sc.layers.top()) => format!("this file ({})", l.path.display()),
        Some(l) => format!("base {}", l.path.display()),
    };
    let files: Vec<String> = sc.layers.0.iter().rev().map(|l| l.path.display().to_string()).collect();
    println!("# scenario `{}`: {}", sc.name, files.join(" on base "));
    println!("# every key that runs (bases merged, defaults filled in), then where its value comes from");
    let width = rows.iter().map(|(k, v)| k.len() + v.len() + 3).max().unwrap_or(0).min(100);
    for (k, v) in &rows {
        let line = format!("{k} = {v}");
        println!("{line:<width$}  # {}", origin(k));
    }
    if sc.file.effects.level != 1.0 || !sc.file.effects.off.is_empty() {
        println!("# [effects] applies on top of the values above (level, then off): see `[effects]` in docs/plant.md");
    }
    Ok(())
}

/// `key = value` rows of every leaf; arrays of tables entry by entry (`key[i].field`).
fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    let join = |k: &str| if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                flatten(&join(k), v, out);
            }
        }
        toml::Value::Array(a) if !a.is_empty() && a.iter().all(|e| e.is_table()) => {
            for (i, e) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), e, out);
            }
        }
        v => out.push((prefix.to_string(), v.to_string())),
    }
}
