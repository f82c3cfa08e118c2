//! `harness predict`: torques of a saved model for every row of a data file.
use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use super::prepare_output;
use crate::data::{self, Dataset, NJ};

pub(super) fn cmd_predict(model: &Path, data_path: &Path, out: &Path, force: bool) -> Result<()> {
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
    let nmse =
        crate::data::metrics::nmse_percent(&pred, &ds.targets, &crate::data::metrics::variance_per_joint(&ds.targets));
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
