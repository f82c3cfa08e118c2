//! What the cache's records share (draw records, [`crate::eval::draw_cache`];
//! loop records, [`crate::eval::loop_cache`]; identification records,
//! [`crate::eval::identify_cache`]): the address prelude that names
//! the code that wrote them, where they live, how one is written, and what
//! `harness cache` counts, prunes and clears.
//!
//! A record is a JSON file `<cache>/<kind>/<2 hex>/<64 hex>.json` holding an
//! `executable` field, the SHA-256 of the executable that wrote it: a record
//! another build wrote is never read by this one (its address differs), so
//! `harness cache prune` removes it.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::learn::cache::FitCache;

/// The kinds of record, as their directories under the cache are named.
pub const KINDS: [&str; 3] = ["draws", "loops", "identification"];

/// A kind's records as the messages name them ("draw", "loop", "identification").
pub fn label(kind: &str) -> &str {
    kind.strip_suffix('s').unwrap_or(kind)
}

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of the running executable (None when it cannot be read).
pub fn executable_sha256() -> Option<&'static str> {
    static DIGEST: OnceLock<Option<String>> = OnceLock::new();
    DIGEST
        .get_or_init(|| {
            let bytes = std::fs::read(std::env::current_exe().ok()?).ok()?;
            Some(hex(&Sha256::digest(&bytes)))
        })
        .as_deref()
}

/// A record address's start: what it is (`what`, with its `format`), the
/// executable, the compiler, C library, CPU path and MuJoCo version.
pub fn prelude(what: &[u8], format: u32, exe: &str, cache: &FitCache) -> Sha256 {
    let mut h = Sha256::new();
    h.update(what);
    h.update(crate::VERSION.as_bytes());
    h.update(format.to_le_bytes());
    let id = &cache.identity;
    for part in [exe, &id.rustc, &id.target, &id.build, &id.libc, &id.cpu, &crate::sim::mujoco::version_string()] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part.as_bytes());
    }
    h
}

/// Where the record of `kind` at `addr` lives.
pub fn path(cache_dir: &Path, kind: &str, addr: &str) -> PathBuf {
    cache_dir.join(kind).join(&addr[..2]).join(format!("{addr}.json"))
}

/// Writes a record to a temporary file beside `path` and renames it into place.
pub fn store<T: Serialize>(path: &Path, record: &T) -> Result<(), String> {
    let dir = path.parent().expect("a record has a directory");
    std::fs::create_dir_all(dir).map_err(|err| format!("cannot create {} ({err})", dir.display()))?;
    let text = serde_json::to_vec(record).expect("a record serialises");
    crate::data::write_atomic(path, &text).map_err(|err| format!("{err}: {}", path.display()))
}

/// The record at `path`: None when there is none, why when it cannot be read
/// or does not parse.
pub fn read<E: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<E>, String> {
    match std::fs::read(path) {
        Ok(b) => serde_json::from_slice(&b).map(Some).map_err(|e| format!("does not read ({e})")),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!("cannot be read ({e})")),
    }
}

#[derive(Deserialize)]
struct Writer {
    executable: String,
}

/// The records of `kind` under a cache directory: `(path, bytes, written by this executable)`.
fn list(cache_dir: &Path, kind: &str) -> std::io::Result<Vec<(PathBuf, u64, bool)>> {
    let mut out = Vec::new();
    let dir = cache_dir.join(kind);
    if !dir.is_dir() {
        return Ok(out);
    }
    let exe = executable_sha256();
    for sub in std::fs::read_dir(&dir)? {
        let sub = sub?.path();
        if !sub.is_dir() {
            continue;
        }
        for e in std::fs::read_dir(&sub)? {
            let p = e?.path();
            if p.extension().is_some_and(|x| x == "json") {
                let bytes = std::fs::read(&p)?;
                let ours = serde_json::from_slice::<Writer>(&bytes).is_ok_and(|w| Some(w.executable.as_str()) == exe);
                out.push((p, bytes.len() as u64, ours));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// `(records, bytes, records this executable reads)` of `kind` under a cache directory.
pub fn size(cache_dir: &Path, kind: &str) -> std::io::Result<(usize, u64, usize)> {
    let r = list(cache_dir, kind)?;
    Ok((r.len(), r.iter().map(|x| x.1).sum(), r.iter().filter(|x| x.2).count()))
}

/// Removes the records of `kind` this executable never reads; returns `(records, bytes)` removed.
pub fn prune(cache_dir: &Path, kind: &str) -> std::io::Result<(usize, u64)> {
    let mut gone = (0, 0);
    for (p, n, ours) in list(cache_dir, kind)? {
        if !ours {
            std::fs::remove_file(&p)?;
            gone.0 += 1;
            gone.1 += n;
        }
    }
    Ok(gone)
}

/// Removes every record of `kind`; returns how many went.
pub fn clear(cache_dir: &Path, kind: &str) -> std::io::Result<usize> {
    let n = list(cache_dir, kind)?.len();
    let dir = cache_dir.join(kind);
    if dir.is_dir() {
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(n)
}
