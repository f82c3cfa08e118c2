//! The recording's layout: its time lines, every entity path it logs to,
//! and how densely it logs. The recorder ([`crate::report::record`]) and the
//! viewer layout ([`crate::report::blueprint`]) both read it.

use crate::sim::arm::SerialArm;

/// The exact version of the Rerun SDK (`re_sdk`) the recordings are written with (they are version-bound).
pub const RERUN_VERSION: &str = "0.36.3";
/// The time line of simulated time, s.
pub const SIM_TIME: &str = "sim_time";
/// The sequence of held-out rows.
pub const SAMPLE: &str = "sample";

pub const REFERENCE_PATH: &str = "world/reference/ee_path";
pub const Q_DES: &str = "plots/reference/q_des";
pub const DOC_SCENARIO: &str = "docs/scenario";
pub const DOC_REPORT: &str = "docs/report";
pub const EVENTS: &str = "events";
/// The per-joint signals of a rollout under `plots/<controller>`, in the order they are logged.
pub const SIGNALS: [&str; 4] = ["q", "u_ff", "u_fb", "u"];
/// The end-effector error's "joint" under `tracking/`.
pub const EE_MM: &str = "ee_mm";
/// The offline scatter plots span ± this many standard deviations (points beyond sit on the frame).
pub const SCATTER_LIMIT: f32 = 4.0;
/// At most this many held-out rows go into an offline scatter plot.
pub const SCATTER_ROWS: usize = 2000;

/// Link `i` of `arm` under `controller`: the chain of link names, so the
/// entity tree is the kinematic tree (each transform relative to its parent link).
pub fn link_path(controller: &str, arm: &SerialArm, i: usize) -> String {
    let chain: Vec<&str> = arm.links[..=i].iter().map(|l| l.name.as_str()).collect();
    format!("world/{controller}/{}", chain.join("/"))
}
pub fn trail_path(controller: &str) -> String {
    format!("world/{controller}/ee_trail")
}
pub fn ee_marker_path(controller: &str) -> String {
    format!("world/{controller}/ee")
}
pub fn series_path(controller: &str, signal: &str) -> String {
    format!("plots/{controller}/{signal}")
}
/// The tracking error of one joint (or [`EE_MM`]) under one controller.
pub fn error_path(joint: &str, controller: &str) -> String {
    format!("tracking/{joint}/{controller}")
}
pub fn feedforward_path(joint: &str, controller: &str) -> String {
    format!("feedforward/{joint}/{controller}")
}
pub fn offline_path(source: &str, model: &str, which: &str) -> String {
    format!("offline/{source}/{model}/{which}")
}
/// The end-effector path of practice run `k` of `model` on `reference`.
pub fn practice_trail_path(model: &str, k: usize, reference: &str) -> String {
    format!("practice/{model}/run_{k}/{reference}/ee_trail")
}
/// The sequence of practice runs (0: before any).
pub const PRACTICE_RUN: &str = "practice_run";
pub const DOC_PRACTICE: &str = "docs/practice";
pub fn scatter_path(source: &str, model: &str) -> String {
    format!("offline_scatter/{source}/{model}")
}
/// Link poses and end-effector markers are logged every this many ticks.
pub const POSE_DECIMATION: usize = 10;
/// Time series are logged every this many ticks (500 Hz at the default
/// 1 kHz control rate: the plots look the same and the file stays under 50 MB;
/// every number in the report is computed from every tick).
pub const SERIES_DECIMATION: usize = 2;
