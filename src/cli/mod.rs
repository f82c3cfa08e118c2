//! Command line: clap subcommands turned into calls of the library.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};

use crate::data::{self, Dataset, SplitKind, NIN};
use crate::eval::offline::{evaluate, EvalConfig};
use crate::data::generate::{generate, GenerateOptions};
use crate::learn::params::WidthInit;
use crate::learn::{FitData, FittedModel, ModelKind, ModelParams};
use crate::sim::effects::Nonlinearity;
use crate::sim::plant::{Plant, PlantConfig};
use crate::sim::arm::{SerialArm, NJ};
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
    /// The main job: generate data, fit the models, track the reference with every
    /// controller, report; exit code 0 when every threshold holds, 1 when one fails.
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Run directory (default: [output] dir, else runs/<scenario name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// SARCOS file or directory (else [sarcos] path or HARNESS_SARCOS).
        #[arg(long)]
        sarcos: Option<PathBuf>,
        /// Replace an existing run directory.
        #[arg(long)]
        force: bool,
        /// Rerun recording to write (default: [output] recording_path, else OUT/recording.rrd).
        #[arg(long)]
        rrd: Option<PathBuf>,
        /// Write no recording.
        #[arg(long)]
        no_rrd: bool,
        #[arg(long, short)]
        quiet: bool,
    },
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
        /// Also write the data as a Rerun recording.
        #[arg(long)]
        rrd: Option<PathBuf>,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Fit one model on a SARCOS-layout file (.mat or 28-column CSV); 5 % of the rows validate.
    Fit {
        /// Training data.
        #[arg(long)]
        data: PathBuf,
        /// linear, rbf, svr, tucker, parafac or tucker_shared.
        #[arg(long)]
        model: String,
        /// Model file to write.
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[command(flatten)]
        hyper: HyperArgs,
        #[arg(long)]
        force: bool,
        #[arg(long, short)]
        quiet: bool,
    },
    /// Predict torques for every row of a SARCOS-layout file; writes a 7-column CSV.
    Predict {
        /// Model file from `harness fit`.
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        force: bool,
    },
    /// The paper's Table 1 (and, with --ranks, Figure 2) on SARCOS data.
    Sarcos {
        /// SARCOS file or directory (else HARNESS_SARCOS).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Number of repeated splits.
        #[arg(long, default_value_t = 10)]
        splits: usize,
        /// random (the paper's) or contiguous (train and test are different time segments).
        #[arg(long, default_value = "random")]
        split: String,
        /// Comma-separated model kinds.
        #[arg(long, value_delimiter = ',', default_value = "linear,rbf,svr,tucker,parafac")]
        models: Vec<String>,
        /// Ranks for the nMSE-against-rank figure (Tucker and PARAFAC), comma-separated.
        #[arg(long, value_delimiter = ',')]
        ranks: Vec<usize>,
        /// Output directory for sarcos.csv, sarcos.json (and rank.csv, rank.png).
        #[arg(long, default_value = "runs/sarcos")]
        out: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[command(flatten)]
        hyper: HyperArgs,
        /// Replace existing outputs in the directory.
        #[arg(long)]
        force: bool,
        /// Also write predicted against true torques of the first split as a Rerun recording.
        #[arg(long)]
        rrd: Option<PathBuf>,
        #[arg(long, short)]
        quiet: bool,
    },
    /// Benchmarks that print numbers.
    Bench {
        /// plant (steps per second, generation time), fit (Tucker rank 30 on the SARCOS
        /// training part), predict (one 7-joint sample per model), or all.
        #[arg(default_value = "all")]
        what: String,
        /// Scenario file (TOML).
        #[arg(long, default_value = "scenarios/figure8.toml")]
        scenario: PathBuf,
        /// Rows for the generation benchmark.
        #[arg(long, default_value_t = 44_484)]
        rows: usize,
        /// SARCOS data for the fit and predict benchmarks (else HARNESS_SARCOS).
        #[arg(long)]
        data: Option<PathBuf>,
    },
}

/// Hyperparameters settable on the command line (they override the scenario's `[models]`).
#[derive(clap::Args, Debug, Default, Clone)]
pub struct HyperArgs {
    /// Scenario whose [models.<kind>] sections give the hyperparameters.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Rank of every mode (tucker, parafac, tucker_shared).
    #[arg(long)]
    pub rank: Option<usize>,
    /// Ranks per mode, e.g. 30,30,10 (tucker, tucker_shared).
    #[arg(long, value_delimiter = ',')]
    pub mode_ranks: Option<Vec<usize>>,
    /// Adam step size (tensor models, rbf).
    #[arg(long)]
    pub learning_rate: Option<f64>,
    #[arg(long)]
    pub epochs: Option<usize>,
    #[arg(long)]
    pub batch_size: Option<usize>,
    #[arg(long)]
    pub patience: Option<usize>,
    /// identity (the paper) or spread (tensor models).
    #[arg(long)]
    pub width_init: Option<String>,
    /// L2 penalty on the core (tensor models).
    #[arg(long)]
    pub core_l2: Option<f64>,
    /// Modes with affine terms [1, x] in their basis, e.g. "3" or "1,3" (1 positions,
    /// 2 velocities, 3 accelerations; Tucker); "none" for none.
    #[arg(long)]
    pub linear_terms: Option<String>,
    /// RBF centres.
    #[arg(long)]
    pub centres: Option<usize>,
    /// SVR penalty C.
    #[arg(long)]
    pub c: Option<f64>,
    /// SVR tube width ε (standardised units).
    #[arg(long)]
    pub epsilon: Option<f64>,
    /// SVR kernel γ (standardised inputs).
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Linear ridge penalty.
    #[arg(long)]
    pub ridge: Option<f64>,
    /// Worker threads (0 = all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl HyperArgs {
    /// The parameters of `kind`: scenario (or defaults), then the flags.
    pub fn params(&self, kind: ModelKind) -> Result<ModelParams> {
        let base = match &self.scenario {
            Some(p) => Scenario::from_path(p)?.file.models.params(kind),
            None => ModelParams::default_for(kind),
        };
        let mut mp = base;
        match &mut mp {
            ModelParams::Linear(p) => {
                if let Some(v) = self.ridge {
                    p.ridge = v;
                }
            }
            ModelParams::Rbf(p) => {
                set(&mut p.centres, self.centres);
                set(&mut p.learning_rate, self.learning_rate);
                set(&mut p.max_epochs, self.epochs);
                set(&mut p.batch_size, self.batch_size);
                set(&mut p.patience, self.patience);
                set(&mut p.threads, self.threads);
            }
            ModelParams::Svr(p) => {
                set(&mut p.c, self.c);
                set(&mut p.epsilon, self.epsilon);
                if self.gamma.is_some() {
                    p.gamma = self.gamma;
                }
                set(&mut p.threads, self.threads);
            }
            ModelParams::Tensor(k, p) => {
                if self.rank.is_some() {
                    p.rank = self.rank;
                    p.ranks = None;
                }
                if let Some(r) = &self.mode_ranks {
                    if *k == ModelKind::Parafac {
                        // PARAFAC has a single rank; --mode-ranks is for Tucker
                    } else if r.len() != 3 {
                        bail!("--mode-ranks takes three ranks (positions, velocities, accelerations), got {}", r.len());
                    } else {
                        p.ranks = Some([r[0], r[1], r[2]]);
                    }
                }
                set(&mut p.learning_rate, self.learning_rate);
                set(&mut p.max_epochs, self.epochs);
                set(&mut p.batch_size, self.batch_size);
                set(&mut p.patience, self.patience);
                if self.core_l2.is_some() {
                    p.core_l2 = self.core_l2;
                }
                if let Some(l) = &self.linear_terms {
                    let mut f = [false; 3];
                    if l != "none" {
                        for part in l.split(',') {
                            match part.trim() {
                                "1" => f[0] = true,
                                "2" => f[1] = true,
                                "3" => f[2] = true,
                                other => bail!("--linear-terms: expected modes 1, 2, 3 or none, got '{other}'"),
                            }
                        }
                    }
                    p.linear_terms = Some(f);
                }
                set(&mut p.threads, self.threads);
                if let Some(w) = &self.width_init {
                    p.width_init = match w.as_str() {
                        "identity" => WidthInit::Identity,
                        "spread" => WidthInit::Spread,
                        other => bail!("--width-init: expected identity or spread, got '{other}'"),
                    };
                }
            }
        }
        mp.check().map_err(|e| {
            anyhow::anyhow!(
                "{e} (from the command line{})",
                self.scenario.as_ref().map(|p| format!(" or {}", p.display())).unwrap_or_default()
            )
        })?;
        Ok(mp)
    }
}

fn set<T>(slot: &mut T, v: Option<T>) {
    if let Some(v) = v {
        *slot = v;
    }
}

fn parse_kind(s: &str) -> Result<ModelKind> {
    ModelKind::parse(s).ok_or_else(|| {
        anyhow::anyhow!(
            "unknown model '{s}'; expected one of {}",
            ModelKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
        )
    })
}

/// Parses the command line and runs it. `Ok` carries the exit code.
pub fn run() -> Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { scenario, out, sarcos, force, rrd, no_rrd, quiet } => {
            let (sc, arm) = load(&scenario)?;
            let prog = TrainProgress::new(quiet);
            let opt = crate::eval::run::RunOptions { out, rrd, no_rrd, force, sarcos, quiet };
            let o = crate::eval::run::run(&sc, &arm, &opt, Some(&|p| prog.report(p)))?;
            prog.line("");
            print!("{}", crate::eval::run::table(&o.report));
            println!(
                "{} in {:.1} s; wrote {}",
                if o.pass { "PASS" } else { "FAIL" },
                o.report["timing_s"]["total"].as_f64().unwrap_or(0.0),
                o.dir.display()
            );
            return Ok(if o.pass { ExitCode::SUCCESS } else { ExitCode::from(1) });
        }
        Command::Generate { scenario, out, rows, seed, sarcos, force, rrd, quiet } => {
            cmd_generate(&scenario, &out, rows, seed, sarcos.as_deref(), force, rrd.as_deref(), quiet)?;
        }
        Command::Fit { data, model, out, seed, hyper, force, quiet } => {
            cmd_fit(&data, &model, &out, seed, &hyper, force, quiet)?
        }
        Command::Predict { model, data, out, force } => cmd_predict(&model, &data, &out, force)?,
        Command::Sarcos { data, splits, split, models, ranks, out, seed, hyper, force, rrd, quiet } => cmd_sarcos(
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
        )?,
        Command::Bench { what, scenario, rows, data } => cmd_bench(&what, &scenario, rows, data.as_deref())?,
    }
    Ok(ExitCode::SUCCESS)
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
        Progress { quiet, tty: std::io::stderr().is_terminal(), last_line: Instant::now() }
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

#[allow(clippy::too_many_arguments)]
fn cmd_generate(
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
    let recorder = rrd.map(crate::eval::record::Recorder::create).transpose()?;
    // fail before minutes of simulation if the output cannot be written
    prepare_output(out, force)?;
    let sarcos_path = data::locate_sarcos(sarcos, sc.sarcos.as_deref())?;
    let rows = rows.unwrap_or(sc.file.data.rows);
    if rows == 0 {
        bail!("--rows must be at least 1");
    }
    let seed = seed.unwrap_or(sc.file.seed);
    let mut plant = Plant::new(&arm, PlantConfig::from_scenario(&sc, &arm))?;
    let t0 = Instant::now();
    let mut prog = Progress::new(quiet);
    let ds =
        generate(&sc, &mut plant, &GenerateOptions { rows, seed }, &mut |d, t| prog.update("generating rows", d, t))
            .with_context(|| format!("generating data for {}", sc.path.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    ds.write_csv(out)?;
    if let Some(r) = recorder {
        r.text(crate::eval::record::DOC_SCENARIO, &sc.text, false)?;
        r.dataset(&arm, &ds)?;
        r.finish()?;
    }
    let rb = plant.rigid_body_nmse(&ds);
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

/// Refuses to replace an existing file unless `force`; creates the parent directory.
fn prepare_output(out: &Path, force: bool) -> Result<()> {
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

/// Training progress on stderr: one rewritten line on a terminal (with a bar),
/// plain lines every few seconds otherwise.
pub struct TrainProgress {
    quiet: bool,
    tty: bool,
    last: std::sync::Mutex<Instant>,
}

impl TrainProgress {
    pub fn new(quiet: bool) -> TrainProgress {
        TrainProgress { quiet, tty: std::io::stderr().is_terminal(), last: std::sync::Mutex::new(Instant::now()) }
    }
    pub fn report(&self, p: &crate::learn::Progress) {
        if self.quiet {
            return;
        }
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let every = if self.tty { 0.1 } else { 5.0 };
        if last.elapsed().as_secs_f64() < every {
            return;
        }
        *last = Instant::now();
        let who = match p.joint {
            Some(j) => format!("{} joint {}", p.model, j + 1),
            None => p.model.to_string(),
        };
        let frac = p.epoch as f64 / p.max_epochs.max(1) as f64;
        if self.tty {
            let n = (frac * 20.0).round() as usize;
            eprint!(
                "\r{who:<20} [{}{}] epoch {:>4}/{:<4} loss {:.4}  val nMSE {:.2} %   ",
                "#".repeat(n.min(20)),
                " ".repeat(20 - n.min(20)),
                p.epoch,
                p.max_epochs,
                p.loss,
                p.val_nmse
            );
        } else {
            eprintln!("{who}: epoch {}/{} loss {:.4} val nMSE {:.2} %", p.epoch, p.max_epochs, p.loss, p.val_nmse);
        }
    }
    pub fn line(&self, msg: &str) {
        if self.quiet {
            return;
        }
        if self.tty {
            eprint!("\r\x1b[K");
        }
        eprintln!("{msg}");
    }
}

#[allow(clippy::too_many_arguments)]
fn cmd_fit(
    data_path: &Path,
    model: &str,
    out: &Path,
    seed: u64,
    hyper: &HyperArgs,
    force: bool,
    quiet: bool,
) -> Result<()> {
    let kind = parse_kind(model)?;
    let params = hyper.params(kind)?;
    prepare_output(out, force)?;
    let ds = Dataset::from_path(data_path)?;
    let sp = data::split(ds.len(), SplitKind::Random, seed, 0);
    // all but the validation rows train: the test part of the split is not held out here
    let mut train = sp.train.clone();
    train.extend_from_slice(&sp.test);
    train.sort_unstable();
    let fd = FitData::new(&ds, &train, &sp.val);
    let prog = TrainProgress::new(quiet);
    let t0 = Instant::now();
    let m = FittedModel::fit(&params, &fd, seed, Some(&|p| prog.report(p)))
        .with_context(|| format!("fitting {}", data_path.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    prog.line("");
    let val = crate::eval::offline::subset(&ds, &sp.val);
    let pred = m.predict_dataset(&val);
    let train_y: Vec<f64> = train.iter().flat_map(|&i| ds.target(i).iter().copied()).collect();
    let nmse = crate::data::metrics::nmse_percent(&pred, &val.targets, &crate::data::metrics::variance_per_joint(&train_y));
    crate::learn::file::save(&m, out)?;
    println!(
        "fitted {} on {} rows in {secs:.2} s ({} parameters); validation nMSE % {}  mean {:.3}; wrote {}",
        kind.name(),
        train.len(),
        m.n_params(),
        nmse.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" "),
        crate::data::metrics::mean(&nmse),
        out.display()
    );
    Ok(())
}

fn cmd_predict(model: &Path, data_path: &Path, out: &Path, force: bool) -> Result<()> {
    let m = crate::learn::file::load(model)?;
    prepare_output(out, force)?;
    let ds = Dataset::from_path(data_path)?;
    let t0 = Instant::now();
    let pred = m.predict_dataset(&ds);
    let secs = t0.elapsed().as_secs_f64();
    let mut text = String::with_capacity(pred.len() * 20);
    for row in pred.chunks_exact(NJ) {
        let line: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
        text.push_str(&line.join(","));
        text.push('\n');
    }
    data::write_atomic(out, text.as_bytes())
        .map_err(|msg| anyhow::anyhow!("cannot write predictions: {msg}: {}", out.display()))?;
    let nmse = crate::data::metrics::nmse_percent(&pred, &ds.targets, &crate::data::metrics::variance_per_joint(&ds.targets));
    println!(
        "predicted {} rows with {} in {secs:.3} s; nMSE % against the file's torques {}  mean {:.3}; wrote {}",
        ds.len(),
        m.kind.name(),
        nmse.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" "),
        crate::data::metrics::mean(&nmse),
        out.display()
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn cmd_sarcos(
    data_arg: Option<&Path>,
    splits: usize,
    split: &str,
    models: &[String],
    ranks: &[usize],
    out: &Path,
    seed: u64,
    hyper: &HyperArgs,
    force: bool,
    rrd: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let recorder = rrd.map(crate::eval::record::Recorder::create).transpose()?;
    let split = match split {
        "random" => SplitKind::Random,
        "contiguous" => SplitKind::Contiguous,
        other => bail!("--split: expected random or contiguous, got '{other}'"),
    };
    if splits == 0 || splits > 1000 {
        bail!("--splits: expected 1 to 1000, got {splits}");
    }
    let kinds = models.iter().map(|m| parse_kind(m.trim())).collect::<Result<Vec<_>>>()?;
    let mut list = Vec::new();
    for k in &kinds {
        list.push((k.label().to_string(), hyper.params(*k)?));
    }
    let mut rank_list = Vec::new();
    for &r in ranks {
        for k in [ModelKind::Tucker, ModelKind::Parafac] {
            let mut h = hyper.clone();
            h.rank = Some(r);
            h.mode_ranks = None;
            rank_list.push((format!("{} rank {r}", k.label()), h.params(k)?));
        }
    }
    let path = data::locate_sarcos(data_arg, None)?
        .ok_or_else(|| anyhow::anyhow!("no SARCOS data: {}", data::SARCOS_HOWTO))?;
    let ds = Dataset::from_path(&path)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create output directory {}", out.display()))?;
    let mut files = vec![out.join("sarcos.csv"), out.join("sarcos.json")];
    if !ranks.is_empty() {
        files.push(out.join("rank.csv"));
        files.push(out.join("rank.png"));
    }
    for f in &files {
        if f.exists() && !force {
            bail!("output exists (pass --force to replace it): {}", f.display());
        }
    }
    let prog = TrainProgress::new(quiet);
    let t0 = Instant::now();
    let cfg = EvalConfig { models: &list, splits, split, seed };
    let mut rec_err = None;
    let results = evaluate(
        &ds,
        &cfg,
        &mut |m, s| prog.line(&format!("split {}/{splits}: {m}", s + 1)),
        Some(&|p| prog.report(p)),
        &mut |m, s, test, pred| {
            if let (Some(r), 0) = (&recorder, s) {
                if let Err(e) = r.offline("sarcos", m, &crate::sim::arm::SARCOS_JOINTS, &test.targets, pred) {
                    rec_err.get_or_insert(e);
                }
            }
        },
    )?;
    if let Some(e) = rec_err {
        return Err(e.into());
    }
    if let Some(r) = recorder {
        r.finish()?;
    }
    prog.line("");
    println!(
        "SARCOS {} ({} rows), {} split, {splits} repeats, seed {seed}: nMSE in % of the training-target variance",
        path.display(),
        ds.len(),
        split.name()
    );
    print!("{}", crate::eval::offline::table(&results));
    let mut json = serde_json::json!({
        "data": path.display().to_string(),
        "rows": ds.len(),
        "split": split.name(),
        "splits": splits,
        "seed": seed,
        "harness": crate::VERSION,
        "models": results.iter().map(|r| (r.model.clone(), serde_json::to_value(r).expect("serialises"))).collect::<serde_json::Map<_, _>>(),
    });
    data::write_atomic(&files[0], crate::eval::offline::table_csv(&results).as_bytes())
        .map_err(|m| anyhow::anyhow!("{m}: {}", files[0].display()))?;
    if !rank_list.is_empty() {
        let cfg = EvalConfig { models: &rank_list, splits, split, seed };
        let rr = evaluate(
            &ds,
            &cfg,
            &mut |m, s| prog.line(&format!("split {}/{splits}: {m}", s + 1)),
            Some(&|p| prog.report(p)),
            &mut |_, _, _, _| {},
        )?;
        prog.line("");
        println!("nMSE against rank:");
        print!("{}", crate::eval::offline::table(&rr));
        let mut csv = String::from("rank,tucker_nmse_mean,tucker_nmse_std,parafac_nmse_mean,parafac_nmse_std\n");
        let mut tucker = Vec::new();
        let mut parafac = Vec::new();
        for (i, &r) in ranks.iter().enumerate() {
            let (t, p) = (&rr[2 * i], &rr[2 * i + 1]);
            csv.push_str(&format!("{r},{},{},{},{}\n", t.nmse_mean, t.nmse_mean_std, p.nmse_mean, p.nmse_mean_std));
            tucker.push((r as f64, t.nmse_mean));
            parafac.push((r as f64, p.nmse_mean));
        }
        data::write_atomic(&files[2], csv.as_bytes()).map_err(|m| anyhow::anyhow!("{m}: {}", files[2].display()))?;
        let png = crate::eval::plot::line_plot(
            &[("TUCKER", [31, 119, 180], &tucker), ("PARAFAC", [214, 39, 40], &parafac)],
            "RANK",
            "NMSE %",
        );
        data::write_atomic(&files[3], &png).map_err(|m| anyhow::anyhow!("{m}: {}", files[3].display()))?;
        json["ranks"] = serde_json::to_value(&rr).expect("serialises");
    }
    data::write_atomic(&files[1], serde_json::to_string_pretty(&json).expect("json").as_bytes())
        .map_err(|m| anyhow::anyhow!("{m}: {}", files[1].display()))?;
    println!(
        "total {:.1} s; wrote {}",
        t0.elapsed().as_secs_f64(),
        files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}

fn cmd_bench(what: &str, scenario: &Path, rows: usize, data_arg: Option<&Path>) -> Result<()> {
    let all = what == "all";
    if !matches!(what, "all" | "plant" | "fit" | "predict") {
        bail!("bench: expected plant, fit, predict or all, got '{what}'");
    }
    println!(
        "harness {} bench, MuJoCo {}, {} threads",
        crate::VERSION,
        crate::sim::mujoco::version_string(),
        crate::learn::default_threads()
    );
    if all || what == "plant" {
        bench_plant(scenario, rows)?;
    }
    if all || what == "fit" || what == "predict" {
        let path = data::locate_sarcos(data_arg, Scenario::from_path(scenario)?.sarcos.as_deref())?
            .ok_or_else(|| anyhow::anyhow!("no SARCOS data for the fit benchmark: {}", data::SARCOS_HOWTO))?;
        let ds = Dataset::from_path(&path)?;
        let sp = data::split(ds.len(), SplitKind::Random, 0, 0);
        let fd = FitData::new(&ds, &sp.train, &sp.val);
        let kinds: &[ModelKind] = if all || what == "fit" { &[ModelKind::Tucker] } else { &[] };
        for &k in kinds {
            let p = ModelParams::default_for(k);
            let t0 = Instant::now();
            let m = FittedModel::fit(&p, &fd, 0, None)?;
            println!(
                "fit {} (rank {:?}, all 7 joints) on {} training rows ({} validation): {:.2} s",
                k.name(),
                match &p {
                    ModelParams::Tensor(k, tp) => tp.mode_ranks(*k),
                    _ => [0; 3],
                },
                fd.n(),
                fd.nv(),
                t0.elapsed().as_secs_f64()
            );
            bench_predict(&m, &ds);
        }
        if all || what == "predict" {
            for k in [
                ModelKind::Linear,
                ModelKind::Svr,
                ModelKind::Parafac,
                ModelKind::TuckerShared,
                ModelKind::TuckerAffine,
            ] {
                let mut p = ModelParams::default_for(k);
                if let ModelParams::Tensor(_, tp) = &mut p {
                    tp.max_epochs = 1;
                }
                let m = FittedModel::fit(&p, &fd, 0, None)?;
                bench_predict(&m, &ds);
            }
        }
    }
    Ok(())
}

/// Time of one 7-joint `predict_to` (the cost per control tick).
fn bench_predict(m: &FittedModel, ds: &Dataset) {
    let n = ds.len().min(1000);
    let xs: Vec<[f64; NIN]> = (0..n).map(|i| ds.input(i).try_into().expect("21 inputs")).collect();
    let mut y = [0.0; NJ];
    let mut sink = 0.0;
    let reps = 20;
    let t0 = Instant::now();
    for _ in 0..reps {
        for x in &xs {
            m.predict_to(x, &mut y);
            sink += y[0];
        }
    }
    let us = 1e6 * t0.elapsed().as_secs_f64() / (reps * n) as f64;
    println!(
        "predict_to {} ({} parameters), one 7-joint sample: {us:.2} µs{}",
        m.kind.name(),
        m.n_params(),
        if sink.is_nan() { " (NaN)" } else { "" }
    );
}

fn bench_plant(scenario: &Path, rows: usize) -> Result<()> {
    let (sc, arm) = load(scenario)?;
    let steps = 200_000u64;
    for (label, nl) in [
        ("bare rigid body (no friction/actuator model)", Nonlinearity::none()),
        ("with friction + actuator model", Nonlinearity::from_scenario(&sc, &arm)),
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
        println!("plant step, {label}: {:.0} steps/s ({:.2} µs/step)", steps as f64 / s, 1e6 * s / steps as f64);
    }
    let mut plant = Plant::new(&arm, PlantConfig::from_scenario(&sc, &arm))?;
    let t0 = Instant::now();
    let ds = generate(&sc, &mut plant, &GenerateOptions { rows, seed: sc.file.seed }, &mut |_, _| {})?;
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
