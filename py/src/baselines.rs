//! The reference controllers: `ControllerSpec`, `ControllerBatch` and closed-loop `evaluate` (the
//! residual action mode is `baselines::residual`, wrapped by `Env` and `BatchEnv`).

use std::sync::Arc;

use baselines::closed_loop::{evaluate as rust_evaluate, run_episode_trace, EpisodeResult, Trace};
use baselines::spec::ControllerSpec;
use baselines::ControllerBatch;
use env_core::config::EnvConfig;
use env_core::env::Termination;
use env_core::observation::OBS_DIM;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::arrays::{read_f64, Spec};
use crate::config::PyEnvConfig;
use crate::convert::metrics_dict;
use crate::errors::{batch_error, config_error, invalid_argument};

/// A reference-controller description (`{"kind": "smc", "lambda": [...], ...}`), validated.
///
/// Build it from a preset (`ControllerSpec.preset("aflsmc")`, see `CONTROLLER_PRESETS`) or JSON,
/// and change gains with `with_overrides('{"k": 0.5}')`; every error is a `ValueError` naming
/// the field and its allowed range. Pickles as its JSON.
#[pyclass(name = "ControllerSpec", module = "spherical_gym._native", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyControllerSpec {
    /// The description.
    pub inner: ControllerSpec,
}

#[pymethods]
impl PyControllerSpec {
    /// The built-in preset `name` (one of `CONTROLLER_PRESETS`).
    #[staticmethod]
    fn preset(name: &str) -> PyResult<Self> {
        ControllerSpec::preset(name).map(|inner| Self { inner }).map_err(config_error)
    }

    /// Parses and validates a full description (missing fields take the kind's defaults).
    #[staticmethod]
    fn from_json(json: &str) -> PyResult<Self> {
        ControllerSpec::from_json(json).map(|inner| Self { inner }).map_err(config_error)
    }

    /// Names of the built-in presets and of the tuned ones (`<base>@<scenario>`).
    #[staticmethod]
    fn names() -> Vec<&'static str> {
        ControllerSpec::all_preset_names()
    }

    /// This spec with the keys of the JSON object `json` replaced (unknown keys are errors).
    fn with_overrides(&self, json: &str) -> PyResult<Self> {
        self.inner.with_overrides(json).map(|inner| Self { inner }).map_err(config_error)
    }

    /// The description as JSON (every field written).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// The kind: `smc`, `aflsmc`, `pid` or `ctc`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind()
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let ctor = py.get_type::<PyControllerSpec>().getattr("from_json")?;
        Ok((ctor, PyTuple::new(py, [self.inner.to_json()])?))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyControllerSpec>().is_ok_and(|o| o.get().inner == self.inner)
    }

    fn __repr__(&self) -> String {
        format!("ControllerSpec({})", self.inner.to_json())
    }
}

/// Checks a `threads` argument against [`env_core::batch::MAX_THREADS`] (`ValueError` naming it).
fn check_threads(threads: usize) -> PyResult<()> {
    env_core::batch::check_threads(threads).map_err(batch_error)
}

/// Reads observations (N, 26) as float32 into `out` (float64 inputs are rounded to float32, which
/// is exact for observations an environment produced).
fn read_obs(obj: &Bound<'_, PyAny>, n: usize, out: &mut Vec<f32>, scratch: &mut Vec<f64>) -> PyResult<()> {
    read_f64(obj, &Spec { name: "observation", shape: &[Some(n), Some(OBS_DIM)], labels: &[] }, scratch)?;
    out.clear();
    out.extend(scratch.iter().map(|&v| v as f32));
    Ok(())
}

fn read_starts(obj: Option<&Bound<'_, PyAny>>, n: usize, out: &mut Vec<bool>) -> PyResult<bool> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(false);
    };
    let np = obj.py().import("numpy")?;
    let array = np.call_method1("asarray", (obj,))?;
    let kind = array.getattr("dtype")?.getattr("kind")?.extract::<String>()?;
    if !matches!(kind.as_str(), "b" | "i" | "u") {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "`episode_start` must be a bool array, got dtype kind {kind:?}"
        )));
    }
    let flat: Vec<bool> = array.call_method1("astype", ("bool",))?.call_method0("ravel")?.extract()?;
    let ndim: usize = array.getattr("ndim")?.extract()?;
    if flat.len() != n || ndim > 1 {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "`episode_start` must have shape ({n},), got {} elements",
            flat.len()
        )));
    }
    *out = flat;
    Ok(true)
}

/// N reference controllers of one spec for one configuration (nominal model, dt, observation
/// scales), acting on batches of observations; the GIL is released while they compute.
#[pyclass(name = "ControllerBatch", module = "spherical_gym._native")]
pub struct PyControllerBatch {
    batch: ControllerBatch,
    spec: PyControllerSpec,
    config: PyEnvConfig,
    threads: usize,
    obs: Vec<f32>,
    scratch: Vec<f64>,
    starts: Vec<bool>,
}

#[pymethods]
impl PyControllerBatch {
    /// `n` controllers of `spec` for `config` (its nominal model and control period).
    #[new]
    #[pyo3(signature = (spec, config, n = 1, threads = 1))]
    fn new(spec: PyControllerSpec, config: PyEnvConfig, n: usize, threads: usize) -> PyResult<Self> {
        if !(1..=1 << 20).contains(&n) {
            return Err(invalid_argument("n", n, "an integer in [1, 1048576]"));
        }
        check_threads(threads)?;
        let c = &*config.inner;
        let batch =
            ControllerBatch::new(&spec.inner, &c.scenario.nominal, c.dt_s, n).map_err(config_error)?;
        Ok(Self { batch, spec, config, threads, obs: Vec::new(), scratch: Vec::new(), starts: Vec::new() })
    }

    /// Number of controllers.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }

    /// The spec.
    #[getter]
    fn spec(&self) -> PyControllerSpec {
        self.spec.clone()
    }

    /// The configuration.
    #[getter]
    fn config(&self) -> PyEnvConfig {
        self.config.clone()
    }

    /// Nominal torque limit τ_max, N·m.
    #[getter]
    fn torque_limit_nm(&self) -> (f64, f64, f64) {
        let t = self.batch.torque_limit();
        (t[0], t[1], t[2])
    }

    /// Resets controller `index` (every controller when None).
    #[pyo3(signature = (index = None))]
    fn reset(&mut self, index: Option<usize>) -> PyResult<()> {
        match index {
            None => self.batch.reset_all(),
            Some(i) if i < self.batch.len() => self.batch.reset(i),
            Some(i) => {
                return Err(invalid_argument(
                    "index",
                    i,
                    &format!("an integer in [0, {}]", self.batch.len() - 1),
                ))
            }
        }
        Ok(())
    }

    /// Normalized actions a = clamp(τ/τ_max, −1, 1) (N, 3) float32 for observations (N, 26);
    /// controller i is reset first where `episode_start[i]`.
    #[pyo3(signature = (obs, episode_start = None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        episode_start: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.batch.len();
        read_obs(obs, n, &mut self.obs, &mut self.scratch)?;
        let has_starts = read_starts(episode_start, n, &mut self.starts)?;
        let mut out = vec![0f32; 3 * n];
        let (batch, o, s, threads) = (&mut self.batch, &self.obs, &self.starts, self.threads);
        let scales = self.config.inner.observation;
        py.detach(|| batch.act_normalized(o, &scales, has_starts.then_some(s.as_slice()), &mut out, threads))
            .map_err(batch_error)?;
        PyArray1::from_vec(py, out).reshape([n, 3])
    }

    /// Torque commands τ (N, 3) float64, N·m, before the action map (see `act`).
    #[pyo3(signature = (obs, episode_start = None))]
    fn act_torque<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        episode_start: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.batch.len();
        read_obs(obs, n, &mut self.obs, &mut self.scratch)?;
        let has_starts = read_starts(episode_start, n, &mut self.starts)?;
        let mut out = vec![0f64; 3 * n];
        let (batch, o, s, threads) = (&mut self.batch, &self.obs, &self.starts, self.threads);
        let scales = self.config.inner.observation;
        py.detach(|| batch.act(o, &scales, has_starts.then_some(s.as_slice()), &mut out, threads))
            .map_err(batch_error)?;
        PyArray1::from_vec(py, out).reshape([n, 3])
    }

    fn __repr__(&self) -> String {
        format!("ControllerBatch(kind={:?}, n={})", self.spec.inner.kind(), self.batch.len())
    }
}

/// One closed-loop result as `{"seed", "metrics", "termination"}`.
pub(crate) fn result_dict<'py>(py: Python<'py>, r: &EpisodeResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("seed", r.seed)?;
    d.set_item("metrics", metrics_dict(py, &r.metrics)?)?;
    d.set_item("termination", r.termination.map(|t: Termination| t.as_str()))?;
    Ok(d)
}

/// Closed-loop episodes of `spec` on `config`, one per seed, entirely in Rust (GIL released):
/// a list of dicts `{"seed", "metrics", "termination"}` in seed order. `threads`: 1 = calling
/// thread, 0 = every core, k = a pool of k threads; results do not depend on it.
#[pyfunction]
#[pyo3(signature = (config, spec, seeds, threads = 0))]
pub fn evaluate<'py>(
    py: Python<'py>,
    config: PyEnvConfig,
    spec: PyControllerSpec,
    seeds: Vec<u64>,
    threads: usize,
) -> PyResult<Bound<'py, PyList>> {
    check_threads(threads)?;
    let cfg: Arc<EnvConfig> = Arc::clone(&config.inner);
    let results = py.detach(|| rust_evaluate(&cfg, &spec.inner, &seeds, threads)).map_err(config_error)?;
    let items = results.iter().map(|r| result_dict(py, r)).collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, items)
}

/// One closed-loop episode with its per-step trace: `(result, trace)`, the trace a dict of
/// float64 arrays `t` (T,), `q`, `q_d`, `tau_cmd`, `tau` (T, 3).
#[pyfunction]
pub fn evaluate_trace<'py>(
    py: Python<'py>,
    config: PyEnvConfig,
    spec: PyControllerSpec,
    seed: u64,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let cfg: Arc<EnvConfig> = Arc::clone(&config.inner);
    let (result, trace) = py.detach(|| run_episode_trace(&cfg, &spec.inner, seed)).map_err(config_error)?;
    Ok((result_dict(py, &result)?, trace_dict(py, &trace)?))
}

/// A trace as a dict of float64 arrays `t` (T,), `q`, `q_d`, `tau_cmd`, `tau` (T, 3).
pub(crate) fn trace_dict<'py>(py: Python<'py>, trace: &Trace) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let rows = |v: &[[f64; 3]]| -> PyResult<Bound<'py, PyArray2<f64>>> {
        let flat: Vec<f64> = v.iter().flatten().copied().collect();
        PyArray1::from_vec(py, flat).reshape([v.len(), 3])
    };
    d.set_item("t", PyArray1::from_slice(py, &trace.t))?;
    d.set_item("q", rows(&trace.q)?)?;
    d.set_item("q_d", rows(&trace.q_d)?)?;
    d.set_item("tau_cmd", rows(&trace.tau_cmd)?)?;
    d.set_item("tau", rows(&trace.tau)?)?;
    Ok(d)
}
