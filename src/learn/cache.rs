//! The fit cache: fitted models stored under a content address, the SHA-256
//! of everything that determines a fit — the identity of the code that fits
//! and of the numeric path it takes ([`Identity`]), the model-file format,
//! the kind and every hyperparameter (as the model file stores them), the
//! seed, and the exact training and validation rows the fit sees
//! (standardisation included). A run whose fits are all cached refits
//! nothing; one changed hyperparameter or row changes that model's address
//! only, and a rebuilt harness whose fitting code, dependencies, compiler or
//! C libraries differ, or a CPU that takes another kernel, misses every entry
//! of the old one. Loaded models predict bit-identically (the model file
//! stores every f64 as written), so a cached run's numbers equal an uncached
//! run's.
//!
//! An entry (`<dir>/fits/<2 hex>/<64 hex>.fit`):
//!
//! ```text
//! "HARNESS-FIT\n"          12 bytes magic
//! entry version            u32 LE
//! address                  64 bytes, lower-case hex (must match the file name)
//! identity                 u64 length + JSON (the `Identity` that wrote it)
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

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::file::{fnv1a, from_bytes, to_bytes, FORMAT_VERSION};
use super::model::{FittedModel, Selection};
use super::params::ModelParams;
use super::{FitData, FitError, ProgressFn};

const MAGIC: &[u8; 12] = b"HARNESS-FIT\n";
const ENTRY_VERSION: u32 = 2;

/// What, besides the model's settings and rows, decides a fit's numbers:
/// the code that fits and the numeric path it takes on this machine.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Identity {
    /// SHA-256 of every source file under `src/learn/` and of `Cargo.lock`
    /// when this harness was built (`src/learn/code_id.rs`, by build.rs).
    pub sources: String,
    /// The compiler (`rustc -V`) and target triple of the build.
    pub rustc: String,
    pub target: String,
    /// The build: profile, optimisation level, RUSTFLAGS and the target
    /// features compiled for (`-C target-cpu=native` fits other numbers).
    #[serde(default)]
    pub build: String,
    /// libsvm's version (the SVR fits run in it).
    pub libsvm: i32,
    /// The C library's version: its libm (exp, log, sin, ...) is part of
    /// every fit, and picks its code by CPU too.
    pub libc: String,
    /// The numeric path: which of the CPU features the kernels dispatch on
    /// at run time this CPU has (matrixmultiply's dgemm: AVX-512F, FMA+AVX2,
    /// AVX or its fallback; the `multiversion` targets of `learn/adam.rs`
    /// and `learn/tensor/`; glibc's FMA variants).
    pub cpu: String,
}

/// The CPU features probed for [`Identity::cpu`]: every feature a
/// `multiversion` target in `src/learn` names, and matrixmultiply's.
pub const CPU_FEATURES: [&str; 7] = ["avx512f", "avx512vl", "avx512dq", "avx2", "fma", "avx", "sse4.2"];

#[cfg(target_arch = "x86_64")]
pub(crate) fn cpu_path() -> String {
    let on = |f: &str| match f {
        "avx512f" => std::arch::is_x86_feature_detected!("avx512f"),
        "avx512vl" => std::arch::is_x86_feature_detected!("avx512vl"),
        "avx512dq" => std::arch::is_x86_feature_detected!("avx512dq"),
        "avx2" => std::arch::is_x86_feature_detected!("avx2"),
        "fma" => std::arch::is_x86_feature_detected!("fma"),
        "avx" => std::arch::is_x86_feature_detected!("avx"),
        "sse4.2" => std::arch::is_x86_feature_detected!("sse4.2"),
        _ => unreachable!("every probed feature has its arm"),
    };
    std::iter::once("x86_64").chain(CPU_FEATURES.into_iter().filter(|f| on(f))).collect::<Vec<_>>().join("+")
}

#[cfg(not(target_arch = "x86_64"))]
pub(crate) fn cpu_path() -> String {
    std::env::consts::ARCH.to_string()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn libc_version() -> String {
    extern "C" {
        fn gnu_get_libc_version() -> *const std::ffi::c_char;
    }
    // SAFETY: glibc returns a pointer to a static NUL-terminated string.
    let v = unsafe { std::ffi::CStr::from_ptr(gnu_get_libc_version()) };
    format!("glibc {}", v.to_string_lossy())
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn libc_version() -> String {
    format!("{} {}", std::env::consts::OS, std::env::consts::ARCH)
}

impl Identity {
    /// This build on this machine.
    pub fn current() -> Identity {
        Identity {
            sources: env!("HARNESS_FIT_SOURCES").to_string(),
            rustc: env!("HARNESS_RUSTC").to_string(),
            target: env!("HARNESS_TARGET").to_string(),
            build: env!("HARNESS_BUILD").to_string(),
            libsvm: super::libsvm::version(),
            libc: libc_version(),
            cpu: cpu_path(),
        }
    }

    fn json(&self) -> String {
        serde_json::to_string(self).expect("an identity serialises")
    }

    /// One line: the sources' hash (12 hex), compiler, libraries, CPU path.
    pub fn summary(&self) -> String {
        format!(
            "code {} ({}, {}, {}, libsvm {}, {}), cpu {}",
            &self.sources[..self.sources.len().min(12)],
            self.rustc,
            self.target,
            self.build,
            self.libsvm,
            self.libc,
            self.cpu
        )
    }
}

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

/// A cache directory, read and written as one identity.
#[derive(Clone, Debug)]
pub struct FitCache {
    pub dir: PathBuf,
    /// The identity this cache's fits are keyed by (this build's, but for tests).
    pub identity: Identity,
}

/// Entries whose head does not read: the file and why.
pub type Unreadable = Vec<(PathBuf, String)>;

/// The entries of one identity found in a cache directory.
#[derive(Clone, Debug, PartialEq)]
pub struct IdentityCount {
    /// None: an entry of an older format, which held no identity.
    pub identity: Option<Identity>,
    pub entries: usize,
    pub bytes: u64,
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
pub fn address(identity: &Identity, params: &ModelParams, data: &FitData, seed: u64) -> String {
    let mut h = Sha256::new();
    h.update(b"harness fit\n");
    h.update(crate::VERSION.as_bytes());
    h.update(FORMAT_VERSION.to_le_bytes());
    h.update(ENTRY_VERSION.to_le_bytes());
    for text in [identity.json(), params_text(params)] {
        h.update((text.len() as u64).to_le_bytes());
        h.update(text.as_bytes());
    }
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
    // the base torque a residual model may take as an input, with its standardisation
    if let Some(b) = &data.base {
        floats(&b.to_vec());
        floats(&data.xb);
        floats(&data.xbv);
    }
    // where each run of consecutive rows starts (what a window model's windows stop at)
    for run in [&data.run, &data.runv] {
        h.update((run.len() as u64).to_le_bytes());
        for r in run.iter() {
            h.update(r.to_le_bytes());
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

fn encode(addr: &str, identity: &Identity, m: &FittedModel) -> Vec<u8> {
    let id = identity.json().into_bytes();
    let model = to_bytes(m);
    let sel = serde_json::to_vec(&m.selection).expect("a selection serialises");
    let mut out = Vec::with_capacity(id.len() + model.len() + sel.len() + 128);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&ENTRY_VERSION.to_le_bytes());
    out.extend_from_slice(addr.as_bytes());
    for part in [&id, &model, &sel] {
        out.extend_from_slice(&(part.len() as u64).to_le_bytes());
        out.extend_from_slice(part);
    }
    let sum = fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

const HEAD: usize = MAGIC.len() + 4 + 64;

fn decode(addr: &str, identity: &Identity, b: &[u8], path: &Path) -> Result<FittedModel, String> {
    let head = HEAD;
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
    let id = part()?;
    let model = part()?;
    let sel = part()?;
    if at != body.len() {
        return Err("bytes after the last part".into());
    }
    let id: Identity = serde_json::from_slice(id).map_err(|e| format!("identity: {e}"))?;
    if &id != identity {
        return Err(format!("written by another build or CPU path ({})", id.summary()));
    }
    let mut m = from_bytes(model, path).map_err(|e| e.to_string())?;
    m.selection = serde_json::from_slice::<Option<Selection>>(sel).map_err(|e| format!("selection: {e}"))?;
    Ok(m)
}

/// The identity an entry says wrote it, read from its head only (None: an
/// entry of the format before identities).
fn identity_of(path: &Path) -> Result<Option<Identity>, String> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut head = [0u8; HEAD + 8];
    f.read_exact(&mut head).map_err(|_| "shorter than an entry's head".to_string())?;
    if &head[..MAGIC.len()] != MAGIC {
        return Err("not a fit-cache entry (bad magic)".into());
    }
    if u32::from_le_bytes(head[12..16].try_into().expect("4 bytes")) < 2 {
        return Ok(None);
    }
    let n = u64::from_le_bytes(head[HEAD..].try_into().expect("8 bytes"));
    if n > 1 << 16 {
        return Err(format!("identity of {n} bytes"));
    }
    let mut id = vec![0u8; n as usize];
    f.read_exact(&mut id).map_err(|_| "ends within its identity".to_string())?;
    serde_json::from_slice(&id).map(Some).map_err(|e| format!("identity: {e}"))
}

impl FitCache {
    /// A cache in `dir` keyed by this build's identity.
    pub fn new(dir: PathBuf) -> FitCache {
        FitCache { dir, identity: Identity::current() }
    }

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
        let addr = address(&self.identity, params, data, seed);
        let path = self.path(&addr);
        let corrupt = match std::fs::read(&path) {
            Ok(b) => match decode(&addr, &self.identity, &b, &path) {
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
        crate::data::write_atomic(&path, &encode(addr, &self.identity, m))
            .map_err(|e| format!("{e}: {}", path.display()))
    }

    /// Every entry's file under the cache's `fits/`, with its size.
    fn entries(&self) -> std::io::Result<Vec<(PathBuf, u64)>> {
        let mut out = Vec::new();
        let fits = self.dir.join("fits");
        if !fits.is_dir() {
            return Ok(out);
        }
        for sub in std::fs::read_dir(&fits)? {
            let sub = sub?.path();
            if !sub.is_dir() {
                continue;
            }
            for e in std::fs::read_dir(&sub)? {
                let e = e?;
                if e.path().extension().is_some_and(|x| x == "fit") {
                    out.push((e.path(), e.metadata()?.len()));
                }
            }
        }
        out.sort();
        Ok(out)
    }

    /// `(entries, bytes)` under the cache's `fits/`.
    pub fn size(&self) -> std::io::Result<(usize, u64)> {
        let e = self.entries()?;
        Ok((e.len(), e.iter().map(|(_, n)| n).sum()))
    }

    /// The identities of the entries present, with their counts and bytes
    /// (this cache's own first, then in order); entries whose head does not
    /// read come back as `(path, why)`.
    pub fn identities(&self) -> std::io::Result<(Vec<IdentityCount>, Unreadable)> {
        let mut groups: std::collections::BTreeMap<(bool, Option<Identity>), (usize, u64)> = Default::default();
        let mut bad = Vec::new();
        for (p, n) in self.entries()? {
            match identity_of(&p) {
                Ok(id) => {
                    let g = groups.entry((id.as_ref() != Some(&self.identity), id)).or_default();
                    g.0 += 1;
                    g.1 += n;
                }
                Err(e) => bad.push((p, e)),
            }
        }
        let counts =
            groups.into_iter().map(|((_, identity), (entries, bytes))| IdentityCount { identity, entries, bytes });
        Ok((counts.collect(), bad))
    }

    /// Removes every entry this cache's identity would never read (other
    /// builds', other CPU paths', older formats', unreadable ones); returns
    /// `(entries, bytes)` removed.
    pub fn prune(&self) -> std::io::Result<(usize, u64)> {
        let mut gone = (0, 0);
        for (p, n) in self.entries()? {
            if identity_of(&p).ok().flatten().as_ref() != Some(&self.identity) {
                std::fs::remove_file(&p)?;
                gone.0 += 1;
                gone.1 += n;
            }
        }
        Ok(gone)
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
