//! `harness run`: the main job, from a scenario to a verdict (exit code 0 pass, 1 fail).

use std::path::Path;
use std::process::ExitCode;

use anyhow::{bail, Result};

use super::{load, TrainProgress};
use crate::report::run::{run, RunOptions};
use crate::report::text::table;

pub(super) fn cmd_run(
    scenario: &Path,
    opt: &RunOptions,
    seeds: Option<usize>,
    practice: Option<usize>,
) -> Result<ExitCode> {
    let (sc, arm) = load(scenario)?;
    let mut plan = sc.run_plan(&arm);
    if let Some(n) = practice {
        if n > 50 {
            bail!("--practice: expected 0 to 50 runs, got {n}");
        }
        plan.practice.runs = n;
    }
    if let Some(n) = seeds {
        if n == 0 || n > 1000 {
            bail!("--seeds: expected 1 to 1000, got {n}");
        }
        plan.seeds = (0..n as u64).map(|k| plan.seed.wrapping_add(k)).collect();
    }
    let prog = TrainProgress::new(opt.quiet);
    let o = run(&plan, &sc.file.output, &arm, opt, Some(&|p| prog.report(p)))?;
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
