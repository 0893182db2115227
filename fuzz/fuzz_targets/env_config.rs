//! Fuzz target: the environment-configuration parser and validator.
//!
//! The input is UTF-8 text used two ways: as a whole document for `EnvConfig::from_json`, and,
//! when it is a JSON object, as a patch `{"<JSON pointer>": value, ...}` applied to a preset's
//! document (the first key may instead be `"preset"` naming the scenario), so that most of the
//! document stays valid and the validators see the odd values. An accepted configuration must
//! also build an environment and step it. Any panic is a finding.
#![no_main]

use std::sync::Arc;

use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::scenario::SCENARIO_PRESETS;
use env_core::Vec3;
use libfuzzer_sys::fuzz_target;
use serde_json::Value;

/// Builds an environment of an accepted configuration and steps it a few times at full torque.
fn exercise(config: EnvConfig) {
    let steps = config.horizon_steps.min(8);
    let mut env = Env::new(Arc::new(config), 0);
    for k in 0..steps {
        let a = if k % 2 == 0 { 1.0 } else { -1.0 };
        env.step(&Vec3::new(a, -a, 0.5), &Vec3::zeros()).expect("the episode is running");
        if env.is_done() {
            break;
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(config) = EnvConfig::from_json(text) {
        exercise(config);
    }
    let Ok(Value::Object(patch)) = serde_json::from_str::<Value>(text) else { return };
    let preset = patch.get("preset").and_then(Value::as_str).unwrap_or("uncertain");
    let preset = if SCENARIO_PRESETS.contains(&preset) { preset } else { "uncertain" };
    let mut doc: Value = serde_json::from_str(&EnvConfig::preset(preset).unwrap().to_json()).unwrap();
    for (pointer, value) in &patch {
        if let Some(node) = doc.pointer_mut(pointer) {
            *node = value.clone();
        }
    }
    if let Ok(config) = EnvConfig::from_json(&doc.to_string()) {
        exercise(config);
    }
});
