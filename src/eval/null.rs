//! The null-model controls of `harness run --null-models[=KIND]`: models that
//! learned nothing, run through the same protocol as the real ones, so a
//! gate that also holds for them is seen not to tell a model that learned
//! from one that did not.
//!
//! - `zero`: every learned model predicts zero torque (a plain model is PD
//!   alone, a residual its base).
//! - `mean`: every learned model predicts the per-joint mean of its own
//!   target over the training rows (a plain model the mean command, a
//!   residual its base plus the mean residual).
//! - `shuffled`: the targets are permuted across the rows of the training
//!   part and, apart, of the validation part (a row keeps its input and gets
//!   another row's target, almost always one of another episode), and every
//!   kind is then fitted as usual, validation and selection included: a model
//!   with the capacity to fit noise, given nothing to learn.
//!
//! What every kind shares: the model-based baselines and the bounds are the
//! real run's; practice never refits a control model; an external model,
//! which harness cannot refit, predicts zero under `zero` and its target's
//! training mean under `mean` and `shuffled`; on the SARCOS rows the plain
//! kinds get the same control (permuted within the SARCOS training and
//! validation rows).

use crate::data::{rng_for, Dataset, NJ};

/// Which control a `--null-models` run is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NullModels {
    Zero,
    Mean,
    Shuffled,
}

impl NullModels {
    /// Every control, in the order `--check-gates` runs them.
    pub const ALL: [NullModels; 3] = [NullModels::Zero, NullModels::Mean, NullModels::Shuffled];

    pub fn name(self) -> &'static str {
        match self {
            NullModels::Zero => "zero",
            NullModels::Mean => "mean",
            NullModels::Shuffled => "shuffled",
        }
    }

    /// What the control's learned models are, for the report and the tables.
    pub fn note(self) -> &'static str {
        match self {
            NullModels::Zero => {
                "a control run: nothing was fitted and every learned model predicts zero (a plain model is PD alone, a residual its base)"
            }
            NullModels::Mean => {
                "a control run: nothing was fitted and every learned model predicts the training mean of its target (a residual: its base plus the mean residual)"
            }
            NullModels::Shuffled => {
                "a control run: every learned model was fitted as usual on targets permuted across the training rows (and, apart, the validation rows), so it had nothing to learn; external models predict their target's training mean"
            }
        }
    }
}

impl std::str::FromStr for NullModels {
    type Err = String;
    fn from_str(s: &str) -> Result<NullModels, String> {
        NullModels::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("expected `zero`, `mean` or `shuffled`, got '{s}'"))
    }
}

impl std::fmt::Display for NullModels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Stream of the shuffled control's permutations (apart from every other draw).
const SHUFFLE_STREAM: u64 = 0x6e75_6c6c;

/// What a model predicts in the control `null` (None: the real run): a
/// constant — zero, or the per-joint mean of `ds`'s targets over `rows` —
/// or None where it is fitted as usual (`shuffled`, for a model harness can
/// refit; a file it cannot refit gets the mean).
pub fn constant(null: Option<NullModels>, ds: &Dataset, rows: &[usize], refittable: bool) -> Option<[f64; NJ]> {
    match null? {
        NullModels::Zero => Some([0.0; NJ]),
        NullModels::Shuffled if refittable => None,
        _ => Some(target_mean(ds, rows)),
    }
}

/// Per-joint mean of the targets of `rows` (zero without rows).
pub fn target_mean(ds: &Dataset, rows: &[usize]) -> [f64; NJ] {
    let mut m = [0.0; NJ];
    for &i in rows {
        for (a, v) in m.iter_mut().zip(ds.target(i)) {
            *a += v;
        }
    }
    let n = rows.len().max(1) as f64;
    m.map(|a| a / n)
}

/// `ds` with the targets of each part's rows permuted among that part's rows
/// (inputs and episodes kept), the same permutation for the same `seed`;
/// rows in no part keep their targets.
pub fn shuffled(ds: &Dataset, parts: &[&[usize]], seed: u64) -> Dataset {
    use rand::seq::SliceRandom as _;
    let mut out = ds.clone();
    let mut rng = rng_for(seed, SHUFFLE_STREAM);
    for rows in parts {
        let mut from = rows.to_vec();
        from.shuffle(&mut rng);
        for (&to, &src) in rows.iter().zip(&from) {
            out.targets[to * NJ..(to + 1) * NJ].copy_from_slice(ds.target(src));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize) -> Dataset {
        let mut d = Dataset::with_capacity(n);
        for i in 0..n {
            d.inputs.extend((0..21).map(|c| (i * 100 + c) as f64));
            d.targets.extend((0..NJ).map(|j| (i * 10 + j) as f64));
            d.episode.push((i / 10) as u32);
        }
        d
    }

    #[test]
    fn shuffling_permutes_targets_within_each_part_only() {
        let d = data(60);
        let train: Vec<usize> = (0..40).collect();
        let val: Vec<usize> = (40..50).collect();
        let s = shuffled(&d, &[&train, &val], 7);
        assert_eq!(s.inputs, d.inputs);
        assert_eq!(s.episode, d.episode);
        // rows 50.. are in no part: untouched
        assert_eq!(&s.targets[50 * NJ..], &d.targets[50 * NJ..]);
        for part in [&train, &val] {
            // each part's targets are a permutation of its own rows' targets, whole rows kept
            let mut got: Vec<usize> = part.iter().map(|&i| s.target(i)[0] as usize / 10).collect();
            assert!(part.iter().all(|&i| s.target(i).iter().enumerate().all(|(j, v)| *v as usize % 10 == j)));
            let moved = part.iter().zip(&got).filter(|(a, b)| a != b).count();
            assert!(moved > part.len() / 2, "{moved} of {} rows moved", part.len());
            got.sort();
            assert_eq!(&got, part);
        }
        // most training rows now carry another episode's target
        let other = train.iter().filter(|&&i| s.target(i)[0] as usize / 100 != i / 10).count();
        assert!(other > 25, "{other}");
        assert_eq!(shuffled(&d, &[&train, &val], 7).targets, s.targets, "same seed, same permutation");
        assert_ne!(shuffled(&d, &[&train, &val], 8).targets, s.targets);
    }

    #[test]
    fn the_mean_is_over_the_given_rows() {
        let d = data(5);
        assert_eq!(target_mean(&d, &[1, 3]), std::array::from_fn(|j| 20.0 + j as f64));
        assert_eq!(target_mean(&d, &[]), [0.0; NJ]);
    }

    #[test]
    fn names_round_trip() {
        for k in NullModels::ALL {
            assert_eq!(k.name().parse::<NullModels>(), Ok(k));
        }
        assert!("none".parse::<NullModels>().unwrap_err().contains("`zero`, `mean` or `shuffled`"));
    }
}
