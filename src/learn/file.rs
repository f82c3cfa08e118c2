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
//! standardisation and the learned arrays as little-endian f64 — so a loaded
//! model predicts bit-identically.

use std::path::{Path, PathBuf};

use super::gp::{Gp, GpJoint};
use super::linear::Linear;
use super::model::{FittedModel, Inner, ModelKind};
use super::params::{GpParams, LinearParams, ModelParams, RbfParams, SvrParams, TensorParams};
use super::rbf::Rbf;
use super::tensor::{Core, TensorModel};
use super::Standardizer;
use crate::data::NIN;
use crate::data::NJ;
use crate::learn::libsvm::TrainedSvr;

pub const MAGIC: &[u8; 14] = b"HARNESS-MODEL\n";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    #[error("cannot read model file: {msg}: {path}")]
    Read { path: PathBuf, msg: String },
    #[error("not a harness model file (bad magic): {path}")]
    Magic { path: PathBuf },
    #[error("model file format version {got}, this harness reads version {expected}: {path}")]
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

#[derive(Default)]
struct W(Vec<u8>);
impl W {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
}

struct R<'a> {
    b: &'a [u8],
    at: usize,
}
impl<'a> R<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.b.len() - self.at < n {
            return Err("payload ends early".into());
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn len(&mut self, max: usize) -> Result<usize, String> {
        let n = self.u64()? as usize;
        if n > max {
            return Err(format!("array length {n} exceeds {max}"));
        }
        Ok(n)
    }
    fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len((self.b.len() - self.at) / 8)?;
        let raw = self.take(n * 8)?;
        Ok(raw.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }
    fn str(&mut self) -> Result<String, String> {
        let n = self.len(self.b.len() - self.at)?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "text is not UTF-8".to_string())
    }
}

pub(crate) fn params_json(p: &ModelParams) -> String {
    match p {
        ModelParams::Linear(p) => serde_json::to_string(p),
        ModelParams::Rbf(p) => serde_json::to_string(p),
        ModelParams::Svr(p) => serde_json::to_string(p),
        ModelParams::Gp(p) => serde_json::to_string(p),
        ModelParams::Tensor(_, p) => serde_json::to_string(p),
    }
    .expect("params serialise")
}

fn put_tensor(w: &mut W, m: &TensorModel) {
    w.u64(match m.core {
        Core::Tucker => 0,
        Core::Parafac => 1,
    });
    for r in m.ranks {
        w.u64(r as u64);
    }
    w.u64(m.linear.iter().enumerate().map(|(i, &l)| (l as u64) << i).sum());
    w.u64(m.n_out as u64);
    w.f64s(&m.params);
}

fn get_tensor(r: &mut R) -> Result<TensorModel, String> {
    let core = match r.u64()? {
        0 => Core::Tucker,
        1 => Core::Parafac,
        c => return Err(format!("unknown core kind {c}")),
    };
    let ranks = [r.u64()? as usize, r.u64()? as usize, r.u64()? as usize];
    let bits = r.u64()?;
    if bits > 7 {
        return Err(format!("bad affine-mode flags {bits}"));
    }
    let linear = [bits & 1 != 0, bits & 2 != 0, bits & 4 != 0];
    let n_out = r.u64()? as usize;
    let params = r.f64s()?;
    TensorModel::from_parts(core, ranks, linear, n_out, params)
        .ok_or_else(|| "tensor model arrays do not match its ranks".into())
}

fn put_inner(p: &mut W, inner: &Inner) {
    match inner {
        Inner::Linear(l) => {
            p.f64s(&l.w);
            p.f64s(&l.b);
        }
        Inner::Rbf(r) => {
            p.u64(r.k as u64);
            p.f64s(&r.params);
        }
        Inner::Svr(ms) => {
            p.u64(ms.len() as u64);
            for s in ms {
                p.u64(s.dim as u64);
                p.f64s(&[s.rho, s.gamma]);
                p.f64s(&s.coef);
                p.f64s(&s.sv);
            }
        }
        Inner::PerJoint(ms) => {
            p.u64(ms.len() as u64);
            for t in ms {
                put_tensor(p, t);
            }
        }
        Inner::Shared(t) => put_tensor(p, t),
        Inner::Gp(g) => {
            p.f64s(&g.x);
            p.u64(g.joints.len() as u64);
            for j in &g.joints {
                p.f64s(&j.inv_l2);
                p.f64s(&[j.sf2, j.sn2, j.lml_per_row]);
                p.f64s(&j.alpha);
            }
        }
        Inner::Ensemble(ms) => {
            // members one after another, each in its kind's layout (the count is
            // `ensemble` + `blend` − 1 in the parameters; each member holds its own ranks)
            for m in ms {
                put_inner(p, m);
            }
        }
    }
}

/// One tensor model of `kind` (7 per-joint models, or one shared-basis model).
fn get_tensor_inner(kind: ModelKind, r: &mut R) -> Result<Inner, String> {
    if kind == ModelKind::TuckerShared {
        return Ok(Inner::Shared(get_tensor(r)?));
    }
    let n = r.u64()? as usize;
    if n != NJ {
        return Err(format!("{n} per-joint models, expected {NJ}"));
    }
    let ms = (0..NJ).map(|_| get_tensor(r)).collect::<Result<Vec<_>, _>>()?;
    if ms.iter().any(|m| m.n_out != 1) {
        return Err("per-joint models must have one output".into());
    }
    Ok(Inner::PerJoint(ms))
}

/// Serialises a fitted model into the file format.
pub fn to_bytes(m: &FittedModel) -> Vec<u8> {
    let mut p = W::default();
    p.str(&params_json(&m.params));
    p.u64(m.seed);
    p.f64s(&m.std.to_vec());
    put_inner(&mut p, &m.inner);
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
fn envelope<'b>(b: &'b [u8], path: &Path) -> Result<(String, &'b [u8]), ModelFileError> {
    let p = || path.to_path_buf();
    if b.len() < MAGIC.len() || &b[..MAGIC.len()] != MAGIC {
        return Err(ModelFileError::Magic { path: p() });
    }
    if b.len() < MAGIC.len() + 4 {
        return Err(ModelFileError::Truncated { path: p() });
    }
    let version = u32::from_le_bytes(b[14..18].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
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
    Ok((kind_s, &b[at..body_end]))
}

/// Parses the file format; `path` is used in errors.
pub fn from_bytes(b: &[u8], path: &Path) -> Result<FittedModel, ModelFileError> {
    let (kind_s, body) = envelope(b, path)?;
    let corrupt = |msg: String| ModelFileError::Corrupt { path: path.to_path_buf(), msg };
    let kind = ModelKind::parse(&kind_s).ok_or_else(|| corrupt(format!("unknown model kind '{kind_s}'")))?;
    let mut r = R { b: body, at: 0 };
    let json = r.str().map_err(corrupt)?;
    let params = read_params(kind, &json).map_err(|e| corrupt(format!("parameters: {e}")))?;
    let seed = r.u64().map_err(corrupt)?;
    let std =
        Standardizer::from_slice(&r.f64s().map_err(corrupt)?).ok_or_else(|| corrupt("bad standardisation".into()))?;
    let inner = read_inner(kind, &params, &mut r).map_err(corrupt)?;
    if r.at != r.b.len() {
        return Err(corrupt("unread bytes at the end of the payload".into()));
    }
    Ok(FittedModel { kind, params, seed, std, inner, selection: None })
}

/// The stored hyperparameters of a kind (JSON).
fn read_params(kind: ModelKind, json: &str) -> Result<ModelParams, serde_json::Error> {
    Ok(match kind {
        ModelKind::Linear => ModelParams::Linear(serde_json::from_str::<LinearParams>(json)?),
        ModelKind::Rbf => ModelParams::Rbf(serde_json::from_str::<RbfParams>(json)?),
        ModelKind::Svr => ModelParams::Svr(serde_json::from_str::<SvrParams>(json)?),
        ModelKind::Gp => ModelParams::Gp(serde_json::from_str::<GpParams>(json)?),
        k => ModelParams::Tensor(k, serde_json::from_str::<TensorParams>(json)?),
    })
}

/// The fitted parameters of a kind, checked for shape and finiteness.
fn read_inner(kind: ModelKind, params: &ModelParams, r: &mut R) -> Result<Inner, String> {
    Ok(match kind {
        ModelKind::Linear => {
            let w = r.f64s()?;
            let bv = r.f64s()?;
            if w.len() != NJ * NIN || bv.len() != NJ || w.iter().chain(&bv).any(|v| !v.is_finite()) {
                return Err("linear weights have the wrong shape".into());
            }
            Inner::Linear(Linear { w, b: bv.try_into().expect("length checked") })
        }
        ModelKind::Rbf => {
            let k = r.u64()? as usize;
            Inner::Rbf(Rbf::from_parts(k, r.f64s()?).ok_or("rbf arrays do not match its size")?)
        }
        ModelKind::Svr => {
            let n = r.u64()? as usize;
            if n != NJ {
                return Err(format!("{n} SVRs, expected {NJ}"));
            }
            let mut v = Vec::with_capacity(NJ);
            for _ in 0..NJ {
                let dim = r.u64()? as usize;
                let rg = r.f64s()?;
                let coef = r.f64s()?;
                let sv = r.f64s()?;
                if dim != NIN
                    || rg.len() != 2
                    || sv.len() != coef.len() * dim
                    || sv.iter().chain(&coef).chain(&rg).any(|x| !x.is_finite())
                {
                    return Err("SVR arrays have the wrong shape".into());
                }
                v.push(TrainedSvr { dim, sv, coef, rho: rg[0], gamma: rg[1] });
            }
            Inner::Svr(v)
        }
        ModelKind::Gp => {
            let x = r.f64s()?;
            let n = r.u64()? as usize;
            if n != NJ {
                return Err(format!("{n} joint GPs, expected {NJ}"));
            }
            let mut joints = Vec::with_capacity(NJ);
            for _ in 0..NJ {
                let l = r.f64s()?;
                let h = r.f64s()?;
                let alpha = r.f64s()?;
                if l.len() != NIN || h.len() != 3 {
                    return Err("GP hyperparameters have the wrong shape".into());
                }
                joints.push(GpJoint {
                    inv_l2: l.try_into().expect("length checked"),
                    sf2: h[0],
                    sn2: h[1],
                    lml_per_row: h[2],
                    alpha,
                });
            }
            Inner::Gp(Gp::from_parts(x, joints).ok_or("GP arrays do not match its inputs")?)
        }
        ModelKind::Tucker | ModelKind::Parafac | ModelKind::TuckerAffine | ModelKind::TuckerShared => {
            let (e, b) = match params {
                ModelParams::Tensor(_, tp) => (tp.ensemble, tp.blend),
                _ => (1, 1),
            };
            if e == 0 || e > 64 || b == 0 || b > 8 {
                return Err(format!("ensemble of {e} seeds and {b} blended candidates, expected 1 to 64 and 1 to 8"));
            }
            let k = e + b - 1;
            let mut members = (0..k).map(|_| get_tensor_inner(kind, r)).collect::<Result<Vec<_>, _>>()?;
            if k == 1 {
                members.pop().expect("one member")
            } else {
                Inner::Ensemble(members)
            }
        }
    })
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
