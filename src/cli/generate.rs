//! `harness generate`: training data from the simulated arm into a CSV.
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::{load, prepare_output, Progress};
use crate::data::generate::{generate_with_exact, rigid_body_nmse, GenerateOptions};
use crate::data::{self, Dataset, NJ};
use crate::sim::plant::Plant;

#[allow(clippy::too_many_arguments)]
pub(super) fn cmd_generate(
    scenario: &Path,
    out: &Path,
    rows: Option<usize>,
    seed: Option<u64>,
    sarcos: Option<&Path>,
    force: bool,
    rrd: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let (sc, arm) = load(scenario)?;
    let recorder = rrd.map(crate::report::record::Recorder::create).transpose()?;
    // fail before minutes of simulation if the output cannot be written
    prepare_output(out, force)?;
    let sarcos_path = data::locate_sarcos(sarcos, sc.sarcos.as_deref())?;
    let rows = rows.unwrap_or(sc.file.data.rows);
    if rows == 0 {
        bail!("--rows must be at least 1");
    }
    let seed = seed.unwrap_or(sc.file.seed);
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
        "wrote {} rows ({} episodes, {:.1} s of simulated time) in {:.2} s: {}",
        ds.len(),
        ds.episode.last().map(|e| e + 1).unwrap_or(0),
        ds.len() as f64 / sc.file.data.record_rate_hz,
        secs,
        out.display()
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
