//! Stage 5, the protocol: the `run` pipeline as named phases (`run.rs`; one
//! seed of it in `seed.rs`, which drives the phases of `fits.rs`,
//! `along.rs` and `loops.rs`; they pass the types of `context.rs` and import
//! neither `seed.rs` nor each other, but for `along.rs` taking the seed's
//! controllers and loop settings from `loops.rs`; the plan in `plan.rs`, the null-model controls in
//! `null.rs`), offline scoring (the paper's protocol),
//! coverage of the references, aggregation over seeds, thresholds and
//! learning from practice. Uses every stage below it; returns finished
//! values, which the presentation stage ([`crate::report`]) turns into files.

pub mod actuator_fit;
pub mod along;
pub mod calibration;
pub mod context;
pub mod coverage;
pub mod draw_cache;
pub mod external;
pub mod fits;
pub mod gains;
pub mod identified_over;
pub mod identify_cache;
pub mod ilc;
pub mod ilc_over;
pub mod loop_cache;
pub mod loops;
pub mod null;
pub mod offline;
pub mod offline_over;
pub mod over_fields;
pub mod over_seeds;
pub mod plan;
pub mod plant_fit;
pub mod practice;
pub mod practice_over;
pub mod records;
pub mod report;
pub mod results;
pub mod robust;
pub mod run;
pub mod scores;
pub mod seed;
pub mod thresholds;
pub mod tuning;
pub mod verdict;
