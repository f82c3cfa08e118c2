//! Rerun recordings (`.rrd`). All entity paths are built here.
//!
//! Layout (stable; `sim_time` is a duration timeline in seconds, `sample` a
//! sequence over held-out rows):
//!
//! | entity | what |
//! | --- | --- |
//! | `world/reference/ee_path` | desired end-effector path (static line strip) |
//! | `world/<controller>/<link 1>/<link 2>/…` | the arm as a transform hierarchy: each link's pose relative to its parent over `sim_time` (Transform3D, every 10th tick), its URDF geometry (static) in `geometry_<k>` below it |
//! | `world/<controller>/ee_trail` | actual end-effector path (static line strip) |
//! | `plots/<controller>/{q_des,q,error,u_ff,u_fb,u}` | 7 series each (instance j = joint j+1, named after the URDF joints) over `sim_time`, every tick (rad, N m) |
//! | `offline/<sim or sarcos>/<model>/{true,predicted}` | 7 torque series of the held-out rows over `sample` (N m) |
//! | `data/{q,qd,qdd,tau}` | a generated dataset (`harness generate --rrd`), 7 series over `sample` |
//! | `docs/scenario`, `docs/report` | the scenario text and the report (TextDocument) |
//! | `events` | threshold results and divergences (TextLog) |
//!
//! `harness run` records the first seed's rollouts on the first evaluation
//! reference (the offline series of the first seed too); the other references
//! and seeds are in `report.json`.
//!
//! Bulk series go out with `send_columns`. The file is complete when the
//! [`Recorder`] is dropped (or [`Recorder::finish`] is called), which every
//! exit path does.

use std::path::{Path, PathBuf};

use rerun::{RecordingStream, TimeColumn};

use crate::control::reference::Sampled;
use crate::control::Rollout;
use crate::sim::arm::{SerialArm, Shape, NJ};

/// The exact rerun crate version the recordings are written with (they are version-bound).
pub const RERUN_VERSION: &str = "0.36.3";
/// The time line of simulated time, s.
pub const SIM_TIME: &str = "sim_time";
/// The sequence of held-out rows.
pub const SAMPLE: &str = "sample";

pub const REFERENCE_PATH: &str = "world/reference/ee_path";
pub const DOC_SCENARIO: &str = "docs/scenario";
pub const DOC_REPORT: &str = "docs/report";
pub const EVENTS: &str = "events";
/// The per-joint signals of a rollout, in the order they are logged.
pub const SIGNALS: [&str; 6] = ["q_des", "q", "error", "u_ff", "u_fb", "u"];

/// Link `i` of `arm` under `controller`: the chain of link names, so the
/// entity tree is the kinematic tree (each transform relative to its parent link).
pub fn link_path(controller: &str, arm: &SerialArm, i: usize) -> String {
    let chain: Vec<&str> = arm.links[..=i].iter().map(|l| l.name.as_str()).collect();
    format!("world/{controller}/{}", chain.join("/"))
}
pub fn trail_path(controller: &str) -> String {
    format!("world/{controller}/ee_trail")
}
pub fn series_path(controller: &str, signal: &str) -> String {
    format!("plots/{controller}/{signal}")
}
pub fn offline_path(source: &str, model: &str, which: &str) -> String {
    format!("offline/{source}/{model}/{which}")
}
/// Link poses are logged every this many ticks (the series every tick).
pub const POSE_DECIMATION: usize = 10;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot write the recording: {msg}: {path}")]
    Open { path: PathBuf, msg: String },
    #[error("recording: {msg}: {path}")]
    Log { path: PathBuf, msg: String },
}

/// An open recording.
pub struct Recorder {
    rec: RecordingStream,
    path: PathBuf,
}

impl Recorder {
    /// Opens `path` for writing; fails at once if the directory is missing or unwritable.
    pub fn create(path: &Path) -> Result<Recorder, RecordError> {
        let open = |msg: String| RecordError::Open { path: path.to_path_buf(), msg };
        if path.is_dir() {
            return Err(open("is a directory".into()));
        }
        drop(crate::data::temp_beside(path).map_err(open)?);
        let rec = rerun::RecordingStreamBuilder::new("harness").save(path).map_err(|e| open(e.to_string()))?;
        Ok(Recorder { rec, path: path.to_path_buf() })
    }

    fn err(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::Log { path: self.path.clone(), msg: e.to_string() }
    }

    /// Flushes and closes the file (also done on drop).
    pub fn finish(self) -> Result<(), RecordError> {
        self.rec.flush_blocking().map_err(|e| self.err(e))?;
        Ok(())
    }

    pub fn text(&self, entity: &str, text: &str, markdown: bool) -> Result<(), RecordError> {
        let doc = if markdown { rerun::TextDocument::from_markdown(text) } else { rerun::TextDocument::new(text) };
        self.rec.log_static(entity, &doc).map_err(|e| self.err(e))
    }

    pub fn event(&self, level: &str, msg: &str) -> Result<(), RecordError> {
        self.rec.log_static(EVENTS, &rerun::TextLog::new(msg).with_level(level)).map_err(|e| self.err(e))
    }

    /// The desired end-effector path.
    pub fn reference(&self, r: &Sampled) -> Result<(), RecordError> {
        let strip: Vec<[f32; 3]> = r.ee.iter().map(|p| p.map(|v| v as f32)).collect();
        self.rec
            .log_static(
                REFERENCE_PATH,
                &rerun::LineStrips3D::new([strip]).with_colors([rerun::Color::from_rgb(255, 255, 255)]),
            )
            .map_err(|e| self.err(e))
    }

    /// One rollout: link geometry and poses, end-effector trail, per-joint series.
    pub fn rollout(&self, arm: &SerialArm, ro: &Rollout, r: &Sampled) -> Result<(), RecordError> {
        let n = ro.len();
        let times: Vec<f64> = (0..n).map(|k| k as f64 * ro.dt).collect();
        let pose_ticks: Vec<usize> = (0..n).step_by(POSE_DECIMATION).collect();
        let pose_times: Vec<f64> = pose_ticks.iter().map(|&k| times[k]).collect();
        let c = &ro.controller;
        // pose of link i relative to link i−1 (the base is the world frame)
        let relative = |k: usize, i: usize| -> ([f32; 3], rerun::Quaternion) {
            let world = |(p, q): ([f64; 3], [f64; 4])| {
                (
                    nalgebra::Vector3::from(p),
                    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])),
                )
            };
            let (pc, qc) = world(ro.links[k][i]);
            let (pr, qr) = if i == 0 {
                (pc, qc)
            } else {
                let (pp, qp) = world(ro.links[k][i - 1]);
                (qp.inverse() * (pc - pp), qp.inverse() * qc)
            };
            (
                [pr.x as f32, pr.y as f32, pr.z as f32],
                rerun::Quaternion::from_xyzw([qr.i as f32, qr.j as f32, qr.k as f32, qr.w as f32]),
            )
        };
        for (i, link) in arm.links.iter().enumerate() {
            let path = link_path(c, arm, i);
            self.link_geometry(&path, link)?;
            let (tr, rot): (Vec<[f32; 3]>, Vec<rerun::Quaternion>) = pose_ticks.iter().map(|&k| relative(k, i)).unzip();
            let tr = rerun::Transform3D::default().with_many_translation(tr).with_many_quaternion(rot);
            self.rec
                .send_columns(
                    path.as_str(),
                    [TimeColumn::new_duration_secs(SIM_TIME, pose_times.iter().copied())],
                    tr.columns_of_unit_batches().map_err(|e| self.err(e))?,
                )
                .map_err(|e| self.err(e))?;
        }
        let trail: Vec<[f32; 3]> = ro.ee.iter().map(|p| p.map(|v| v as f32)).collect();
        self.rec.log_static(trail_path(c).as_str(), &rerun::LineStrips3D::new([trail])).map_err(|e| self.err(e))?;
        let flat = |f: &dyn Fn(usize, usize) -> f64| -> Vec<f64> {
            (0..n).flat_map(|k| (0..NJ).map(move |j| (k, j))).map(|(k, j)| f(k, j)).collect()
        };
        let series: [Vec<f64>; 6] = [
            flat(&|k, j| r.q[k][j]),
            flat(&|k, j| ro.q[k][j]),
            flat(&|k, j| r.q[k][j] - ro.q[k][j]),
            flat(&|k, j| ro.u_ff[k][j]),
            flat(&|k, j| ro.u_fb[k][j]),
            flat(&|k, j| ro.u[k][j]),
        ];
        for (sig, vals) in SIGNALS.iter().zip(series) {
            self.joint_series(
                &arm.joint_names(),
                &series_path(c, sig),
                TimeColumn::new_duration_secs(SIM_TIME, times.iter().copied()),
                vals,
                n,
            )?;
        }
        if let Some((at, msg)) = &ro.diverged {
            self.event("ERROR", &format!("{c} diverged at t = {at:.3} s: {msg}"))?;
        }
        Ok(())
    }

    /// `rows` rows of 7 values (one per joint), named after the joints.
    fn joint_series(
        &self,
        names: &[&str],
        path: &str,
        time: TimeColumn,
        vals: Vec<f64>,
        rows: usize,
    ) -> Result<(), RecordError> {
        self.rec
            .log_static(path, &rerun::SeriesLines::new().with_names(names.iter().map(|n| n.to_string())))
            .map_err(|e| self.err(e))?;
        let cols = rerun::Scalars::new(vals).columns(std::iter::repeat_n(NJ, rows)).map_err(|e| self.err(e))?;
        self.rec.send_columns(path, [time], cols).map_err(|e| self.err(e))
    }

    /// A dataset as four 7-joint series `data/{q,qd,qdd,tau}` over `sample`.
    pub fn dataset(&self, arm: &SerialArm, ds: &crate::data::Dataset) -> Result<(), RecordError> {
        let n = ds.len();
        for (k, name) in ["q", "qd", "qdd", "tau"].iter().enumerate() {
            let vals: Vec<f64> = (0..n).flat_map(|i| (0..NJ).map(move |j| ds.column_value(i, k * NJ + j))).collect();
            self.joint_series(
                &arm.joint_names(),
                &format!("data/{name}"),
                TimeColumn::new_sequence(SAMPLE, 0..n as i64),
                vals,
                n,
            )?;
        }
        Ok(())
    }

    /// Predicted against true torques of held-out rows (n × 7 each).
    pub fn offline(
        &self,
        source: &str,
        model: &str,
        joints: &[&str],
        truth: &[f64],
        pred: &[f64],
    ) -> Result<(), RecordError> {
        let n = truth.len() / NJ;
        for (which, v) in [("true", truth), ("predicted", pred)] {
            self.joint_series(
                joints,
                &offline_path(source, model, which),
                TimeColumn::new_sequence(SAMPLE, 0..n as i64),
                v.to_vec(),
                n,
            )?;
        }
        Ok(())
    }

    fn link_geometry(&self, path: &str, link: &crate::sim::arm::LinkSpec) -> Result<(), RecordError> {
        let grey = rerun::Color::from_rgb(180, 180, 190);
        for (k, v) in link.visuals.iter().enumerate() {
            let q = v.origin.quat_wxyz();
            let rot = rerun::Quaternion::from_xyzw([q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32]);
            let p = v.origin.xyz.map(|x| x as f32);
            let sub = format!("{path}/geometry_{k}");
            let res = match &v.shape {
                Shape::Cylinder { radius, length } | Shape::Capsule { radius, length } => {
                    // capsules start at their origin along +z; URDF cylinders are centred
                    let r =
                        nalgebra::UnitQuaternion::from_euler_angles(v.origin.rpy[0], v.origin.rpy[1], v.origin.rpy[2]);
                    let start =
                        nalgebra::Vector3::from(v.origin.xyz) + r * nalgebra::Vector3::new(0.0, 0.0, -length / 2.0);
                    self.rec.log_static(
                        sub.as_str(),
                        &rerun::Capsules3D::from_lengths_and_radii([*length as f32], [*radius as f32])
                            .with_translations([[start.x as f32, start.y as f32, start.z as f32]])
                            .with_quaternions([rot])
                            .with_colors([grey]),
                    )
                }
                Shape::Box { size } => self.rec.log_static(
                    sub.as_str(),
                    &rerun::Boxes3D::from_half_sizes([size.map(|s| s as f32 / 2.0)])
                        .with_centers([p])
                        .with_quaternions([rot])
                        .with_colors([grey]),
                ),
                Shape::Sphere { radius } => self.rec.log_static(
                    sub.as_str(),
                    &rerun::Ellipsoids3D::from_radii([*radius as f32]).with_centers([p]).with_colors([grey]),
                ),
            };
            res.map_err(|e| self.err(e))?;
        }
        Ok(())
    }
}
