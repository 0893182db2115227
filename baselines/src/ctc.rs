//! Computed-torque control on the nominal model:
//!
//! ```text
//! τ = Ĥ(q)(q̈_d − Kd⊙ė − Kp⊙e) + v̂(q, q̇),   Kp = ωn²,  Kd = 2ζωn
//! ```
//!
//! With an exact model the error obeys ë + 2ζωn ė + ωn² e = 0 on every axis.

use env_core::error::ConfigError;
use env_core::observation::DecodedObservation;
use env_core::params::PlantParams;
use env_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::gains::{axes, check_axes, check_model, check_rate_filter_hz};
use crate::model::NominalModel;

/// Gains of [`Ctc`]. Arrays are per axis (α, β, γ); in JSON a single number sets all three.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CtcGains {
    /// Natural frequency ωn of the error dynamics, rad/s, in (0, 1000].
    #[serde(deserialize_with = "axes")]
    pub omega_n: [f64; 3],
    /// Damping ratio ζ, in (0, 10].
    #[serde(deserialize_with = "axes")]
    pub zeta: [f64; 3],
    /// Cut-off of the low-pass filter on the measured rates ė, q̇, Hz, in [0, 1000] (0: off; see
    /// [`crate::filter`]).
    pub rate_filter_hz: f64,
}

impl Default for CtcGains {
    /// The `ctc` preset: ωn = 30 rad/s, ζ = 1.
    fn default() -> Self {
        Self { omega_n: [30.0; 3], zeta: [1.0; 3], rate_filter_hz: 0.0 }
    }
}

impl CtcGains {
    /// Checks every gain, naming the offending field (`omega_n[1]`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_axes("omega_n", &self.omega_n, 0.0, 1000.0, true, "rad/s")?;
        check_rate_filter_hz(self.rate_filter_hz)?;
        check_axes("zeta", &self.zeta, 0.0, 10.0, true, "")
    }
}

/// The computed-torque controller.
#[derive(Clone, Debug)]
pub struct Ctc {
    gains: CtcGains,
    model: NominalModel,
    kp: Vec3,
    kd: Vec3,
}

impl Ctc {
    /// A controller with the nominal model of `nominal` (`dt_s` is checked; the law is static).
    pub fn new(gains: &CtcGains, nominal: &PlantParams, dt_s: f64) -> Result<Self, ConfigError> {
        gains.validate()?;
        check_model(nominal, dt_s)?;
        let kp = Vec3::from_fn(|i, _| gains.omega_n[i] * gains.omega_n[i]);
        let kd = Vec3::from_fn(|i, _| 2.0 * gains.zeta[i] * gains.omega_n[i]);
        Ok(Self { gains: gains.clone(), model: NominalModel::new(nominal), kp, kd })
    }

    /// The gains.
    pub fn gains(&self) -> &CtcGains {
        &self.gains
    }
}

impl Controller for Ctc {
    fn reset(&mut self) {}

    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        let accel = obs.qdd_ref - self.kd.component_mul(&obs.ed) - self.kp.component_mul(&obs.e);
        self.model.inverse_dynamics(&obs.q, &obs.qd, &accel)
    }
}
