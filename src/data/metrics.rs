//! Pure metric functions.

use crate::sim::arm::NJ;

/// Per-joint variance of an n × 7 row-major matrix (population).
pub fn variance_per_joint(y: &[f64]) -> [f64; NJ] {
    let n = (y.len() / NJ).max(1) as f64;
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
pub fn nmse_percent(pred: &[f64], target: &[f64], var: &[f64; NJ]) -> [f64; NJ] {
    assert_eq!(pred.len(), target.len(), "prediction and target lengths differ");
    let n = (target.len() / NJ).max(1) as f64;
    let mut se = [0.0; NJ];
    for (p, t) in pred.chunks_exact(NJ).zip(target.chunks_exact(NJ)) {
        for j in 0..NJ {
            let d = p[j] - t[j];
            se[j] += d * d;
        }
    }
    std::array::from_fn(|j| 100.0 * se[j] / n / var[j])
}

pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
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
