//! The clap types: every subcommand and flag, apart from the work they start.
use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Parser, Subcommand};

use crate::learn::params::{KernelShape, WidthInit};
use crate::learn::{ModelKind, ModelParams};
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
    /// The main job: data, fits, every controller tracking the references, the report; exit 0 or 1 by the gates.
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
        /// Seeds to run the whole pipeline with (overrides [evaluation] seeds).
        #[arg(long)]
        seeds: Option<usize>,
        /// Exit 2 when the SARCOS data is not found instead of skipping its scores.
        #[arg(long)]
        require_sarcos: bool,
        /// Practice runs per learned controller (overrides [practice] runs; 0: none).
        #[arg(long)]
        practice: Option<usize>,
        /// A control run, the gates checked as usual: `zero` (alone: the
        /// default) every learned model predicts zero (a plain model is PD alone, a
        /// residual its base); `mean` its target's training mean; `shuffled` fitted
        /// as usual on targets permuted across the training rows.
        #[arg(long, conflicts_with = "check_gates", num_args = 0..=1, require_equals = true,
              default_missing_value = "zero", value_name = "KIND")]
        null_models: Option<crate::eval::null::NullModels>,
        /// After the run, run the three null-model controls too (no files written)
        /// and warn about every gate on a learned model that also holds in one.
        #[arg(long)]
        check_gates: bool,
        /// Fit cache directory (else [output] cache, else $XDG_CACHE_HOME/harness or ~/.cache/harness).
        #[arg(long, conflicts_with = "no_cache")]
        cache: Option<PathBuf>,
        /// Fit every model anew and store nothing.
        #[arg(long)]
        no_cache: bool,
        #[arg(long, short)]
        quiet: bool,
    },
    /// The fit cache: its directory, entries, size and the code identities
    /// present; `prune` removes the entries this build never reads, `clear` every entry.
    Cache {
        /// `info` (default), `prune` or `clear`.
        #[arg(default_value = "info")]
        action: String,
        /// Cache directory (else $XDG_CACHE_HOME/harness or ~/.cache/harness).
        #[arg(long)]
        cache: Option<PathBuf>,
    },
    /// Generate inverse-dynamics training data (28-column SARCOS layout CSV).
    Generate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output CSV (q 1-7, qd 1-7, qdd 1-7, torque 1-7; no header; OUT.json says what the torque is).
        #[arg(long)]
        out: PathBuf,
        /// Write a robot log instead (docs/logs.md: header row, t, q, qd, qdd, u, tau, segment).
        #[arg(long)]
        log: bool,
        /// What the torque columns hold: command or joint_torque (default: the
        /// scenario's data.target).
        #[arg(long)]
        target: Option<String>,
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
    /// Run a scenario over a grid of values (a sweep file: base scenario, axes by
    /// dotted key, seed); each cell is a complete scenario in OUT/cells/<id>/.
    /// Exit 0 when every cell completed, 1 when one failed, 2 on errors.
    Sweep {
        /// Sweep file (TOML).
        sweep: PathBuf,
        /// Sweep directory (default: sweeps/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Cells to run at a time on this machine (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run exactly this cell (by id, e.g. rank=10,seed=3) in this process.
        #[arg(long, conflicts_with_all = ["array_index", "slurm"])]
        cell: Option<String>,
        /// Run exactly the K-th cell (from 0, in the sweep's order); without K:
        /// $SLURM_ARRAY_TASK_ID, else $JOB_COMPLETION_INDEX.
        #[arg(long, num_args = 0..=1, default_missing_value = "", conflicts_with = "slurm")]
        array_index: Option<String>,
        /// Submit the incomplete cells as one Slurm job array (sbatch) and wait for it.
        #[arg(long)]
        slurm: bool,
        /// With --slurm: print the job id and return at once.
        #[arg(long, requires = "slurm")]
        no_wait: bool,
        /// SARCOS file or directory for every cell (else [sarcos] path or HARNESS_SARCOS).
        #[arg(long)]
        sarcos: Option<PathBuf>,
        /// List the cells (index, id, status) and exit.
        #[arg(long)]
        list: bool,
        #[arg(long, short)]
        quiet: bool,
    },
    /// Merge a sweep directory: merged.csv/.json/.md (a row per cell, means ± std
    /// over seeds) and plot_<axis>.png; exit 1 when a cell is failed or missing.
    Merge {
        /// Sweep directory (holds sweep.json).
        dir: PathBuf,
        /// Metric columns by dotted path (several allowed; default: tracking RMSE,
        /// improvement over the best model-based baseline, offline nMSE, pass).
        #[arg(long)]
        metric: Vec<String>,
        /// Metrics to plot against each axis (default: every tracking.*.rmse_rad column).
        #[arg(long)]
        plot: Vec<String>,
    },
    /// Compare two report.json files side by side; exit 1 when a --metric is
    /// worse than BASE by more than --max-regression, 2 on errors.
    Compare {
        base: PathBuf,
        new: PathBuf,
        /// Gated metric by dotted path, e.g. tracking.tucker.rmse_rad (several allowed).
        #[arg(long)]
        metric: Vec<String>,
        /// Largest allowed worsening: 10% or 0.1 (lower is better, except improvement.* and feedforward_share).
        #[arg(long, default_value = "10%")]
        max_regression: String,
    },
    /// Fit one model on a SARCOS-layout file (.mat or 28-column CSV); 5 % of the rows validate.
    Fit {
        /// Training data.
        #[arg(long)]
        data: PathBuf,
        /// linear, rbf, svr, gp, tucker, parafac, tucker_shared or tucker_affine.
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
    /// Export each seed's training, validation and held-out episodes exactly as the
    /// built-in models see them (28-column CSVs, residual targets, manifest.json),
    /// for a model trained elsewhere: OUT/seed-<N>/.
    Export {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Export directory (must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Export N seeds from the scenario's seed (default: the scenario's seeds).
        #[arg(long)]
        seeds: Option<usize>,
        /// What the torque columns hold: command or joint_torque (default: the
        /// scenario's data.target); manifest.json says which.
        #[arg(long)]
        target: Option<String>,
        #[arg(long, short)]
        quiet: bool,
    },
    /// A scenario for your own 7-DoF arm: checks the URDF's chain (7 actuated joints
    /// with limits, links with mass), writes an overlay of figure8.toml placed in its ranges.
    Init {
        /// The arm's URDF.
        #[arg(long)]
        urdf: PathBuf,
        /// The link the arm ends at (a URDF that branches: a hand, fingers).
        #[arg(long)]
        tip_link: Option<String>,
        /// The link it starts at (default: the URDF's root).
        #[arg(long)]
        base_link: Option<String>,
        /// The scenario file to write (`--force` replaces one).
        #[arg(long)]
        out: PathBuf,
        /// The scenario it builds on.
        #[arg(long, default_value = "scenarios/figure8.toml")]
        base: PathBuf,
        #[arg(long)]
        force: bool,
    },
    /// Scenario files: `show FILE` prints the scenario that runs, every key with
    /// where its value comes from (default, a base file, this file).
    Scenario {
        #[command(subcommand)]
        action: ScenarioAction,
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
    /// The scenario's arm against the real SARCOS sample on the sample's protocol
    /// (one movement recorded like it, the paper's models with one fixed setting each
    /// on both, command and joint-torque targets, signal statistics): a table, OUT/
    /// calibration.{json,png,md} and the recordings. Exit 0 when every band holds on
    /// every split, 1 when one is missed, 2 on errors.
    Calibrate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        #[command(flatten)]
        args: CalibrateArgs,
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
        /// Comma-separated model kinds; "all" for every kind (gp and every tensor variant included).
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
        /// plant (steps per second, generation time), draw (drawing the references, early stops against whole builds), fit (Tucker rank 30 on SARCOS),
        /// predict (one sample per model), loop (per-tick feedforward in the closed loop), or all.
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
        /// An ONNX model to time next to the built-in ones (predict).
        #[arg(long)]
        onnx: Option<PathBuf>,
        /// Timed rounds of the draw and loop benchmarks (the best is printed;
        /// loop also prints the rounds' p99 spread).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
    },
}

/// `--rank`: a number or "auto".
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RankArg {
    Fixed(usize),
    Auto,
}

pub(super) fn parse_rank(s: &str) -> Result<RankArg, String> {
    if s == "auto" {
        return Ok(RankArg::Auto);
    }
    s.parse().map(RankArg::Fixed).map_err(|_| format!("expected a rank (a whole number) or auto, got '{s}'"))
}

/// Hyperparameters settable on the command line (they override the scenario's `[models]`).
#[derive(clap::Args, Debug, Default, Clone)]
pub struct HyperArgs {
    /// Scenario whose [models.<kind>] sections give the hyperparameters.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Rank of every mode (tensor models), or "auto": ranks and core penalty
    /// picked on the validation rows (the default when no rank is given).
    #[arg(long, value_parser = parse_rank)]
    pub rank: Option<RankArg>,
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
    /// Step-size halvings on a validation plateau before stopping (tensor models).
    #[arg(long)]
    pub lr_drops: Option<usize>,
    /// Members of a seed ensemble, predictions averaged (tensor models).
    #[arg(long)]
    pub ensemble: Option<usize>,
    /// With rank "auto": average the best N candidates of the search (tensor models; no extra fit time).
    #[arg(long)]
    pub blend: Option<usize>,
    /// identity (the paper) or spread (tensor models).
    #[arg(long)]
    pub width_init: Option<String>,
    /// What each kernel of a tensor model sees: mode (all 7 inputs of its
    /// mode, the paper), joint (one joint's input) or mixed (half of each).
    #[arg(long)]
    pub kernels: Option<String>,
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
    /// GP: rows of the marginal-likelihood subset.
    #[arg(long)]
    pub gp_hyper_rows: Option<usize>,
    /// GP: iterations of the hyperparameter search.
    #[arg(long)]
    pub gp_iterations: Option<usize>,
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
        let k = mp.kind();
        use crate::learn::params::{GpParams, LinearParams, RbfParams, SvrParams, TensorParams};
        if let Some(p) = mp.get_mut::<LinearParams>() {
            if let Some(v) = self.ridge {
                p.ridge = v;
            }
        }
        if let Some(p) = mp.get_mut::<RbfParams>() {
            if self.scenario.is_none() {
                // no scenario: the paper's 1000 centres (`harness sarcos`'s rows); a scenario's searches by default
                *p = RbfParams { threads: p.threads, ..RbfParams::paper() };
            }
            if self.centres.is_some() {
                p.centres_grid.clear();
            }
            set(&mut p.centres, self.centres);
            set(&mut p.learning_rate, self.learning_rate);
            set(&mut p.max_epochs, self.epochs);
            set(&mut p.batch_size, self.batch_size);
            set(&mut p.patience, self.patience);
            set(&mut p.threads, self.threads);
        }
        if let Some(p) = mp.get_mut::<GpParams>() {
            set(&mut p.hyper_rows, self.gp_hyper_rows);
            set(&mut p.iterations, self.gp_iterations);
            set(&mut p.threads, self.threads);
        }
        if let Some(p) = mp.get_mut::<SvrParams>() {
            if self.scenario.is_none() {
                // no scenario: the paper's settings (`harness sarcos`'s rows); a scenario's searches by default
                *p = SvrParams { threads: p.threads, ..SvrParams::paper() };
            }
            // a value given on the command line is fixed, not searched
            if self.c.is_some() {
                p.c_grid.clear();
            }
            if self.epsilon.is_some() {
                p.epsilon_grid.clear();
            }
            if self.gamma.is_some() {
                p.gamma_grid.clear();
            }
            set(&mut p.c, self.c);
            set(&mut p.epsilon, self.epsilon);
            if self.gamma.is_some() {
                p.gamma = self.gamma;
            }
            set(&mut p.threads, self.threads);
        }
        if let Some(p) = mp.get_mut::<TensorParams>() {
            self.tensor_flags(k, p)?;
        }
        mp.check().map_err(|e| {
            anyhow::anyhow!(
                "{e} (from the command line{})",
                self.scenario.as_ref().map(|p| format!(" or {}", p.display())).unwrap_or_default()
            )
        })?;
        Ok(mp)
    }

    /// The tensor models' flags on `p`.
    fn tensor_flags(&self, k: ModelKind, p: &mut crate::learn::params::TensorParams) -> Result<()> {
        match self.rank {
            Some(RankArg::Fixed(r)) => {
                p.rank = Some(r);
                p.ranks = None;
            }
            Some(RankArg::Auto) => {
                p.rank = None;
                p.ranks = None;
            }
            None => {}
        }
        if let Some(r) = &self.mode_ranks {
            if k == ModelKind::Parafac {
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
        set(&mut p.lr_drops, self.lr_drops);
        set(&mut p.ensemble, self.ensemble);
        set(&mut p.blend, self.blend);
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
        if let Some(k) = &self.kernels {
            p.kernels = match k.as_str() {
                "mode" => KernelShape::Mode,
                "joint" => KernelShape::Joint,
                "mixed" => KernelShape::Mixed,
                other => bail!("--kernels: expected mode, joint or mixed, got '{other}'"),
            };
        }
        Ok(())
    }
}

fn set<T>(slot: &mut T, v: Option<T>) {
    if let Some(v) = v {
        *slot = v;
    }
}

/// `harness calibrate`'s options.
#[derive(clap::Args, Debug, Clone)]
pub struct CalibrateArgs {
    /// Output directory for calibration.json and calibration.png.
    #[arg(long, default_value = "runs/calibration")]
    pub out: PathBuf,
    /// SARCOS file or directory (else [sarcos] path or HARNESS_SARCOS).
    #[arg(long)]
    pub sarcos: Option<PathBuf>,
    /// Comma-separated model kinds (the paper's Table 1 and the GP by default).
    #[arg(long, value_delimiter = ',', default_value = "linear,rbf,svr,gp,tucker,tucker_affine")]
    pub models: Vec<String>,
    /// Repeats of each split.
    #[arg(long, default_value_t = 3)]
    pub splits: usize,
    /// Split kinds, comma-separated: random (the paper's) and contiguous; the bands are checked on each.
    #[arg(long, value_delimiter = ',', default_value = "random,contiguous")]
    pub split: Vec<String>,
    /// Seed of the recording, or with --fit of the plant's description error (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Seed of the splits (the same on every data set).
    #[arg(long, default_value_t = 0)]
    pub split_seed: u64,
    /// Length of each recorded episode, s (default: data.episode_s; the recording's length: one movement).
    #[arg(long)]
    pub episode_s: Option<f64>,
    /// Band of the std ratios (simulated ÷ real), a share: 0.25 = ±25 %.
    #[arg(long, default_value_t = 0.25)]
    pub std_band: f64,
    /// Band of the joint-torque nMSE ratios, a factor either way.
    #[arg(long, default_value_t = 1.5)]
    pub nmse_factor: f64,
    /// A robot log (docs/logs.md): fit the link, friction and actuator parameters to it; --out names the overlay written.
    #[arg(long)]
    pub fit: Option<PathBuf>,
    /// With --fit: the groups to fit, comma-separated (default: robot.*, friction.*, and actuator.* with a command).
    #[arg(long, value_delimiter = ',')]
    pub params: Vec<String>,
    /// Replace existing outputs in the directory.
    #[arg(long)]
    pub force: bool,
    #[arg(long, short)]
    pub quiet: bool,
}

/// `harness scenario ...`.
#[derive(Subcommand, Debug)]
pub enum ScenarioAction {
    /// Every key of the resolved scenario (bases merged, defaults filled in) with its origin.
    Show { file: PathBuf },
}
