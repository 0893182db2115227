//! Scenarios: a nominal parameter set plus the randomization ranges sampled at every reset.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::disturbance::{Disturbance, DisturbanceSpec};
use crate::error::{check_range, ConfigError};
use crate::interval::Interval;
use crate::params::{PlantParams, SampledPlant};
use crate::sensor::{Sensor, SensorSpec, VelocitySource};

/// Names of the built-in scenario presets (docs/design.md#scenarios).
pub const SCENARIO_PRESETS: [&str; 5] = ["nominal", "uncertain", "disturbed", "noisy", "stress"];

/// A nominal model and how the true plant, disturbances and sensors deviate from it.
///
/// Scales multiply the nominal value: the true inertia of axis i is `inertia_scale[i]`·J_i, the
/// friction coefficients are `friction_scale`·(b, τc). Gains and lags are drawn directly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Preset name or a user label.
    pub name: String,
    /// The nominal model, the only model the reference controllers know.
    pub nominal: PlantParams,
    /// Inertia scale per principal axis (payload), dimensionless.
    pub inertia_scale: [Interval; 3],
    /// Scale of viscous and Coulomb friction, dimensionless.
    pub friction_scale: Interval,
    /// Torque gain of the actuator, per axis, dimensionless.
    pub torque_gain: Interval,
    /// Current-loop time constant, s.
    pub actuator_lag_s: Interval,
    /// Unbalance m·g·d, N·m.
    pub unbalance_nm: Interval,
    /// Half-width of the uniform initial angle offset from the reference, rad.
    pub initial_angle_offset_rad: f64,
    /// Half-width of the uniform initial rate offset from the reference, rad/s.
    pub initial_rate_offset_rad_s: f64,
    /// External disturbance torques.
    pub disturbance: DisturbanceSpec,
    /// Sensor imperfections.
    pub sensor: SensorSpec,
}

/// Everything drawn at a reset as an environment keeps it: the drawn values of the true plant
/// (the rest is the nominal model's), the disturbance and the sensors with their running state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioDraw {
    /// The drawn values of the true plant.
    pub plant: SampledPlant,
    /// Disturbance realization.
    pub disturbance: Disturbance,
    /// Sensor parameters.
    pub sensor: Sensor,
}

impl ScenarioDraw {
    /// The full scenario, the true plant completed from the spec's `nominal` model.
    pub fn scenario(&self, nominal: &PlantParams) -> SampledScenario {
        SampledScenario {
            plant: self.plant.params(nominal),
            disturbance: self.disturbance,
            sensor: self.sensor,
        }
    }
}

/// Everything drawn at a reset: the true plant, the disturbance and the sensors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SampledScenario {
    /// True physical parameters of this episode.
    pub plant: PlantParams,
    /// Disturbance realization.
    pub disturbance: Disturbance,
    /// Sensor parameters.
    pub sensor: Sensor,
}

impl ScenarioSpec {
    /// The built-in preset `name` (one of [`SCENARIO_PRESETS`]).
    pub fn preset(name: &str) -> Result<ScenarioSpec, ConfigError> {
        let fixed = Interval::fixed;
        let nominal = ScenarioSpec {
            name: "nominal".into(),
            nominal: PlantParams::NOMINAL,
            inertia_scale: [fixed(1.0); 3],
            friction_scale: fixed(1.0),
            torque_gain: fixed(1.0),
            actuator_lag_s: fixed(0.0),
            unbalance_nm: fixed(0.0),
            initial_angle_offset_rad: 0.0,
            initial_rate_offset_rad_s: 0.0,
            disturbance: DisturbanceSpec::NONE,
            sensor: SensorSpec::PERFECT,
        };
        let uncertain = ScenarioSpec {
            name: "uncertain".into(),
            inertia_scale: [Interval(0.8, 1.25); 3],
            friction_scale: Interval(0.5, 2.0),
            torque_gain: Interval(0.9, 1.1),
            unbalance_nm: Interval(0.0, 0.02),
            initial_angle_offset_rad: 0.02,
            initial_rate_offset_rad_s: 0.05,
            ..nominal.clone()
        };
        let disturbance = DisturbanceSpec {
            sine_amplitude_nm: Interval(0.02, 0.08),
            sine_frequency_hz: Interval(0.5, 5.0),
            step_amplitude_nm: Interval(0.0, 0.1),
            step_time_s: Interval(1.0, 4.0),
            impulse_amplitude_nm: Interval(0.0, 0.3),
            impulse_time_s: Interval(1.0, 4.0),
            impulse_duration_s: 0.01,
            noise_std_nm: Interval(0.0, 0.02),
            noise_correlation_s: 0.05,
        };
        let disturbed = ScenarioSpec { name: "disturbed".into(), disturbance, ..uncertain.clone() };
        let noisy = ScenarioSpec {
            name: "noisy".into(),
            actuator_lag_s: Interval(0.5e-3, 2e-3),
            sensor: SensorSpec {
                angle_noise_rad: Interval(2e-5, 1e-4),
                rate_noise_rad_s: Interval(0.0, 0.0),
                encoder_resolution_rad: 2.0 * std::f64::consts::PI / 65_536.0,
                velocity: VelocitySource::FiniteDifference,
                delay_steps: 0,
            },
            ..disturbed.clone()
        };
        let stress = ScenarioSpec {
            name: "stress".into(),
            inertia_scale: [Interval(0.6, 1.6); 3],
            friction_scale: Interval(0.3, 3.0),
            torque_gain: Interval(0.8, 1.2),
            actuator_lag_s: Interval(1e-3, 4e-3),
            unbalance_nm: Interval(0.0, 0.05),
            initial_angle_offset_rad: 0.05,
            initial_rate_offset_rad_s: 0.2,
            disturbance: DisturbanceSpec {
                sine_amplitude_nm: Interval(0.05, 0.15),
                step_amplitude_nm: Interval(0.05, 0.2),
                impulse_amplitude_nm: Interval(0.2, 0.5),
                noise_std_nm: Interval(0.01, 0.04),
                ..disturbance
            },
            sensor: SensorSpec {
                angle_noise_rad: Interval(1e-4, 3e-4),
                encoder_resolution_rad: 2.0 * std::f64::consts::PI / 16_384.0,
                delay_steps: 1,
                ..noisy.sensor
            },
            ..noisy.clone()
        };
        match name {
            "nominal" => Ok(nominal),
            "uncertain" => Ok(uncertain),
            "disturbed" => Ok(disturbed),
            "noisy" => Ok(noisy),
            "stress" => Ok(stress),
            other => Err(ConfigError::new(
                "scenario",
                format!("{other:?}"),
                format!("one of: {}", SCENARIO_PRESETS.join(", ")),
            )),
        }
    }

    /// Validates the nominal model and every range, naming the offending field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.nominal.validate().map_err(|e| e.within("nominal"))?;
        for (i, s) in self.inertia_scale.iter().enumerate() {
            s.validate(&format!("inertia_scale[{i}]"), 0.1, 10.0, "")?;
        }
        self.friction_scale.validate("friction_scale", 0.0, 100.0, "")?;
        self.torque_gain.validate("torque_gain", 0.1, 10.0, "")?;
        self.actuator_lag_s.validate("actuator_lag_s", 0.0, 1.0, "s")?;
        self.unbalance_nm.validate("unbalance_nm", 0.0, 10.0, "N·m")?;
        check_range("initial_angle_offset_rad", self.initial_angle_offset_rad, 0.0, 0.5, "rad")?;
        check_range("initial_rate_offset_rad_s", self.initial_rate_offset_rad_s, 0.0, 10.0, "rad/s")?;
        self.disturbance.validate().map_err(|e| e.within("disturbance"))?;
        self.sensor.validate().map_err(|e| e.within("sensor"))
    }

    /// Draws the true plant, disturbance and sensors of one episode.
    ///
    /// The number of draws does not depend on which ranges are degenerate, so one seed gives
    /// the same stream of episodes whatever the preset's widths.
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> ScenarioDraw {
        let n = &self.nominal;
        let scale = [
            self.inertia_scale[0].sample(rng),
            self.inertia_scale[1].sample(rng),
            self.inertia_scale[2].sample(rng),
        ];
        let friction_scale = self.friction_scale.sample(rng);
        let gain = [self.torque_gain.sample(rng), self.torque_gain.sample(rng), self.torque_gain.sample(rng)];
        let plant = SampledPlant {
            inertia: n.inertia.scaled(scale),
            friction_scale,
            torque_gain: [n.torque_gain[0] * gain[0], n.torque_gain[1] * gain[1], n.torque_gain[2] * gain[2]],
            actuator_lag_s: self.actuator_lag_s.sample(rng),
            unbalance_nm: self.unbalance_nm.sample(rng),
        };
        ScenarioDraw { plant, disturbance: self.disturbance.sample(rng), sensor: self.sensor.sample(rng) }
    }

    /// [`ScenarioSpec::draw`] with the true plant completed ([`ScenarioDraw::scenario`]).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> SampledScenario {
        self.draw(rng).scenario(&self.nominal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn presets_validate() {
        for name in SCENARIO_PRESETS {
            ScenarioSpec::preset(name).unwrap().validate().unwrap();
        }
        assert!(ScenarioSpec::preset("calm").unwrap_err().allowed.contains("nominal"));
    }

    #[test]
    fn nominal_samples_the_nominal_plant() {
        let spec = ScenarioSpec::preset("nominal").unwrap();
        let s = spec.sample(&mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(s.plant, PlantParams::NOMINAL);
    }

    #[test]
    fn different_seeds_give_different_parameters() {
        let spec = ScenarioSpec::preset("uncertain").unwrap();
        let a = spec.sample(&mut ChaCha8Rng::seed_from_u64(1));
        let b = spec.sample(&mut ChaCha8Rng::seed_from_u64(2));
        let a2 = spec.sample(&mut ChaCha8Rng::seed_from_u64(1));
        assert_ne!(a.plant, b.plant);
        assert_eq!(a.plant, a2.plant);
        a.plant.validate().unwrap();
    }
}
