//! The environment configuration: one serde document, validated field by field at construction.

use serde::{Deserialize, Serialize};

use crate::error::{check_positive, check_range, ConfigError};
use crate::metrics::MetricsConfig;
use crate::observation::{bounds, ObservationScales, OBS_DIM};
use crate::reward::RewardWeights;
use crate::scenario::ScenarioSpec;
use crate::trajectory::{TrajectoryLimits, TrajectorySpec};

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
    /// RK4 steps per control period.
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
    pub fn from_json(json: &str) -> Result<EnvConfig, ConfigError> {
        let config: EnvConfig = serde_json::from_str(json)
            .map_err(|e| ConfigError::new("config", e, "a valid EnvConfig JSON document"))?;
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
        check_positive("dt_s", self.dt_s, 0.1, "s")?;
        if !(1..=1000).contains(&self.substeps) {
            return Err(ConfigError::new("substeps", self.substeps, "an integer in [1, 1000]"));
        }
        if !(1..=100_000_000).contains(&self.horizon_steps) {
            return Err(ConfigError::new(
                "horizon_steps",
                self.horizon_steps,
                "an integer in [1, 100000000]",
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
