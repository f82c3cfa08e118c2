//! `harness run`: the main job, from a scenario to a verdict (exit code 0 pass,
//! 1 fail); `--null-models[=KIND]` makes it a control run, `--check-gates`
//! adds the three after the real run and warns about gates that do not
//! discriminate.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context as _, Result};
use serde_json::Value;

use super::load;
use super::progress::SeedLines;
use crate::eval::null::NullModels;
use crate::eval::run::{evaluate, locate_sarcos, RunPlan};
use crate::learn::cache::FitCache;
use crate::report::run::{resolve_cache, run, RunOptions};
use crate::report::text::table;
use crate::scenario::Scenario;
use crate::sim::arm::SerialArm;

/// What kind of run: the real one, a null-model control, or the real one
/// checked against a control; and where its fits come from.
pub(super) struct Control {
    pub null_models: Option<NullModels>,
    pub check_gates: bool,
    pub cache: CacheChoice,
}

/// `--cache DIR` / `--no-cache`.
pub(super) struct CacheChoice {
    pub dir: Option<PathBuf>,
    pub off: bool,
}

/// `harness cache [info|clear]`.
pub(super) fn cmd_cache(action: &str, dir: Option<PathBuf>) -> Result<()> {
    let Some(dir) = dir.or_else(crate::learn::cache::default_dir) else {
        bail!("no cache directory: neither XDG_CACHE_HOME nor HOME is set (give --cache DIR)");
    };
    let c = FitCache::new(dir);
    let size = |c: &FitCache| c.size().with_context(|| format!("cannot read the fit cache {}", c.dir.display()));
    let mb = |b: u64| b as f64 / 1e6;
    use crate::eval::records::{self, KINDS};
    let rec_err =
        |kind: &str| format!("cannot read the {} records in {}", records::label(kind), c.dir.join(kind).display());
    match action {
        "info" => {
            let (n, bytes) = size(&c)?;
            println!("fit cache {}: {n} entries, {:.1} MB", c.dir.display(), mb(bytes));
            println!("this build: {}", c.identity.summary());
            let (ids, bad) =
                c.identities().with_context(|| format!("cannot read the fit cache {}", c.dir.display()))?;
            for g in &ids {
                let (who, note) = match &g.identity {
                    Some(id) if *id == c.identity => (id.summary(), "this build's: used"),
                    Some(id) => (id.summary(), "another build or CPU: never read by this one"),
                    None => ("no identity (an older entry format)".to_string(), "never read by this build"),
                };
                println!("  {:>5} entries, {:>8.1} MB  {who}  [{note}]", g.entries, mb(g.bytes));
            }
            for (p, why) in &bad {
                println!("  unreadable: {} ({why})", p.display());
            }
            let mut others = false;
            for kind in KINDS {
                let (n, rbytes, ours) = records::size(&c.dir, kind).with_context(|| rec_err(kind))?;
                println!(
                    "  {n:>5} {} records, {:>4.1} MB, {ours} of them this build's (the others never read by it)",
                    records::label(kind),
                    mb(rbytes)
                );
                others |= ours < n;
            }
            if ids.iter().any(|g| g.identity.as_ref() != Some(&c.identity)) || !bad.is_empty() || others {
                println!("`harness cache prune` removes the entries this build never reads");
            }
        }
        "prune" => {
            let (n, bytes) = c.prune().with_context(|| format!("cannot prune the fit cache {}", c.dir.display()))?;
            println!("fit cache {}: removed {n} entries ({:.1} MB) this build never reads", c.dir.display(), mb(bytes));
            for kind in KINDS {
                let (n, bytes) = records::prune(&c.dir, kind).with_context(|| rec_err(kind))?;
                println!("  and {n} {} records ({:.1} MB)", records::label(kind), mb(bytes));
            }
        }
        "clear" => {
            let n = c.clear().with_context(|| format!("cannot clear the fit cache {}", c.dir.display()))?;
            let draws = records::clear(&c.dir, "draws").with_context(|| rec_err("draws"))?;
            let loops = records::clear(&c.dir, "loops").with_context(|| rec_err("loops"))?;
            let ids = records::clear(&c.dir, "identification").with_context(|| rec_err("identification"))?;
            println!(
                "fit cache {}: removed {n} entries, {draws} draw records and {loops} loop records ({ids} identification records)",
                c.dir.display()
            );
        }
        other => bail!("harness cache: expected `info`, `prune` or `clear`, got '{other}'"),
    }
    Ok(())
}

pub(super) fn plan_of<'a>(
    sc: &'a Scenario,
    arm: &SerialArm,
    seeds: Option<usize>,
    practice: Option<usize>,
    null_models: Option<NullModels>,
) -> Result<RunPlan<'a>> {
    let mut plan = sc.run_plan(arm);
    if let Some(n) = practice {
        if n > 50 {
            bail!("--practice: expected 0 to 50 runs, got {n}");
        }
        if n > 0 && plan.models.desired_inputs() {
            bail!("--practice: practice refits on the measured runs, and the scenario's [models] inputs = \"desired\"");
        }
        plan.practice.runs = n;
    }
    if let Some(n) = seeds {
        if n == 0 || n > 1000 {
            bail!("--seeds: expected 1 to 1000, got {n}");
        }
        plan.seeds = (0..n as u64).map(|k| plan.seed.wrapping_add(k)).collect();
    }
    plan.null_models = null_models;
    Ok(plan)
}

pub(super) fn cmd_run(
    scenario: &Path,
    opt: &RunOptions,
    seeds: Option<usize>,
    practice: Option<usize>,
    control: Control,
) -> Result<ExitCode> {
    let (sc, arm) = load(scenario)?;
    let mut plan = plan_of(&sc, &arm, seeds, practice, control.null_models)?;
    plan.cache = resolve_cache(control.cache.dir.as_deref(), control.cache.off, &sc.file.output.cache);
    let lines = SeedLines::new(opt.quiet);
    plan.observer = Some(&lines);
    let o = run(&plan, &sc.file.output, &arm, opt, None);
    lines.clear();
    let o = o?;
    print!("{}", table(&o.report));
    print!("{}", crate::report::text::timing_line(&o.report));
    let r = &o.report["resources"];
    let cost = crate::report::resources::line(r);
    println!(
        "{} in {:.1} s{}; wrote {}",
        if o.pass { "PASS" } else { "FAIL" },
        r["wall_s"].as_f64().unwrap_or(0.0),
        if cost.is_empty() { String::new() } else { format!(" ({cost})") },
        o.dir.display()
    );
    if control.check_gates {
        for kind in NullModels::ALL {
            let null = plan_of(&sc, &arm, seeds, practice, Some(kind))?;
            let sarcos = locate_sarcos(&null, opt.sarcos.as_deref(), opt.require_sarcos)?;
            if !opt.quiet {
                eprintln!("check-gates: the null-model control `{kind}` of {}", scenario.display());
            }
            let ev = evaluate(&null, &arm, &sarcos, true, None, false, std::time::Instant::now())?;
            for line in gate_check(&o.report, &ev.report.to_json(), kind) {
                eprintln!("{line}");
            }
        }
    }
    Ok(if o.pass { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// The learned controllers of a report (its controllers that are no baseline).
fn learned_names(report: &Value) -> Vec<String> {
    report["controllers"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|v| v.as_str())
        .filter(|n| !crate::control::BASELINES.contains(n))
        .map(String::from)
        .collect()
}

/// Whether a threshold's metric is about a learned controller (one of its path's keys names one).
fn on_learned(metric: &str, learned: &[String]) -> bool {
    metric.split('.').any(|k| learned.iter().any(|l| l == k))
}

/// One line per gate on a learned model that does not fail for the
/// null-model control `kind` (a warning), and a summary line.
pub fn gate_check(real: &Value, null: &Value, kind: NullModels) -> Vec<String> {
    let learned = learned_names(real);
    let (a, b) = (real["thresholds"].as_array(), null["thresholds"].as_array());
    let (Some(a), Some(b)) = (a, b) else { return vec![format!("check-gates ({kind}): this scenario has no gates")] };
    let mut out = Vec::new();
    let mut checked = 0;
    for (t, n) in a.iter().zip(b) {
        let metric = t["metric"].as_str().unwrap_or("");
        if !on_learned(metric, &learned) {
            continue;
        }
        checked += 1;
        if n["value"].is_null() {
            // failing for a missing number tells nothing about the model
            out.push(format!(
                "warning: gate `{}` has no value in the null-model control `{kind}` ({}): it cannot be checked against it",
                t["name"].as_str().unwrap_or(metric),
                n["note"].as_str().unwrap_or("")
            ));
        } else if n["pass"].as_bool() == Some(true) {
            out.push(format!(
                "warning: gate `{}` also holds for the null-model control `{kind}` (value {}): it does not tell a model that learned from one that did not",
                t["name"].as_str().unwrap_or(metric),
                n["value"]
            ));
        }
    }
    out.push(format!(
        "check-gates ({kind}): {} of {checked} gates on learned models fail for the null models",
        checked - out.len()
    ));
    out
}
