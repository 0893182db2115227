//! Cone generator: the shaft traces a circle while spinning, optionally ramped in from rest.

use std::f64::consts::TAU;

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use super::limits::{check_phase, check_scale, check_spin_rate, field, MAX_FREQUENCY_HZ};
use super::profile::{min_jerk, MIN_JERK_PEAK_ACCEL, MIN_JERK_PEAK_RATE};
use super::{default_true, uniform, unit_scale, Reference, Trajectory, TrajectoryLimits};
use crate::error::{check_range, ConfigError};
use crate::lanes::math;
use crate::Vec3;

/// The shaft traces a circle (a cone of half-angle ≈ θ) while spinning (JSON `kind`: `cone`):
///
/// α = d·θ·r(t)·sin(2πf t + φ),  β = θ·r(t)·cos(2πf t + φ),  γ = ω_spin·∫₀ᵗ r,
///
/// with d = ±1 the direction. Without ramp (`ramp_s` = 0) r ≡ 1 and γ = ω_spin·t; q_d(0) is
/// then off home with a non-zero rate, and the initial state can be placed on `sample(0)`.
/// With a ramp T_r > 0, r(t) = σ(t/T_r) (minimum-jerk, 1 after T_r, 0 before 0), so the
/// reference starts at rest at home and blends smoothly into the circle and the spin.
/// θ, φ and d may be random ([`ConeSpec::instantiate`] gives the draw order).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ConeSpec {
    /// Half-angle θ ≥ 0 (rad).
    pub half_angle_rad: f64,
    /// Circling frequency f in [0, 50] Hz.
    pub frequency_hz: f64,
    /// Spin rate ω_spin on γ (rad/s). Default 0.
    #[serde(default)]
    pub spin_rate_rad_s: f64,
    /// Range [lo, hi] of the random half-angle factor. Default [1, 1].
    #[serde(default = "unit_scale")]
    pub amplitude_scale: [f64; 2],
    /// Phase φ (rad). Default 0.
    #[serde(default)]
    pub phase_rad: f64,
    /// Add a uniform random phase. Default true.
    #[serde(default = "default_true")]
    pub random_phase: bool,
    /// Draw the circling direction at random. Default false.
    #[serde(default)]
    pub random_direction: bool,
    /// Ramp-in time T_r in [0, 1e4] s (0: no ramp). Default 0.
    #[serde(default)]
    pub ramp_s: f64,
}

impl ConeSpec {
    /// Checks the spec against `limits` (assumed valid). With ω = 2πf, θ_max = s_max·θ
    /// (s_max = `amplitude_scale[1]`) and the minimum-jerk peaks of the ramp (the 1/T_r terms
    /// vanish without ramp):
    ///
    /// θ_max ≤ angle,
    /// θ_max·(ω + 1.875/T_r) ≤ rate,
    /// θ_max·(ω² + 3.75·ω/T_r + 5.7735/T_r²) ≤ accel,
    /// |ω_spin| ≤ rate,  |ω_spin|·1.875/T_r ≤ accel.
    ///
    /// The rate and acceleration bounds are checked first without the ramp terms (blaming
    /// `frequency_hz`), then with them (blaming `ramp_s`).
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        let Self {
            half_angle_rad,
            frequency_hz,
            spin_rate_rad_s,
            amplitude_scale,
            phase_rad,
            random_phase: _,
            random_direction: _,
            ramp_s,
        } = self;
        check_range(&field("half_angle_rad"), *half_angle_rad, 0.0, limits.angle_rad, "rad")?;
        check_range(&field("frequency_hz"), *frequency_hz, 0.0, MAX_FREQUENCY_HZ, "Hz")?;
        check_spin_rate(*spin_rate_rad_s, limits)?;
        check_scale(amplitude_scale)?;
        check_phase(&field("phase_rad"), *phase_rad)?;
        check_range(&field("ramp_s"), *ramp_s, 0.0, 1.0e4, "s")?;
        let theta = amplitude_scale[1] * half_angle_rad;
        let w = TAU * frequency_hz;
        let (inv, inv2) = if *ramp_s > 0.0 { (1.0 / ramp_s, 1.0 / (ramp_s * ramp_s)) } else { (0.0, 0.0) };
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

    /// Draws the random parameters and returns the concrete trajectory. Draws in order: the θ
    /// factor `s ~ U[amplitude_scale]` (always one draw), `φ = phase_rad + U[0, 2π)` when
    /// `random_phase` (else no draw), d = −1 with probability ½ (one `bool` draw) when
    /// `random_direction` (else d = +1). The spec must have passed [`validate`](Self::validate).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R) -> Trajectory {
        let scale = uniform(rng, self.amplitude_scale[0], self.amplitude_scale[1]);
        let phase = self.phase_rad + if self.random_phase { uniform(rng, 0.0, TAU) } else { 0.0 };
        let direction = if self.random_direction && rng.random::<bool>() { -1.0 } else { 1.0 };
        Trajectory::Cone(ConeTrajectory {
            half_angle: scale * self.half_angle_rad,
            omega: TAU * self.frequency_hz,
            phase,
            direction,
            spin_rate: self.spin_rate_rad_s,
            ramp: self.ramp_s,
        })
    }
}

/// Concrete cone (see [`ConeSpec`]), θ already scaled by the drawn factor.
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
    /// The reference at `t` (s), with ψ = ωt + φ and the ramp factor r (r ≡ 1, G = t without
    /// ramp; with ramp r = σ(t/T_r) and G = ∫₀ᵗ r = T_r·s⁴(2.5 − 3s + s²), s = t/T_r ∈ [0, 1],
    /// G = T_r/2 + (t − T_r) after the ramp):
    ///
    /// α = dθ·r sin ψ,  α̇ = dθ(ṙ sin ψ + rω cos ψ),  α̈ = dθ(r̈ sin ψ + 2ṙω cos ψ − rω² sin ψ),
    /// β = θ·r cos ψ,   β̇ = θ(ṙ cos ψ − rω sin ψ),   β̈ = θ(r̈ cos ψ − 2ṙω sin ψ − rω² cos ψ),
    /// γ = ω_spin·G,    γ̇ = ω_spin·r,                γ̈ = ω_spin·ṙ.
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
        let (sn, cs) = math::sin_cos(w * t + self.phase);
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

#[cfg(test)]
mod tests {
    use super::super::tests::{expect_field, ramped_cone};
    use super::super::TrajectorySpec;
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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

    #[test]
    fn ramp_integral_is_continuous_at_its_end() {
        let TrajectorySpec::Cone(spec) = ramped_cone() else { unreachable!() };
        let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(0));
        let (before, after) = (traj.sample(spec.ramp_s - 1e-9), traj.sample(spec.ramp_s + 1e-9));
        // γ = ω_spin·T_r/2 at the end of the ramp, from both sides.
        let gamma_end = spec.spin_rate_rad_s * spec.ramp_s / 2.0;
        assert!((before.q[2] - gamma_end).abs() < 1e-8 && (after.q[2] - gamma_end).abs() < 1e-8);
    }

    #[test]
    fn invalid_cones_are_rejected_with_the_field_named() {
        let l = TrajectoryLimits::default();
        let cone = |theta: f64, f: f64, spin: f64, ramp: f64| {
            TrajectorySpec::Cone(ConeSpec {
                half_angle_rad: theta,
                frequency_hz: f,
                spin_rate_rad_s: spin,
                amplitude_scale: [1.0, 1.0],
                phase_rad: 0.0,
                random_phase: false,
                random_direction: false,
                ramp_s: ramp,
            })
        };
        expect_field(&cone(1.1, 0.5, 0.0, 0.0), &l, "trajectory.half_angle_rad");
        expect_field(&cone(0.5, 2.0, 0.0, 0.0), &l, "trajectory.frequency_hz");
        expect_field(&cone(0.5, 0.5, 5.5, 0.0), &l, "trajectory.spin_rate_rad_s");
        expect_field(&cone(0.5, 0.5, 5.0, 0.1), &l, "trajectory.ramp_s");
        expect_field(&cone(0.5, 0.5, 0.0, -1.0), &l, "trajectory.ramp_s");
    }
}
