//! Simulation core of spherical-gym.
pub mod batch;
pub mod config;
pub mod disturbance;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod interval;
pub mod metrics;
pub mod observation;
pub mod params;
pub mod plant;
pub mod reward;
pub mod scenario;
pub mod sensor;
pub mod trajectory;

/// Three-vector of generalized coordinates, rates or torques (SI units).
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix (mass matrix, Coriolis and centrifugal matrices).
pub type Mat3 = nalgebra::Matrix3<f64>;

pub use error::ConfigError;
