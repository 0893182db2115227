//! PyO3 bindings of spherical-gym: the native module `spherical_gym._native`.
//!
//! A thin layer: argument conversion, error mapping and the GIL release, the logic living in
//! env-core and baselines. One module per concern: [`config`] (`EnvConfig`), [`env`] (`Env`, over
//! `baselines::residual::ResidualEnv`), [`batch`] (`BatchEnv`, over
//! `baselines::residual::ResidualBatch`), [`plant`] (dynamics functions and `env_core::simulate`),
//! [`baselines`] (reference controllers, closed-loop evaluation), [`policy`] (learned policies from
//! safetensors policy files, evaluated in the Rust closed loop), [`fuzzy`] (the Mamdani engine),
//! [`bench`] (`env_core::bench`), with the boundary checks in [`arrays`], the Rust → Python value
//! conversions in [`convert`], the error mapping in [`errors`] and the zero-fill of the info arrays
//! in [`fill`]. No Rust panic crosses into Python: every input is validated (shape, dtype,
//! finiteness, range) before it reaches env-core.

use pyo3::prelude::*;
use pyo3::types::PyTuple;

mod arrays;
mod baselines;
mod batch;
mod bench;
mod config;
mod convert;
mod env;
mod errors;
mod fill;
mod fuzzy;
mod plant;
mod policy;

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("PHYSICS_VERSION", env_core::PHYSICS_VERSION)?;
    m.add("OBS_DIM", env_core::observation::OBS_DIM)?;
    m.add("OBS_VERSION", env_core::observation::OBS_VERSION)?;
    m.add("OBS_NAMES", PyTuple::new(py, env_core::observation::OBS_NAMES)?)?;
    m.add("REWARD_TERM_NAMES", PyTuple::new(py, env_core::reward::RewardTerms::NAMES)?)?;
    m.add("METRIC_NAMES", PyTuple::new(py, env_core::metrics::EpisodeMetrics::NAMES)?)?;
    m.add("SCENARIO_PRESETS", PyTuple::new(py, env_core::scenario::SCENARIO_PRESETS)?)?;
    m.add("TRAJECTORY_PRESETS", PyTuple::new(py, env_core::trajectory::PRESET_NAMES)?)?;
    m.add("TERMINATION_NAMES", PyTuple::new(py, (0u8..4).map(env::termination_name))?)?;
    m.add("AUTORESET_MODES", PyTuple::new(py, ["next_step", "same_step", "disabled"])?)?;
    m.add("EpisodeOverError", py.get_type::<errors::EpisodeOverError>())?;

    m.add_class::<config::PyEnvConfig>()?;
    m.add_class::<env::PyEnv>()?;
    m.add_class::<batch::PyBatchEnv>()?;
    m.add_function(wrap_pyfunction!(config::trajectory_preset_json, m)?)?;
    m.add_function(wrap_pyfunction!(config::trajectory_limits_json, m)?)?;

    m.add("CONTROLLER_PRESETS", PyTuple::new(py, ::baselines::ControllerSpec::all_preset_names())?)?;
    m.add_class::<baselines::PyControllerSpec>()?;
    m.add_class::<baselines::PyControllerBatch>()?;
    m.add_function(wrap_pyfunction!(baselines::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(baselines::evaluate_trace, m)?)?;
    m.add_class::<fuzzy::PyMamdaniEngine>()?;
    m.add_class::<policy::PyPolicyFile>()?;
    m.add("POLICY_FORMAT", ::policy::FORMAT)?;
    m.add("POLICY_FORMAT_VERSION", ::policy::FORMAT_VERSION)?;

    m.add_function(wrap_pyfunction!(plant::mass_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(plant::coriolis_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(plant::centrifugal_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(plant::body_rate_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(plant::velocity_term, m)?)?;
    m.add_function(wrap_pyfunction!(plant::forward_dynamics, m)?)?;
    m.add_function(wrap_pyfunction!(plant::kinetic_energy, m)?)?;
    m.add_function(wrap_pyfunction!(plant::unbalance_potential, m)?)?;
    m.add_function(wrap_pyfunction!(plant::simulate, m)?)?;
    bench::register(m)?;
    Ok(())
}
