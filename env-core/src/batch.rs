//! A batch of N environments stepped in one call, optionally on several threads.
//!
//! Environments are independent (each owns its generator), so the results are identical to
//! stepping them one by one, for any thread count. Stepping on the calling thread (`threads` = 1,
//! or a batch of at most one run of 64) allocates nothing after the first step: outcomes are
//! written into the caller's buffers ([`BatchEnv::step_into`]) or the batch's outcome column
//! ([`BatchEnv::step`], allocated at the first), which [`BatchEnv::write_step`] gathers. A step
//! on several threads makes one small allocation per helper thread and one for their shared
//! record (the `share` module), whatever N.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

pub use crate::action_rows::ActionRows;
use crate::config::EnvConfig;
use crate::share::share_runs;
use multiversion::multiversion;

use crate::env::{Env, EnvView, Shared, StepOutcome};
use crate::group::{new_lane, reset_lane, step_group, GroupStep, LaneState, Record, WhenOver};
use crate::lanes::{F64x8, Real, V3};
use crate::metrics::EpisodeMetrics;
use crate::observation::OBS_DIM;
use crate::Vec3;

/// Environments one parallel task steps (whole lane groups; a batch of at most this many is
/// stepped on the calling thread).
const PAR_MIN_LEN: usize = 64;

/// What the batch does with an environment whose episode ended (Gymnasium's `AutoresetMode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoresetMode {
    /// The next `step` resets it and ignores its action (Gymnasium's default).
    NextStep,
    /// It is reset within the same step; the final observation is kept aside (stable-baselines3).
    SameStep,
    /// It is not reset; stepping it again is an error.
    Disabled,
}

impl AutoresetMode {
    /// Parses `next_step`, `same_step` or `disabled`.
    pub fn parse(name: &str) -> Result<Self, crate::ConfigError> {
        match name {
            "next_step" => Ok(Self::NextStep),
            "same_step" => Ok(Self::SameStep),
            "disabled" => Ok(Self::Disabled),
            other => Err(crate::ConfigError::new(
                "autoreset_mode",
                format!("{other:?}"),
                "one of: next_step, same_step, disabled",
            )),
        }
    }
}

/// Most threads of a dedicated pool (the `threads` argument of [`BatchEnv::new`] and of the
/// baselines' `ControllerBatch`).
///
/// A fixed bound, not one derived from this machine's core count, so that a setting valid on one
/// machine is valid on every other: 1024 is above the hardware threads of any current server
/// (oversubscribing further only adds context switches), while 1024 thread stacks (2 MiB of
/// address space each by default) still fit easily. rayon itself would silently cap a pool at
/// 65535 threads and try to start them all; a larger request is refused up front instead, with an
/// error that names the argument.
pub const MAX_THREADS: usize = 1024;

/// Checks a `threads` argument: 0 (rayon's global pool, every core), 1 (the calling thread) or
/// up to [`MAX_THREADS`] (a dedicated pool).
pub fn check_threads(threads: usize) -> Result<(), BatchError> {
    if threads <= MAX_THREADS {
        Ok(())
    } else {
        Err(BatchError::Threads { got: threads })
    }
}

/// The dedicated pool of `threads` (> 1) worker threads, or `None` for 0 (rayon's global pool)
/// and 1 (the calling thread). Fails with [`BatchError::Threads`] above [`MAX_THREADS`] and with
/// [`BatchError::ThreadPool`] when the system cannot start the threads (e.g. a process or
/// address-space limit); never panics.
pub fn thread_pool(threads: usize) -> Result<Option<rayon::ThreadPool>, BatchError> {
    check_threads(threads)?;
    if threads <= 1 {
        return Ok(None);
    }
    pool_or_error(rayon::ThreadPoolBuilder::new().num_threads(threads).build(), threads).map(Some)
}

/// rayon's result of building a pool of `threads` threads, its failure as
/// [`BatchError::ThreadPool`] (separate from [`thread_pool`] so that a test can build with a
/// spawn handler that fails).
fn pool_or_error(
    built: Result<rayon::ThreadPool, rayon::ThreadPoolBuildError>,
    threads: usize,
) -> Result<rayon::ThreadPool, BatchError> {
    built.map_err(|e| BatchError::ThreadPool { threads, reason: e.to_string() })
}

/// Errors of batched stepping and of setting up its threads.
#[derive(Clone, Debug, PartialEq)]
pub enum BatchError {
    /// A buffer has the wrong length.
    Shape {
        /// Argument name.
        name: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// Environment `index` was stepped after its episode ended with autoreset disabled. The step
    /// is refused before any environment moves: the batch is left as it was.
    EpisodeOver {
        /// Environment index (the first such).
        index: usize,
    },
    /// The `threads` argument is above [`MAX_THREADS`] (a bad value: Python's `ValueError`).
    Threads {
        /// The rejected thread count.
        got: usize,
    },
    /// The system could not start a dedicated pool of `threads` threads (a resource failure,
    /// not a bad value: Python's `RuntimeError`).
    ThreadPool {
        /// The requested thread count.
        threads: usize,
        /// rayon's description of the failure.
        reason: String,
    },
}

impl std::fmt::Display for BatchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BatchError::Shape { name, expected, got } => {
                write!(f, "`{name}` has {got} elements, expected {expected}")
            }
            BatchError::EpisodeOver { index } => {
                write!(f, "environment {index} was stepped after its episode ended (autoreset disabled): reset it first")
            }
            BatchError::Threads { got } => {
                let allowed =
                    format!("an integer in [0, {MAX_THREADS}] (0 = every core, 1 = the calling thread)");
                write!(f, "{}", crate::ConfigError::new("threads", got, allowed))
            }
            BatchError::ThreadPool { threads, reason } => write!(
                f,
                "could not start a pool of {threads} threads (`threads` = {threads}): {reason}; \
                 pass fewer threads, 0 (rayon's global pool) or 1 (the calling thread)"
            ),
        }
    }
}

impl std::error::Error for BatchError {}

/// A step's outcome as the batch's outputs hold it: the f32 reward and terms, the flags and the
/// termination code (half the bytes of the f64 [`StepOutcome`]; the outputs are f32).
#[derive(Clone, Copy, Debug)]
struct OutcomeRow {
    reward: f32,
    terms: [f32; 5],
    terminated: bool,
    truncated: bool,
    /// [`Termination::code`](crate::env::Termination::code).
    termination: u8,
}

impl OutcomeRow {
    #[cfg(test)]
    fn of(o: &StepOutcome) -> Self {
        OutcomeRow {
            reward: o.reward as f32,
            terms: o.terms.to_array().map(|v| v as f32),
            terminated: o.terminated,
            truncated: o.truncated,
            termination: crate::env::Termination::code(o.termination),
        }
    }
}

const NO_OUTCOME: OutcomeRow =
    OutcomeRow { reward: 0.0, terms: [0.0; 5], terminated: false, truncated: false, termination: 0 };

/// Environments per lane group of the batch: eight, one 512-bit register per value with AVX-512
/// and two 256-bit ones with AVX2 (the group's storage is one layout whatever the CPU).
const GROUP: usize = 8;

// A parallel run is whole lane groups.
const _: () = assert!(PAR_MIN_LEN.is_multiple_of(GROUP));

/// The batch's lane groups, [`GROUP`] environments each.
type GroupLanes = LaneState<F64x8>;

/// Bytes of the batch's state per environment: its record and its share of a lane group.
pub const STATE_BYTES_PER_ENV: usize = size_of::<Record>() + size_of::<GroupLanes>() / GROUP;

/// Writes environment `i`'s observation `obs` and its step's outcome `o` into row `i` of `out`.
#[inline(always)]
fn write_row(out: &mut StepBuffers<'_>, i: usize, obs: &[f32; OBS_DIM], o: &OutcomeRow) {
    out.obs[OBS_DIM * i..OBS_DIM * (i + 1)].copy_from_slice(obs);
    out.rewards[i] = o.reward;
    out.terminated[i] = o.terminated;
    out.truncated[i] = o.truncated;
    out.termination[i] = o.termination;
    out.reward_terms[5 * i..5 * (i + 1)].copy_from_slice(&o.terms);
}

/// The torque offsets (N·m; zero without `offsets`) of a group's `n` environments (rows
/// `first..first + n`), in lanes.
#[inline(always)]
fn group_offsets<L: Real>(offsets: Option<&[f64]>, first: usize, n: usize) -> V3<L> {
    let mut offset = [L::splat(0.0); 3];
    if let Some(o) = offsets {
        let rows = &o[3 * first..3 * (first + n)];
        for j in 0..n {
            for i in 0..3 {
                offset[i].set_lane(j, rows[3 * j + i]);
            }
        }
    }
    offset
}

/// The outcome rows of a group's step ([`OutcomeRow::of`] each stepped environment's outcome,
/// [`NO_OUTCOME`] for the others), converted from the verdicts' lanes.
#[inline(always)]
fn outcome_rows(step: &GroupStep<F64x8>, records: &[Record]) -> [OutcomeRow; GROUP] {
    let v = &step.verdicts;
    let (reward, terms) = (f32_lanes(v.reward), v.terms.map(f32_lanes));
    let mut rows = [NO_OUTCOME; GROUP];
    for (j, r) in records.iter().enumerate() {
        if step.stepped(j) {
            let code = v.code.lane(j) as u8;
            rows[j] = OutcomeRow {
                reward: reward[j],
                terms: [terms[0][j], terms[1][j], terms[2][j], terms[3][j], terms[4][j]],
                terminated: code != 0,
                truncated: r.ended && code == 0,
                termination: code,
            };
        }
    }
    rows
}

/// The lanes of `x` rounded to f32.
#[inline(always)]
fn f32_lanes(x: F64x8) -> [f32; GROUP] {
    let mut out = [0.0; GROUP];
    for (o, v) in out.iter_mut().zip(x.0) {
        *o = v as f32;
    }
    out
}

/// Steps independent environments (each with its own configuration's `dt_s`; all must share it)
/// in lane groups of eight ([`WIDTH`](crate::lanes::WIDTH)), as [`Env::step`] steps each alone,
/// bit for bit: `actions[i]` and `offsets_nm[i]` for `envs[i]`, its outcome into `outcomes[i]`
/// (`None` where its episode was already over: that environment is left as it is). For loops
/// that keep their own environments, such as the closed-loop evaluation of a controller over
/// several episodes.
///
/// Runtime-dispatched like the batch ([`BatchEnv`]). Panics if the slices' lengths differ.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
pub fn step_lanes(
    envs: &mut [Env],
    actions: &[Vec3],
    offsets_nm: &[Vec3],
    outcomes: &mut [Option<StepOutcome>],
) {
    assert!(
        envs.len() == actions.len() && envs.len() == offsets_nm.len() && envs.len() == outcomes.len(),
        "step_lanes: one action, offset and outcome per environment"
    );
    // Groups of eight whatever the instruction set: the closed loop measured about 10 % more CPU
    // time with groups of four on AVX2 (docs/performance.md).
    step_lanes_in::<8, F64x8>(envs, actions, offsets_nm, outcomes);
}

/// [`step_lanes`] in groups over lanes of `L`: the environments of a group gathered into lanes,
/// stepped as the batch's groups are ([`step_group`]), and scattered back; a group whose
/// environments do not share one configuration is stepped one by one (the same bits).
#[inline(always)]
fn step_lanes_in<const W: usize, L: Real>(
    envs: &mut [Env],
    actions: &[Vec3],
    offsets_nm: &[Vec3],
    outcomes: &mut [Option<StepOutcome>],
) {
    for (g, group) in envs.chunks_mut(L::LANES).enumerate() {
        let first = g * L::LANES;
        let shared = Arc::clone(group[0].shared());
        // Not a closure: LLVM left such closures out of line, outside the `multiversion` clone.
        let mut one_configuration = true;
        for env in group.iter() {
            one_configuration &= Arc::ptr_eq(env.config(), &shared.config);
        }
        if !one_configuration {
            for (j, env) in group.iter_mut().enumerate() {
                outcomes[first + j] = env.step(&actions[first + j], &offsets_nm[first + j]).ok();
            }
            continue;
        }
        // Lanes past a short group repeat its first environment (finite values, not stepped).
        let mut lanes = LaneState::<L>::empty();
        lanes.fill_from(group.len(), group[0].lanes());
        let zeros = [L::splat(0.0); 3];
        let (mut action, mut offset) = (zeros, zeros);
        for (j, env) in group.iter_mut().enumerate() {
            lanes.set_lane(j, env.lanes());
            for i in 0..3 {
                action[i].set_lane(j, actions[first + j][i]);
                offset[i].set_lane(j, offsets_nm[first + j][i]);
            }
        }
        let step = match step_group::<W, L, _>(&shared, &mut lanes, group, &action, &offset, WhenOver::Skip) {
            Ok(step) => step,
            Err(_) => unreachable!("skipped, never refused"),
        };
        for (j, env) in group.iter_mut().enumerate() {
            lanes.store_step(j, env.lanes_mut());
            outcomes[first + j] =
                step.stepped(j).then(|| StepOutcome::of(&step.verdicts.lane(j), env.is_done()));
        }
    }
}

/// Steps a run of the batch's groups (environment `first` onwards: `lanes` and their `records`)
/// and writes each environment's row into `out` (its rows start at 0). `final_obs` holds the
/// run's rows of the final observations in same-step mode and is empty in the others.
///
/// Compiled for AVX-512, AVX2 + FMA and SSE4.1 and selected at run time for the CPU
/// (`multiversion`; the baseline x86-64 build otherwise), so that a wheel built for any x86-64
/// uses the widest vectors it finds. Every clone computes the same bits ([`crate::lanes`]).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
#[allow(clippy::too_many_arguments)]
fn step_run<'a, 'b>(
    shared: &Shared,
    lanes: &mut [GroupLanes],
    records: &mut [Record],
    final_obs: &mut [[f32; OBS_DIM]],
    first: usize,
    actions: ActionRows<'b>,
    offsets: Option<&[f64]>,
    mode: AutoresetMode,
    out: StepRows<'a>,
) -> Result<(), usize> {
    step_run_in(shared, lanes, records, final_obs, first, actions, offsets, mode, out)
}

/// [`step_run`]'s body, in the calling clone's instruction set.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step_run_in<'a>(
    shared: &Shared,
    lanes: &mut [GroupLanes],
    records: &mut [Record],
    final_obs: &mut [[f32; OBS_DIM]],
    first: usize,
    actions: ActionRows<'_>,
    offsets: Option<&[f64]>,
    mode: AutoresetMode,
    mut out: StepRows<'a>,
) -> Result<(), usize> {
    let when_over = if mode == AutoresetMode::NextStep { WhenOver::Reset } else { WhenOver::Refuse };
    let mut final_groups = final_obs.chunks_mut(GROUP);
    for (g, (group, records)) in lanes.iter_mut().zip(records.chunks_mut(GROUP)).enumerate() {
        let base = g * GROUP;
        let n = records.len();
        let (action, offset) = (actions.lanes(first + base, n), group_offsets(offsets, first + base, n));
        let step = step_group::<GROUP, F64x8, _>(shared, group, records, &action, &offset, when_over)
            .map_err(|j| first + base + j)?;
        let rows = outcome_rows(&step, records);
        // Same-step mode: an ended episode's observation is kept aside and the environment reset.
        if let Some(finals) = final_groups.next() {
            for (j, r) in records.iter_mut().enumerate() {
                if r.ended {
                    finals[j] = r.obs;
                    reset_lane(shared, group, r, j, None);
                }
            }
        }
        // Each group's rows right after its step, while its records are in cache.
        match &mut out {
            StepRows::Buffers(out) => {
                for (j, r) in records.iter().enumerate() {
                    write_row(out, base + j, &r.obs, &rows[j]);
                }
            }
            StepRows::Kept(column) => {
                column[base..base + records.len()].copy_from_slice(&rows[..records.len()]);
            }
        }
    }
    Ok(())
}

/// Where a run of slots leaves its step's results: the caller's buffers ([`BatchEnv::step_into`])
/// or the batch's outcome column ([`BatchEnv::step`]; the observations stay in the environments,
/// [`BatchEnv::write_step`] gathers both).
enum StepRows<'a> {
    Buffers(StepBuffers<'a>),
    Kept(&'a mut [OutcomeRow]),
}

/// Contiguous output buffers of one batched step (row i belongs to environment i).
pub struct StepBuffers<'a> {
    /// Observations, N×[`OBS_DIM`].
    pub obs: &'a mut [f32],
    /// Rewards, N.
    pub rewards: &'a mut [f32],
    /// Terminated flags, N.
    pub terminated: &'a mut [bool],
    /// Truncated flags, N.
    pub truncated: &'a mut [bool],
    /// Reward terms, N×5 in the order of [`crate::reward::RewardTerms::NAMES`].
    pub reward_terms: &'a mut [f32],
    /// Termination codes, N ([`Termination::code`](crate::env::Termination::code)).
    pub termination: &'a mut [u8],
}

/// Checks that every buffer of `out` has the rows of `n` environments.
fn check_buffers(out: &StepBuffers<'_>, n: usize) -> Result<(), BatchError> {
    let check = |name: &'static str, got: usize, expected: usize| {
        if got == expected {
            Ok(())
        } else {
            Err(BatchError::Shape { name, expected, got })
        }
    };
    check("obs", out.obs.len(), n * OBS_DIM)?;
    check("rewards", out.rewards.len(), n)?;
    check("terminated", out.terminated.len(), n)?;
    check("truncated", out.truncated.len(), n)?;
    check("reward_terms", out.reward_terms.len(), 5 * n)?;
    check("termination", out.termination.len(), n)
}

/// N environments sharing one configuration.
#[derive(Clone, Debug)]
pub struct BatchEnv {
    shared: Arc<Shared>,
    /// The environments' lanes, group g holding environments [`GROUP`]·g onwards (the last group's
    /// lanes past the batch hold a copy of its lane 0 and are never stepped).
    lanes: Vec<GroupLanes>,
    /// The environments' records, row i for environment i.
    records: Vec<Record>,
    /// The observations that ended the episodes of the last step, row i for environment i where
    /// its slot `ended` (same-step mode; empty in the others, which keep no final observation).
    final_obs: Vec<[f32; OBS_DIM]>,
    /// The outcomes of the last [`BatchEnv::step`], row i for environment i: empty until the first
    /// such step (a batch stepped only with [`BatchEnv::step_into`] never holds them).
    outcomes: Vec<OutcomeRow>,
    mode: AutoresetMode,
    pool: Option<Arc<rayon::ThreadPool>>,
    threads: usize,
}

impl BatchEnv {
    /// N environments; environment i is seeded with `seed + i`. `threads` = 1 steps them on the
    /// calling thread, 0 uses every core, 1 < k <= [`MAX_THREADS`] a dedicated pool of k threads.
    /// `config` must be valid (see [`Env::new`]).
    ///
    /// Fails with [`BatchError::Threads`] for `threads` above [`MAX_THREADS`] and with
    /// [`BatchError::ThreadPool`] when the system cannot start the pool's threads.
    pub fn new(
        config: Arc<EnvConfig>,
        n: usize,
        seed: u64,
        mode: AutoresetMode,
        threads: usize,
    ) -> Result<Self, BatchError> {
        let pool = thread_pool(threads)?.map(Arc::new);
        // One copy of the configuration's derived constants for all (`Env::new` makes one each).
        let shared = Arc::new(Shared::new(config));
        let mut lanes = Vec::with_capacity(n.div_ceil(GROUP));
        let mut records = Vec::with_capacity(n);
        for g in 0..n.div_ceil(GROUP) {
            let mut group = GroupLanes::empty();
            for j in 0..GROUP.min(n - g * GROUP) {
                let i = g * GROUP + j;
                records.push(new_lane(&shared, &mut group, j, seed.wrapping_add(i as u64)));
            }
            // Lanes without an environment repeat lane 0 (finite values; never stepped).
            group.fill_from(GROUP.min(n - g * GROUP), &group.lane(0));
            lanes.push(group);
        }
        let final_obs = if mode == AutoresetMode::SameStep { vec![[0.0; OBS_DIM]; n] } else { Vec::new() };
        Ok(Self { shared, lanes, records, final_obs, outcomes: Vec::new(), mode, pool, threads })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// True when the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Thread setting given at construction.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The autoreset mode.
    pub fn autoreset_mode(&self) -> AutoresetMode {
        self.mode
    }

    /// Environment `i`'s queries. Panics if `i >= len()`.
    pub fn env(&self, i: usize) -> EnvView<'_, F64x8> {
        EnvView::new(&self.shared, &self.lanes[i / GROUP], &self.records[i], i % GROUP)
    }

    /// Resets every environment; with `seed`, environment i is reseeded with `seed + i`.
    pub fn reset(&mut self, seed: Option<u64>) {
        for i in 0..self.records.len() {
            self.reset_one(i, seed.map(|s| s.wrapping_add(i as u64)));
        }
    }

    /// Resets environment `i` (optionally reseeding it). Panics if `i >= len()`.
    pub fn reset_one(&mut self, i: usize, seed: Option<u64>) {
        let record = &mut self.records[i];
        reset_lane(&self.shared, &mut self.lanes[i / GROUP], record, i % GROUP, seed);
        (record.ended, record.was_reset) = (false, false);
        if let Some(outcome) = self.outcomes.get_mut(i) {
            *outcome = NO_OUTCOME;
        }
    }

    /// Steps every environment with normalized actions (N×3) and optional torque offsets (N×3, N·m).
    /// The results stay in the batch ([`BatchEnv::write_step`] gathers them); [`BatchEnv::step_into`]
    /// writes them into the caller's buffers as it goes.
    pub fn step(&mut self, actions: &[f64], offsets: Option<&[f64]>) -> Result<(), BatchError> {
        self.step_rows(ActionRows::f64(actions), offsets)
    }

    /// [`BatchEnv::step`] with the actions as [`ActionRows`] (float32 or float64, clipped or not).
    pub fn step_rows(&mut self, actions: ActionRows<'_>, offsets: Option<&[f64]>) -> Result<(), BatchError> {
        self.check_inputs(actions, offsets)?;
        // The outcome column, at the first such step (the only allocation of the batch's steps).
        self.outcomes.resize(self.records.len(), NO_OUTCOME);
        let mut outcomes = std::mem::take(&mut self.outcomes);
        let result = self.run(actions, offsets, StepRows::Kept(&mut outcomes));
        self.outcomes = outcomes;
        result
    }

    /// [`BatchEnv::step`], with each environment reading its row of `actions` (float32 or float64,
    /// [`ActionRows`]) and writing its rows of `out` right after its step, on the thread that
    /// stepped it (no conversion before, no serial gather afterwards).
    pub fn step_into(
        &mut self,
        actions: ActionRows<'_>,
        offsets: Option<&[f64]>,
        out: StepBuffers<'_>,
    ) -> Result<(), BatchError> {
        self.check_inputs(actions, offsets)?;
        check_buffers(&out, self.records.len())?;
        // The outcomes are the caller's now: the column (if any) holds no step's any more.
        self.outcomes.clear();
        self.run(actions, offsets, StepRows::Buffers(out))
    }

    /// Checks that `actions` (and `offsets`, if given) hold N×3 values, naming the argument.
    pub fn check_inputs(&self, actions: ActionRows<'_>, offsets: Option<&[f64]>) -> Result<(), BatchError> {
        let n = self.records.len();
        if actions.len() != 3 * n {
            return Err(BatchError::Shape { name: "actions", expected: 3 * n, got: actions.len() });
        }
        if let Some(o) = offsets {
            if o.len() != 3 * n {
                return Err(BatchError::Shape { name: "offsets", expected: 3 * n, got: o.len() });
            }
        }
        Ok(())
    }

    /// Steps the slots in runs of [`PAR_MIN_LEN`] (one parallel task each) or all on the calling
    /// thread (`threads` = 1, or a batch of at most one run: the hand-off to the pool would cost
    /// more than it saves; the results are the same).
    fn run(
        &mut self,
        actions: ActionRows<'_>,
        offsets: Option<&[f64]>,
        out: StepRows<'_>,
    ) -> Result<(), BatchError> {
        let mode = self.mode;
        if mode == AutoresetMode::Disabled {
            // Refuse the whole step before anything moves (one flag per environment), so that an
            // error never leaves the batch half stepped, whatever the thread count.
            if let Some(index) = self.records.iter().position(|r| r.done) {
                return Err(BatchError::EpisodeOver { index });
            }
        }
        let serial = self.threads == 1 || self.records.len() <= PAR_MIN_LEN;
        let shared = &*self.shared;
        let (lanes, records, final_obs) = (&mut self.lanes, &mut self.records, &mut self.final_obs);
        let result = if serial {
            step_run(shared, lanes, records, final_obs, 0, actions, offsets, mode, out)
        } else {
            let pool = self.pool.as_deref();
            type Run<'r> = ((&'r mut [GroupLanes], &'r mut [Record]), &'r mut [[f32; OBS_DIM]]);
            let step = |(c, ((lanes, records), finals)): (usize, Run<'_>), rows: StepRows<'_>| {
                step_run(shared, lanes, records, finals, c * PAR_MIN_LEN, actions, offsets, mode, rows)
            };
            // Each run's rows of the final observations (empty slices outside same-step mode).
            let mut final_runs = final_obs.chunks_mut(PAR_MIN_LEN);
            let with_finals = lanes
                .chunks_mut(PAR_MIN_LEN / GROUP)
                .zip(records.chunks_mut(PAR_MIN_LEN))
                .map(move |run| (run, final_runs.next().unwrap_or_default()));
            match out {
                StepRows::Kept(column) => {
                    let runs = with_finals.zip(column.chunks_mut(PAR_MIN_LEN)).enumerate();
                    share_runs(pool, runs, |(c, (run, rows))| step((c, run), StepRows::Kept(rows)))
                }
                StepRows::Buffers(out) => {
                    let runs = with_finals
                        .zip(out.obs.chunks_mut(PAR_MIN_LEN * OBS_DIM))
                        .zip(out.rewards.chunks_mut(PAR_MIN_LEN))
                        .zip(out.terminated.chunks_mut(PAR_MIN_LEN))
                        .zip(out.truncated.chunks_mut(PAR_MIN_LEN))
                        .zip(out.reward_terms.chunks_mut(PAR_MIN_LEN * 5))
                        .zip(out.termination.chunks_mut(PAR_MIN_LEN))
                        .enumerate();
                    share_runs(
                        pool,
                        runs,
                        |(
                            c,
                            ((((((run, obs), rewards), terminated), truncated), reward_terms), termination),
                        )| {
                            let rows = StepBuffers {
                                obs,
                                rewards,
                                terminated,
                                truncated,
                                reward_terms,
                                termination,
                            };
                            step((c, run), StepRows::Buffers(rows))
                        },
                    )
                }
            }
        };
        result.map_err(|index| BatchError::EpisodeOver { index })
    }

    /// Calls `f` on consecutive row ranges that cover `0..len()` once each, on the threads the
    /// batch steps on (`share_runs`: the calling thread and the pool's, rayon's global pool for
    /// `threads` = 0) in ranges of `rows_per_task` rows (the last one shorter; 0 counts as 1), or
    /// once with `0..len()` on the calling thread where the batch steps serially (`threads` = 1)
    /// or the rows make one range (no hand-off to the pool for work it would not split).
    ///
    /// For per-environment side work of a step that should scale with the threads as the step
    /// does, such as zero-filling the rows of a caller's output buffers (the Python binding's
    /// info columns), instead of doing it on the calling thread alone. A panic in `f` propagates.
    pub fn for_each_row_range(&self, rows_per_task: usize, f: impl Fn(std::ops::Range<usize>) + Sync) {
        let n = self.records.len();
        let per = rows_per_task.max(1);
        if self.threads == 1 || n <= per {
            f(0..n);
            return;
        }
        let ranges = (0..n.div_ceil(per)).map(|t| t * per..n.min((t + 1) * per));
        // `f` reports no error, so neither does `share_runs`.
        let _ = share_runs(self.pool.as_deref(), ranges, |rows| {
            f(rows);
            Ok(())
        });
    }

    /// Copies the current observations into `out` (N×[`OBS_DIM`]).
    pub fn write_observations(&self, out: &mut [f32]) -> Result<(), BatchError> {
        let expected = self.records.len() * OBS_DIM;
        if out.len() != expected {
            return Err(BatchError::Shape { name: "obs", expected, got: out.len() });
        }
        for (r, row) in self.records.iter().zip(out.chunks_exact_mut(OBS_DIM)) {
            row.copy_from_slice(&r.obs);
        }
        Ok(())
    }

    /// Gathers the results of the last [`BatchEnv::step`] into contiguous buffers: the current
    /// observations and the step's outcome rows (after a reset, or a [`BatchEnv::step_into`] that
    /// wrote its rows to its own buffers, those of no step: zero reward, no flags).
    pub fn write_step(&self, mut out: StepBuffers<'_>) -> Result<(), BatchError> {
        check_buffers(&out, self.records.len())?;
        for (i, r) in self.records.iter().enumerate() {
            write_row(&mut out, i, &r.obs, self.outcomes.get(i).unwrap_or(&NO_OUTCOME));
        }
        Ok(())
    }

    /// The observation that ended the episode of environment `i` in the last step (same-step mode
    /// only: the environment itself already shows the first observation of the next episode).
    /// Panics if `i >= len()`.
    pub fn final_observation(&self, i: usize) -> Option<&[f32; OBS_DIM]> {
        let ended = self.records[i].ended;
        (ended && self.mode == AutoresetMode::SameStep).then(|| &self.final_obs[i])
    }

    /// Metrics of the episode of environment `i` that ended in the last step. Panics if
    /// `i >= len()`.
    pub fn final_metrics(&self, i: usize) -> Option<EpisodeMetrics> {
        if self.records[i].ended {
            self.env(i).last_episode_metrics()
        } else {
            None
        }
    }

    /// Environment `i` was reset by the last step instead of stepped (next-step mode). Panics if
    /// `i >= len()`.
    pub fn was_reset(&self, i: usize) -> bool {
        self.records[i].was_reset
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_counts_above_the_maximum_are_refused_by_name() {
        let config = Arc::new(EnvConfig::preset("nominal").unwrap());
        for threads in [MAX_THREADS + 1, usize::MAX] {
            let err = BatchEnv::new(Arc::clone(&config), 2, 0, AutoresetMode::NextStep, threads).unwrap_err();
            assert_eq!(err, BatchError::Threads { got: threads });
            assert_eq!(
                err.to_string(),
                format!("invalid `threads` = {threads}: allowed an integer in [0, 1024] (0 = every core, 1 = the calling thread)")
            );
        }
        for threads in [0, 1, 2] {
            let batch = BatchEnv::new(Arc::clone(&config), 2, 0, AutoresetMode::NextStep, threads).unwrap();
            assert_eq!(batch.threads(), threads);
        }
        assert!(thread_pool(1).unwrap().is_none());
        assert_eq!(thread_pool(3).unwrap().unwrap().current_num_threads(), 3);
    }

    #[test]
    fn row_ranges_cover_every_row_once() {
        use std::sync::Mutex;
        let config = Arc::new(EnvConfig::preset("nominal").unwrap());
        // (n, threads, rows per task, ranges expected)
        for (n, threads, per, tasks) in [
            (10, 1, 3, 1),
            (10, 2, 3, 4),
            (10, 3, 3, 4),
            (10, 0, 3, 4),
            (9, 2, 3, 3),
            (10, 2, 10, 1),
            (10, 2, 64, 1),
            (3, 2, 0, 3),
        ] {
            let batch = BatchEnv::new(Arc::clone(&config), n, 0, AutoresetMode::NextStep, threads).unwrap();
            let seen = Mutex::new(Vec::new());
            batch.for_each_row_range(per, |rows| seen.lock().unwrap().push(rows));
            let mut seen = seen.into_inner().unwrap();
            seen.sort_by_key(|rows| rows.start);
            let step = if tasks == 1 { n } else { per.max(1) };
            let expected: Vec<_> = (0..tasks).map(|t| t * step..n.min((t + 1) * step)).collect();
            assert_eq!(seen, expected, "n = {n}, threads = {threads}, rows per task = {per}");
        }
    }

    #[test]
    fn a_pool_that_cannot_start_is_an_error_not_a_panic() {
        let refuse = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .spawn_handler(|_| Err(std::io::Error::other("no more threads (test)")));
        let err = pool_or_error(refuse.build(), 4).unwrap_err();
        let BatchError::ThreadPool { threads: 4, ref reason } = err else { panic!("{err:?}") };
        assert!(reason.contains("no more threads (test)"), "{reason}");
        assert!(err.to_string().starts_with("could not start a pool of 4 threads (`threads` = 4)"), "{err}");
    }

    /// `step_lanes` gathers single environments into groups of any width: groups of four and of
    /// eight, in the baseline instruction set, against lone environments, bit for bit. The
    /// episodes end at one horizon and only some are reset, so groups mix stepped lanes with
    /// lanes that are over (and the last group of 21 environments is short for both widths).
    #[test]
    fn groups_of_four_and_of_eight_give_each_environment_its_lone_bits() {
        // A Lissajous reference as well: its references are sampled per environment and
        // gathered into the group's lanes (the presets' multi-sines are sampled in lanes).
        let lissajous = r#"{"kind": "lissajous", "amplitude_rad": [0.5, 0.5, 0.5], "base_frequency_hz": 0.1,
            "frequency_ratio": [1, 1, 30]}"#;
        for preset in ["uncertain", "stress", "noisy", "uncertain+lissajous"] {
            let mut config = EnvConfig::preset(preset.trim_end_matches("+lissajous")).unwrap();
            if preset.ends_with("+lissajous") {
                config.trajectory = serde_json::from_str(lissajous).unwrap();
            }
            config.horizon_steps = 40;
            let config = Arc::new(config);
            let n = 21;
            let envs = || (0..n).map(|i| Env::new(Arc::clone(&config), 500 + i as u64)).collect::<Vec<_>>();
            let (mut lone, mut four, mut eight) = (envs(), envs(), envs());
            let (mut out4, mut out8) = (vec![None; n], vec![None; n]);
            let offsets = vec![Vec3::new(0.01, -0.02, 0.0); n];
            for step in 0..150u32 {
                let actions: Vec<Vec3> = (0..n)
                    .map(|i| {
                        let x = f64::from(step * 31 + i as u32 * 17 % 23) * 0.37;
                        Vec3::new(x.sin(), (1.3 * x).cos(), 0.5 * (0.7 * x).sin())
                    })
                    .collect();
                step_lanes_in::<4, crate::lanes::F64x4>(&mut four, &actions, &offsets, &mut out4);
                step_lanes_in::<8, F64x8>(&mut eight, &actions, &offsets, &mut out8);
                for i in 0..n {
                    let expected = lone[i].step(&actions[i], &offsets[i]).ok();
                    for (width, env, got) in [(4, &four[i], out4[i]), (8, &eight[i], out8[i])] {
                        let at = format!("{preset}, width {width}, step {step}, environment {i}");
                        assert_eq!(format!("{got:?}"), format!("{expected:?}"), "{at}: outcome");
                        let bits = |o: &[f32; OBS_DIM]| o.map(f32::to_bits);
                        assert_eq!(bits(env.observation()), bits(lone[i].observation()), "{at}: observation");
                        let state = |e: &Env| [e.state().q, e.state().qd, e.state().actuator_torque];
                        for (a, b) in state(env).iter().zip(state(&lone[i])) {
                            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{at}: plant state");
                        }
                    }
                }
                // A third of the ended episodes start again; the others stay over.
                let restart: Vec<usize> = (0..n).filter(|i| i % 3 == 0 && lone[*i].is_done()).collect();
                for i in restart {
                    let seed = Some(u64::from(step) * 100 + i as u64);
                    for env in [&mut lone[i], &mut four[i], &mut eight[i]] {
                        env.reset(seed);
                    }
                }
            }
            assert!(lone.iter().any(Env::is_done) && lone.iter().any(|e| !e.is_done()));
        }
    }

    /// `step_lanes`' environments need not share a configuration: a group of environments of
    /// three configurations (observation scales, trajectory, scenario differ) steps each as alone,
    /// bit for bit (its references and observations are then made per environment).
    #[test]
    fn groups_of_mixed_configurations_step_as_lone_environments() {
        let mut scaled = EnvConfig::preset("uncertain").unwrap();
        scaled.observation.angle_rad = 0.5;
        scaled.observation.rate_rad_s = 3.0;
        // Another nominal friction model too: a group's lanes then take their own nominal values.
        let nominal = &mut scaled.scenario.nominal;
        nominal.viscous_nms_per_rad = nominal.viscous_nms_per_rad.map(|b| b * 1.5);
        nominal.coulomb_nm = nominal.coulomb_nm.map(|c| c * 0.7);
        nominal.coulomb_velocity_rad_s *= 2.5;
        let configs: Vec<Arc<EnvConfig>> =
            [EnvConfig::preset("uncertain").unwrap(), scaled, EnvConfig::preset("noisy").unwrap()]
                .into_iter()
                .map(|mut c| {
                    c.horizon_steps = 60;
                    Arc::new(c)
                })
                .collect();
        let n = 11;
        let envs =
            || (0..n).map(|i| Env::new(Arc::clone(&configs[i % 3]), 70 + i as u64)).collect::<Vec<_>>();
        let (mut lone, mut grouped) = (envs(), envs());
        let mut outcomes = vec![None; n];
        let offsets = vec![Vec3::zeros(); n];
        for step in 0..100u32 {
            let actions: Vec<Vec3> =
                (0..n).map(|i| Vec3::repeat((f64::from(step) * 0.1 + i as f64).sin() * 0.8)).collect();
            step_lanes_in::<8, F64x8>(&mut grouped, &actions, &offsets, &mut outcomes);
            for i in 0..n {
                let expected = lone[i].step(&actions[i], &offsets[i]).ok();
                let at = format!("step {step}, environment {i}");
                assert_eq!(format!("{:?}", outcomes[i]), format!("{expected:?}"), "{at}: outcome");
                let bits = |o: &[f32; OBS_DIM]| o.map(f32::to_bits);
                assert_eq!(bits(grouped[i].observation()), bits(lone[i].observation()), "{at}: observation");
            }
        }
    }

    /// The batch's run of groups (`step_run_in`, in the baseline instruction set) against lone
    /// environments in next-step autoreset mode, bit for bit; environment i starts a new episode
    /// at step i, so the episodes end (and the next steps reset them) at different steps, and the
    /// last of the three groups of 21 environments is short.
    #[test]
    fn runs_of_groups_step_as_lone_environments() {
        let mut config = EnvConfig::preset("uncertain").unwrap();
        config.horizon_steps = 30;
        let config = Arc::new(config);
        let n = 21;
        let action = |step: u32, i: usize| {
            let x = f64::from(step * 7 + i as u32 * 13 % 19) * 0.41;
            Vec3::new(x.cos(), (0.9 * x).sin(), -0.3 * x.sin())
        };
        let mut lone: Vec<Env> = (0..n).map(|i| Env::new(Arc::clone(&config), 900 + i as u64)).collect();
        let mut batch = BatchEnv::new(Arc::clone(&config), n, 900, AutoresetMode::NextStep, 1).unwrap();
        let mut reset_steps = std::collections::BTreeSet::new();
        let mut out = vec![NO_OUTCOME; n];
        for step in 0..90u32 {
            // Environment `step` starts a new episode before this step (in both), so that the
            // episodes end at different steps.
            if let Some(i) = Some(step as usize).filter(|&i| i < n) {
                lone[i].reset(None);
                batch.reset_one(i, None);
            }
            let actions: Vec<f64> = (0..n).flat_map(|i| action(step, i).as_slice().to_vec()).collect();
            let rows = ActionRows::f64(&actions);
            let shared = Arc::clone(&batch.shared);
            step_run_in(
                &shared,
                &mut batch.lanes,
                &mut batch.records,
                &mut [],
                0,
                rows,
                None,
                AutoresetMode::NextStep,
                StepRows::Kept(&mut out),
            )
            .unwrap();
            for (i, env) in lone.iter_mut().enumerate() {
                let (reset, outcome) = if env.is_done() {
                    env.reset(None);
                    reset_steps.insert(step);
                    (true, NO_OUTCOME)
                } else {
                    (false, OutcomeRow::of(&env.step(&action(step, i), &Vec3::zeros()).unwrap()))
                };
                let at = format!("step {step}, environment {i}");
                assert_eq!(batch.was_reset(i), reset, "{at}: reset");
                assert_eq!(format!("{:?}", out[i]), format!("{outcome:?}"), "{at}: outcome");
                let bits = |o: &[f32; OBS_DIM]| o.map(f32::to_bits);
                assert_eq!(bits(batch.env(i).observation()), bits(env.observation()), "{at}: observation");
                assert_eq!(batch.env(i).state().q.map(f64::to_bits), env.state().q.map(f64::to_bits), "{at}");
            }
        }
        assert!(reset_steps.len() > 10, "resets at steps {reset_steps:?}");
    }
}
