//! `Env`: one environment, stepped from Python.

use std::sync::Arc;

use baselines::residual::ResidualEnv;
use env_core::env::{Env, Termination};
use env_core::Vec3;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{check_unit_range, read_f64, read_vec3, Spec};
use crate::baselines::PyControllerSpec;
use crate::config::PyEnvConfig;
use crate::convert::{metrics_dict, sampled_json, terms_dict};
use crate::errors::{config_error, episode_over};

/// One spherical-actuator environment (the Rust core behind `SphericalActuatorEnv`).
///
/// `step` takes a normalized action in [-1, 1]³ (float32/float64 or anything array-like);
/// out-of-range actions raise `ValueError` unless `action_clip=True`, non-finite ones always do.
/// Observations are fresh float32 arrays. The action scale and the residual controller are
/// `baselines::residual::ResidualEnv`'s.
#[pyclass(name = "Env", module = "spherical_gym._native")]
pub struct PyEnv {
    env: ResidualEnv,
    config: PyEnvConfig,
    action_clip: bool,
    buf: Vec<f64>,
}

type StepResult<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>, Option<&'static str>);

#[pymethods]
impl PyEnv {
    /// A new environment with configuration `config`, reset with `seed`.
    ///
    /// `action_scale` s ∈ (0, 1] scales the validated action before it is applied: the command
    /// is τ = offset + s·a·τ_max, and the reward and the observation's previous action see s·a
    /// (the residual mode's bounded correction).
    ///
    /// `residual`: a `ControllerSpec` whose controller's torque, computed from the current
    /// observation every step, is added to the command (the residual action mode, see
    /// `baselines::residual`).
    #[new]
    #[pyo3(signature = (config, seed = 0, action_clip = false, action_scale = 1.0, residual = None))]
    fn new(
        config: PyEnvConfig,
        seed: u64,
        action_clip: bool,
        action_scale: f64,
        residual: Option<PyControllerSpec>,
    ) -> PyResult<Self> {
        let env = Env::new(Arc::clone(&config.inner), seed);
        let env =
            ResidualEnv::new(env, action_scale, residual.as_ref().map(|s| &s.inner)).map_err(config_error)?;
        Ok(Self { env, config, action_clip, buf: Vec::with_capacity(3) })
    }

    /// Starts a new episode; with `seed` the generator is reseeded (same seed, same episode bit
    /// for bit), without it the generator continues. Returns the first observation.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.env.reset(seed))
    }

    /// Applies normalized `action` (3,) plus an optional torque `offset` (3,) in N·m for one
    /// control period. Returns `(obs, reward, terminated, truncated, reward_terms, termination)`
    /// with `reward_terms` a dict and `termination` the reason (`workspace`, `rate_limit`,
    /// `non_finite`) or None.
    #[pyo3(signature = (action, offset = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
        offset: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<StepResult<'py>> {
        let shape =
            read_f64(action, &Spec { name: "action", shape: &[Some(3)], labels: &[] }, &mut self.buf)?;
        check_unit_range("action", &mut self.buf, &shape, self.action_clip)?;
        let a = Vec3::new(self.buf[0], self.buf[1], self.buf[2]);
        let o = match offset {
            Some(o) if !o.is_none() => read_vec3(o, "offset")?,
            _ => Vec3::zeros(),
        };
        let outcome = self.env.step(&a, &o).map_err(episode_over)?;
        Ok((
            PyArray1::from_slice(py, self.env.env().observation()),
            outcome.reward,
            outcome.terminated,
            outcome.truncated,
            terms_dict(py, &outcome.terms)?,
            outcome.termination.map(|t| t.as_str()),
        ))
    }

    /// A copy of the current observation.
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.env.env().observation())
    }

    /// The configuration.
    #[getter]
    fn config(&self) -> PyEnvConfig {
        self.config.clone()
    }

    /// Whether out-of-range actions are clipped (else rejected).
    #[getter]
    fn action_clip(&self) -> bool {
        self.action_clip
    }

    /// Scale s of the applied action (τ = offset + s·a·τ_max).
    #[getter]
    fn action_scale(&self) -> f64 {
        self.env.action_scale()
    }

    /// The true plant, disturbance and sensor parameters of this episode, as JSON.
    fn true_params_json(&self) -> String {
        sampled_json(&self.env.env().sampled())
    }

    /// True state `(q, qd)` of the plant, two float64 arrays (3,), rad and rad/s.
    fn state<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let s = self.env.env().state();
        (PyArray1::from_slice(py, s.q.as_slice()), PyArray1::from_slice(py, s.qd.as_slice()))
    }

    /// Reference `(q_d, qd_d, qdd_d)` of the current observation, three float64 arrays (3,): at
    /// the current time (after a non-finite state ended the episode, at the last finite step).
    fn reference<'py>(&self, py: Python<'py>) -> [Bound<'py, PyArray1<f64>>; 3] {
        let r = self.env.env().reference();
        [r.q, r.qd, r.qdd].map(|v| PyArray1::from_slice(py, v.as_slice()))
    }

    /// Torque applied in the last step (after saturation), N·m, float64 (3,).
    fn applied_torque<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.env.env().applied_torque().as_slice())
    }

    /// Control steps taken in this episode.
    #[getter]
    fn step_index(&self) -> u32 {
        self.env.env().step_index()
    }

    /// Simulated time of this episode, s.
    #[getter]
    fn time_s(&self) -> f64 {
        self.env.env().time_s()
    }

    /// The episode is over (terminated or truncated).
    #[getter]
    fn is_done(&self) -> bool {
        self.env.env().is_done()
    }

    /// The seed passed to the last reset, if any.
    #[getter]
    fn episode_seed(&self) -> Option<u64> {
        self.env.env().episode_seed()
    }

    /// Metrics of the running episode so far (a dict, see `METRIC_NAMES`).
    fn running_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        metrics_dict(py, &self.env.env().running_metrics())
    }

    /// Metrics of the episode that ended last, kept through resets until the next episode's first
    /// step; None before an episode ended and after that step.
    fn episode_metrics<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.env.env().last_episode_metrics().map(|m| metrics_dict(py, &m)).transpose()
    }

    /// The residual controller's spec (residual action mode), or None.
    #[getter]
    fn residual(&self) -> Option<PyControllerSpec> {
        self.env.spec().map(|spec| PyControllerSpec { inner: spec.clone() })
    }

    /// An exact copy (same state, same generator position; in residual mode the controller's
    /// internal state too): it continues exactly where this environment is.
    fn clone(&self) -> PyResult<Self> {
        Ok(Self {
            env: self.env.clone(),
            config: self.config.clone(),
            action_clip: self.action_clip,
            buf: Vec::with_capacity(3),
        })
    }

    fn __copy__(&self) -> PyResult<Self> {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> PyResult<Self> {
        self.clone()
    }

    fn __repr__(&self) -> String {
        format!(
            "Env(scenario={:?}, step_index={}, done={})",
            self.config.inner.scenario.name,
            self.env.env().step_index(),
            self.env.env().is_done()
        )
    }
}

/// The name of termination code `code` ([`Termination::code`]; 0 = none, named "").
pub fn termination_name(code: u8) -> &'static str {
    let named =
        [None, Some(Termination::Workspace), Some(Termination::RateLimit), Some(Termination::NonFinite)];
    named.get(usize::from(code)).copied().flatten().map_or("", |t| t.as_str())
}
