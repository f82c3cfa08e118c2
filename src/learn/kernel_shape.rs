//! What each Gaussian kernel of a tensor model's mode sees
//! (`[models.<tensor kind>] kernels`).

use serde::{Deserialize, Serialize};

/// What each Gaussian kernel of a tensor model's mode sees.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KernelShape {
    /// All 7 inputs of its mode, with a full metric D = L·Lᵀ and a k-means
    /// centre in 7-D (the paper).
    #[default]
    Mode,
    /// One joint's input: kernel r of a mode sees joint r mod 7 alone,
    /// exp(−d_r (x_j − μ_r)²), its centres at evenly spaced quantiles of that
    /// joint's training values. A mode's basis then spans sums of functions
    /// of one joint each (an extension, for effects along one joint's angle
    /// or velocity: ripple, Stribeck friction, deadzones).
    Joint,
    /// Both: of a mode's R kernels the first ⌈R/2⌉ see the whole mode, the
    /// others one joint each (in turn, joint 1 first).
    Mixed,
}

impl KernelShape {
    /// The joint kernel `r` of a mode with `rank` kernels sees, or `None` for
    /// a kernel over the whole mode.
    pub fn joint_of(self, r: usize, rank: usize) -> Option<usize> {
        let full = rank.div_ceil(2);
        match self {
            KernelShape::Mode => None,
            KernelShape::Joint => Some(r % crate::data::NJ),
            KernelShape::Mixed => (r >= full).then(|| (r - full) % crate::data::NJ),
        }
    }
}
