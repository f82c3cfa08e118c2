//! Command line: clap subcommands turned into calls of the library.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};

use crate::data::{self, Dataset, NIN};
use crate::generate::{generate, GenerateOptions};
use crate::nonlinear::Nonlinearity;
use crate::plant::{Plant, PlantConfig};
use crate::robot::{SerialArm, NJ};
use crate::scenario::Scenario;

#[derive(Parser, Debug)]
#[command(
    name = "harness",
    version,
    about = "Evaluate learned inverse-dynamics models in closed loop on a simulated SARCOS-like arm"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Generate inverse-dynamics training data (28-column SARCOS layout CSV).
    Generate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output CSV (q 1-7, qd 1-7, qdd 1-7, commanded torque 1-7; no header).
        #[arg(long)]
        out: PathBuf,
        /// Rows to generate (default: the scenario's data.rows).
        #[arg(long)]
        rows: Option<usize>,
        /// Seed (default: the scenario's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// SARCOS file or directory for the comparison table (else [sarcos] path or HARNESS_SARCOS).
        #[arg(long)]
        sarcos: Option<PathBuf>,
        /// Replace an existing output file.
        #[arg(long)]
        force: bool,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Benchmarks that print numbers (plant steps per second, generation time).
    Bench {
        /// Scenario file (TOML).
        #[arg(default_value = "scenarios/figure8.toml")]
        scenario: PathBuf,
        /// Rows for the generation benchmark.
        #[arg(long, default_value_t = 44_484)]
        rows: usize,
    },
}

/// Parses the command line and runs it. `Ok` carries the exit code.
pub fn run() -> Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Generate {
            scenario,
            out,
            rows,
            seed,
            sarcos,
            force,
            quiet,
        } => {
            cmd_generate(&scenario, &out, rows, seed, sarcos.as_deref(), force, quiet)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench { scenario, rows } => {
            cmd_bench(&scenario, rows)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Loads the scenario and its arm, checked against each other.
pub fn load(scenario: &Path) -> Result<(Scenario, SerialArm)> {
    let sc = Scenario::from_path(scenario)?;
    let arm = SerialArm::from_path(&sc.urdf)?;
    sc.check_against(&arm)?;
    Ok((sc, arm))
}

/// Progress output: a rewritten line on a terminal, plain lines otherwise.
pub struct Progress {
    quiet: bool,
    tty: bool,
    last_line: Instant,
}

impl Progress {
    pub fn new(quiet: bool) -> Progress {
        Progress {
            quiet,
            tty: std::io::stderr().is_terminal(),
            last_line: Instant::now(),
        }
    }
    pub fn update(&mut self, what: &str, done: usize, total: usize) {
        if self.quiet {
            return;
        }
        let pct = 100.0 * done as f64 / total.max(1) as f64;
        if self.tty {
            eprint!("\r{what}: {done}/{total} ({pct:.0}%)   ");
            if done >= total {
                eprintln!();
            }
        } else if done >= total || self.last_line.elapsed().as_secs_f64() > 5.0 {
            eprintln!("{what}: {done}/{total} ({pct:.0}%)");
            self.last_line = Instant::now();
        }
    }
}

fn cmd_generate(
    scenario: &Path,
    out: &Path,
    rows: Option<usize>,
    seed: Option<u64>,
    sarcos: Option<&Path>,
    force: bool,
    quiet: bool,
) -> Result<()> {
    let (sc, arm) = load(scenario)?;
    if out.exists() && !force {
        bail!(
            "output exists (pass --force to replace it): {}",
            out.display()
        );
    }
    if out.is_dir() {
        bail!("output is a directory: {}", out.display());
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    }
    // fail before minutes of simulation if the output cannot be written
    drop(
        data::temp_beside(out)
            .map_err(|m| anyhow::anyhow!("cannot write output: {m}: {}", out.display()))?,
    );
    let sarcos_path = data::locate_sarcos(sarcos, sc.sarcos.as_deref())?;
    let rows = rows.unwrap_or(sc.file.data.rows);
    if rows == 0 {
        bail!("--rows must be at least 1");
    }
    let seed = seed.unwrap_or(sc.file.seed);
    let mut plant = Plant::new(&arm, PlantConfig::from_scenario(&sc, &arm))?;
    let t0 = Instant::now();
    let mut prog = Progress::new(quiet);
    let ds = generate(
        &sc,
        &mut plant,
        &GenerateOptions { rows, seed },
        &mut |d, t| prog.update("generating rows", d, t),
    )
    .with_context(|| format!("generating data for {}", sc.path.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    ds.write_csv(out)?;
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
    print!(
        "{}",
        std_table(&ds, reference.as_ref().map(|(p, d)| (p.as_path(), d)))
    );
    println!(
        "nominal rigid-body model on these rows, torque nMSE %: {}  mean {:.2}",
        rb.iter()
            .map(|v| format!("{v:.2}"))
            .collect::<Vec<_>>()
            .join(" "),
        crate::metrics::mean(&rb)
    );
    Ok(())
}

/// Torque nMSE (%) of the nominal rigid-body model on a dataset, per joint.
pub fn rigid_body_nmse(plant: &mut Plant, ds: &Dataset) -> [f64; NJ] {
    let mut pred = Vec::with_capacity(ds.targets.len());
    let mut tau = [0.0; NJ];
    for i in 0..ds.len() {
        let x = ds.input(i);
        let (q, qd, qdd) = split_input(x);
        plant.rigid_body_inverse(&q, &qd, &qdd, &mut tau);
        pred.extend_from_slice(&tau);
    }
    let var = crate::metrics::variance_per_joint(&ds.targets);
    crate::metrics::nmse_percent(&pred, &ds.targets, &var)
}

/// Splits a 21-value input row into q, qd, qdd.
pub fn split_input(x: &[f64]) -> ([f64; NJ], [f64; NJ], [f64; NJ]) {
    assert_eq!(x.len(), NIN);
    (
        std::array::from_fn(|j| x[j]),
        std::array::from_fn(|j| x[NJ + j]),
        std::array::from_fn(|j| x[2 * NJ + j]),
    )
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
            let _ = writeln!(
                s,
                "standard deviation per joint (no SARCOS file for comparison: {})",
                data::SARCOS_HOWTO
            );
        }
    }
    let _ = writeln!(
        s,
        "{:<14}{}",
        "signal",
        (1..=NJ)
            .map(|j| format!("{:>22}", format!("joint {j}")))
            .collect::<String>()
    );
    for (k, (name, unit)) in [
        ("q", "rad"),
        ("qd", "rad/s"),
        ("qdd", "rad/s²"),
        ("torque", "N m"),
    ]
    .iter()
    .enumerate()
    {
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

fn cmd_bench(scenario: &Path, rows: usize) -> Result<()> {
    let (sc, arm) = load(scenario)?;
    println!(
        "harness {} bench, MuJoCo {} ({})",
        crate::VERSION,
        crate::mujoco::version_string(),
        sc.path.display()
    );
    let steps = 200_000u64;
    for (label, nl) in [
        (
            "bare rigid body (no friction/actuator model)",
            Nonlinearity::none(),
        ),
        (
            "with friction + actuator model",
            Nonlinearity::from_scenario(&sc, &arm),
        ),
    ] {
        let mut cfg = PlantConfig::from_scenario(&sc, &arm);
        cfg.nonlinearity = nl;
        let mut plant = Plant::new(&arm, cfg)?;
        let q0: [f64; NJ] = sc.file.data.excitation.centre.0;
        plant.reset(&q0, &[0.0; NJ]);
        let mut g = [0.0; NJ];
        plant.rigid_body_inverse(&q0, &[0.0; NJ], &[0.0; NJ], &mut g);
        let t0 = Instant::now();
        for _ in 0..steps {
            // gravity compensation plus a PD hold keeps the arm in range
            let q = plant.q();
            let qd = plant.qd();
            let u: [f64; NJ] = std::array::from_fn(|j| g[j] + 50.0 * (q0[j] - q[j]) - 2.0 * qd[j]);
            plant.step(&u)?;
        }
        let s = t0.elapsed().as_secs_f64();
        println!(
            "plant step, {label}: {:.0} steps/s ({:.2} µs/step)",
            steps as f64 / s,
            1e6 * s / steps as f64
        );
    }
    let mut plant = Plant::new(&arm, PlantConfig::from_scenario(&sc, &arm))?;
    let t0 = Instant::now();
    let ds = generate(
        &sc,
        &mut plant,
        &GenerateOptions {
            rows,
            seed: sc.file.seed,
        },
        &mut |_, _| {},
    )?;
    let s = t0.elapsed().as_secs_f64();
    println!(
        "generate {} rows ({:.0} s simulated, PD + rigid-body feedforward at {} Hz): {:.2} s",
        ds.len(),
        ds.len() as f64 / sc.file.data.record_rate_hz,
        sc.file.data.control_rate_hz,
        s
    );
    Ok(())
}
