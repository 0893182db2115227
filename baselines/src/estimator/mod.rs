//! State estimation: a stage between the decoded observation and the control law.
//!
//! Every controller spec has an `estimator` field ([`EstimatorSpec`]):
//!
//! * `none` (default): the law acts on the measured angles and rates as they come;
//! * `kalman` ([`kalman::KalmanObserver`]): a steady-state Kalman filter on the nominal
//!   rigid-body model with a disturbance state, driven by the command the actuator received;
//! * `levant` ([`levant::LevantDifferentiator`]): Levant's model-free robust differentiator of
//!   the measured angles.
//!
//! The estimator replaces q, q̇, e = wrap(q̂ − q_d) and ė = q̂̇ − q̇_d of the observation before the
//! law sees them ([`Estimated`]); the reference terms are passed through. It reads the measured
//! angles as y = wrap(q_d + e) (e is encoded ten times finer than q, so on perfect sensors the
//! estimate reproduces e exactly). The simpler first-order low-pass on the measured rates
//! (`rate_filter_hz`, [`crate::filter`]) stays available and, when both are set, filters the
//! estimator's output.
//!
//! In JSON the estimator is an object `{"kind": "kalman", ...parameters}` (missing parameters
//! take their defaults) or just its kind as a string (`"kalman"`).

pub mod kalman;
pub mod levant;

use env_core::error::ConfigError;
use env_core::observation::{angle_error, DecodedObservation};
use env_core::Vec3;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;

use crate::controller::Controller;
use crate::model::NominalModel;
use kalman::{KalmanObserver, KalmanSpec};
use levant::{LevantDifferentiator, LevantSpec};

/// Names of the estimator kinds, as JSON spells them.
pub const ESTIMATOR_KINDS: [&str; 3] = ["none", "kalman", "levant"];

/// Which estimator sits in front of a law, with its parameters.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Tagged {
    #[default]
    None,
    Kalman(KalmanSpec),
    Levant(LevantSpec),
}

/// Which estimator sits in front of a law, with its parameters (JSON: `{"kind": ..., ...}` or
/// the kind alone as a string).
#[derive(Clone, Debug, PartialEq, Default)]
pub enum EstimatorSpec {
    /// The measurements as they come.
    #[default]
    None,
    /// The Kalman filter on the nominal model.
    Kalman(KalmanSpec),
    /// Levant's differentiator.
    Levant(LevantSpec),
}

impl EstimatorSpec {
    /// The kind: `none`, `kalman` or `levant`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Kalman(_) => "kalman",
            Self::Levant(_) => "levant",
        }
    }

    /// Checks every parameter; the error names the field inside the estimator
    /// (`measurement_noise_rad`, …; prefix it with `estimator.` at the caller).
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            Self::None => Ok(()),
            Self::Kalman(k) => k.validate(),
            Self::Levant(l) => l.validate(),
        }
    }

    /// The runtime estimator for the nominal `model` at control period `dt_s` (None for `none`).
    pub fn build(&self, model: NominalModel, dt_s: f64) -> Result<Option<Estimator>, ConfigError> {
        Ok(match self {
            Self::None => None,
            Self::Kalman(k) => Some(Estimator::Kalman(KalmanObserver::new(k, model, dt_s)?)),
            Self::Levant(l) => Some(Estimator::Levant(LevantDifferentiator::new(l, dt_s)?)),
        })
    }

    fn to_tagged(&self) -> Tagged {
        match self {
            Self::None => Tagged::None,
            Self::Kalman(k) => Tagged::Kalman(k.clone()),
            Self::Levant(l) => Tagged::Levant(l.clone()),
        }
    }
}

impl Serialize for EstimatorSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_tagged().serialize(s)
    }
}

impl<'de> Deserialize<'de> for EstimatorSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let kinds = || ESTIMATOR_KINDS.join(", ");
        let value = match Value::deserialize(d)? {
            Value::String(kind) => serde_json::json!({ "kind": kind }),
            other => other,
        };
        let Value::Object(map) = &value else {
            return Err(D::Error::custom(format!(
                "an estimator is a kind ({}) or an object {{\"kind\": ..., ...parameters}}",
                kinds()
            )));
        };
        match map.get("kind") {
            Some(Value::String(k)) if ESTIMATOR_KINDS.contains(&k.as_str()) => {}
            Some(other) => {
                return Err(D::Error::custom(format!("unknown estimator kind {other}: one of {}", kinds())))
            }
            None => {
                return Err(D::Error::custom(format!("the estimator needs a \"kind\": one of {}", kinds())))
            }
        }
        let tagged: Tagged = serde_json::from_value(value).map_err(D::Error::custom)?;
        Ok(match tagged {
            Tagged::None => Self::None,
            Tagged::Kalman(k) => Self::Kalman(k),
            Tagged::Levant(l) => Self::Levant(l),
        })
    }
}

/// A runtime estimator.
#[derive(Clone, Debug)]
pub enum Estimator {
    /// Steady-state Kalman filter on the nominal model.
    Kalman(KalmanObserver),
    /// Levant's differentiator.
    Levant(LevantDifferentiator),
}

impl Estimator {
    /// Forgets the estimate.
    pub fn reset(&mut self) {
        match self {
            Self::Kalman(k) => k.reset(),
            Self::Levant(l) => l.reset(),
        }
    }

    /// The observation with q, q̇, e, ė replaced by their estimates.
    #[inline]
    pub fn estimate(&mut self, obs: &DecodedObservation) -> DecodedObservation {
        let y = obs.q_ref + obs.e;
        let y =
            Vec3::new(env_core::observation::wrap_angle(y.x), y.y, env_core::observation::wrap_angle(y.z));
        let (q, qd) = match self {
            Self::Kalman(k) => k.estimate(&y, &obs.qd),
            Self::Levant(l) => l.estimate(&y, &obs.qd),
        };
        DecodedObservation { e: angle_error(&q, &obs.q_ref), ed: qd - obs.qd_ref, q, qd, ..*obs }
    }

    /// Tells the estimator the torque command of this step, N·m.
    #[inline]
    pub fn update(&mut self, tau: &Vec3) {
        if let Self::Kalman(k) = self {
            k.update(tau);
        }
    }
}

/// A controller behind an estimator.
#[derive(Clone, Debug)]
pub struct Estimated<C> {
    inner: C,
    estimator: Estimator,
}

impl<C: Controller> Estimated<C> {
    /// `inner` acting on the estimates of `estimator`.
    pub fn new(inner: C, estimator: Estimator) -> Self {
        Self { inner, estimator }
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The estimator.
    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }
}

impl<C: Controller> Controller for Estimated<C> {
    fn reset(&mut self) {
        self.estimator.reset();
        self.inner.reset();
    }

    #[inline]
    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        let estimated = self.estimator.estimate(obs);
        let tau = self.inner.act(&estimated);
        self.estimator.update(&tau);
        tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_forms_and_errors() {
        let parse = |s: &str| serde_json::from_str::<EstimatorSpec>(s);
        assert_eq!(parse(r#""none""#).unwrap(), EstimatorSpec::None);
        assert_eq!(parse(r#""kalman""#).unwrap(), EstimatorSpec::Kalman(KalmanSpec::default()));
        let l = parse(r#"{"kind": "levant", "order": 1}"#).unwrap();
        assert_eq!(l, EstimatorSpec::Levant(LevantSpec { order: 1, ..LevantSpec::default() }));
        assert_eq!(parse(&serde_json::to_string(&l).unwrap()).unwrap(), l);
        let e = parse(r#""kalmann""#).unwrap_err().to_string();
        assert!(
            e.contains("unknown estimator kind \"kalmann\"") && e.contains("none, kalman, levant"),
            "{e}"
        );
        let e = parse(r#"{"order": 1}"#).unwrap_err().to_string();
        assert!(e.contains("needs a \"kind\""), "{e}");
        let e = parse(r#"{"kind": "levant", "gain": 1}"#).unwrap_err().to_string();
        assert!(e.contains("gain"), "{e}");
        assert!(parse("3").unwrap_err().to_string().contains("an estimator is a kind"));
    }
}
