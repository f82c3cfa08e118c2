//! Editing a scenario's TOML for a cell: a dotted key set to a value,
//! creating the tables on the way (or into an array of tables by name), and
//! finding where a sweep file's text says a key (for error messages).

use toml_edit::{DocumentMut, Item, Value};

/// Whether a sweep file's text has a `[table]` header.
pub(super) fn text_has_table(text: &str, table: &str) -> bool {
    text.lines().any(|l| l.trim() == format!("[{table}]"))
}

/// The 1-based line of `key` (bare or quoted) under `[table]` (or `[[table]]`) of a sweep file.
pub(super) fn line_of_key(text: &str, table: &str, key: &str) -> Option<usize> {
    let mut inside = false;
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if t.starts_with('[') {
            inside = t == format!("[{table}]") || t == format!("[[{table}]]");
            continue;
        }
        if !inside {
            continue;
        }
        let rest = t.strip_prefix(&format!("\"{key}\"")).or_else(|| t.strip_prefix(key));
        if rest.is_some_and(|r| r.trim_start().starts_with('=')) {
            return Some(i + 1);
        }
    }
    None
}

/// Sets `a.b.c` (or `a.b[i].c` in an array of tables) in a scenario document.
pub(super) fn set_path(doc: &mut DocumentMut, key: &str, value: Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("empty part in the dotted key".into());
    }
    let mut item: &mut Item = doc.as_item_mut();
    for (n, part) in parts.iter().enumerate() {
        let (name, index) = match part.split_once('[') {
            Some((nm, rest)) => {
                let i: usize =
                    rest.strip_suffix(']').and_then(|s| s.parse().ok()).ok_or(format!("bad index in `{part}`"))?;
                (nm, Some(i))
            }
            None => (*part, None),
        };
        let last = n + 1 == parts.len();
        let table = item.as_table_like_mut().ok_or(format!("`{}` is not a table", parts[..n].join(".")))?;
        if last && index.is_none() {
            table.insert(name, Item::Value(value));
            return Ok(());
        }
        if table.get(name).is_none() {
            if index.is_some() {
                return Err(format!("`{name}` is not in the scenario (an indexed key must exist)"));
            }
            let mut t = toml_edit::Table::new();
            t.set_implicit(true);
            table.insert(name, Item::Table(t));
        }
        let next = table.get_mut(name).expect("just inserted");
        item = match index {
            None => next,
            Some(i) => {
                let len =
                    next.as_array_of_tables().map(|a| a.len()).ok_or(format!("`{name}` is not a list of tables"))?;
                let arr = next.as_array_of_tables_mut().expect("checked");
                let t = arr.get_mut(i).ok_or(format!("`{name}` has {len} entries, no [{i}]"))?;
                if last {
                    return Err(format!("`{part}` is a table, not a value"));
                }
                // continue inside the indexed table
                return set_in_table(t, &parts[n + 1..], value);
            }
        };
    }
    Err("empty key".into())
}

fn set_in_table(t: &mut toml_edit::Table, rest: &[&str], value: Value) -> Result<(), String> {
    let mut doc = DocumentMut::new();
    std::mem::swap(doc.as_table_mut(), t);
    let r = set_path(&mut doc, &rest.join("."), value);
    std::mem::swap(doc.as_table_mut(), t);
    r
}
