//! Stage 4, control: evaluation references (figure-eight by IK, joint sines)
//! and the PD + feedforward closed loop with its feedforward sources (none,
//! nominal rigid body, a fitted model, the bounds: static oracle, ILC, oracle) → [`Rollout`]. Depends on
//! `sim`, `data` (movement types) and `learn` (fitted models).

pub mod baselines;
pub mod closed_loop;
pub mod delay;
pub mod drawn;
pub mod friction;
pub mod gram;
pub mod identified;
pub mod identify;
pub mod ilc;
pub mod oracle;
pub mod physical;
pub mod reference;
pub mod tick_memory;

pub use closed_loop::*;
