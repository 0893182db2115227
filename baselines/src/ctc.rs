//! Computed-torque control on the nominal model, with the nominal friction and an optional
//! integral term:
//!
//! ```text
//! τ = Ĥ(q)(q̈_d − Kd⊙ė − Kp⊙e − Ki⊙z) + v̂(q, q̇) + f̂(q̇),   ż = e
//! Kp = ωn²,  Kd = 2ζωn
//! ```
//!
//! f̂(q̇) = b̂·q̇ + τ̂c·tanh(q̇/v_s) is the nominal friction (`friction: true`, the default), z the
//! integral of the error (`ki` > 0), reset per episode and frozen on an axis in a step where the
//! command is saturated and integrating would push it further (conditional anti-windup, as PID's).
//! With an exact model the error obeys ë + 2ζωn ė + ωn² e + Ki∫e = 0 on every axis, stable for
//! Ki < 2ζωn³ (Routh), which the validation enforces.

use env_core::error::ConfigError;
use env_core::observation::DecodedObservation;
use env_core::params::PlantParams;
use env_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::decode::ObservationNeeds;
use crate::estimator::EstimatorSpec;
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
    /// Integral gain Ki on ∫e, 1/s³, in [0, 2ζωn³) (0: no integral term).
    #[serde(deserialize_with = "axes")]
    pub ki: [f64; 3],
    /// Compensate the nominal friction b̂·q̇ + τ̂c·tanh(q̇/v_s) at the measured (or estimated) rate.
    pub friction: bool,
    /// Cut-off of the low-pass filter on the measured rates ė, q̇, Hz, in [0, 1000] (0: off; see
    /// [`crate::filter`]).
    pub rate_filter_hz: f64,
    /// The state estimator in front of the law ([`crate::estimator`]; default `none`).
    pub estimator: EstimatorSpec,
}

impl Default for CtcGains {
    /// The `ctc` preset: ωn = 50 rad/s (PID's bandwidth), ζ = 1, Ki = 50000 1/s³ (a fifth of the
    /// stability bound 2ζωn³), nominal friction on.
    fn default() -> Self {
        Self {
            omega_n: [50.0; 3],
            zeta: [1.0; 3],
            ki: [50_000.0; 3],
            friction: true,
            rate_filter_hz: 0.0,
            estimator: EstimatorSpec::None,
        }
    }
}

impl CtcGains {
    /// Checks every gain, naming the offending field (`omega_n[1]`, `ki[0]`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_axes("omega_n", &self.omega_n, 0.0, 1000.0, true, "rad/s")?;
        check_rate_filter_hz(self.rate_filter_hz)?;
        check_axes("zeta", &self.zeta, 0.0, 10.0, true, "")?;
        for i in 0..3 {
            let bound = 2.0 * self.zeta[i] * self.omega_n[i].powi(3);
            let ki = self.ki[i];
            if !(ki.is_finite() && ki >= 0.0 && ki < bound) {
                return Err(ConfigError::new(
                    format!("ki[{i}]"),
                    ki,
                    format!("finite, in [0, 2·zeta·omega_n³ = {bound}) 1/s³ (stable error dynamics)"),
                ));
            }
        }
        self.estimator.validate().map_err(|e| e.within("estimator"))
    }
}

/// The computed-torque controller.
#[derive(Clone, Debug)]
pub struct Ctc {
    gains: CtcGains,
    model: NominalModel,
    dt_s: f64,
    kp: Vec3,
    kd: Vec3,
    ki: Vec3,
    /// Some Ki > 0 (the integral is updated).
    integral_on: bool,
    /// ∫e dt, rad·s.
    integral: Vec3,
}

impl Ctc {
    /// A controller for control period `dt_s` with the nominal model of `nominal`.
    pub fn new(gains: &CtcGains, nominal: &PlantParams, dt_s: f64) -> Result<Self, ConfigError> {
        gains.validate()?;
        check_model(nominal, dt_s)?;
        let kp = Vec3::from_fn(|i, _| gains.omega_n[i] * gains.omega_n[i]);
        let kd = Vec3::from_fn(|i, _| 2.0 * gains.zeta[i] * gains.omega_n[i]);
        Ok(Self {
            gains: gains.clone(),
            model: NominalModel::new(nominal),
            dt_s,
            kp,
            kd,
            ki: Vec3::from(gains.ki),
            integral_on: gains.ki.iter().any(|&k| k > 0.0),
            integral: Vec3::zeros(),
        })
    }

    /// The gains.
    pub fn gains(&self) -> &CtcGains {
        &self.gains
    }

    /// The integral state ∫e, rad·s.
    pub fn integral_state(&self) -> Vec3 {
        self.integral
    }
}

impl Controller for Ctc {
    /// The nominal model reads the measured angles q; the reference enters through e, ė, q̈_d.
    fn needs(&self) -> ObservationNeeds {
        ObservationNeeds::NO_REFERENCE_ANGLES
    }

    fn reset(&mut self) {
        self.integral = Vec3::zeros();
    }

    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        let accel = self.commanded_acceleration(obs);
        let tau = self.model.inverse_dynamics(&obs.q, &obs.qd, &accel);
        self.finish_act(obs, tau)
    }
}

impl Ctc {
    /// The first half of [`Controller::act`]: the acceleration a = q̈_d − Kd⊙ė − Kp⊙e − Ki⊙z,
    /// rad/s², whose nominal inverse dynamics Ĥ(q)·a + v̂ [`finish_act`](Self::finish_act) takes
    /// (the closed loop evaluates it for a lane group at once).
    #[inline]
    pub fn commanded_acceleration(&self, obs: &DecodedObservation) -> Vec3 {
        obs.qdd_ref
            - self.kd.component_mul(&obs.ed)
            - self.kp.component_mul(&obs.e)
            - self.ki.component_mul(&self.integral)
    }

    /// The second half of [`Controller::act`]: τ from `tau` = Ĥ(q)·a + v̂(q, q̇) (N·m) at
    /// [`commanded_acceleration`](Self::commanded_acceleration) of the same `obs`: adds the
    /// nominal friction and advances the integral.
    #[inline]
    pub fn finish_act(&mut self, obs: &DecodedObservation, mut tau: Vec3) -> Vec3 {
        if self.gains.friction {
            tau += self.model.friction(&obs.qd);
        }
        if self.integral_on {
            for i in 0..3 {
                let limit = self.model.torque_limit_nm[i];
                // τ falls as z grows (Ĥ is positive definite, its diagonal dominates the axis):
                // integrating pushes further into saturation iff e has the sign of τ.
                let pushing = tau[i].abs() >= limit && obs.e[i] * tau[i] < 0.0;
                if !pushing && obs.e[i].is_finite() {
                    self.integral[i] += obs.e[i] * self.dt_s;
                }
            }
        }
        tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integral_bound_and_fields() {
        // The bound 2ζωn³ = 250000 1/s³ of the preset (ωn = 50, ζ = 1) is excluded.
        let g = CtcGains { ki: [0.0, 250_000.0, 0.0], ..CtcGains::default() };
        let e = g.validate().unwrap_err();
        assert_eq!(e.field, "ki[1]");
        assert!(e.allowed.contains("250000"), "{e}");
        assert!(CtcGains { ki: [249_999.0; 3], ..CtcGains::default() }.validate().is_ok());
        assert_eq!(CtcGains { ki: [-1.0; 3], ..CtcGains::default() }.validate().unwrap_err().field, "ki[0]");
    }

    /// In saturation the integral does not wind up; it integrates again once the command leaves it.
    #[test]
    fn conditional_anti_windup() {
        let mut c = Ctc::new(&CtcGains::default(), &PlantParams::NOMINAL, 1e-3).unwrap();
        let big = DecodedObservation { e: Vec3::repeat(-1.0), ..Default::default() };
        for _ in 0..1000 {
            let tau = c.act(&big);
            assert!(tau.x >= 1.5, "saturating: {tau}");
        }
        assert_eq!(c.integral_state(), Vec3::zeros());
        c.act(&DecodedObservation { e: Vec3::repeat(1e-3), ..Default::default() });
        assert!(c.integral_state().x > 0.0);
        c.reset();
        assert_eq!(c.integral_state(), Vec3::zeros());
    }
}
