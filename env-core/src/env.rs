//! One environment: a sampled plant tracking a reference trajectory, stepped at the control rate.

use std::sync::Arc;

use multiversion::multiversion;
use serde::Serialize;

use crate::config::EnvConfig;
use crate::disturbance::DisturbanceSpec;
use crate::group::{new_lane, reset_lane, step_group, GroupStep, LaneState, Record, Records, WhenOver};
use crate::lanes::Real;
use crate::metrics::{EpisodeMetrics, MetricsAccumulator, MetricsConstants};
use crate::observation::OBS_DIM;
use crate::plant::PlantState;
use crate::reward::RewardTerms;
use crate::scenario::{SampledScenario, ScenarioDraw};
use crate::sensor::SensorSpec;
use crate::trajectory::{Reference, Trajectory};
use crate::verdict::Verdict;
use crate::Vec3;

/// A rate beyond any physical meaning, rad/s: 10⁴ × the largest rate guard
/// (`max_rate_rad_s` <= 1e4). A state past it ends the episode as [`Termination::NonFinite`]: its
/// observation (rates / scale >= 1e-6) or reward could overflow f32, so the last finite
/// observation is kept, as for a NaN state.
pub const DIVERGED_RATE_RAD_S: f64 = 1e8;

/// Why an episode ended early.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// |β| left the workspace.
    Workspace,
    /// A rate exceeded the rate guard (divergence).
    RateLimit,
    /// The state became non-finite, or diverged numerically: a rate above
    /// [`DIVERGED_RATE_RAD_S`] (the integration has failed; its observation would not fit f32).
    NonFinite,
}

impl Termination {
    /// Stable name, as reported in `info["termination"]`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Termination::Workspace => "workspace",
            Termination::RateLimit => "rate_limit",
            Termination::NonFinite => "non_finite",
        }
    }

    /// Small integer code (0 = none) for batched outputs.
    pub fn code(termination: Option<Termination>) -> u8 {
        match termination {
            None => 0,
            Some(Termination::Workspace) => 1,
            Some(Termination::RateLimit) => 2,
            Some(Termination::NonFinite) => 3,
        }
    }

    /// The termination of code `code` ([`Termination::code`]; `None` for 0 and unknown codes).
    pub fn from_code(code: u8) -> Option<Termination> {
        match code {
            1 => Some(Termination::Workspace),
            2 => Some(Termination::RateLimit),
            3 => Some(Termination::NonFinite),
            _ => None,
        }
    }
}

/// What one step returns besides the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// Total reward.
    pub reward: f64,
    /// Its terms.
    pub terms: RewardTerms,
    /// The episode ended early (see `termination`).
    pub terminated: bool,
    /// The episode reached its horizon.
    pub truncated: bool,
    /// Why it ended early.
    pub termination: Option<Termination>,
}

/// Stepping an environment whose episode is over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpisodeOver;

impl std::fmt::Display for EpisodeOver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "the episode is over (terminated or truncated): call reset() first")
    }
}

impl std::error::Error for EpisodeOver {}

/// What the environments of one configuration share: the configuration and the constants derived
/// from it once (each environment keeps one pointer to it).
#[derive(Debug)]
pub(crate) struct Shared {
    pub(crate) config: Arc<EnvConfig>,
    /// The metrics' filter, copper-loss coefficient and control period.
    pub(crate) metrics: MetricsConstants,
    /// Every environment's sensors are perfect (the measured state is the true one).
    pub(crate) perfect_sensors: bool,
    /// An environment may draw a disturbance (else its torque is zero).
    pub(crate) disturbed: bool,
}

impl Shared {
    /// `config` with its derived constants.
    pub(crate) fn new(config: Arc<EnvConfig>) -> Self {
        let metrics = MetricsConstants::new(&config.metrics, config.dt_s);
        let perfect_sensors = config.scenario.sensor == SensorSpec::PERFECT;
        let disturbed = config.scenario.disturbance != DisturbanceSpec::NONE;
        Shared { config, metrics, perfect_sensors, disturbed }
    }
}

/// A single spherical-actuator environment.
///
/// All randomness comes from one ChaCha8 generator ([`EnvRng`](crate::rng::EnvRng), the stream of
/// `rand_chacha::ChaCha8Rng`): [`Env::reset`] with a seed reseeds it, so the
/// same seed gives the same episode bit for bit; without a seed the generator continues.
#[derive(Clone, Debug)]
pub struct Env {
    shared: Arc<Shared>,
    /// The environment as a lane group of one ([`crate::group`]): what every step reads and
    /// writes, and the rest.
    lanes: LaneState<f64>,
    record: Record,
}

impl Env {
    /// A new environment, reset with `seed`. `config` must be valid ([`EnvConfig::preset`] and
    /// [`EnvConfig::from_json`] validate; a hand-built one should pass [`EnvConfig::validate`]).
    pub fn new(config: Arc<EnvConfig>, seed: u64) -> Self {
        let shared = Arc::new(Shared::new(config));
        let mut lanes = LaneState::empty();
        let record = new_lane(&shared, &mut lanes, 0, seed);
        Env { shared, lanes, record }
    }

    /// Starts a new episode: draws the true plant, the disturbance, the sensors, the trajectory
    /// and the initial offset from the reference. Returns the first observation.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f32; OBS_DIM] {
        reset_lane(&self.shared, &mut self.lanes, &mut self.record, 0, seed);
        &self.record.obs
    }

    /// Applies normalized action `action` plus a torque `offset_nm` for one control period.
    ///
    /// The command is τ_cmd = offset + a·τ_max (per axis), saturated at ±τ_max; `offset_nm` is the
    /// built-in controller's torque in residual mode and zero otherwise. The action is expected in
    /// [−1, 1]³ (the Python layer validates it); the saturation models the actuator. The step is
    /// the lane group's (`group::step_group`) with one lane, the batch's arithmetic.
    pub fn step(&mut self, action: &Vec3, offset_nm: &Vec3) -> Result<StepOutcome, EpisodeOver> {
        let step = step_one(
            &self.shared,
            &mut self.lanes,
            &mut self.record,
            &(*action).into(),
            &(*offset_nm).into(),
        )
        .map_err(|_| EpisodeOver)?;
        Ok(StepOutcome::of(&step.verdicts.lane(0), self.record.done))
    }

    /// The view of this environment's queries.
    pub(crate) fn view(&self) -> EnvView<'_, f64> {
        EnvView { shared: &self.shared, lanes: &self.lanes, record: &self.record, lane: 0 }
    }

    /// The configuration's shared constants (`step_lanes` steps environments of one configuration
    /// as one group).
    pub(crate) fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    /// The lanes of this environment (`step_lanes` gathers them).
    pub(crate) fn lanes(&self) -> &LaneState<f64> {
        &self.lanes
    }

    /// The lanes of this environment, to write (`step_lanes` writes back what a step changed).
    pub(crate) fn lanes_mut(&mut self) -> &mut LaneState<f64> {
        &mut self.lanes
    }

    /// The current observation.
    pub fn observation(&self) -> &[f32; OBS_DIM] {
        &self.record.obs
    }

    /// The reference trajectory of the current episode (sampled by the configuration's
    /// [`crate::trajectory::TrajectorySpec::sample`]).
    pub fn trajectory(&self) -> &Trajectory {
        &self.record.trajectory
    }

    /// The configuration.
    pub fn config(&self) -> &Arc<EnvConfig> {
        &self.shared.config
    }

    /// True plant, disturbance and sensors of the current episode (never in the observation), the
    /// disturbance noise and the sensors' memory at their current values (with perfect sensors the
    /// memory keeps the reset's sample: no step reads or measures it).
    pub fn sampled(&self) -> SampledScenario {
        self.view().sampled()
    }

    /// True state of the plant.
    pub fn state(&self) -> PlantState {
        self.view().state()
    }

    /// The reference of the current observation ([`EnvView::reference`]).
    pub fn reference(&self) -> Reference {
        self.view().reference()
    }

    /// Torque command applied in the last step (after saturation), N·m.
    pub fn applied_torque(&self) -> Vec3 {
        self.view().applied_torque()
    }

    /// Control steps taken in this episode.
    pub fn step_index(&self) -> u32 {
        self.record.step_index
    }

    /// Simulated time of this episode, s.
    pub fn time_s(&self) -> f64 {
        self.view().time_s()
    }

    /// The episode is over (terminated or truncated).
    pub fn is_done(&self) -> bool {
        self.record.done
    }

    /// Metrics of the running episode so far.
    pub fn running_metrics(&self) -> EpisodeMetrics {
        self.view().running_metrics()
    }

    /// Metrics of the episode that ended last ([`EnvView::last_episode_metrics`]).
    pub fn last_episode_metrics(&self) -> Option<EpisodeMetrics> {
        self.view().last_episode_metrics()
    }

    /// The seed passed to the last reset, if any.
    pub fn episode_seed(&self) -> Option<u64> {
        self.view().episode_seed()
    }
}

/// Single environments stepped as one group (`step_lanes`): their records.
impl Records for [Env] {
    #[inline(always)]
    fn count(&self) -> usize {
        self.len()
    }
    #[inline(always)]
    fn at(&self, j: usize) -> &Record {
        &self[j].record
    }
    #[inline(always)]
    fn at_mut(&mut self, j: usize) -> &mut Record {
        &mut self[j].record
    }
}

impl StepOutcome {
    /// The outcome of a step judged `verdict` after which the episode is `done`.
    pub(crate) fn of(verdict: &Verdict, done: bool) -> Self {
        let terminated = verdict.termination.is_some();
        StepOutcome {
            reward: verdict.reward,
            terms: verdict.terms,
            terminated,
            truncated: done && !terminated,
            termination: verdict.termination,
        }
    }
}

/// The queries of one environment of a lane group: a single [`Env`] (`L = f64`) or a batch's
/// environment ([`crate::batch::BatchEnv::env`]).
#[derive(Clone, Copy)]
pub struct EnvView<'a, L: Real> {
    shared: &'a Shared,
    lanes: &'a LaneState<L>,
    record: &'a Record,
    lane: usize,
}

impl<'a, L: Real> EnvView<'a, L> {
    /// Lane `lane` of `lanes`, its record `record`.
    pub(crate) fn new(shared: &'a Shared, lanes: &'a LaneState<L>, record: &'a Record, lane: usize) -> Self {
        EnvView { shared, lanes, record, lane }
    }

    /// The current observation.
    pub fn observation(&self) -> &'a [f32; OBS_DIM] {
        &self.record.obs
    }

    /// The reference trajectory of the current episode.
    pub fn trajectory(&self) -> &'a Trajectory {
        &self.record.trajectory
    }

    /// The configuration.
    pub fn config(&self) -> &'a Arc<EnvConfig> {
        &self.shared.config
    }

    /// True plant, disturbance and sensors of the current episode (never in the observation), the
    /// disturbance noise and the sensors' memory at their current values (with perfect sensors the
    /// memory keeps the reset's sample: no step reads or measures it).
    pub fn sampled(&self) -> SampledScenario {
        let draw = ScenarioDraw {
            plant: self.lanes.drawn.lane(self.lane),
            disturbance: self.record.disturbance,
            sensor: self.record.sensor,
        };
        draw.scenario(&self.shared.config.scenario.nominal)
    }

    /// True state of the plant.
    pub fn state(&self) -> PlantState {
        self.lanes.plant_state_of(self.lane)
    }

    /// The reference of the current observation: the trajectory's sample at the current time,
    /// or, after a non-finite state ended the episode, at the time of the last finite step (whose
    /// observation the environment keeps). Sampled on each call (the environment keeps no copy:
    /// it is a pure function of the episode's trajectory and the time, the bits the step used).
    pub fn reference(&self) -> Reference {
        // Every step with a finite state records its error in the metrics, the others end the
        // episode: the recorded steps are the index of the current observation.
        let steps = self.running_accumulator().map_or(0, |m| m.steps());
        let t_s = f64::from(steps) * self.shared.config.dt_s;
        self.shared.config.trajectory.sample(&self.record.trajectory, t_s)
    }

    /// Torque command applied in the last step (after saturation), N·m.
    pub fn applied_torque(&self) -> Vec3 {
        // The metrics' filter memory holds it (pushed, or held after a non-finite state), zero
        // before the episode's first step.
        self.running_accumulator().map_or(Vec3::zeros(), |m| m.last_torque())
    }

    /// Control steps taken in this episode.
    pub fn step_index(&self) -> u32 {
        self.record.step_index
    }

    /// Simulated time of this episode, s.
    pub fn time_s(&self) -> f64 {
        f64::from(self.record.step_index) * self.shared.config.dt_s
    }

    /// The episode is over (terminated or truncated).
    pub fn is_done(&self) -> bool {
        self.record.done
    }

    /// Metrics of the running episode so far.
    pub fn running_metrics(&self) -> EpisodeMetrics {
        let c = &self.shared.metrics;
        self.running_accumulator().unwrap_or_default().finish(c)
    }

    /// The lane's accumulator: its step count, failure flag and sums.
    fn accumulator(&self) -> MetricsAccumulator {
        MetricsAccumulator::from_parts(
            self.record.metric_steps,
            self.record.failed,
            self.lanes.metrics.lane(self.lane),
        )
    }

    /// The running episode's accumulator; `None` while the lanes still hold the ended episode's
    /// totals (the running episode has taken no step yet: an empty accumulator).
    fn running_accumulator(&self) -> Option<MetricsAccumulator> {
        (!self.record.ended_metrics_kept).then(|| self.accumulator())
    }

    /// Metrics of the episode that ended last, from its last step until the first step of the
    /// next episode (resets in between keep them); `None` before an episode ended and once the
    /// next one has taken a step.
    pub fn last_episode_metrics(&self) -> Option<EpisodeMetrics> {
        (self.record.done || self.record.ended_metrics_kept)
            .then(|| self.accumulator().finish(&self.shared.metrics))
    }

    /// The seed passed to the last reset, if any.
    pub fn episode_seed(&self) -> Option<u64> {
        self.record.seeded.then_some(self.record.episode_seed)
    }
}

/// One step of a single environment ([`step_group`] over one lane), compiled for the CPU's widest
/// instruction set: the physics' fused multiply-adds are then single instructions, where the
/// baseline x86-64 build would call the C library's `fma` for each.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
fn step_one(
    shared: &Shared,
    lanes: &mut LaneState<f64>,
    record: &mut Record,
    action: &[f64; 3],
    offset: &[f64; 3],
) -> Result<GroupStep<f64>, usize> {
    step_group::<1, f64, [Record]>(
        shared,
        lanes,
        std::slice::from_mut(record),
        action,
        offset,
        WhenOver::Refuse,
    )
}
