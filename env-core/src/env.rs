//! One environment: a sampled plant tracking a reference trajectory, stepped at the control rate.

use std::sync::Arc;

use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::config::EnvConfig;
use crate::metrics::{EpisodeMetrics, MetricsAccumulator, MetricsConstants};
use crate::observation::{encode, encode_inputs, ObservationInputs, OBS_DIM};
use crate::params::{PlantParams, SampledPlant};
use crate::plant::{advance_substeps, saturate, substeps_for, PlantState};
use crate::reward::RewardTerms;
use crate::rng::EnvRng;
use crate::scenario::{SampledScenario, ScenarioDraw};
use crate::trajectory::{Reference, Trajectory};
use crate::verdict::{verdict_lanes, Verdict, VerdictInputs};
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

/// What the plant integrates over one control period (see [`Env::begin_step`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PlantInput {
    /// The saturated command τ_sat, N·m.
    pub tau_sat: Vec3,
    /// The disturbance torque held over the period, N·m.
    pub disturbance: Vec3,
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
    config: Arc<EnvConfig>,
    /// The metrics' filter, copper-loss coefficient and control period.
    metrics: MetricsConstants,
}

impl Shared {
    /// `config` with its derived constants.
    pub(crate) fn new(config: Arc<EnvConfig>) -> Self {
        let metrics = MetricsConstants::new(&config.metrics, config.dt_s);
        Shared { config, metrics }
    }
}

/// A single spherical-actuator environment.
///
/// All randomness comes from one ChaCha8 generator ([`EnvRng`], the stream of
/// `rand_chacha::ChaCha8Rng`): [`Env::reset`] with a seed reseeds it, so the
/// same seed gives the same episode bit for bit; without a seed the generator continues.
#[derive(Clone, Debug)]
pub struct Env {
    shared: Arc<Shared>,
    rng: EnvRng,
    /// The episode's draws (the true plant's drawn values, the disturbance, the sensors); the
    /// disturbance noise and the sensors' memory (their latest sample) run in place.
    sampled: ScenarioDraw,
    trajectory: Trajectory,
    state: PlantState,
    step_index: u32,
    prev_action: Vec3,
    obs: [f32; OBS_DIM],
    /// The running episode's metrics; after an episode ended, its totals until the first step of
    /// the next one (`ended_metrics_kept`), which are [`Env::last_episode_metrics`].
    metrics: MetricsAccumulator,
    /// `metrics` holds the totals of the episode that ended, not (yet) the running one's: set by a
    /// reset after the end, cleared by the next step (so that an environment keeps no second
    /// accumulator or copy of the ended episode's metrics).
    ended_metrics_kept: bool,
    done: bool,
    /// The seed of the last reset where `seeded` (an `Option<u64>` in two fields: the flag packs
    /// with the other flags, 8 bytes less).
    episode_seed: u64,
    seeded: bool,
}

impl Env {
    /// A new environment, reset with `seed`. `config` must be valid ([`EnvConfig::preset`] and
    /// [`EnvConfig::from_json`] validate; a hand-built one should pass [`EnvConfig::validate`]).
    pub fn new(config: Arc<EnvConfig>, seed: u64) -> Self {
        Self::with_shared(Arc::new(Shared::new(config)), seed)
    }

    /// A new environment of `shared`'s configuration, reset with `seed` (the batch's
    /// environments share one [`Shared`]).
    pub(crate) fn with_shared(shared: Arc<Shared>, seed: u64) -> Self {
        let config = &shared.config;
        let mut rng = EnvRng::seed_from_u64(seed);
        let sampled = config.scenario.draw(&mut rng);
        let trajectory = config.trajectory.instantiate(&mut rng, &config.trajectory_limits);
        let metrics = MetricsAccumulator::new();
        let mut env = Env {
            sampled,
            trajectory,
            state: PlantState::at(Vec3::zeros(), Vec3::zeros()),
            step_index: 0,
            prev_action: Vec3::zeros(),
            obs: [0.0; OBS_DIM],
            metrics,
            ended_metrics_kept: false,
            done: false,
            episode_seed: 0,
            seeded: false,
            rng,
            shared,
        };
        env.reset(Some(seed));
        env
    }

    /// Starts a new episode: draws the true plant, the disturbance, the sensors, the trajectory
    /// and the initial offset from the reference. Returns the first observation.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f32; OBS_DIM] {
        if let Some(seed) = seed {
            self.rng = EnvRng::seed_from_u64(seed);
        }
        (self.episode_seed, self.seeded) = (seed.unwrap_or(0), seed.is_some());
        let shared = Arc::clone(&self.shared);
        let config = &*shared.config;
        self.sampled = config.scenario.draw(&mut self.rng);
        self.trajectory = config.trajectory.instantiate(&mut self.rng, &config.trajectory_limits);
        let reference = config.trajectory.sample(&self.trajectory, 0.0);
        let (da, dr) = (config.scenario.initial_angle_offset_rad, config.scenario.initial_rate_offset_rad_s);
        let mut offset = |half: f64| Vec3::from_fn(|_, _| half * (2.0 * self.rng.random::<f64>() - 1.0));
        let q0 = reference.q + offset(da);
        let qd0 = reference.qd + offset(dr);
        self.state = PlantState::at(q0, qd0);
        self.step_index = 0;
        self.prev_action = Vec3::zeros();
        // The ended episode's totals stay until the next step (`last_episode_metrics`); a reset
        // in the middle of an episode drops the running one's.
        self.ended_metrics_kept |= self.done;
        if !self.ended_metrics_kept {
            self.metrics.reset();
        }
        self.done = false;
        let (qm, qdm) = self.sampled.sensor.reset(&q0, &qd0, config.dt_s, &mut self.rng);
        encode(&mut self.obs, &config.observation, &qm, &qdm, &reference, &self.prev_action);
        &self.obs
    }

    /// Applies normalized action `action` plus a torque `offset_nm` for one control period.
    ///
    /// The command is τ_cmd = offset + a·τ_max (per axis), saturated at ±τ_max; `offset_nm` is the
    /// built-in controller's torque in residual mode and zero otherwise. The action is expected in
    /// [−1, 1]³ (the Python layer validates it); the saturation models the actuator.
    pub fn step(&mut self, action: &Vec3, offset_nm: &Vec3) -> Result<StepOutcome, EpisodeOver> {
        let input = self.begin_step(action, offset_nm)?;
        let config = &*self.shared.config;
        let plant = self.plant_params();
        let substeps = substeps_for(&self.state.q, &plant, config.dt_s, config.substeps);
        advance_substeps(&mut self.state, &input.tau_sat, &input.disturbance, &plant, config.dt_s, substeps);
        Ok(self.finish_step(action, &input))
    }

    /// The first half of [`Env::step`]: the plant's inputs over the period (saturated command,
    /// disturbance; the substep count follows from the state, [`substeps_for`]). The batch
    /// integrates the plants of several environments at once between [`Env::begin_step`] and
    /// [`Env::finish_judged_step`].
    #[inline(always)]
    pub(crate) fn begin_step(&mut self, action: &Vec3, offset_nm: &Vec3) -> Result<PlantInput, EpisodeOver> {
        if self.done {
            return Err(EpisodeOver);
        }
        if self.ended_metrics_kept {
            self.metrics.reset();
            self.ended_metrics_kept = false;
        }
        let config = &*self.shared.config;
        let plant = &config.scenario.nominal;
        let t0 = f64::from(self.step_index) * config.dt_s;
        let tau_cmd = offset_nm + Vec3::from_fn(|i, _| action[i] * plant.torque_limit_nm[i]);
        // The limits are the nominal model's (a drawn plant keeps them).
        let tau_sat = saturate(&tau_cmd, plant);
        let disturbance = self.sampled.disturbance.torque(t0);
        Ok(PlantInput { tau_sat, disturbance })
    }

    /// The plant state the batch integrates (between `begin_step` and `finish_judged_step`) and
    /// the values drawn for the episode's plant (the batch forms the rest of its parameters in
    /// lanes from the nominal model).
    #[inline]
    pub(crate) fn plant_mut(&mut self) -> (&mut PlantState, &SampledPlant) {
        (&mut self.state, &self.sampled.plant)
    }

    /// The true plant's parameters ([`SampledPlant::params`] of the nominal model).
    #[inline(always)]
    pub(crate) fn plant_params(&self) -> PlantParams {
        self.sampled.plant.params(&self.shared.config.scenario.nominal)
    }

    /// The second half of [`Env::step`], after the plant has been advanced with `input`: the
    /// step's verdict ([`crate::verdict`], with one lane) at the reference after the step, the rest
    /// of the step ([`Env::finish_judged_step`]) and the new observation (the last finite one is
    /// kept after a non-finite state). The batch judges and encodes a lane group's steps together.
    #[inline(always)]
    fn finish_step(&mut self, action: &Vec3, input: &PlantInput) -> StepOutcome {
        let reference = self.next_reference();
        let (q, qd) = (&self.state.q, &self.state.qd);
        let judged = VerdictInputs::one(q, qd, &reference.q, &reference.qd, action, &self.prev_action);
        let verdict = verdict_lanes::<f64>(&self.shared.config, &judged).lane(0);
        let (outcome, measured) = self.finish_judged_step(action, input, &verdict);
        if let Some((qm, qdm)) = measured {
            let inputs = ObservationInputs::new(&qm, &qdm, &reference, action);
            encode_inputs(&mut self.obs, &self.shared.config.observation, &inputs);
        }
        outcome
    }

    /// The time after this step, s: (step index + 1)·dt, the time of the step's reference and
    /// verdict.
    #[inline(always)]
    pub(crate) fn next_time_s(&self) -> f64 {
        f64::from(self.step_index + 1) * self.shared.config.dt_s
    }

    /// The reference after this step: the trajectory's sample at [`Env::next_time_s`].
    #[inline(always)]
    pub(crate) fn next_reference(&self) -> Reference {
        self.shared.config.trajectory.sample(&self.trajectory, self.next_time_s())
    }

    /// The action of the last step (zero before an episode's first).
    #[inline(always)]
    pub(crate) fn prev_action(&self) -> &Vec3 {
        &self.prev_action
    }

    /// The rest of a step after its verdict ([`crate::verdict`], judged on this environment's
    /// state after the plant and the reference after the step): the disturbance's state, the
    /// step count, the metrics and the sensors. Returns the step's outcome and the measured
    /// angles and rates (rad, rad/s) the observation is made of (`None` after a non-finite
    /// state: the step's errors are not counted, its torque is the applied one).
    #[inline(always)]
    pub(crate) fn finish_judged_step(
        &mut self,
        action: &Vec3,
        input: &PlantInput,
        verdict: &Verdict,
    ) -> (StepOutcome, Option<(Vec3, Vec3)>) {
        let config = &*self.shared.config;
        let tau_sat = input.tau_sat;
        self.sampled.disturbance.advance(config.dt_s, &mut self.rng);
        self.step_index += 1;
        let termination = verdict.termination;
        let terminated = termination.is_some();
        let truncated = !terminated && self.step_index >= config.horizon_steps;
        let measured = if termination == Some(Termination::NonFinite) {
            self.metrics.hold_torque(&tau_sat);
            None
        } else {
            let tau_limit_nm = &config.scenario.nominal.torque_limit_nm;
            self.metrics.push(&self.shared.metrics, &verdict.e, &tau_sat, &self.state.qd, tau_limit_nm);
            Some(self.sampled.sensor.measure(&self.state.q, &self.state.qd, config.dt_s, &mut self.rng))
        };
        self.prev_action = *action;
        if terminated {
            self.metrics.mark_failed();
        }
        self.done = terminated || truncated;
        (
            StepOutcome { reward: verdict.reward, terms: verdict.terms, terminated, truncated, termination },
            measured,
        )
    }

    /// The observation, for the batch to write what [`Env::finish_judged_step`] measured.
    #[inline(always)]
    pub(crate) fn observation_mut(&mut self) -> &mut [f32; OBS_DIM] {
        &mut self.obs
    }

    /// The current observation.
    pub fn observation(&self) -> &[f32; OBS_DIM] {
        &self.obs
    }

    /// The reference trajectory of the current episode (sampled by the configuration's
    /// [`crate::trajectory::TrajectorySpec::sample`]).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The configuration.
    pub fn config(&self) -> &Arc<EnvConfig> {
        &self.shared.config
    }

    /// True plant, disturbance and sensors of the current episode (never in the observation), the
    /// disturbance noise and the sensors' memory at their current values.
    pub fn sampled(&self) -> SampledScenario {
        self.sampled.scenario(&self.shared.config.scenario.nominal)
    }

    /// True state of the plant.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// The reference of the current observation: the trajectory's sample at the current time,
    /// or, after a non-finite state ended the episode, at the time of the last finite step (whose
    /// observation the environment keeps). Sampled on each call (the environment keeps no copy:
    /// it is a pure function of the episode's trajectory and the time, the bits the step used).
    pub fn reference(&self) -> Reference {
        // Every step with a finite state records its error in the metrics, the others end the
        // episode: the recorded steps are the index of the current observation.
        let steps = self.running_accumulator().map_or(0, MetricsAccumulator::steps);
        let t_s = f64::from(steps) * self.shared.config.dt_s;
        self.shared.config.trajectory.sample(&self.trajectory, t_s)
    }

    /// Torque command applied in the last step (after saturation), N·m.
    pub fn applied_torque(&self) -> Vec3 {
        // The metrics' filter memory holds it (pushed, or held after a non-finite state), zero
        // before the episode's first step.
        self.running_accumulator().map_or(Vec3::zeros(), MetricsAccumulator::last_torque)
    }

    /// Control steps taken in this episode.
    pub fn step_index(&self) -> u32 {
        self.step_index
    }

    /// Simulated time of this episode, s.
    pub fn time_s(&self) -> f64 {
        f64::from(self.step_index) * self.shared.config.dt_s
    }

    /// The episode is over (terminated or truncated).
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Metrics of the running episode so far.
    pub fn running_metrics(&self) -> EpisodeMetrics {
        let c = &self.shared.metrics;
        self.running_accumulator().map_or_else(|| MetricsAccumulator::new().finish(c), |m| m.finish(c))
    }

    /// The running episode's accumulator; `None` while `metrics` still holds the ended episode's
    /// totals (the running episode has taken no step yet: an empty accumulator).
    fn running_accumulator(&self) -> Option<&MetricsAccumulator> {
        (!self.ended_metrics_kept).then_some(&self.metrics)
    }

    /// Metrics of the episode that ended last, from its last step until the first step of the
    /// next episode (resets in between keep them); `None` before an episode ended and once the
    /// next one has taken a step.
    pub fn last_episode_metrics(&self) -> Option<EpisodeMetrics> {
        (self.done || self.ended_metrics_kept).then(|| self.metrics.finish(&self.shared.metrics))
    }

    /// The seed passed to the last reset, if any.
    pub fn episode_seed(&self) -> Option<u64> {
        self.seeded.then_some(self.episode_seed)
    }
}
