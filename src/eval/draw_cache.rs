//! Draw records: which candidates a seed's draw of `[evaluation.drawn]` or
//! `[evaluation.shifted]` kept, stored in the fit cache's directory.
//!
//! Drawing costs seconds a seed, most of them on candidates it rejects. What
//! a draw keeps is a function of the draw's settings, the seed, the control
//! rate, the simulated arm (its MJCF), the training rows' peak speeds and the
//! code that draws. A record holds where in the draw's random stream each
//! kept reference's candidate began, how many draws were rejected before it
//! and the SHA-256 of its samples, under the
//! SHA-256 of all of those: the code as this executable's own SHA-256 (any
//! rebuild that changes a byte of it draws anew), with the compiler, C
//! library, CPU path and MuJoCo version. A run that finds its record draws
//! the kept candidates again from there, builds and checks them as the draw
//! did and compares their samples' hash with the record's, so the references
//! are the drawn ones bit for bit; a record that fails any of that, or does
//! not read, is said, drawn anew and replaced.
//!
//! An entry: `<cache>/draws/<2 hex>/<64 hex>.json`, written to a temporary
//! file beside it and renamed into place.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::control::drawn::{draw, rebuild, DrawError, DrawOf, Drawn, DrawnSection, Kept, Role};
use crate::eval::context::SeedContext;
use crate::learn::cache::FitCache;
use crate::sim::arm::NJ;
use crate::sim::plant::Plant;

const FORMAT: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Entry {
    format: u32,
    address: String,
    /// SHA-256 of the executable that drew it (what `harness cache prune` keeps).
    executable: String,
    kept: Vec<Kept>,
}

/// Where a seed's drawn references came from.
#[derive(Clone, Debug, PartialEq)]
pub enum DrawSource {
    /// No cache in use (or nothing to draw).
    Uncached,
    /// Built again from the cache's record.
    Cached,
    /// Drawn now; `stored` says whether the record was written, and if not why.
    Drawn { stored: Result<(), String> },
    /// The record was unusable (why); drawn now and the record replaced.
    Redrawn { why: String, stored: Result<(), String> },
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of the running executable (None when it cannot be read).
fn executable_sha256() -> Option<&'static str> {
    static DIGEST: OnceLock<Option<String>> = OnceLock::new();
    DIGEST
        .get_or_init(|| {
            let bytes = std::fs::read(std::env::current_exe().ok()?).ok()?;
            Some(hex(&Sha256::digest(&bytes)))
        })
        .as_deref()
}

fn address(exe: &str, cache: &FitCache, of: &DrawOf, plant: &Plant) -> String {
    let mut h = Sha256::new();
    h.update(b"harness draw record\n");
    h.update(crate::VERSION.as_bytes());
    h.update(FORMAT.to_le_bytes());
    let id = &cache.identity;
    for part in [exe, &id.rustc, &id.target, &id.build, &id.libc, &id.cpu, &crate::sim::mujoco::version_string()] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part.as_bytes());
    }
    h.update(of.role.key().as_bytes());
    h.update(serde_json::to_string(of.s).expect("a draw's settings serialise").as_bytes());
    h.update(of.seed.to_le_bytes());
    h.update(of.control_rate_hz.to_bits().to_le_bytes());
    h.update(plant.model_sha256().as_bytes());
    for x in plant.arm().velocity_limit().iter().chain(of.train_peak_qd) {
        h.update(x.to_bits().to_le_bytes());
    }
    hex(&h.finalize())
}

fn draws_dir(cache_dir: &Path) -> PathBuf {
    cache_dir.join("draws")
}

/// [`draw`] through the cache's draw records when there is a cache.
pub fn draw_cached(
    cache: Option<&FitCache>,
    of: &DrawOf,
    plant: &mut Plant,
) -> Result<(Vec<Drawn>, DrawSource), DrawError> {
    let (Some(cache), Some(exe), true) = (cache, executable_sha256(), of.s.count > 0) else {
        return Ok((draw(of, plant)?, DrawSource::Uncached));
    };
    let addr = address(exe, cache, of, plant);
    let path = draws_dir(&cache.dir).join(&addr[..2]).join(format!("{addr}.json"));
    let unusable = match std::fs::read(&path) {
        Ok(b) => match serde_json::from_slice::<Entry>(&b) {
            Ok(e) if e.format == FORMAT && e.address == addr => match rebuild(of, &e.kept, plant) {
                Ok(d) => return Ok((d, DrawSource::Cached)),
                Err(why) => Some(why),
            },
            Ok(_) => Some("another format or address".to_string()),
            Err(e) => Some(format!("does not read ({e})")),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => Some(format!("cannot be read ({e})")),
    };
    let drawn = draw(of, plant)?;
    let entry = Entry {
        format: FORMAT,
        address: addr,
        executable: exe.to_string(),
        kept: drawn.iter().map(Drawn::kept).collect(),
    };
    let stored = store(&path, &entry);
    let source = match unusable {
        None => DrawSource::Drawn { stored },
        Some(why) => DrawSource::Redrawn { why: format!("{why}: {}", path.display()), stored },
    };
    Ok((drawn, source))
}

/// A seed's draw through the plan's cache, saying where it came from (a
/// record that could not be used or stored is a warning, even with `--quiet`).
pub fn draw_for_seed(
    cx: &SeedContext,
    s: &DrawnSection,
    role: Role,
    plant: &mut Plant,
    train_peak_qd: &[f64; NJ],
) -> anyhow::Result<Vec<Drawn>> {
    let of = DrawOf { s, role, seed: cx.seed, control_rate_hz: cx.plan.controller.control_rate_hz, train_peak_qd };
    let (d, source) = draw_cached(cx.plan.cache.as_ref(), &of, plant)?;
    let what = role.key();
    match source {
        DrawSource::Uncached | DrawSource::Drawn { stored: Ok(()) } => {}
        DrawSource::Cached => cx.stage(&format!("{what}: the kept draws from the cache, built again")),
        DrawSource::Drawn { stored: Err(e) } => cx.warn(&format!("{what}: draw record not stored: {e}")),
        DrawSource::Redrawn { why, stored } => {
            cx.warn(&format!("{what}: the draw record was unusable ({why}); drawn anew"));
            if let Err(e) = stored {
                cx.warn(&format!("{what}: draw record not stored: {e}"));
            }
        }
    }
    Ok(d)
}

fn store(path: &Path, e: &Entry) -> Result<(), String> {
    let dir = path.parent().expect("an entry has a directory");
    std::fs::create_dir_all(dir).map_err(|err| format!("cannot create {} ({err})", dir.display()))?;
    let text = serde_json::to_vec(e).expect("a draw record serialises");
    crate::data::write_atomic(path, &text).map_err(|err| format!("{err}: {}", path.display()))
}

/// The draw records under a cache directory: `(path, bytes, drawn by this executable)`.
fn records(cache_dir: &Path) -> std::io::Result<Vec<(PathBuf, u64, bool)>> {
    let mut out = Vec::new();
    let dir = draws_dir(cache_dir);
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
                let ours = serde_json::from_slice::<Entry>(&bytes).is_ok_and(|e| Some(e.executable.as_str()) == exe);
                out.push((p, bytes.len() as u64, ours));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// `(records, bytes, records this executable reads)` under a cache directory.
pub fn size(cache_dir: &Path) -> std::io::Result<(usize, u64, usize)> {
    let r = records(cache_dir)?;
    Ok((r.len(), r.iter().map(|x| x.1).sum(), r.iter().filter(|x| x.2).count()))
}

/// Removes the records this executable never reads; returns `(records, bytes)` removed.
pub fn prune(cache_dir: &Path) -> std::io::Result<(usize, u64)> {
    let mut gone = (0, 0);
    for (p, n, ours) in records(cache_dir)? {
        if !ours {
            std::fs::remove_file(&p)?;
            gone.0 += 1;
            gone.1 += n;
        }
    }
    Ok(gone)
}

/// Removes every record; returns how many went.
pub fn clear(cache_dir: &Path) -> std::io::Result<usize> {
    let n = records(cache_dir)?.len();
    let dir = draws_dir(cache_dir);
    if dir.is_dir() {
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(n)
}
