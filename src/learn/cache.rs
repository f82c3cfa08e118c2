//! The fit cache: fitted models stored under a content address, the SHA-256
//! of everything that determines a fit — the harness version, the model-file
//! format, the kind and every hyperparameter (as the model file stores
//! them), the seed, and the exact training and validation rows the fit sees
//! (standardisation included). A run whose fits are all cached refits
//! nothing; one changed hyperparameter or row changes that model's address
//! only. Loaded models predict bit-identically (the model file stores every
//! f64 as written), so a cached run's numbers equal an uncached run's.
//!
//! An entry (`<dir>/fits/<2 hex>/<64 hex>.fit`):
//!
//! ```text
//! "HARNESS-FIT\n"          12 bytes magic
//! entry version            u32 LE
//! address                  64 bytes, lower-case hex (must match the file name)
//! model                    u64 length + a model file (`learn::file`, checksummed itself)
//! selection                u64 length + JSON (the `auto` grid's scores, or null)
//! checksum                 u64 LE, FNV-1a 64 of every byte before it
//! ```
//!
//! Entries are written to a temporary file beside their place and renamed
//! into it, so a reader sees a whole entry or none; two runs fitting the same
//! model (a sweep with `--jobs`, Slurm array tasks on a shared file system)
//! write identical bytes and the last rename wins. An entry that does not
//! read back (truncated, edited, another version) is reported, refitted and
//! replaced, never used.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::file::{fnv1a, from_bytes, to_bytes, FORMAT_VERSION};
use super::model::{FittedModel, Selection};
use super::params::ModelParams;
use super::{FitData, FitError, ProgressFn};

const MAGIC: &[u8; 12] = b"HARNESS-FIT\n";
const ENTRY_VERSION: u32 = 1;

/// How a fit was obtained.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// No cache in use.
    Uncached,
    /// Read from the cache.
    Cached,
    /// Fitted now (no cache, or no entry yet); `stored` says whether it was
    /// written to the cache, and if not why.
    Fitted { stored: Result<(), String> },
    /// The entry did not read back (why); fitted now and the entry replaced.
    Refitted { corrupt: String, stored: Result<(), String> },
}

/// A cache directory.
#[derive(Clone, Debug)]
pub struct FitCache {
    pub dir: PathBuf,
}

/// The default cache directory: `$XDG_CACHE_HOME/harness`, else `~/.cache/harness`.
pub fn default_dir() -> Option<PathBuf> {
    let nonempty = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    nonempty("XDG_CACHE_HOME").map(|d| d.join("harness")).or_else(|| nonempty("HOME").map(|h| h.join(".cache/harness")))
}

/// The hyperparameters exactly as a model file stores them.
fn params_text(p: &ModelParams) -> String {
    format!("{}:{}", p.kind().name(), super::file::params_json(p))
}

/// SHA-256 of `bytes`, as lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// The content address of a fit.
pub fn address(params: &ModelParams, data: &FitData, seed: u64) -> String {
    let mut h = Sha256::new();
    h.update(b"harness fit\n");
    h.update(crate::VERSION.as_bytes());
    h.update(FORMAT_VERSION.to_le_bytes());
    h.update(ENTRY_VERSION.to_le_bytes());
    let text = params_text(params);
    h.update((text.len() as u64).to_le_bytes());
    h.update(text.as_bytes());
    h.update(seed.to_le_bytes());
    let mut floats = |v: &[f64]| {
        h.update((v.len() as u64).to_le_bytes());
        for x in v {
            h.update(x.to_le_bytes());
        }
    };
    floats(&data.std.to_vec());
    floats(&data.x);
    floats(&data.y);
    floats(&data.xv);
    floats(&data.yv);
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

fn encode(addr: &str, m: &FittedModel) -> Vec<u8> {
    let model = to_bytes(m);
    let sel = serde_json::to_vec(&m.selection).expect("a selection serialises");
    let mut out = Vec::with_capacity(model.len() + sel.len() + 128);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&ENTRY_VERSION.to_le_bytes());
    out.extend_from_slice(addr.as_bytes());
    for part in [&model, &sel] {
        out.extend_from_slice(&(part.len() as u64).to_le_bytes());
        out.extend_from_slice(part);
    }
    let sum = fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

fn decode(addr: &str, b: &[u8], path: &Path) -> Result<FittedModel, String> {
    let head = MAGIC.len() + 4 + 64;
    if b.len() < head + 8 || &b[..MAGIC.len()] != MAGIC {
        return Err("not a fit-cache entry (bad magic or truncated)".into());
    }
    let (body, sum) = b.split_at(b.len() - 8);
    if fnv1a(body) != u64::from_le_bytes(sum.try_into().expect("8 bytes")) {
        return Err("checksum mismatch (truncated, edited or damaged)".into());
    }
    let version = u32::from_le_bytes(b[12..16].try_into().expect("4 bytes"));
    if version != ENTRY_VERSION {
        return Err(format!("entry version {version}, this harness writes {ENTRY_VERSION}"));
    }
    if &b[16..head] != addr.as_bytes() {
        return Err("the entry holds another address than its file name".into());
    }
    let mut at = head;
    let mut part = || -> Result<&[u8], String> {
        let n = body.get(at..at + 8).ok_or("entry ends early")?;
        let n = u64::from_le_bytes(n.try_into().expect("8 bytes")) as usize;
        let s = body.get(at + 8..(at + 8).saturating_add(n)).ok_or("entry ends early")?;
        at += 8 + n;
        Ok(s)
    };
    let model = part()?;
    let sel = part()?;
    if at != body.len() {
        return Err("bytes after the last part".into());
    }
    let mut m = from_bytes(model, path).map_err(|e| e.to_string())?;
    m.selection = serde_json::from_slice::<Option<Selection>>(sel).map_err(|e| format!("selection: {e}"))?;
    Ok(m)
}

impl FitCache {
    /// The entry's file of an address.
    pub fn path(&self, addr: &str) -> PathBuf {
        self.dir.join("fits").join(&addr[..2]).join(format!("{addr}.fit"))
    }

    /// The cached model of `params` on `data` with `seed`, or a fresh fit
    /// (then stored). Never fails for the cache's sake: a cache that cannot
    /// be written is said in the returned [`Source`].
    pub fn fit(
        &self,
        params: &ModelParams,
        data: &FitData,
        seed: u64,
        progress: Option<ProgressFn>,
    ) -> Result<(FittedModel, Source), FitError> {
        let addr = address(params, data, seed);
        let path = self.path(&addr);
        let corrupt = match std::fs::read(&path) {
            Ok(b) => match decode(&addr, &b, &path) {
                Ok(m) => return Ok((m, Source::Cached)),
                Err(e) => Some(format!("{e}: {}", path.display())),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => Some(format!("cannot read ({e}): {}", path.display())),
        };
        let m = FittedModel::fit(params, data, seed, progress)?;
        let stored = self.store(&addr, &m);
        Ok(match corrupt {
            None => (m, Source::Fitted { stored }),
            Some(c) => (m, Source::Refitted { corrupt: c, stored }),
        })
    }

    fn store(&self, addr: &str, m: &FittedModel) -> Result<(), String> {
        let path = self.path(addr);
        let dir = path.parent().expect("an entry has a directory");
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {} ({e})", dir.display()))?;
        crate::data::write_atomic(&path, &encode(addr, m)).map_err(|e| format!("{e}: {}", path.display()))
    }

    /// `(entries, bytes)` under the cache's `fits/`.
    pub fn size(&self) -> std::io::Result<(usize, u64)> {
        let mut n = (0, 0);
        let fits = self.dir.join("fits");
        if !fits.is_dir() {
            return Ok(n);
        }
        for sub in std::fs::read_dir(&fits)? {
            let sub = sub?.path();
            if !sub.is_dir() {
                continue;
            }
            for e in std::fs::read_dir(&sub)? {
                let e = e?;
                if e.path().extension().is_some_and(|x| x == "fit") {
                    n.0 += 1;
                    n.1 += e.metadata()?.len();
                }
            }
        }
        Ok(n)
    }

    /// Removes every entry (and the temporary files of interrupted writes);
    /// returns how many entries went.
    pub fn clear(&self) -> std::io::Result<usize> {
        let (n, _) = self.size()?;
        let fits = self.dir.join("fits");
        if fits.is_dir() {
            std::fs::remove_dir_all(&fits)?;
        }
        Ok(n)
    }
}

/// Fits through the cache when there is one, else directly.
pub fn fit_with(
    cache: Option<&FitCache>,
    params: &ModelParams,
    data: &FitData,
    seed: u64,
    progress: Option<ProgressFn>,
) -> Result<(FittedModel, Source), FitError> {
    match cache {
        Some(c) => c.fit(params, data, seed, progress),
        None => Ok((FittedModel::fit(params, data, seed, progress)?, Source::Uncached)),
    }
}
