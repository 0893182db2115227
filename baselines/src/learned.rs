//! [`LearnedPolicy`]: a validated policy file ([`policy::PolicyFile`]) made ready for the closed
//! loop — its residual controller resolved to a [`ControllerSpec`] and its observation scales
//! applied to a suite's configuration. The loop itself is [`crate::closed_loop::evaluate_policy`].

use std::sync::Arc;

use env_core::config::EnvConfig;
use env_core::error::ConfigError;
use policy::{ActionMode, PolicyError, PolicyFile};
use serde_json::Value;

use crate::spec::{ControllerSpec, PRESET_NAMES};

/// A learned policy the closed loop can run: the network, its decision hold and how its actions
/// become torque.
#[derive(Clone, Debug)]
pub struct LearnedPolicy {
    file: PolicyFile,
    residual: Option<ControllerSpec>,
}

impl LearnedPolicy {
    /// Resolves the residual controller of a validated file: a preset name or a controller
    /// description (errors name `env_options.residual_controller`).
    pub fn new(file: PolicyFile) -> Result<Self, PolicyError> {
        let residual = match (&file.env_options.action_mode, &file.env_options.residual_controller) {
            (ActionMode::Residual, Some(Value::String(name))) => {
                Some(ControllerSpec::preset(name).map_err(|_| PolicyError::BadValue {
                    key: "env_options.residual_controller".into(),
                    got: format!("{name:?}"),
                    expected: format!(
                        "a controller preset ({}) or description object",
                        PRESET_NAMES.join(", ")
                    ),
                })?)
            }
            (ActionMode::Residual, Some(obj @ Value::Object(_))) => {
                Some(ControllerSpec::from_json(&obj.to_string()).map_err(|e| PolicyError::BadValue {
                    key: "env_options.residual_controller".into(),
                    got: "a controller description".into(),
                    expected: format!("a valid one ({e})"),
                })?)
            }
            (ActionMode::Residual, _) => unreachable!("the format defaults the residual controller"),
            (ActionMode::Torque, _) => None,
        };
        Ok(Self { file, residual })
    }

    /// Reads, validates and resolves the policy file at `path`.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, PolicyError> {
        Self::new(PolicyFile::load(path)?)
    }

    /// The validated file.
    pub fn file(&self) -> &PolicyFile {
        &self.file
    }

    /// The residual mode's controller (`None` in torque mode).
    pub fn residual(&self) -> Option<&ControllerSpec> {
        self.residual.as_ref()
    }

    /// The action scale s of the residual mode (1 in torque mode).
    pub fn action_scale(&self) -> f64 {
        self.file.env_options.residual_scale
    }

    /// Control steps per decision.
    pub fn action_repeat(&self) -> u32 {
        self.file.action_repeat
    }

    /// `config` with the policy's observation scales applied (the suite defines everything else),
    /// validated.
    pub fn config_for(&self, config: &Arc<EnvConfig>) -> Result<Arc<EnvConfig>, ConfigError> {
        config.validate()?;
        if self.file.env_options.observation_scales.is_empty() {
            return Ok(Arc::clone(config));
        }
        let mut c = (**config).clone();
        c.observation = self.file.env_options.apply_observation_scales(&c.observation);
        c.validate()?;
        Ok(Arc::new(c))
    }
}
