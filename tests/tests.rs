//! One integration-test binary (every test binary links the whole dependency tree).
mod common;

mod cli_generate;
mod data_files;
mod plant;
mod robot;
mod scenario;
