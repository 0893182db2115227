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

use crate::env::{Env, EpisodeOver, PlantInput, Shared, StepOutcome, Termination};
use crate::lanes::{F64x4, F64x8, Real, V3};
use crate::metrics::EpisodeMetrics;
use crate::observation::{encode_inputs, encode_lanes, round_lanes, write_lane, ObservationInputs, OBS_DIM};
use crate::plant::{advance_lanes, substep_count, substep_demand_lanes, ParamLanes, PlantLanes};
use crate::trajectory::{MultiSineLanes, ReferenceLanes, Trajectory, TrajectorySpec};
use crate::verdict::{verdict_lanes, Verdict, VerdictInputs, VerdictLanes};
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

/// An environment of the batch and what the last step did to it (its outcome row is the caller's
/// buffers' or the batch's outcome column, [`StepRows`]).
#[derive(Clone, Debug)]
pub(crate) struct Slot {
    env: Env,
    /// An episode ended in this step: its metrics are the environment's
    /// [`Env::last_episode_metrics`] (kept through the same-step reset), and in same-step mode
    /// its last observation is the batch's `final_obs` row.
    ended: bool,
    /// This step reset the environment instead of stepping it (next-step autoreset).
    was_reset: bool,
}

/// A step's outcome as the batch's outputs hold it: the f32 reward and terms, the flags and the
/// termination code (half the bytes of the f64 [`StepOutcome`]; the outputs are f32).
#[derive(Clone, Copy, Debug)]
struct OutcomeRow {
    reward: f32,
    terms: [f32; 5],
    terminated: bool,
    truncated: bool,
    /// [`Termination::code`].
    termination: u8,
}

impl OutcomeRow {
    fn of(o: &StepOutcome) -> Self {
        OutcomeRow {
            reward: o.reward as f32,
            terms: o.terms.to_array().map(|v| v as f32),
            terminated: o.terminated,
            truncated: o.truncated,
            termination: Termination::code(o.termination),
        }
    }
}

const NO_OUTCOME: OutcomeRow =
    OutcomeRow { reward: 0.0, terms: [0.0; 5], terminated: false, truncated: false, termination: 0 };

impl Slot {
    fn new(env: Env) -> Self {
        Slot { env, ended: false, was_reset: false }
    }

    /// Forgets the results of the last step.
    fn clear(&mut self) {
        self.ended = false;
        self.was_reset = false;
    }

    /// The first half of a step: resets the environment where its episode is over in next-step
    /// mode (`None`: nothing to integrate, the step's outcome is [`NO_OUTCOME`]), else the plant's
    /// inputs ([`Env::begin_step`]). (In same-step mode an episode never stays over, so only a
    /// disabled autoreset reports [`EpisodeOver`].)
    #[inline(always)]
    fn begin(
        &mut self,
        action: &Vec3,
        offset: &Vec3,
        mode: AutoresetMode,
    ) -> Result<Option<PlantInput>, EpisodeOver> {
        self.ended = false;
        self.was_reset = false;
        if self.env.is_done() && mode == AutoresetMode::NextStep {
            self.env.reset(None);
            self.was_reset = true;
            return Ok(None);
        }
        self.env.begin_step(action, offset).map(Some)
    }

    /// The second half of a step up to the observation, after the plant was advanced with
    /// `input` and the step judged (`verdict`, the group's lane of this environment): the step's
    /// outcome and the measured angles and rates its observation is made of
    /// ([`Env::finish_judged_step`]; the group encodes its observations together).
    #[inline(always)]
    fn finish(
        &mut self,
        action: &Vec3,
        input: &PlantInput,
        verdict: &Verdict,
    ) -> (OutcomeRow, Option<(Vec3, Vec3)>) {
        let (outcome, measured) = self.env.finish_judged_step(action, input, verdict);
        self.ended = outcome.terminated || outcome.truncated;
        (OutcomeRow::of(&outcome), measured)
    }

    /// After the step's observation was written: in same-step mode (`final_obs`, this slot's row
    /// of the batch's final observations; `None` in the others) an ended episode's observation is
    /// kept there and the environment reset.
    #[inline(always)]
    fn end_episode(&mut self, final_obs: Option<&mut [f32; OBS_DIM]>) {
        if let (true, Some(row)) = (self.ended, final_obs) {
            *row = *self.env.observation();
            self.env.reset(None);
        }
    }

    /// Writes this slot's observation and the step's outcome `o` into row `i` of the buffers.
    #[inline]
    fn write_row(&self, out: &mut StepBuffers<'_>, i: usize, o: &OutcomeRow) {
        out.obs[OBS_DIM * i..OBS_DIM * (i + 1)].copy_from_slice(self.env.observation());
        out.rewards[i] = o.reward;
        out.terminated[i] = o.terminated;
        out.truncated[i] = o.truncated;
        out.termination[i] = o.termination;
        out.reward_terms[5 * i..5 * (i + 1)].copy_from_slice(&o.terms);
    }
}

/// Steps one lane group (at most `W` slots, the first of them environment `first`): each
/// environment's step up to the plant, the plants of the group integrated together in
/// [`advance_lanes`] over lanes of `L` (`L::LANES == W`), then each environment's step after the
/// plant. Returns the outcomes of the group's steps ([`NO_OUTCOME`] for a reset), or the index of
/// an environment stepped after its episode ended (autoreset disabled).
///
/// Lanes of environments that were reset instead of stepped, and the lanes past the end of a
/// short group, carry a copy of a stepped lane with zero substeps (left unchanged, discarded).
#[inline(always)]
fn step_group<const W: usize, L: Real>(
    group: &mut [Slot],
    final_obs: &mut [[f32; OBS_DIM]],
    first: usize,
    actions: ActionRows<'_>,
    offsets: Option<&[f64]>,
    mode: AutoresetMode,
) -> Result<[OutcomeRow; W], usize> {
    let row = |v: &[f64], i: usize| Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    let mut inputs: [Option<PlantInput>; W] = [None; W];
    let mut group_actions = [Vec3::zeros(); W];
    for (j, slot) in group.iter_mut().enumerate() {
        let i = first + j;
        let offset = offsets.map_or(Vec3::zeros(), |o| row(o, i));
        group_actions[j] = actions.row(i);
        inputs[j] = slot.begin(&group_actions[j], &offset, mode).map_err(|EpisodeOver| i)?;
    }
    let mut envs: [Option<&mut Env>; W] = [const { None }; W];
    for (j, slot) in group.iter_mut().enumerate() {
        envs[j] = Some(&mut slot.env);
    }
    let mut outcomes = [NO_OUTCOME; W];
    let Some(any) = inputs.iter().position(Option::is_some) else { return Ok(outcomes) };
    let judged = advance_and_judge::<W, L>(&mut envs, &inputs, &group_actions, any);
    let mut measured = [None; W];
    for (j, slot) in group.iter_mut().enumerate() {
        if let Some(input) = inputs[j] {
            (outcomes[j], measured[j]) = slot.finish(&group_actions[j], &input, &judged.verdicts.lane(j));
        }
    }
    observe_group::<W, L>(group.iter_mut().map(|slot| &mut slot.env), &measured, &judged);
    // One row per slot in same-step mode, none in the others.
    let mut final_rows = final_obs.iter_mut();
    for slot in group.iter_mut() {
        slot.end_episode(final_rows.next());
    }
    Ok(outcomes)
}

/// A lane group's step after its plants were integrated: the references after the step, the
/// actions applied, and the steps' verdicts ([`crate::verdict`]).
struct JudgedGroup<L: Real> {
    references: ReferenceLanes<L>,
    actions: V3<L>,
    verdicts: VerdictLanes<L>,
}

/// Integrates the plants of a lane group together ([`advance_group`]) and judges the steps: the
/// group's references after the step (sampled together for multi-sines, else each
/// environment's), and the verdicts of the group's steps computed together where the stepped
/// environments share a configuration, one by one otherwise (the same bits). `any` is a stepped
/// lane; lanes without a stepped environment repeat a stepped one.
///
/// Plain loops over the lanes, not closures: LLVM left such closures out of line, outside the
/// `multiversion` clone's instruction set.
#[inline(always)]
fn advance_and_judge<const W: usize, L: Real>(
    envs: &mut [Option<&mut Env>; W],
    inputs: &[Option<PlantInput>; W],
    actions: &[Vec3; W],
    any: usize,
) -> JudgedGroup<L> {
    let state = advance_group::<W, L>(envs, inputs, any);
    let config = envs[any].as_deref().expect("a stepped lane has its environment").config();
    let references = group_references::<W, L>(envs, inputs);
    let zeros = [L::splat(0.0); 3];
    let mut each = ReferenceLanes { q: zeros, qd: zeros, qdd: zeros };
    let (mut action, mut prev_action) = (zeros, zeros);
    let mut shared = true;
    for (j, input) in inputs.iter().enumerate() {
        let k = if input.is_some() { j } else { any };
        let env = envs[k].as_deref().expect("a stepped lane has its environment");
        shared &= Arc::ptr_eq(env.config(), config);
        let prev = env.prev_action();
        for i in 0..3 {
            action[i].set_lane(j, actions[k][i]);
            prev_action[i].set_lane(j, prev[i]);
        }
        if references.is_none() {
            let r = env.next_reference();
            for i in 0..3 {
                each.q[i].set_lane(j, r.q[i]);
                each.qd[i].set_lane(j, r.qd[i]);
                each.qdd[i].set_lane(j, r.qdd[i]);
            }
        }
    }
    let references = references.unwrap_or(each);
    let judged = VerdictInputs {
        q: state.q,
        qd: state.qd,
        q_ref: references.q,
        qd_ref: references.qd,
        action,
        prev_action,
    };
    // Two arms, not one `let mut` patched per lane: with the mutable binding LLVM copied the
    // verdicts in the common, shared case (+0.4 % of the kernel's instructions).
    let verdicts = if shared {
        verdict_lanes(config, &judged)
    } else {
        let mut verdicts = verdict_lanes(config, &judged);
        for (j, input) in inputs.iter().enumerate() {
            let env = envs[if input.is_some() { j } else { any }]
                .as_deref()
                .expect("a stepped lane has its environment");
            verdicts.set_lane(j, &verdict_lanes::<f64>(env.config(), &judged.lane(j)));
        }
        verdicts
    };
    JudgedGroup { references, actions: action, verdicts }
}

/// Encodes the new observations of a lane group's environments together ([`encode_lanes`] over
/// lanes of `L`) and writes them into `envs`: the j-th's from `measured[j]`, its measured angles
/// and rates, and the group's references and actions (`judged`); an environment without
/// measurements (`None`: not stepped, or a non-finite state) keeps its observation. Where the
/// environments' observation scales differ (`step_lanes`' environments need not share a
/// configuration), each is encoded alone, with the same bits.
#[inline(always)]
fn observe_group<'e, const W: usize, L: Real>(
    envs: impl Iterator<Item = &'e mut Env>,
    measured: &[Option<(Vec3, Vec3)>; W],
    judged: &JudgedGroup<L>,
) {
    let mut envs: [Option<&mut Env>; W] = {
        let mut envs = envs;
        std::array::from_fn(|_| envs.next())
    };
    let Some(any) = measured.iter().position(Option::is_some) else { return };
    let measured_lanes = |part: fn(&(Vec3, Vec3)) -> &Vec3| {
        crate::each_axis!(|i| L::from_fn(|j| measured[j].as_ref().map_or(0.0, |m| part(m)[i])))
    };
    let inputs = ObservationInputs {
        q_meas: measured_lanes(|m| &m.0),
        qd_meas: measured_lanes(|m| &m.1),
        q_ref: judged.references.q,
        qd_ref: judged.references.qd,
        qdd_ref: judged.references.qdd,
        prev_action: judged.actions,
    };
    let config = envs[any].as_ref().expect("a measured lane has its environment").config();
    let (config, scales) = (Arc::as_ptr(config), config.observation);
    // The pointer first: the batch's environments share one configuration, and comparing the
    // scales of every lane costs 0.7 % of the kernel's instructions.
    let shared = envs.iter().zip(measured).all(|(env, m)| match (env, m) {
        (Some(env), Some(_)) => Arc::as_ptr(env.config()) == config || env.config().observation == scales,
        _ => true,
    });
    if shared {
        let rounded = round_lanes::<W, L>(&encode_lanes(&scales, &inputs));
        for (j, env) in envs.iter_mut().enumerate() {
            if let (Some(env), Some(_)) = (env, measured[j]) {
                write_lane(env.observation_mut(), &rounded, j);
            }
        }
    } else {
        for (j, env) in envs.iter_mut().enumerate() {
            if let (Some(env), Some(_)) = (env, measured[j]) {
                let scales = env.config().observation;
                encode_inputs(env.observation_mut(), &scales, &inputs.lane(j));
            }
        }
    }
}

/// Whether the calling `multiversion` clone steps lane groups of eight in [`F64x8`] (true) or of
/// four in [`F64x4`] (false), as a constant of the clone: eight with 512-bit registers (one per
/// value), four otherwise.
///
/// With AVX2 eight lanes are two registers per value, and the plant's live values then spill to
/// the stack: on an AVX2 Zen 3, groups of four took 3–7 % less CPU time per kernel step than groups
/// of eight, while on an AVX-512 Xeon eight lanes were 1.2–1.3× faster than four
/// (docs/performance.md). Either way every lane computes the single environment's bits.
macro_rules! wide_groups {
    () => {
        multiversion::target::selected_target!().supports_feature_str("avx512f")
    };
}

/// Integrates the plants of a lane group together: lane j takes `envs[j]` where `inputs[j]` is
/// set ([`Env::begin_step`] returned it), else a copy of a stepped lane with zero substeps (left
/// unchanged, discarded); then the stepped environments get their new plant states back. Returns
/// the lanes' new states. `any` is a stepped lane (the caller skips groups without one).
#[inline(always)]
fn advance_group<const W: usize, L: Real>(
    envs: &mut [Option<&mut Env>; W],
    inputs: &[Option<PlantInput>; W],
    any: usize,
) -> PlantLanes<L> {
    const { assert!(W == L::LANES, "one environment per lane") };
    let source = |j: usize| if inputs[j].is_some() { j } else { any };
    let zeros = [L::splat(0.0); 3];
    let mut state = PlantLanes::<L> { q: zeros, qd: zeros, actuator_torque: zeros };
    let (mut tau, mut dist) = (zeros, zeros);
    let (config, nominal) = {
        let config = envs[any].as_deref().expect("a stepped lane has its environment").config();
        (Arc::as_ptr(config), &config.scenario.nominal)
    };
    // The nominal model's values in every lane, the drawn ones set per lane below.
    let mut params = ParamLanes::<L>::splat(nominal);
    let mut friction_scale = L::splat(0.0);
    let mut shared = true;
    let mut min_substeps = [0u32; W];
    let dt_s = envs[any].as_ref().expect("a stepped lane has its environment").config().dt_s;
    for (j, min) in min_substeps.iter_mut().enumerate() {
        let k = source(j);
        let env = envs[k].as_mut().expect("a stepped lane has its environment");
        *min = env.config().substeps;
        shared &= Arc::as_ptr(env.config()) == config;
        let (plant, p) = env.plant_mut();
        let input = inputs[k].as_ref().expect("the source lane is stepped");
        for i in 0..3 {
            state.q[i].set_lane(j, plant.q[i]);
            state.qd[i].set_lane(j, plant.qd[i]);
            state.actuator_torque[i].set_lane(j, plant.actuator_torque[i]);
            tau[i].set_lane(j, input.tau_sat[i]);
            dist[i].set_lane(j, input.disturbance[i]);
            params.torque_gain[i].set_lane(j, p.torque_gain[i]);
        }
        params.rotor.ixx.set_lane(j, p.inertia.ixx);
        params.rotor.iyy.set_lane(j, p.inertia.iyy);
        params.rotor.izz.set_lane(j, p.inertia.izz);
        friction_scale.set_lane(j, p.friction_scale);
        params.lag.set_lane(j, p.actuator_lag_s);
        params.unbalance.set_lane(j, p.unbalance_nm);
    }
    if shared {
        // The friction b·s and τc·s of every lane from the shared nominal b and τc
        // ([`SampledPlant::params`]' products, the same bits).
        for i in 0..3 {
            params.viscous[i] = params.viscous[i] * friction_scale;
            params.coulomb[i] = params.coulomb[i] * friction_scale;
        }
    } else {
        // `step_lanes`' environments need not share a configuration: each lane its own nominal
        // model's values.
        for j in 0..W {
            let env = envs[source(j)].as_deref().expect("a stepped lane has its environment");
            let p = env.plant_params();
            for i in 0..3 {
                params.viscous[i].set_lane(j, p.viscous_nms_per_rad[i]);
                params.coulomb[i].set_lane(j, p.coulomb_nm[i]);
            }
            params.coulomb_velocity.set_lane(j, p.coulomb_velocity_rad_s);
        }
    }
    let demand = substep_demand_lanes(&state.q, &params, dt_s);
    let substeps = L::from_fn(|j| {
        if inputs[j].is_some() {
            f64::from(substep_count(demand.lane(j), min_substeps[j]))
        } else {
            0.0
        }
    });
    advance_lanes(&mut state, &tau, &dist, &params, dt_s, substeps);
    for (j, env) in envs.iter_mut().enumerate() {
        let (Some(env), Some(_)) = (env, inputs[j]) else { continue };
        let (plant, _) = env.plant_mut();
        for i in 0..3 {
            plant.q[i] = state.q[i].lane(j);
            plant.qd[i] = state.qd[i].lane(j);
            plant.actuator_torque[i] = state.actuator_torque[i].lane(j);
        }
    }
    state
}

/// The references after this step of a lane group's stepped environments, sampled together
/// ([`MultiSineLanes`]) when they follow multi-sines of one configuration; `None` otherwise (each
/// environment then samples its own trajectory). Lanes without a stepped environment repeat a
/// stepped one.
#[inline(always)]
fn group_references<const W: usize, L: Real>(
    envs: &[Option<&mut Env>; W],
    inputs: &[Option<PlantInput>; W],
) -> Option<ReferenceLanes<L>> {
    let any = inputs.iter().position(Option::is_some)?;
    let config = envs[any].as_deref()?.config();
    let TrajectorySpec::MultiSine(spec) = &config.trajectory else { return None };
    let mut episodes = [None; W];
    let mut t_s = L::splat(0.0);
    for j in 0..W {
        let env = envs[if inputs[j].is_some() { j } else { any }].as_deref()?;
        // The batch's environments share one configuration; `step_lanes`' may not.
        if !Arc::ptr_eq(env.config(), config) {
            return None;
        }
        let Trajectory::MultiSine(m) = env.trajectory() else { return None };
        episodes[j] = Some(m);
        t_s.set_lane(j, env.next_time_s());
    }
    let episodes = episodes.map(|m| m.expect("every lane was set"));
    Some(MultiSineLanes::<L>::gather(spec, &episodes).sample(t_s))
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
    // Groups of eight whatever the instruction set: unlike the batch (`step_run`), the closed
    // loop measured about 10 % more CPU time with groups of four on AVX2 (docs/performance.md).
    step_lanes_in::<8, F64x8>(envs, actions, offsets_nm, outcomes);
}

/// [`step_lanes`] in groups of `W` environments over lanes of `L`.
#[inline(always)]
fn step_lanes_in<const W: usize, L: Real>(
    envs: &mut [Env],
    actions: &[Vec3],
    offsets_nm: &[Vec3],
    outcomes: &mut [Option<StepOutcome>],
) {
    for (g, group) in envs.chunks_mut(W).enumerate() {
        let first = g * W;
        let mut inputs: [Option<PlantInput>; W] = [None; W];
        let mut group_actions = [Vec3::zeros(); W];
        for (j, env) in group.iter_mut().enumerate() {
            group_actions[j] = actions[first + j];
            inputs[j] = env.begin_step(&actions[first + j], &offsets_nm[first + j]).ok();
            outcomes[first + j] = None;
        }
        let mut lanes: [Option<&mut Env>; W] = [const { None }; W];
        for (j, env) in group.iter_mut().enumerate() {
            lanes[j] = Some(env);
        }
        let Some(any) = inputs.iter().position(Option::is_some) else { continue };
        let judged = advance_and_judge::<W, L>(&mut lanes, &inputs, &group_actions, any);
        let mut measured = [None; W];
        for (j, env) in group.iter_mut().enumerate() {
            // Not `Option::map` with a closure: LLVM left that closure out of line, outside the
            // `multiversion` clone's instruction set.
            if let Some(input) = inputs[j] {
                let (outcome, measurement) =
                    env.finish_judged_step(&group_actions[j], &input, &judged.verdicts.lane(j));
                (outcomes[first + j], measured[j]) = (Some(outcome), measurement);
            }
        }
        observe_group::<W, L>(group.iter_mut(), &measured, &judged);
    }
}

/// Steps a run of slots (environment `first` onwards) group by group, and writes each slot's row
/// into `out` (its rows start at 0) when given. `final_obs` holds the run's rows of the final
/// observations in same-step mode and is empty in the others.
///
/// Compiled for AVX-512, AVX2 + FMA and SSE4.1 and selected at run time for the CPU
/// (`multiversion`; the baseline x86-64 build otherwise), so that a wheel built for any x86-64
/// uses the widest vectors it finds. Every clone computes the same bits ([`crate::lanes`]).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
fn step_run<'a, 'b>(
    slots: &mut [Slot],
    final_obs: &mut [[f32; OBS_DIM]],
    first: usize,
    actions: ActionRows<'b>,
    offsets: Option<&[f64]>,
    mode: AutoresetMode,
    out: StepRows<'a>,
) -> Result<(), usize> {
    if wide_groups!() {
        step_run_in::<8, F64x8>(slots, final_obs, first, actions, offsets, mode, out)
    } else {
        step_run_in::<4, F64x4>(slots, final_obs, first, actions, offsets, mode, out)
    }
}

/// [`step_run`] in lane groups of `W` environments over lanes of `L`.
#[inline(always)]
fn step_run_in<'a, const W: usize, L: Real>(
    slots: &mut [Slot],
    final_obs: &mut [[f32; OBS_DIM]],
    first: usize,
    actions: ActionRows<'_>,
    offsets: Option<&[f64]>,
    mode: AutoresetMode,
    mut out: StepRows<'a>,
) -> Result<(), usize> {
    let mut final_groups = final_obs.chunks_mut(W);
    for (g, group) in slots.chunks_mut(W).enumerate() {
        let final_group = final_groups.next().unwrap_or_default();
        let outcomes = step_group::<W, L>(group, final_group, first + g * W, actions, offsets, mode)?;
        // Each group's rows right after its step, while its slots are in cache (a second pass
        // over the run would read every slot again: 35 MB at N = 16384 on one thread).
        match &mut out {
            StepRows::Buffers(out) => {
                for (j, slot) in group.iter().enumerate() {
                    slot.write_row(out, g * W + j, &outcomes[j]);
                }
            }
            StepRows::Kept(column) => {
                column[g * W..g * W + group.len()].copy_from_slice(&outcomes[..group.len()]);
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
    /// Termination codes, N ([`Termination::code`]).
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
    slots: Vec<Slot>,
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
        let slots = (0..n)
            .map(|i| Slot::new(Env::with_shared(Arc::clone(&shared), seed.wrapping_add(i as u64))))
            .collect();
        let final_obs = if mode == AutoresetMode::SameStep { vec![[0.0; OBS_DIM]; n] } else { Vec::new() };
        Ok(Self { slots, final_obs, outcomes: Vec::new(), mode, pool, threads })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// True when the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Thread setting given at construction.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The autoreset mode.
    pub fn autoreset_mode(&self) -> AutoresetMode {
        self.mode
    }

    /// Environment `i`. Panics if `i >= len()`.
    pub fn env(&self, i: usize) -> &Env {
        &self.slots[i].env
    }

    /// Resets every environment; with `seed`, environment i is reseeded with `seed + i`.
    pub fn reset(&mut self, seed: Option<u64>) {
        for i in 0..self.slots.len() {
            self.reset_one(i, seed.map(|s| s.wrapping_add(i as u64)));
        }
    }

    /// Resets environment `i` (optionally reseeding it). Panics if `i >= len()`.
    pub fn reset_one(&mut self, i: usize, seed: Option<u64>) {
        let slot = &mut self.slots[i];
        slot.env.reset(seed);
        slot.clear();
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
        self.outcomes.resize(self.slots.len(), NO_OUTCOME);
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
        check_buffers(&out, self.slots.len())?;
        // The outcomes are the caller's now: the column (if any) holds no step's any more.
        self.outcomes.clear();
        self.run(actions, offsets, StepRows::Buffers(out))
    }

    /// Checks that `actions` (and `offsets`, if given) hold N×3 values, naming the argument.
    pub fn check_inputs(&self, actions: ActionRows<'_>, offsets: Option<&[f64]>) -> Result<(), BatchError> {
        let n = self.slots.len();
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
            if let Some(index) = self.slots.iter().position(|slot| slot.env.is_done()) {
                return Err(BatchError::EpisodeOver { index });
            }
        }
        let serial = self.threads == 1 || self.slots.len() <= PAR_MIN_LEN;
        let (slots, final_obs) = (&mut self.slots, &mut self.final_obs);
        let result = if serial {
            step_run(slots, final_obs, 0, actions, offsets, mode, out)
        } else {
            let pool = self.pool.as_deref();
            let step = |(c, (run, finals)): (usize, (&mut [Slot], &mut [[f32; OBS_DIM]])),
                        rows: StepRows<'_>| {
                step_run(run, finals, c * PAR_MIN_LEN, actions, offsets, mode, rows)
            };
            // Each run's rows of the final observations (empty slices outside same-step mode).
            let mut final_runs = final_obs.chunks_mut(PAR_MIN_LEN);
            let with_finals =
                slots.chunks_mut(PAR_MIN_LEN).map(move |run| (run, final_runs.next().unwrap_or_default()));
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
        let n = self.slots.len();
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
        let expected = self.slots.len() * OBS_DIM;
        if out.len() != expected {
            return Err(BatchError::Shape { name: "obs", expected, got: out.len() });
        }
        for (slot, row) in self.slots.iter().zip(out.chunks_exact_mut(OBS_DIM)) {
            row.copy_from_slice(slot.env.observation());
        }
        Ok(())
    }

    /// Gathers the results of the last [`BatchEnv::step`] into contiguous buffers: the current
    /// observations and the step's outcome rows (after a reset, or a [`BatchEnv::step_into`] that
    /// wrote its rows to its own buffers, those of no step: zero reward, no flags).
    pub fn write_step(&self, mut out: StepBuffers<'_>) -> Result<(), BatchError> {
        check_buffers(&out, self.slots.len())?;
        for (i, slot) in self.slots.iter().enumerate() {
            slot.write_row(&mut out, i, self.outcomes.get(i).unwrap_or(&NO_OUTCOME));
        }
        Ok(())
    }

    /// The observation that ended the episode of environment `i` in the last step (same-step mode
    /// only: the environment itself already shows the first observation of the next episode).
    /// Panics if `i >= len()`.
    pub fn final_observation(&self, i: usize) -> Option<&[f32; OBS_DIM]> {
        let ended = self.slots[i].ended;
        (ended && self.mode == AutoresetMode::SameStep).then(|| &self.final_obs[i])
    }

    /// Metrics of the episode of environment `i` that ended in the last step. Panics if
    /// `i >= len()`.
    pub fn final_metrics(&self, i: usize) -> Option<EpisodeMetrics> {
        let slot = &self.slots[i];
        if slot.ended {
            slot.env.last_episode_metrics()
        } else {
            None
        }
    }

    /// Environment `i` was reset by the last step instead of stepped (next-step mode). Panics if
    /// `i >= len()`.
    pub fn was_reset(&self, i: usize) -> bool {
        self.slots[i].was_reset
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

    /// The batch's `multiversion` clones step one group width each (eight with AVX-512, four
    /// otherwise), so this CPU runs only one of them in the batch: both widths of the group step
    /// run here, in the baseline instruction set, against lone environments, bit for bit. The
    /// episodes end at one horizon and only some are reset, so groups mix stepped lanes with
    /// lanes that ride along (and the last group of 21 environments is short for both widths).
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
                step_lanes_in::<4, F64x4>(&mut four, &actions, &offsets, &mut out4);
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

    /// The batch's run of groups (`step_run_in`) at both widths against lone environments in
    /// next-step autoreset mode, bit for bit; each environment was stepped alone for a few steps
    /// first, so the episodes end (and the next steps reset them) at different steps.
    #[test]
    fn runs_of_groups_of_four_and_of_eight_step_as_lone_environments() {
        let mut config = EnvConfig::preset("uncertain").unwrap();
        config.horizon_steps = 30;
        let config = Arc::new(config);
        let n = 21;
        let action = |step: u32, i: usize| {
            let x = f64::from(step * 7 + i as u32 * 13 % 19) * 0.41;
            Vec3::new(x.cos(), (0.9 * x).sin(), -0.3 * x.sin())
        };
        let lone_env = |i: usize| {
            let mut env = Env::new(Arc::clone(&config), 900 + i as u64);
            for step in 0..i as u32 {
                env.step(&action(step, i), &Vec3::zeros()).unwrap();
            }
            env
        };
        let mut lone: Vec<Env> = (0..n).map(lone_env).collect();
        let mut four: Vec<Slot> = (0..n).map(|i| Slot::new(lone_env(i))).collect();
        let mut eight: Vec<Slot> = (0..n).map(|i| Slot::new(lone_env(i))).collect();
        let mut reset_steps = std::collections::BTreeSet::new();
        let (mut four_out, mut eight_out) = (vec![NO_OUTCOME; n], vec![NO_OUTCOME; n]);
        for step in 0..90u32 {
            let actions: Vec<f64> = (0..n).flat_map(|i| action(step, i).as_slice().to_vec()).collect();
            let mode = AutoresetMode::NextStep;
            let rows = ActionRows::f64(&actions);
            step_run_in::<4, F64x4>(&mut four, &mut [], 0, rows, None, mode, StepRows::Kept(&mut four_out))
                .unwrap();
            step_run_in::<8, F64x8>(&mut eight, &mut [], 0, rows, None, mode, StepRows::Kept(&mut eight_out))
                .unwrap();
            for (i, env) in lone.iter_mut().enumerate() {
                let (reset, outcome) = if env.is_done() {
                    env.reset(None);
                    reset_steps.insert(step);
                    (true, NO_OUTCOME)
                } else {
                    (false, OutcomeRow::of(&env.step(&action(step, i), &Vec3::zeros()).unwrap()))
                };
                for (width, slot, got) in [(4, &four[i], &four_out[i]), (8, &eight[i], &eight_out[i])] {
                    let at = format!("width {width}, step {step}, environment {i}");
                    assert_eq!(slot.was_reset, reset, "{at}: reset");
                    assert_eq!(format!("{got:?}"), format!("{outcome:?}"), "{at}: outcome");
                    let bits = |o: &[f32; OBS_DIM]| o.map(f32::to_bits);
                    assert_eq!(bits(slot.env.observation()), bits(env.observation()), "{at}: observation");
                    assert_eq!(slot.env.state().q.map(f64::to_bits), env.state().q.map(f64::to_bits), "{at}");
                }
            }
        }
        assert!(reset_steps.len() > 10, "resets at steps {reset_steps:?}");
    }
}
