//! The run pipeline and its verdict.
pub mod offline;
pub mod plot;
pub mod record;
pub mod run;
