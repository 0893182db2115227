//! Simulation core of spherical-gym: a 3-DOF spherical actuator tracking a reference trajectory.
//!
//! * [`dynamics`]: the rigid rotor in Euler angles (H, B, C of the paper's eq. 1), forward and
//!   inverse dynamics; [`plant`]: the true plant (friction, actuator, unbalance) and its RK4 step;
//! * [`params`], [`scenario`], [`interval`]: the nominal model and the ranges sampled at reset;
//!   [`disturbance`], [`sensor`]: external torques and measurement imperfections;
//! * [`trajectory`]: the reference generators and their validated bounds;
//! * [`observation`], [`reward`], [`metrics`]: what a policy sees, is rewarded with and is scored
//!   by; [`rng`]: the per-environment ChaCha8 generator (rand_chacha's stream, a smaller buffer);
//! * [`env`](mod@env), [`batch`]: one environment and N of them stepped together;
//!   [`config`]: the validated configuration document; [`error`]: the validation error every
//!   constructor reports;
//! * [`simulate`](mod@simulate): the plant open loop under a torque sequence, with ablation
//!   switches; [`bench`](mod@bench): the profiling harness behind `spherical-gym bench`;
//!   [`fingerprint`]: the bit-exact hash the refactor checks (`--example fingerprint`) use.
pub mod action_rows;
pub mod batch;
pub mod bench;
pub mod config;
pub mod disturbance;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod fingerprint;
mod group;
pub mod interval;
pub mod lanes;
pub mod metrics;
pub mod observation;
pub mod params;
pub mod plant;
pub mod reward;
pub mod rng;
pub mod scenario;
pub mod sensor;
mod share;
pub mod simulate;
pub mod soa_bound;
pub mod trajectory;
mod verdict;

/// Version of the simulation's results: bumped by every change that moves the observations,
/// rewards or metrics of a fixed configuration and seed (integration scheme, random streams, math
/// functions). Evaluation suites record the version they were defined on; results of different
/// versions are never mixed.
///
/// - 1: fixed RK4 substeps, the lagged actuator torque of a substep's end held over the substep;
/// - 2: stiffness-bounded automatic substeps ([`plant::substeps_for`]) and the exact lagged torque
///   at every RK4 stage ([`plant::advance`]);
/// - 3: the same integrator on the lanes kernel shared by the single environment and the batch
///   ([`lanes`]): fdlibm/Cephes sin, cos, exp and tanh instead of the platform's libm (within 1–2
///   ulp), and the explicit inverse of the mass matrix instead of its Cholesky factorization.
///   Results move in the last bits;
/// - 4: the same scheme with fused multiply-adds in the math functions' polynomials and the
///   integrator, the Coulomb term's 1/v_s as a multiplication, one division per tanh and a
///   single-division Schur solve. Results move in the last bits.
pub const PHYSICS_VERSION: u32 = 4;

/// Three-vector of generalized coordinates, rates or torques (SI units).
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix (mass matrix, Coriolis and centrifugal matrices).
pub type Mat3 = nalgebra::Matrix3<f64>;

pub use error::ConfigError;
