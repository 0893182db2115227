//! Benchmark helpers (used by `spherical_gym.bench`): the Rust batch kernel timed without Python in
//! the loop, the per-call cost of the pieces of a step, and the per-environment state size.

use std::hint::black_box;
use std::mem::size_of;
use std::sync::Arc;
use std::time::Instant;

use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::env::{Env, StepOutcome};
use env_core::metrics::EpisodeMetrics;
use env_core::observation::{encode, OBS_DIM};
use env_core::plant::{acceleration, advance, PlantState};
use env_core::trajectory::Reference;
use env_core::Vec3;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::config::PyEnvConfig;
use crate::errors::{batch_error, config_error, invalid_argument};

/// Number of distinct pre-generated action batches the kernel cycles through.
const ACTION_POOL: usize = 16;

/// Mirror of `env_core::batch::Slot` (private there): the per-environment record of a batch, an
/// `Env` plus the last step's outcome, the kept final observation and metrics, and a flag.
#[allow(dead_code)]
struct SlotLayout {
    env: Env,
    outcome: StepOutcome,
    final_obs: Option<[f32; OBS_DIM]>,
    final_metrics: Option<EpisodeMetrics>,
    was_reset: bool,
}

/// Uniform actions in [-1, 1] from a fixed-seed splitmix64 stream (deterministic, no Python).
fn action_pool(n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut state = seed ^ 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) * 2.0 - 1.0
    };
    (0..ACTION_POOL).map(|_| (0..3 * n).map(|_| next()).collect()).collect()
}

/// Throughput of the Rust batch kernel alone, env-steps/s.
///
/// Builds a `BatchEnv` of `n` environments of `config` (seeded `seed + i`, `autoreset_mode`,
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
    if !(1..=1 << 20).contains(&n) {
        return Err(invalid_argument("n", n, "an integer in [1, 1048576]"));
    }
    if !(1..=100_000_000).contains(&steps) {
        return Err(invalid_argument("steps", steps, "an integer in [1, 100000000]"));
    }
    if threads > 1024 {
        return Err(invalid_argument("threads", threads, "an integer in [0, 1024] (0 = every core)"));
    }
    if !(action_scale.is_finite() && (0.0..=1.0).contains(&action_scale)) {
        return Err(invalid_argument("action_scale", action_scale, "finite, in [0, 1]"));
    }
    let mode = AutoresetMode::parse(autoreset_mode).map_err(config_error)?;
    if mode == AutoresetMode::Disabled {
        return Err(invalid_argument("autoreset_mode", autoreset_mode, "next_step or same_step"));
    }
    let shared = Arc::clone(&config.inner);
    py.allow_threads(move || {
        let mut batch = BatchEnv::new(shared, n, seed, mode, threads)?;
        let mut pool = action_pool(n, seed);
        pool.iter_mut().flatten().for_each(|a| *a *= action_scale);
        for k in 0..warmup {
            batch.step(&pool[k % ACTION_POOL], None)?;
        }
        let start = Instant::now();
        for k in 0..steps {
            batch.step(&pool[k % ACTION_POOL], None)?;
        }
        let elapsed = start.elapsed().as_secs_f64();
        Ok((n * steps) as f64 / elapsed.max(1e-12))
    })
    .map_err(batch_error)
}

/// A persistent batch for timing the Rust kernel in repeated measurements: the same work as
/// [`kernel_throughput`], but the batch (and its episodes) carries over from one call of `run` to
/// the next, so a warm-up can bring it to a steady state (episodes ending at their natural rate).
#[pyclass(name = "KernelBench", module = "spherical_gym._native")]
pub struct PyKernelBench {
    batch: BatchEnv,
    pool: Vec<Vec<f64>>,
    k: usize,
}

#[pymethods]
impl PyKernelBench {
    /// `n` environments of `config` (seeded `seed + i`), `threads` and `autoreset_mode` as in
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
        if !(1..=1 << 20).contains(&n) {
            return Err(invalid_argument("n", n, "an integer in [1, 1048576]"));
        }
        if threads > 1024 {
            return Err(invalid_argument("threads", threads, "an integer in [0, 1024] (0 = every core)"));
        }
        let mode = AutoresetMode::parse(autoreset_mode).map_err(config_error)?;
        if mode == AutoresetMode::Disabled {
            return Err(invalid_argument("autoreset_mode", autoreset_mode, "next_step or same_step"));
        }
        let shared = Arc::clone(&config.inner);
        let batch =
            py.allow_threads(|| BatchEnv::new(shared, n, seed, mode, threads)).map_err(batch_error)?;
        Ok(Self { batch, pool: action_pool(n, seed), k: 0 })
    }

    /// Steps the batch `steps` times in Rust (GIL released); returns the elapsed seconds.
    fn run(&mut self, py: Python<'_>, steps: usize) -> PyResult<f64> {
        let (batch, pool, k) = (&mut self.batch, &self.pool, &mut self.k);
        py.allow_threads(|| {
            let start = Instant::now();
            for _ in 0..steps {
                batch.step(&pool[*k % ACTION_POOL], None)?;
                *k += 1;
            }
            Ok(start.elapsed().as_secs_f64())
        })
        .map_err(batch_error)
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }
}

/// Per-call cost of the pieces of one control step, measured in Rust on one environment of
/// `config` (ns per call, median of `repeats` timed blocks of `iters` calls each):
///
/// - `env_step`: a whole `Env::step` (uniform random actions; the episode is reset when it ends,
///   the reset is part of the cost);
/// - `rk4_advance`: `env_core::plant::advance`, one control period of RK4 (`substeps` RK4 steps,
///   four dynamics evaluations each) on the episode's sampled plant, from the states `env_step`
///   visited (as are the next two);
/// - `dynamics_eval`: `env_core::plant::acceleration`, one evaluation of q̈ (friction, unbalance,
///   H, B, C and the Cholesky solve), each feeding the next as the RK4 stages do (latency);
/// - `observation_encode`: `env_core::observation::encode`, the 26 float32 components;
/// - `substeps`, the configuration's RK4 steps per control period.
#[pyfunction]
#[pyo3(signature = (config, iters = 20_000, repeats = 5))]
pub fn hot_path_profile<'py>(
    py: Python<'py>,
    config: PyEnvConfig,
    iters: usize,
    repeats: usize,
) -> PyResult<Bound<'py, PyDict>> {
    if !(1..=10_000_000).contains(&iters) || !(1..=1000).contains(&repeats) {
        return Err(invalid_argument(
            "iters/repeats",
            format!("{iters}/{repeats}"),
            "in [1, 1e7] / [1, 1000]",
        ));
    }
    let shared = Arc::clone(&config.inner);
    let substeps = shared.substeps;
    let timings = py.allow_threads(move || profile_pieces(shared, iters, repeats));
    let d = PyDict::new(py);
    for (name, ns) in timings {
        d.set_item(name, ns)?;
    }
    d.set_item("substeps", substeps)?;
    Ok(d)
}

fn median_ns(repeats: usize, iters: usize, mut block: impl FnMut()) -> f64 {
    let mut samples: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            block();
            start.elapsed().as_secs_f64() * 1e9 / iters as f64
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn profile_pieces(config: Arc<EnvConfig>, iters: usize, repeats: usize) -> Vec<(&'static str, f64)> {
    let mut env = Env::new(Arc::clone(&config), 1);
    let pool = action_pool(1, 1);
    let zero = Vec3::zeros();
    // States visited by the environment under the benchmark's actions: the pieces are timed on
    // them (libm's sincos and tanh cost depends on the argument).
    const KEEP: usize = 4096;
    let mut visited: Vec<(PlantState, Reference)> = Vec::with_capacity(KEEP);
    let mut k = 0usize;
    let env_step = median_ns(repeats, iters, || {
        for _ in 0..iters {
            if env.is_done() {
                env.reset(None);
            }
            let a = &pool[k % ACTION_POOL];
            k += 1;
            black_box(env.step(&Vec3::new(a[0], a[1], a[2]), &zero).ok());
            if visited.len() < KEEP && !env.is_done() {
                visited.push((*env.state(), *env.reference()));
            }
        }
    });
    let plant = env.sampled().plant;
    let tau = Vec3::new(0.01, -0.02, 0.03);
    let at = |i: usize| visited[i % visited.len()];
    let rk4_advance = median_ns(repeats, iters, || {
        for i in 0..iters {
            let mut state = at(i).0;
            advance(black_box(&mut state), &tau, &zero, &plant, config.dt_s, config.substeps);
            black_box(state);
        }
    });
    // Each evaluation feeds the next (through a zero-weight dependency), as the RK4 stages do:
    // this measures the latency of one evaluation, not the throughput of independent ones.
    let chain = black_box(0.0);
    let dynamics_eval = median_ns(repeats, iters, || {
        let mut carry = Vec3::zeros();
        for i in 0..iters {
            let s = at(i).0;
            let dep = carry * chain;
            carry = acceleration(&(s.q + dep), &(s.qd + dep), &tau, &zero, &plant);
        }
        black_box(carry);
    });
    let mut obs = [0f32; OBS_DIM];
    let observation_encode = median_ns(repeats, iters, || {
        for i in 0..iters {
            let (s, reference) = at(i);
            encode(black_box(&mut obs), &config.observation, &s.q, &s.qd, &reference, &tau);
            black_box(&obs);
        }
    });
    vec![
        ("env_step", env_step),
        ("rk4_advance", rk4_advance),
        ("dynamics_eval", dynamics_eval),
        ("observation_encode", observation_encode),
    ]
}

/// Bytes of Rust state per environment of a batch: the batch slot (an `Env` with its sampled
/// plant, sensors, trajectory, generator, observation and metrics accumulator, plus the last
/// outcome) and the binding's per-environment action and offset buffers. The environments of
/// every preset allocate nothing on the heap (the configuration is shared through an `Arc`;
/// only the `waypoints` trajectory keeps its spline segments in a shared heap slice).
#[pyfunction]
pub fn env_state_bytes() -> usize {
    size_of::<SlotLayout>() + binding_bytes()
}

/// The binding's per-environment buffers: the validated actions and the torque offsets (3 + 3 f64).
fn binding_bytes() -> usize {
    6 * size_of::<f64>()
}

/// The parts of [`env_state_bytes`]: `env` (size_of `Env`), `slot` (the batch's per-environment
/// record, `Env` included), `binding` (action/offset buffers), `total`, and for reference
/// `obs_row` (bytes of the observation row of every step's outputs) and `step_outputs` (all
/// per-environment output bytes of one step: observation, reward, flags, reward terms, code).
#[pyfunction]
pub fn env_state_breakdown(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("env", size_of::<Env>())?;
    d.set_item("slot", size_of::<SlotLayout>())?;
    d.set_item("binding", binding_bytes())?;
    d.set_item("total", env_state_bytes())?;
    d.set_item("obs_row", OBS_DIM * size_of::<f32>())?;
    d.set_item("step_outputs", OBS_DIM * 4 + 4 + 1 + 1 + 5 * 4 + 1)?;
    Ok(d)
}

/// Registers the benchmark functions on the native module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(kernel_throughput, m)?)?;
    m.add_class::<PyKernelBench>()?;
    m.add_function(wrap_pyfunction!(hot_path_profile, m)?)?;
    m.add_function(wrap_pyfunction!(env_state_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(env_state_breakdown, m)?)
}
