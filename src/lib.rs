//! harness: simulation-in-the-loop evaluation of learned inverse-dynamics
//! models on a MuJoCo arm modelled after the SARCOS arm.
//!
//! Data flows one way: scenario → plant → dataset → (models) → report.
//! `unsafe` code lives only in the FFI layers [`sim::mujoco`] and [`learn::libsvm`], plus
//! one bounds-checked `matrixmultiply` call in `learn::linalg::gemm`.

#![allow(clippy::needless_range_loop)] // index loops read best in the numeric code

pub mod cli;
pub mod control;
pub mod data;
pub mod eval;
pub mod learn;
pub mod scenario;
pub mod sim;

/// The crate version, written into outputs.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
