//! Validation errors shared by every configurable part of the simulator.

use std::fmt;

/// A configuration value outside its allowed range.
///
/// Every constructor that takes user input validates it and returns this error, naming the
/// offending field with its full path (e.g. `scenario.inertia_scale.max`), the value it got and
/// what is allowed, so that a Python user sees a precise `ValueError`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `trajectory.amplitude_rad[1]`.
    pub field: String,
    /// The rejected value, formatted for humans.
    pub value: String,
    /// The allowed range or set, e.g. `(0, 0.1] s` or `one of: nominal, uncertain`.
    pub allowed: String,
}

impl ConfigError {
    /// Builds an error for `field` with its offending `value` and the `allowed` range.
    pub fn new(field: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> Self {
        Self { field: field.into(), value: value.to_string(), allowed: allowed.into() }
    }

    /// Prefixes the field path, used when a nested validator reports to its parent.
    pub fn within(mut self, parent: &str) -> Self {
        self.field =
            if self.field.is_empty() { parent.to_string() } else { format!("{parent}.{}", self.field) };
        self
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid `{}` = {}: allowed {}", self.field, self.value, self.allowed)
    }
}

impl std::error::Error for ConfigError {}

/// Checks that `value` is finite and inside `[lo, hi]`.
pub fn check_range(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(field, value, format!("finite, in [{lo}, {hi}] {unit}").trim_end().to_string()))
    }
}

/// Checks that `value` is finite and strictly positive and at most `hi`.
pub fn check_positive(field: &str, value: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(field, value, format!("finite, in (0, {hi}] {unit}").trim_end().to_string()))
    }
}
