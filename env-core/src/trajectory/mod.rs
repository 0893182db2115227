//! Reference trajectories q_d(t), q̇_d(t), q̈_d(t) for the tracking task (docs/design.md).
//!
//! A [`TrajectorySpec`] is the user-facing, serde-tagged description (`{"kind": "multi_sine", ...}`);
//! it may leave some parameters random (phases, amplitude factors, set points). At every reset,
//! [`TrajectorySpec::instantiate`] draws those parameters from the environment's seeded generator and
//! returns a concrete [`Trajectory`]; [`TrajectorySpec::sample`] evaluates it, analytically, in O(1)
//! (O(log n) for waypoints), without allocating.
//!
//! Coordinates are q = (α, β, γ), intrinsic XYZ Euler angles in rad (docs/physics.md). Every
//! generator keeps |α| and |β| within [`TrajectoryLimits::angle_rad`] and every axis' rate and
//! acceleration within [`TrajectoryLimits::rate_rad_s`] and [`TrajectoryLimits::accel_rad_s2`]; γ
//! (spin) has no angle bound and may grow without limit (constant spin rate).
//! [`TrajectorySpec::validate`] proves these bounds analytically (or, for waypoints, on the exact
//! spline) before any episode runs, so a validated spec gives bounded references for every random
//! draw and every time t ≥ 0.
//!
//! Random draws are made only in `instantiate`, in a fixed documented order, so the same generator
//! state gives the same trajectory bit for bit.
//!
//! Layout: this file holds the dispatch ([`TrajectorySpec`], [`Trajectory`]) and the presets;
//! `limits.rs` the limits and bound checks; `profile.rs` the smooth-profile helpers (minimum jerk,
//! quintic, quadratic roots); one file per generator (`multi_sine.rs`, `steps.rs`, `cone.rs`,
//! `lissajous.rs`, `waypoints.rs`, `constant.rs`) with its spec, validation, equations, sampling
//! and tests; `tests.rs` the tests shared by every generator.

use std::f64::consts::PI;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::interval::Interval;
use crate::Vec3;

mod cone;
mod constant;
mod limits;
mod lissajous;
mod multi_sine;
mod profile;
mod steps;
#[cfg(test)]
mod tests;
mod waypoints;

pub use cone::{ConeSpec, ConeTrajectory};
pub use constant::ConstantSpec;
pub use limits::{TrajectoryLimits, MAX_FREQUENCY_HZ, MAX_GAMMA_RAD};
pub use lissajous::{LissajousSpec, LissajousTrajectory};
pub use multi_sine::{MultiSineLanes, MultiSineSpec, MultiSineTrajectory, ReferenceLanes, MAX_COMPONENTS};
pub use profile::{MIN_JERK_PEAK_ACCEL, MIN_JERK_PEAK_RATE};
pub use steps::{SmoothStepsSpec, SmoothStepsTrajectory};
pub use waypoints::{WaypointsSpec, WaypointsTrajectory, MAX_TIME_S, MAX_WAYPOINTS};

/// Reference sample: desired angles, rates and accelerations (rad, rad/s, rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// Desired generalized coordinates q_d.
    pub q: Vec3,
    /// Desired rates q̇_d.
    pub qd: Vec3,
    /// Desired accelerations q̈_d.
    pub qdd: Vec3,
}

impl Reference {
    /// A reference at rest at `q` (zero rate and acceleration).
    pub fn at_rest(q: Vec3) -> Self {
        Self { q, qd: Vec3::zeros(), qdd: Vec3::zeros() }
    }
}

/// Serde default of the boolean fields that default to true.
fn default_true() -> bool {
    true
}

/// Serde default of the random amplitude factor ranges: [1, 1] (no randomization).
fn unit_scale() -> [f64; 2] {
    [1.0, 1.0]
}

/// Uniform draw in [lo, hi) (exactly `lo` when lo = hi); always consumes one f64.
fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    Interval(lo, hi).sample(rng)
}

/// User-facing description of a reference trajectory, possibly with randomized parameters.
///
/// JSON form: internally tagged by `kind` (`multi_sine`, `smooth_steps`, `cone`, `lissajous`,
/// `waypoints`, `constant`), the other fields those of the variant's spec struct; unknown fields
/// are rejected, fields marked *default* may be omitted. Axis-indexed arrays are ordered
/// (α, β, γ). "Random" draws use the generator passed to [`TrajectorySpec::instantiate`], in the
/// order documented on each spec's `instantiate`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TrajectorySpec {
    /// Sum of sinusoids per axis, plus an optional constant spin on γ ([`MultiSineSpec`]).
    MultiSine(MultiSineSpec),
    /// Random set points joined by minimum-jerk transitions ([`SmoothStepsSpec`]).
    SmoothSteps(SmoothStepsSpec),
    /// The shaft traces a circle while spinning, optionally ramped in ([`ConeSpec`]).
    Cone(ConeSpec),
    /// Lissajous figure ([`LissajousSpec`]).
    Lissajous(LissajousSpec),
    /// Quintic spline through user waypoints ([`WaypointsSpec`]).
    Waypoints(WaypointsSpec),
    /// Fixed, possibly randomized, set point ([`ConstantSpec`]).
    Constant(ConstantSpec),
}

impl Default for TrajectorySpec {
    /// The `multi_sine` preset.
    fn default() -> Self {
        Self::MultiSine(preset_multi_sine())
    }
}

/// Names accepted by [`TrajectorySpec::preset`].
pub const PRESET_NAMES: [&str; 6] = ["multi_sine", "steps", "cone", "lissajous", "aggressive", "constant"];

/// The `multi_sine` preset (see [`TrajectorySpec::preset`]).
fn preset_multi_sine() -> MultiSineSpec {
    MultiSineSpec {
        offset_rad: [0.0; 3],
        amplitude_rad: [vec![0.35, 0.15], vec![0.30, 0.12], vec![0.50, 0.20]],
        frequency_hz: [vec![0.20, 0.50], vec![0.25, 0.60], vec![0.15, 0.40]],
        phase_rad: Default::default(),
        random_phase: true,
        amplitude_scale: [0.8, 1.2],
        spin_rate_rad_s: 0.0,
    }
}

impl TrajectorySpec {
    /// Generator name: `multi_sine`, `smooth_steps`, `cone`, `lissajous`, `waypoints`, `constant`
    /// (the JSON `kind`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::MultiSine(_) => "multi_sine",
            Self::SmoothSteps(_) => "smooth_steps",
            Self::Cone(_) => "cone",
            Self::Lissajous(_) => "lissajous",
            Self::Waypoints(_) => "waypoints",
            Self::Constant(_) => "constant",
        }
    }

    /// Named presets used by the scenarios ([`PRESET_NAMES`]). All but `aggressive` satisfy
    /// `TrajectoryLimits::default().scaled(0.9)`; `aggressive` satisfies
    /// `TrajectoryLimits::stress().scaled(0.9)` (and not the default limits).
    ///
    /// - `multi_sine` (default, the paper-like smooth tracking task): two components per axis,
    ///   A = α [0.35, 0.15], β [0.30, 0.12], γ [0.50, 0.20] rad at f = α [0.20, 0.50],
    ///   β [0.25, 0.60], γ [0.15, 0.40] Hz, random phases, amplitude factor U[0.8, 1.2], no spin.
    ///   Peaks: |α| 0.6 rad, rate 1.09 rad/s, accel 2.44 rad/s².
    /// - `steps`: smooth steps, box ±[0.5, 0.5, 0.6] rad around home, period 2 s, transition
    ///   0.6 s, starting at home (peak rate 3.75 rad/s, accel 19.2 rad/s² on γ).
    /// - `cone`: half-angle 0.4 rad × U[0.75, 1.25], 0.5 Hz, spin 2 rad/s, random phase and
    ///   direction, no ramp.
    /// - `lissajous`: A = [0.5, 0.5, 0.8] rad, f = 0.1 Hz, ratios [3, 2, 1], δ = π/2 + U[0, 2π).
    /// - `aggressive` (stress scenario, [`TrajectoryLimits::stress`]): four components per axis,
    ///   A = α, β [0.55, 0.22, 0.09, 0.045], γ [0.8, 0.3, 0.1, 0.04] rad at f = α [0.5, 1.5, 3, 5],
    ///   β [0.4, 1.3, 2.7, 4.6], γ [0.3, 1.1, 2.5, 4.2] Hz, random phases, amplitude factor
    ///   U[0.85, 1.0], spin 0.5 rad/s. Peaks ≈ 82 % angle, 86 % rate, 85 % accel of stress limits.
    /// - `constant`: regulation to a random set point, home ± U[−0.5, 0.5] rad per axis.
    pub fn preset(name: &str) -> Result<TrajectorySpec, ConfigError> {
        Ok(match name {
            "multi_sine" => Self::MultiSine(preset_multi_sine()),
            "steps" => Self::SmoothSteps(SmoothStepsSpec {
                offset_rad: [0.0; 3],
                amplitude_rad: [0.5, 0.5, 0.6],
                period_s: 2.0,
                transition_s: 0.6,
                start_at_offset: true,
            }),
            "cone" => Self::Cone(ConeSpec {
                half_angle_rad: 0.4,
                frequency_hz: 0.5,
                spin_rate_rad_s: 2.0,
                amplitude_scale: [0.75, 1.25],
                phase_rad: 0.0,
                random_phase: true,
                random_direction: true,
                ramp_s: 0.0,
            }),
            "lissajous" => Self::Lissajous(LissajousSpec {
                amplitude_rad: [0.5, 0.5, 0.8],
                base_frequency_hz: 0.1,
                frequency_ratio: [3.0, 2.0, 1.0],
                delta_rad: PI / 2.0,
                random_delta: true,
            }),
            "aggressive" => Self::MultiSine(MultiSineSpec {
                offset_rad: [0.0; 3],
                amplitude_rad: [
                    vec![0.55, 0.22, 0.09, 0.045],
                    vec![0.55, 0.22, 0.09, 0.045],
                    vec![0.8, 0.3, 0.1, 0.04],
                ],
                frequency_hz: [vec![0.5, 1.5, 3.0, 5.0], vec![0.4, 1.3, 2.7, 4.6], vec![0.3, 1.1, 2.5, 4.2]],
                phase_rad: Default::default(),
                random_phase: true,
                amplitude_scale: [0.85, 1.0],
                spin_rate_rad_s: 0.5,
            }),
            "constant" => Self::Constant(ConstantSpec { q_rad: [0.0; 3], spread_rad: [0.5; 3] }),
            _ => {
                return Err(ConfigError::new(
                    "trajectory.preset",
                    name,
                    format!("one of: {}", PRESET_NAMES.join(", ")),
                ))
            }
        })
    }

    /// Checks the spec against `limits` (which are checked first, errors named
    /// `trajectory_limits.*`), then with the variant's own `validate` (whose doc states the
    /// bounds). Errors name the field as `trajectory.<field>[axis][component]`, e.g.
    /// `trajectory.amplitude_rad[1]`.
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        limits.validate().map_err(|e| e.within("trajectory_limits"))?;
        match self {
            Self::MultiSine(s) => s.validate(limits),
            Self::SmoothSteps(s) => s.validate(limits),
            Self::Cone(s) => s.validate(limits),
            Self::Lissajous(s) => s.validate(limits),
            Self::Waypoints(s) => s.validate(limits),
            Self::Constant(s) => s.validate(limits),
        }
    }

    /// Draws the random parameters from `rng` (in the order documented on each spec's
    /// `instantiate`) and returns the concrete trajectory. The spec must have passed
    /// [`TrajectorySpec::validate`] with `limits` (checked by a debug assertion); on an
    /// unvalidated spec the result is unspecified (it never panics in release builds, but may
    /// violate the limits).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R, limits: &TrajectoryLimits) -> Trajectory {
        debug_assert!(
            self.validate(limits).is_ok(),
            "instantiate on an invalid spec: {:?}",
            self.validate(limits)
        );
        match self {
            Self::MultiSine(s) => s.instantiate(rng),
            Self::SmoothSteps(s) => s.instantiate(rng),
            Self::Cone(s) => s.instantiate(rng),
            Self::Lissajous(s) => s.instantiate(rng),
            Self::Waypoints(s) => s.instantiate(),
            Self::Constant(s) => s.instantiate(rng),
        }
    }

    /// [`validate`](Self::validate) then [`instantiate`](Self::instantiate).
    pub fn try_instantiate<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        limits: &TrajectoryLimits,
    ) -> Result<Trajectory, ConfigError> {
        self.validate(limits)?;
        Ok(self.instantiate(rng, limits))
    }

    /// The reference of `trajectory` at time `t_s` (s; episodes start at 0). `trajectory` must
    /// come from this spec's [`instantiate`](Self::instantiate): a multi-sine keeps only its
    /// random draws and takes the rest from the spec (the other kinds are self-contained).
    ///
    /// Panics if `trajectory` is a multi-sine and this spec is not.
    #[inline]
    pub fn sample(&self, trajectory: &Trajectory, t_s: f64) -> Reference {
        match (trajectory, self) {
            (Trajectory::MultiSine(m), Self::MultiSine(spec)) => spec.sample(m, t_s),
            (Trajectory::MultiSine(_), other) => {
                panic!("a multi-sine episode sampled with a {} spec", other.name())
            }
            (own, _) => own.sample_own(t_s).expect("every kind but the multi-sine is self-contained"),
        }
    }
}

/// A concrete reference trajectory, produced by [`TrajectorySpec::instantiate`] and sampled by
/// [`TrajectorySpec::sample`] (analytic and allocation-free; clones share waypoint data). A
/// multi-sine holds only its episode's random draws: its spec holds the rest, once per
/// configuration instead of once per environment.
#[derive(Clone, Debug, PartialEq)]
pub enum Trajectory {
    /// Sum of sinusoids.
    MultiSine(MultiSineTrajectory),
    /// Minimum-jerk steps between hashed random set points.
    SmoothSteps(SmoothStepsTrajectory),
    /// Circle of the shaft with spin.
    Cone(ConeTrajectory),
    /// Lissajous figure.
    Lissajous(LissajousTrajectory),
    /// Quintic spline through waypoints.
    Waypoints(WaypointsTrajectory),
    /// Fixed set point.
    Constant {
        /// The set point (rad).
        q: Vec3,
    },
}

impl Trajectory {
    /// The reference at `t_s` of every kind but the multi-sine (`None`), which its spec samples
    /// ([`TrajectorySpec::sample`]).
    #[inline]
    fn sample_own(&self, t_s: f64) -> Option<Reference> {
        Some(match self {
            Self::MultiSine(_) => return None,
            Self::SmoothSteps(s) => s.sample(t_s),
            Self::Cone(c) => c.sample(t_s),
            Self::Lissajous(l) => l.sample(t_s),
            Self::Waypoints(w) => w.sample(t_s),
            Self::Constant { q } => Reference::at_rest(*q),
        })
    }

    /// A fixed set point `q` (no validation).
    pub fn constant(q: Vec3) -> Self {
        Self::Constant { q }
    }

    /// Generator name, as [`TrajectorySpec::name`].
    pub fn name(&self) -> &'static str {
        match self {
            Self::MultiSine(_) => "multi_sine",
            Self::SmoothSteps(_) => "smooth_steps",
            Self::Cone(_) => "cone",
            Self::Lissajous(_) => "lissajous",
            Self::Waypoints(_) => "waypoints",
            Self::Constant { .. } => "constant",
        }
    }
}
