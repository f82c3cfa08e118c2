//! ε-SVR with a Gaussian kernel, one per joint, trained by libsvm on
//! standardised inputs and targets (joints in parallel).

use super::params::SvrParams;
use super::{parallel_map, FitData, FitError};
use crate::data::NIN;
use crate::data::NJ;
use crate::learn::libsvm::{train_svr, SvrSettings, TrainedSvr};

pub fn fit(p: &SvrParams, data: &FitData, threads: usize) -> Result<Vec<TrainedSvr>, FitError> {
    let n = data.n();
    if n == 0 {
        return Err(FitError::Data { model: "svr", msg: "no training rows".into() });
    }
    let s = SvrSettings {
        c: p.c,
        epsilon: p.epsilon,
        gamma: p.gamma.unwrap_or(1.0 / NIN as f64),
        tolerance: p.tolerance,
        cache_mb: p.cache_mb,
    };
    let res = parallel_map(NJ, threads, &|j| {
        let y: Vec<f64> = (0..n).map(|i| data.y[i * NJ + j]).collect();
        train_svr(&data.x, &y, NIN, &s)
    });
    res.into_iter().map(|r| r.map_err(|msg| FitError::Svm { model: "svr", msg })).collect()
}
