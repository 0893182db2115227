//! Model-free PID on the tracking error, with anti-windup.
//!
//! ```text
//! τ = −Kp⊙e − z − Kd⊙ė,   z = Ki⊙∫e  (the integral state, N·m)
//! ```
//!
//! Anti-windup, against the nominal torque limit τ_max:
//! * `conditional` (default): axis i does not integrate in a step where its unsaturated command
//!   |τ_i| ≥ τ_max,i and integrating would push it further into saturation (ż_i·τ_i < 0);
//! * `back_calculation`: ż = Ki⊙e + k_b⊙(τ_u − sat(τ_u)), which bleeds the integral while the
//!   command is saturated;
//! * `none`: plain integration.
//!
//! The integral state is cleared at every reset.

use env_core::error::ConfigError;
use env_core::observation::DecodedObservation;
use env_core::params::PlantParams;
use env_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::decode::ObservationNeeds;
use crate::estimator::EstimatorSpec;
use crate::gains::{axes, check_axes, check_model, check_rate_filter_hz};

/// Anti-windup scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AntiWindup {
    /// Plain integration.
    None,
    /// Conditional integration (integrator clamping).
    #[default]
    Conditional,
    /// Back-calculation with gain `back_calculation_gain`.
    BackCalculation,
}

/// Gains of [`Pid`]. Arrays are per axis (α, β, γ); in JSON a single number sets all three.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain Kp, N·m/rad, in [0, 1e4].
    #[serde(deserialize_with = "axes")]
    pub kp: [f64; 3],
    /// Integral gain Ki, N·m/(rad·s), in [0, 1e6].
    #[serde(deserialize_with = "axes")]
    pub ki: [f64; 3],
    /// Derivative gain Kd, N·m·s/rad, in [0, 1e3].
    #[serde(deserialize_with = "axes")]
    pub kd: [f64; 3],
    /// Anti-windup scheme.
    pub anti_windup: AntiWindup,
    /// Back-calculation gain k_b, 1/s, in [0, 1e5] (used by `back_calculation`).
    #[serde(deserialize_with = "axes")]
    pub back_calculation_gain: [f64; 3],
    /// Cut-off of the low-pass filter on the measured rates ė, q̇, Hz, in [0, 1000] (0: off; see
    /// [`crate::filter`]).
    pub rate_filter_hz: f64,
    /// The state estimator in front of the law ([`crate::estimator`]; default `none`).
    pub estimator: EstimatorSpec,
}

impl Default for PidGains {
    /// The `pid` preset.
    fn default() -> Self {
        Self {
            kp: [10.0; 3],
            ki: [50.0; 3],
            kd: [0.4; 3],
            anti_windup: AntiWindup::Conditional,
            back_calculation_gain: [100.0; 3],
            rate_filter_hz: 0.0,
            estimator: EstimatorSpec::None,
        }
    }
}

impl PidGains {
    /// Checks every gain, naming the offending field (`kp[0]`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_axes("kp", &self.kp, 0.0, 1e4, false, "N·m/rad")?;
        check_rate_filter_hz(self.rate_filter_hz)?;
        check_axes("ki", &self.ki, 0.0, 1e6, false, "N·m/(rad·s)")?;
        check_axes("kd", &self.kd, 0.0, 1e3, false, "N·m·s/rad")?;
        check_axes("back_calculation_gain", &self.back_calculation_gain, 0.0, 1e5, false, "1/s")?;
        self.estimator.validate().map_err(|e| e.within("estimator"))
    }
}

/// The PID controller.
#[derive(Clone, Debug)]
pub struct Pid {
    gains: PidGains,
    torque_limit: [f64; 3],
    dt_s: f64,
    /// z = Ki·∫e, N·m.
    integral: Vec3,
}

impl Pid {
    /// A controller for control period `dt_s`; the anti-windup uses the nominal torque limit.
    pub fn new(gains: &PidGains, nominal: &PlantParams, dt_s: f64) -> Result<Self, ConfigError> {
        gains.validate()?;
        check_model(nominal, dt_s)?;
        Ok(Self {
            gains: gains.clone(),
            torque_limit: nominal.torque_limit_nm,
            dt_s,
            integral: Vec3::zeros(),
        })
    }

    /// The integral state z = Ki·∫e, N·m.
    pub fn integral_state(&self) -> Vec3 {
        self.integral
    }

    /// The gains.
    pub fn gains(&self) -> &PidGains {
        &self.gains
    }
}

impl Controller for Pid {
    /// PID reads the errors e and ė only.
    fn needs(&self) -> ObservationNeeds {
        ObservationNeeds::NO_ANGLES
    }

    fn reset(&mut self) {
        self.integral = Vec3::zeros();
    }

    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        let g = &self.gains;
        let mut tau = Vec3::zeros();
        for i in 0..3 {
            let (e, ed) = (obs.e[i], obs.ed[i]);
            let u = -g.kp[i] * e - self.integral[i] - g.kd[i] * ed;
            let limit = self.torque_limit[i];
            let rate = g.ki[i] * e;
            let dz = match g.anti_windup {
                AntiWindup::None => rate,
                // τ decreases when z grows: integrating pushes further iff −rate has the sign of u.
                AntiWindup::Conditional if u.abs() >= limit && rate * u < 0.0 => 0.0,
                AntiWindup::Conditional => rate,
                AntiWindup::BackCalculation => {
                    rate + g.back_calculation_gain[i] * (u - u.clamp(-limit, limit))
                }
            };
            if dz.is_finite() {
                self.integral[i] += dz * self.dt_s;
            }
            tau[i] = u;
        }
        tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(e: f64) -> DecodedObservation {
        DecodedObservation { e: Vec3::repeat(e), ..Default::default() }
    }

    fn pid(anti_windup: AntiWindup) -> Pid {
        Pid::new(&PidGains { anti_windup, ..PidGains::default() }, &PlantParams::NOMINAL, 1e-3).unwrap()
    }

    #[test]
    fn anti_windup_stops_integration_in_saturation() {
        let (mut plain, mut cond, mut back) =
            (pid(AntiWindup::None), pid(AntiWindup::Conditional), pid(AntiWindup::BackCalculation));
        // A large negative error saturates the command at +τ_max (Kp·1 rad = 10 N·m > 1.5 N·m).
        for _ in 0..2000 {
            for c in [&mut plain, &mut cond, &mut back] {
                c.act(&obs(-1.0));
            }
        }
        assert!((plain.integral_state().x + 100.0).abs() < 1e-6, "plain integrates Ki·e·t = −100 N·m");
        assert_eq!(cond.integral_state().x, 0.0, "conditional: no integration while pushing into saturation");
        // Back-calculation settles where Ki·e + kb·(u − τ_max) = 0: u = τ_max + 0.5 = 2 N·m, and
        // u = −Kp·e − z = 10 − z gives z = 8 N·m.
        let zb = back.integral_state().x;
        assert!((zb - 8.0).abs() < 1e-6, "back-calculation keeps z bounded: {zb}");
        // When the error reverses, the anti-windup controllers leave saturation at once.
        let tau_cond = cond.act(&obs(0.2)).x;
        let tau_plain = plain.act(&obs(0.2)).x;
        assert!(tau_cond < 0.0, "conditional responds to the new error: {tau_cond}");
        assert!(tau_plain > 1.5, "plain is wound up: {tau_plain}");
        // Integration resumes when it pulls out of saturation.
        let before = cond.integral_state().x;
        cond.act(&obs(0.01));
        assert!(cond.integral_state().x > before);
        cond.reset();
        assert_eq!(cond.integral_state(), Vec3::zeros());
    }

    #[test]
    fn validation_names_the_field() {
        let g = PidGains { kd: [0.1, 0.1, -1.0], ..PidGains::default() };
        assert_eq!(g.validate().unwrap_err().field, "kd[2]");
    }
}
