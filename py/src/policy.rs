//! Learned policies: `PolicyFile` (a safetensors policy file, validated by the `policy` crate) with
//! batched `predict` and closed-loop `evaluate` / `evaluate_trace` in Rust. Conversion and error
//! mapping only: every `PolicyError` is a `ValueError` naming the file and the key or tensor
//! (`OSError` when the file cannot be read).

use std::path::PathBuf;
use std::sync::Arc;

use baselines::closed_loop::{evaluate_policy, run_policy_trace};
use baselines::LearnedPolicy;
use env_core::config::EnvConfig;
use env_core::observation::OBS_DIM;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use policy::{Kernel, Layer, PolicyError};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::arrays::{read_f64, Spec};
use crate::baselines::{result_dict, trace_dict};
use crate::config::PyEnvConfig;
use crate::errors::{batch_error, config_error, invalid_argument};

fn policy_error(source: &str, e: PolicyError) -> PyErr {
    match e {
        PolicyError::Io { .. } => PyOSError::new_err(e.to_string()),
        e => PyValueError::new_err(format!("{source}: {e}")),
    }
}

/// A learned policy read from a safetensors policy file (`spherical-gym export` writes them),
/// every metadata key and tensor validated; loading runs no code from the file.
#[pyclass(name = "PolicyFile", module = "spherical_gym._native", frozen)]
pub struct PyPolicyFile {
    inner: Arc<LearnedPolicy>,
}

#[pymethods]
impl PyPolicyFile {
    /// Reads and validates the policy file at `path` (`ValueError` naming the key or tensor).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let shown = format!("{:?}", path.display().to_string());
        let policy = py.detach(|| LearnedPolicy::load(&path)).map_err(|e| policy_error(&shown, e))?;
        Ok(Self { inner: Arc::new(policy) })
    }

    /// Validates the bytes of a policy file (`ValueError` naming the key or tensor, prefixed
    /// with `source`, what the bytes are: e.g. the file they were read from).
    #[staticmethod]
    #[pyo3(signature = (data, source = "policy file"))]
    fn from_bytes(py: Python<'_>, data: &[u8], source: &str) -> PyResult<Self> {
        let policy = py
            .detach(|| policy::PolicyFile::from_bytes(data).and_then(LearnedPolicy::new))
            .map_err(|e| policy_error(source, e))?;
        Ok(Self { inner: Arc::new(policy) })
    }

    /// Control steps per decision.
    #[getter]
    fn action_repeat(&self) -> u32 {
        self.inner.action_repeat()
    }

    /// The environment options as stored (JSON text of an object).
    #[getter]
    fn env_options_json(&self) -> String {
        serde_json::Value::Object(self.inner.file().env_options.raw.clone()).to_string()
    }

    /// The metadata, key → string.
    #[getter]
    fn metadata(&self) -> std::collections::BTreeMap<String, String> {
        self.inner.file().metadata.clone()
    }

    /// The network, one string per layer (`linear 26x128`, `tanh`, ...), then the output map.
    #[getter]
    fn architecture(&self) -> Vec<String> {
        let mlp = &self.inner.file().mlp;
        let mut out: Vec<String> = mlp
            .layers()
            .iter()
            .map(|l| match l {
                Layer::Linear(l) => format!("linear {}x{}", l.n_in, l.n_out),
                Layer::Activation(a) => format!("{a:?}").to_lowercase(),
            })
            .collect();
        out.push(mlp.output().name().to_string());
        out
    }

    /// Deterministic actions (N, 3) float32 for observations (N, 26), no decision hold:
    /// normalize, layers, output map. `kernel`: "auto" (by batch size), "dot" or "gemm".
    #[pyo3(signature = (obs, kernel = "auto"))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        kernel: &str,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let kernel = match kernel {
            "auto" => Kernel::Auto,
            "dot" => Kernel::Dot,
            "gemm" => Kernel::Gemm,
            other => {
                return Err(invalid_argument("kernel", format!("{other:?}"), "\"auto\", \"dot\" or \"gemm\""))
            }
        };
        let mut values = Vec::new();
        let shape =
            read_f64(obs, &Spec { name: "obs", shape: &[None, Some(OBS_DIM)], labels: &[] }, &mut values)?;
        let rows = shape[0];
        let obs: Vec<f32> = values.iter().map(|&v| v as f32).collect();
        let mlp = &self.inner.file().mlp;
        let mut out = vec![0f32; rows * 3];
        py.detach(|| mlp.act_with(kernel, &obs, &mut out, &mut mlp.scratch(rows)))
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        PyArray1::from_vec(py, out).reshape([rows, 3])
    }

    /// Closed-loop episodes on `config` (a suite configuration; the policy's observation scales
    /// replace its own), one per seed, entirely in Rust (GIL released): dicts `{"seed", "metrics",
    /// "termination"}` in seed order. `threads`: 1 = calling thread, 0 = every core, k = a pool
    /// of k threads; results do not depend on it.
    #[pyo3(signature = (config, seeds, threads = 0))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        config: PyEnvConfig,
        seeds: Vec<u64>,
        threads: usize,
    ) -> PyResult<Bound<'py, PyList>> {
        env_core::batch::check_threads(threads).map_err(batch_error)?;
        let cfg: Arc<EnvConfig> = Arc::clone(&config.inner);
        let policy = Arc::clone(&self.inner);
        let results = py.detach(|| evaluate_policy(&cfg, &policy, &seeds, threads)).map_err(config_error)?;
        let items = results.iter().map(|r| result_dict(py, r)).collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    /// One closed-loop episode with its trace: `(result, trace)` as `baselines.evaluate_trace`
    /// gives them (`tau_cmd` is the policy's own torque s·a·τ_max).
    fn evaluate_trace<'py>(
        &self,
        py: Python<'py>,
        config: PyEnvConfig,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let cfg: Arc<EnvConfig> = Arc::clone(&config.inner);
        let policy = Arc::clone(&self.inner);
        let (result, trace) = py.detach(|| run_policy_trace(&cfg, &policy, seed)).map_err(config_error)?;
        Ok((result_dict(py, &result)?, trace_dict(py, &trace)?))
    }

    fn __repr__(&self) -> String {
        format!("PolicyFile({})", self.architecture().join(" -> "))
    }
}
