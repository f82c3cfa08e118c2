//! The simulated arm: MuJoCo layer, URDF arm, plant and the effects the
//! nominal model does not know.
pub mod arm;
pub mod effects;
pub mod mujoco;
pub mod plant;
