//! The profiling harness behind `spherical-gym bench` (through the Python bindings): the batch
//! kernel timed with no Python in the loop ([`kernel_throughput`], [`KernelBench`]), the per-call
//! cost of the pieces of a step ([`hot_path_profile`]) and the bytes of state per environment
//! ([`state_sizes`], measured on the batch's real per-environment record).
//!
//! The workload is the one docs/performance.md describes: uniform actions in [−1, 1]³ from a
//! fixed-seed stream, pre-generated as [`ACTION_POOL`] batches the loops cycle through, and
//! episodes reset as they end (the resets are part of the measured work).

use std::hint::black_box;
use std::mem::size_of;
use std::sync::Arc;
use std::time::Instant;

use crate::batch::{AutoresetMode, BatchEnv, BatchError, MAX_THREADS};
use crate::config::EnvConfig;
use crate::env::Env;
use crate::error::ConfigError;
use crate::observation::{encode, OBS_DIM};
use crate::plant::{acceleration, advance, PlantState};
use crate::reward::RewardTerms;
use crate::trajectory::Reference;
use crate::Vec3;

/// Number of distinct pre-generated action batches the loops cycle through.
pub const ACTION_POOL: usize = 16;

/// Most environments of a benchmark batch.
pub const MAX_ENVS: usize = 1 << 20;

/// Most steps of one [`kernel_throughput`] measurement.
pub const MAX_STEPS: usize = 100_000_000;

/// A harness argument out of range, or a batch that could not be set up or stepped.
#[derive(Clone, Debug, PartialEq)]
pub enum BenchError {
    /// An argument is out of range (names it).
    Config(ConfigError),
    /// Building or stepping the batch failed.
    Batch(BatchError),
}

impl std::fmt::Display for BenchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BenchError::Config(e) => e.fmt(f),
            BenchError::Batch(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for BenchError {}

impl From<ConfigError> for BenchError {
    fn from(e: ConfigError) -> Self {
        BenchError::Config(e)
    }
}

impl From<BatchError> for BenchError {
    fn from(e: BatchError) -> Self {
        BenchError::Batch(e)
    }
}

/// [`ACTION_POOL`] batches of `n` uniform actions in [−1, 1]³ (N × 3 each) from a splitmix64
/// stream seeded by `seed` (deterministic, independent of `rand`).
pub fn action_pool(n: usize, seed: u64) -> Vec<Vec<f64>> {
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

/// Checks a benchmark batch size `n`.
fn check_envs(n: usize) -> Result<(), ConfigError> {
    if (1..=MAX_ENVS).contains(&n) {
        Ok(())
    } else {
        Err(ConfigError::new("n", n, format!("an integer in [1, {MAX_ENVS}]")))
    }
}

/// Checks a benchmark's `threads` (0 = every core, 1 = the calling thread, k = a pool of k).
fn check_threads(threads: usize) -> Result<(), ConfigError> {
    if threads <= MAX_THREADS {
        Ok(())
    } else {
        Err(ConfigError::new(
            "threads",
            threads,
            format!("an integer in [0, {MAX_THREADS}] (0 = every core)"),
        ))
    }
}

/// Checks a benchmark's autoreset mode: a disabled autoreset would stop at the first episode end.
fn check_mode(mode: AutoresetMode) -> Result<(), ConfigError> {
    if mode == AutoresetMode::Disabled {
        Err(ConfigError::new("autoreset_mode", "disabled", "next_step or same_step"))
    } else {
        Ok(())
    }
}

/// A persistent batch for timing the kernel in repeated measurements: the batch (and its
/// episodes) carries over from one [`run`](Self::run) to the next, so a warm-up brings it to a
/// steady state (episodes ending at their natural rate).
#[derive(Debug)]
pub struct KernelBench {
    batch: BatchEnv,
    pool: Vec<Vec<f64>>,
    k: usize,
}

impl KernelBench {
    /// `n` environments of `config` (seeded `seed + i`) stepped on `threads` with `mode`
    /// (next-step or same-step; a disabled autoreset would stop at the first episode end), the
    /// actions cycling through the [`action_pool`] of `seed`.
    pub fn new(
        config: Arc<EnvConfig>,
        n: usize,
        threads: usize,
        seed: u64,
        mode: AutoresetMode,
    ) -> Result<Self, BenchError> {
        check_envs(n)?;
        check_threads(threads)?;
        check_mode(mode)?;
        let batch = BatchEnv::new(config, n, seed, mode, threads)?;
        Ok(Self { batch, pool: action_pool(n, seed), k: 0 })
    }

    /// Scales every pooled action by `scale` (the residual mode's bounded corrections).
    fn scale_actions(&mut self, scale: f64) {
        self.pool.iter_mut().flatten().for_each(|a| *a *= scale);
    }

    /// Steps the batch `steps` times; returns the elapsed seconds.
    pub fn run(&mut self, steps: usize) -> Result<f64, BatchError> {
        let start = Instant::now();
        for _ in 0..steps {
            self.batch.step(&self.pool[self.k % ACTION_POOL], None)?;
            self.k += 1;
        }
        Ok(start.elapsed().as_secs_f64())
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.batch.len()
    }

    /// Never true (a bench has at least one environment).
    pub fn is_empty(&self) -> bool {
        self.batch.is_empty()
    }
}

/// Throughput of the batch kernel alone, env-steps/s: a [`KernelBench`] of `n` environments of
/// `config` (`threads`, `seed`, `mode` as there) with its actions scaled by `action_scale`
/// (in [0, 1]), stepped `warmup` untimed steps, then `steps` timed ones. Returns
/// n·steps / elapsed seconds.
#[allow(clippy::too_many_arguments)]
pub fn kernel_throughput(
    config: Arc<EnvConfig>,
    n: usize,
    steps: usize,
    threads: usize,
    seed: u64,
    mode: AutoresetMode,
    warmup: usize,
    action_scale: f64,
) -> Result<f64, BenchError> {
    check_envs(n)?;
    if !(1..=MAX_STEPS).contains(&steps) {
        return Err(ConfigError::new("steps", steps, format!("an integer in [1, {MAX_STEPS}]")).into());
    }
    check_threads(threads)?;
    if !(action_scale.is_finite() && (0.0..=1.0).contains(&action_scale)) {
        return Err(ConfigError::new("action_scale", action_scale, "finite, in [0, 1]").into());
    }
    check_mode(mode)?;
    let mut bench = KernelBench::new(config, n, threads, seed, mode)?;
    bench.scale_actions(action_scale);
    bench.run(warmup)?;
    bench.k = 0; // the timed steps start the action cycle afresh
    let elapsed = bench.run(steps)?;
    Ok((n * steps) as f64 / elapsed.max(1e-12))
}

/// Per-call cost of the pieces of one control step, ns per call (see [`hot_path_profile`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HotPathProfile {
    /// A whole [`Env::step`] (uniform random actions; the episode is reset when it ends, the reset
    /// is part of the cost).
    pub env_step_ns: f64,
    /// [`advance`], one control period of RK4 on the episode's sampled plant, from the states
    /// `env_step` visited (as are the next two).
    pub rk4_advance_ns: f64,
    /// [`acceleration`], one evaluation of q̈ (friction, unbalance, H, B, C and the Cholesky
    /// solve), each feeding the next as the RK4 stages do (latency, not throughput).
    pub dynamics_eval_ns: f64,
    /// [`encode`], the 26 float32 components of an observation.
    pub observation_encode_ns: f64,
    /// The configuration's least RK4 substeps per control period.
    pub substeps: u32,
}

/// Most calls per timed block of [`hot_path_profile`].
pub const MAX_PROFILE_ITERS: usize = 10_000_000;
/// Most timed blocks of [`hot_path_profile`].
pub const MAX_PROFILE_REPEATS: usize = 1000;

/// Per-call cost of the pieces of one control step of one environment of `config`: the median
/// over `repeats` (in [1, 1000]) timed blocks of `iters` (in [1, 10⁷]) calls each.
pub fn hot_path_profile(
    config: Arc<EnvConfig>,
    iters: usize,
    repeats: usize,
) -> Result<HotPathProfile, ConfigError> {
    if !(1..=MAX_PROFILE_ITERS).contains(&iters) || !(1..=MAX_PROFILE_REPEATS).contains(&repeats) {
        return Err(ConfigError::new(
            "iters/repeats",
            format!("{iters}/{repeats}"),
            "in [1, 1e7] / [1, 1000]",
        ));
    }
    let mut env = Env::new(Arc::clone(&config), 1);
    let pool = action_pool(1, 1);
    let zero = Vec3::zeros();
    // States visited by the environment under the benchmark's actions: the pieces are timed on
    // them (libm's sincos and tanh cost depends on the argument).
    const KEEP: usize = 4096;
    let mut visited: Vec<(PlantState, Reference)> = Vec::with_capacity(KEEP);
    let mut k = 0usize;
    let env_step_ns = median_ns(repeats, iters, || {
        for _ in 0..iters {
            if env.is_done() {
                env.reset(None);
            }
            let a = &pool[k % ACTION_POOL];
            k += 1;
            black_box(env.step(&Vec3::new(a[0], a[1], a[2]), &zero).ok());
            if visited.len() < KEEP && !env.is_done() {
                visited.push((env.state(), env.reference()));
            }
        }
    });
    let plant = env.sampled().plant;
    let tau = Vec3::new(0.01, -0.02, 0.03);
    let at = |i: usize| visited[i % visited.len()];
    let rk4_advance_ns = median_ns(repeats, iters, || {
        for i in 0..iters {
            let mut state = at(i).0;
            advance(black_box(&mut state), &tau, &zero, &plant, config.dt_s, config.substeps);
            black_box(state);
        }
    });
    // Each evaluation feeds the next (through a zero-weight dependency), as the RK4 stages do:
    // this measures the latency of one evaluation, not the throughput of independent ones.
    let chain = black_box(0.0);
    let dynamics_eval_ns = median_ns(repeats, iters, || {
        let mut carry = Vec3::zeros();
        for i in 0..iters {
            let s = at(i).0;
            let dep = carry * chain;
            carry = acceleration(&(s.q + dep), &(s.qd + dep), &tau, &zero, &plant);
        }
        black_box(carry);
    });
    let mut obs = [0f32; OBS_DIM];
    let observation_encode_ns = median_ns(repeats, iters, || {
        for i in 0..iters {
            let (s, reference) = at(i);
            encode(black_box(&mut obs), &config.observation, &s.q, &s.qd, &reference, &tau);
            black_box(&obs);
        }
    });
    Ok(HotPathProfile {
        env_step_ns,
        rk4_advance_ns,
        dynamics_eval_ns,
        observation_encode_ns,
        substeps: config.substeps,
    })
}

/// Median ns per call of `block` (`iters` calls) over `repeats` timings.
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

/// Independent multiply-add chains of [`compute_probe`]: enough to keep the floating-point units
/// busy (throughput-bound, like the batch kernel) rather than waiting on one chain's latency.
const PROBE_CHAINS: usize = 8;

/// A fixed amount of floating-point work that touches no memory: `rounds` rounds of one
/// multiply and one add on each of [`PROBE_CHAINS`] independent chains.
fn compute_probe(rounds: u64) -> f64 {
    let mut x = black_box([1.0f64; PROBE_CHAINS]);
    for _ in 0..black_box(rounds) {
        for (k, v) in x.iter_mut().enumerate() {
            *v = *v * 0.999_999_9 + 1e-7 * (k + 1) as f64;
        }
    }
    x.iter().sum()
}

/// How many cores' worth of compute the host gives `threads` threads right now: the rate of
/// `threads` threads running `compute_probe(rounds)` each, at once, over the rate of one
/// thread running it alone (one run of each, the single thread first). About `threads` on idle
/// dedicated cores; about 1 where the guest's vCPUs share one physical core (SMT siblings, or a
/// host that time-slices them), which no batch can scale past. Memory plays no part: it bounds
/// what a compute-bound two-thread figure can show, not what the batch does with memory.
///
/// `threads` is in [1, [`MAX_THREADS`]] and `rounds` >= 1 (10⁶ rounds take a few ms).
pub fn parallel_capacity(threads: usize, rounds: u64) -> Result<f64, ConfigError> {
    if !(1..=MAX_THREADS).contains(&threads) {
        return Err(ConfigError::new("threads", threads, format!("an integer in [1, {MAX_THREADS}]")));
    }
    if rounds == 0 {
        return Err(ConfigError::new("rounds", rounds, "an integer >= 1"));
    }
    let start = Instant::now();
    black_box(compute_probe(rounds));
    let one_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| black_box(compute_probe(rounds)));
        }
    });
    let all_s = start.elapsed().as_secs_f64();
    Ok(threads as f64 * one_s / all_s)
}

/// Bytes of Rust state per environment of a batch, and of one step's outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateSizes {
    /// `size_of::<Env>()`: the sampled plant, sensors, trajectory, generator, observation and
    /// metrics accumulator of one environment.
    pub env: usize,
    /// The batch's state per environment: its record (generator, draws, trajectory, observation,
    /// counters and flags) and its share of a lane group (plant state, drawn parameters, previous
    /// action, metric sums; [`BatchEnv`]). Same-step autoreset adds a
    /// final-observation row of [`StateSizes::obs_row`] bytes, kept beside the records.
    pub slot: usize,
    /// Bytes of the observation row of a step's outputs.
    pub obs_row: usize,
    /// Every per-environment output byte of one step: observation, reward, the two flags, the
    /// reward terms and the termination code.
    pub step_outputs: usize,
}

/// The sizes of the per-environment state (the environments of every preset allocate nothing on
/// the heap: the configuration is shared through an `Arc`; only the `waypoints` trajectory keeps
/// its spline segments in a shared heap slice).
pub fn state_sizes() -> StateSizes {
    let obs_row = OBS_DIM * size_of::<f32>();
    StateSizes {
        env: size_of::<Env>(),
        slot: crate::batch::STATE_BYTES_PER_ENV,
        obs_row,
        step_outputs: obs_row
            + size_of::<f32>()
            + 2 * size_of::<bool>()
            + RewardTerms::NAMES.len() * size_of::<f32>()
            + size_of::<u8>(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> Arc<EnvConfig> {
        Arc::new(EnvConfig::preset("uncertain").unwrap())
    }

    #[test]
    fn arguments_are_checked_and_named() {
        let field = |r: Result<f64, BenchError>| match r.unwrap_err() {
            BenchError::Config(e) => e.field,
            BenchError::Batch(e) => panic!("{e}"),
        };
        let run = |n, steps, threads, mode, scale| {
            kernel_throughput(config(), n, steps, threads, 0, mode, 0, scale)
        };
        let next = AutoresetMode::NextStep;
        assert_eq!(field(run(0, 10, 1, next, 1.0)), "n");
        assert_eq!(field(run(MAX_ENVS + 1, 10, 1, next, 1.0)), "n");
        assert_eq!(field(run(4, 0, 1, next, 1.0)), "steps");
        assert_eq!(field(run(4, 10, MAX_THREADS + 1, next, 1.0)), "threads");
        assert_eq!(field(run(4, 10, 1, AutoresetMode::Disabled, 1.0)), "autoreset_mode");
        assert_eq!(field(run(4, 10, 1, next, 1.5)), "action_scale");
        assert!(run(4, 10, 1, AutoresetMode::SameStep, 0.0).unwrap() > 0.0);
        assert!(KernelBench::new(config(), 0, 1, 0, next).is_err());
        assert_eq!(hot_path_profile(config(), 0, 3).unwrap_err().field, "iters/repeats");
        assert_eq!(hot_path_profile(config(), 10, 1001).unwrap_err().field, "iters/repeats");
    }

    #[test]
    fn a_bench_carries_its_batch_over() {
        let mut bench = KernelBench::new(config(), 3, 1, 5, AutoresetMode::NextStep).unwrap();
        bench.run(7).unwrap();
        bench.run(5).unwrap();
        // The same 12 steps in one go, on a fresh bench: the same batch state.
        let mut once = KernelBench::new(config(), 3, 1, 5, AutoresetMode::NextStep).unwrap();
        once.run(12).unwrap();
        for i in 0..3 {
            assert_eq!(bench.batch.env(i).observation(), once.batch.env(i).observation());
        }
        assert_eq!(bench.len(), 3);
        let pool = action_pool(2, 9);
        assert_eq!((pool.len(), pool[0].len()), (ACTION_POOL, 6));
        assert!(pool.iter().flatten().all(|a| (-1.0..=1.0).contains(a)));
    }

    #[test]
    fn parallel_capacity_is_a_positive_share_of_the_threads() {
        // One thread against itself is 1 up to timing noise; more threads than cores give no more
        // than about the cores. Wide bounds only: a shared host's speed halves for a while
        // (docs/performance.md), which may fall between the two runs of one probe.
        let one = parallel_capacity(1, 200_000).unwrap();
        assert!((0.3..3.5).contains(&one), "{one}");
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let many = parallel_capacity(cores + 2, 200_000).unwrap();
        assert!(many > 0.0 && many < cores as f64 * 3.0, "{many} with {cores} cores");
        assert_eq!(parallel_capacity(0, 1).unwrap_err().field, "threads");
        assert_eq!(parallel_capacity(MAX_THREADS + 1, 1).unwrap_err().field, "threads");
        assert_eq!(parallel_capacity(2, 0).unwrap_err().field, "rounds");
    }

    /// The per-environment record, part by part (`cargo test -p env-core --release state_sizes
    /// -- --nocapture` prints it), against the sizes it has been cut to: a field that grows an
    /// environment fails here, not only in the bench's memory table.
    #[test]
    fn state_sizes_stay_within_their_budget() {
        use crate::metrics::MetricsAccumulator;
        use crate::scenario::ScenarioDraw;
        use crate::trajectory::Trajectory;
        let parts = [
            ("scenario draw", size_of::<ScenarioDraw>()),
            ("trajectory", size_of::<Trajectory>()),
            ("metrics accumulator", size_of::<MetricsAccumulator>()),
            ("env", size_of::<Env>()),
            ("batch record", size_of::<crate::group::Record>()),
            ("batch lanes per env", size_of::<crate::group::LaneState<crate::lanes::F64x8>>() / 8),
            ("batch state per env", crate::batch::STATE_BYTES_PER_ENV),
        ];
        for (name, bytes) in parts {
            println!("{name:>20}: {bytes} B");
        }
        assert!(size_of::<Trajectory>() <= 128, "{parts:?}");
        assert!(size_of::<MetricsAccumulator>() <= 208, "{parts:?}");
        assert!(size_of::<Env>() <= 1008, "{parts:?}");
        // Checked when the tests compile (the parts are printed above when run).
        const { assert!(crate::batch::STATE_BYTES_PER_ENV <= 1000) };
    }

    #[test]
    fn profile_and_sizes() {
        let p = hot_path_profile(config(), 50, 3).unwrap();
        for ns in [p.env_step_ns, p.rk4_advance_ns, p.dynamics_eval_ns, p.observation_encode_ns] {
            assert!(ns.is_finite() && ns > 0.0, "{p:?}");
        }
        assert_eq!(p.substeps, 1);
        let s = state_sizes();
        assert!(s.slot <= 1024 && s.env <= 1024, "{s:?}");
        assert_eq!(s.step_outputs, 26 * 4 + 4 + 2 + 5 * 4 + 1);
    }
}
