//! Rerun recordings (`.rrd`). All entity paths are built here, and the
//! default blueprint (the viewer's layout) in [`blueprint`].
//!
//! Layout (stable; `sim_time` is a duration timeline in seconds, `sample` a
//! sequence over held-out rows; colours from `assets/colors.toml`, one per
//! controller, the same as in the PNG plots):
//!
//! | entity | what |
//! | --- | --- |
//! | `world/reference/ee_path` | desired end-effector path (static line strip, dark) |
//! | `world/<controller>/<link 1>/<link 2>/…` | the arm as a transform hierarchy: each link's pose relative to its parent over `sim_time` (Transform3D, every 10th tick), its URDF geometry (static, the controller's colour) in `geometry_<k>` below it |
//! | `world/<controller>/ee_trail` | actual end-effector path (static line strip, the controller's colour) |
//! | `world/<controller>/ee` | the current end-effector position (a point over `sim_time`, every 10th tick) |
//! | `plots/reference/q_des` | desired joint angles, 7 series (instance j = joint j+1, named after the URDF joints) over `sim_time`, every 2nd tick (rad) |
//! | `plots/<controller>/{q,u_ff,u_fb,u}` | 7 series each over `sim_time`, every 2nd tick (rad, N m) |
//! | `tracking/<joint>/<controller>` | tracking error q_des − q of one joint, named and coloured after the controller, every 2nd tick (rad) |
//! | `tracking/ee_mm/<controller>` | end-effector error \|x_des − x\| (mm) |
//! | `feedforward/<joint>/<controller>` | the feedforward torque of one joint (N m) |
//! | `offline/<sim or sarcos>/<model>/{true,predicted}` | 7 torque series of the held-out rows over `sample` (N m) |
//! | `offline_scatter/<sim or sarcos>/<model>` | predicted against true torque of the held-out rows, each joint divided by its true standard deviation (static 2-D points, y up, coloured per joint; at most 2,000 rows, evenly spaced), with axes, the diagonal and a joint legend below it |
//! | `data/{q,qd,qdd,tau}` | a generated dataset (`harness generate --rrd`), 7 series over `sample` |
//! | `docs/scenario`, `docs/report` | the scenario text and the report (TextDocument) |
//! | `practice/<model>/run_<k>/<reference>/ee_trail` | the end-effector path of practice run k (static, first seed; later runs darker) |
//! | `practice/<model>/{practised,held_out}` | the learning curve: RMSE (rad, mean over seeds) over the `practice_run` sequence (0 = before practice) |
//! | `docs/practice` | the learning-curve table (TextDocument) |
//! | `events` | threshold results (at the end of the recorded reference) and divergences (when they happen), a TextLog over `sim_time` |
//!
//! `harness run` records the first seed's rollouts on the first evaluation
//! reference (the offline series of the first seed too); the other references
//! and seeds are in `report.json`.
//!
//! Bulk series go out with `send_columns`. The file is complete when the
//! [`Recorder`] is dropped (or [`Recorder::finish`] is called), which every
//! exit path does.

use std::path::{Path, PathBuf};

use crate::report::rr::{self, log::TimeColumn, RecordingStream};

use crate::control::Rollout;
use crate::data::motion::Sampled;
use crate::sim::arm::{SerialArm, Shape, NJ};

pub use crate::report::entities::*;

fn color(c: crate::report::style::Rgb) -> rr::Color {
    rr::Color::from_rgb(c[0], c[1], c[2])
}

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
        let rec = rr::RecordingStreamBuilder::new("harness").save(path).map_err(|e| open(e.to_string()))?;
        Ok(Recorder { rec, path: path.to_path_buf() })
    }

    fn err(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::Log { path: self.path.clone(), msg: e.to_string() }
    }

    /// Sends the viewer layout, active and the default for this recording.
    ///
    /// The SDK's builder cannot set a view's camera yet, so the blueprint is
    /// built into memory first, the camera property is logged into the same
    /// blueprint store, and then both go into the file, followed by the
    /// activation (which the viewer waits for).
    pub fn blueprint(&self, built: crate::report::blueprint::Built) -> Result<(), RecordError> {
        use rr::log::LogMsg;
        let (mem, storage) = rr::RecordingStreamBuilder::new("harness").memory().map_err(|e| self.err(e))?;
        built
            .blueprint
            .send(&mem, rr::blueprint::BlueprintActivation { make_active: true, make_default: true })
            .map_err(|e| self.err(e))?;
        mem.flush_blocking().map_err(|e| self.err(e))?;
        let msgs = storage.take();
        let bp_id = msgs
            .iter()
            .find(|m| m.store_id().is_blueprint())
            .map(|m| m.store_id().clone())
            .ok_or_else(|| self.err("the blueprint produced no messages"))?;
        let mut activation = Vec::new();
        for m in msgs {
            match m {
                LogMsg::BlueprintActivationCommand(_) => activation.push(m),
                m if m.store_id() == &bp_id => self.rec.record_msg(m),
                _ => {} // the memory stream's own recording
            }
        }
        if !built.properties.is_empty() {
            let (extra, st) = rr::RecordingStreamBuilder::new("harness")
                .recording_id(bp_id.recording_id().clone())
                .blueprint()
                .memory()
                .map_err(|e| self.err(e))?;
            extra.set_time_sequence("blueprint", 0);
            for (view, name, prop) in &built.properties {
                extra.log(format!("{view}/{name}"), &**prop).map_err(|e| self.err(e))?;
            }
            extra.flush_blocking().map_err(|e| self.err(e))?;
            for m in st.take() {
                if matches!(m, LogMsg::ArrowMsg(..)) && m.store_id() == &bp_id {
                    self.rec.record_msg(m);
                }
            }
        }
        for m in activation {
            self.rec.record_msg(m);
        }
        Ok(())
    }

    /// Flushes and closes the file (also done on drop).
    pub fn finish(self) -> Result<(), RecordError> {
        self.rec.flush_blocking().map_err(|e| self.err(e))?;
        Ok(())
    }

    pub fn text(&self, entity: &str, text: &str, markdown: bool) -> Result<(), RecordError> {
        let doc = if markdown { rr::TextDocument::from_markdown(text) } else { rr::TextDocument::new(text) };
        self.rec.log_static(entity, &doc).map_err(|e| self.err(e))
    }

    /// A line of the `events` log at `t` on `sim_time` (each call adds a row).
    pub fn event(&self, level: &str, msg: &str, t: f64) -> Result<(), RecordError> {
        let cols = rr::TextLog::new(msg).with_level(level).columns_of_unit_batches().map_err(|e| self.err(e))?;
        self.rec.send_columns(EVENTS, [TimeColumn::new_duration_secs(SIM_TIME, [t])], cols).map_err(|e| self.err(e))
    }

    /// The desired end-effector path (static) and joint angles (over `sim_time`).
    pub fn reference(&self, arm: &SerialArm, r: &Sampled) -> Result<(), RecordError> {
        let strip: Vec<[f32; 3]> = r.ee.iter().map(|p| p.map(|v| v as f32)).collect();
        // MuJoCo's world is z-up: the viewer's default camera then looks at the arm upright
        self.rec.log_static("world", &rr::ViewCoordinates::RIGHT_HAND_Z_UP()).map_err(|e| self.err(e))?;
        self.rec
            .log_static(
                REFERENCE_PATH,
                &rr::LineStrips3D::new([strip])
                    .with_colors([color(crate::report::style::palette().reference)])
                    .with_radii([0.004]),
            )
            .map_err(|e| self.err(e))?;
        let ticks: Vec<usize> = (0..r.len()).step_by(SERIES_DECIMATION).collect();
        let names: Vec<String> = arm.joint_names().iter().map(|j| format!("{j} desired")).collect();
        let vals: Vec<f64> = ticks.iter().flat_map(|&k| (0..NJ).map(move |j| r.q[k][j])).collect();
        // the joint's colour, paler than the measured angle
        let pale =
            |j: usize| color(crate::report::style::palette().joint(j).map(|v| (v as u16 + 2 * 255).div_ceil(3) as u8));
        let lines = rr::SeriesLines::new().with_names(names).with_colors((0..NJ).map(pale)).with_widths([2.5f32]);
        self.rec.log_static(Q_DES, &lines).map_err(|e| self.err(e))?;
        let cols = rr::Scalars::new(vals).columns(std::iter::repeat_n(NJ, ticks.len())).map_err(|e| self.err(e))?;
        self.rec
            .send_columns(
                Q_DES,
                [TimeColumn::new_duration_secs(SIM_TIME, ticks.iter().map(|&k| k as f64 * r.dt))],
                cols,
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
        let relative = |k: usize, i: usize| -> ([f32; 3], rr::Quaternion) {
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
                rr::Quaternion::from_xyzw([qr.i as f32, qr.j as f32, qr.k as f32, qr.w as f32]),
            )
        };
        let col = color(crate::report::style::palette().controller(c));
        // translucent, so arms that overlap (similar tracking) mix their colours
        let [cr, cg, cb] = crate::report::style::palette().controller(c);
        let glass = rr::Color::from_unmultiplied_rgba(cr, cg, cb, 110);
        for (i, link) in arm.links.iter().enumerate() {
            let path = link_path(c, arm, i);
            self.link_geometry(&path, link, glass)?;
            let (tr, rot): (Vec<[f32; 3]>, Vec<rr::Quaternion>) = pose_ticks.iter().map(|&k| relative(k, i)).unzip();
            let tr = rr::Transform3D::default().with_many_translation(tr).with_many_quaternion(rot);
            self.rec
                .send_columns(
                    path.as_str(),
                    [TimeColumn::new_duration_secs(SIM_TIME, pose_times.iter().copied())],
                    tr.columns_of_unit_batches().map_err(|e| self.err(e))?,
                )
                .map_err(|e| self.err(e))?;
        }
        let trail: Vec<[f32; 3]> = ro.ee.iter().map(|p| p.map(|v| v as f32)).collect();
        self.rec
            .log_static(trail_path(c).as_str(), &rr::LineStrips3D::new([trail]).with_colors([col]).with_radii([0.0015]))
            .map_err(|e| self.err(e))?;
        // the current end-effector position: a marker that moves with the arm
        let marker = ee_marker_path(c);
        self.rec
            .log_static(marker.as_str(), &rr::Points3D::update_fields().with_colors([col]).with_radii([0.012]))
            .map_err(|e| self.err(e))?;
        let at: Vec<[f32; 3]> = pose_ticks.iter().map(|&k| ro.ee[k].map(|v| v as f32)).collect();
        self.rec
            .send_columns(
                marker.as_str(),
                [TimeColumn::new_duration_secs(SIM_TIME, pose_times.iter().copied())],
                rr::Points3D::new(at).columns_of_unit_batches().map_err(|e| self.err(e))?,
            )
            .map_err(|e| self.err(e))?;
        let ticks: Vec<usize> = (0..n).step_by(SERIES_DECIMATION).collect();
        let m = ticks.len();
        let flat = |f: &dyn Fn(usize, usize) -> f64| -> Vec<f64> {
            ticks.iter().flat_map(|&k| (0..NJ).map(move |j| (k, j))).map(|(k, j)| f(k, j)).collect()
        };
        let series: [Vec<f64>; 4] = [
            flat(&|k, j| ro.q[k][j]),
            flat(&|k, j| ro.u_ff[k][j]),
            flat(&|k, j| ro.u_fb[k][j]),
            flat(&|k, j| ro.u[k][j]),
        ];
        let time = || TimeColumn::new_duration_secs(SIM_TIME, ticks.iter().map(|&k| times[k]));
        for (sig, vals) in SIGNALS.iter().zip(series) {
            self.joint_series(&arm.joint_names(), &series_path(c, sig), time(), vals, m)?;
        }
        // one entity per joint and controller, so a view per joint can compare controllers
        for (j, joint) in arm.joint_names().iter().enumerate() {
            self.single_series(
                &error_path(joint, c),
                c,
                col,
                time(),
                ticks.iter().map(|&k| r.q[k][j] - ro.q[k][j]).collect(),
            )?;
            self.single_series(
                &feedforward_path(joint, c),
                c,
                col,
                time(),
                ticks.iter().map(|&k| ro.u_ff[k][j]).collect(),
            )?;
        }
        let ee_mm = ticks
            .iter()
            .map(|&k| {
                let (a, b) = (ro.ee[k], r.ee[k.min(r.len() - 1)]);
                1e3 * ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .collect();
        self.single_series(&error_path(EE_MM, c), c, col, time(), ee_mm)?;
        if let Some((at, msg)) = &ro.diverged {
            self.event("ERROR", &format!("{c} diverged at t = {at:.3} s: {msg}"), *at)?;
        }
        Ok(())
    }

    /// One scalar series named `name` in colour `col`.
    fn single_series(
        &self,
        path: &str,
        name: &str,
        col: rr::Color,
        time: TimeColumn,
        vals: Vec<f64>,
    ) -> Result<(), RecordError> {
        self.rec
            .log_static(path, &rr::SeriesLines::new().with_names([name]).with_colors([col]))
            .map_err(|e| self.err(e))?;
        let cols = rr::Scalars::new(vals).columns_of_unit_batches().map_err(|e| self.err(e))?;
        self.rec.send_columns(path, [time], cols).map_err(|e| self.err(e))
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
            .log_static(
                path,
                &rr::SeriesLines::new()
                    .with_names(names.iter().map(|n| n.to_string()))
                    .with_colors((0..names.len()).map(|j| color(crate::report::style::palette().joint(j)))),
            )
            .map_err(|e| self.err(e))?;
        let cols = rr::Scalars::new(vals).columns(std::iter::repeat_n(NJ, rows)).map_err(|e| self.err(e))?;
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

    /// One practice run: its end-effector path (static, one entity per run).
    pub fn practice_run(&self, model: &str, k: usize, reference: &str, ee: &[[f64; 3]]) -> Result<(), RecordError> {
        let col = crate::report::style::palette().controller(model);
        // later runs darker
        let shade = (1.0 - 0.12 * k as f64).max(0.4);
        let c = col.map(|v| (v as f64 * shade).round() as u8);
        let strip: Vec<[f32; 3]> = ee.iter().step_by(2).map(|p| p.map(|v| v as f32)).collect();
        self.rec
            .log_static(
                practice_trail_path(model, k, reference),
                &rr::LineStrips3D::new([strip]).with_colors([color(c)]).with_radii([0.0015]),
            )
            .map_err(|e| self.err(e))
    }

    /// The learning curve: practised and held-out RMSE per model over the `practice_run` sequence.
    pub fn practice_curve(&self, practice: &serde_json::Value) -> Result<(), RecordError> {
        let Some(obj) = practice.as_object() else { return Ok(()) };
        for (model, v) in obj {
            let Some(curve) = v["curve"].as_array() else { continue };
            let col = color(crate::report::style::palette().controller(model));
            for (which, key) in [("practised", "practised_rmse_rad"), ("held_out", "held_out_rmse_rad")] {
                let pts: Vec<(i64, f64)> = curve
                    .iter()
                    .filter_map(|c| Some((c["after_runs"].as_i64()?, c[key].as_f64().filter(|x| x.is_finite())?)))
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                let path = format!("practice/{model}/{which}");
                self.rec
                    .log_static(
                        path.as_str(),
                        &rr::SeriesLines::new().with_names([format!("{model} ({which})")]).with_colors([col]),
                    )
                    .map_err(|e| self.err(e))?;
                let cols =
                    rr::Scalars::new(pts.iter().map(|p| p.1)).columns_of_unit_batches().map_err(|e| self.err(e))?;
                self.rec
                    .send_columns(
                        path.as_str(),
                        [TimeColumn::new_sequence(PRACTICE_RUN, pts.iter().map(|p| p.0))],
                        cols,
                    )
                    .map_err(|e| self.err(e))?;
            }
        }
        Ok(())
    }

    /// Predicted against true torques of held-out rows (n × 7 each): the
    /// series over `sample` and the static scatter plot.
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
        self.scatter(&scatter_path(source, model), joints, truth, pred)
    }

    /// Predicted (up) against true (right), each joint over its true standard deviation.
    fn scatter(&self, path: &str, joints: &[&str], truth: &[f64], pred: &[f64]) -> Result<(), RecordError> {
        let pal = crate::report::style::palette();
        let n = truth.len() / NJ;
        let std: Vec<f64> = (0..NJ)
            .map(|j| {
                let m = (0..n).map(|i| truth[i * NJ + j]).sum::<f64>() / n.max(1) as f64;
                let v = (0..n).map(|i| (truth[i * NJ + j] - m).powi(2)).sum::<f64>() / n.max(1) as f64;
                if v > 0.0 {
                    v.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        let step = n.div_ceil(SCATTER_ROWS).max(1);
        const LIM: f32 = SCATTER_LIMIT;
        let (mut pts, mut cols) = (Vec::new(), Vec::new());
        for i in (0..n).step_by(step) {
            for j in 0..NJ {
                let (x, y) = ((truth[i * NJ + j] / std[j]) as f32, (pred[i * NJ + j] / std[j]) as f32);
                // 2-D views put y down: store −y so that "predicted" points up
                pts.push([x.clamp(-LIM, LIM), -y.clamp(-LIM, LIM)]);
                cols.push(color(pal.joint(j)));
            }
        }
        self.rec
            .log_static(path, &rr::Points2D::new(pts).with_colors(cols).with_radii([0.02]))
            .map_err(|e| self.err(e))?;
        let grey = rr::Color::from_rgb(120, 120, 120);
        let frame = vec![[-LIM, -LIM], [LIM, -LIM], [LIM, LIM], [-LIM, LIM], [-LIM, -LIM]];
        self.rec
            .log_static(
                format!("{path}/axes"),
                &rr::LineStrips2D::new([frame, vec![[-LIM, 0.0], [LIM, 0.0]], vec![[0.0, -LIM], [0.0, LIM]]])
                    .with_colors([grey])
                    .with_radii([0.01]),
            )
            .map_err(|e| self.err(e))?;
        self.rec
            .log_static(
                format!("{path}/diagonal"),
                &rr::LineStrips2D::new([vec![[-LIM, LIM], [LIM, -LIM]]])
                    .with_colors([color(pal.reference)])
                    .with_radii([0.015])
                    .with_labels(["predicted = true"]),
            )
            .map_err(|e| self.err(e))?;
        let mut labels: Vec<String> =
            vec![format!("true torque / std → (±{LIM})"), format!("predicted / std ↑ (±{LIM})")];
        let mut at: Vec<[f32; 2]> = vec![[LIM - 1.2, 0.35], [0.15, -LIM + 0.2]];
        let mut lc = vec![grey, grey];
        for (j, name) in joints.iter().enumerate() {
            labels.push(name.to_string());
            // top left: empty for a model that predicts at all (true < 0 and predicted > 0)
            at.push([-LIM + 0.35, -LIM + 0.4 + 0.5 * j as f32]);
            lc.push(color(pal.joint(j)));
        }
        self.rec
            .log_static(
                format!("{path}/legend"),
                &rr::Points2D::new(at).with_labels(labels).with_colors(lc).with_radii([0.08]).with_show_labels(true),
            )
            .map_err(|e| self.err(e))
    }

    fn link_geometry(&self, path: &str, link: &crate::sim::arm::LinkSpec, grey: rr::Color) -> Result<(), RecordError> {
        for (k, v) in link.visuals.iter().enumerate() {
            let q = v.origin.quat_wxyz();
            let rot = rr::Quaternion::from_xyzw([q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32]);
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
                        &rr::Capsules3D::from_lengths_and_radii([*length as f32], [*radius as f32])
                            .with_translations([[start.x as f32, start.y as f32, start.z as f32]])
                            .with_quaternions([rot])
                            .with_colors([grey]),
                    )
                }
                Shape::Box { size } => self.rec.log_static(
                    sub.as_str(),
                    &rr::Boxes3D::from_half_sizes([size.map(|s| s as f32 / 2.0)])
                        .with_centers([p])
                        .with_quaternions([rot])
                        .with_colors([grey]),
                ),
                Shape::Sphere { radius } => self.rec.log_static(
                    sub.as_str(),
                    &rr::Ellipsoids3D::from_radii([*radius as f32]).with_centers([p]).with_colors([grey]),
                ),
            };
            res.map_err(|e| self.err(e))?;
        }
        Ok(())
    }
}
