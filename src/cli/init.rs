//! `harness init --urdf ARM.urdf [--tip-link L] [--base-link B] --out ARM.toml`:
//! a scenario for a user's arm. Checks the chain (7 actuated joints with
//! limits, links with mass), then writes an overlay of figure8.toml with the
//! robot's section and a training excitation, drawn references and named
//! references placed inside the arm's joint ranges (each named reference
//! built on the arm's plant, made smaller and slower until the arm reaches it), reads
//! it back, and prints the commands that run it and evaluate a model on it.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::scenario::Scenario;
use crate::sim::arm::{ChainSelect, SerialArm, NJ};

/// `harness init`'s options.
pub struct InitArgs {
    pub urdf: PathBuf,
    pub tip_link: Option<String>,
    pub base_link: Option<String>,
    pub out: PathBuf,
    pub base: PathBuf,
    pub force: bool,
}

/// A joint or link harness cannot simulate or excite, named.
fn check_usable(arm: &SerialArm) -> Result<()> {
    let src = arm.source.display();
    for j in &arm.joints {
        if !(j.lower.is_finite() && j.upper.is_finite() && j.upper - j.lower > 0.1) {
            bail!(
                "URDF joint '{}': expected position limits at least 0.1 rad apart (<limit lower upper>), got [{}, {}]: {src}",
                j.name,
                j.lower,
                j.upper
            );
        }
        if !(j.velocity > 0.0 && j.velocity.is_finite()) {
            bail!(
                "URDF joint '{}': expected a velocity limit > 0 (<limit velocity>), got {}: {src}",
                j.name,
                j.velocity
            );
        }
        if !(j.effort > 0.0 && j.effort.is_finite()) {
            bail!("URDF joint '{}': expected an effort limit > 0 (<limit effort>), got {}: {src}", j.name, j.effort);
        }
    }
    for l in &arm.links {
        if !(l.mass > 0.0 && l.mass.is_finite()) {
            bail!("URDF link '{}': expected a mass > 0 (<inertial><mass>), got {}: {src}", l.name, l.mass);
        }
        if l.inertia[..3].iter().any(|v| v.is_nan() || *v <= 0.0) {
            bail!(
                "URDF link '{}': expected positive principal inertias (ixx, iyy, izz), got {:?}: {src}",
                l.name,
                l.inertia
            );
        }
    }
    Ok(())
}

fn arr(v: &[f64; NJ]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.3}")).collect();
    format!("[{}]", parts.join(", "))
}

/// `target` seen from directory `dir` (both made absolute).
fn relative(dir: &Path, target: &Path) -> Result<PathBuf> {
    let abs = |p: &Path| std::fs::canonicalize(p).with_context(|| format!("cannot resolve {}", p.display()));
    Ok(crate::scenario::relative(&abs(dir)?, &abs(target)?))
}

/// The overlay's text: the robot, the excitation and the references placed in `arm`'s ranges.
/// `offset` moves the working posture off the middle of the ranges by that
/// share of each half-range, alternating in sign from joint to joint (the
/// middle of every range can be a stretched, singular arm).
fn overlay(a: &InitArgs, arm: &SerialArm, base: &Scenario, dir: &Path, offset: f64, named: &str) -> Result<String> {
    let mid: [f64; NJ] = std::array::from_fn(|j| 0.5 * (arm.joints[j].lower + arm.joints[j].upper));
    let half: [f64; NJ] = std::array::from_fn(|j| 0.5 * (arm.joints[j].upper - arm.joints[j].lower));
    let sign = |j: usize| if j.is_multiple_of(2) { 1.0 } else { -1.0 };
    let centre: [f64; NJ] = std::array::from_fn(|j| mid[j] + offset * sign(j) * half[j]);
    let ex = &base.file.data.excitation;
    let amplitude: [f64; NJ] = std::array::from_fn(|j| ex.amplitude.0[j].min(0.25 * half[j]));
    let jitter: [f64; NJ] = std::array::from_fn(|j| ex.centre_jitter.0[j].min(0.15 * half[j]));
    let spread: [f64; NJ] = std::array::from_fn(|j| base.file.evaluation.drawn.spread.0[j].min(0.4 * half[j]));
    // away from the training data: half a half-range from the middle, across it from the working posture
    let away = |j: usize| if offset > 0.0 { -sign(j) } else { 1.0 };
    let shifted: [f64; NJ] = std::array::from_fn(|j| mid[j] + 0.5 * half[j] * away(j));
    let name = a.out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "my_arm".into());
    let mut s = String::new();
    let _ = writeln!(s, "# harness scenario for {} ({}), written by `harness init`.", arm.name, a.urdf.display());
    let _ = writeln!(s, "# It builds on {}: the fair fight of the main job (the description off by", a.base.display());
    let _ = writeln!(s, "# a per-seed error, the identified rigid body, the preview, drawn references,");
    let _ = writeln!(s, "# every baseline and bound) on your arm. Friction, armature and the actuator");
    let _ = writeln!(s, "# effects are figure8.toml's, the SARCOS-like arm's: set yours in [friction],");
    let _ = writeln!(s, "# [robot] armature and [actuator]. `harness scenario show` lists every key.\n");
    let _ = writeln!(
        s,
        "base = {:?}  # the scenario this file builds on [path, relative to this file]",
        relative(dir, &a.base)?.display().to_string()
    );
    let _ = writeln!(s, "name = {name:?}  # name used in reports and run directories [-]");
    let _ = writeln!(s, "thresholds = []  # no gates: figure8.toml's were set on its own arm; set yours from seeds this scenario does not run (docs/gates.md) [-]\n");
    let _ = writeln!(s, "[robot]");
    let _ = writeln!(
        s,
        "urdf = {:?}  # your arm [path, relative to this file]",
        relative(dir, &a.urdf)?.display().to_string()
    );
    if let Some(b) = &a.base_link {
        let _ = writeln!(s, "base_link = {b:?}  # the link the arm starts at [-]");
    }
    if let Some(t) = &a.tip_link {
        let _ = writeln!(s, "tip_link = {t:?}  # the link it ends at; what hangs beyond is welded to it [-]");
    }
    let _ = writeln!(s, "\n[data.excitation]");
    let _ = writeln!(
        s,
        "centre = {}  # the working posture: each range's middle moved by {offset} of its half-range, alternating [rad]",
        arr(&centre)
    );
    let _ = writeln!(s, "amplitude = {}  # figure8.toml's, at most 0.25 of each half-range [rad]", arr(&amplitude));
    let _ = writeln!(s, "centre_jitter = {}  # figure8.toml's, at most 0.15 of each half-range [rad]", arr(&jitter));
    let _ = writeln!(s, "\n[evaluation.drawn]");
    let _ = writeln!(s, "centre = {}  # near the training data: the excitation's centre [rad]", arr(&centre));
    let _ = writeln!(s, "spread = {}  # figure8.toml's, at most 0.4 of each half-range [rad]", arr(&spread));
    let _ = writeln!(s, "\n[evaluation.shifted]");
    let _ = writeln!(
        s,
        "centre_at = \"given\"  # away from the training data: a quarter of each range from its middle, across from the working posture [-]"
    );
    let _ = writeln!(s, "centre = {}  # [rad]", arr(&shifted));
    let _ = writeln!(s, "spread = {}  # [rad]\n", arr(&spread));
    s.push_str(named);
    let _ = writeln!(s, "\n[[evaluation.tuning]]");
    let _ =
        writeln!(s, "keys = [\"thresholds\"]  # figure8.toml's gates were set on its own arm; none apply here [keys]");
    let _ = writeln!(s, "seeds = [107, 108, 109, 110, 111]  # the seeds figure8.toml's gates were set on [seeds]");
    let _ = writeln!(s, "how = \"figure8.toml's, on the SARCOS-like arm\"  # [-]");
    Ok(s)
}

/// figure8.toml's named references at `posture`, each made smaller and slower
/// until `arm` reaches it.
fn named_references(
    base: &Scenario,
    sc: &Scenario,
    arm: &SerialArm,
    posture: &[f64; NJ],
    spread: &[f64; NJ],
) -> Result<String> {
    let mut plant = crate::sim::plant::Plant::new(arm, sc.plant_config(arm))?;
    let rate = sc.file.controller.control_rate_hz;
    let mut s = String::new();
    for r in &base.file.evaluation.references {
        let mut r = r.clone();
        r.posture = crate::sim::settings::PerJoint(*posture);
        r.spread = crate::sim::settings::PerJoint(std::array::from_fn(|j| r.spread.0[j].min(spread[j])));
        let mut last = String::new();
        let mut ok = false;
        for _ in 0..5 {
            match crate::control::reference::build(&r, rate, &mut plant) {
                Ok(_) => {
                    ok = true;
                    break;
                }
                Err(e) => last = e.to_string(),
            }
            // smaller and slower: inside the workspace and the velocity limits
            r.width *= 0.5;
            r.height *= 0.5;
            r.spread = crate::sim::settings::PerJoint(r.spread.0.map(|x| 0.5 * x));
            r.period_s *= 1.5;
            r.move_s *= 1.5;
        }
        let name = r.name.clone().unwrap_or_default();
        if !ok {
            bail!("the named reference '{name}' is out of this arm's reach even at 1/16 of its size and 5x its duration: {last}");
        }
        let _ = writeln!(s, "[[evaluation.references]]");
        let _ = writeln!(s, "name = {name:?}  # figure8.toml's, placed in this arm's ranges [name]");
        let _ = writeln!(s, "kind = {:?}  # [-]", r.kind);
        if r.kind == "point_to_point" {
            let _ = writeln!(
                s,
                "moves = {}  # [-]\nmove_s = {}  # [s]\nrest_s = {}  # [s]\nseed = {}  # [-]",
                r.moves, r.move_s, r.rest_s, r.seed
            );
            let _ = writeln!(s, "spread = {}  # [rad]", arr(&r.spread.0));
        } else {
            let _ = writeln!(
                s,
                "width = {:.4}  # [m]\nheight = {:.4}  # [m]\nplane_rpy = {:?}  # [rad]",
                r.width, r.height, r.plane_rpy
            );
            let _ = writeln!(
                s,
                "period_s = {}  # [s]\ncycles = {}  # [-]\nramp_s = {}  # [s]",
                r.period_s, r.cycles, r.ramp_s
            );
        }
        let _ = writeln!(s, "posture = {}  # [rad]\n", arr(&r.posture.0));
    }
    Ok(s)
}

pub fn cmd_init(a: &InitArgs) -> Result<()> {
    let chain = ChainSelect { base_link: a.base_link.clone(), tip_link: a.tip_link.clone() };
    let arm = SerialArm::from_path_chain(&a.urdf, &chain)?;
    check_usable(&arm)?;
    let base = Scenario::from_path(&a.base).context(
        "the scenario to build on (--base, default scenarios/figure8.toml, relative to the working directory)",
    )?;
    super::prepare_output(&a.out, a.force)?;
    let dir = match a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from("."),
    };
    // the references need the arm's plant, so the overlay is read twice: without them, then whole
    // (the first working posture from which the arm reaches every named reference is kept)
    let mut found = None;
    let mut last = None;
    for offset in [0.0, 0.3, -0.3, 0.5, -0.5] {
        let first = overlay(a, &arm, &base, &dir, offset, "")?;
        let sc = Scenario::from_str_at(&first, &a.out).context("the scenario harness init wrote")?;
        let centre: [f64; NJ] = sc.file.data.excitation.centre.0;
        match named_references(&base, &sc, &arm, &centre, &sc.file.evaluation.drawn.spread.0) {
            Ok(named) => {
                found = Some((offset, named));
                break;
            }
            Err(e) => last = Some(e),
        }
    }
    let Some((offset, named)) = found else {
        let e = last.expect("a posture was tried");
        return Err(e.context("from no working posture tried (each range's middle, moved by 0.3 and 0.5 of its half-range) does the arm reach every named reference"));
    };
    let text = overlay(a, &arm, &base, &dir, offset, &named)?;
    let sc = Scenario::from_str_at(&text, &a.out).context("the scenario harness init wrote")?;
    sc.check_against(&arm)?;
    crate::data::write_atomic(&a.out, text.as_bytes()).map_err(|e| anyhow::anyhow!("{e}: {}", a.out.display()))?;
    let out = a.out.display();
    println!(
        "wrote {out}: {} ({} joints, {:.1} kg of links), a scenario built on {}",
        arm.name,
        NJ,
        arm.links.iter().map(|l| l.mass).sum::<f64>(),
        a.base.display()
    );
    println!("run it:                harness run {out}");
    println!("evaluate your model:   harness export {out} --out export   # then add a [[models.external]] entry (docs/usage.md) and run it again");
    Ok(())
}
