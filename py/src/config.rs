//! `EnvConfig`: the validated environment configuration, built from a preset or JSON.

use std::sync::Arc;

use env_core::config::EnvConfig;
use env_core::observation::{decode, ObservationScales, OBS_DIM};
use env_core::trajectory::{TrajectoryLimits, TrajectorySpec};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::arrays::{read_f64, Spec};
use crate::errors::{config_error, invalid_argument};

/// A validated environment configuration (scenario, trajectory, timing, guards, observation
/// scales, reward weights, metric constants).
///
/// Immutable; build it with `EnvConfig.preset(name)`, `EnvConfig.from_json(text)` or
/// `EnvConfig(name)`. Every invalid value raises `ValueError` naming the field by its dotted
/// path and the allowed range. Pickles as its JSON.
#[pyclass(name = "EnvConfig", module = "spherical_gym._native", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyEnvConfig {
    /// The configuration, shared with the environments built from it.
    pub inner: Arc<EnvConfig>,
}

impl PyEnvConfig {
    /// Wraps a validated configuration.
    pub fn wrap(config: EnvConfig) -> Self {
        Self { inner: Arc::new(config) }
    }

    /// Observation bounds of this configuration ([`EnvConfig::observation_bounds`]).
    pub fn obs_bounds(&self) -> ([f32; OBS_DIM], [f32; OBS_DIM]) {
        self.inner.observation_bounds()
    }
}

#[pymethods]
impl PyEnvConfig {
    /// The configuration of scenario preset `name` (one of `SCENARIO_PRESETS`).
    #[new]
    #[pyo3(signature = (name = "uncertain"))]
    fn new(name: &str) -> PyResult<Self> {
        Self::preset(name)
    }

    /// The configuration of scenario preset `name` (one of `SCENARIO_PRESETS`).
    #[staticmethod]
    fn preset(name: &str) -> PyResult<Self> {
        EnvConfig::preset(name).map(Self::wrap).map_err(config_error)
    }

    /// Parses and validates a JSON document (unknown or missing fields are errors).
    #[staticmethod]
    fn from_json(json: &str) -> PyResult<Self> {
        EnvConfig::from_json(json).map(Self::wrap).map_err(config_error)
    }

    /// The configuration as pretty JSON (round-trips through `from_json`).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Control period, s.
    #[getter]
    fn dt_s(&self) -> f64 {
        self.inner.dt_s
    }

    /// RK4 substeps per control period.
    #[getter]
    fn substeps(&self) -> u32 {
        self.inner.substeps
    }

    /// Episode length in control steps.
    #[getter]
    fn horizon_steps(&self) -> u32 {
        self.inner.horizon_steps
    }

    /// Episode length, s.
    #[getter]
    fn horizon_s(&self) -> f64 {
        self.inner.horizon_s()
    }

    /// Scenario name (preset name or user label).
    #[getter]
    fn scenario(&self) -> String {
        self.inner.scenario.name.clone()
    }

    /// Trajectory generator kind (`multi_sine`, `smooth_steps`, ...).
    #[getter]
    fn trajectory(&self) -> &'static str {
        self.inner.trajectory.name()
    }

    /// Workspace limit on |β|, rad.
    #[getter]
    fn workspace_beta_rad(&self) -> f64 {
        self.inner.workspace_beta_rad
    }

    /// Rate guard on every |q̇ᵢ|, rad/s.
    #[getter]
    fn max_rate_rad_s(&self) -> f64 {
        self.inner.max_rate_rad_s
    }

    /// Per-axis torque limit τ_max of the nominal actuator, N·m (the action scale).
    #[getter]
    fn torque_limit_nm(&self) -> (f64, f64, f64) {
        let t = self.inner.scenario.nominal.torque_limit_nm;
        (t[0], t[1], t[2])
    }

    /// Lower and upper observation bounds, two float32 arrays of shape (26,).
    fn observation_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let (low, high) = self.obs_bounds();
        (PyArray1::from_slice(py, &low), PyArray1::from_slice(py, &high))
    }

    /// Physical content of observations `obs` ((26,) or (N, 26)) under this configuration's
    /// scales: a dict of float64 arrays `e`, `ed`, `q`, `qd`, `q_ref`, `qd_ref`, `qdd_ref`,
    /// `prev_action`, each (3,) or (N, 3).
    fn decode_observation<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        decode_rows(py, obs, &self.inner.observation)
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let ctor = py.get_type::<PyEnvConfig>().getattr("from_json")?;
        Ok((ctor, PyTuple::new(py, [self.inner.to_json()])?))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyEnvConfig>().is_ok_and(|o| *o.get().inner == *self.inner)
    }

    fn __hash__(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.inner.to_json().hash(&mut h);
        h.finish()
    }

    fn __repr__(&self) -> String {
        let c = &*self.inner;
        format!(
            "EnvConfig(scenario={:?}, trajectory={:?}, dt_s={}, substeps={}, horizon_steps={})",
            c.scenario.name,
            c.trajectory.name(),
            c.dt_s,
            c.substeps,
            c.horizon_steps
        )
    }
}

/// Decodes one or many observations into a dict of float64 arrays.
fn decode_rows<'py>(
    py: Python<'py>,
    obs: &Bound<'py, PyAny>,
    scales: &ObservationScales,
) -> PyResult<Bound<'py, PyDict>> {
    let mut buf = Vec::new();
    let batched =
        obs.cast::<numpy::PyUntypedArray>().is_ok_and(|a| numpy::PyUntypedArrayMethods::ndim(a) == 2);
    let shape = if batched {
        read_f64(obs, &Spec { name: "obs", shape: &[None, Some(OBS_DIM)], labels: &["N", "26"] }, &mut buf)?
    } else {
        read_f64(obs, &Spec { name: "obs", shape: &[Some(OBS_DIM)], labels: &[] }, &mut buf)?
    };
    let n = if batched { shape[0] } else { 1 };
    let names = ["e", "ed", "q", "qd", "q_ref", "qd_ref", "qdd_ref", "prev_action"];
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(3 * n); names.len()];
    let mut row32 = [0f32; OBS_DIM];
    for row in buf.chunks_exact(OBS_DIM) {
        for (d, s) in row32.iter_mut().zip(row) {
            *d = *s as f32;
        }
        let d = decode(&row32, scales);
        for (col, v) in
            cols.iter_mut().zip([d.e, d.ed, d.q, d.qd, d.q_ref, d.qd_ref, d.qdd_ref, d.prev_action])
        {
            col.extend_from_slice(v.as_slice());
        }
    }
    let out = PyDict::new(py);
    for (name, col) in names.iter().zip(cols) {
        if batched {
            out.set_item(name, PyArray1::from_vec(py, col).reshape([n, 3])?)?;
        } else {
            out.set_item(name, PyArray1::from_vec(py, col))?;
        }
    }
    Ok(out)
}

/// JSON of trajectory preset `name` (one of `TRAJECTORY_PRESETS`).
#[pyfunction]
pub fn trajectory_preset_json(name: &str) -> PyResult<String> {
    let spec = TrajectorySpec::preset(name).map_err(config_error)?;
    serde_json::to_string(&spec).map_err(|e| invalid_argument("trajectory", e, "a serializable trajectory"))
}

/// JSON of the trajectory limits `name`: `default` or `stress`.
#[pyfunction]
pub fn trajectory_limits_json(name: &str) -> PyResult<String> {
    let limits = match name {
        "default" => TrajectoryLimits::default(),
        "stress" => TrajectoryLimits::stress(),
        other => {
            return Err(invalid_argument(
                "trajectory_limits",
                format!("{other:?}"),
                "one of: default, stress",
            ))
        }
    };
    serde_json::to_string(&limits)
        .map_err(|e| invalid_argument("trajectory_limits", e, "serializable limits"))
}

/// A (rows, 3) float64 array from 3-vectors.
pub fn vec3_rows<'py>(py: Python<'py>, rows: &[env_core::Vec3]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = rows.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
    PyArray1::from_vec(py, flat).reshape([rows.len(), 3])
}
