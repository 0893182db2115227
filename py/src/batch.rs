//! `BatchEnv`: N environments stepped in one call, with the GIL released while Rust steps.

use std::sync::Arc;

use baselines::residual::{check_action_scale, ResidualBatch};
use env_core::batch::{AutoresetMode, BatchEnv, StepBuffers};
use env_core::metrics::EpisodeMetrics;
use env_core::observation::OBS_DIM;
use env_core::reward::RewardTerms;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::arrays::{check_unit_range, read_f64, Spec};
use crate::baselines::PyControllerSpec;
use crate::config::{vec3_rows, PyEnvConfig};
use crate::convert::{metrics_dict, sampled_json};
use crate::errors::{batch_error, config_error, invalid_argument};

/// A boolean mask (N,) with a matching (N, k) array.
type Masked<'py, T> = (Bound<'py, PyArray1<bool>>, Bound<'py, PyArray2<T>>);
/// Two (N, 3) arrays.
type Pair2<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// Most environments in one batch.
const MAX_ENVS: usize = 1 << 20;

/// Bytes of the binding's own buffers per environment: the validated actions and the torque
/// offsets read from Python (3 + 3 f64), reported by `env_state_breakdown`.
pub const BUFFER_BYTES_PER_ENV: usize = 6 * std::mem::size_of::<f64>();

fn mode_name(mode: AutoresetMode) -> &'static str {
    match mode {
        AutoresetMode::NextStep => "next_step",
        AutoresetMode::SameStep => "same_step",
        AutoresetMode::Disabled => "disabled",
    }
}

/// N environments sharing one configuration; environment i is seeded with `seed + i`.
///
/// `autoreset_mode`: `next_step` (Gymnasium's default: the step after an episode ends resets
/// that environment and ignores its action), `same_step` (reset within the ending step, the final
/// observation kept aside, as stable-baselines3 expects) or `disabled`. `threads`: 1 steps on the
/// calling thread, 0 uses every core, k > 1 a dedicated pool of k threads; results are identical
/// for any thread count. Every call returns fresh NumPy arrays. The action scale and the residual
/// controllers are `baselines::residual::ResidualBatch`'s.
#[pyclass(name = "BatchEnv", module = "spherical_gym._native")]
pub struct PyBatchEnv {
    batch: ResidualBatch,
    config: PyEnvConfig,
    action_clip: bool,
    seed: u64,
    actions: Vec<f64>,
    offsets: Vec<f64>,
}

impl PyBatchEnv {
    /// The environments.
    fn envs(&self) -> &BatchEnv {
        self.batch.batch()
    }

    fn check_index(&self, index: usize) -> PyResult<()> {
        if index < self.envs().len() {
            Ok(())
        } else {
            Err(invalid_argument(
                "index",
                index,
                &format!("an integer in [0, {}]", self.envs().len().saturating_sub(1)),
            ))
        }
    }

    fn obs_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.envs().len();
        let obs = PyArray2::<f32>::zeros(py, [n, OBS_DIM], false);
        {
            let mut rw = obs.readwrite();
            self.envs().write_observations(rw.as_slice_mut()?).map_err(batch_error)?;
        }
        Ok(obs)
    }

    fn metrics_rows<'py>(
        &self,
        py: Python<'py>,
        get: impl Fn(usize) -> Option<EpisodeMetrics>,
    ) -> PyResult<Masked<'py, f64>> {
        let n = self.envs().len();
        let names = EpisodeMetrics::NAMES.len();
        let mut mask = vec![false; n];
        let mut values = vec![0.0; n * names];
        for (i, (m, row)) in mask.iter_mut().zip(values.chunks_exact_mut(names)).enumerate() {
            if let Some(metrics) = get(i) {
                *m = true;
                row.copy_from_slice(&metrics.to_array());
            }
        }
        Ok((PyArray1::from_vec(py, mask), PyArray1::from_vec(py, values).reshape([n, names])?))
    }
}

#[pymethods]
impl PyBatchEnv {
    /// `n` environments with configuration `config`; environment i is seeded with `seed + i`.
    #[new]
    #[pyo3(signature = (
        config, n, seed = 0, autoreset_mode = "next_step", threads = 1, action_clip = false, action_scale = 1.0,
        residual = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        config: PyEnvConfig,
        n: usize,
        seed: u64,
        autoreset_mode: &str,
        threads: usize,
        action_clip: bool,
        action_scale: f64,
        residual: Option<PyControllerSpec>,
    ) -> PyResult<Self> {
        check_action_scale(action_scale).map_err(config_error)?;
        if !(1..=MAX_ENVS).contains(&n) {
            return Err(invalid_argument("n", n, &format!("an integer in [1, {MAX_ENVS}]")));
        }
        env_core::batch::check_threads(threads).map_err(batch_error)?;
        let mode = AutoresetMode::parse(autoreset_mode).map_err(config_error)?;
        let shared = Arc::clone(&config.inner);
        let batch = py.detach(|| BatchEnv::new(shared, n, seed, mode, threads)).map_err(batch_error)?;
        let batch = ResidualBatch::new(batch, action_scale, residual.as_ref().map(|s| &s.inner))
            .map_err(config_error)?;
        Ok(Self { batch, config, action_clip, seed, actions: vec![0.0; 3 * n], offsets: vec![0.0; 3 * n] })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs().len()
    }

    fn __len__(&self) -> usize {
        self.envs().len()
    }

    /// Thread setting given at construction.
    #[getter]
    fn threads(&self) -> usize {
        self.envs().threads()
    }

    /// The autoreset mode: `next_step`, `same_step` or `disabled`.
    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        mode_name(self.envs().autoreset_mode())
    }

    /// The seed given at construction.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// Whether out-of-range actions are clipped (else rejected).
    #[getter]
    fn action_clip(&self) -> bool {
        self.action_clip
    }

    /// Scale s of the applied actions (τ = offset + s·a·τ_max).
    #[getter]
    fn action_scale(&self) -> f64 {
        self.batch.action_scale()
    }

    /// The residual controller's spec (residual action mode), or None.
    #[getter]
    fn residual(&self) -> Option<PyControllerSpec> {
        self.batch.spec().map(|spec| PyControllerSpec { inner: spec.clone() })
    }

    /// The configuration.
    #[getter]
    fn config(&self) -> PyEnvConfig {
        self.config.clone()
    }

    /// Resets every environment; with `seed`, environment i is reseeded with `seed + i`.
    /// Returns the observations (N, 26) float32.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let batch = self.batch.batch_mut();
        py.detach(|| batch.reset(seed));
        self.obs_array(py)
    }

    /// Resets environment `index` (reseeding it with `seed` when given); returns its observation.
    #[pyo3(signature = (index, seed = None))]
    fn reset_one<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        self.check_index(index)?;
        self.batch.batch_mut().reset_one(index, seed);
        Ok(PyArray1::from_slice(py, self.envs().env(index).observation()))
    }

    /// Steps every environment with normalized `actions` (N, 3) and optional torque `offsets`
    /// (N, 3) in N·m. Returns `(obs (N, 26) float32, rewards (N,) float32, terminated (N,) bool,
    /// truncated (N,) bool, reward_terms (N, 5) float32, termination (N,) uint8)`; termination
    /// codes index `TERMINATION_NAMES`.
    #[pyo3(signature = (actions, offsets = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        offsets: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.envs().len();
        let shape = read_f64(
            actions,
            &Spec { name: "actions", shape: &[Some(n), Some(3)], labels: &[] },
            &mut self.actions,
        )?;
        check_unit_range("actions", &mut self.actions, &shape, self.action_clip)?;
        let with_offsets = match offsets {
            Some(o) if !o.is_none() => {
                read_f64(
                    o,
                    &Spec { name: "offsets", shape: &[Some(n), Some(3)], labels: &[] },
                    &mut self.offsets,
                )?;
                true
            }
            _ => false,
        };
        let terms = RewardTerms::NAMES.len();
        let obs = PyArray2::<f32>::zeros(py, [n, OBS_DIM], false);
        let rewards = PyArray1::<f32>::zeros(py, n, false);
        let terminated = PyArray1::<bool>::zeros(py, n, false);
        let truncated = PyArray1::<bool>::zeros(py, n, false);
        let reward_terms = PyArray2::<f32>::zeros(py, [n, terms], false);
        let termination = PyArray1::<u8>::zeros(py, n, false);
        {
            let (mut ob, mut r, mut te, mut tr, mut rt, mut tc) = (
                obs.readwrite(),
                rewards.readwrite(),
                terminated.readwrite(),
                truncated.readwrite(),
                reward_terms.readwrite(),
                termination.readwrite(),
            );
            // Each environment writes its rows on the thread that steps it, without the GIL.
            let out = StepBuffers {
                obs: ob.as_slice_mut()?,
                rewards: r.as_slice_mut()?,
                terminated: te.as_slice_mut()?,
                truncated: tr.as_slice_mut()?,
                reward_terms: rt.as_slice_mut()?,
                termination: tc.as_slice_mut()?,
            };
            let (batch, a, o) = (&mut self.batch, &self.actions, &self.offsets);
            py.detach(|| batch.step_into(a, with_offsets.then_some(o.as_slice()), out))
                .map_err(batch_error)?;
        }
        PyTuple::new(
            py,
            [
                obs.into_any(),
                rewards.into_any(),
                terminated.into_any(),
                truncated.into_any(),
                reward_terms.into_any(),
                termination.into_any(),
            ],
        )
    }

    /// Current observations (N, 26) float32.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.obs_array(py)
    }

    /// Final observations of the episodes that ended in the last step (same-step autoreset):
    /// `(mask (N,) bool, obs (N, 26) float32)`, rows without a final observation zero.
    fn final_observations<'py>(&self, py: Python<'py>) -> PyResult<Masked<'py, f32>> {
        let n = self.envs().len();
        let mut mask = vec![false; n];
        let mut obs = vec![0f32; n * OBS_DIM];
        for (i, (m, row)) in mask.iter_mut().zip(obs.chunks_exact_mut(OBS_DIM)).enumerate() {
            if let Some(f) = self.envs().final_observation(i) {
                *m = true;
                row.copy_from_slice(f);
            }
        }
        Ok((PyArray1::from_vec(py, mask), PyArray1::from_vec(py, obs).reshape([n, OBS_DIM])?))
    }

    /// Metrics of the episodes that ended in the last step: `(mask (N,) bool, metrics (N, 9)
    /// float64)` with columns in the order of `METRIC_NAMES`, rows of other environments zero.
    fn final_metrics<'py>(&self, py: Python<'py>) -> PyResult<Masked<'py, f64>> {
        self.metrics_rows(py, |i| self.envs().final_metrics(i).copied())
    }

    /// Metrics of the running episodes so far, `(N, 9)` float64 (see `final_metrics`).
    fn running_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(self.metrics_rows(py, |i| Some(self.envs().env(i).running_metrics()))?.1)
    }

    /// Metrics of environment `index`'s last finished episode as a dict, or None.
    fn episode_metrics<'py>(
        &self,
        py: Python<'py>,
        index: usize,
    ) -> PyResult<Option<Bound<'py, pyo3::types::PyDict>>> {
        self.check_index(index)?;
        self.envs().env(index).last_episode_metrics().map(|m| metrics_dict(py, m)).transpose()
    }

    /// Which environments the last step reset instead of stepping (next-step autoreset), (N,) bool.
    fn was_reset<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let mask: Vec<bool> = (0..self.envs().len()).map(|i| self.envs().was_reset(i)).collect();
        PyArray1::from_vec(py, mask)
    }

    /// Which environments' episodes are over (terminated or truncated, not yet reset), (N,) bool.
    fn done<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let mask: Vec<bool> = (0..self.envs().len()).map(|i| self.envs().env(i).is_done()).collect();
        PyArray1::from_vec(py, mask)
    }

    /// Control steps taken in every environment's current episode, (N,) uint32.
    fn step_indices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        let steps: Vec<u32> = (0..self.envs().len()).map(|i| self.envs().env(i).step_index()).collect();
        PyArray1::from_vec(py, steps)
    }

    /// Torques applied in the last step (after saturation), (N, 3) float64, N·m.
    fn applied_torques<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<_> = (0..self.envs().len()).map(|i| *self.envs().env(i).applied_torque()).collect();
        vec3_rows(py, &rows)
    }

    /// True states `(q (N, 3), qd (N, 3))`, float64.
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Pair2<'py>> {
        let n = self.envs().len();
        let q: Vec<_> = (0..n).map(|i| self.envs().env(i).state().q).collect();
        let qd: Vec<_> = (0..n).map(|i| self.envs().env(i).state().qd).collect();
        Ok((vec3_rows(py, &q)?, vec3_rows(py, &qd)?))
    }

    /// References `(q_d, qd_d, qdd_d)`, three (N, 3) float64 arrays.
    fn references<'py>(&self, py: Python<'py>) -> PyResult<[Bound<'py, PyArray2<f64>>; 3]> {
        let n = self.envs().len();
        let r: Vec<_> = (0..n).map(|i| *self.envs().env(i).reference()).collect();
        let q: Vec<_> = r.iter().map(|r| r.q).collect();
        let qd: Vec<_> = r.iter().map(|r| r.qd).collect();
        let qdd: Vec<_> = r.iter().map(|r| r.qdd).collect();
        Ok([vec3_rows(py, &q)?, vec3_rows(py, &qd)?, vec3_rows(py, &qdd)?])
    }

    /// The true parameters of environment `index`'s current episode, as JSON.
    fn true_params_json(&self, index: usize) -> PyResult<String> {
        self.check_index(index)?;
        Ok(sampled_json(self.envs().env(index).sampled()))
    }

    fn __repr__(&self) -> String {
        format!(
            "BatchEnv(scenario={:?}, n={}, autoreset_mode={:?}, threads={})",
            self.config.inner.scenario.name,
            self.envs().len(),
            mode_name(self.envs().autoreset_mode()),
            self.envs().threads()
        )
    }
}
