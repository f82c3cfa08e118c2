//! `harness predict`: torques of a saved model for every row of a data file.
use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use super::prepare_output;
use crate::data::{self, Dataset, NJ};

pub(super) fn cmd_predict(model: &Path, data_path: &Path, out: &Path, force: bool) -> Result<()> {
    let m = crate::learn::file::load(model)?;
    if m.takes_base() {
        anyhow::bail!(
            "{}: this {} model takes the residual base's torque as an input ([models.{}] base_feature = true), \
             which a data file does not hold; it runs in `harness run` only",
            model.display(),
            m.kind.name(),
            m.kind.name()
        );
    }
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
    // normalised by the variance of the model's training targets (stored in the model), as the paper and `harness sarcos` do
    let var: [f64; NJ] = std::array::from_fn(|j| m.std.y_std[j] * m.std.y_std[j]);
    let nmse = crate::data::metrics::nmse_percent(&pred, &ds.targets, &var);
    println!(
        "predicted {} rows with {} in {secs:.3} s; nMSE % against the file's torques (of the training-target variance) {}  mean {:.3}; wrote {}",
        ds.len(),
        m.kind.name(),
        nmse.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" "),
        crate::data::metrics::mean(&nmse),
        out.display()
    );
    Ok(())
}
