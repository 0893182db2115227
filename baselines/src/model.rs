//! The nominal model the model-based controllers use: Ĥ(q), and v̂(q, q̇) = B̂(q)·v_b + Ĉ(q)·v_c
//! with the nominal inertia (never the sampled true plant).

use env_core::dynamics::{inverse_dynamics, Inertia};
use env_core::params::PlantParams;
use env_core::Vec3;

/// The nominal rigid-rotor model (inertia only: friction, gain errors and disturbances are the
/// uncertainty the feedback must handle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NominalModel {
    /// Nominal principal inertia, kg·m².
    pub inertia: Inertia,
    /// Nominal torque limit τ_max per axis, N·m.
    pub torque_limit_nm: [f64; 3],
}

impl NominalModel {
    /// The model of a nominal parameter set.
    pub fn new(nominal: &PlantParams) -> Self {
        Self { inertia: nominal.inertia, torque_limit_nm: nominal.torque_limit_nm }
    }

    /// Inverse dynamics of the nominal rotor: Ĥ(q)·a + v̂(q, q̇), N·m, for the acceleration `accel`
    /// (rad/s²).
    #[inline]
    pub fn inverse_dynamics(&self, q: &Vec3, qd: &Vec3, accel: &Vec3) -> Vec3 {
        inverse_dynamics(q, qd, accel, &self.inertia)
    }
}
