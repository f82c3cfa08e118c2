//! The paper's offline protocol on any SARCOS-layout dataset: repeated
//! seeded splits, every model fitted on the training part (early stopping on
//! the validation part), nMSE on the test part relative to the variance of the
//! target on the training part.

use std::time::Instant;

use serde::Serialize;

use crate::data::metrics::{mean, nmse_percent, variance_per_joint};
use crate::data::{split, Dataset, SplitKind};
use crate::learn::{FitData, FitError, FittedModel, ModelKind, ModelParams, ProgressFn};
use crate::sim::arm::NJ;

/// Results of one model over all splits.
#[derive(Clone, Debug, Serialize)]
pub struct ModelResult {
    pub model: String,
    pub label: String,
    /// Per split, per joint nMSE in percent.
    pub nmse_per_split: Vec<[f64; NJ]>,
    /// Mean over splits, per joint.
    pub nmse_per_joint: [f64; NJ],
    /// Mean over joints and splits.
    pub nmse_mean: f64,
    /// Standard deviation over splits of the per-split mean nMSE.
    pub nmse_mean_std: f64,
    /// Mean fit time per split, s.
    pub fit_seconds: f64,
    /// Mean prediction time for the test part per split, s.
    pub predict_seconds: f64,
    pub n_params: usize,
    /// Per split: the ranks and core penalty picked by validation (`auto` tensor models).
    pub picked: Vec<Option<String>>,
    /// Per split: every candidate tried and its validation nMSE.
    pub selection: Vec<Option<crate::learn::model::Selection>>,
}

impl ModelResult {
    fn from_runs(
        kind: ModelKind,
        label: String,
        runs: Vec<([f64; NJ], f64, f64)>,
        n_params: usize,
        selection: Vec<Option<crate::learn::model::Selection>>,
    ) -> ModelResult {
        let per: Vec<[f64; NJ]> = runs.iter().map(|r| r.0).collect();
        let k = per.len().max(1) as f64;
        let per_joint: [f64; NJ] = std::array::from_fn(|j| per.iter().map(|p| p[j]).sum::<f64>() / k);
        let means: Vec<f64> = per.iter().map(|p| mean(p)).collect();
        let m = mean(&means);
        let sd = if means.len() > 1 {
            (means.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (means.len() - 1) as f64).sqrt()
        } else {
            0.0
        };
        ModelResult {
            model: kind.name().to_string(),
            label,
            nmse_per_split: per,
            nmse_per_joint: per_joint,
            nmse_mean: m,
            nmse_mean_std: sd,
            fit_seconds: runs.iter().map(|r| r.1).sum::<f64>() / k,
            predict_seconds: runs.iter().map(|r| r.2).sum::<f64>() / k,
            n_params,
            picked: selection.iter().map(|s| s.as_ref().map(|s| s.candidates[s.picked].label.clone())).collect(),
            selection,
        }
    }

    /// The picks over splits, most frequent first, e.g. "R 15·15·15, λ 1e-3 (7×), R 10·10·10, λ 1e-4 (3×)".
    pub fn picks_summary(&self) -> Option<String> {
        let mut counts: Vec<(String, usize)> = Vec::new();
        for p in self.picked.iter().flatten() {
            match counts.iter_mut().find(|c| &c.0 == p) {
                Some(c) => c.1 += 1,
                None => counts.push((p.clone(), 1)),
            }
        }
        if counts.is_empty() {
            return None;
        }
        counts.sort_by_key(|c| std::cmp::Reverse(c.1));
        Some(counts.iter().map(|(p, k)| format!("{p} ({k}×)")).collect::<Vec<_>>().join("; "))
    }
}

/// Called with (model, split, test rows, predictions n × 7) after each prediction.
pub type OnPredict<'a> = dyn FnMut(&str, usize, &Dataset, &[f64]) + 'a;

/// One evaluation: which models, how many splits of which kind.
pub struct EvalConfig<'a> {
    pub models: &'a [(String, ModelParams)],
    pub splits: usize,
    pub split: SplitKind,
    pub seed: u64,
}

/// Fits and scores every model on every split. `on_model(label, split)` is
/// called before each fit; `progress` receives the training progress.
pub fn evaluate(
    ds: &Dataset,
    cfg: &EvalConfig,
    on_model: &mut dyn FnMut(&str, usize),
    progress: Option<ProgressFn>,
    on_predict: &mut OnPredict,
) -> Result<Vec<ModelResult>, FitError> {
    let mut runs: Vec<Vec<([f64; NJ], f64, f64)>> = vec![Vec::new(); cfg.models.len()];
    let mut n_params = vec![0; cfg.models.len()];
    let mut selections: Vec<Vec<_>> = vec![Vec::new(); cfg.models.len()];
    if cfg.split == SplitKind::Random {
        if let Some((label, _)) = cfg.models.iter().find(|(_, p)| p.kind().spec().window(p).is_some()) {
            return Err(FitError::Data {
                model: "split",
                msg: format!("{label} takes a window of rows, and a random split has no time order to take it along; use the contiguous split"),
            });
        }
    }
    for s in 0..cfg.splits {
        let sp = split(ds.len(), cfg.split, cfg.seed, s)
            .map_err(|e| FitError::Data { model: "split", msg: e.to_string() })?;
        let data = FitData::new(ds, &sp.train, &sp.val);
        let train_y: Vec<f64> = sp.train.iter().flat_map(|&i| ds.target(i).iter().copied()).collect();
        let var = variance_per_joint(&train_y);
        let test = ds.subset(&sp.test);
        for (k, (label, params)) in cfg.models.iter().enumerate() {
            on_model(label, s);
            let t0 = Instant::now();
            let m = FittedModel::fit(params, &data, cfg.seed.wrapping_add(s as u64 * 1_000_003), progress)?;
            let fit_s = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let pred = m.predict_dataset(&test);
            let pred_s = t1.elapsed().as_secs_f64();
            on_predict(params.kind().name(), s, &test, &pred);
            runs[k].push((nmse_percent(&pred, &test.targets, &var), fit_s, pred_s));
            n_params[k] = m.n_params();
            selections[k].push(m.selection.clone());
        }
    }
    Ok(cfg
        .models
        .iter()
        .zip(runs)
        .zip(n_params)
        .zip(selections)
        .map(|((((label, p), r), np), sel)| ModelResult::from_runs(p.kind(), label.clone(), r, np, sel))
        .collect())
}

/// The paper's Table 1 layout: methods as rows, nMSE % per joint, mean ± std, times.
pub fn table(results: &[ModelResult]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let w = results.iter().map(|r| r.label.len()).max().unwrap_or(6).max(6);
    let _ = write!(s, "{:<w$}", "Method");
    for j in 1..=NJ {
        let _ = write!(s, " {:>7}", format!("DoF {j}"));
    }
    let _ = writeln!(s, "   {:>16}  {:>9} {:>10}", "Mean ± std (%)", "fit (s)", "predict (s)");
    for r in results {
        let _ = write!(s, "{:<w$}", r.label);
        for v in r.nmse_per_joint {
            let _ = write!(s, " {v:>7.2}");
        }
        let _ = writeln!(
            s,
            "   {:>16}  {:>9.2} {:>10.4}",
            format!("{:.2} ± {:.2}", r.nmse_mean, r.nmse_mean_std),
            r.fit_seconds,
            r.predict_seconds
        );
    }
    for r in results {
        if let Some(p) = r.picks_summary() {
            let _ = writeln!(s, "  {} picked by validation: {p}", r.label);
        }
    }
    s
}

/// The table as CSV.
pub fn table_csv(results: &[ModelResult]) -> String {
    let mut s = String::from("model,label");
    for j in 1..=NJ {
        s.push_str(&format!(",nmse_dof{j}"));
    }
    s.push_str(",nmse_mean,nmse_mean_std,fit_seconds,predict_seconds,n_params\n");
    for r in results {
        s.push_str(&format!("{},\"{}\"", r.model, r.label));
        for v in r.nmse_per_joint {
            s.push_str(&format!(",{v}"));
        }
        s.push_str(&format!(
            ",{},{},{},{},{}\n",
            r.nmse_mean, r.nmse_mean_std, r.fit_seconds, r.predict_seconds, r.n_params
        ));
    }
    s
}
