//! Robot logs: what a user's arm recorded, in the CSV layout docs/logs.md
//! states. A header row names the columns: `t` [s]; `q1`…`q7` [rad];
//! `qd1`…`qd7` [rad/s]; optionally `qdd1`…`qdd7` [rad/s²], the command
//! `u1`…`u7` [N m], the measured joint torque `tau1`…`tau7` [N m] and
//! `segment` (rows of one continuous recording share it; default: one).
//! Time increases strictly from row to row. `harness generate --log` writes
//! every column from the simulated arm.
//!
//! A log that cannot be used is an error naming the file, and the row and
//! column where there is one: a missing or unknown column, a joint count
//! other than the robot's, a cell that is not a finite number, time that
//! does not increase, too few rows.

use std::path::{Path, PathBuf};

use crate::sim::arm::NJ;

/// Fewest rows a log may have.
pub const MIN_ROWS: usize = 50;

/// Errors reading a log; the file comes last in each message.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("cannot read the log: {msg}: {path}")]
    Read { path: PathBuf, msg: String },
    #[error("log header: {msg}: {path}")]
    Header { path: PathBuf, msg: String },
    #[error("log row {row}, column `{column}`: {msg}: {path}")]
    Cell { path: PathBuf, row: usize, column: String, msg: String },
    #[error("log: {msg}: {path}")]
    Log { path: PathBuf, msg: String },
    #[error("cannot write the log: {msg}: {path}")]
    Write { path: PathBuf, msg: String },
}

/// One log, per row: time, and each group of 7 columns it has.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Log {
    pub t: Vec<f64>,
    pub q: Vec<[f64; NJ]>,
    pub qd: Vec<[f64; NJ]>,
    pub qdd: Option<Vec<[f64; NJ]>>,
    pub u: Option<Vec<[f64; NJ]>>,
    pub tau: Option<Vec<[f64; NJ]>>,
    pub segment: Vec<u32>,
}

/// Whether `path` is a SARCOS-layout file (a `.mat`, or a CSV whose first
/// cell is a number: 28 columns without a header) rather than a log.
pub fn is_sarcos_layout(path: &Path) -> bool {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mat")) {
        return true;
    }
    let Ok(text) = std::fs::read_to_string(path) else { return false };
    text.lines().next().and_then(|l| l.split(',').next()).is_some_and(|c| c.trim().parse::<f64>().is_ok())
}

/// The per-joint column groups, in the order the log writes them.
const GROUPS: [&str; 5] = ["q", "qd", "qdd", "u", "tau"];

impl Log {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// A data set of (q, qd, qdd, joint torque) rows as a log: its rows taken
    /// as consecutive samples `dt` apart, a segment per episode; no command.
    pub fn from_dataset(ds: &super::Dataset, dt: f64) -> Log {
        let row = |i: usize, off: usize| -> [f64; NJ] { std::array::from_fn(|j| ds.input(i)[off + j]) };
        Log {
            t: (0..ds.len()).map(|i| i as f64 * dt).collect(),
            q: (0..ds.len()).map(|i| row(i, 0)).collect(),
            qd: (0..ds.len()).map(|i| row(i, NJ)).collect(),
            qdd: Some((0..ds.len()).map(|i| row(i, 2 * NJ)).collect()),
            u: None,
            tau: Some((0..ds.len()).map(|i| std::array::from_fn(|j| ds.target(i)[j])).collect()),
            segment: ds.episode.clone(),
        }
    }

    /// The time between rows that a data set's positions and velocities imply
    /// (for rows without time, like the SARCOS files): per joint the median of
    /// Δq / mean(qd) over consecutive rows where the joint moves (|qd| ≥
    /// 0.1 rad/s at both), then the median over joints. None when too few
    /// rows move.
    pub fn implied_period(ds: &super::Dataset) -> Option<f64> {
        let mut per_joint: Vec<f64> = (0..NJ)
            .filter_map(|j| {
                let mut r: Vec<f64> = (1..ds.len())
                    .filter_map(|i| {
                        let (a, b) = (ds.input(i - 1), ds.input(i));
                        let v = 0.5 * (a[NJ + j] + b[NJ + j]);
                        let moving = a[NJ + j].abs() >= 0.1
                            && b[NJ + j].abs() >= 0.1
                            && a[NJ + j].signum() == b[NJ + j].signum();
                        moving.then(|| (b[j] - a[j]) / v)
                    })
                    .collect();
                (r.len() >= 20).then(|| median(&mut r))
            })
            .collect();
        (!per_joint.is_empty()).then(|| median(&mut per_joint)).filter(|p| *p > 0.0 && p.is_finite())
    }

    /// The header [`Log::write`] writes.
    fn header(&self) -> Vec<String> {
        let mut h = vec!["t".to_string()];
        for g in GROUPS {
            if self.group(g).is_some() {
                h.extend((1..=NJ).map(|j| format!("{g}{j}")));
            }
        }
        h.push("segment".into());
        h
    }

    fn group(&self, g: &str) -> Option<&Vec<[f64; NJ]>> {
        match g {
            "q" => Some(&self.q),
            "qd" => Some(&self.qd),
            "qdd" => self.qdd.as_ref(),
            "u" => self.u.as_ref(),
            _ => self.tau.as_ref(),
        }
    }

    /// Writes the log (every column it has) to `path`, atomically.
    pub fn write(&self, path: &Path) -> Result<(), LogError> {
        use std::fmt::Write as _;
        let mut out = self.header().join(",");
        out.push('\n');
        for i in 0..self.len() {
            let _ = write!(out, "{}", self.t[i]);
            for g in GROUPS {
                if let Some(v) = self.group(g) {
                    for x in v[i] {
                        let _ = write!(out, ",{x}");
                    }
                }
            }
            let _ = writeln!(out, ",{}", self.segment[i]);
        }
        super::write_atomic(path, out.as_bytes()).map_err(|msg| LogError::Write { path: path.to_path_buf(), msg })
    }

    /// Reads and checks a log for a robot of [`NJ`] joints.
    pub fn read(path: &Path) -> Result<Log, LogError> {
        let file = std::fs::File::open(path).map_err(|e| LogError::Read { path: path.into(), msg: e.to_string() })?;
        let mut rd = csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).from_reader(file);
        let header: Vec<String> = rd
            .headers()
            .map_err(|e| LogError::Header { path: path.into(), msg: e.to_string() })?
            .iter()
            .map(str::to_string)
            .collect();
        let cols = Columns::of(&header).map_err(|msg| LogError::Header { path: path.into(), msg })?;
        let mut log = Log {
            qdd: cols.has("qdd").then(Vec::new),
            u: cols.has("u").then(Vec::new),
            tau: cols.has("tau").then(Vec::new),
            ..Log::default()
        };
        for (i, rec) in rd.records().enumerate() {
            // the header is line 1: data row i is line i + 2
            let row = i + 2;
            let rec = rec.map_err(|e| LogError::Log { path: path.into(), msg: format!("line {row}: {e}") })?;
            let cell = |name: &str| -> Result<f64, LogError> {
                let err = |msg: String| LogError::Cell { path: path.into(), row, column: name.into(), msg };
                let s = rec.get(cols.index(name)).ok_or_else(|| err("missing".into()))?;
                let v: f64 = s.parse().map_err(|_| err(format!("expected a number, got '{s}'")))?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(err(format!("expected a finite number, got {s}")))
                }
            };
            let t = cell("t")?;
            if let Some(&prev) = log.t.last() {
                if t <= prev {
                    let msg = format!("time must increase from row to row, got {t} after {prev}");
                    return Err(LogError::Cell { path: path.into(), row, column: "t".into(), msg });
                }
            }
            log.t.push(t);
            let seg = if cols.has("segment") { cell("segment")? } else { 0.0 };
            if seg < 0.0 || seg.fract() != 0.0 || seg > u32::MAX as f64 {
                let msg = format!("expected a whole number ≥ 0, got {seg}");
                return Err(LogError::Cell { path: path.into(), row, column: "segment".into(), msg });
            }
            log.segment.push(seg as u32);
            for g in GROUPS {
                if !cols.has(g) {
                    continue;
                }
                let mut v = [0.0; NJ];
                for (j, x) in v.iter_mut().enumerate() {
                    *x = cell(&format!("{g}{}", j + 1))?;
                }
                match g {
                    "q" => log.q.push(v),
                    "qd" => log.qd.push(v),
                    "qdd" => log.qdd.as_mut().expect("has qdd").push(v),
                    "u" => log.u.as_mut().expect("has u").push(v),
                    _ => log.tau.as_mut().expect("has tau").push(v),
                }
            }
        }
        if log.len() < MIN_ROWS {
            let msg = format!("{} rows; at least {MIN_ROWS} are needed to identify anything", log.len());
            return Err(LogError::Log { path: path.into(), msg });
        }
        Ok(log)
    }
}

/// Where each named column of a header is.
struct Columns(Vec<String>);

impl Columns {
    /// Checks a header: `t`, `q1`…`q7`, `qd1`…`qd7` present; every group
    /// given whole; no unknown or repeated name.
    fn of(header: &[String]) -> Result<Columns, String> {
        let mut seen: Vec<String> = Vec::new();
        for (i, h) in header.iter().enumerate() {
            if h.is_empty() {
                return Err(format!("column {} has no name", i + 1));
            }
            if seen.contains(h) {
                return Err(format!("column `{h}` appears twice"));
            }
            let joint = GROUPS.iter().find_map(|g| h.strip_prefix(g).and_then(|n| n.parse::<usize>().ok()));
            let known = h == "t" || h == "segment" || joint.is_some_and(|j| (1..=NJ).contains(&j));
            if !known {
                let why = match joint {
                    Some(j) => format!("joint {j}: the robot has {NJ} joints (columns 1 to {NJ})"),
                    None => format!("expected t, segment, or q, qd, qdd, u, tau followed by a joint 1 to {NJ}"),
                };
                return Err(format!("unknown column `{h}`: {why}"));
            }
            seen.push(h.clone());
        }
        let c = Columns(seen);
        if !c.0.iter().any(|h| h == "t") {
            return Err("no `t` column (time, s)".into());
        }
        for g in GROUPS {
            let present: Vec<usize> = (1..=NJ).filter(|j| c.0.contains(&format!("{g}{j}"))).collect();
            let required = g == "q" || g == "qd";
            if present.len() == NJ || (present.is_empty() && !required) {
                continue;
            }
            let missing: Vec<String> = (1..=NJ).filter(|j| !present.contains(j)).map(|j| format!("{g}{j}")).collect();
            return Err(format!("missing column(s) {} (a group is given for all {NJ} joints)", missing.join(", ")));
        }
        Ok(c)
    }

    fn index(&self, name: &str) -> usize {
        self.0.iter().position(|h| h == name).unwrap_or(usize::MAX)
    }

    fn has(&self, group: &str) -> bool {
        self.0.iter().any(|h| h == group || h == &format!("{group}1"))
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_period_rows_imply_is_their_time_step() {
        let mut ds = crate::data::Dataset::with_capacity(500);
        for i in 0..500 {
            let t = i as f64 * 0.1;
            let q: [f64; NJ] = std::array::from_fn(|j| (0.5 + 0.1 * j as f64) * (0.9 * t + j as f64).sin());
            let qd: [f64; NJ] = std::array::from_fn(|j| 0.9 * (0.5 + 0.1 * j as f64) * (0.9 * t + j as f64).cos());
            ds.push(&q, &qd, &[0.0; NJ], &[0.0; NJ], 0);
        }
        let p = Log::implied_period(&ds).unwrap();
        assert!((p - 0.1).abs() < 0.003, "{p}");
    }

    fn header(extra: &[&str]) -> Vec<String> {
        let mut h = vec!["t".to_string()];
        for g in ["q", "qd"] {
            h.extend((1..=NJ).map(|j| format!("{g}{j}")));
        }
        h.extend(extra.iter().map(|s| s.to_string()));
        h
    }

    #[test]
    fn a_header_names_what_is_wrong() {
        assert!(Columns::of(&header(&[])).is_ok());
        let e = Columns::of(&header(&["q8"])).err().unwrap();
        assert!(e.contains("`q8`") && e.contains("7 joints"), "{e}");
        let e = Columns::of(&header(&["tau1", "tau2"])).err().unwrap();
        assert!(e.contains("tau3") && e.contains("tau7"), "{e}");
        let e = Columns::of(&header(&["torque1"])).err().unwrap();
        assert!(e.contains("unknown column `torque1`"), "{e}");
        let e = Columns::of(&header(&["t"])).err().unwrap();
        assert!(e.contains("twice"), "{e}");
        let mut h = header(&[]);
        h.retain(|c| c != "qd4");
        let e = Columns::of(&h).err().unwrap();
        assert!(e.contains("qd4"), "{e}");
    }
}
