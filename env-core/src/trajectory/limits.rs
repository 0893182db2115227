//! [`TrajectoryLimits`] and the bound-checking helpers every generator's `validate` shares: the
//! peak checks against the limits, the sanity bounds on configuration values and the field names
//! the errors carry (`trajectory.<field>[axis][component]`).

use serde::{Deserialize, Serialize};

use crate::error::{check_positive, check_range, ConfigError};

/// Highest frequency accepted anywhere (Hz).
pub const MAX_FREQUENCY_HZ: f64 = 50.0;
/// Bound on γ offsets, amplitudes and set points (rad). γ itself may grow without bound through a
/// spin rate; this only rejects absurd configuration values.
pub const MAX_GAMMA_RAD: f64 = 100.0;

/// Largest |phase| accepted (rad); phases are meaningful modulo 2π.
const MAX_PHASE_RAD: f64 = 1.0e3;
/// Largest amplitude scale factor accepted.
const MAX_SCALE: f64 = 10.0;

/// Axis names used in error messages, in the order (α, β, γ).
const AXIS: [&str; 3] = ["alpha", "beta", "gamma"];

/// Limits a generator must respect, checked by [`TrajectorySpec::validate`].
///
/// `angle_rad` bounds |α| and |β| (γ is unbounded); `rate_rad_s` and `accel_rad_s2` bound the
/// magnitude of every axis' rate and acceleration.
///
/// [`TrajectorySpec::validate`]: super::TrajectorySpec::validate
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryLimits {
    /// Bound on |α| and |β| (rad), in (0, 1.5]. Default 1.0 (≈ 0.82 × the default 70° workspace).
    pub angle_rad: f64,
    /// Bound on every |q̇_d,i| (rad/s). Default 5.0.
    pub rate_rad_s: f64,
    /// Bound on every |q̈_d,i| (rad/s²). Default 60.0.
    pub accel_rad_s2: f64,
}

impl Default for TrajectoryLimits {
    fn default() -> Self {
        Self { angle_rad: 1.0, rate_rad_s: 5.0, accel_rad_s2: 60.0 }
    }
}

impl TrajectoryLimits {
    /// Checked constructor.
    pub fn new(angle_rad: f64, rate_rad_s: f64, accel_rad_s2: f64) -> Result<Self, ConfigError> {
        let limits = Self { angle_rad, rate_rad_s, accel_rad_s2 };
        limits.validate()?;
        Ok(limits)
    }

    /// Limits of the stress scenario: angle 1.1 rad (0.9 × the 70° workspace), rate 8 rad/s,
    /// acceleration 120 rad/s². The `aggressive` preset is designed against these.
    pub fn stress() -> Self {
        Self { angle_rad: 1.1, rate_rad_s: 8.0, accel_rad_s2: 120.0 }
    }

    /// Checks the limits themselves: angle in (0, 1.5] rad (below the β = ±π/2 singularity),
    /// rate in (0, 1000] rad/s, acceleration in (0, 1e5] rad/s². Fields are named bare
    /// (`angle_rad`, ...); the parent prefixes them with [`ConfigError::within`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive("angle_rad", self.angle_rad, 1.5, "rad")?;
        check_positive("rate_rad_s", self.rate_rad_s, 1.0e3, "rad/s")?;
        check_positive("accel_rad_s2", self.accel_rad_s2, 1.0e5, "rad/s^2")?;
        Ok(())
    }

    /// These limits with every bound multiplied by `factor` (for margin checks).
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            angle_rad: self.angle_rad * factor,
            rate_rad_s: self.rate_rad_s * factor,
            accel_rad_s2: self.accel_rad_s2 * factor,
        }
    }

    /// Checks a peak |angle| of α or β against `angle_rad`, blaming `field`.
    pub(super) fn check_angle(
        &self,
        field: impl FnOnce() -> String,
        axis: usize,
        peak: f64,
    ) -> Result<(), ConfigError> {
        check_peak(field, "angle", axis, peak, self.angle_rad, "rad")
    }

    /// Checks a peak |acceleration| against `accel_rad_s2`, blaming `field`.
    pub(super) fn check_accel(
        &self,
        field: impl FnOnce() -> String,
        axis: usize,
        peak: f64,
    ) -> Result<(), ConfigError> {
        check_peak(field, "acceleration", axis, peak, self.accel_rad_s2, "rad/s^2")
    }

    /// Checks a peak |rate| against `rate_rad_s`, then a peak |acceleration| against
    /// `accel_rad_s2`, both blamed on `field`.
    pub(super) fn check_rate_accel(
        &self,
        field: impl Fn() -> String,
        axis: usize,
        peak_rate: f64,
        peak_accel: f64,
    ) -> Result<(), ConfigError> {
        check_peak(&field, "rate", axis, peak_rate, self.rate_rad_s, "rad/s")?;
        self.check_accel(&field, axis, peak_accel)
    }
}

/// The error field name of a scalar spec field: `trajectory.<name>`.
pub(super) fn field(name: &str) -> String {
    format!("trajectory.{name}")
}

/// The error field name of entry `i` of a spec field: `trajectory.<name>[i]`.
pub(super) fn field_i(name: &str, i: usize) -> String {
    format!("trajectory.{name}[{i}]")
}

/// The error field name of entry `[i][k]` of a spec field: `trajectory.<name>[i][k]`.
pub(super) fn field_ik(name: &str, i: usize, k: usize) -> String {
    format!("trajectory.{name}[{i}][{k}]")
}

/// Checks the peak `quantity` of axis `axis` against its limit (NaN fails); the field name is
/// built only on failure.
fn check_peak(
    field: impl FnOnce() -> String,
    quantity: &str,
    axis: usize,
    peak: f64,
    limit: f64,
    unit: &str,
) -> Result<(), ConfigError> {
    if peak <= limit {
        Ok(())
    } else {
        Err(ConfigError::new(
            field(),
            format!("peak {} {quantity} {peak:.6} {unit}", AXIS[axis]),
            format!("peak {quantity} <= {limit} {unit} (trajectory limits)"),
        ))
    }
}

/// Bound on the magnitude of an angle-like value of axis `i`: the angle limit for α, β, a sanity
/// bound for γ.
pub(super) fn angle_bound(i: usize, limits: &TrajectoryLimits) -> f64 {
    if i < 2 {
        limits.angle_rad
    } else {
        MAX_GAMMA_RAD
    }
}

/// Checks a constant spin rate on γ against the rate limit.
pub(super) fn check_spin_rate(spin_rate_rad_s: f64, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
    check_range(&field("spin_rate_rad_s"), spin_rate_rad_s, -limits.rate_rad_s, limits.rate_rad_s, "rad/s")
}

/// Checks a phase against [`MAX_PHASE_RAD`] (a sanity bound: phases act modulo 2π).
pub(super) fn check_phase(field: &str, phase_rad: f64) -> Result<(), ConfigError> {
    check_range(field, phase_rad, -MAX_PHASE_RAD, MAX_PHASE_RAD, "rad")
}

/// Checks the range `[lo, hi]` of a random amplitude factor: 0 ≤ lo ≤ hi ≤ [`MAX_SCALE`].
pub(super) fn check_scale(scale: &[f64; 2]) -> Result<(), ConfigError> {
    check_range(&field_i("amplitude_scale", 0), scale[0], 0.0, MAX_SCALE, "")?;
    check_range(&field_i("amplitude_scale", 1), scale[1], scale[0], MAX_SCALE, "")?;
    Ok(())
}
