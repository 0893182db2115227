//! External disturbance torques τ_d(t): sinusoids, a step, an impulse and band-limited noise.

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::error::{check_range, ConfigError};
use crate::interval::Interval;
use crate::lanes::math;
use crate::Vec3;

/// Randomization ranges of the disturbance, drawn per axis at every reset.
///
/// τ_d(t) = A·sin(2πf·t + φ) + S·1[t ≥ t_s] + P·1[t_p ≤ t < t_p + w] + n(t), where n is an
/// Ornstein–Uhlenbeck process of stationary standard deviation σ and correlation time τ_n.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// Amplitude A of the sinusoid per axis, N·m.
    pub sine_amplitude_nm: Interval,
    /// Frequency f of the sinusoid, Hz.
    pub sine_frequency_hz: Interval,
    /// Magnitude |S| of the step per axis, N·m (sign drawn at random).
    pub step_amplitude_nm: Interval,
    /// Time t_s of the step, s.
    pub step_time_s: Interval,
    /// Magnitude |P| of the impulse per axis, N·m (sign drawn at random).
    pub impulse_amplitude_nm: Interval,
    /// Start t_p of the impulse, s.
    pub impulse_time_s: Interval,
    /// Width w of the impulse, s.
    pub impulse_duration_s: f64,
    /// Stationary standard deviation σ of the noise, N·m.
    pub noise_std_nm: Interval,
    /// Correlation time τ_n of the noise, s.
    pub noise_correlation_s: f64,
}

impl DisturbanceSpec {
    /// No disturbance at all.
    pub const NONE: DisturbanceSpec = DisturbanceSpec {
        sine_amplitude_nm: Interval::fixed(0.0),
        sine_frequency_hz: Interval::fixed(1.0),
        step_amplitude_nm: Interval::fixed(0.0),
        step_time_s: Interval::fixed(1.0),
        impulse_amplitude_nm: Interval::fixed(0.0),
        impulse_time_s: Interval::fixed(1.0),
        impulse_duration_s: 0.01,
        noise_std_nm: Interval::fixed(0.0),
        noise_correlation_s: 0.05,
    };

    /// Validates every range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.sine_amplitude_nm.validate("sine_amplitude_nm", 0.0, 100.0, "N·m")?;
        self.sine_frequency_hz.validate("sine_frequency_hz", 0.0, 500.0, "Hz")?;
        self.step_amplitude_nm.validate("step_amplitude_nm", 0.0, 100.0, "N·m")?;
        self.step_time_s.validate("step_time_s", 0.0, 1e6, "s")?;
        self.impulse_amplitude_nm.validate("impulse_amplitude_nm", 0.0, 100.0, "N·m")?;
        self.impulse_time_s.validate("impulse_time_s", 0.0, 1e6, "s")?;
        check_range("impulse_duration_s", self.impulse_duration_s, 0.0, 10.0, "s")?;
        self.noise_std_nm.validate("noise_std_nm", 0.0, 100.0, "N·m")?;
        check_range("noise_correlation_s", self.noise_correlation_s, 1e-6, 100.0, "s")
    }

    /// Draws one disturbance realization.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Disturbance {
        let mut per_axis = |range: &Interval, signed: bool| {
            Vec3::from_fn(|_, _| {
                let magnitude = range.sample(rng);
                let sign = if rng.random::<bool>() || !signed { 1.0 } else { -1.0 };
                magnitude * sign
            })
        };
        let sine_amplitude = per_axis(&self.sine_amplitude_nm, false);
        let step = per_axis(&self.step_amplitude_nm, true);
        let impulse = per_axis(&self.impulse_amplitude_nm, true);
        let sine_omega =
            Vec3::from_fn(|_, _| 2.0 * std::f64::consts::PI * self.sine_frequency_hz.sample(rng));
        let sine_phase = Vec3::from_fn(|_, _| rng.random_range(0.0..2.0 * std::f64::consts::PI));
        let noise_std = self.noise_std_nm.sample(rng);
        let noise = Vec3::from_fn(|_, _| noise_std * rng.sample::<f64, _>(StandardNormal));
        Disturbance {
            sine_amplitude,
            sine_omega,
            sine_phase,
            step,
            step_time_s: self.step_time_s.sample(rng),
            impulse,
            impulse_time_s: self.impulse_time_s.sample(rng),
            impulse_duration_s: self.impulse_duration_s,
            noise_std,
            noise_correlation_s: self.noise_correlation_s,
            noise,
        }
    }
}

/// One sampled disturbance realization with its noise state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Disturbance {
    /// Sinusoid amplitude per axis, N·m.
    pub sine_amplitude: Vec3,
    /// Sinusoid angular frequency per axis, rad/s.
    pub sine_omega: Vec3,
    /// Sinusoid phase per axis, rad.
    pub sine_phase: Vec3,
    /// Step torque per axis, N·m.
    pub step: Vec3,
    /// Step time, s.
    pub step_time_s: f64,
    /// Impulse torque per axis, N·m.
    pub impulse: Vec3,
    /// Impulse start, s.
    pub impulse_time_s: f64,
    /// Impulse width, s.
    pub impulse_duration_s: f64,
    /// Noise standard deviation, N·m.
    pub noise_std: f64,
    /// Noise correlation time, s.
    pub noise_correlation_s: f64,
    /// Current value of the noise process, N·m.
    #[serde(skip)]
    pub noise: Vec3,
}

impl Disturbance {
    /// τ_d at time `t_s`, N·m (the noise at its current value).
    #[inline(always)]
    pub fn torque(&self, t_s: f64) -> Vec3 {
        let mut tau = self.noise;
        if self.sine_amplitude != Vec3::zeros() {
            tau += Vec3::from_fn(|i, _| {
                self.sine_amplitude[i] * math::sin(self.sine_omega[i] * t_s + self.sine_phase[i])
            });
        }
        if t_s >= self.step_time_s {
            tau += self.step;
        }
        if t_s >= self.impulse_time_s && t_s < self.impulse_time_s + self.impulse_duration_s {
            tau += self.impulse;
        }
        tau
    }

    /// Advances the noise by `dt_s` with the exact Ornstein–Uhlenbeck update
    /// n ← a·n + σ·√(1 − a²)·ξ, a = exp(−dt/τ_n), ξ ~ N(0, 1).
    #[inline(always)]
    pub fn advance<R: Rng + ?Sized>(&mut self, dt_s: f64, rng: &mut R) {
        if self.noise_std == 0.0 {
            return;
        }
        let a = math::exp(-dt_s / self.noise_correlation_s);
        let b = self.noise_std * (1.0 - a * a).sqrt();
        for i in 0..3 {
            self.noise[i] = a * self.noise[i] + b * rng.sample::<f64, _>(StandardNormal);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn noise_has_its_stationary_standard_deviation() {
        let spec = DisturbanceSpec { noise_std_nm: Interval::fixed(0.1), ..DisturbanceSpec::NONE };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut d = spec.sample(&mut rng);
        let (mut sum_sq, n) = (0.0, 200_000);
        for _ in 0..n {
            d.advance(1e-3, &mut rng);
            sum_sq += d.noise.x * d.noise.x;
        }
        let std = (sum_sq / n as f64).sqrt();
        assert!((std - 0.1).abs() < 0.01, "std {std}");
    }

    #[test]
    fn step_and_impulse_switch_at_their_times() {
        let spec = DisturbanceSpec {
            step_amplitude_nm: Interval::fixed(0.2),
            step_time_s: Interval::fixed(1.0),
            impulse_amplitude_nm: Interval::fixed(0.5),
            impulse_time_s: Interval::fixed(2.0),
            ..DisturbanceSpec::NONE
        };
        let d = spec.sample(&mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(d.torque(0.999), Vec3::zeros());
        assert!((d.torque(1.0).abs() - Vec3::repeat(0.2)).norm() < 1e-15);
        // During the impulse the torque is the step plus the impulse, each with its sampled sign.
        assert_eq!(d.impulse.abs(), Vec3::repeat(0.5));
        assert!((d.torque(2.005) - (d.step + d.impulse)).norm() < 1e-15, "{}", d.torque(2.005));
        assert!((d.torque(2.02).abs() - Vec3::repeat(0.2)).norm() < 1e-15);
    }

    #[test]
    fn invalid_range_names_field() {
        let spec = DisturbanceSpec { sine_amplitude_nm: Interval(0.5, 0.1), ..DisturbanceSpec::NONE };
        assert_eq!(spec.validate().unwrap_err().field, "sine_amplitude_nm");
    }
}
