//! References and the closed loop.
pub mod closed_loop;
pub mod reference;

pub use closed_loop::*;
