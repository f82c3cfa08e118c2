//! harness: simulation-in-the-loop evaluation of learned inverse-dynamics
//! models on a MuJoCo arm modelled after the SARCOS arm.
//!
//! Data flows one way: scenario → plant → dataset → (models) → report.
//! `unsafe` code lives only in the FFI layers [`mujoco`] and [`libsvm`], plus
//! one bounds-checked `matrixmultiply` call in `learn::linalg::gemm`.

#![allow(clippy::needless_range_loop)] // index loops read best in the numeric code

pub mod cli;
pub mod control;
pub mod data;
pub mod evaluate;
pub mod generate;
pub mod learn;
pub mod libsvm;
pub mod metrics;
pub mod mujoco;
pub mod nonlinear;
pub mod plant;
pub mod plot;
pub mod record;
pub mod reference;
pub mod robot;
pub mod run;
pub mod scenario;
pub mod trajectory;

/// The crate version, written into outputs.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
