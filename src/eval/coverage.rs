//! How far an evaluation movement lies from the training data: for every
//! sample (q, qd, qdd) of the movement, the Euclidean distance to its nearest
//! training row in the 21-dimensional input space standardised by the training
//! rows' mean and standard deviation. Reported as median and 95th percentile,
//! next to the same figures for a held-out training episode (what "inside the
//! training distribution" looks like), and the peak speed relative to the
//! training data's.

use serde::Serialize;

use crate::data::{Dataset, NIN, NJ};

/// Coverage figures of one movement.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Coverage {
    /// Median nearest-training-row distance (standardised units).
    pub nn_distance_median: f64,
    /// 95th percentile of that distance.
    pub nn_distance_p95: f64,
    /// The same two figures for the held-out (test) training episodes.
    pub held_out_median: f64,
    pub held_out_p95: f64,
    /// Largest |qd| of the movement over the largest |qd| of the training
    /// rows, worst joint (> 1: faster than anything in training).
    pub speed_ratio: f64,
    /// Largest |qdd| ratio in the same sense.
    pub acceleration_ratio: f64,
    /// Samples compared.
    pub samples: usize,
}

/// Standardised training inputs and the scaling, for nearest-neighbour queries.
pub struct TrainingCloud {
    mean: [f64; NIN],
    std: [f64; NIN],
    x: Vec<f64>,
    peak: [f64; NIN],
}

impl TrainingCloud {
    pub fn new(ds: &Dataset, train: &[usize]) -> TrainingCloud {
        let n = train.len().max(1) as f64;
        let mut mean = [0.0; NIN];
        let mut peak = [0.0f64; NIN];
        for &i in train {
            for (c, v) in ds.input(i).iter().enumerate() {
                mean[c] += v / n;
                peak[c] = peak[c].max(v.abs());
            }
        }
        let mut std = [0.0; NIN];
        for &i in train {
            for (c, v) in ds.input(i).iter().enumerate() {
                std[c] += (v - mean[c]).powi(2) / n;
            }
        }
        for s in &mut std {
            *s = s.sqrt().max(1e-12);
        }
        let mut x = Vec::with_capacity(train.len() * NIN);
        for &i in train {
            x.extend(ds.input(i).iter().enumerate().map(|(c, v)| (v - mean[c]) / std[c]));
        }
        TrainingCloud { mean, std, x, peak }
    }

    /// Nearest-row distance of each query (raw inputs, 21 per row).
    pub fn distances(&self, queries: &[[f64; NIN]]) -> Vec<f64> {
        queries
            .iter()
            .map(|q| {
                let z: [f64; NIN] = std::array::from_fn(|c| (q[c] - self.mean[c]) / self.std[c]);
                let mut best = f64::INFINITY;
                for row in self.x.chunks_exact(NIN) {
                    let mut d = 0.0;
                    for c in 0..NIN {
                        let e = row[c] - z[c];
                        d += e * e;
                        if d >= best {
                            break;
                        }
                    }
                    best = best.min(d);
                }
                best.sqrt()
            })
            .collect()
    }

    /// Peak |value| of input column c in the training rows.
    pub fn peak(&self, c: usize) -> f64 {
        self.peak[c]
    }
}

/// The p-quantile (0..1) of `v` (sorted copy, nearest rank).
pub fn quantile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((p * (s.len() - 1) as f64).round() as usize).min(s.len() - 1);
    s[k]
}

/// Coverage of `movement` (raw input rows) against the cloud;
/// `held_out_distances` are [`TrainingCloud::distances`] of held-out training rows.
pub fn coverage(cloud: &TrainingCloud, movement: &[[f64; NIN]], held_out_distances: &[f64]) -> Coverage {
    let d = cloud.distances(movement);
    let h = held_out_distances;
    let ratio = |off: usize| {
        (0..NJ)
            .map(|j| {
                let peak = movement.iter().map(|r| r[off + j].abs()).fold(0.0, f64::max);
                peak / cloud.peak(off + j).max(1e-12)
            })
            .fold(0.0, f64::max)
    };
    Coverage {
        nn_distance_median: quantile(&d, 0.5),
        nn_distance_p95: quantile(&d, 0.95),
        held_out_median: quantile(h, 0.5),
        held_out_p95: quantile(h, 0.95),
        speed_ratio: ratio(NJ),
        acceleration_ratio: ratio(2 * NJ),
        samples: movement.len(),
    }
}
