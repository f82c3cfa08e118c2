//! Pure metric functions.

use crate::sim::arm::NJ;

/// Per-joint variance of an n × 7 row-major matrix (population); NaN for no rows.
pub fn variance_per_joint(y: &[f64]) -> [f64; NJ] {
    if y.len() < NJ {
        return [f64::NAN; NJ];
    }
    let n = (y.len() / NJ) as f64;
    let mut mean = [0.0; NJ];
    for r in y.chunks_exact(NJ) {
        for j in 0..NJ {
            mean[j] += r[j];
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = [0.0; NJ];
    for r in y.chunks_exact(NJ) {
        for j in 0..NJ {
            let d = r[j] - mean[j];
            var[j] += d * d;
        }
    }
    var.map(|v| v / n)
}

/// Normalised MSE per joint in percent: 100 · MSE(pred, target) / var_j,
/// where `var` is the target variance of the training part (or of the
/// evaluated data for models that are not fitted).
///
/// Empty input (or predictions and targets of different lengths, a caller's
/// bug) gives NaN, which reports say as "metric is NaN" — never a silent 0.
pub fn nmse_percent(pred: &[f64], target: &[f64], var: &[f64; NJ]) -> [f64; NJ] {
    if pred.len() != target.len() || target.len() < NJ {
        return [f64::NAN; NJ];
    }
    let n = (target.len() / NJ) as f64;
    let mut se = [0.0; NJ];
    for (p, t) in pred.chunks_exact(NJ).zip(target.chunks_exact(NJ)) {
        for j in 0..NJ {
            let d = p[j] - t[j];
            se[j] += d * d;
        }
    }
    std::array::from_fn(|j| 100.0 * se[j] / n / var[j])
}

/// The mean; NaN for no values.
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn nmse_of_mean_predictor_is_100() {
        let y: Vec<f64> = (0..70).map(|i| (i as f64 * 0.37).sin() * (1 + i % 7) as f64).collect();
        let var = variance_per_joint(&y);
        let mut m = [0.0; NJ];
        for r in y.chunks_exact(NJ) {
            for j in 0..NJ {
                m[j] += r[j] / 10.0;
            }
        }
        let pred: Vec<f64> = (0..10).flat_map(|_| m).collect();
        for v in nmse_percent(&pred, &y, &var) {
            assert!((v - 100.0).abs() < 1e-9, "{v}");
        }
        assert!(nmse_percent(&y, &y, &var).iter().all(|&v| v == 0.0));
    }
}
