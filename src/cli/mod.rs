//! Command line: parses the arguments (`args`), resolves them and the scenario
//! into one plan per subcommand (one file each) and calls the stage that does
//! the work. The only layer besides `main.rs` that uses `anyhow`.
mod args;
mod bench;
mod calibrate;
mod calibrate_fit;
mod export;
mod fit;
mod generate;
mod init;
mod predict;
mod progress;
mod run;
mod sarcos;
mod scenario;
mod sweep;

use std::path::Path;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Parser as _;

pub use args::{CalibrateArgs, Cli, Command, HyperArgs};
pub use generate::std_table;
pub use progress::{Progress, TrainProgress};

use crate::data;
use crate::learn::{ModelKind, ModelParams};
use crate::scenario::Scenario;
use crate::sim::arm::SerialArm;

/// Ctrl-C and SIGTERM: remove the run directory being written, say what was
/// interrupted, exit 130 (SIGINT) or 143 (SIGTERM).
fn install_signal_handler() -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals =
        signal_hook::iterator::Signals::new([SIGINT, SIGTERM]).context("cannot install signal handlers")?;
    std::thread::spawn(move || {
        if let Some(sig) = signals.forever().next() {
            // a sweep's cells first: each removes its own unfinished run directory
            crate::sweep::exec::stop_children();
            let dirs = crate::report::run::take_unfinished();
            for d in &dirs {
                let _ = std::fs::remove_dir_all(d);
            }
            let name = if sig == SIGINT { "SIGINT (Ctrl-C)" } else { "SIGTERM" };
            if dirs.is_empty() {
                eprintln!("\ninterrupted by {name}");
            } else {
                let list: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
                eprintln!("\ninterrupted by {name}: removed the unfinished run directory {}", list.join(", "));
            }
            std::process::exit(128 + sig);
        }
    });
    Ok(())
}

/// Parses the command line and runs it. `Ok` carries the exit code.
pub fn run() -> Result<ExitCode> {
    let cli = Cli::parse();
    install_signal_handler()?;
    match cli.command {
        Command::Run {
            scenario,
            out,
            sarcos,
            force,
            rrd,
            no_rrd,
            seeds,
            require_sarcos,
            practice,
            null_models,
            check_gates,
            cache,
            no_cache,
            quiet,
        } => {
            let opt = crate::report::run::RunOptions { out, rrd, no_rrd, force, sarcos, require_sarcos, quiet };
            let control =
                run::Control { null_models, check_gates, cache: run::CacheChoice { dir: cache, off: no_cache } };
            return run::cmd_run(&scenario, &opt, seeds, practice, control);
        }
        Command::Generate { scenario, out, log, target, rows, seed, sarcos, force, rrd, quiet } => {
            let o = generate::GenerateArgs { out, log, target, rows, seed, sarcos, force, rrd, quiet };
            generate::cmd_generate(&scenario, &o)?;
        }
        Command::Fit { data, model, out, seed, hyper, force, quiet } => {
            fit::cmd_fit(&data, &model, &out, seed, &hyper, force, quiet)?
        }
        Command::Sweep { sweep, out, jobs, cell, array_index, slurm, no_wait, sarcos, list, quiet } => {
            let o = sweep::SweepArgs { out, jobs, cell, array_index, slurm, no_wait, sarcos, list, quiet };
            return sweep::cmd_sweep(&sweep, &o);
        }
        Command::Calibrate { scenario, args } => return calibrate::cmd_calibrate(&scenario, &args),
        Command::Cache { action, cache } => run::cmd_cache(&action, cache)?,
        Command::Merge { dir, metric, plot } => return sweep::cmd_merge(&dir, &metric, &plot),
        Command::Compare { base, new, metric, max_regression } => {
            return sweep::cmd_compare(&base, &new, &metric, &max_regression)
        }
        Command::Predict { model, data, out, force } => predict::cmd_predict(&model, &data, &out, force)?,
        Command::Sarcos { data, splits, split, models, ranks, out, seed, hyper, force, rrd, quiet } => {
            sarcos::cmd_sarcos(
                data.as_deref(),
                splits,
                &split,
                &models,
                &ranks,
                &out,
                seed,
                &hyper,
                force,
                rrd.as_deref(),
                quiet,
            )?
        }
        Command::Bench { what, scenario, rows, data, onnx, rounds } => {
            bench::cmd_bench(&what, &scenario, rows, data.as_deref(), onnx.as_deref(), rounds)?
        }
        Command::Scenario { action: args::ScenarioAction::Show { file } } => scenario::cmd_show(&file)?,
        Command::Init { urdf, tip_link, base_link, out, base, force } => {
            init::cmd_init(&init::InitArgs { urdf, tip_link, base_link, out, base, force })?
        }
        Command::Export { scenario, out, seeds, target, quiet } => {
            export::cmd_export(&scenario, &out, seeds, target.as_deref(), quiet)?
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Loads the scenario and its arm, checked against each other.
pub fn load(scenario: &Path) -> Result<(Scenario, SerialArm)> {
    let sc = Scenario::from_path(scenario)?;
    let arm = sc.arm()?;
    sc.check_against(&arm)?;
    Ok((sc, arm))
}

/// A comma-separated model list; "all" stands for every kind of one row
/// harness has, in table order (a window kind needs time order, which the
/// paper's random split has not; name it to use it on a contiguous split).
pub(crate) fn parse_kinds(list: &[String]) -> Result<Vec<ModelKind>> {
    let mut out = Vec::new();
    for m in list {
        let m = m.trim();
        let add: Vec<ModelKind> = if m == "all" {
            ModelKind::all().filter(|k| k.spec().window(&ModelParams::default_for(*k)).is_none()).collect()
        } else {
            vec![parse_kind(m)?]
        };
        for k in add {
            if !out.contains(&k) {
                out.push(k);
            }
        }
    }
    Ok(out)
}

pub(crate) fn parse_kind(s: &str) -> Result<ModelKind> {
    ModelKind::parse(s).ok_or_else(|| {
        anyhow::anyhow!(
            "unknown model '{s}'; expected one of {}",
            ModelKind::all().map(|k| k.name()).collect::<Vec<_>>().join(", ")
        )
    })
}

/// Refuses to replace an existing file unless `force`; creates the parent directory.
pub(crate) fn prepare_output(out: &Path, force: bool) -> Result<()> {
    if out.is_dir() {
        bail!("output is a directory: {}", out.display());
    }
    if out.exists() && !force {
        bail!("output exists (pass --force to replace it): {}", out.display());
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create output directory {}", dir.display()))?;
    }
    drop(data::temp_beside(out).map_err(|m| anyhow::anyhow!("cannot write output: {m}: {}", out.display()))?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn all_stands_for_every_kind_once_in_table_order() {
        let k = parse_kinds(&["svr".into(), " all".into()]).unwrap();
        assert_eq!(k[0], ModelKind::Svr);
        assert_eq!(k.len(), ModelKind::all().count() - 1, "every kind but window_ridge");
        for kind in ModelKind::all().filter(|&k| k != ModelKind::WindowRidge) {
            assert!(k.contains(&kind), "{kind}");
        }
        assert!(k.contains(&ModelKind::Gp));
        assert!(parse_kinds(&["tucker".into(), "bogus".into()]).is_err());
    }
}

#[cfg(test)]
mod rank_tests {
    use super::args::{parse_rank, RankArg};
    #[test]
    fn rank_flag_is_a_number_or_auto() {
        assert_eq!(parse_rank("auto"), Ok(RankArg::Auto));
        assert_eq!(parse_rank("12"), Ok(RankArg::Fixed(12)));
        let e = parse_rank("many").unwrap_err();
        assert!(e.contains("many") && e.contains("auto"), "{e}");
    }
}
