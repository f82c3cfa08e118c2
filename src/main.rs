//! The `harness` binary: exit code 0 ok, 1 a threshold failed, 2 an error.

use std::process::ExitCode;

#[cfg(target_os = "linux")]
extern "C" {
    fn signal(signum: i32, handler: usize) -> usize;
}

fn main() -> ExitCode {
    // A closed pipe (`harness scenario show F | head`) ends the process
    // quietly, as it does other command-line tools, instead of a panic in
    // println!: the default action of SIGPIPE, which Rust's runtime ignores.
    #[cfg(target_os = "linux")]
    // SAFETY: signal(2) with SIGPIPE (13) and SIG_DFL (0), before any thread starts.
    unsafe {
        signal(13, 0);
    }
    match harness::cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
