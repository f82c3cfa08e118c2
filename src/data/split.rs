//! Splits of a dataset into training, validation and test rows: random (the
//! paper's protocol for SARCOS) or contiguous blocks of a time series.

use super::rng_for;

/// How rows are divided into training, validation and test parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitKind {
    /// The paper's protocol: a random 90/10 train/test split, 5 % of train held out for validation.
    Random,
    /// Train and test are different time segments: the test part is a contiguous
    /// block (a different one per repeat), the validation part the contiguous block
    /// just before it; a random split of a 100 Hz series puts near-duplicate
    /// neighbours on both sides.
    Contiguous,
}

impl SplitKind {
    pub fn name(self) -> &'static str {
        match self {
            SplitKind::Random => "random",
            SplitKind::Contiguous => "contiguous",
        }
    }
}

/// Row indices of one split.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Split {
    pub train: Vec<usize>,
    pub val: Vec<usize>,
    pub test: Vec<usize>,
}

/// Fraction of the rows in the test part.
pub const TEST_FRACTION: f64 = 0.10;
/// Fraction of the training part held out for validation.
pub const VAL_FRACTION: f64 = 0.05;

/// Too few rows for a train, validation and test part.
#[derive(Debug, thiserror::Error)]
#[error("a split into training, validation and test rows needs at least 3 rows, got {0}")]
pub struct TooFewRows(pub usize);

/// Split number `repeat` of `n` rows, seeded, with the paper's fractions.
pub fn split(n: usize, kind: SplitKind, seed: u64, repeat: usize) -> Result<Split, TooFewRows> {
    split_with(n, kind, seed, repeat, TEST_FRACTION)
}

/// Like [`split`] with another test fraction (validation stays 5 % of the rest).
pub fn split_with(
    n: usize,
    kind: SplitKind,
    seed: u64,
    repeat: usize,
    test_fraction: f64,
) -> Result<Split, TooFewRows> {
    use rand::seq::SliceRandom;
    if n < 3 {
        return Err(TooFewRows(n));
    }
    let n_test = ((n as f64) * test_fraction).round().max(1.0) as usize;
    let n_rest = n - n_test.min(n);
    let n_val = ((n_rest as f64) * VAL_FRACTION).round() as usize;
    match kind {
        SplitKind::Random => {
            let mut rng = rng_for(seed, 1000 + repeat as u64);
            let mut idx: Vec<usize> = (0..n).collect();
            idx.shuffle(&mut rng);
            let test = idx[..n_test].to_vec();
            let val = idx[n_test..n_test + n_val].to_vec();
            let train = idx[n_test + n_val..].to_vec();
            Ok(Split { train, val, test })
        }
        SplitKind::Contiguous => {
            // ten test blocks cover the data; repeat k uses block k mod 10, shifted by the seed
            let blocks = ((1.0 / test_fraction).round() as usize).max(1);
            let shift = (seed as usize).wrapping_mul(7919) % n.max(1);
            let start = (shift + (repeat % blocks) * n / blocks) % n.max(1);
            let test: Vec<usize> = (0..n_test).map(|k| (start + k) % n).collect();
            let vstart = (start + n - n_val) % n.max(1);
            let val: Vec<usize> = (0..n_val).map(|k| (vstart + k) % n).collect();
            let mut used = vec![false; n];
            for &i in test.iter().chain(&val) {
                used[i] = true;
            }
            let train = (0..n).filter(|&i| !used[i]).collect();
            Ok(Split { train, val, test })
        }
    }
}

/// Too few episodes to hold whole ones out.
#[derive(Debug, thiserror::Error)]
#[error("an episode-wise split needs at least 3 episodes (train, validation, test), got {0}; generate more rows or shorter episodes (data.rows, data.episode_s)")]
pub struct TooFewEpisodes(pub usize);

/// Whole episodes held out: `test_fraction` of the episodes (at least one)
/// for testing, 5 % of the rest (at least one) for validation, the others for
/// training — so no test or validation row has a neighbour 10 ms away in the
/// training part. `episode[i]` is row i's episode id; the assignment is seeded.
pub fn split_episodes(episode: &[u32], seed: u64, test_fraction: f64) -> Result<EpisodeSplit, TooFewEpisodes> {
    use rand::seq::SliceRandom;
    let mut ids: Vec<u32> = episode.to_vec();
    ids.sort_unstable();
    ids.dedup();
    let e = ids.len();
    if e < 3 {
        return Err(TooFewEpisodes(e));
    }
    let n_test = ((e as f64 * test_fraction).round() as usize).clamp(1, e - 2);
    let n_val = (((e - n_test) as f64 * VAL_FRACTION).round() as usize).clamp(1, e - n_test - 1);
    let mut rng = rng_for(seed, super::stream::EPISODE_SPLIT);
    ids.shuffle(&mut rng);
    let mut test_ep = ids[..n_test].to_vec();
    let mut val_ep = ids[n_test..n_test + n_val].to_vec();
    test_ep.sort_unstable();
    val_ep.sort_unstable();
    let mut split = Split { train: Vec::new(), val: Vec::new(), test: Vec::new() };
    for (i, ep) in episode.iter().enumerate() {
        if test_ep.binary_search(ep).is_ok() {
            split.test.push(i);
        } else if val_ep.binary_search(ep).is_ok() {
            split.val.push(i);
        } else {
            split.train.push(i);
        }
    }
    Ok(EpisodeSplit { split, test_episodes: test_ep, val_episodes: val_ep, episodes: e })
}

/// A split by whole episodes and which episodes went where.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeSplit {
    pub split: Split,
    pub test_episodes: Vec<u32>,
    pub val_episodes: Vec<u32>,
    /// Episodes in the data.
    pub episodes: usize,
}
