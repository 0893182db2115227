//! Per-scenario presets tuned with `spherical-gym tune` on the validation splits, shipped in
//! `baselines/presets/tuned.json` (data only: [`crate::spec::ControllerSpec::preset`] builds them).
//!
//! A tuned preset is named `<base>@<scenario>` (e.g. `aflsmc@noisy`): the built-in preset `base`
//! with the gain `overrides` the tuner found on `validation-<scenario>-v2`. Each entry of the file
//! is the tuner's output document: besides `base` and `overrides` it records the suite, the
//! validation score and metrics, the trial count and the exact command that produced it, so every
//! shipped number can be reproduced; the leaderboard suites are never tuned on.

use std::sync::OnceLock;

use env_core::error::ConfigError;
use serde::Deserialize;
use serde_json::{Map, Value};

/// The shipped file.
const TUNED_JSON: &str = include_str!("../presets/tuned.json");

/// One entry of the file (its other keys are provenance, not read here).
#[derive(Deserialize)]
struct Entry {
    /// The built-in preset the tuning started from.
    base: String,
    /// The gains found, merged into the base preset.
    overrides: Map<String, Value>,
}

/// A parsed entry: name, base preset, overrides.
type Parsed = (String, String, Map<String, Value>);

/// What [`tuned_entry`] finds: the base preset and the overrides, or the file's error.
pub type TunedEntry = Result<(&'static str, &'static Map<String, Value>), &'static ConfigError>;

/// The parsed presets, in file order (the file is a JSON object keyed by preset name).
fn tuned() -> &'static Result<Vec<Parsed>, ConfigError> {
    static TUNED: OnceLock<Result<Vec<Parsed>, ConfigError>> = OnceLock::new();
    TUNED.get_or_init(|| parse(TUNED_JSON))
}

/// Parses a tuned-presets document `{"<base>@<scenario>": {"base": ..., "overrides": {...}, ...}}`.
fn parse(json: &str) -> Result<Vec<Parsed>, ConfigError> {
    let entries: Map<String, Value> = serde_json::from_str(json)
        .map_err(|e| ConfigError::new("tuned presets", e, "a JSON object of tuned presets"))?;
    entries
        .into_iter()
        .map(|(name, value)| {
            if !name.contains('@') {
                return Err(ConfigError::new(name.as_str(), "a name without '@'", "<base>@<scenario>"));
            }
            let entry: Entry = serde_json::from_value(value).map_err(|e| {
                ConfigError::new(name.as_str(), e, "an entry {\"base\": preset, \"overrides\": {...}, ...}")
            })?;
            Ok((name, entry.base, entry.overrides))
        })
        .collect()
}

/// Names of the shipped tuned presets (empty if the shipped file were invalid, which a test
/// rules out).
pub fn tuned_preset_names() -> Vec<&'static str> {
    match tuned() {
        Ok(v) => v.iter().map(|(n, _, _)| n.as_str()).collect(),
        Err(_) => Vec::new(),
    }
}

/// The base preset and overrides of the tuned preset `name`; None if there is no such preset
/// (an invalid shipped file is an error for every name with an '@').
pub fn tuned_entry(name: &str) -> Option<TunedEntry> {
    match tuned() {
        Ok(v) => v.iter().find(|(n, _, _)| n == name).map(|(_, b, o)| Ok((b.as_str(), o))),
        Err(e) => name.contains('@').then_some(Err(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::ControllerSpec;
    use env_core::params::PlantParams;

    #[test]
    fn the_shipped_file_parses_and_every_preset_builds() {
        let presets = tuned().as_ref().expect("baselines/presets/tuned.json is valid");
        assert!(presets.len() >= 2, "{} tuned presets", presets.len());
        for (name, base, _) in presets {
            let spec = ControllerSpec::preset(name).unwrap();
            assert_eq!(spec.kind(), ControllerSpec::builtin_preset(base).unwrap().kind(), "{name}");
            spec.build(&PlantParams::NOMINAL, 1e-3).unwrap();
        }
        assert!(ControllerSpec::all_preset_names().contains(&"aflsmc@noisy"));
        let e = ControllerSpec::preset("aflsmc@calm").unwrap_err();
        assert!(e.allowed.contains("aflsmc@noisy"), "{e}");
    }

    #[test]
    fn bad_entries_name_the_preset() {
        let e = parse(r#"{"x@y": {"overrides": {}}}"#).unwrap_err();
        assert_eq!(e.field, "x@y");
        assert_eq!(parse(r#"{"xy": {"base": "smc", "overrides": {}}}"#).unwrap_err().field, "xy");
        assert_eq!(parse("[]").unwrap_err().field, "tuned presets");
        assert_eq!(parse(r#"{"x@y": {"base": "smc", "overrides": {"k": 1}}}"#).unwrap().len(), 1);
    }
}
