//! [`ControllerSpec`]: the serde-tagged description of a reference controller, its built-in
//! presets ([`PRESET_NAMES`]), JSON parsing and gain overrides, and the factory
//! [`ControllerSpec::build`] that turns it into an [`AnyController`].

use env_core::error::ConfigError;
use env_core::params::PlantParams;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::aflsmc::{Aflsmc, AflsmcGains};
use crate::any_controller::AnyController;
use crate::ctc::{Ctc, CtcGains};
use crate::model::NominalModel;
use crate::pid::{Pid, PidGains};
use crate::smc::{Smc, SmcGains, Switching};

/// Names of the built-in presets, in the order of [`ControllerSpec::preset_names`].
pub const PRESET_NAMES: [&str; 10] = [
    "smc",
    "smc_sat",
    "smc_tanh",
    "smc_integral",
    "aflsmc",
    "aflsmc_no_adaptation",
    "aflsmc_no_fuzzy_switching",
    "aflsmc_no_supervisor",
    "pid",
    "ctc",
];

/// Boundary layer φ of the `smc_sat`, `smc_tanh` and `smc_integral` presets, rad/s: the width at
/// which `smc_sat` spends the same chattering budget as `aflsmc` on `disturbed` (see
/// docs/controllers.md and the test
/// `aflsmc_beats_smc_with_boundary_layer_at_matched_chattering_on_disturbed`).
pub const SMC_SAT_PHI: f64 = 0.14;

/// A controller description: `{"kind": "smc", "lambda": [30, 30, 30], ...}`.
///
/// Unknown fields are rejected; missing fields take the kind's default (the `smc`, `aflsmc`,
/// `pid`, `ctc` presets); a per-axis array may be given as one number. Build the controller with
/// [`build`](Self::build), which validates every gain.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ControllerSpec {
    /// Sliding mode control ([`Smc`]).
    Smc(SmcGains),
    /// Adaptive fuzzy sliding mode control ([`Aflsmc`]).
    Aflsmc(AflsmcGains),
    /// PID ([`Pid`]).
    Pid(PidGains),
    /// Computed-torque control ([`Ctc`]).
    Ctc(CtcGains),
}

impl ControllerSpec {
    /// The preset `name`: one of [`PRESET_NAMES`] or a tuned preset `<base>@<scenario>`
    /// ([`crate::tuned`]: the built-in `base` with the shipped gain overrides).
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        match crate::tuned::tuned_entry(name) {
            Some(Ok((base, overrides))) => {
                Self::builtin_preset(base)?.with_override_map(overrides).map_err(|e| e.within(name))
            }
            Some(Err(e)) => Err(e.clone()),
            None => Self::builtin_preset(name),
        }
    }

    /// The built-in preset `name` of [`PRESET_NAMES`] (no tuned preset).
    pub fn builtin_preset(name: &str) -> Result<Self, ConfigError> {
        let smc = SmcGains::default();
        let bl = SmcGains { switching: Switching::Saturation, phi: [SMC_SAT_PHI; 3], ..smc.clone() };
        let afl = AflsmcGains::default();
        Ok(match name {
            "smc" => Self::Smc(smc),
            "smc_sat" => Self::Smc(bl),
            "smc_tanh" => Self::Smc(SmcGains { switching: Switching::Tanh, ..bl }),
            "smc_integral" => Self::Smc(SmcGains { integral: true, ..bl }),
            "aflsmc" => Self::Aflsmc(afl),
            "aflsmc_no_adaptation" => Self::Aflsmc(AflsmcGains { adaptation: false, ..afl }),
            "aflsmc_no_fuzzy_switching" => Self::Aflsmc(AflsmcGains { fuzzy_switching: false, ..afl }),
            "aflsmc_no_supervisor" => Self::Aflsmc(AflsmcGains { supervisor: false, ..afl }),
            "pid" => Self::Pid(PidGains::default()),
            "ctc" => Self::Ctc(CtcGains::default()),
            other => {
                let tuned = crate::tuned::tuned_preset_names();
                let tuned = if tuned.is_empty() { String::new() } else { format!(", {}", tuned.join(", ")) };
                return Err(ConfigError::new(
                    "controller",
                    format!("{other:?}"),
                    format!("one of: {}{tuned}", PRESET_NAMES.join(", ")),
                ));
            }
        })
    }

    /// Names of the built-in presets.
    pub fn preset_names() -> &'static [&'static str] {
        &PRESET_NAMES
    }

    /// Names of the built-in presets followed by the tuned ones (`<base>@<scenario>`).
    pub fn all_preset_names() -> Vec<&'static str> {
        PRESET_NAMES.iter().copied().chain(crate::tuned::tuned_preset_names()).collect()
    }

    /// The kind tag: `smc`, `aflsmc`, `pid` or `ctc`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Smc(_) => "smc",
            Self::Aflsmc(_) => "aflsmc",
            Self::Pid(_) => "pid",
            Self::Ctc(_) => "ctc",
        }
    }

    /// Checks every gain; the error names the field (`lambda[1]`, `theta_max`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            Self::Smc(g) => g.validate(),
            Self::Aflsmc(g) => g.validate(),
            Self::Pid(g) => g.validate(),
            Self::Ctc(g) => g.validate(),
        }
    }

    /// Builds a controller for control period `dt_s`, with the NOMINAL model only: the law,
    /// behind the rate filter when the gains' `rate_filter_hz` > 0, behind the estimator when one
    /// is set (errors of its parameters are named `estimator.<field>`).
    pub fn build(&self, nominal: &PlantParams, dt_s: f64) -> Result<AnyController, ConfigError> {
        let (law, rate_filter_hz, estimator) = match self {
            Self::Smc(g) => {
                (AnyController::from(Smc::new(g, nominal, dt_s)?), g.rate_filter_hz, &g.estimator)
            }
            Self::Aflsmc(g) => {
                (AnyController::from(Aflsmc::new(g, nominal, dt_s)?), g.rate_filter_hz, &g.estimator)
            }
            Self::Pid(g) => {
                (AnyController::from(Pid::new(g, nominal, dt_s)?), g.rate_filter_hz, &g.estimator)
            }
            Self::Ctc(g) => {
                (AnyController::from(Ctc::new(g, nominal, dt_s)?), g.rate_filter_hz, &g.estimator)
            }
        };
        let estimator =
            estimator.build(NominalModel::new(nominal), dt_s).map_err(|e| e.within("estimator"))?;
        Ok(law.with_rate_filter(rate_filter_hz, dt_s).with_estimator(estimator))
    }

    /// Parses and validates a full description (missing fields take the kind's defaults).
    pub fn from_json(json: &str) -> Result<Self, ConfigError> {
        let spec: Self = serde_json::from_str(json).map_err(|e| {
            ConfigError::new(
                "controller",
                e,
                "a controller description {\"kind\": \"smc\" | \"aflsmc\" | \"pid\" | \"ctc\", ...gains}",
            )
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// The description as JSON (every field written).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("ControllerSpec serializes")
    }

    /// This spec with the keys of the JSON object `json_object` replaced, then validated.
    ///
    /// Every key must be a field of this kind (an unknown key is an error naming it and listing
    /// the fields); `kind` may be given only with the same value. Per-axis fields accept one
    /// number or an array of three.
    pub fn with_overrides(&self, json_object: &str) -> Result<Self, ConfigError> {
        let overrides: Value = serde_json::from_str(json_object)
            .map_err(|e| ConfigError::new("overrides", e, "a JSON object of gain overrides"))?;
        let Value::Object(overrides) = overrides else {
            return Err(ConfigError::new("overrides", json_object, "a JSON object of gain overrides"));
        };
        self.with_override_map(&overrides)
    }

    /// [`with_overrides`](Self::with_overrides) from an already parsed JSON object.
    pub fn with_override_map(&self, overrides: &Map<String, Value>) -> Result<Self, ConfigError> {
        let Value::Object(base) = serde_json::to_value(self).expect("ControllerSpec serializes") else {
            unreachable!("a tagged enum serializes to an object")
        };
        let fields = || base.keys().filter(|k| *k != "kind").cloned().collect::<Vec<_>>().join(", ");
        let mut merged = base.clone();
        for (key, value) in overrides {
            if key == "kind" {
                if value.as_str() != Some(self.kind()) {
                    return Err(ConfigError::new(
                        "kind",
                        value,
                        format!(
                            "{:?} (overrides cannot change the kind; start from another preset)",
                            self.kind()
                        ),
                    ));
                }
                continue;
            }
            if !base.contains_key(key) {
                return Err(ConfigError::new(
                    key.as_str(),
                    "an unknown field",
                    format!("a field of `{}`: {}", self.kind(), fields()),
                ));
            }
            // Deserialize with this key alone overridden, so a type error names its field.
            let mut single = base.clone();
            single.insert(key.clone(), value.clone());
            serde_json::from_value::<Self>(Value::Object(single))
                .map_err(|e| ConfigError::new(key.as_str(), value, format!("a valid value ({e})")))?;
            merged.insert(key.clone(), value.clone());
        }
        let spec: Self = serde_json::from_value(Value::Object(merged))
            .map_err(|e| ConfigError::new("overrides", e, "a valid combination of gains"))?;
        spec.validate()?;
        Ok(spec)
    }
}

#[cfg(test)]
mod tests {
    use env_core::observation::DecodedObservation;

    use super::*;
    use crate::controller::Controller;

    #[test]
    fn presets_all_build_and_round_trip() {
        for name in ControllerSpec::preset_names() {
            let spec = ControllerSpec::preset(name).unwrap();
            spec.validate().unwrap();
            let mut c = spec.build(&PlantParams::NOMINAL, 1e-3).unwrap();
            let tau = c.act(&DecodedObservation::default());
            assert!(tau.iter().all(|t| t.is_finite()), "{name}");
            c.reset();
            let back = ControllerSpec::from_json(&spec.to_json()).unwrap();
            assert_eq!(back, spec, "{name}");
        }
        let err = ControllerSpec::preset("lqr").unwrap_err();
        assert!(err.allowed.contains("aflsmc_no_supervisor") && err.allowed.contains("ctc"), "{err}");
    }

    #[test]
    fn validation_errors_name_the_field() {
        let ControllerSpec::Smc(g) = ControllerSpec::preset("smc").unwrap() else { unreachable!() };
        let bad = ControllerSpec::Smc(SmcGains { lambda: [30.0, -1.0, 30.0], ..g });
        let e = bad.validate().unwrap_err();
        assert_eq!(e.field, "lambda[1]");
        assert!(e.allowed.contains("(0, 1000]"), "{e}");
        assert_eq!(bad.build(&PlantParams::NOMINAL, 1e-3).unwrap_err().field, "lambda[1]");
        let spec = ControllerSpec::preset("aflsmc").unwrap();
        assert_eq!(spec.with_overrides(r#"{"theta_max": 0}"#).unwrap_err().field, "theta_max");
        assert_eq!(spec.with_overrides(r#"{"gamma": [1, 2, -3]}"#).unwrap_err().field, "gamma[2]");
        assert_eq!(spec.with_overrides(r#"{"alpha_max": 0.4}"#).unwrap_err().field, "alpha_max");
        assert_eq!(spec.with_overrides(r#"{"basis_terms": 1}"#).unwrap_err().field, "basis_terms");
        let pid = ControllerSpec::preset("pid").unwrap();
        assert_eq!(pid.with_overrides(r#"{"kp": -1}"#).unwrap_err().field, "kp[0]");
        let ctc = ControllerSpec::preset("ctc").unwrap();
        assert_eq!(ctc.with_overrides(r#"{"zeta": [1, 0, 1]}"#).unwrap_err().field, "zeta[1]");
        assert_eq!(spec.build(&PlantParams::NOMINAL, 0.0).unwrap_err().field, "dt_s");
    }

    #[test]
    fn overrides_merge_and_reject_unknown_keys() {
        let spec = ControllerSpec::preset("smc").unwrap();
        let o = spec.with_overrides(r#"{"k": 0.5, "lambda": [10, 20, 30], "switching": "tanh"}"#).unwrap();
        let ControllerSpec::Smc(g) = &o else { unreachable!() };
        assert_eq!((g.k, g.lambda, g.switching), ([0.5; 3], [10.0, 20.0, 30.0], Switching::Tanh));
        let e = spec.with_overrides(r#"{"gamma": 3}"#).unwrap_err();
        assert_eq!(e.field, "gamma");
        assert!(e.allowed.contains("lambda") && e.allowed.contains("phi"), "{e}");
        assert_eq!(spec.with_overrides(r#"{"switching": "bang"}"#).unwrap_err().field, "switching");
        assert_eq!(spec.with_overrides(r#"{"kind": "pid"}"#).unwrap_err().field, "kind");
        assert!(spec.with_overrides(r#"{"kind": "smc"}"#).is_ok());
        assert_eq!(spec.with_overrides("[1]").unwrap_err().field, "overrides");
        // Full descriptions: unknown fields are rejected, missing ones defaulted.
        assert!(ControllerSpec::from_json(r#"{"kind": "ctc", "omega_n": 40, "wn": 1}"#).is_err());
        let ctc = ControllerSpec::from_json(r#"{"kind": "ctc", "omega_n": 40}"#).unwrap();
        assert_eq!(ctc, ControllerSpec::Ctc(CtcGains { omega_n: [40.0; 3], ..CtcGains::default() }));
    }
}
