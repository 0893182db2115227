//! Benchmark helpers (used by `spherical_gym.bench`): the bindings of `env_core::bench`, the Rust
//! batch kernel timed without Python in the loop, the per-call cost of the pieces of a step, and
//! the per-environment state size.

use std::sync::Arc;

use env_core::batch::AutoresetMode;
use env_core::bench::{self, BenchError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::batch::BUFFER_BYTES_PER_ENV;
use crate::config::PyEnvConfig;
use crate::errors::{batch_error, check_batch_seed, config_error};

fn bench_error(e: BenchError) -> PyErr {
    match e {
        BenchError::Config(e) => config_error(e),
        BenchError::Batch(e) => batch_error(e),
    }
}

/// Throughput of the Rust batch kernel alone, env-steps/s (`env_core::bench::kernel_throughput`).
///
/// Builds a `BatchEnv` of `n` environments of `config` (seeded `seed + i`, `seed` in
/// [0, 2**64 − n], else `ValueError`; `autoreset_mode`,
/// `threads` as in `BatchEnv`) and steps it `steps` times in Rust with the GIL released, cycling
/// through 16 pre-generated batches of uniform actions in [-1, 1] (scaled by `action_scale`).
/// `warmup` untimed steps come first. Episodes that end are reset as the mode says (the resets
/// are part of the measured work). Returns n·steps / elapsed seconds.
#[pyfunction]
#[pyo3(signature = (
    config, n, steps, threads = 1, seed = 0, autoreset_mode = "next_step", warmup = 10, action_scale = 1.0
))]
#[allow(clippy::too_many_arguments)]
pub fn kernel_throughput(
    py: Python<'_>,
    config: PyEnvConfig,
    n: usize,
    steps: usize,
    threads: usize,
    seed: u64,
    autoreset_mode: &str,
    warmup: usize,
    action_scale: f64,
) -> PyResult<f64> {
    check_batch_seed(seed, n, "n")?;
    let mode = AutoresetMode::parse(autoreset_mode).map_err(config_error)?;
    let shared = Arc::clone(&config.inner);
    py.detach(|| bench::kernel_throughput(shared, n, steps, threads, seed, mode, warmup, action_scale))
        .map_err(bench_error)
}

/// A persistent batch for timing the Rust kernel in repeated measurements
/// (`env_core::bench::KernelBench`): the same work as [`kernel_throughput`], but the batch (and
/// its episodes) carries over from one call of `run` to the next, so a warm-up can bring it to a
/// steady state (episodes ending at their natural rate).
#[pyclass(name = "KernelBench", module = "spherical_gym._native")]
pub struct PyKernelBench {
    bench: bench::KernelBench,
}

#[pymethods]
impl PyKernelBench {
    /// `n` environments of `config` (seeded `seed + i`, `seed` in [0, 2**64 − n], else
    /// `ValueError`), `threads` and `autoreset_mode` as in
    /// `BatchEnv`; actions cycle through 16 pre-generated uniform batches (seeded by `seed`).
    #[new]
    #[pyo3(signature = (config, n, threads = 1, seed = 0, autoreset_mode = "next_step"))]
    fn new(
        py: Python<'_>,
        config: PyEnvConfig,
        n: usize,
        threads: usize,
        seed: u64,
        autoreset_mode: &str,
    ) -> PyResult<Self> {
        check_batch_seed(seed, n, "n")?;
        let mode = AutoresetMode::parse(autoreset_mode).map_err(config_error)?;
        let shared = Arc::clone(&config.inner);
        let bench =
            py.detach(|| bench::KernelBench::new(shared, n, threads, seed, mode)).map_err(bench_error)?;
        Ok(Self { bench })
    }

    /// Steps the batch `steps` times in Rust (GIL released); returns the elapsed seconds.
    fn run(&mut self, py: Python<'_>, steps: usize) -> PyResult<f64> {
        let bench = &mut self.bench;
        py.detach(|| bench.run(steps)).map_err(batch_error)
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.bench.len()
    }
}

/// How many cores' worth of compute the host gives `threads` threads right now
/// (`env_core::bench::parallel_capacity`): the rate of `threads` threads running a fixed
/// floating-point loop of `rounds` rounds at once over one thread's alone. About `threads` on idle
/// dedicated cores, about 1 where the vCPUs share a core. `threads` in [1, 1024], `rounds` >= 1.
#[pyfunction]
#[pyo3(signature = (threads = 2, rounds = 1_000_000))]
pub fn parallel_capacity(py: Python<'_>, threads: usize, rounds: u64) -> PyResult<f64> {
    py.detach(|| bench::parallel_capacity(threads, rounds)).map_err(config_error)
}

/// Per-call cost of the pieces of one control step, measured in Rust on one environment of
/// `config` (`env_core::bench::hot_path_profile`; ns per call, median of `repeats` timed blocks
/// of `iters` calls each): `env_step` (a whole `Env::step`), `rk4_advance` (one control period of
/// RK4), `dynamics_eval` (one evaluation of q̈, latency), `observation_encode`, and `substeps`,
/// the configuration's RK4 steps per control period.
#[pyfunction]
#[pyo3(signature = (config, iters = 20_000, repeats = 5))]
pub fn hot_path_profile<'py>(
    py: Python<'py>,
    config: PyEnvConfig,
    iters: usize,
    repeats: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let shared = Arc::clone(&config.inner);
    let p = py.detach(|| bench::hot_path_profile(shared, iters, repeats)).map_err(config_error)?;
    let d = PyDict::new(py);
    d.set_item("env_step", p.env_step_ns)?;
    d.set_item("rk4_advance", p.rk4_advance_ns)?;
    d.set_item("dynamics_eval", p.dynamics_eval_ns)?;
    d.set_item("observation_encode", p.observation_encode_ns)?;
    d.set_item("substeps", p.substeps)?;
    Ok(d)
}

/// Bytes of Rust state per environment of a batch: its share of a lane group (plant state, drawn
/// plant, previous action, metric sums) and its record (generator, disturbance, sensors,
/// trajectory, observation, counters and flags), and the binding's per-environment action and offset buffers, in next-step and
/// disabled autoreset (same-step mode adds one final-observation row, `obs_row` bytes, per
/// environment). The environments of
/// every preset allocate nothing on the heap (the configuration is shared through an `Arc`;
/// only the `waypoints` trajectory keeps its spline segments in a shared heap slice).
#[pyfunction]
pub fn env_state_bytes() -> usize {
    bench::state_sizes().slot + BUFFER_BYTES_PER_ENV
}

/// The parts of [`env_state_bytes`]: `env` (size_of `Env`, a lane group of one), `slot` (the
/// batch's state per environment: its record and its share of a lane group of eight), `binding` (action/offset buffers), `total`, and for reference
/// `obs_row` (bytes of the observation row of every step's outputs) and `step_outputs` (all
/// per-environment output bytes of one step: observation, reward, flags, reward terms, code).
#[pyfunction]
pub fn env_state_breakdown(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let sizes = bench::state_sizes();
    let d = PyDict::new(py);
    d.set_item("env", sizes.env)?;
    d.set_item("slot", sizes.slot)?;
    d.set_item("binding", BUFFER_BYTES_PER_ENV)?;
    d.set_item("total", env_state_bytes())?;
    d.set_item("obs_row", sizes.obs_row)?;
    d.set_item("step_outputs", sizes.step_outputs)?;
    Ok(d)
}

/// Registers the benchmark functions on the native module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(kernel_throughput, m)?)?;
    m.add_class::<PyKernelBench>()?;
    m.add_function(wrap_pyfunction!(hot_path_profile, m)?)?;
    m.add_function(wrap_pyfunction!(parallel_capacity, m)?)?;
    m.add_function(wrap_pyfunction!(env_state_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(env_state_breakdown, m)?)
}
