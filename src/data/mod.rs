//! Stage 2, data: the [`Dataset`] type (inverse-dynamics rows in the SARCOS
//! layout: 21 inputs — q, qd, qdd of 7 joints — and 7 torques, with episode
//! ids), its file formats and SARCOS loading, splits, metrics, the seeded RNG,
//! sampled movements and training excitation, and `generate`. Depends on `sim`.
//!
//! Reading: 28-column CSV (no header) and MATLAB v5 `.mat` (the `matfile`
//! crate; the variable found by name or by being the only 28-column matrix).
//! Writing: CSV with the shortest round-trip decimal of every value, written to
//! a temporary file and renamed, so a failed write leaves nothing behind.

pub mod excitation;
pub mod generate;
pub mod log;
pub mod metrics;
pub mod motion;
pub mod sensors;
pub mod split;

pub use split::{
    split, split_episodes, split_with, EpisodeSplit, Split, SplitKind, TooFewEpisodes, TooFewRows, TEST_FRACTION,
    VAL_FRACTION,
};

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use crate::sim::arm::NJ;

/// Inputs per row: q, qd, qdd.
pub const NIN: usize = 3 * NJ;
/// Columns per row in the SARCOS layout.
pub const NCOL: usize = NIN + NJ;

#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("cannot read data: {msg}: {path}")]
    Read { path: PathBuf, msg: String },
    #[error("data file is empty: {path}")]
    Empty { path: PathBuf },
    #[error("row {row}: expected {expected} columns, got {got}: {path}")]
    Columns { path: PathBuf, row: usize, expected: usize, got: usize },
    #[error("row {row}, column {col}: {msg}: {path}")]
    Value { path: PathBuf, row: usize, col: usize, msg: String },
    #[error("not a usable MATLAB v5 file: {msg}: {path}")]
    Mat { path: PathBuf, msg: String },
    #[error("cannot write data: {msg}: {path}")]
    Write { path: PathBuf, msg: String },
}

/// Rows of (q, qd, qdd) → torque.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// n × 21, row-major.
    pub inputs: Vec<f64>,
    /// n × 7, row-major.
    pub targets: Vec<f64>,
    /// Episode (contiguous recording) of each row.
    pub episode: Vec<u32>,
    /// What a window with the measured state or past commands reads (n ×
    /// [`HIST`], or empty: only harness's simulated episodes record it): the
    /// measured q, qd at the row's command time and the command sent one row
    /// before (zero at an episode's first row).
    pub history: Vec<f64>,
}

/// Values of one row of [`Dataset::history`]: measured q, qd, then the previous row's command.
pub const HIST: usize = 3 * NJ;

impl Dataset {
    pub fn with_capacity(n: usize) -> Dataset {
        Dataset {
            inputs: Vec::with_capacity(n * NIN),
            targets: Vec::with_capacity(n * NJ),
            episode: Vec::with_capacity(n),
            history: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.episode.len()
    }
    /// The rows `idx` as a dataset.
    pub fn subset(&self, idx: &[usize]) -> Dataset {
        let mut d = Dataset::with_capacity(idx.len());
        let history = self.has_history();
        for &i in idx {
            d.inputs.extend_from_slice(self.input(i));
            d.targets.extend_from_slice(self.target(i));
            d.episode.push(self.episode[i]);
            if history {
                d.history.extend_from_slice(&self.history[i * HIST..(i + 1) * HIST]);
            }
        }
        d
    }

    /// Whether every row carries its [`Dataset::history`].
    pub fn has_history(&self) -> bool {
        !self.episode.is_empty() && self.history.len() == self.episode.len() * HIST
    }

    /// Records each row's history from the rows' own measured q, qd (at
    /// their command's time, before any realignment) and the commands sent
    /// at them (n × 7).
    pub fn record_history(&mut self, commands: &[f64]) {
        let n = self.len();
        self.history = Vec::with_capacity(n * HIST);
        for i in 0..n {
            self.history.extend_from_slice(&self.inputs[i * NIN..i * NIN + 2 * NJ]);
            if i > 0 && self.episode[i - 1] == self.episode[i] {
                self.history.extend_from_slice(&commands[(i - 1) * NJ..i * NJ]);
            } else {
                self.history.extend_from_slice(&[0.0; NJ]);
            }
        }
    }
    pub fn is_empty(&self) -> bool {
        self.episode.is_empty()
    }

    pub fn push(&mut self, q: &[f64; NJ], qd: &[f64; NJ], qdd: &[f64; NJ], tau: &[f64; NJ], episode: u32) {
        self.inputs.extend_from_slice(q);
        self.inputs.extend_from_slice(qd);
        self.inputs.extend_from_slice(qdd);
        self.targets.extend_from_slice(tau);
        self.episode.push(episode);
    }

    /// (q, qd, qdd) of row `i`.
    pub fn state(&self, i: usize) -> ([f64; NJ], [f64; NJ], [f64; NJ]) {
        let x = self.input(i);
        (std::array::from_fn(|j| x[j]), std::array::from_fn(|j| x[NJ + j]), std::array::from_fn(|j| x[2 * NJ + j]))
    }

    pub fn input(&self, i: usize) -> &[f64] {
        &self.inputs[i * NIN..(i + 1) * NIN]
    }
    pub fn target(&self, i: usize) -> &[f64] {
        &self.targets[i * NJ..(i + 1) * NJ]
    }

    /// Value of column `c` (0..28, SARCOS order) in row `i`.
    pub fn column_value(&self, i: usize, c: usize) -> f64 {
        if c < NIN {
            self.inputs[i * NIN + c]
        } else {
            self.targets[i * NJ + c - NIN]
        }
    }

    /// Population standard deviation of every column (28 values).
    pub fn column_std(&self) -> [f64; NCOL] {
        let n = self.len().max(1) as f64;
        let mut mean = [0.0; NCOL];
        for i in 0..self.len() {
            for (c, m) in mean.iter_mut().enumerate() {
                *m += self.column_value(i, c);
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut var = [0.0; NCOL];
        for i in 0..self.len() {
            for (c, v) in var.iter_mut().enumerate() {
                let d = self.column_value(i, c) - mean[c];
                *v += d * d;
            }
        }
        var.map(|v| (v / n).sqrt())
    }

    /// Builds a dataset from a row-major n × 28 matrix (one episode).
    pub fn from_rows(rows: &[[f64; NCOL]]) -> Dataset {
        let mut d = Dataset::with_capacity(rows.len());
        for r in rows {
            d.inputs.extend_from_slice(&r[..NIN]);
            d.targets.extend_from_slice(&r[NIN..]);
            d.episode.push(0);
        }
        d
    }

    /// Reads a SARCOS-layout file: `.mat` (MATLAB v5) or CSV (anything else).
    pub fn from_path(path: &Path) -> Result<Dataset, DataError> {
        let is_mat = path.extension().map(|e| e.eq_ignore_ascii_case("mat")).unwrap_or(false);
        if is_mat {
            Self::from_mat(path)
        } else {
            Self::from_csv(path)
        }
    }

    /// Reads a 28-column CSV without header. Row numbers in errors are 1-based lines.
    pub fn from_csv(path: &Path) -> Result<Dataset, DataError> {
        let file =
            std::fs::File::open(path).map_err(|e| DataError::Read { path: path.to_path_buf(), msg: e.to_string() })?;
        Self::from_csv_reader(std::io::BufReader::new(file), path)
    }

    /// Reads CSV text from `reader`; `path` names it in errors.
    pub fn from_csv_reader<R: std::io::Read>(reader: R, path: &Path) -> Result<Dataset, DataError> {
        let p = || path.to_path_buf();
        let mut rdr =
            csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(reader);
        let mut d = Dataset::default();
        let mut rec = csv::StringRecord::new();
        let mut row = 0usize;
        loop {
            match rdr.read_record(&mut rec) {
                Ok(false) => break,
                Ok(true) => {}
                Err(e) => {
                    return Err(DataError::Read { path: p(), msg: format!("row {}: {e}", row + 1) });
                }
            }
            row += 1;
            if rec.len() == 1 && rec[0].is_empty() {
                continue;
            }
            if rec.len() != NCOL {
                return Err(DataError::Columns { path: p(), row, expected: NCOL, got: rec.len() });
            }
            for (c, field) in rec.iter().enumerate() {
                let v: f64 = field.parse().map_err(|_| DataError::Value {
                    path: p(),
                    row,
                    col: c + 1,
                    msg: format!("expected a number, got '{field}'"),
                })?;
                if !v.is_finite() {
                    return Err(DataError::Value {
                        path: p(),
                        row,
                        col: c + 1,
                        msg: format!("value {v} is not finite"),
                    });
                }
                if c < NIN {
                    d.inputs.push(v);
                } else {
                    d.targets.push(v);
                }
            }
            d.episode.push(0);
        }
        if d.is_empty() {
            return Err(DataError::Empty { path: p() });
        }
        Ok(d)
    }

    /// Reads a MATLAB v5 file holding an n × 28 double matrix: the variable
    /// named like the file (`sarcos_inv`, `sarcos_inv_test`) or the only
    /// 28-column matrix in it.
    pub fn from_mat(path: &Path) -> Result<Dataset, DataError> {
        let bytes =
            std::fs::read(path).map_err(|e| DataError::Read { path: path.to_path_buf(), msg: e.to_string() })?;
        Self::from_mat_bytes(&bytes, path)
    }

    /// Parses MATLAB v5 bytes; `path` names them in errors (and gives the variable name).
    pub fn from_mat_bytes(bytes: &[u8], path: &Path) -> Result<Dataset, DataError> {
        let p = || path.to_path_buf();
        if bytes.is_empty() {
            return Err(DataError::Empty { path: p() });
        }
        if bytes.len() < 128 || !bytes.starts_with(b"MATLAB 5.0 MAT-file") {
            return Err(DataError::Mat { path: p(), msg: "no MATLAB 5.0 header (expected a v5 MAT-file)".into() });
        }
        // matfile's parser works on untrusted input with nom; guard against a
        // panic on corrupt files all the same.
        let parsed = std::panic::catch_unwind(|| matfile::MatFile::parse(bytes));
        let mat = match parsed {
            Ok(Ok(m)) => m,
            Ok(Err(e)) => return Err(DataError::Mat { path: p(), msg: format!("{e} (truncated or corrupt?)") }),
            Err(_) => return Err(DataError::Mat { path: p(), msg: "the file is corrupt".into() }),
        };
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let arrays = mat.arrays();
        let candidates: Vec<&matfile::Array> =
            arrays.iter().filter(|a| a.size().len() == 2 && a.size()[1] == NCOL).collect();
        let arr = arrays
            .iter()
            .find(|a| a.name() == stem)
            .or(if candidates.len() == 1 { Some(candidates[0]) } else { None })
            .ok_or_else(|| {
                let names: Vec<String> = arrays.iter().map(|a| format!("{} {:?}", a.name(), a.size())).collect();
                DataError::Mat {
                    path: p(),
                    msg: format!(
                        "no variable named '{stem}' and not exactly one n × {NCOL} matrix (found: {})",
                        if names.is_empty() { "none".to_string() } else { names.join(", ") }
                    ),
                }
            })?;
        let size = arr.size();
        if size.len() != 2 || size[1] != NCOL {
            return Err(DataError::Mat {
                path: p(),
                msg: format!("variable '{}' has size {:?}, expected n × {NCOL}", arr.name(), size),
            });
        }
        let n = size[0];
        let real = match arr.data() {
            matfile::NumericData::Double { real, imag: None } => real,
            _ => {
                return Err(DataError::Mat {
                    path: p(),
                    msg: format!("variable '{}' is not a real double matrix", arr.name()),
                })
            }
        };
        if real.len() != n * NCOL {
            return Err(DataError::Mat {
                path: p(),
                msg: format!("variable '{}' holds {} values, expected {}", arr.name(), real.len(), n * NCOL),
            });
        }
        if n == 0 {
            return Err(DataError::Empty { path: p() });
        }
        let mut d = Dataset::with_capacity(n);
        for r in 0..n {
            for c in 0..NCOL {
                // MATLAB stores column-major: element (r, c) is real[c * n + r].
                let v = real[c * n + r];
                if !v.is_finite() {
                    return Err(DataError::Value {
                        path: p(),
                        row: r + 1,
                        col: c + 1,
                        msg: format!("value {v} is not finite"),
                    });
                }
                if c < NIN {
                    d.inputs.push(v);
                } else {
                    d.targets.push(v);
                }
            }
            d.episode.push(0);
        }
        Ok(d)
    }

    /// Writes the 28-column CSV atomically (temporary file, then rename).
    pub fn write_csv(&self, path: &Path) -> Result<(), DataError> {
        let mut buf = Vec::with_capacity(self.len() * NCOL * 12);
        let mut line = String::with_capacity(NCOL * 24);
        for i in 0..self.len() {
            line.clear();
            for c in 0..NCOL {
                if c > 0 {
                    line.push(',');
                }
                use std::fmt::Write as _;
                let _ = write!(line, "{}", self.column_value(i, c));
            }
            line.push('\n');
            buf.extend_from_slice(line.as_bytes());
        }
        write_atomic(path, &buf).map_err(|msg| DataError::Write { path: path.to_path_buf(), msg })
    }
}

/// Writes `bytes` to a temporary file beside `path` and renames it into place.
/// Fails (leaving nothing behind) if the directory is missing or unwritable.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let mut tmp = temp_beside(path)?;
    tmp.write_all(bytes).map_err(|e| e.to_string())?;
    tmp.as_file().sync_all().map_err(|e| e.to_string())?;
    tmp.persist(path).map_err(|e| e.error.to_string())?;
    Ok(())
}

/// A temporary file in `path`'s directory (checks early that it is writable).
pub fn temp_beside(path: &Path) -> Result<tempfile::NamedTempFile, String> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(format!("directory {} does not exist", dir.display()));
    }
    // 0o666 restricted by the user's umask, like any other tool's output (tempfile's default is 0o600)
    tempfile::Builder::new()
        .prefix(".harness-")
        .suffix(".tmp")
        .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666))
        .tempfile_in(dir)
        .map_err(|e| format!("cannot write in {}: {e}", dir.display()))
}

/// Environment variable naming a SARCOS file or a directory holding one.
pub const SARCOS_ENV: &str = "HARNESS_SARCOS";

/// Whether `path` is the SARCOS test file (`sarcos_inv_test.mat` or `.csv`),
/// the one file a model trained on the SARCOS training file has not seen.
pub fn is_sarcos_test_file(path: &Path) -> bool {
    path.file_stem().is_some_and(|s| s == "sarcos_inv_test")
}

/// File names looked for inside a SARCOS directory, in order of preference.
pub const SARCOS_FILES: [&str; 4] = ["sarcos_inv.mat", "sarcos_inv_test.mat", "sarcos_inv.csv", "sarcos_inv_test.csv"];

/// How to get the SARCOS data, for error messages.
pub const SARCOS_HOWTO: &str = "pass --sarcos PATH, set [sarcos] path in the scenario, or set HARNESS_SARCOS to a SARCOS .mat/.csv file or a directory holding sarcos_inv.mat or sarcos_inv_test.mat (the GPML inverse-dynamics data)";

/// `[sarcos]`: where the real SARCOS data is.
#[derive(Clone, Debug, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SarcosSection {
    /// A SARCOS `.mat`/`.csv` file or a directory holding one, relative to the
    /// scenario file. When absent, `--sarcos` or `HARNESS_SARCOS` is used.
    pub path: Option<PathBuf>,
    /// Fail (exit 2) instead of skipping the SARCOS scores when the data is not found.
    pub required: bool,
}

/// Finds the SARCOS file: an explicit path (flag), else the scenario's
/// `[sarcos] path`, else `HARNESS_SARCOS`. A directory is searched for
/// [`SARCOS_FILES`]. `Ok(None)` when nothing is configured.
pub fn locate_sarcos(flag: Option<&Path>, scenario: Option<&Path>) -> Result<Option<PathBuf>, DataError> {
    let env = std::env::var_os(SARCOS_ENV).map(PathBuf::from);
    let Some(p) = flag.map(Path::to_path_buf).or(scenario.map(Path::to_path_buf)).or(env) else {
        return Ok(None);
    };
    if p.is_dir() {
        for f in SARCOS_FILES {
            let c = p.join(f);
            if c.is_file() {
                return Ok(Some(c));
            }
        }
        return Err(DataError::Read { path: p, msg: format!("directory holds none of {}", SARCOS_FILES.join(", ")) });
    }
    if !p.is_file() {
        return Err(DataError::Read { path: p, msg: format!("no such file ({SARCOS_HOWTO})") });
    }
    Ok(Some(p))
}

/// Independent random streams derived from the scenario seed.
pub mod stream {
    pub const EXCITATION: u64 = 1;
    pub const NOISE: u64 = 2;
    pub const FIGURE8: u64 = 3;
    pub const POINT_TO_POINT: u64 = 4;
    pub const EPISODE_SPLIT: u64 = 5;
    pub const DRAWN_REFERENCES: u64 = 6;
    pub const SHIFTED_REFERENCES: u64 = 7;
    /// The block-bootstrap resamples of `harness calibrate --fit`.
    pub const PLANT_FIT: u64 = 8;
}

/// A seeded RNG for one purpose: the same seed and stream give the same numbers.
pub fn rng_for(seed: u64, stream: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng as _;
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// The rows of `ds` realigned for a feedforward that reads the reference
/// `shift_s` ahead: row i keeps its command u(t_i) and takes the state
/// (q, qd, qdd) at t_i + shift_s, linearly interpolated between the episode's
/// rows (every `dt` s). Rows whose shifted time falls after their episode's
/// last row are dropped; episode numbers stay. `shift_s = 0` is a copy.
pub fn align(ds: &Dataset, shift_s: f64, dt: f64) -> Dataset {
    if shift_s <= 0.0 {
        return ds.clone();
    }
    let mut out = Dataset::with_capacity(ds.len());
    out.inputs = align_columns(&ds.inputs, NIN, &ds.episode, shift_s, dt);
    let history = ds.has_history();
    for (i, ..) in aligned_rows(&ds.episode, shift_s, dt) {
        out.targets.extend_from_slice(ds.target(i));
        out.episode.push(ds.episode[i]);
        // the history stays at the command's time
        if history {
            out.history.extend_from_slice(&ds.history[i * HIST..(i + 1) * HIST]);
        }
    }
    out
}

/// Any n × `width` table of the rows of `episode` realigned as [`align`]
/// realigns the inputs: row i takes the values at t_i + shift_s.
pub fn align_columns(values: &[f64], width: usize, episode: &[u32], shift_s: f64, dt: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(values.len());
    for (_, a, b, frac) in aligned_rows(episode, shift_s, dt) {
        let (xa, xb) = (&values[a * width..(a + 1) * width], &values[b * width..(b + 1) * width]);
        out.extend(xa.iter().zip(xb).map(|(va, vb)| va + frac * (vb - va)));
    }
    out
}

/// The time of each row [`align`] keeps (its command's), since its episode's first row, s.
pub fn aligned_times(episode: &[u32], shift_s: f64, dt: f64) -> Vec<f64> {
    let mut start = 0;
    let mut out = Vec::with_capacity(episode.len());
    for (i, ..) in aligned_rows(episode, shift_s, dt) {
        while episode[start] != episode[i] {
            start += 1;
        }
        out.push((i - start) as f64 * dt);
    }
    out
}

/// The rows [`align`] keeps: (row, the two rows its shifted time falls
/// between, the fraction of the way from the first).
fn aligned_rows(episode: &[u32], shift_s: f64, dt: f64) -> impl Iterator<Item = (usize, usize, usize, f64)> + '_ {
    let shift_s = shift_s.max(0.0);
    let whole = (shift_s / dt).floor() as usize;
    let frac = shift_s / dt - whole as f64;
    let n = episode.len();
    (0..n).filter_map(move |i| {
        let (a, b) = (i + whole, i + whole + usize::from(frac > 1e-9));
        (b < n && episode[b] == episode[i]).then_some((i, a, b, frac))
    })
}
