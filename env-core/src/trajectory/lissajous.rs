//! Lissajous generator: one sinusoid per axis at integer-like ratios of a base frequency.

use std::f64::consts::TAU;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::limits::{angle_bound, check_phase, field, field_i, MAX_FREQUENCY_HZ};
use super::{uniform, Reference, Trajectory, TrajectoryLimits};
use crate::error::{check_positive, check_range, ConfigError};
use crate::lanes::math;
use crate::Vec3;

/// Largest Lissajous frequency ratio accepted.
const MAX_RATIO: f64 = 100.0;

/// Lissajous figure (JSON `kind`: `lissajous`):
///
/// α = A sin(a·2πf t + δ),  β = B sin(b·2πf t),  γ = C sin(c·2πf t).
///
/// δ may be random ([`LissajousSpec::instantiate`]).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LissajousSpec {
    /// Amplitudes (A, B, C) ≥ 0 (rad).
    pub amplitude_rad: [f64; 3],
    /// Base frequency f in (0, 50] Hz.
    pub base_frequency_hz: f64,
    /// Frequency ratios (a, b, c), each in (0, 100]; ratio·f ≤ 50 Hz.
    pub frequency_ratio: [f64; 3],
    /// Phase δ of α (rad). Default 0.
    #[serde(default)]
    pub delta_rad: f64,
    /// Add a uniform random δ. Default false.
    #[serde(default)]
    pub random_delta: bool,
}

impl LissajousSpec {
    /// Checks the spec against `limits` (assumed valid). Per axis i with amplitude A_i and
    /// ω_i = ratio_i·2πf:
    ///
    /// A_i ≤ angle (α, β),  A_i·ω_i ≤ rate,  A_i·ω_i² ≤ accel.
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        let Self { amplitude_rad, base_frequency_hz, frequency_ratio, delta_rad, random_delta: _ } = self;
        check_positive(&field("base_frequency_hz"), *base_frequency_hz, MAX_FREQUENCY_HZ, "Hz")?;
        check_phase(&field("delta_rad"), *delta_rad)?;
        for i in 0..3 {
            check_range(&field_i("amplitude_rad", i), amplitude_rad[i], 0.0, angle_bound(i, limits), "rad")?;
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

    /// Draws the random parameter and returns the concrete trajectory. The only draw is
    /// δ = delta_rad + U[0, 2π) when `random_delta` (else δ = delta_rad, no draw). The spec must
    /// have passed [`validate`](Self::validate).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R) -> Trajectory {
        let delta = self.delta_rad + if self.random_delta { uniform(rng, 0.0, TAU) } else { 0.0 };
        let w = TAU * self.base_frequency_hz;
        Trajectory::Lissajous(LissajousTrajectory {
            amplitude: Vec3::from(self.amplitude_rad),
            omega: Vec3::from(self.frequency_ratio) * w,
            phase: Vec3::new(delta, 0.0, 0.0),
        })
    }
}

/// Concrete Lissajous figure (see [`LissajousSpec`]): ω_i = ratio_i·2πf, φ = (δ, 0, 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LissajousTrajectory {
    amplitude: Vec3,
    omega: Vec3,
    phase: Vec3,
}

impl LissajousTrajectory {
    /// The reference at `t` (s):
    ///
    /// q_i = A_i sin(ω_i t + φ_i),  q̇_i = A_i ω_i cos(ω_i t + φ_i),  q̈_i = −A_i ω_i² sin(ω_i t + φ_i).
    pub fn sample(&self, t: f64) -> Reference {
        let mut r = Reference::at_rest(Vec3::zeros());
        for i in 0..3 {
            let (a, w) = (self.amplitude[i], self.omega[i]);
            let (s, c) = math::sin_cos(w * t + self.phase[i]);
            r.q[i] = a * s;
            r.qd[i] = a * w * c;
            r.qdd[i] = -a * w * w * s;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::expect_field;
    use super::super::TrajectorySpec;
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn liss(amp: [f64; 3], ratio: [f64; 3]) -> TrajectorySpec {
        TrajectorySpec::Lissajous(LissajousSpec {
            amplitude_rad: amp,
            base_frequency_hz: 0.1,
            frequency_ratio: ratio,
            delta_rad: 0.0,
            random_delta: false,
        })
    }

    #[test]
    fn invalid_lissajous_figures_are_rejected_with_the_field_named() {
        let l = TrajectoryLimits::default();
        expect_field(&liss([0.5, 1.5, 0.5], [1.0; 3]), &l, "trajectory.amplitude_rad[1]");
        expect_field(&liss([0.5, 0.5, 0.5], [1.0, 0.0, 1.0]), &l, "trajectory.frequency_ratio[1]");
        expect_field(&liss([0.5, 0.5, 0.5], [1.0, 1.0, 30.0]), &l, "trajectory.frequency_ratio[2]");
    }

    #[test]
    fn deterministic_lissajous_follows_its_equation() {
        let traj = liss([0.5, 0.4, 0.8], [3.0, 2.0, 1.0])
            .instantiate(&mut ChaCha8Rng::seed_from_u64(0), &TrajectoryLimits::default());
        for t in [0.0, 1.3, 7.9] {
            let w = TAU * 0.1;
            let q = Vec3::new(0.5 * (3.0 * w * t).sin(), 0.4 * (2.0 * w * t).sin(), 0.8 * (w * t).sin());
            assert!((traj.sample(t).q - q).norm() < 1e-12, "{t}");
        }
    }
}
