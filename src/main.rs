//! The `harness` binary: exit code 0 ok, 1 a threshold failed, 2 an error.

use std::process::ExitCode;

fn main() -> ExitCode {
    match harness::cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
