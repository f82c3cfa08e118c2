//! `harness fit`: one model on a SARCOS-layout file, saved as a model file.
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};

use super::{parse_kind, prepare_output, HyperArgs, TrainProgress};
use crate::data::{self, Dataset, SplitKind};
use crate::learn::{FitData, FittedModel};

#[allow(clippy::too_many_arguments)]
pub(super) fn cmd_fit(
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
    if kind.spec().window(&params).is_some() {
        anyhow::bail!(
            "{model} takes a window of rows: `harness fit` splits the rows of a file at random, which has no time order to take it along; `harness run` fits it on a scenario's episodes"
        );
    }
    prepare_output(out, force)?;
    let ds = Dataset::from_path(data_path)?;
    let sp = data::split(ds.len(), SplitKind::Random, seed, 0).with_context(|| data_path.display().to_string())?;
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
    let val = ds.subset(&sp.val);
    let pred = m.predict_dataset(&val);
    let train_y: Vec<f64> = train.iter().flat_map(|&i| ds.target(i).iter().copied()).collect();
    let nmse =
        crate::data::metrics::nmse_percent(&pred, &val.targets, &crate::data::metrics::variance_per_joint(&train_y));
    crate::learn::file::save(&m, out)?;
    if let Some(sel) = &m.selection {
        println!("rank and core penalty by validation (mean nMSE % on the early-stopping rows):");
        for (i, c) in sel.candidates.iter().enumerate() {
            let mark = if i == sel.picked {
                "  <- picked"
            } else if sel.averaged.contains(&i) {
                "  <- averaged in (blend)"
            } else {
                ""
            };
            println!("  {:<24} {:>7.3}  {:>6.1} s{mark}", c.label, c.val_nmse, c.fit_s);
        }
    }
    println!(
        "fitted {} on {} rows in {secs:.2} s ({} parameters); nMSE % on the early-stopping rows (chose the epoch, not held out) {}  mean {:.3}; wrote {}",
        kind.name(),
        train.len(),
        m.n_params(),
        nmse.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" "),
        crate::data::metrics::mean(&nmse),
        out.display()
    );
    Ok(())
}
