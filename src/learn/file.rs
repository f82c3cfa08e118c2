//! Model files: a versioned, checksummed binary format.
//!
//! ```text
//! "HARNESS-MODEL\n"            14 bytes magic
//! format version               u32 LE (FORMAT_VERSION)
//! kind                         u32 length + UTF-8 (e.g. "tucker")
//! payload                      u64 length + bytes
//! checksum                     u64 LE, FNV-1a 64 of every byte before it
//! ```
//! The payload holds the parameters as JSON (provenance), the seed, the
//! standardisation, the base torque's (version 2; empty for a model that
//! does not take it) and the learned arrays as little-endian f64 — so a loaded
//! model predicts bit-identically.

use std::path::{Path, PathBuf};

use super::kind::{Reader, Writer};
use super::model::{FittedModel, ModelKind};
use super::params::ModelParams;
use super::{BaseScale, Standardizer};

pub const MAGIC: &[u8; 14] = b"HARNESS-MODEL\n";
/// Version 2 added the base torque's standardisation after the inputs'
/// (empty unless the model takes the base torque); version 1 files still load.
pub const FORMAT_VERSION: u32 = 2;

#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    #[error("cannot read model file: {msg}: {path}")]
    Read { path: PathBuf, msg: String },
    #[error("not a harness model file (bad magic): {path}")]
    Magic { path: PathBuf },
    #[error("model file format version {got}, this harness reads versions 1 to {expected}: {path}")]
    Version { path: PathBuf, got: u32, expected: u32 },
    #[error("model file is truncated: {path}")]
    Truncated { path: PathBuf },
    #[error("model file checksum mismatch (the file was edited or damaged): {path}")]
    Checksum { path: PathBuf },
    #[error("model file is corrupt: {msg}: {path}")]
    Corrupt { path: PathBuf, msg: String },
    #[error("cannot write model file: {msg}: {path}")]
    Write { path: PathBuf, msg: String },
}

/// FNV-1a, 64 bit.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The hyperparameters as a model file stores them (JSON).
pub(crate) fn params_json(p: &ModelParams) -> String {
    p.json()
}

/// Serialises a fitted model into the file format.
pub fn to_bytes(m: &FittedModel) -> Vec<u8> {
    let mut p = Writer::default();
    p.str(&params_json(&m.params));
    p.u64(m.seed);
    p.f64s(&m.std.to_vec());
    p.f64s(&m.base.map_or(Vec::new(), |b| b.to_vec()));
    m.inner.write(&mut p);
    let mut out = Vec::with_capacity(p.0.len() + 64);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    let kind = m.kind.name().as_bytes();
    out.extend_from_slice(&(kind.len() as u32).to_le_bytes());
    out.extend_from_slice(kind);
    out.extend_from_slice(&(p.0.len() as u64).to_le_bytes());
    out.extend_from_slice(&p.0);
    let sum = fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

/// Checks a file's envelope (magic, format version, lengths, checksum) and
/// returns the kind's name and the payload; `path` is used in errors.
fn envelope<'b>(b: &'b [u8], path: &Path) -> Result<(String, u32, &'b [u8]), ModelFileError> {
    let p = || path.to_path_buf();
    if b.len() < MAGIC.len() || &b[..MAGIC.len()] != MAGIC {
        return Err(ModelFileError::Magic { path: p() });
    }
    if b.len() < MAGIC.len() + 4 {
        return Err(ModelFileError::Truncated { path: p() });
    }
    let version = u32::from_le_bytes(b[14..18].try_into().expect("4 bytes"));
    if !(1..=FORMAT_VERSION).contains(&version) {
        return Err(ModelFileError::Version { path: p(), got: version, expected: FORMAT_VERSION });
    }
    let mut at = 18;
    let need = |at: usize, n: usize| {
        if b.len() < at + n {
            Err(ModelFileError::Truncated { path: p() })
        } else {
            Ok(())
        }
    };
    need(at, 4)?;
    let klen = u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes")) as usize;
    at += 4;
    need(at, klen)?;
    let kind_s = String::from_utf8_lossy(&b[at..at + klen]).into_owned();
    at += klen;
    need(at, 8)?;
    let plen = u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes")) as usize;
    at += 8;
    if b.len() < at || b.len() - at < plen.saturating_add(8) {
        return Err(ModelFileError::Truncated { path: p() });
    }
    let body_end = at + plen;
    let sum = u64::from_le_bytes(b[body_end..body_end + 8].try_into().expect("8 bytes"));
    if b.len() != body_end + 8 {
        return Err(ModelFileError::Corrupt {
            path: p(),
            msg: format!("{} bytes after the checksum", b.len() - body_end - 8),
        });
    }
    if fnv1a(&b[..body_end]) != sum {
        return Err(ModelFileError::Checksum { path: p() });
    }
    Ok((kind_s, version, &b[at..body_end]))
}

/// Parses the file format; `path` is used in errors.
pub fn from_bytes(b: &[u8], path: &Path) -> Result<FittedModel, ModelFileError> {
    let (kind_s, version, body) = envelope(b, path)?;
    let corrupt = |msg: String| ModelFileError::Corrupt { path: path.to_path_buf(), msg };
    let kind = ModelKind::parse(&kind_s).ok_or_else(|| corrupt(format!("unknown model kind '{kind_s}'")))?;
    let mut r = Reader::new(body);
    let json = r.str().map_err(corrupt)?;
    let params = kind.spec().params_from_json(kind, &json).map_err(|e| corrupt(format!("parameters: {e}")))?;
    // the settings a scenario could not give are not taken from a file either
    params.check().map_err(|e| corrupt(format!("parameters: {e}")))?;
    let seed = r.u64().map_err(corrupt)?;
    let std =
        Standardizer::from_slice(&r.f64s().map_err(corrupt)?).ok_or_else(|| corrupt("bad standardisation".into()))?;
    let base = match version {
        1 => None,
        _ => match r.f64s().map_err(corrupt)? {
            v if v.is_empty() => None,
            v => Some(BaseScale::from_slice(&v).ok_or_else(|| corrupt("bad base-torque standardisation".into()))?),
        },
    };
    let inner = kind.spec().read(&params, &mut r).map_err(corrupt)?;
    if inner.takes_base() != base.is_some() {
        return Err(corrupt("the base-torque standardisation does not match the model's inputs".into()));
    }
    if !r.at_end() {
        return Err(corrupt("unread bytes at the end of the payload".into()));
    }
    Ok(FittedModel { kind, params, seed, std, inner, selection: None, base })
}

/// Writes a model file atomically.
pub fn save(m: &FittedModel, path: &Path) -> Result<(), ModelFileError> {
    crate::data::write_atomic(path, &to_bytes(m)).map_err(|msg| ModelFileError::Write { path: path.to_path_buf(), msg })
}

/// Reads a model file.
pub fn load(path: &Path) -> Result<FittedModel, ModelFileError> {
    let b = std::fs::read(path).map_err(|e| ModelFileError::Read { path: path.to_path_buf(), msg: e.to_string() })?;
    from_bytes(&b, path)
}
