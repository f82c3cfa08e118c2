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

use serde::{Deserialize, Serialize};
use sha2::Digest;

use crate::control::drawn::{draw, rebuild, DrawError, DrawOf, Drawn, DrawnSection, Kept, Role};
use crate::eval::context::SeedContext;
use crate::eval::records::{self, executable_sha256, hex};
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

fn address(exe: &str, cache: &FitCache, of: &DrawOf, plant: &Plant) -> String {
    let mut h = records::prelude(b"harness draw record\n", FORMAT, exe, cache);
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
    let path = records::path(&cache.dir, "draws", &addr);
    let unusable = match records::read::<Entry>(&path) {
        Ok(Some(e)) if e.format == FORMAT && e.address == addr => match rebuild(of, &e.kept, plant) {
            Ok(d) => return Ok((d, DrawSource::Cached)),
            Err(why) => Some(why),
        },
        Ok(Some(_)) => Some("another format or address".to_string()),
        Ok(None) => None,
        Err(why) => Some(why),
    };
    let drawn = draw(of, plant)?;
    let entry = Entry {
        format: FORMAT,
        address: addr,
        executable: exe.to_string(),
        kept: drawn.iter().map(Drawn::kept).collect(),
    };
    let stored = records::store(&path, &entry);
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
