//! harness: simulation-in-the-loop evaluation of learned inverse-dynamics
//! models on a MuJoCo arm modelled after the SARCOS arm.
//!
//! The stages, in pipeline order (each imports only the ones above it):
//!
//! 1. [`sim`]: MuJoCo arm, plant, friction/actuator effects, nominal and oracle
//!    inverse dynamics;
//! 2. [`data`]: datasets, file formats, SARCOS, splits, excitation, `generate`;
//! 3. [`learn`]: the estimators (tensor models, RBF, SVR, linear) and model files;
//! 4. [`control`]: references and the PD + feedforward closed loop;
//! 5. [`eval`]: the `run` pipeline as named phases, offline scores, coverage,
//!    aggregation, thresholds, practice;
//! 6. [`report`]: presentation — the Rerun recording and blueprint, figures,
//!    colours, the report as text, Markdown and HTML, the run directory;
//!
//! then [`scenario`] composes the stages' settings into a TOML file,
//! [`sweep`] runs sweeps over scenario keys (merge, compare), and [`cli`]
//! turns the command line into calls of the stages.
//! `unsafe` code lives only in the FFI layers [`sim::mujoco`] and [`learn::libsvm`], plus
//! one bounds-checked `matrixmultiply` call in `learn::linalg::gemm`.

#![allow(clippy::needless_range_loop)] // index loops read best in the numeric code

// in pipeline order (one group each, so rustfmt keeps the order)
pub mod sim;

pub mod data;

pub mod learn;

pub mod control;

pub mod eval;

pub mod report;

pub mod scenario;
/// Sweeps over scenario keys (local jobs, Slurm arrays), merge, compare.
pub mod sweep;

pub mod cli;

/// The crate version, written into outputs.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
