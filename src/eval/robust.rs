//! A verdict one movement cannot swing: movements a controller lost are
//! named and counted rather than averaged in, and beside the pooled RMSE
//! ratio come the median and the geometric mean of the per-reference
//! ratios and the pooled ratio over the references neither controller lost.
//!
//! A reference is *lost* by a controller whose largest joint error on it
//! exceeds `[evaluation] lost_rad` (or that diverged there).

use crate::control::Tracking;

/// One controller's outcome on one reference: its RMSE, ticks and whether it was lost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    pub rmse_rad: f64,
    pub ticks: usize,
    pub lost: bool,
}

impl Outcome {
    pub fn of(t: &Tracking, lost_rad: f64) -> Outcome {
        Outcome { rmse_rad: t.rmse_rad, ticks: t.ticks, lost: t.max_abs_rad > lost_rad }
    }
}

/// Ratios of `base` over `me` across references (bigger: `me` tracks better).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ratios {
    /// Median of the per-reference ratios RMSE_base / RMSE_me.
    pub median: f64,
    /// Their geometric mean.
    pub geomean: f64,
    /// Pooled RMSE ratio over the references neither lost (None: none left).
    pub kept: Option<f64>,
}

/// `base[r]`, `me[r]`: the two controllers on the same references (None
/// where one did not run there); None when no reference has both.
pub fn ratios(base: &[Option<Outcome>], me: &[Option<Outcome>]) -> Option<Ratios> {
    let pairs: Vec<(Outcome, Outcome)> =
        base.iter().zip(me).filter_map(|(b, m)| Some(((*b)?, (*m)?))).filter(|(_, m)| m.rmse_rad > 0.0).collect();
    if pairs.is_empty() {
        return None;
    }
    let mut r: Vec<f64> = pairs.iter().map(|(b, m)| b.rmse_rad / m.rmse_rad).collect();
    r.sort_by(f64::total_cmp);
    let n = r.len();
    let median = if n % 2 == 1 { r[n / 2] } else { 0.5 * (r[n / 2 - 1] + r[n / 2]) };
    let geomean = (r.iter().map(|x| x.ln()).sum::<f64>() / n as f64).exp();
    let kept: Vec<&(Outcome, Outcome)> = pairs.iter().filter(|(b, m)| !b.lost && !m.lost).collect();
    let pooled = |f: &dyn Fn(&(Outcome, Outcome)) -> Outcome| {
        let w: f64 = kept.iter().map(|p| f(p).ticks as f64).sum();
        (kept.iter().map(|p| f(p).ticks as f64 * f(p).rmse_rad.powi(2)).sum::<f64>() / w).sqrt()
    };
    let kept = (!kept.is_empty()).then(|| pooled(&|p| p.0) / pooled(&|p| p.1));
    Some(Ratios { median, geomean, kept })
}

/// Pooled RMSE over the references a controller did not lose (None: it lost every one).
pub fn kept_rmse(me: &[Option<Outcome>]) -> Option<f64> {
    let kept: Vec<Outcome> = me.iter().flatten().filter(|o| !o.lost).copied().collect();
    let w: f64 = kept.iter().map(|o| o.ticks as f64).sum();
    (w > 0.0).then(|| (kept.iter().map(|o| o.ticks as f64 * o.rmse_rad.powi(2)).sum::<f64>() / w).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(rmse: f64, lost: bool) -> Option<Outcome> {
        Some(Outcome { rmse_rad: rmse, ticks: 100, lost })
    }

    #[test]
    fn one_lost_movement_swings_the_pooled_ratio_but_not_the_median_or_the_kept_ratio() {
        // the base tracks 2x worse than `me` on four references and loses the fifth (0.5 rad)
        let base = [o(0.02, false), o(0.02, false), o(0.02, false), o(0.02, false), o(0.5, true)];
        let me = [o(0.01, false), o(0.01, false), o(0.01, false), o(0.01, false), o(0.01, false)];
        let r = ratios(&base, &me).unwrap();
        assert_eq!(r.median, 2.0);
        assert!((r.kept.unwrap() - 2.0).abs() < 1e-12, "{r:?}");
        // the geometric mean moves, but by far less than the pooled ratio (22.4x)
        let pooled = ((4.0 * 0.02f64.powi(2) + 0.25) / 5.0).sqrt() / 0.01;
        assert!(pooled > 20.0 && r.geomean < 4.0, "pooled {pooled}, geomean {}", r.geomean);
        assert_eq!(kept_rmse(&base), Some(0.02));
        assert!(ratios(&[None], &[o(0.01, false)]).is_none());
        assert!(kept_rmse(&[o(1.0, true)]).is_none());
    }
}
