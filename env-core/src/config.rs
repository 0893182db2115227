//! The environment configuration: one serde document, validated field by field at construction.

use serde::{Deserialize, Serialize};

use crate::error::{check_positive, check_range, from_json_with_paths, ConfigError};
use crate::metrics::MetricsConfig;
use crate::observation::{bounds, ObservationScales, OBS_DIM};
use crate::reward::RewardWeights;
use crate::scenario::ScenarioSpec;
use crate::trajectory::{TrajectoryLimits, TrajectorySpec};

/// Shortest control period, s: 1 µs. Below it a finite-difference rate (angle change / dt) of
/// sensor noise overflows f32 in the observation (dt may not be 0 either).
pub const MIN_DT_S: f64 = 1e-6;

/// Longest control period, s.
pub const MAX_DT_S: f64 = 0.1;

/// Most RK4 substeps per control period (`substeps` is in `[1, SUBSTEPS_MAX]`).
pub const SUBSTEPS_MAX: u32 = 1000;

/// Longest episode in control steps (`horizon_steps` is in `[1, HORIZON_STEPS_MAX]`): 10⁸ steps
/// are about 28 h of simulated time at 1 kHz.
pub const HORIZON_STEPS_MAX: u32 = 100_000_000;

/// The allowed values of `scenario.sensor.delay_steps`, as its validator states them.
const DELAY_STEPS_ALLOWED: &str = "0 or 1 control steps";

/// The allowed range of a count in `[1, max]`, as its errors state it.
fn count_range(max: u32) -> String {
    format!("an integer in [1, {max}]")
}

/// The allowed range of the integer field at dotted `path`, as [`EnvConfig::validate`] states it:
/// used for a JSON value that is not even a `u32` there (negative, huge, fractional).
fn integer_range(path: &str) -> Option<String> {
    match path {
        "substeps" => Some(count_range(SUBSTEPS_MAX)),
        "horizon_steps" => Some(count_range(HORIZON_STEPS_MAX)),
        "scenario.sensor.delay_steps" => Some(DELAY_STEPS_ALLOWED.to_string()),
        _ => None,
    }
}

/// Everything that defines an environment: the scenario, the reference trajectory, timing, guards,
/// observation scaling, reward weights and metric constants.
///
/// Build it from a preset ([`EnvConfig::preset`]) or from JSON ([`EnvConfig::from_json`]); both
/// validate every field and report the first offending one with its allowed range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// Nominal model and randomization ranges.
    pub scenario: ScenarioSpec,
    /// Reference trajectory generator.
    pub trajectory: TrajectorySpec,
    /// Limits the trajectory is validated against.
    pub trajectory_limits: TrajectoryLimits,
    /// Control period, s.
    pub dt_s: f64,
    /// Minimum RK4 substeps per control period (`plant::substeps_for` adds more where the friction
    /// mode is stiff).
    pub substeps: u32,
    /// Episode length in control steps (truncation).
    pub horizon_steps: u32,
    /// Workspace limit on |β|, rad; leaving it terminates the episode.
    pub workspace_beta_rad: f64,
    /// Rate guard on every |q̇ᵢ|, rad/s; exceeding it terminates the episode (divergence).
    pub max_rate_rad_s: f64,
    /// Observation scaling.
    pub observation: ObservationScales,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Metric constants.
    pub metrics: MetricsConfig,
}

impl EnvConfig {
    /// The configuration of scenario preset `scenario` (see [`crate::scenario::SCENARIO_PRESETS`]):
    /// 5 s episodes at 1 kHz, the multi-sine trajectory (the aggressive one for `stress`).
    pub fn preset(scenario: &str) -> Result<EnvConfig, ConfigError> {
        let scenario = ScenarioSpec::preset(scenario)?;
        let (trajectory, trajectory_limits) = if scenario.name == "stress" {
            (TrajectorySpec::preset("aggressive")?, TrajectoryLimits::stress())
        } else {
            (TrajectorySpec::preset("multi_sine")?, TrajectoryLimits::default())
        };
        let config = EnvConfig {
            scenario,
            trajectory,
            trajectory_limits,
            dt_s: 1e-3,
            substeps: 1,
            horizon_steps: 5000,
            workspace_beta_rad: 70f64.to_radians(),
            max_rate_rad_s: 50.0,
            observation: ObservationScales::default(),
            reward: RewardWeights::default(),
            metrics: MetricsConfig::default(),
        };
        config.validate()?;
        Ok(config)
    }

    /// Parses and validates a JSON document; unknown or missing fields are errors.
    ///
    /// Every error names the field by its dotted path: a wrong type reads
    /// `scenario.friction_scale[0]: expected a number, got "abc"`, an unknown field lists the
    /// allowed ones, an integer field out of its type's range states the validator's range (e.g.
    /// ``invalid `horizon_steps` = -5: allowed an integer in [1, 100000000]``). Inside
    /// `trajectory` (a `kind`-tagged object) a type error is reported at `trajectory`.
    pub fn from_json(json: &str) -> Result<EnvConfig, ConfigError> {
        let config: EnvConfig = from_json_with_paths(json, "config", &integer_range)?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("EnvConfig serializes")
    }

    /// Validates every field; the error names the first offending one by its dotted path.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.scenario.validate().map_err(|e| e.within("scenario"))?;
        check_range("dt_s", self.dt_s, MIN_DT_S, MAX_DT_S, "s")?;
        if !(1..=SUBSTEPS_MAX).contains(&self.substeps) {
            return Err(ConfigError::new("substeps", self.substeps, count_range(SUBSTEPS_MAX)));
        }
        if !(1..=HORIZON_STEPS_MAX).contains(&self.horizon_steps) {
            return Err(ConfigError::new(
                "horizon_steps",
                self.horizon_steps,
                count_range(HORIZON_STEPS_MAX),
            ));
        }
        check_range(
            "workspace_beta_rad",
            self.workspace_beta_rad,
            0.01,
            1.45,
            "rad (|β| must stay away from π/2)",
        )?;
        check_positive("max_rate_rad_s", self.max_rate_rad_s, 1e4, "rad/s")?;
        self.trajectory_limits.validate().map_err(|e| e.within("trajectory_limits"))?;
        if self.trajectory_limits.angle_rad >= self.workspace_beta_rad {
            return Err(ConfigError::new(
                "trajectory_limits.angle_rad",
                self.trajectory_limits.angle_rad,
                format!("below workspace_beta_rad = {}", self.workspace_beta_rad),
            ));
        }
        if self.trajectory_limits.rate_rad_s >= self.max_rate_rad_s {
            return Err(ConfigError::new(
                "trajectory_limits.rate_rad_s",
                self.trajectory_limits.rate_rad_s,
                format!("below max_rate_rad_s = {}", self.max_rate_rad_s),
            ));
        }
        self.trajectory.validate(&self.trajectory_limits)?;
        self.observation.validate().map_err(|e| e.within("observation"))?;
        self.reward.validate().map_err(|e| e.within("reward"))?;
        self.metrics.validate(self.dt_s).map_err(|e| e.within("metrics"))
    }

    /// Lower and upper bounds of every observation component under this configuration.
    pub fn observation_bounds(&self) -> ([f32; OBS_DIM], [f32; OBS_DIM]) {
        bounds(
            &self.observation,
            self.trajectory_limits.angle_rad,
            self.max_rate_rad_s,
            self.trajectory_limits.accel_rad_s2,
        )
    }

    /// Episode duration, s.
    pub fn horizon_s(&self) -> f64 {
        f64::from(self.horizon_steps) * self.dt_s
    }
}

#[cfg(test)]
mod tests {
    use serde_json::{json, Value};

    use super::*;

    /// The preset `uncertain` as JSON with the value at JSON pointer `at` set to `value`.
    fn edited(at: &str, value: Value) -> String {
        let mut doc: Value =
            serde_json::from_str(&EnvConfig::preset("uncertain").unwrap().to_json()).unwrap();
        let (parent, key) = at.rsplit_once('/').unwrap();
        match doc.pointer_mut(parent).unwrap() {
            Value::Object(fields) => {
                fields.insert(key.to_string(), value);
            }
            Value::Array(items) => items[key.parse::<usize>().unwrap()] = value,
            other => panic!("{parent} is {other}"),
        }
        doc.to_string()
    }

    fn error(at: &str, value: Value) -> String {
        EnvConfig::from_json(&edited(at, value)).unwrap_err().to_string()
    }

    #[test]
    fn type_errors_name_the_dotted_field() {
        let cases = [
            (
                "/scenario/friction_scale/0",
                json!("abc"),
                r#"scenario.friction_scale[0]: expected a number, got "abc""#,
            ),
            (
                "/scenario/nominal/inertia/ixx",
                json!(true),
                "scenario.nominal.inertia.ixx: expected a number, got true",
            ),
            ("/scenario/name", json!(3), "scenario.name: expected a string, got 3"),
            (
                "/scenario/torque_gain",
                json!(1.0),
                "scenario.torque_gain: expected an interval [min, max] of two numbers, got 1.0",
            ),
            ("/trajectory", json!(null), "trajectory: expected an object, got null"),
            // Inside the `kind`-tagged trajectory object the value is located by what it holds.
            (
                "/trajectory/amplitude_rad",
                json!("x"),
                r#"trajectory.amplitude_rad: expected an array of 3 elements, got "x""#,
            ),
            (
                "/scenario/sensor/velocity",
                json!(3),
                "scenario.sensor.velocity: expected a string (one of the allowed names), got 3",
            ),
        ];
        for (at, value, message) in cases {
            assert_eq!(error(at, value), message, "{at}");
        }
    }

    #[test]
    fn unknown_fields_and_names_list_the_allowed_ones() {
        assert_eq!(
            error("/scenario/bogus", json!(1)),
            "unknown field `scenario.bogus`: allowed one of: name, nominal, inertia_scale, friction_scale, \
             torque_gain, actuator_lag_s, unbalance_nm, initial_angle_offset_rad, initial_rate_offset_rad_s, \
             disturbance, sensor"
        );
        let e = error("/trajectory/bogus", json!(1));
        assert!(
            e.starts_with("unknown field `trajectory.bogus`: allowed one of: offset_rad, amplitude_rad"),
            "{e}"
        );
        let e = error("/trajectory/kind", json!("zigzag"));
        assert!(
            e.starts_with(
                r#"invalid `trajectory.kind` = "zigzag": allowed one of: multi_sine, smooth_steps"#
            ),
            "{e}"
        );
        assert_eq!(
            error("/scenario/sensor/velocity", json!("fast")),
            r#"invalid `scenario.sensor.velocity` = "fast": allowed one of: noisy, finite_difference"#
        );
        let mut doc: Value = serde_json::from_str(&edited("/dt_s", json!(1e-3))).unwrap();
        doc.as_object_mut().unwrap().remove("dt_s");
        let e = EnvConfig::from_json(&doc.to_string()).unwrap_err();
        assert_eq!(e.to_string(), "missing field `dt_s` (required: it has no default)");
        assert_eq!(
            EnvConfig::from_json("{").unwrap_err().to_string(),
            "config: invalid JSON: EOF while parsing an object at line 1 column 1"
        );
    }

    #[test]
    fn integer_fields_state_the_validated_range() {
        let horizon = format!("an integer in [1, {HORIZON_STEPS_MAX}]");
        assert_eq!(horizon, "an integer in [1, 100000000]");
        // Out of u32 (negative, huge) and inside u32 but outside the range read the same.
        for bad in [json!(-5), json!(5_000_000_000u64), json!(0), json!(HORIZON_STEPS_MAX + 1)] {
            assert_eq!(
                error("/horizon_steps", bad.clone()),
                format!("invalid `horizon_steps` = {bad}: allowed {horizon}")
            );
        }
        assert_eq!(
            error("/horizon_steps", json!(2.5)),
            format!("horizon_steps: expected {horizon}, got 2.5")
        );
        assert_eq!(
            error("/horizon_steps", json!(1e300)),
            format!("horizon_steps: expected {horizon}, got 1e300")
        );
        EnvConfig::from_json(&edited("/horizon_steps", json!(HORIZON_STEPS_MAX))).unwrap();
        assert_eq!(error("/substeps", json!(-1)), "invalid `substeps` = -1: allowed an integer in [1, 1000]");
        assert_eq!(
            error("/substeps", json!(1001)),
            "invalid `substeps` = 1001: allowed an integer in [1, 1000]"
        );
        // delay_steps: the type-level message and the validator's agree.
        let validator = error("/scenario/sensor/delay_steps", json!(2));
        assert_eq!(
            validator,
            format!("invalid `scenario.sensor.delay_steps` = 2: allowed {DELAY_STEPS_ALLOWED}")
        );
        assert_eq!(error("/scenario/sensor/delay_steps", json!(-1)), validator.replace("= 2", "= -1"));
    }

    #[test]
    fn huge_and_tiny_values_print_short() {
        assert_eq!(error("/dt_s", json!(1e300)), "invalid `dt_s` = 1e300: allowed finite, in [1e-6, 0.1] s");
        assert_eq!(
            error("/dt_s", json!(-1e-300)),
            "invalid `dt_s` = -1e-300: allowed finite, in [1e-6, 0.1] s"
        );
        assert_eq!(
            error("/scenario/inertia_scale/1", json!([1e300, 2.0])),
            "invalid `scenario.inertia_scale[1]` = [1e300, 2]: allowed [min, max] with 0.1 <= min <= max <= 10"
        );
        let e = EnvConfig::from_json(&edited("/dt_s", json!(1.0)).replace("\"dt_s\":1.0", "\"dt_s\":1e999"));
        let e = e.unwrap_err().to_string();
        assert!(
            e.starts_with(
                "dt_s: expected a finite number, |x| <= 1.7976931348623157e308, got a number out of range"
            ),
            "{e}"
        );
        assert!(e.len() < 200, "{e}");
    }
}
