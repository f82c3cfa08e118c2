//! Stage 6, presentation: the Rerun recording (`record.rs`, the SDK names it
//! uses in `rr.rs`) and its default
//! blueprint, the PNG figures (`plot.rs` with plotters, `figures.rs`, a crossover
//! sweep's heat map in `crossover.rs`, the error budget's bars in
//! `budget.rs`), the
//! colours (`style.rs`), the report as text, Markdown and HTML (`text.rs`, its tables in `tables.rs`),
//! and `harness run` end to end with its run directory (`run.rs`).
//! Reads finished values of `eval` and below only.

pub mod blueprint;
pub mod budget;
pub mod calibration;
pub mod crossover;
pub mod entities;
pub mod figures;
pub mod plot;
pub mod record;
pub mod resources;
pub mod rr;
pub mod run;
pub mod style;
pub mod tables;
pub mod text;
