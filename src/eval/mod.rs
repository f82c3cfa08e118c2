//! Stage 5, the verdict: the `run` pipeline, offline scoring (the paper's
//! protocol), the report and thresholds, the Rerun recording and plots. Uses
//! every stage below it; `report` and `record` only read finished values.

pub mod aggregate;
pub mod blueprint;
pub mod coverage;
pub mod figures;
pub mod offline;
pub mod plot;
pub mod practice;
pub mod record;
pub mod report;
pub mod run;
pub mod seed;
pub mod style;
