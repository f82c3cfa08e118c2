//! The simulated arm against the real SARCOS sample on the sample's own
//! protocol (`harness calibrate`): the scenario's plant records one
//! continuous movement at the recording rate, thinned to the sample's rate
//! and row count; the paper's models (with the scenario's settings) are
//! scored on it and on the real sample with the same splits; the signals'
//! standard deviations are set side by side; and the bands say whether the
//! arm is a SARCOS-like learning problem.
//!
//! The real sample (`sarcos_inv_test`) is a 10 Hz thinning of a 100 Hz
//! recording (`../shared/data/sarcos/README.md`), so the simulated one is
//! recorded at `[data] record_rate_hz` and every `record_rate_hz / 10`-th
//! row kept: `rows × 10` rows of the scenario's excitation episodes back to
//! back, each a stretch of continuous motion of `[data] episode_s` (or of
//! the length asked for: one episode as long as the whole recording is one
//! continuous movement, but its statistics are those of a single draw of
//! the excitation's sines).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::data::generate::{generate, DataSection, GenerateError, GenerateOptions};
use crate::data::sensors::Target;
use crate::data::{Dataset, SplitKind, NCOL};
use crate::eval::offline::{evaluate, EvalConfig, ModelResult, OnPredict};
use crate::learn::params::{GpParams, LinearParams, RbfParams, SvrParams, TensorParams};
use crate::learn::{FitError, ModelKind, ModelParams, ProgressFn};
use crate::sim::arm::NJ;
use crate::sim::plant::Plant;

/// The real sample's rate, Hz.
pub const SAMPLE_RATE_HZ: f64 = 10.0;

/// The bands a calibrated arm meets.
#[derive(Clone, Debug, Serialize)]
pub struct Bands {
    /// Every std ratio (simulated ÷ real; q, qd, qdd and the joint torque,
    /// per joint) within [1 − std_band, 1 + std_band].
    pub std_band: f64,
    /// Every model's mean nMSE on the joint-torque target (random split)
    /// within [real ÷ factor, real × factor].
    pub nmse_factor: f64,
    /// Two models whose real-sample means differ by more than this share
    /// (of the larger) keep their order on the simulated arm; closer pairs
    /// count as tied (SVR and the RBF network are 2.57 and 2.56 %).
    pub tie_share: f64,
}

impl Default for Bands {
    fn default() -> Self {
        Bands { std_band: 0.25, nmse_factor: 1.5, tie_share: 0.1 }
    }
}

/// One checked band.
#[derive(Clone, Debug, Serialize)]
pub struct Check {
    pub name: String,
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
    pub pass: bool,
}

/// The whole comparison, as `calibration.json` holds it.
#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    pub sample: String,
    pub rows: usize,
    pub seed: u64,
    pub split_seed: u64,
    pub splits: usize,
    pub keep_every: usize,
    pub recorded_s: f64,
    /// Length of each recorded episode, s.
    pub episode_s: f64,
    pub models: Vec<String>,
    /// Per model, the one setting it is fitted with on every data set ([`fixed_setting`]).
    pub settings: Vec<String>,
    /// nMSE results: `nmse[dataset][split]`, datasets "real", "command", "joint_torque".
    pub nmse: Scores,
    /// Column standard deviations (q 1-7, qd 1-7, qdd 1-7, torque 1-7) per dataset.
    pub std: Spreads,
    pub bands: Bands,
    pub checks: Vec<Check>,
    pub pass: bool,
}

/// nMSE results by dataset, then split kind.
pub type Scores = BTreeMap<String, BTreeMap<String, Vec<ModelResult>>>;
/// Column standard deviations by dataset.
pub type Spreads = BTreeMap<String, Vec<f64>>;

/// The dataset names in table order.
pub const DATASETS: [&str; 3] = ["real", "command", "joint_torque"];

/// The scenario's plant recorded like the real sample: `rows` rows at
/// [`SAMPLE_RATE_HZ`] from the scenario's excitation episodes of
/// `episode_s` (None: `[data] episode_s`), the torque columns holding
/// `target`. Returns the rows and the thinning factor.
pub fn record_like(
    d: &DataSection,
    plant: &mut Plant,
    rows: usize,
    seed: u64,
    target: Target,
    episode_s: Option<f64>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(Dataset, usize), GenerateError> {
    let keep = (d.record_rate_hz / SAMPLE_RATE_HZ).round().max(1.0) as usize;
    let total = rows * keep;
    let mut dd = d.clone();
    dd.rows = total;
    if let Some(s) = episode_s {
        dd.episode_s = s;
    }
    dd.target = target.name().into();
    let full = generate(&dd, plant, &GenerateOptions { rows: total, seed }, progress)?;
    let idx: Vec<usize> = (0..rows).map(|k| k * keep).collect();
    Ok((full.subset(&idx), keep))
}

/// The one setting `harness calibrate` fits a model with on the real sample
/// and on the recording alike, and that setting in words for the table:
/// every search the scenario's settings hold — SVR's grids of C, ε and γ,
/// RBF's numbers of centres, the tensor models' rank walk and blend, the
/// GP's length-scale factors and mean candidate, each picked on the data
/// set's own validation rows — is replaced by its fixed value (a tensor
/// model's `auto` rank by rank 30, PARAFAC's by 40), so that a band
/// compares the arms, not how well a search adapted a model to each.
pub fn fixed_setting(kind: ModelKind, mut p: ModelParams) -> (ModelParams, String) {
    let g = |v: f64| format!("{v:.3}").trim_end_matches('0').trim_end_matches('.').to_string();
    let text = if let Some(s) = p.get_mut::<SvrParams>() {
        s.c_grid.clear();
        s.epsilon_grid.clear();
        s.gamma_grid.clear();
        s.fit_rows = None;
        let gamma = s.gamma.map_or("1/21".to_string(), g);
        format!("C {}, ε {}, γ {gamma}, every training row", g(s.c), g(s.epsilon))
    } else if let Some(r) = p.get_mut::<RbfParams>() {
        r.centres_grid.clear();
        format!("{} centres", r.centres)
    } else if let Some(t) = p.get_mut::<TensorParams>() {
        if t.rank.is_none() && t.ranks.is_none() {
            t.rank = Some(if kind == ModelKind::Parafac { 40 } else { 30 });
        }
        t.blend = 1;
        let ranks =
            t.ranks.map_or(format!("rank {}", t.rank.unwrap_or(0)), |r| format!("ranks {}·{}·{}", r[0], r[1], r[2]));
        let l2 = t.core_l2.map_or(String::new(), |l| format!(", core L2 {l:e}"));
        format!("{ranks}{l2}, at most {} epochs, stopped early on the validation rows", t.max_epochs)
    } else if let Some(gp) = p.get_mut::<GpParams>() {
        gp.scale_factors.clear();
        gp.mean_candidate = false;
        format!("hyperparameters by the likelihood on {} rows", gp.hyper_rows)
    } else if let Some(l) = p.get::<LinearParams>() {
        format!("ridge {}", g(l.ridge))
    } else {
        "the scenario's".to_string()
    };
    (p, text)
}

/// What [`run`] needs besides the data.
pub struct Setup<'a> {
    pub models: &'a [(String, ModelParams)],
    pub splits: usize,
    pub split_kinds: &'a [SplitKind],
    pub split_seed: u64,
    pub bands: Bands,
}

/// Scores every model on every dataset and split kind, with the same splits
/// (the datasets have the same row count), and checks the bands.
pub fn run(
    sets: &[(&str, &Dataset)],
    setup: &Setup,
    on_model: &mut dyn FnMut(&str, &str, usize),
    progress: Option<ProgressFn>,
) -> Result<(Scores, Spreads), FitError> {
    let mut nmse = BTreeMap::new();
    let mut std = BTreeMap::new();
    for (name, ds) in sets {
        std.insert(name.to_string(), ds.column_std().to_vec());
        let mut by_split = BTreeMap::new();
        for &kind in setup.split_kinds {
            let cfg = EvalConfig { models: setup.models, splits: setup.splits, split: kind, seed: setup.split_seed };
            let none: &mut OnPredict = &mut |_, _, _, _| {};
            let r = evaluate(ds, &cfg, &mut |m, s| on_model(name, m, s), progress, none)?;
            by_split.insert(kind.name().to_string(), r);
        }
        nmse.insert(name.to_string(), by_split);
    }
    Ok((nmse, std))
}

/// The band checks: std ratios of the joint-torque recording against the
/// real sample's (q, qd, qdd and torque per joint), and on every split kind
/// run every model's mean nMSE ratio on the joint-torque target and the
/// order of the models.
pub fn checks(nmse: &Scores, std: &Spreads, bands: &Bands) -> Vec<Check> {
    let mut out = Vec::new();
    if let (Some(sim), Some(real)) = (std.get("joint_torque"), std.get("real")) {
        let (lo, hi) = (1.0 - bands.std_band, 1.0 + bands.std_band);
        for c in 0..NCOL {
            let (sig, j) = (["q", "qd", "qdd", "torque"][c / NJ], c % NJ + 1);
            let v = sim[c] / real[c];
            out.push(Check { name: format!("std {sig} joint {j}"), value: v, lo, hi, pass: v >= lo && v <= hi });
        }
    }
    // the nMSE and order bands on every split kind run (random, the paper's;
    // contiguous, whole blocks of time held out)
    let kinds: Vec<&String> = nmse.get("real").map(|m| m.keys().collect()).unwrap_or_default();
    for kind in kinds {
        let pick = |set: &str| nmse.get(set).and_then(|m| m.get(kind));
        let (Some(sim), Some(real)) = (pick("joint_torque"), pick("real")) else { continue };
        let f = bands.nmse_factor;
        for (s, r) in sim.iter().zip(real) {
            let v = s.nmse_mean / r.nmse_mean;
            out.push(Check {
                name: format!("nmse {} (sim ÷ real), {kind} split", s.model),
                value: v,
                lo: 1.0 / f,
                hi: f,
                pass: v >= 1.0 / f && v <= f,
            });
        }
        let swapped = order_swaps(real, sim, bands.tie_share);
        let pairs: Vec<String> = swapped.iter().map(|(a, b)| format!("{a}/{b}")).collect();
        out.push(Check {
            name: if pairs.is_empty() {
                format!("model order kept, {kind} split (pairs swapped)")
            } else {
                format!("model order kept, {kind} split (pairs swapped: {})", pairs.join(", "))
            },
            value: swapped.len() as f64,
            lo: 0.0,
            hi: 0.0,
            pass: swapped.is_empty(),
        });
    }
    out
}

/// Pairs of models (by name) whose real-sample means differ by more than
/// `tie_share` of the larger and whose order the simulated arm reverses.
pub fn order_swaps(real: &[ModelResult], sim: &[ModelResult], tie_share: f64) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for a in 0..real.len() {
        for b in a + 1..real.len() {
            let (ra, rb) = (real[a].nmse_mean, real[b].nmse_mean);
            if (ra - rb).abs() <= tie_share * ra.max(rb) {
                continue;
            }
            let (sa, sb) = (sim[a].nmse_mean, sim[b].nmse_mean);
            if (ra < rb) != (sa < sb) {
                out.push((real[a].model.clone(), real[b].model.clone()));
            }
        }
    }
    out
}

/// The side-by-side tables: per split kind, each model's per-joint nMSE on
/// every dataset with the ratio to the real sample; then the signals' std.
pub fn table(c: &Calibration) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "\neach model with one setting on every data set (no search on any):");
    for (m, set) in c.models.iter().zip(&c.settings) {
        let _ = writeln!(s, "  {m:<44} {set}");
    }
    let split_names: Vec<&String> = c.nmse.get("real").map(|m| m.keys().collect()).unwrap_or_default();
    for split in split_names {
        let _ = writeln!(s, "\nnMSE (%), {split} split, {} repeat(s), split seed {}:", c.splits, c.split_seed);
        let _ = write!(s, "{:<36}{:<13}", "model", "data");
        for j in 1..=NJ {
            let _ = write!(s, "{:>8}", format!("DoF {j}"));
        }
        let _ = writeln!(s, "{:>16}{:>10}", "mean ± std", "÷ real");
        let real = &c.nmse["real"][split];
        for (k, r) in real.iter().enumerate() {
            for set in DATASETS {
                let Some(m) = c.nmse.get(set).and_then(|m| m.get(split)).and_then(|v| v.get(k)) else { continue };
                let label = if set == "real" { r.label.as_str() } else { "" };
                let _ = write!(s, "{label:<36}{set:<13}");
                for v in m.nmse_per_joint {
                    let _ = write!(s, "{v:>8.2}");
                }
                let ratio = if set == "real" { String::new() } else { format!("{:.2}", m.nmse_mean / r.nmse_mean) };
                let _ = writeln!(s, "{:>16}{ratio:>10}", format!("{:.2} ± {:.2}", m.nmse_mean, m.nmse_mean_std));
            }
        }
    }
    let _ = writeln!(s, "\nstandard deviation per joint: real / simulated (command target) / simulated (joint torque target); ratio of the last to the real");
    let _ = write!(s, "{:<14}", "signal");
    for j in 1..=NJ {
        let _ = write!(s, "{:>26}", format!("joint {j}"));
    }
    let _ = writeln!(s);
    if let (Some(r), Some(cmd), Some(jt)) = (c.std.get("real"), c.std.get("command"), c.std.get("joint_torque")) {
        for (k, name) in ["q [rad]", "qd [rad/s]", "qdd [rad/s²]", "torque [N m]"].iter().enumerate() {
            let _ = write!(s, "{name:<14}");
            for j in 0..NJ {
                let i = k * NJ + j;
                let cell = format!("{:.2}/{:.2}/{:.2} ({:.2})", r[i], cmd[i], jt[i], jt[i] / r[i]);
                let _ = write!(s, "{cell:>26}");
            }
            let _ = writeln!(s);
        }
    }
    let failed: Vec<&Check> = c.checks.iter().filter(|k| !k.pass).collect();
    let _ = writeln!(
        s,
        "\nbands (std within ±{:.0} %, joint-torque nMSE within ×{} of the real sample's and the order kept on every split): {} of {} checks pass{}",
        100.0 * c.bands.std_band,
        c.bands.nmse_factor,
        c.checks.len() - failed.len(),
        c.checks.len(),
        if failed.is_empty() { String::new() } else { "; missed:".into() }
    );
    for k in failed {
        let _ = writeln!(s, "  {:<44} {:>8.3}  (band {:.3} to {:.3})", k.name, k.value, k.lo, k.hi);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(model: &str, mean: f64) -> ModelResult {
        ModelResult {
            model: model.into(),
            label: model.into(),
            nmse_per_split: vec![[mean; NJ]],
            nmse_per_joint: [mean; NJ],
            nmse_mean: mean,
            nmse_mean_std: 0.0,
            fit_seconds: 0.0,
            predict_seconds: 0.0,
            n_params: 0,
            picked: vec![],
            selection: vec![],
        }
    }

    #[test]
    fn fixed_setting_removes_every_search_and_states_the_setting() {
        let models = crate::learn::params::ModelsSection::default();
        let (p, text) = fixed_setting(ModelKind::Svr, models.params(ModelKind::Svr));
        let s = p.get::<SvrParams>().unwrap();
        assert!(s.c_grid.is_empty() && s.epsilon_grid.is_empty() && s.gamma_grid.is_empty() && s.fit_rows.is_none());
        assert_eq!(text, format!("C {}, ε {}, γ 1/21, every training row", s.c, s.epsilon));
        let (p, text) = fixed_setting(ModelKind::Rbf, models.params(ModelKind::Rbf));
        assert!(p.get::<RbfParams>().unwrap().centres_grid.is_empty());
        assert_eq!(text, "1000 centres");
        let mut auto = TensorParams { blend: 3, ..TensorParams::default() };
        auto.rank = None;
        let (p, text) = fixed_setting(ModelKind::Parafac, ModelParams::new(ModelKind::Parafac, auto));
        let t = p.get::<TensorParams>().unwrap();
        assert_eq!((t.rank, t.blend), (Some(40), 1));
        assert!(text.starts_with("rank 40"), "{text}");
        let gp = GpParams { scale_factors: vec![0.5, 2.0], mean_candidate: true, ..GpParams::default() };
        let (p, text) = fixed_setting(ModelKind::Gp, ModelParams::new(ModelKind::Gp, gp));
        let g = p.get::<GpParams>().unwrap();
        assert!(g.scale_factors.is_empty() && !g.mean_candidate);
        assert!(text.contains("1600 rows"), "{text}");
    }

    #[test]
    fn order_swaps_ignore_ties_and_find_reversals() {
        let real = [result("linear", 11.8), result("rbf", 2.56), result("svr", 2.57), result("gp", 1.7)];
        // rbf and svr swap (a tie on the real sample); svr and linear swap (not a tie)
        let sim = [result("linear", 15.6), result("rbf", 8.4), result("svr", 24.9), result("gp", 5.4)];
        assert_eq!(order_swaps(&real, &sim, 0.1), vec![("linear".to_string(), "svr".to_string())]);
        assert!(order_swaps(&real, &real, 0.1).is_empty());
    }

    #[test]
    fn checks_flag_a_torque_std_out_of_band() {
        let mut std = BTreeMap::new();
        std.insert("real".to_string(), vec![1.0; NCOL]);
        let mut sim = vec![1.1; NCOL];
        sim[3 * NJ] = 0.5;
        std.insert("joint_torque".to_string(), sim);
        let c = checks(&BTreeMap::new(), &std, &Bands::default());
        assert_eq!(c.len(), NCOL);
        let failed: Vec<&str> = c.iter().filter(|k| !k.pass).map(|k| k.name.as_str()).collect();
        assert_eq!(failed, vec!["std torque joint 1"]);
    }
}
