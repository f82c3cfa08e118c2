//! `harness run`: the main job, from a scenario to a verdict (exit code 0 pass, 1 fail).

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;

use super::{load, TrainProgress};
use crate::eval::report::table;
use crate::eval::run::{run, RunOptions};

pub(super) fn cmd_run(scenario: &Path, opt: &RunOptions) -> Result<ExitCode> {
    let (sc, arm) = load(scenario)?;
    let prog = TrainProgress::new(opt.quiet);
    let o = run(&sc.run_plan(&arm), &arm, opt, Some(&|p| prog.report(p)))?;
    prog.line("");
    print!("{}", table(&o.report));
    println!(
        "{} in {:.1} s; wrote {}",
        if o.pass { "PASS" } else { "FAIL" },
        o.report["timing_s"]["total"].as_f64().unwrap_or(0.0),
        o.dir.display()
    );
    Ok(if o.pass { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
