//! Simulation core of spherical-gym.
pub mod error;

/// Three-vector of generalized coordinates, rates or torques (SI units).
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix (mass matrix, Coriolis and centrifugal matrices).
pub type Mat3 = nalgebra::Matrix3<f64>;

pub use error::ConfigError;
