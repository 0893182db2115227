//! Sensors: angle noise, encoder quantization, velocity measurement and an optional delay.

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::error::{check_range, ConfigError};
use crate::interval::Interval;
use crate::Vec3;

/// How the rate q̇ is measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    /// A rate sensor: true q̇ plus Gaussian noise.
    Noisy,
    /// Backward difference of the measured angles, `(q_m[k] − q_m[k−1]) / dt`.
    FiniteDifference,
}

/// Randomization ranges of the sensors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Standard deviation of the angle noise, rad.
    pub angle_noise_rad: Interval,
    /// Standard deviation of the rate noise, rad/s (used with `velocity = "noisy"`).
    pub rate_noise_rad_s: Interval,
    /// Encoder resolution (one count), rad; 0 disables quantization.
    pub encoder_resolution_rad: f64,
    /// Rate measurement.
    pub velocity: VelocitySource,
    /// Measurement delay in control steps (0 or 1).
    pub delay_steps: u32,
}

impl SensorSpec {
    /// Perfect sensors.
    pub const PERFECT: SensorSpec = SensorSpec {
        angle_noise_rad: Interval::fixed(0.0),
        rate_noise_rad_s: Interval::fixed(0.0),
        encoder_resolution_rad: 0.0,
        velocity: VelocitySource::Noisy,
        delay_steps: 0,
    };

    /// Validates every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.angle_noise_rad.validate("angle_noise_rad", 0.0, 0.1, "rad")?;
        self.rate_noise_rad_s.validate("rate_noise_rad_s", 0.0, 10.0, "rad/s")?;
        check_range("encoder_resolution_rad", self.encoder_resolution_rad, 0.0, 0.1, "rad")?;
        if self.delay_steps > 1 {
            return Err(ConfigError::new("delay_steps", self.delay_steps, "0 or 1 control steps"));
        }
        Ok(())
    }

    /// Draws the sensor parameters of one episode.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Sensor {
        Sensor {
            angle_noise_rad: self.angle_noise_rad.sample(rng),
            rate_noise_rad_s: self.rate_noise_rad_s.sample(rng),
            encoder_resolution_rad: self.encoder_resolution_rad,
            velocity: self.velocity,
            delay_steps: self.delay_steps,
            latest: (Vec3::zeros(), Vec3::zeros()),
        }
    }
}

/// The sensors of one episode with their memory (previous angles, delayed sample).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sensor {
    /// Angle noise standard deviation, rad.
    pub angle_noise_rad: f64,
    /// Rate noise standard deviation, rad/s.
    pub rate_noise_rad_s: f64,
    /// Encoder resolution, rad (0 = off).
    pub encoder_resolution_rad: f64,
    /// Rate measurement.
    pub velocity: VelocitySource,
    /// Delay, control steps.
    pub delay_steps: u32,
    /// The latest measured sample (angles, rates): the previous angles of the finite difference
    /// and, with a delay of one step, the sample the next measurement returns (one memory for
    /// both, 24 bytes less than two). A configuration whose sensors are all perfect never reads
    /// it, and its steps do not measure (the measured state is the true one, `group::step_group`):
    /// there it keeps the reset's sample.
    #[serde(skip)]
    latest: (Vec3, Vec3),
}

impl Sensor {
    /// A plain loop over the axes (α, β, γ: the order of the draws), not `Vec3::from_fn`, whose
    /// closure LLVM left out of line, outside the batch's `multiversion` clone.
    #[inline(always)]
    fn measure_angles<R: Rng + ?Sized>(&self, q: &Vec3, rng: &mut R) -> Vec3 {
        let mut angles = *q;
        for angle in angles.iter_mut() {
            if self.angle_noise_rad > 0.0 {
                *angle += self.angle_noise_rad * rng.sample::<f64, _>(StandardNormal);
            }
            if self.encoder_resolution_rad > 0.0 {
                *angle = (*angle / self.encoder_resolution_rad).round() * self.encoder_resolution_rad;
            }
        }
        angles
    }

    /// The rates at the measured `angles`; `previous` are the angles measured one period before.
    #[inline(always)]
    fn measure_rates<R: Rng + ?Sized>(
        &self,
        angles: &Vec3,
        previous: &Vec3,
        qd: &Vec3,
        dt_s: f64,
        rng: &mut R,
    ) -> Vec3 {
        match self.velocity {
            VelocitySource::Noisy if self.rate_noise_rad_s > 0.0 => {
                let mut rates = *qd;
                for rate in rates.iter_mut() {
                    *rate += self.rate_noise_rad_s * rng.sample::<f64, _>(StandardNormal);
                }
                rates
            }
            VelocitySource::Noisy => *qd,
            VelocitySource::FiniteDifference => (angles - previous) / dt_s,
        }
    }

    /// Starts an episode at the true state: the finite difference is primed as if the rotor had
    /// been moving at q̇ for one period, and the delay line holds the first measurement.
    pub fn reset<R: Rng + ?Sized>(&mut self, q: &Vec3, qd: &Vec3, dt_s: f64, rng: &mut R) -> (Vec3, Vec3) {
        let angles = self.measure_angles(q, rng);
        let rates = self.measure_rates(&angles, &(angles - qd * dt_s), qd, dt_s, rng);
        self.latest = (angles, rates);
        (angles, rates)
    }

    /// Measures the true state (q, q̇) at the end of a control period; returns the (possibly
    /// delayed) measured angles and rates.
    #[inline(always)]
    pub fn measure<R: Rng + ?Sized>(&mut self, q: &Vec3, qd: &Vec3, dt_s: f64, rng: &mut R) -> (Vec3, Vec3) {
        let angles = self.measure_angles(q, rng);
        let rates = self.measure_rates(&angles, &self.latest.0, qd, dt_s, rng);
        let previous = std::mem::replace(&mut self.latest, (angles, rates));
        if self.delay_steps == 0 {
            (angles, rates)
        } else {
            previous
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn quantization_rounds_to_counts() {
        let spec = SensorSpec { encoder_resolution_rad: 0.01, ..SensorSpec::PERFECT };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut s = spec.sample(&mut rng);
        let (q, _) = s.reset(&Vec3::new(0.123, -0.456, 0.0), &Vec3::zeros(), 1e-3, &mut rng);
        assert!((q - Vec3::new(0.12, -0.46, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn finite_difference_and_delay() {
        let spec =
            SensorSpec { velocity: VelocitySource::FiniteDifference, delay_steps: 1, ..SensorSpec::PERFECT };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut s = spec.sample(&mut rng);
        let qd = Vec3::new(1.0, 2.0, 3.0);
        let (_, r0) = s.reset(&Vec3::zeros(), &qd, 1e-3, &mut rng);
        assert!((r0 - qd).norm() < 1e-9);
        let (q1, _) = s.measure(&(qd * 1e-3), &qd, 1e-3, &mut rng);
        assert_eq!(q1, Vec3::zeros(), "one-step delay returns the previous sample");
        let (q2, r2) = s.measure(&(qd * 2e-3), &qd, 1e-3, &mut rng);
        assert!((q2 - qd * 1e-3).norm() < 1e-15 && (r2 - qd).norm() < 1e-9);
    }

    #[test]
    fn delay_above_one_is_rejected() {
        let spec = SensorSpec { delay_steps: 2, ..SensorSpec::PERFECT };
        assert_eq!(spec.validate().unwrap_err().field, "delay_steps");
    }
}
