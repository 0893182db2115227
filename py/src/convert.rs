//! Rust values as Python objects: metrics and reward-term dicts, sampled parameters as JSON.

use env_core::metrics::EpisodeMetrics;
use env_core::reward::RewardTerms;
use env_core::scenario::SampledScenario;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Episode metrics as a dict in the order of `METRIC_NAMES` (`failed` a bool, `steps` an int,
/// the rest floats).
pub fn metrics_dict<'py>(py: Python<'py>, m: &EpisodeMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("rmse_deg", m.rmse_deg)?;
    d.set_item("max_err_deg", m.max_err_deg)?;
    d.set_item("iae", m.iae)?;
    d.set_item("chattering", m.chattering)?;
    d.set_item("hf_power", m.hf_power)?;
    d.set_item("energy_j", m.energy_j)?;
    d.set_item("saturation", m.saturation)?;
    d.set_item("failed", m.failed)?;
    d.set_item("steps", m.steps)?;
    Ok(d)
}

/// The reward-term names as interned Python strings, made once (the per-step dict then neither
/// allocates nor hashes its keys).
static TERM_KEYS: pyo3::sync::PyOnceLock<Vec<Py<pyo3::types::PyString>>> = pyo3::sync::PyOnceLock::new();

/// Reward terms as a dict in the order of `REWARD_TERM_NAMES`.
pub fn terms_dict<'py>(py: Python<'py>, t: &RewardTerms) -> PyResult<Bound<'py, PyDict>> {
    let keys = TERM_KEYS.get_or_init(py, || {
        RewardTerms::NAMES.iter().map(|name| pyo3::types::PyString::intern(py, name).unbind()).collect()
    });
    let d = PyDict::new(py);
    for (key, v) in keys.iter().zip(t.to_array()) {
        d.set_item(key.bind(py), v)?;
    }
    Ok(d)
}

/// The sampled true plant, disturbance and sensor parameters as JSON.
pub fn sampled_json(s: &SampledScenario) -> String {
    serde_json::to_string(s).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}
