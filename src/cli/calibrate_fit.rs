//! `harness calibrate SCENARIO --fit LOG --out FITTED.toml`: the scenario's
//! link and friction parameters (`eval::plant_fit`) and, from a log with the
//! command, its actuator (`eval::actuator_fit`) fitted to a robot's log,
//! written as an overlay scenario of SCENARIO.
use std::fmt::Write as _;
use std::path::Path;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};

use super::{load, prepare_output, CalibrateArgs};
use crate::data::log::Log;
use crate::eval::actuator_fit::{self, ActuatorFit, GROUPS as ACTUATOR_GROUPS};
use crate::eval::plant_fit::{self, FitOptions, Param, PlantFit, GROUPS};
use crate::sim::arm::NJ;

/// The fit of a log: the links and friction, and the actuator.
#[derive(serde::Serialize)]
struct Fitted {
    #[serde(flatten)]
    plant: PlantFit,
    /// The actuator's deadzone, lag, derating and ripple, from the command and the joint torque.
    actuator: ActuatorFit,
}

/// Block-bootstrap resamples of the fit.
const BOOTSTRAP: usize = 40;

pub(super) fn cmd_fit_plant(scenario: &Path, log_path: &Path, a: &CalibrateArgs) -> Result<ExitCode> {
    let (mut sc, arm) = load(scenario)?;
    // --seed: the plant's seed (its description error's unmodelled bodies), as for a recording
    sc.file.seed = a.seed.unwrap_or(sc.file.seed);
    let out = a.out.as_path();
    if out.extension().and_then(|e| e.to_str()) != Some("toml") {
        bail!("--fit writes an overlay scenario: pass --out FITTED.toml (got {})", out.display());
    }
    let known: Vec<&str> = GROUPS.iter().chain(&ACTUATOR_GROUPS).copied().collect();
    let groups: Vec<String> = if a.params.is_empty() {
        known.iter().map(|g| g.to_string()).collect()
    } else {
        a.params.iter().map(|p| p.trim().to_string()).collect()
    };
    if let Some(bad) = groups.iter().find(|g| !known.contains(&g.as_str())) {
        bail!("--params: expected any of {}, got '{bad}'", known.join(", "));
    }
    // a SARCOS-layout file is a log without time: its rows as far apart as
    // their positions and velocities imply (the SARCOS test file: 0.1 s),
    // else at the scenario's recording rate
    let (log, period) = if crate::data::log::is_sarcos_layout(log_path) {
        let ds = crate::data::Dataset::from_path(log_path)?;
        let implied = Log::implied_period(&ds);
        let dt = implied.unwrap_or(1.0 / sc.file.data.record_rate_hz);
        let how = if implied.is_some() {
            "implied by its positions and velocities"
        } else {
            "the scenario's [data] record_rate_hz: too few moving rows to tell"
        };
        println!("{}: no time column; rows taken {dt:.4} s apart ({how})", log_path.display());
        (Log::from_dataset(&ds, dt), Some(dt))
    } else {
        (Log::read(log_path)?, None)
    };
    if log.u.is_none() && !a.params.is_empty() {
        if let Some(g) = groups.iter().find(|g| ACTUATOR_GROUPS.contains(&g.as_str())) {
            bail!(
                "--params {g}: the actuator is fitted from the command, and the log has no u1-u7: {}",
                log_path.display()
            );
        }
    }
    prepare_output(out, a.force)?;
    let side = super::generate::sidecar(out);
    prepare_output(&side, a.force)?;
    let cfg = sc.plant_config(&arm);
    // the links, the friction and the actuator on the same resamples
    let opt = FitOptions { groups, resamples: plant_fit::resamples(&log, BOOTSTRAP, sc.file.seed) };
    let plant = plant_fit::fit(&arm, &cfg, &log, &opt)
        .map_err(|m| anyhow::anyhow!("{m}: {}", log_path.display()))
        .with_context(|| format!("fitting {} to {}", scenario.display(), log_path.display()))?;
    let nl = &cfg.nonlinearity;
    let actuator = actuator_fit::fit(nl, &arm.velocity_limit(), cfg.timestep, &log, &opt.groups, &opt.resamples);
    let fit = Fitted { plant, actuator };
    let dir = std::fs::canonicalize(out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new(".")))?;
    let base = crate::scenario::relative(&dir, &std::fs::canonicalize(scenario)?);
    let text = overlay(&fit, &base.display().to_string(), scenario, log_path, sc.file.seed);
    crate::data::write_atomic(out, text.as_bytes())
        .map_err(|m| anyhow::anyhow!("cannot write {m}: {}", out.display()))?;
    let json = serde_json::json!({
        "scenario": scenario.display().to_string(),
        "log": log_path.display().to_string(),
        "seed": sc.file.seed,
        "bootstrap": BOOTSTRAP,
        "row_period_s": period,
        "fit": fit,
    });
    crate::data::write_atomic(&side, (serde_json::to_string_pretty(&json)? + "\n").as_bytes())
        .map_err(|m| anyhow::anyhow!("cannot write {m}: {}", side.display()))?;
    print!("{}", summary(&fit));
    println!("wrote {} and {}: harness run {} runs the fitted plant", out.display(), side.display(), out.display());
    Ok(ExitCode::SUCCESS)
}

/// The group's values as the overlay writes them: one per joint, with comments.
fn group_lines(fit: &Fitted, group: &str) -> String {
    let key = group.rsplit_once('.').map(|(_, k)| k).unwrap_or(group);
    let mut s = format!("{key} = [\n");
    for p in all_params(fit).filter(|p| p.group == group) {
        let v = if p.fitted { p.value } else { p.scenario };
        let what = if p.fitted {
            let spread = if p.spread.is_finite() { format!(" ± {}", figure(p.spread)) } else { String::new() };
            let note = if p.reason.is_empty() { String::new() } else { format!("; {}", p.reason) };
            format!("fitted{spread} (the scenario's {:.4}){note}", p.scenario)
        } else {
            format!("the scenario's: {} (fit {:.4})", p.reason, p.value)
        };
        let _ = writeln!(s, "  {v:.6},  # joint {}: {what}", p.joint + 1);
    }
    s + "]\n"
}

/// The overlay scenario: `base` and every fitted group.
fn overlay(fit: &Fitted, base: &str, scenario: &Path, log: &Path, seed: u64) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# harness calibrate {} --fit {}", scenario.display(), log.display());
    let _ = writeln!(
        s,
        "# {} log rows; the plant of the base at seed {seed}; each value fitted with its spread over {BOOTSTRAP}",
        fit.plant.rows
    );
    let _ =
        writeln!(s, "# block-bootstrap resamples, or the scenario's where the log cannot show it (the reason given).");
    let _ = writeln!(s, "# Least-squares condition number {:.3e}.", fit.plant.condition);
    let _ = writeln!(s, "# Joint-torque nMSE on the rows where the joint moves, %, the scenario's values -> fitted:");
    let pairs: Vec<String> = (0..NJ)
        .map(|j| format!("j{} {:.2} -> {:.2}", j + 1, fit.plant.nmse_scenario[j], fit.plant.nmse_fitted[j]))
        .collect();
    let _ = writeln!(s, "#   {}", pairs.join(", "));
    for n in fit.plant.notes.iter().chain(&fit.actuator.notes) {
        let _ = writeln!(s, "# Not fitted: {n}.");
    }
    let _ = writeln!(s, "base = {:?}\n", base);
    let _ = writeln!(s, "[robot]");
    s += &group_lines(fit, "robot.mass_scale");
    s += &group_lines(fit, "robot.armature");
    let _ = writeln!(s, "\n[friction]");
    for g in ["friction.viscous", "friction.coulomb", "friction.stribeck", "friction.stribeck_velocity"] {
        s += &group_lines(fit, g);
    }
    let act = &fit.actuator;
    if !act.params.is_empty() {
        let _ = writeln!(
            s,
            "\n# The actuator, the logged commands replayed through it: joint-torque nMSE %, the scenario's -> fitted:"
        );
        let pairs: Vec<String> =
            (0..NJ).map(|j| format!("j{} {:.2} -> {:.2}", j + 1, act.nmse_scenario[j], act.nmse_fitted[j])).collect();
        let _ = writeln!(s, "#   {}", pairs.join(", "));
    }
    let mut section = "";
    for g in ACTUATOR_GROUPS.iter().filter(|g| act.params.iter().any(|p| p.group == **g)) {
        let sec = g.rsplit_once('.').map_or("", |(sec, _)| sec);
        if sec != section {
            let _ = writeln!(s, "\n[{sec}]");
            section = sec;
        }
        s += &group_lines(fit, g);
    }
    s
}

/// A spread with three significant figures however small it is.
fn figure(x: f64) -> String {
    if x != 0.0 && x.abs() < 1e-3 {
        format!("{x:.2e}")
    } else {
        format!("{x:.4}")
    }
}

/// The link, friction and actuator parameters of a fit.
fn all_params(fit: &Fitted) -> impl Iterator<Item = &Param> {
    fit.plant.params.iter().chain(&fit.actuator.params)
}

/// The printed table: per group and joint, the scenario's value, the fit and what was kept.
fn summary(fit: &Fitted) -> String {
    let mut s = format!(
        "fitted on {} log rows (moving rows per joint: {}); condition number {:.3e}\n",
        fit.plant.rows,
        fit.plant.moving_rows.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", "),
        fit.plant.condition
    );
    let _ = writeln!(s, "{:<31} {:>6} {:>12} {:>12} {:>10}  kept", "parameter", "joint", "scenario", "fit", "spread");
    for p in all_params(fit) {
        let kept = match (p.fitted, p.reason.is_empty()) {
            (true, true) => "fitted".to_string(),
            (true, false) => format!("fitted: {}", p.reason),
            (false, _) => format!("scenario's: {}", p.reason),
        };
        let _ = writeln!(
            s,
            "{:<31} {:>6} {:>12.4} {:>12.4} {:>10}  {kept}",
            p.group,
            p.joint + 1,
            p.scenario,
            p.value,
            figure(p.spread)
        );
    }
    let nm = |v: &[f64; NJ]| v.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(" ");
    let _ = writeln!(s, "joint-torque nMSE %, scenario's values: {}", nm(&fit.plant.nmse_scenario));
    let _ = writeln!(s, "joint-torque nMSE %, fitted values:     {}", nm(&fit.plant.nmse_fitted));
    if !fit.actuator.params.is_empty() {
        let _ = writeln!(s, "actuator replay nMSE %, scenario's values: {}", nm(&fit.actuator.nmse_scenario));
        let _ = writeln!(s, "actuator replay nMSE %, fitted values:     {}", nm(&fit.actuator.nmse_fitted));
    }
    for n in fit.plant.notes.iter().chain(&fit.actuator.notes) {
        let _ = writeln!(s, "not fitted: {n}");
    }
    s
}
