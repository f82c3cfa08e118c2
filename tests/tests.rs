//! One integration-test binary (every test binary links the whole dependency tree).
#![allow(clippy::needless_range_loop)]
mod alloc_count;
mod common;

#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;

mod calibrate;
mod cli_external;
mod cli_generate;
mod cli_models;
mod cli_run;
mod data_files;
mod docs_figures;
mod examples;
mod fair_fight;
mod fuzz;
mod house;
mod identified;
mod init;
mod learn;
mod log;
mod loop_records;
mod onnx;
mod plant;
mod plant_effects;
mod practice;
mod protocol;
mod readme;
mod record;
mod robot;
mod scenario;
mod scenario_base;
mod sweep;
mod torque;
