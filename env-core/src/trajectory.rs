//! Reference trajectories q_d(t), q̇_d(t), q̈_d(t) for the tracking task (DESIGN.md §5).
//!
//! A [`TrajectorySpec`] is the user-facing, serde-tagged description (`{"kind": "multi_sine", ...}`);
//! it may leave some parameters random (phases, amplitude factors, set points). At every reset,
//! [`TrajectorySpec::instantiate`] draws those parameters from the environment's seeded generator and
//! returns a concrete [`Trajectory`], whose [`Trajectory::sample`] is analytic, O(1) (O(log n) for
//! waypoints) and never allocates.
//!
//! Coordinates are q = (α, β, γ), intrinsic XYZ Euler angles in rad (DESIGN.md §2). Every generator
//! keeps |α| and |β| within [`TrajectoryLimits::angle_rad`] and every axis' rate and acceleration
//! within [`TrajectoryLimits::rate_rad_s`] and [`TrajectoryLimits::accel_rad_s2`]; γ (spin) has no
//! angle bound and may grow without limit (constant spin rate). [`TrajectorySpec::validate`] proves
//! these bounds analytically (or, for waypoints, on the exact spline) before any episode runs, so a
//! validated spec gives bounded references for every random draw and every time t ≥ 0.
//!
//! Random draws are made only in `instantiate`, in a fixed documented order, so the same generator
//! state gives the same trajectory bit for bit.

use std::f64::consts::{PI, TAU};
use std::sync::Arc;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{check_positive, check_range, ConfigError};
use crate::interval::Interval;
use crate::Vec3;

/// Most sinusoidal components per axis of a multi-sine.
pub const MAX_COMPONENTS: usize = 4;
/// Highest frequency accepted anywhere (Hz).
pub const MAX_FREQUENCY_HZ: f64 = 50.0;
/// Bound on γ offsets, amplitudes and set points (rad). γ itself may grow without bound through a
/// spin rate; this only rejects absurd configuration values.
pub const MAX_GAMMA_RAD: f64 = 100.0;
/// Most waypoints accepted.
pub const MAX_WAYPOINTS: usize = 100_000;
/// Largest time value accepted in a configuration (s).
pub const MAX_TIME_S: f64 = 1.0e6;

/// Peak of the first derivative of the minimum-jerk profile 10s³ − 15s⁴ + 6s⁵ on [0, 1] (at s = ½).
pub const MIN_JERK_PEAK_RATE: f64 = 1.875;
/// Peak of |second derivative| of the minimum-jerk profile on [0, 1]: 10/√3 (at s = (3 ∓ √3)/6).
pub const MIN_JERK_PEAK_ACCEL: f64 = 5.773_502_691_896_258;

/// Largest |phase| accepted (rad); phases are meaningful modulo 2π.
const MAX_PHASE_RAD: f64 = 1.0e3;
/// Largest amplitude scale factor accepted.
const MAX_SCALE: f64 = 10.0;
/// Largest Lissajous frequency ratio accepted.
const MAX_RATIO: f64 = 100.0;
/// Samples per waypoint segment used (besides the exact extrema) to bound |α|, |β|.
const WAYPOINT_CHECK_SAMPLES: usize = 256;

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

/// Limits a generator must respect, checked by [`TrajectorySpec::validate`].
///
/// `angle_rad` bounds |α| and |β| (γ is unbounded); `rate_rad_s` and `accel_rad_s2` bound the
/// magnitude of every axis' rate and acceleration.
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
    fn check_angle(&self, field: impl FnOnce() -> String, axis: usize, peak: f64) -> Result<(), ConfigError> {
        check_peak(field, "angle", axis, peak, self.angle_rad, "rad")
    }

    /// Checks a peak |acceleration| against `accel_rad_s2`, blaming `field`.
    fn check_accel(&self, field: impl FnOnce() -> String, axis: usize, peak: f64) -> Result<(), ConfigError> {
        check_peak(field, "acceleration", axis, peak, self.accel_rad_s2, "rad/s^2")
    }

    /// Checks a peak |rate| against `rate_rad_s`, then a peak |acceleration| against
    /// `accel_rad_s2`, both blamed on `field`.
    fn check_rate_accel(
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

fn default_true() -> bool {
    true
}

fn unit_scale() -> [f64; 2] {
    [1.0, 1.0]
}

/// User-facing description of a reference trajectory, possibly with randomized parameters.
///
/// JSON form: internally tagged by `kind` (`multi_sine`, `smooth_steps`, `cone`, `lissajous`,
/// `waypoints`, `constant`), unknown fields rejected, fields marked *default* may be omitted.
/// Axis-indexed arrays are ordered (α, β, γ). "Random" draws use the generator passed to
/// [`TrajectorySpec::instantiate`], in the order documented on each variant.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// Sum of sinusoids per axis, plus an optional constant spin on γ:
    ///
    /// q_i(t) = o_i + s_i · Σ_k A_ik · sin(2π f_ik t + φ_ik) + [i = γ] · ω_spin · t
    ///
    /// with q̇ and q̈ the exact derivatives. Random draws, per axis α, β, γ: the amplitude factor
    /// `s_i ~ U[amplitude_scale[0], amplitude_scale[1]]`, then for each component
    /// `φ_ik = phase_rad[i][k] + U[0, 2π)` when `random_phase` (else `φ_ik = phase_rad[i][k]`).
    ///
    /// Validated by the analytic bounds (`s_max = amplitude_scale[1]`):
    /// |o_i| + s_max·ΣA ≤ angle (α, β), s_max·ΣA·2πf (+ |ω_spin| on γ) ≤ rate,
    /// s_max·ΣA·(2πf)² ≤ accel.
    MultiSine {
        /// Offsets o (rad). Default 0.
        #[serde(default)]
        offset_rad: [f64; 3],
        /// Amplitudes A_ik ≥ 0 (rad), at most [`MAX_COMPONENTS`] per axis; an empty axis stays at
        /// its offset.
        amplitude_rad: [Vec<f64>; 3],
        /// Frequencies f_ik in (0, 50] Hz, same counts as `amplitude_rad`.
        frequency_hz: [Vec<f64>; 3],
        /// Phases φ_ik (rad); per axis either empty (zeros) or the same count as `amplitude_rad`.
        /// Default empty.
        #[serde(default)]
        phase_rad: [Vec<f64>; 3],
        /// Add a uniform random phase to every component. Default true.
        #[serde(default = "default_true")]
        random_phase: bool,
        /// Range [lo, hi] of the random per-axis amplitude factor, 0 ≤ lo ≤ hi ≤ 10. Default [1, 1].
        #[serde(default = "unit_scale")]
        amplitude_scale: [f64; 2],
        /// Constant spin rate ω_spin added to γ (rad/s). Default 0.
        #[serde(default)]
        spin_rate_rad_s: f64,
    },
    /// Random set points joined by minimum-jerk transitions. Time is cut into periods of length
    /// P = `period_s`; during period k the reference holds set point p_k for P − T, then moves to
    /// p_{k+1} in T = `transition_s`:
    ///
    /// q(t) = p_k + (p_{k+1} − p_k) · σ(clamp((t − kP − (P − T)) / T, 0, 1)),
    /// σ(s) = 10s³ − 15s⁴ + 6s⁵,  k = ⌊t / P⌋  (t < 0 holds p_0).
    ///
    /// Set points p_k,i = o_i + A_i·(2u − 1), u ~ U[0, 1), are derived from one 64-bit seed (the
    /// only draw at instantiate) by a counter-based hash (splitmix64 of seed and k), so no list is
    /// stored and sampling is O(1). p_0 = o when `start_at_offset`.
    ///
    /// Validated: |o_i| + A_i ≤ angle (α, β), peak rate 1.875·2A_i/T ≤ rate and peak
    /// acceleration 5.7735·2A_i/T² ≤ accel.
    SmoothSteps {
        /// Centre o of the set-point box (rad). Default 0.
        #[serde(default)]
        offset_rad: [f64; 3],
        /// Half-widths A ≥ 0 of the set-point box per axis (rad).
        amplitude_rad: [f64; 3],
        /// Period P (hold + transition), in (0, 1e4] s.
        period_s: f64,
        /// Transition time T, in (0, P] s.
        transition_s: f64,
        /// Start (p_0) at the offset instead of a random set point. Default true.
        #[serde(default = "default_true")]
        start_at_offset: bool,
    },
    /// The shaft traces a circle (a cone of half-angle ≈ θ) while spinning:
    ///
    /// α = d·θ·r(t)·sin(2πf t + φ),  β = θ·r(t)·cos(2πf t + φ),  γ = ω_spin·∫₀ᵗ r,
    ///
    /// with d = ±1 the direction. Without ramp (`ramp_s` = 0) r ≡ 1 and γ = ω_spin·t; q_d(0) is
    /// then off home with a non-zero rate, and the initial state can be placed on `sample(0)`.
    /// With a ramp T_r > 0, r(t) = σ(t/T_r) (minimum-jerk, 1 after T_r, 0 before 0), so the
    /// reference starts at rest at home and blends smoothly into the circle and the spin.
    /// Random draws in order: θ factor `s ~ U[amplitude_scale]`, φ = phase_rad + U[0, 2π) when
    /// `random_phase`, d = ±1 with probability ½ when `random_direction` (else d = +1).
    ///
    /// Validated (ω = 2πf, θ_max = s_max·θ, bounds on the ramp as for smooth steps):
    /// θ_max ≤ angle, θ_max·(ω + 1.875/T_r) ≤ rate, θ_max·(ω² + 3.75ω/T_r + 5.7735/T_r²) ≤ accel,
    /// |ω_spin| ≤ rate, |ω_spin|·1.875/T_r ≤ accel (1/T_r terms vanish without ramp).
    Cone {
        /// Half-angle θ ≥ 0 (rad).
        half_angle_rad: f64,
        /// Circling frequency f in [0, 50] Hz.
        frequency_hz: f64,
        /// Spin rate ω_spin on γ (rad/s). Default 0.
        #[serde(default)]
        spin_rate_rad_s: f64,
        /// Range [lo, hi] of the random half-angle factor. Default [1, 1].
        #[serde(default = "unit_scale")]
        amplitude_scale: [f64; 2],
        /// Phase φ (rad). Default 0.
        #[serde(default)]
        phase_rad: f64,
        /// Add a uniform random phase. Default true.
        #[serde(default = "default_true")]
        random_phase: bool,
        /// Draw the circling direction at random. Default false.
        #[serde(default)]
        random_direction: bool,
        /// Ramp-in time T_r in [0, 1e4] s (0: no ramp). Default 0.
        #[serde(default)]
        ramp_s: f64,
    },
    /// Lissajous figure:
    ///
    /// α = A sin(a·2πf t + δ),  β = B sin(b·2πf t),  γ = C sin(c·2πf t).
    ///
    /// Random draw: δ = delta_rad + U[0, 2π) when `random_delta`.
    /// Validated per axis: amplitude ≤ angle (α, β), amplitude·ratio·2πf ≤ rate,
    /// amplitude·(ratio·2πf)² ≤ accel.
    Lissajous {
        /// Amplitudes (A, B, C) ≥ 0 (rad).
        amplitude_rad: [f64; 3],
        /// Base frequency f in (0, 50] Hz.
        base_frequency_hz: f64,
        /// Frequency ratios (a, b, c), each in (0, 100]; ratio·f ≤ 50 Hz.
        frequency_ratio: [f64; 3],
        /// Phase δ of α (rad). Default 0.
        #[serde(default)]
        delta_rad: f64,
        /// Add a uniform random δ. Default false.
        #[serde(default)]
        random_delta: bool,
    },
    /// User waypoints p_j at strictly increasing times t_j, joined by a C² spline: on each segment
    /// a quintic with knot velocities v_j = (p_{j+1} − p_{j−1}) / (t_{j+1} − t_{j−1})
    /// (Catmull-Rom style; v = 0 at the first and last point) and zero knot accelerations. The
    /// reference holds p_0 before t_0 and the last point after the final time. Nothing is random.
    ///
    /// Validated: ≥ 2 points, as many times as points, times finite, t_0 ≥ 0, strictly
    /// increasing; the spline's exact rate and acceleration extrema (roots of q̈ and q⃛ on each
    /// segment) and |α|, |β| sampled densely on each segment within the limits.
    Waypoints {
        /// Points [α, β, γ] (rad).
        points_rad: Vec<[f64; 3]>,
        /// Times (s), one per point.
        times_s: Vec<f64>,
    },
    /// Fixed set point q = q_rad + U[−spread, spread] per axis (drawn at instantiate, α, β, γ in
    /// order, only for axes with spread > 0); rates and accelerations are zero.
    /// Validated: |q_i| + spread_i ≤ angle (α, β).
    Constant {
        /// Nominal set point (rad).
        q_rad: [f64; 3],
        /// Half-width of the random spread per axis (rad). Default 0 (deterministic).
        #[serde(default)]
        spread_rad: [f64; 3],
    },
}

impl Default for TrajectorySpec {
    /// The `multi_sine` preset.
    fn default() -> Self {
        preset_multi_sine()
    }
}

/// Names accepted by [`TrajectorySpec::preset`].
pub const PRESET_NAMES: [&str; 6] = ["multi_sine", "steps", "cone", "lissajous", "aggressive", "constant"];

fn preset_multi_sine() -> TrajectorySpec {
    TrajectorySpec::MultiSine {
        offset_rad: [0.0; 3],
        amplitude_rad: [vec![0.35, 0.15], vec![0.30, 0.12], vec![0.50, 0.20]],
        frequency_hz: [vec![0.20, 0.50], vec![0.25, 0.60], vec![0.15, 0.40]],
        phase_rad: Default::default(),
        random_phase: true,
        amplitude_scale: [0.8, 1.2],
        spin_rate_rad_s: 0.0,
    }
}

const AXIS: [&str; 3] = ["alpha", "beta", "gamma"];

fn field(name: &str) -> String {
    format!("trajectory.{name}")
}

fn field_i(name: &str, i: usize) -> String {
    format!("trajectory.{name}[{i}]")
}

fn field_ik(name: &str, i: usize, k: usize) -> String {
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
fn angle_bound(i: usize, limits: &TrajectoryLimits) -> f64 {
    if i < 2 {
        limits.angle_rad
    } else {
        MAX_GAMMA_RAD
    }
}

/// Checks a constant spin rate on γ against the rate limit.
fn check_spin_rate(spin_rate_rad_s: f64, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
    check_range(&field("spin_rate_rad_s"), spin_rate_rad_s, -limits.rate_rad_s, limits.rate_rad_s, "rad/s")
}

/// Checks a phase against [`MAX_PHASE_RAD`] (a sanity bound: phases act modulo 2π).
fn check_phase(field: &str, phase_rad: f64) -> Result<(), ConfigError> {
    check_range(field, phase_rad, -MAX_PHASE_RAD, MAX_PHASE_RAD, "rad")
}

/// Checks the range `[lo, hi]` of a random amplitude factor: 0 ≤ lo ≤ hi ≤ [`MAX_SCALE`].
fn check_scale(scale: &[f64; 2]) -> Result<(), ConfigError> {
    check_range(&field_i("amplitude_scale", 0), scale[0], 0.0, MAX_SCALE, "")?;
    check_range(&field_i("amplitude_scale", 1), scale[1], scale[0], MAX_SCALE, "")?;
    Ok(())
}

/// Uniform draw in [lo, hi) (exactly `lo` when lo = hi); always consumes one f64.
fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    Interval(lo, hi).sample(rng)
}

impl TrajectorySpec {
    /// Generator name: `multi_sine`, `smooth_steps`, `cone`, `lissajous`, `waypoints`, `constant`
    /// (the JSON `kind`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::MultiSine { .. } => "multi_sine",
            Self::SmoothSteps { .. } => "smooth_steps",
            Self::Cone { .. } => "cone",
            Self::Lissajous { .. } => "lissajous",
            Self::Waypoints { .. } => "waypoints",
            Self::Constant { .. } => "constant",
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
            "multi_sine" => preset_multi_sine(),
            "steps" => Self::SmoothSteps {
                offset_rad: [0.0; 3],
                amplitude_rad: [0.5, 0.5, 0.6],
                period_s: 2.0,
                transition_s: 0.6,
                start_at_offset: true,
            },
            "cone" => Self::Cone {
                half_angle_rad: 0.4,
                frequency_hz: 0.5,
                spin_rate_rad_s: 2.0,
                amplitude_scale: [0.75, 1.25],
                phase_rad: 0.0,
                random_phase: true,
                random_direction: true,
                ramp_s: 0.0,
            },
            "lissajous" => Self::Lissajous {
                amplitude_rad: [0.5, 0.5, 0.8],
                base_frequency_hz: 0.1,
                frequency_ratio: [3.0, 2.0, 1.0],
                delta_rad: PI / 2.0,
                random_delta: true,
            },
            "aggressive" => Self::MultiSine {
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
            },
            "constant" => Self::Constant { q_rad: [0.0; 3], spread_rad: [0.5; 3] },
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
    /// `trajectory_limits.*`). Errors name the field as `trajectory.<field>[axis][component]`,
    /// e.g. `trajectory.amplitude_rad[1]`.
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        limits.validate().map_err(|e| e.within("trajectory_limits"))?;
        match self {
            Self::MultiSine {
                offset_rad,
                amplitude_rad,
                frequency_hz,
                phase_rad,
                random_phase: _,
                amplitude_scale,
                spin_rate_rad_s,
            } => {
                check_scale(amplitude_scale)?;
                check_spin_rate(*spin_rate_rad_s, limits)?;
                let s_max = amplitude_scale[1];
                for i in 0..3 {
                    let bound = angle_bound(i, limits);
                    check_range(&field_i("offset_rad", i), offset_rad[i], -bound, bound, "rad")?;
                    let (amps, freqs, phases) = (&amplitude_rad[i], &frequency_hz[i], &phase_rad[i]);
                    if amps.len() > MAX_COMPONENTS {
                        return Err(ConfigError::new(
                            field_i("amplitude_rad", i),
                            format!("{} components", amps.len()),
                            format!("at most {MAX_COMPONENTS} components"),
                        ));
                    }
                    if freqs.len() != amps.len() {
                        return Err(ConfigError::new(
                            field_i("frequency_hz", i),
                            format!("{} entries", freqs.len()),
                            format!("as many entries as amplitude_rad[{i}] ({})", amps.len()),
                        ));
                    }
                    if !phases.is_empty() && phases.len() != amps.len() {
                        return Err(ConfigError::new(
                            field_i("phase_rad", i),
                            format!("{} entries", phases.len()),
                            format!("empty or as many entries as amplitude_rad[{i}] ({})", amps.len()),
                        ));
                    }
                    let (mut sum_a, mut sum_rate, mut sum_accel) = (0.0, 0.0, 0.0);
                    for k in 0..amps.len() {
                        check_range(&field_ik("amplitude_rad", i, k), amps[k], 0.0, bound, "rad")?;
                        check_positive(&field_ik("frequency_hz", i, k), freqs[k], MAX_FREQUENCY_HZ, "Hz")?;
                        if let Some(&p) = phases.get(k) {
                            check_phase(&field_ik("phase_rad", i, k), p)?;
                        }
                        let w = TAU * freqs[k];
                        sum_a += amps[k];
                        sum_rate += amps[k] * w;
                        sum_accel += amps[k] * w * w;
                    }
                    if i < 2 {
                        let peak = offset_rad[i].abs() + s_max * sum_a;
                        limits.check_angle(|| field_i("amplitude_rad", i), i, peak)?;
                    }
                    let spin = if i == 2 { spin_rate_rad_s.abs() } else { 0.0 };
                    let (peak_rate, peak_accel) = (s_max * sum_rate + spin, s_max * sum_accel);
                    limits.check_rate_accel(|| field_i("frequency_hz", i), i, peak_rate, peak_accel)?;
                }
                Ok(())
            }
            Self::SmoothSteps { offset_rad, amplitude_rad, period_s, transition_s, start_at_offset: _ } => {
                check_positive(&field("period_s"), *period_s, 1.0e4, "s")?;
                check_positive(&field("transition_s"), *transition_s, *period_s, "s (at most period_s)")?;
                for i in 0..3 {
                    let bound = angle_bound(i, limits);
                    check_range(&field_i("offset_rad", i), offset_rad[i], -bound, bound, "rad")?;
                    check_range(&field_i("amplitude_rad", i), amplitude_rad[i], 0.0, bound, "rad")?;
                    let blame = || field_i("amplitude_rad", i);
                    if i < 2 {
                        limits.check_angle(blame, i, offset_rad[i].abs() + amplitude_rad[i])?;
                    }
                    let delta = 2.0 * amplitude_rad[i];
                    let peak_rate = MIN_JERK_PEAK_RATE * delta / transition_s;
                    let peak_accel = MIN_JERK_PEAK_ACCEL * delta / (transition_s * transition_s);
                    limits.check_rate_accel(blame, i, peak_rate, peak_accel)?;
                }
                Ok(())
            }
            Self::Cone {
                half_angle_rad,
                frequency_hz,
                spin_rate_rad_s,
                amplitude_scale,
                phase_rad,
                random_phase: _,
                random_direction: _,
                ramp_s,
            } => {
                check_range(&field("half_angle_rad"), *half_angle_rad, 0.0, limits.angle_rad, "rad")?;
                check_range(&field("frequency_hz"), *frequency_hz, 0.0, MAX_FREQUENCY_HZ, "Hz")?;
                check_spin_rate(*spin_rate_rad_s, limits)?;
                check_scale(amplitude_scale)?;
                check_phase(&field("phase_rad"), *phase_rad)?;
                check_range(&field("ramp_s"), *ramp_s, 0.0, 1.0e4, "s")?;
                let theta = amplitude_scale[1] * half_angle_rad;
                let w = TAU * frequency_hz;
                let (inv, inv2) =
                    if *ramp_s > 0.0 { (1.0 / ramp_s, 1.0 / (ramp_s * ramp_s)) } else { (0.0, 0.0) };
                limits.check_angle(|| field("half_angle_rad"), 0, theta)?;
                // First without the ramp terms (blames the frequency), then with them (the ramp).
                for (name, ramp_factor) in [("frequency_hz", 0.0), ("ramp_s", 1.0)] {
                    let (inv, inv2) = (inv * ramp_factor, inv2 * ramp_factor);
                    let peak_rate = theta * (w + MIN_JERK_PEAK_RATE * inv);
                    let peak_accel =
                        theta * (w * w + 2.0 * MIN_JERK_PEAK_RATE * w * inv + MIN_JERK_PEAK_ACCEL * inv2);
                    limits.check_rate_accel(|| field(name), 0, peak_rate, peak_accel)?;
                }
                let spin_accel = spin_rate_rad_s.abs() * MIN_JERK_PEAK_RATE * inv;
                limits.check_accel(|| field("ramp_s"), 2, spin_accel)
            }
            Self::Lissajous {
                amplitude_rad,
                base_frequency_hz,
                frequency_ratio,
                delta_rad,
                random_delta: _,
            } => {
                check_positive(&field("base_frequency_hz"), *base_frequency_hz, MAX_FREQUENCY_HZ, "Hz")?;
                check_phase(&field("delta_rad"), *delta_rad)?;
                for i in 0..3 {
                    check_range(
                        &field_i("amplitude_rad", i),
                        amplitude_rad[i],
                        0.0,
                        angle_bound(i, limits),
                        "rad",
                    )?;
                    check_positive(&field_i("frequency_ratio", i), frequency_ratio[i], MAX_RATIO, "")?;
                    let f = frequency_ratio[i] * base_frequency_hz;
                    check_positive(
                        &field_i("frequency_ratio", i),
                        f,
                        MAX_FREQUENCY_HZ,
                        "Hz (ratio x base frequency)",
                    )?;
                    let w = TAU * f;
                    let (peak_rate, peak_accel) = (amplitude_rad[i] * w, amplitude_rad[i] * w * w);
                    limits.check_rate_accel(|| field_i("frequency_ratio", i), i, peak_rate, peak_accel)?;
                }
                Ok(())
            }
            Self::Waypoints { points_rad, times_s } => validate_waypoints(points_rad, times_s, limits),
            Self::Constant { q_rad, spread_rad } => {
                for i in 0..3 {
                    let bound = angle_bound(i, limits);
                    check_range(&field_i("q_rad", i), q_rad[i], -bound, bound, "rad")?;
                    check_range(&field_i("spread_rad", i), spread_rad[i], 0.0, bound, "rad")?;
                    if i < 2 {
                        limits.check_angle(|| field_i("spread_rad", i), i, q_rad[i].abs() + spread_rad[i])?;
                    }
                }
                Ok(())
            }
        }
    }

    /// Draws the random parameters from `rng` (in the order documented on each variant) and
    /// returns the concrete trajectory. The spec must have passed [`TrajectorySpec::validate`]
    /// with `limits` (checked by a debug assertion); on an unvalidated spec the result is
    /// unspecified (it never panics in release builds, but may violate the limits).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R, limits: &TrajectoryLimits) -> Trajectory {
        debug_assert!(
            self.validate(limits).is_ok(),
            "instantiate on an invalid spec: {:?}",
            self.validate(limits)
        );
        match self {
            Self::MultiSine {
                offset_rad,
                amplitude_rad,
                frequency_hz,
                phase_rad,
                random_phase,
                amplitude_scale,
                spin_rate_rad_s,
            } => {
                let mut traj = MultiSineTrajectory {
                    offset: Vec3::from(*offset_rad),
                    amplitude: [[0.0; MAX_COMPONENTS]; 3],
                    omega: [[0.0; MAX_COMPONENTS]; 3],
                    phase: [[0.0; MAX_COMPONENTS]; 3],
                    count: [0; 3],
                    spin_rate: *spin_rate_rad_s,
                };
                for i in 0..3 {
                    let scale = uniform(rng, amplitude_scale[0], amplitude_scale[1]);
                    let n = amplitude_rad[i].len().min(frequency_hz[i].len()).min(MAX_COMPONENTS);
                    traj.count[i] = n;
                    for k in 0..n {
                        let base = phase_rad[i].get(k).copied().unwrap_or(0.0);
                        let random = if *random_phase { uniform(rng, 0.0, TAU) } else { 0.0 };
                        traj.amplitude[i][k] = scale * amplitude_rad[i][k];
                        traj.omega[i][k] = TAU * frequency_hz[i][k];
                        traj.phase[i][k] = base + random;
                    }
                }
                Trajectory::MultiSine(traj)
            }
            Self::SmoothSteps { offset_rad, amplitude_rad, period_s, transition_s, start_at_offset } => {
                Trajectory::SmoothSteps(SmoothStepsTrajectory {
                    offset: Vec3::from(*offset_rad),
                    amplitude: Vec3::from(*amplitude_rad),
                    period: *period_s,
                    transition: transition_s.min(*period_s),
                    seed: rng.gen(),
                    start_at_offset: *start_at_offset,
                })
            }
            Self::Cone {
                half_angle_rad,
                frequency_hz,
                spin_rate_rad_s,
                amplitude_scale,
                phase_rad,
                random_phase,
                random_direction,
                ramp_s,
            } => {
                let scale = uniform(rng, amplitude_scale[0], amplitude_scale[1]);
                let phase = phase_rad + if *random_phase { uniform(rng, 0.0, TAU) } else { 0.0 };
                let direction = if *random_direction && rng.gen::<bool>() { -1.0 } else { 1.0 };
                Trajectory::Cone(ConeTrajectory {
                    half_angle: scale * half_angle_rad,
                    omega: TAU * frequency_hz,
                    phase,
                    direction,
                    spin_rate: *spin_rate_rad_s,
                    ramp: *ramp_s,
                })
            }
            Self::Lissajous {
                amplitude_rad,
                base_frequency_hz,
                frequency_ratio,
                delta_rad,
                random_delta,
            } => {
                let delta = delta_rad + if *random_delta { uniform(rng, 0.0, TAU) } else { 0.0 };
                let w = TAU * base_frequency_hz;
                Trajectory::Lissajous(LissajousTrajectory {
                    amplitude: Vec3::from(*amplitude_rad),
                    omega: Vec3::from(*frequency_ratio) * w,
                    phase: Vec3::new(delta, 0.0, 0.0),
                })
            }
            Self::Waypoints { points_rad, times_s } => {
                Trajectory::Waypoints(WaypointsTrajectory::new(points_rad, times_s))
            }
            Self::Constant { q_rad, spread_rad } => {
                let mut q = Vec3::from(*q_rad);
                for i in 0..3 {
                    if spread_rad[i] > 0.0 {
                        q[i] += uniform(rng, -spread_rad[i], spread_rad[i]);
                    }
                }
                Trajectory::Constant { q }
            }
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
}

fn validate_waypoints(
    points: &[[f64; 3]],
    times: &[f64],
    limits: &TrajectoryLimits,
) -> Result<(), ConfigError> {
    if points.len() < 2 || points.len() > MAX_WAYPOINTS {
        return Err(ConfigError::new(
            field("points_rad"),
            format!("{} points", points.len()),
            format!("between 2 and {MAX_WAYPOINTS} points"),
        ));
    }
    if times.len() != points.len() {
        return Err(ConfigError::new(
            field("times_s"),
            format!("{} times", times.len()),
            format!("one time per point ({})", points.len()),
        ));
    }
    for (j, p) in points.iter().enumerate() {
        for (i, &v) in p.iter().enumerate() {
            let bound = angle_bound(i, limits);
            check_range(&field_ik("points_rad", j, i), v, -bound, bound, "rad")?;
        }
    }
    check_range(&field_i("times_s", 0), times[0], 0.0, MAX_TIME_S, "s")?;
    for j in 1..times.len() {
        let t = times[j];
        if !(t.is_finite() && t > times[j - 1] && t <= MAX_TIME_S) {
            return Err(ConfigError::new(
                field_i("times_s", j),
                t,
                format!(
                    "finite, > times_s[{}] = {} and <= {MAX_TIME_S} s (strictly increasing)",
                    j - 1,
                    times[j - 1]
                ),
            ));
        }
    }
    let traj = WaypointsTrajectory::new(points, times);
    for (j, seg) in traj.segments.iter().enumerate() {
        let seg_field = || field_i("times_s", j + 1);
        let dur = seg.t1 - seg.t0;
        for i in 0..3 {
            let c: [f64; 6] = std::array::from_fn(|n| seg.c[n][i]);
            // Rate extrema: ends and roots of q̈ = τ(6c3 + 12c4 τ + 20c5 τ²).
            // Acceleration extrema: ends and roots of q⃛ = 6c3 + 24c4 τ + 60c5 τ².
            let mut candidates = [0.0, dur, f64::NAN, f64::NAN, f64::NAN, f64::NAN];
            let r1 = quadratic_roots(20.0 * c[5], 12.0 * c[4], 6.0 * c[3]);
            let r2 = quadratic_roots(60.0 * c[5], 24.0 * c[4], 6.0 * c[3]);
            candidates[2..4].copy_from_slice(&r1);
            candidates[4..6].copy_from_slice(&r2);
            let (mut peak_rate, mut peak_accel) = (0.0_f64, 0.0_f64);
            for &tau in candidates.iter().filter(|tau| tau.is_finite() && **tau >= 0.0 && **tau <= dur) {
                let (_, qd, qdd) = quintic_eval(&c, tau);
                peak_rate = peak_rate.max(qd.abs());
                peak_accel = peak_accel.max(qdd.abs());
            }
            limits.check_rate_accel(seg_field, i, peak_rate, peak_accel)?;
            if i < 2 {
                let mut peak = 0.0_f64;
                for n in 0..=WAYPOINT_CHECK_SAMPLES {
                    let tau = dur * n as f64 / WAYPOINT_CHECK_SAMPLES as f64;
                    peak = peak.max(quintic_eval(&c, tau).0.abs());
                }
                limits.check_angle(seg_field, i, peak)?;
            }
        }
    }
    Ok(())
}

/// Real roots of a x² + b x + c (NaN where absent; the linear root when a = 0).
fn quadratic_roots(a: f64, b: f64, c: f64) -> [f64; 2] {
    let scale = a.abs().max(b.abs()).max(c.abs());
    if scale == 0.0 {
        return [f64::NAN; 2];
    }
    if a.abs() <= 1e-14 * scale {
        return [if b != 0.0 { -c / b } else { f64::NAN }, f64::NAN];
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return [f64::NAN; 2];
    }
    let sq = disc.sqrt();
    [(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)]
}

/// Value, first and second derivative of Σ c_n τⁿ (n = 0..5).
#[inline]
fn quintic_eval(c: &[f64; 6], tau: f64) -> (f64, f64, f64) {
    let q = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
    let qd = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
    let qdd = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
    (q, qd, qdd)
}

/// Minimum-jerk profile σ(s) = 10s³ − 15s⁴ + 6s⁵ on s ∈ [0, 1] (clamped) with dσ/ds, d²σ/ds².
#[inline]
fn min_jerk(s: f64) -> (f64, f64, f64) {
    if s <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if s >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        let s2 = s * s;
        let s3 = s2 * s;
        let v = s3 * (10.0 + s * (-15.0 + 6.0 * s));
        let d = 30.0 * s2 * (1.0 - s) * (1.0 - s);
        let dd = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s);
        (v, d, dd)
    }
}

/// splitmix64 finalizer (Steele, Lea, Flood 2014): a bijective 64-bit mixer.
#[inline]
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Concrete multi-sine (see [`TrajectorySpec::MultiSine`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultiSineTrajectory {
    offset: Vec3,
    amplitude: [[f64; MAX_COMPONENTS]; 3],
    omega: [[f64; MAX_COMPONENTS]; 3],
    phase: [[f64; MAX_COMPONENTS]; 3],
    count: [usize; 3],
    spin_rate: f64,
}

impl MultiSineTrajectory {
    /// q_i = o_i + Σ A sin(ωt + φ) (+ ω_spin t on γ) and its derivatives.
    pub fn sample(&self, t: f64) -> Reference {
        let mut q = self.offset;
        let mut qd = Vec3::zeros();
        let mut qdd = Vec3::zeros();
        for i in 0..3 {
            for k in 0..self.count[i] {
                let (a, w) = (self.amplitude[i][k], self.omega[i][k]);
                let (s, c) = (w * t + self.phase[i][k]).sin_cos();
                q[i] += a * s;
                qd[i] += a * w * c;
                qdd[i] -= a * w * w * s;
            }
        }
        q[2] += self.spin_rate * t;
        qd[2] += self.spin_rate;
        Reference { q, qd, qdd }
    }
}

/// Concrete smooth steps (see [`TrajectorySpec::SmoothSteps`]): set points come from a hash of
/// the seed and the period index, nothing is stored per period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothStepsTrajectory {
    offset: Vec3,
    amplitude: Vec3,
    period: f64,
    transition: f64,
    seed: u64,
    start_at_offset: bool,
}

impl SmoothStepsTrajectory {
    /// Set point p_k held during period k.
    pub fn set_point(&self, k: u64) -> Vec3 {
        if k == 0 && self.start_at_offset {
            return self.offset;
        }
        let h = splitmix64(self.seed ^ splitmix64(k));
        let mut p = self.offset;
        for i in 0..3 {
            let u = (splitmix64(h.wrapping_add(i as u64)) >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            p[i] += self.amplitude[i] * (2.0 * u - 1.0);
        }
        p
    }

    /// Hold p_k, then a minimum-jerk move to p_{k+1} in the last `transition` of period k.
    pub fn sample(&self, t: f64) -> Reference {
        let t = if t > 0.0 { t } else { 0.0 };
        let kf = (t / self.period).floor();
        let k = kf as u64;
        let tau = (t - kf * self.period).max(0.0).min(self.period);
        let hold = self.period - self.transition;
        let p0 = self.set_point(k);
        if tau <= hold {
            return Reference::at_rest(p0);
        }
        let p1 = self.set_point(k.wrapping_add(1));
        let delta = p1 - p0;
        let (s, ds, dds) = min_jerk((tau - hold) / self.transition);
        let inv = 1.0 / self.transition;
        Reference { q: p0 + delta * s, qd: delta * (ds * inv), qdd: delta * (dds * inv * inv) }
    }
}

/// Concrete cone (see [`TrajectorySpec::Cone`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConeTrajectory {
    half_angle: f64,
    omega: f64,
    phase: f64,
    direction: f64,
    spin_rate: f64,
    ramp: f64,
}

impl ConeTrajectory {
    /// α = dθr sin ψ, β = θr cos ψ, γ = ω_spin ∫r, ψ = ωt + φ.
    pub fn sample(&self, t: f64) -> Reference {
        // Ramp factor r, its derivatives, and G = ∫₀ᵗ r.
        let (r, dr, ddr, g) = if self.ramp > 0.0 {
            let tr = self.ramp;
            let s = t / tr;
            if s <= 0.0 {
                (0.0, 0.0, 0.0, 0.0)
            } else if s >= 1.0 {
                (1.0, 0.0, 0.0, 0.5 * tr + (t - tr))
            } else {
                let (v, d, dd) = min_jerk(s);
                let s4 = s * s * s * s;
                (v, d / tr, dd / (tr * tr), tr * s4 * (2.5 + s * (-3.0 + s)))
            }
        } else {
            (1.0, 0.0, 0.0, t)
        };
        let th = self.half_angle;
        let w = self.omega;
        let (sn, cs) = (w * t + self.phase).sin_cos();
        let d = self.direction;
        let q = Vec3::new(d * th * r * sn, th * r * cs, self.spin_rate * g);
        let qd = Vec3::new(d * th * (dr * sn + r * w * cs), th * (dr * cs - r * w * sn), self.spin_rate * r);
        let qdd = Vec3::new(
            d * th * (ddr * sn + 2.0 * dr * w * cs - r * w * w * sn),
            th * (ddr * cs - 2.0 * dr * w * sn - r * w * w * cs),
            self.spin_rate * dr,
        );
        Reference { q, qd, qdd }
    }
}

/// Concrete Lissajous figure (see [`TrajectorySpec::Lissajous`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LissajousTrajectory {
    amplitude: Vec3,
    omega: Vec3,
    phase: Vec3,
}

impl LissajousTrajectory {
    /// q_i = A_i sin(ω_i t + φ_i) with φ = (δ, 0, 0).
    pub fn sample(&self, t: f64) -> Reference {
        let mut r = Reference::at_rest(Vec3::zeros());
        for i in 0..3 {
            let (a, w) = (self.amplitude[i], self.omega[i]);
            let (s, c) = (w * t + self.phase[i]).sin_cos();
            r.q[i] = a * s;
            r.qd[i] = a * w * c;
            r.qdd[i] = -a * w * w * s;
        }
        r
    }
}

/// One quintic spline segment on [t0, t1]: q(t) = Σ c_n (t − t0)ⁿ.
#[derive(Clone, Copy, Debug, PartialEq)]
struct QuinticSegment {
    t0: f64,
    t1: f64,
    c: [Vec3; 6],
}

/// Concrete waypoint spline (see [`TrajectorySpec::Waypoints`]); the segments are shared (`Arc`)
/// between clones.
#[derive(Clone, Debug, PartialEq)]
pub struct WaypointsTrajectory {
    segments: Arc<[QuinticSegment]>,
    first: Vec3,
    last: Vec3,
}

impl WaypointsTrajectory {
    /// Builds the spline (inputs as validated by [`TrajectorySpec::validate`]; extra points or
    /// times beyond the shorter list are ignored).
    fn new(points: &[[f64; 3]], times: &[f64]) -> Self {
        let n = points.len().min(times.len());
        let p: Vec<Vec3> = points[..n].iter().map(|p| Vec3::from(*p)).collect();
        let first = p.first().copied().unwrap_or_else(Vec3::zeros);
        let last = p.last().copied().unwrap_or(first);
        let v: Vec<Vec3> = (0..n)
            .map(|j| {
                if j == 0 || j + 1 == n {
                    Vec3::zeros()
                } else {
                    (p[j + 1] - p[j - 1]) / (times[j + 1] - times[j - 1])
                }
            })
            .collect();
        let segments = (1..n)
            .map(|j| {
                let (t0, t1) = (times[j - 1], times[j]);
                let dt = t1 - t0;
                let (p0, p1, v0, v1) = (p[j - 1], p[j], v[j - 1], v[j]);
                let d = p1 - p0;
                let c3 = (d * 10.0 - (v0 * 6.0 + v1 * 4.0) * dt) / dt.powi(3);
                let c4 = (d * -15.0 + (v0 * 8.0 + v1 * 7.0) * dt) / dt.powi(4);
                let c5 = (d * 6.0 - (v0 + v1) * (3.0 * dt)) / dt.powi(5);
                QuinticSegment { t0, t1, c: [p0, v0, Vec3::zeros(), c3, c4, c5] }
            })
            .collect();
        Self { segments, first, last }
    }

    /// Evaluates the spline (binary search of the segment; holds the end points outside).
    pub fn sample(&self, t: f64) -> Reference {
        let segs = &self.segments[..];
        match segs.first() {
            Some(s0) if t >= s0.t0 => {}
            _ => return Reference::at_rest(self.first),
        }
        let j = segs.partition_point(|s| s.t1 <= t);
        let Some(seg) = segs.get(j) else {
            return Reference::at_rest(self.last);
        };
        let tau = t - seg.t0;
        let mut r = Reference::at_rest(Vec3::zeros());
        for i in 0..3 {
            let c: [f64; 6] = std::array::from_fn(|n| seg.c[n][i]);
            let (q, qd, qdd) = quintic_eval(&c, tau);
            r.q[i] = q;
            r.qd[i] = qd;
            r.qdd[i] = qdd;
        }
        r
    }
}

/// A concrete reference trajectory, produced by [`TrajectorySpec::instantiate`]. Sampling is
/// analytic and allocation-free; clones share waypoint data.
// The multi-sine variant (≈ 350 bytes) is kept inline on purpose: a trajectory lives once per
// environment and sampling it should not chase a pointer.
#[allow(clippy::large_enum_variant)]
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
    /// A fixed set point `q` (no validation).
    pub fn constant(q: Vec3) -> Self {
        Self::Constant { q }
    }

    /// The reference at time `t_s` (s; episodes start at 0).
    #[inline]
    pub fn sample(&self, t_s: f64) -> Reference {
        match self {
            Self::MultiSine(m) => m.sample(t_s),
            Self::SmoothSteps(s) => s.sample(t_s),
            Self::Cone(c) => c.sample(t_s),
            Self::Lissajous(l) => l.sample(t_s),
            Self::Waypoints(w) => w.sample(t_s),
            Self::Constant { q } => Reference::at_rest(*q),
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn waypoint_spec() -> TrajectorySpec {
        TrajectorySpec::Waypoints {
            points_rad: vec![
                [0.0, 0.0, 0.0],
                [0.3, -0.2, 0.5],
                [0.5, 0.4, 1.0],
                [-0.2, 0.1, 1.5],
                [0.0, 0.0, 2.0],
            ],
            times_s: vec![0.0, 1.0, 2.5, 3.0, 4.5],
        }
    }

    fn ramped_cone() -> TrajectorySpec {
        TrajectorySpec::Cone {
            half_angle_rad: 0.5,
            frequency_hz: 0.8,
            spin_rate_rad_s: -3.0,
            amplitude_scale: [0.5, 1.0],
            phase_rad: 0.3,
            random_phase: true,
            random_direction: true,
            ramp_s: 1.5,
        }
    }

    /// Every generator with the limits it is designed for.
    fn all_specs() -> Vec<(TrajectorySpec, TrajectoryLimits)> {
        let mut v: Vec<_> = PRESET_NAMES
            .iter()
            .map(|n| {
                let limits =
                    if *n == "aggressive" { TrajectoryLimits::stress() } else { TrajectoryLimits::default() };
                (TrajectorySpec::preset(n).unwrap(), limits)
            })
            .collect();
        v.push((waypoint_spec(), TrajectoryLimits::default()));
        v.push((ramped_cone(), TrajectoryLimits::default()));
        v.push((
            TrajectorySpec::SmoothSteps {
                offset_rad: [0.1, -0.1, 2.0],
                amplitude_rad: [0.4, 0.3, 1.0],
                period_s: 1.0,
                transition_s: 1.0,
                start_at_offset: false,
            },
            TrajectoryLimits::stress(),
        ));
        v
    }

    #[test]
    fn presets_and_generators_validate_with_margin() {
        for (spec, limits) in all_specs() {
            spec.validate(&limits).unwrap_or_else(|e| panic!("{}: {e}", spec.name()));
        }
        for name in PRESET_NAMES {
            let spec = TrajectorySpec::preset(name).unwrap();
            let limits =
                if name == "aggressive" { TrajectoryLimits::stress() } else { TrajectoryLimits::default() };
            spec.validate(&limits.scaled(0.9)).unwrap_or_else(|e| panic!("{name} lacks 10% margin: {e}"));
        }
        // The aggressive preset is really aggressive: it does not fit the default limits.
        assert!(TrajectorySpec::preset("aggressive")
            .unwrap()
            .validate(&TrajectoryLimits::default())
            .is_err());
        assert_eq!(TrajectorySpec::default(), TrajectorySpec::preset("multi_sine").unwrap());
        let err = TrajectorySpec::preset("zigzag").unwrap_err();
        assert_eq!(err.field, "trajectory.preset");
        assert!(err.allowed.contains("aggressive"));
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let h = 1e-5;
        for (spec, limits) in all_specs() {
            for seed in 0..5 {
                let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(seed), &limits);
                for n in 0..400 {
                    // Irrational-ish times, avoiding t < h so clamped generators stay smooth.
                    let t = 0.0137 + n as f64 * 0.0731 * std::f64::consts::SQRT_2;
                    let (rm, r0, rp) = (traj.sample(t - h), traj.sample(t), traj.sample(t + h));
                    let qd_fd = (rp.q - rm.q) / (2.0 * h);
                    let qdd_fd = (rp.qd - rm.qd) / (2.0 * h);
                    for i in 0..3 {
                        assert!(
                            (qd_fd[i] - r0.qd[i]).abs() <= 1e-5 * (1.0 + r0.qd[i].abs()),
                            "{} seed {seed} t {t} axis {i}: qd {} vs fd {}",
                            spec.name(),
                            r0.qd[i],
                            qd_fd[i]
                        );
                        assert!(
                            (qdd_fd[i] - r0.qdd[i]).abs() <= 1e-3 * (1.0 + r0.qdd[i].abs()),
                            "{} seed {seed} t {t} axis {i}: qdd {} vs fd {}",
                            spec.name(),
                            r0.qdd[i],
                            qdd_fd[i]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn bounds_hold_over_long_horizons() {
        for (spec, limits) in all_specs() {
            let tol = 1e-9;
            let mut peak = [0.0_f64; 3];
            for seed in 0..50 {
                let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(seed), &limits);
                for n in 0..=10_000 {
                    let r = traj.sample(n as f64 * 2e-3);
                    for i in 0..3 {
                        assert!(r.q[i].is_finite() && r.qd[i].is_finite() && r.qdd[i].is_finite());
                        if i < 2 {
                            peak[0] = peak[0].max(r.q[i].abs());
                        }
                        peak[1] = peak[1].max(r.qd[i].abs());
                        peak[2] = peak[2].max(r.qdd[i].abs());
                    }
                }
            }
            let name = spec.name();
            assert!(peak[0] <= limits.angle_rad + tol, "{name}: angle {}", peak[0]);
            assert!(peak[1] <= limits.rate_rad_s + tol, "{name}: rate {}", peak[1]);
            assert!(peak[2] <= limits.accel_rad_s2 + tol, "{name}: accel {}", peak[2]);
        }
    }

    #[test]
    fn far_future_samples_stay_finite_and_bounded() {
        let limits = TrajectoryLimits::default();
        let traj =
            TrajectorySpec::preset("steps").unwrap().instantiate(&mut ChaCha8Rng::seed_from_u64(3), &limits);
        for t in [1e5, 1e6 + 0.37, 1e7 + 1.9] {
            let r = traj.sample(t);
            assert!(r.q.iter().zip([0.5, 0.5, 0.6]).all(|(q, a)| q.abs() <= a + 1e-12), "{t}: {:?}", r.q);
        }
    }

    #[test]
    fn seeding_is_reproducible_and_seeds_differ() {
        for (spec, limits) in all_specs() {
            let a = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(7), &limits);
            let b = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(7), &limits);
            let c = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(8), &limits);
            assert_eq!(a, b);
            let mut differs = false;
            for n in 0..500 {
                let t = n as f64 * 0.05;
                assert_eq!(a.sample(t), b.sample(t), "{}", spec.name());
                differs |= a.sample(t) != c.sample(t);
            }
            let randomized = !matches!(spec, TrajectorySpec::Waypoints { .. });
            assert_eq!(differs, randomized, "{}: seeds 7 and 8 differ = {differs}", spec.name());
        }
    }

    #[test]
    fn smooth_steps_structure() {
        let spec = TrajectorySpec::preset("steps").unwrap();
        let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(1), &TrajectoryLimits::default());
        let Trajectory::SmoothSteps(s) = &traj else { panic!("not steps") };
        assert_eq!(traj.sample(0.0), Reference::at_rest(Vec3::zeros()));
        assert_eq!(traj.sample(-1.0), Reference::at_rest(Vec3::zeros()));
        for k in 0..20u64 {
            let t = k as f64 * 2.0;
            // Holds p_k at rest during the first 1.4 s of each period.
            assert_eq!(traj.sample(t + 0.7), Reference::at_rest(s.set_point(k)));
            assert!((traj.sample(t + 1.4).q - s.set_point(k)).norm() < 1e-12);
            // Ends the period at p_{k+1}.
            assert!((traj.sample(t + 2.0 - 1e-9).q - s.set_point(k + 1)).norm() < 1e-6);
            let p = s.set_point(k + 1);
            assert!(p[0].abs() <= 0.5 && p[1].abs() <= 0.5 && p[2].abs() <= 0.6);
        }
        assert_ne!(s.set_point(1), s.set_point(2));
    }

    #[test]
    fn waypoints_interpolate_and_hold() {
        let spec = waypoint_spec();
        let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(0), &TrajectoryLimits::default());
        let TrajectorySpec::Waypoints { points_rad, times_s } = &spec else { unreachable!() };
        for (p, &t) in points_rad.iter().zip(times_s) {
            assert!((traj.sample(t).q - Vec3::from(*p)).norm() < 1e-12, "at {t}");
            assert!(traj.sample(t).qdd.norm() < 1e-9, "knot acceleration at {t}");
        }
        assert_eq!(traj.sample(0.0).qd, Vec3::zeros());
        let end = Reference::at_rest(Vec3::new(0.0, 0.0, 2.0));
        assert_eq!(traj.sample(4.5), end);
        assert_eq!(traj.sample(100.0), end);
        // Catmull-Rom velocity at an interior knot.
        let v1 = (Vec3::new(0.5, 0.4, 1.0) - Vec3::zeros()) / 2.5;
        assert!((traj.sample(1.0).qd - v1).norm() < 1e-12);
        // A late start holds the first point.
        let late = TrajectorySpec::Waypoints {
            points_rad: vec![[0.2, 0.0, 0.0], [0.0; 3]],
            times_s: vec![1.0, 3.0],
        };
        let tr =
            late.try_instantiate(&mut ChaCha8Rng::seed_from_u64(0), &TrajectoryLimits::default()).unwrap();
        assert_eq!(tr.sample(0.5), Reference::at_rest(Vec3::new(0.2, 0.0, 0.0)));
    }

    #[test]
    fn ramped_cone_starts_at_rest_and_unramped_cone_is_a_circle() {
        let limits = TrajectoryLimits::default();
        let traj = ramped_cone().instantiate(&mut ChaCha8Rng::seed_from_u64(4), &limits);
        assert_eq!(traj.sample(0.0), Reference::at_rest(Vec3::zeros()));
        let traj =
            TrajectorySpec::preset("cone").unwrap().instantiate(&mut ChaCha8Rng::seed_from_u64(4), &limits);
        let r0 = traj.sample(0.0).q;
        let theta = (r0[0] * r0[0] + r0[1] * r0[1]).sqrt();
        assert!((0.3..=0.5).contains(&theta));
        for n in 0..100 {
            let r = traj.sample(n as f64 * 0.1);
            assert!(((r.q[0] * r.q[0] + r.q[1] * r.q[1]).sqrt() - theta).abs() < 1e-12);
            assert!((r.qd[2] - 2.0).abs() < 1e-12 && (r.q[2] - 2.0 * n as f64 * 0.1).abs() < 1e-12);
        }
    }

    fn expect_field(spec: &TrajectorySpec, limits: &TrajectoryLimits, field: &str) {
        match spec.validate(limits) {
            Ok(()) => panic!("{spec:?} accepted, expected an error on {field}"),
            Err(e) => assert_eq!(e.field, field, "{e}"),
        }
    }

    #[test]
    fn invalid_specs_are_rejected_with_the_field_named() {
        let l = TrajectoryLimits::default();
        macro_rules! multi_sine_case {
            ($field:expr, |$($name:ident),*| $body:expr) => {{
                let mut s = preset_multi_sine();
                if let TrajectorySpec::MultiSine { $($name,)* .. } = &mut s {
                    $body;
                }
                expect_field(&s, &l, $field);
            }};
        }
        multi_sine_case!("trajectory.amplitude_rad[1]", |amplitude_rad| { amplitude_rad[1][0] = 0.9 });
        multi_sine_case!("trajectory.amplitude_rad[0][1]", |amplitude_rad| { amplitude_rad[0][1] = -0.1 });
        multi_sine_case!("trajectory.frequency_hz[2]", |frequency_hz| frequency_hz[2][1] = 3.0);
        multi_sine_case!("trajectory.frequency_hz[0]", |frequency_hz| frequency_hz[0].pop());
        multi_sine_case!("trajectory.frequency_hz[0][0]", |frequency_hz| { frequency_hz[0][0] = f64::NAN });
        multi_sine_case!("trajectory.phase_rad[1]", |phase_rad| phase_rad[1] = vec![0.0]);
        multi_sine_case!("trajectory.amplitude_rad[0]", |offset_rad| offset_rad[0] = 0.5);
        multi_sine_case!("trajectory.offset_rad[1]", |offset_rad| offset_rad[1] = -1.5);
        multi_sine_case!("trajectory.amplitude_scale[1]", |amplitude_scale| {
            *amplitude_scale = [1.0, 0.5]
        });
        multi_sine_case!("trajectory.frequency_hz[2]", |spin_rate_rad_s| { *spin_rate_rad_s = 4.5 });
        multi_sine_case!("trajectory.spin_rate_rad_s", |spin_rate_rad_s| { *spin_rate_rad_s = 6.0 });
        multi_sine_case!("trajectory.amplitude_rad[0]", |amplitude_rad, frequency_hz| {
            amplitude_rad[0] = vec![0.01; 5];
            frequency_hz[0] = vec![0.1; 5];
        });

        let steps = |amp: [f64; 3], period: f64, transition: f64| TrajectorySpec::SmoothSteps {
            offset_rad: [0.0; 3],
            amplitude_rad: amp,
            period_s: period,
            transition_s: transition,
            start_at_offset: true,
        };
        expect_field(&steps([0.5, 1.2, 0.5], 2.0, 0.6), &l, "trajectory.amplitude_rad[1]");
        expect_field(&steps([0.5, 0.5, 1.5], 2.0, 0.6), &l, "trajectory.amplitude_rad[2]"); // rate
        expect_field(&steps([0.5, 0.5, 0.5], 2.0, 3.0), &l, "trajectory.transition_s");
        expect_field(&steps([0.5, 0.5, 0.5], 0.0, 0.0), &l, "trajectory.period_s");
        expect_field(&steps([0.5, 0.5, 0.5], 2.0, 0.3), &l, "trajectory.amplitude_rad[0]"); // accel

        let cone = |theta: f64, f: f64, spin: f64, ramp: f64| TrajectorySpec::Cone {
            half_angle_rad: theta,
            frequency_hz: f,
            spin_rate_rad_s: spin,
            amplitude_scale: [1.0, 1.0],
            phase_rad: 0.0,
            random_phase: false,
            random_direction: false,
            ramp_s: ramp,
        };
        expect_field(&cone(1.1, 0.5, 0.0, 0.0), &l, "trajectory.half_angle_rad");
        expect_field(&cone(0.5, 2.0, 0.0, 0.0), &l, "trajectory.frequency_hz");
        expect_field(&cone(0.5, 0.5, 5.5, 0.0), &l, "trajectory.spin_rate_rad_s");
        expect_field(&cone(0.5, 0.5, 5.0, 0.1), &l, "trajectory.ramp_s");
        expect_field(&cone(0.5, 0.5, 0.0, -1.0), &l, "trajectory.ramp_s");

        let liss = |amp: [f64; 3], ratio: [f64; 3]| TrajectorySpec::Lissajous {
            amplitude_rad: amp,
            base_frequency_hz: 0.1,
            frequency_ratio: ratio,
            delta_rad: 0.0,
            random_delta: false,
        };
        expect_field(&liss([0.5, 1.5, 0.5], [1.0; 3]), &l, "trajectory.amplitude_rad[1]");
        expect_field(&liss([0.5, 0.5, 0.5], [1.0, 0.0, 1.0]), &l, "trajectory.frequency_ratio[1]");
        expect_field(&liss([0.5, 0.5, 0.5], [1.0, 1.0, 30.0]), &l, "trajectory.frequency_ratio[2]");

        let wp = |points: Vec<[f64; 3]>, times: Vec<f64>| TrajectorySpec::Waypoints {
            points_rad: points,
            times_s: times,
        };
        expect_field(&wp(vec![[0.0; 3]], vec![0.0]), &l, "trajectory.points_rad");
        expect_field(&wp(vec![[0.0; 3]; 3], vec![0.0, 1.0]), &l, "trajectory.times_s");
        expect_field(&wp(vec![[0.0; 3]; 3], vec![0.0, 1.0, 1.0]), &l, "trajectory.times_s[2]");
        expect_field(&wp(vec![[0.0; 3]; 2], vec![-1.0, 1.0]), &l, "trajectory.times_s[0]");
        expect_field(&wp(vec![[0.0; 3], [0.0, 1.2, 0.0]], vec![0.0, 1.0]), &l, "trajectory.points_rad[1][1]");
        // Too fast: 0.9 rad in 0.2 s (peak rate 1.875 × 0.9 / 0.2 = 8.4 rad/s) on segment 1.
        expect_field(&wp(vec![[0.0; 3], [0.9, 0.0, 0.0]], vec![0.0, 0.2]), &l, "trajectory.times_s[1]");
        // Overshoot between knots of a spline whose points are all inside the limit: the
        // plateau 0.98 → 0.98 in 0.5 s with knot velocities ±0.392 rad/s peaks near 1.04 rad.
        let overshoot =
            wp(vec![[0.0; 3], [0.98, 0.0, 0.0], [0.98, 0.0, 0.0], [0.0; 3]], vec![0.0, 2.0, 2.5, 4.5]);
        let e = overshoot.validate(&l).unwrap_err();
        assert_eq!(e.field, "trajectory.times_s[2]", "{e}");
        assert!(e.value.contains("angle"), "{e}");
        overshoot.validate(&TrajectoryLimits { angle_rad: 1.05, ..l }).unwrap();

        let constant =
            |q: [f64; 3], spread: [f64; 3]| TrajectorySpec::Constant { q_rad: q, spread_rad: spread };
        expect_field(&constant([0.0, 1.1, 0.0], [0.0; 3]), &l, "trajectory.q_rad[1]");
        expect_field(&constant([0.8, 0.0, 0.0], [0.3, 0.0, 0.0]), &l, "trajectory.spread_rad[0]");
        expect_field(&constant([0.0; 3], [0.0, 0.0, -0.1]), &l, "trajectory.spread_rad[2]");

        // The limits are validated too.
        let bad = TrajectoryLimits { rate_rad_s: 0.0, ..l };
        expect_field(&preset_multi_sine(), &bad, "trajectory_limits.rate_rad_s");
        assert!(TrajectoryLimits::new(2.0, 5.0, 60.0).is_err());
        assert_eq!(TrajectoryLimits::new(1.0, 5.0, 60.0).unwrap(), l);
    }

    #[test]
    fn serde_round_trip_and_defaults() {
        for (spec, _) in all_specs() {
            let json = serde_json::to_string(&spec).unwrap();
            assert!(json.contains(&format!("\"kind\":\"{}\"", spec.name())), "{json}");
            let back: TrajectorySpec = serde_json::from_str(&json).unwrap();
            assert_eq!(back, spec);
        }
        let spec: TrajectorySpec = serde_json::from_str(
            r#"{"kind": "multi_sine", "amplitude_rad": [[0.3], [0.2], []], "frequency_hz": [[0.5], [0.4], []]}"#,
        )
        .unwrap();
        let TrajectorySpec::MultiSine { random_phase, amplitude_scale, spin_rate_rad_s, offset_rad, .. } =
            &spec
        else {
            panic!("{spec:?}")
        };
        assert!(*random_phase);
        assert_eq!((*amplitude_scale, *spin_rate_rad_s, *offset_rad), ([1.0, 1.0], 0.0, [0.0; 3]));
        spec.validate(&TrajectoryLimits::default()).unwrap();
        let c: TrajectorySpec =
            serde_json::from_str(r#"{"kind": "constant", "q_rad": [0.1, 0.2, 0.3]}"#).unwrap();
        assert_eq!(c, TrajectorySpec::Constant { q_rad: [0.1, 0.2, 0.3], spread_rad: [0.0; 3] });
        let traj = c.instantiate(&mut ChaCha8Rng::seed_from_u64(0), &TrajectoryLimits::default());
        assert_eq!(traj.sample(3.0), Reference::at_rest(Vec3::new(0.1, 0.2, 0.3)));
        // Unknown fields and kinds are rejected.
        assert!(serde_json::from_str::<TrajectorySpec>(
            r#"{"kind": "constant", "q_rad": [0, 0, 0], "typo": 1}"#
        )
        .is_err());
        assert!(serde_json::from_str::<TrajectorySpec>(r#"{"kind": "spiral"}"#).is_err());
        // Limits: round trip and partial JSON with defaults.
        let limits = TrajectoryLimits::stress();
        let back: TrajectoryLimits = serde_json::from_str(&serde_json::to_string(&limits).unwrap()).unwrap();
        assert_eq!(back, limits);
        let partial: TrajectoryLimits = serde_json::from_str(r#"{"rate_rad_s": 7.0}"#).unwrap();
        assert_eq!(partial, TrajectoryLimits { rate_rad_s: 7.0, ..TrajectoryLimits::default() });
    }

    #[test]
    fn names_match() {
        for (spec, limits) in all_specs() {
            let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(0), &limits);
            assert_eq!(traj.name(), spec.name());
        }
    }
}
