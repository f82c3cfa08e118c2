//! Stage 1, the simulated arm: the MuJoCo layer (the only `unsafe` besides the
//! libsvm bindings), the URDF arm and its MJCF, the plant with every effect the
//! nominal rigid-body model does not know, the nominal and the true rigid
//! body's inverse dynamics. Also the settings building blocks every stage uses. Depends on
//! nothing else in the crate.

pub mod arm;
pub mod config;
pub mod effects;
pub mod mujoco;
pub mod nominal;
pub mod plant;
pub mod settings;
pub mod urdf;
