//! Fuzz target: the controller-spec parser of the baselines (preset names, full JSON
//! descriptions and JSON gain overrides).
//!
//! The input is UTF-8 text `name\noverrides`: `name` goes to `ControllerSpec::preset`, the rest
//! to `with_overrides` on that preset (or on `aflsmc` when the name is unknown); the whole text
//! also goes to `ControllerSpec::from_json`. An accepted spec must build a controller for the
//! nominal model and act on a few observations. Any panic is a finding.
#![no_main]

use baselines::{Controller, ControllerSpec};
use env_core::observation::DecodedObservation;
use env_core::params::PlantParams;
use env_core::Vec3;
use libfuzzer_sys::fuzz_target;

fn exercise(spec: &ControllerSpec) {
    let Ok(mut controller) = spec.build(&PlantParams::NOMINAL, 1e-3) else { return };
    let mut obs = DecodedObservation::default();
    for k in 0..4 {
        obs.e = Vec3::new(0.1, -0.2, 0.05) * f64::from(k);
        obs.ed = Vec3::new(-1.0, 0.5, 2.0) * f64::from(k);
        let _ = controller.act(&obs);
    }
    controller.reset();
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(spec) = ControllerSpec::from_json(text) {
        exercise(&spec);
    }
    let (name, overrides) = text.split_once('\n').unwrap_or((text, "{}"));
    let base = ControllerSpec::preset(name).unwrap_or_else(|_| ControllerSpec::preset("aflsmc").unwrap());
    if let Ok(spec) = base.with_overrides(overrides) {
        exercise(&spec);
    }
});
