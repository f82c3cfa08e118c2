//! `harness generate`: training data from the simulated arm into a CSV.
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::{load, prepare_output, Progress};
use crate::data::generate::{generate_with_exact, rigid_body_nmse, GenerateOptions};
use crate::data::sensors::Target;
use crate::data::{self, Dataset, NJ};
use crate::sim::plant::Plant;

/// `harness generate`'s options.
pub(super) struct GenerateArgs {
    pub out: PathBuf,
    pub log: bool,
    pub target: Option<String>,
    pub rows: Option<usize>,
    pub seed: Option<u64>,
    pub sarcos: Option<PathBuf>,
    pub force: bool,
    pub rrd: Option<PathBuf>,
    pub quiet: bool,
}

/// The scenario's `[data] target`, or `flag` when given (checked).
pub(super) fn target_of(sc: &mut crate::scenario::Scenario, flag: Option<&str>) -> Result<Target> {
    if let Some(t) = flag {
        if Target::parse(t).is_none() {
            bail!("--target: expected command or joint_torque, got '{t}'");
        }
        sc.file.data.target = t.to_string();
    }
    Ok(sc.file.data.target())
}

/// The sidecar of a generated CSV: `OUT.json`.
pub fn sidecar(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

pub(super) fn cmd_generate(scenario: &Path, a: &GenerateArgs) -> Result<()> {
    if a.log {
        return cmd_log(scenario, a);
    }
    let (out, rows, seed, quiet) = (a.out.as_path(), a.rows, a.seed, a.quiet);
    let (mut sc, arm) = load(scenario)?;
    let target = target_of(&mut sc, a.target.as_deref())?;
    let recorder = a.rrd.as_deref().map(crate::report::record::Recorder::create).transpose()?;
    // fail before minutes of simulation if the output cannot be written
    prepare_output(out, a.force)?;
    let side = sidecar(out);
    prepare_output(&side, a.force)?;
    let sarcos_path = data::locate_sarcos(a.sarcos.as_deref(), sc.sarcos.as_deref())?;
    let rows = rows.unwrap_or(sc.file.data.rows);
    if rows == 0 {
        bail!("--rows must be at least 1");
    }
    // the scenario's seed: the description's error is drawn from it too, as in `harness run`
    let seed = seed.unwrap_or(sc.file.seed);
    sc.file.seed = seed;
    let mut plant = Plant::new(&arm, sc.plant_config(&arm))?;
    let t0 = Instant::now();
    let mut prog = Progress::new(quiet);
    let (ds, exact_qdd) =
        generate_with_exact(&sc.file.data, &mut plant, &GenerateOptions { rows, seed }, &mut |d, t| {
            prog.update("generating rows", d, t)
        })
        .with_context(|| format!("generating data for {}", sc.path.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    ds.write_csv(out)?;
    let manifest = serde_json::json!({
        "harness_version": crate::VERSION,
        "scenario": sc.path.display().to_string(),
        "scenario_sha256": crate::learn::cache::sha256_hex(sc.text.as_bytes()),
        "seed": seed,
        "rows": ds.len(),
        "record_rate_hz": sc.file.data.record_rate_hz,
        "target": target.name(),
        "columns": columns_note(target),
    });
    data::write_atomic(&side, (serde_json::to_string_pretty(&manifest)? + "\n").as_bytes())
        .map_err(|m| anyhow::anyhow!("cannot write {}: {m}", side.display()))?;
    if let Some(r) = recorder {
        r.text(crate::report::record::DOC_SCENARIO, &sc.text, false)?;
        r.dataset(&arm, &ds)?;
        r.blueprint(crate::report::blueprint::dataset())?;
        r.finish()?;
    }
    let rb = rigid_body_nmse(&mut plant, &ds);
    let reference = match &sarcos_path {
        Some(p) => Some((p.clone(), Dataset::from_path(p)?)),
        None => None,
    };
    println!(
        "wrote {} rows ({} episodes, {:.1} s of simulated time, target {}) in {:.2} s: {} and {}",
        ds.len(),
        ds.episode.last().map(|e| e + 1).unwrap_or(0),
        ds.len() as f64 / sc.file.data.record_rate_hz,
        target.name(),
        secs,
        out.display(),
        side.display()
    );
    print!("{}", std_table(&ds, reference.as_ref().map(|(p, d)| (p.as_path(), d))));
    let measured: Vec<f64> = (0..ds.len()).flat_map(|i| ds.input(i)[2 * NJ..].to_vec()).collect();
    let err = crate::data::metrics::nmse_percent(
        &measured,
        &exact_qdd,
        &crate::data::metrics::variance_per_joint(&exact_qdd),
    );
    println!(
        "recorded qdd ({}) against the exact acceleration, nMSE %: {}  mean {:.2}",
        if sc.file.data.sensors.differentiated() {
            let se = &sc.file.data.sensors;
            if se.zero_phase() {
                format!("differentiated from measured velocity, {} Hz zero-phase low-pass", se.cutoff_hz)
            } else {
                format!("differentiated from measured velocity, {} Hz causal low-pass", se.cutoff_hz)
            }
        } else {
            "exact".to_string()
        },
        err.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(" "),
        crate::data::metrics::mean(&err)
    );
    println!(
        "nominal rigid-body model on these rows, torque nMSE %: {}  mean {:.2}",
        rb.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(" "),
        crate::data::metrics::mean(&rb)
    );
    Ok(())
}

/// `harness generate --log`: a robot log of the simulated arm (docs/logs.md),
/// every column: the recorded q, qd, qdd (the scenario's sensors), the
/// command u sent, the joint-torque sensor's tau, one segment per episode.
fn cmd_log(scenario: &Path, a: &GenerateArgs) -> Result<()> {
    if a.target.is_some() || a.rrd.is_some() {
        bail!("--log writes both the command and the joint torque and no recording: drop --target and --rrd");
    }
    let (mut sc, arm) = load(scenario)?;
    prepare_output(&a.out, a.force)?;
    let side = sidecar(&a.out);
    prepare_output(&side, a.force)?;
    let rows = a.rows.unwrap_or(sc.file.data.rows);
    if rows < crate::data::log::MIN_ROWS {
        bail!("--rows: a log needs at least {} rows, got {rows}", crate::data::log::MIN_ROWS);
    }
    let seed = a.seed.unwrap_or(sc.file.seed);
    sc.file.seed = seed;
    sc.file.data.target = "joint_torque".into();
    let mut plant = Plant::new(&arm, sc.plant_config(&arm))?;
    let mut prog = Progress::new(a.quiet);
    let g = crate::data::generate::generate_recorded(
        &sc.file.data,
        &mut plant,
        &GenerateOptions { rows, seed },
        &mut |d, t| prog.update("generating rows", d, t),
    )
    .with_context(|| format!("generating a log for {}", sc.path.display()))?;
    let (ds, n) = (&g.ds, g.ds.len());
    let mut log = crate::data::log::Log::from_dataset(ds, 1.0 / sc.file.data.record_rate_hz);
    log.u = Some((0..n).map(|i| std::array::from_fn(|j| g.command[i * NJ + j])).collect());
    log.write(&a.out)?;
    let manifest = serde_json::json!({
        "harness_version": crate::VERSION,
        "scenario": sc.path.display().to_string(),
        "scenario_sha256": crate::learn::cache::sha256_hex(sc.text.as_bytes()),
        "seed": seed,
        "rows": n,
        "record_rate_hz": sc.file.data.record_rate_hz,
        "columns": "t (s); q1-7, qd1-7, qdd1-7 as the scenario's sensors record them ([data.noise], [data.sensors]); \
                    u1-7 the command sent (N m); tau1-7 the joint-torque sensor ([actuator.torque_sensor], \
                    [data.noise] joint_torque; N m); segment: the episode (docs/logs.md)",
    });
    data::write_atomic(&side, (serde_json::to_string_pretty(&manifest)? + "\n").as_bytes())
        .map_err(|m| anyhow::anyhow!("cannot write {}: {m}", side.display()))?;
    println!(
        "wrote a log of {n} rows ({} segments, {:.1} s, every column): {} and {}",
        ds.episode.last().map(|e| e + 1).unwrap_or(0),
        n as f64 / sc.file.data.record_rate_hz,
        a.out.display(),
        side.display()
    );
    Ok(())
}

/// What the 28 columns of a row hold for `target`.
pub fn columns_note(target: Target) -> String {
    let t = match target {
        Target::Command => "commanded torque 1-7 (N m)",
        Target::JointTorque => "joint torque 1-7 as the torque sensor reads it ([actuator.torque_sensor], N m)",
    };
    format!("q 1-7 (rad), qd 1-7 (rad/s), qdd 1-7 (rad/s^2), {t}: the SARCOS layout, no header")
}

/// The per-joint standard deviation table, next to a SARCOS reference when given.
pub fn std_table(ds: &Dataset, sarcos: Option<(&Path, &Dataset)>) -> String {
    use std::fmt::Write as _;
    let ours = ds.column_std();
    let theirs = sarcos.map(|(_, d)| d.column_std());
    let mut s = String::new();
    match sarcos {
        Some((p, d)) => {
            let _ = writeln!(
                s,
                "standard deviation per joint: generated / SARCOS sample ({} rows, {}) / ratio",
                d.len(),
                p.display()
            );
        }
        None => {
            let _ = writeln!(s, "standard deviation per joint (no SARCOS file for comparison: {})", data::SARCOS_HOWTO);
        }
    }
    let _ = writeln!(
        s,
        "{:<14}{}",
        "signal",
        (1..=NJ).map(|j| format!("{:>22}", format!("joint {j}"))).collect::<String>()
    );
    for (k, (name, unit)) in [("q", "rad"), ("qd", "rad/s"), ("qdd", "rad/s²"), ("torque", "N m")].iter().enumerate() {
        let _ = write!(s, "{:<14}", format!("{name} [{unit}]"));
        for j in 0..NJ {
            let c = k * NJ + j;
            let cell = match &theirs {
                Some(t) => format!("{:.2}/{:.2}/{:.2}", ours[c], t[c], ours[c] / t[c]),
                None => format!("{:.3}", ours[c]),
            };
            let _ = write!(s, "{cell:>22}");
        }
        let _ = writeln!(s);
    }
    s
}
