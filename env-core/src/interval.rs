//! Closed intervals of randomized parameters, serialized as `[min, max]`.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// A closed interval `[min, max]` from which a parameter is drawn uniformly at reset.
///
/// A degenerate interval (`min == max`) fixes the parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval(pub f64, pub f64);

impl Interval {
    /// The interval `[v, v]`.
    pub const fn fixed(v: f64) -> Self {
        Self(v, v)
    }

    /// Lower end.
    pub fn min(&self) -> f64 {
        self.0
    }

    /// Upper end.
    pub fn max(&self) -> f64 {
        self.1
    }

    /// Draws uniformly from the interval. Always consumes exactly one draw from `rng`, so that a
    /// scenario's random stream does not shift when one range is degenerate.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let u: f64 = rng.random();
        self.0 + (self.1 - self.0) * u
    }

    /// Checks `lo <= min <= max <= hi`, both finite.
    pub fn validate(&self, field: &str, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
        let ok = self.0.is_finite() && self.1.is_finite() && lo <= self.0 && self.0 <= self.1 && self.1 <= hi;
        if ok {
            Ok(())
        } else {
            Err(ConfigError::new(
                field,
                format!("[{}, {}]", self.0, self.1),
                format!("[min, max] with {lo} <= min <= max <= {hi} {unit}").trim_end().to_string(),
            ))
        }
    }
}
