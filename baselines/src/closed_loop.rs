//! Closed-loop evaluation of a reference controller, or of a residual policy on top of one,
//! entirely in Rust.
//!
//! Each step of a controller's closed loop: decode the environment's observation with the
//! configuration's scales, τ = controller.act(obs), a = `torque_to_action(τ, τ_max)`
//! ([`torque_to_action`]) with the nominal τ_max, `env.step(a, 0)`, until the episode ends; the
//! metrics are the environment's. This is the same computation as the Python `predict` path, so
//! both give bit-identical metrics.
//!
//! A residual policy ([`run_residual_episode`], [`evaluate_residual`]) maps the raw observation to
//! a normalized action that a [`ResidualEnv`] adds, scaled, to the controller's torque; with the
//! zero policy the episode is the controller's own closed loop, bit for bit.
//!
//! A learned policy ([`evaluate_policy`], [`run_policy_trace`]: a [`LearnedPolicy`] read from a
//! safetensors policy file) runs the same way with no Python per step: every `action_repeat`
//! control steps its MLP maps the current observation to a, clipped to [−1, 1] in f32 (what the
//! Python evaluation does to a stable-baselines3 action), held in between, and stepped through a
//! [`ResidualEnv`] (its residual controller and scale, or the plain torque mode). Each episode
//! runs on its own with a batch of one row, on the dot-product kernel ([`Kernel::Dot`]), so an
//! episode's result depends neither on the thread count nor on the other episodes.

use std::sync::Arc;

use env_core::batch::step_lanes;
use env_core::config::EnvConfig;
use env_core::env::{Env, Termination};
use env_core::error::ConfigError;
use env_core::lanes::WIDTH;
use env_core::metrics::EpisodeMetrics;
use env_core::observation::{angle_error, DecodedObservation, ObservationScales, OBS_DIM};
use env_core::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use policy::{Kernel, Scratch};

use crate::action::{action_to_vec, torque_to_action};
use crate::any_controller::AnyController;
use crate::controller::Controller;
use crate::decode::decode_needed;
use crate::learned::LearnedPolicy;
use crate::model::inverse_dynamics_group;
use crate::residual::ResidualEnv;
use crate::spec::ControllerSpec;

/// What one closed-loop episode gives.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeResult {
    /// The seed of the episode.
    pub seed: u64,
    /// The environment's episode metrics.
    pub metrics: EpisodeMetrics,
    /// Why the episode ended early, if it did.
    pub termination: Option<Termination>,
}

/// Per-step signals of one episode, for plots (row k is the state after step k + 1).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Trace {
    /// Time after the step, s.
    pub t: Vec<f64>,
    /// True angles q, rad.
    pub q: Vec<[f64; 3]>,
    /// Reference angles q_d, rad.
    pub q_d: Vec<[f64; 3]>,
    /// Controller command τ before the action map, N·m.
    pub tau_cmd: Vec<[f64; 3]>,
    /// Applied (saturated) torque, N·m.
    pub tau: Vec<[f64; 3]>,
}

impl Trace {
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when no step was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Tracking error wrap(q − q_d) of step k, rad (the error the metrics use).
    pub fn error(&self, k: usize) -> Vec3 {
        angle_error(&Vec3::from(self.q[k]), &Vec3::from(self.q_d[k]))
    }

    /// RMS tracking error over the steps with t > `t0_s` and all axes, degrees (NaN if none).
    pub fn rmse_deg_after(&self, t0_s: f64) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for k in (0..self.len()).filter(|&k| self.t[k] > t0_s) {
            sum += self.error(k).norm_squared();
            n += 3;
        }
        (sum / n as f64).sqrt().to_degrees()
    }

    /// Largest |e| over the steps with t > `t0_s`, degrees.
    pub fn max_err_deg_after(&self, t0_s: f64) -> f64 {
        (0..self.len())
            .filter(|&k| self.t[k] > t0_s)
            .map(|k| self.error(k).amax())
            .fold(0.0, f64::max)
            .to_degrees()
    }
}

/// One control decision: the controller's torque τ_cmd for the environment's current observation
/// (decoded as far as the controller reads it, [`decode_needed`]) and the normalized action that
/// commands it with the nominal τ_max.
#[inline]
fn decide<C: Controller + ?Sized>(
    controller: &mut C,
    env: &Env,
    scales: &ObservationScales,
    tau_max: &[f64; 3],
) -> (Vec3, Vec3) {
    let tau = controller.act(&decode_needed(env.observation(), scales, controller.needs()));
    (tau, action_to_vec(&torque_to_action(&tau, tau_max)))
}

/// Runs one episode of `controller` (reset first) on `Env::new(config, seed)`, calling
/// `observe(env, τ_cmd)` after every step.
pub fn run_with<C: Controller + ?Sized>(
    config: &Arc<EnvConfig>,
    controller: &mut C,
    seed: u64,
    mut observe: impl FnMut(&Env, &Vec3),
) -> EpisodeResult {
    let mut env = Env::new(Arc::clone(config), seed);
    controller.reset();
    let tau_max = config.scenario.nominal.torque_limit_nm;
    let termination = loop {
        let (tau, action) = decide(controller, &env, &config.observation, &tau_max);
        let outcome = env.step(&action, &Vec3::zeros()).expect("the loop stops when the episode ends");
        observe(&env, &tau);
        if outcome.terminated || outcome.truncated {
            break outcome.termination;
        }
    };
    let metrics = env.last_episode_metrics().expect("a finished episode has metrics");
    EpisodeResult { seed, metrics, termination }
}

/// One closed-loop episode of the controller `spec` (built with the scenario's nominal model).
pub fn run_episode(
    config: &Arc<EnvConfig>,
    spec: &ControllerSpec,
    seed: u64,
) -> Result<EpisodeResult, ConfigError> {
    let mut controller = spec.build(&config.scenario.nominal, config.dt_s)?;
    Ok(run_with(config, &mut controller, seed, |_, _| {}))
}

/// [`run_episode`] recording a [`Trace`] (allocates; not the hot path).
pub fn run_episode_trace(
    config: &Arc<EnvConfig>,
    spec: &ControllerSpec,
    seed: u64,
) -> Result<(EpisodeResult, Trace), ConfigError> {
    let mut controller = spec.build(&config.scenario.nominal, config.dt_s)?;
    Ok(trace_with(config, &mut controller, seed))
}

/// [`run_with`] recording a [`Trace`].
pub fn trace_with<C: Controller + ?Sized>(
    config: &Arc<EnvConfig>,
    controller: &mut C,
    seed: u64,
) -> (EpisodeResult, Trace) {
    let n = config.horizon_steps as usize;
    let mut trace = Trace {
        t: Vec::with_capacity(n),
        q: Vec::with_capacity(n),
        q_d: Vec::with_capacity(n),
        tau_cmd: Vec::with_capacity(n),
        tau: Vec::with_capacity(n),
    };
    let result = run_with(config, controller, seed, |env, tau_cmd| {
        trace.t.push(env.time_s());
        trace.q.push(env.state().q.into());
        trace.q_d.push(env.reference().q.into());
        trace.tau_cmd.push((*tau_cmd).into());
        trace.tau.push(env.applied_torque().into());
    });
    (result, trace)
}

/// Episodes of `spec`, one per seed, in parallel over episodes: `threads` = 1 runs them on the
/// calling thread, 0 on every core, k > 1 on a dedicated pool of k threads. The results are in
/// seed order and identical for any thread count.
pub fn evaluate(
    config: &Arc<EnvConfig>,
    spec: &ControllerSpec,
    seeds: &[u64],
    threads: usize,
) -> Result<Vec<EpisodeResult>, ConfigError> {
    config.validate()?;
    // Build once up front so an invalid spec is reported before any work.
    spec.build(&config.scenario.nominal, config.dt_s)?;
    let groups: Vec<&[u64]> = seeds.chunks(WIDTH).collect();
    let per_group = per_task(&groups, threads, |group| run_lane_group(config, spec, group))?;
    Ok(per_group.into_iter().flatten().collect())
}

/// The episodes of up to [`WIDTH`] seeds stepped together, their plants in the lanes of one group
/// ([`step_lanes`]): each episode's result is what [`run_episode`] gives for its seed, bit for bit
/// (the lanes compute what one environment computes; tested). A law that starts from the nominal
/// inverse dynamics ([`AnyController::splits_at_inverse_dynamics`]: SMC, AFLSMC, CTC) has it evaluated for
/// the group's lanes at once ([`inverse_dynamics_group`], the same bits as each lane's own).
fn run_lane_group(
    config: &Arc<EnvConfig>,
    spec: &ControllerSpec,
    seeds: &[u64],
) -> Result<Vec<EpisodeResult>, ConfigError> {
    let mut envs: Vec<Env> = seeds.iter().map(|&seed| Env::new(Arc::clone(config), seed)).collect();
    let mut controllers = seeds
        .iter()
        .map(|_| spec.build(&config.scenario.nominal, config.dt_s))
        .collect::<Result<Vec<_>, _>>()?;
    controllers.iter_mut().for_each(|c| c.reset());
    let tau_max = config.scenario.nominal.torque_limit_nm;
    let n = seeds.len();
    let (mut actions, offsets) = (vec![Vec3::zeros(); n], vec![Vec3::zeros(); n]);
    let mut outcomes = vec![None; n];
    let mut results: Vec<Option<EpisodeResult>> = vec![None; n];
    let split = controllers.iter().all(AnyController::splits_at_inverse_dynamics);
    let mut lanes = SplitLanes::new(n);
    while results.iter().any(Option::is_none) {
        if split {
            lanes.decide(&mut controllers, &envs, &results, config, &mut actions);
        } else {
            for (i, (env, controller)) in envs.iter().zip(controllers.iter_mut()).enumerate() {
                if results[i].is_none() {
                    actions[i] = decide(controller, env, &config.observation, &tau_max).1;
                }
            }
        }
        step_lanes(&mut envs, &actions, &offsets, &mut outcomes);
        for (i, outcome) in outcomes.iter().enumerate() {
            if let Some(o) = outcome.filter(|o| o.terminated || o.truncated) {
                let metrics = envs[i].last_episode_metrics().expect("a finished episode has metrics");
                results[i] = Some(EpisodeResult { seed: seeds[i], metrics, termination: o.termination });
            }
        }
    }
    Ok(results.into_iter().map(|r| r.expect("every episode ended")).collect())
}

/// The per-lane inputs of [`inverse_dynamics_group`] in a lane group of split controllers
/// (allocated once per group, reused every step).
struct SplitLanes {
    obs: Vec<DecodedObservation>,
    q: Vec<Vec3>,
    qd: Vec<Vec3>,
    accel: Vec<Vec3>,
    tau: Vec<Vec3>,
}

impl SplitLanes {
    fn new(n: usize) -> Self {
        let zeros = vec![Vec3::zeros(); n];
        Self {
            obs: vec![DecodedObservation::default(); n],
            q: zeros.clone(),
            qd: zeros.clone(),
            accel: zeros.clone(),
            tau: zeros,
        }
    }

    /// [`decide`] for every lane whose episode is running (`results[i]` is `None`), with the
    /// inverse dynamics of the group evaluated at once: the actions into `actions`. Lanes whose
    /// episode is over are computed on zeros and left alone.
    fn decide(
        &mut self,
        controllers: &mut [AnyController],
        envs: &[Env],
        results: &[Option<EpisodeResult>],
        config: &EnvConfig,
        actions: &mut [Vec3],
    ) {
        let nominal = &config.scenario.nominal;
        for (i, (env, controller)) in envs.iter().zip(controllers.iter_mut()).enumerate() {
            if results[i].is_none() {
                let obs = decode_needed(env.observation(), &config.observation, controller.needs());
                self.accel[i] = controller.commanded_acceleration(&obs);
                (self.q[i], self.qd[i], self.obs[i]) = (obs.q, obs.qd, obs);
            } else {
                (self.q[i], self.qd[i], self.accel[i]) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
            }
        }
        inverse_dynamics_group(&nominal.inertia, &self.q, &self.qd, &self.accel, &mut self.tau);
        for (i, controller) in controllers.iter_mut().enumerate() {
            if results[i].is_none() {
                let tau = controller.finish_act(&self.obs[i], self.tau[i]);
                actions[i] = action_to_vec(&torque_to_action(&tau, &nominal.torque_limit_nm));
            }
        }
    }
}

/// Runs one episode of the residual policy `policy` on top of the controller `spec`:
/// [`ResidualEnv`] over `Env::new(config, seed)` with action scale `action_scale`, stepped with
/// a = policy(observation) (expected in [−1, 1]³; round it to f32 first to reproduce a float32
/// Gymnasium policy) until the episode ends, calling `observe(env)` after every step.
pub fn run_residual_with(
    config: &Arc<EnvConfig>,
    spec: &ControllerSpec,
    action_scale: f64,
    seed: u64,
    mut policy: impl FnMut(&[f32; OBS_DIM]) -> Vec3,
    mut observe: impl FnMut(&Env),
) -> Result<EpisodeResult, ConfigError> {
    let mut env = ResidualEnv::new(Env::new(Arc::clone(config), seed), action_scale, Some(spec))?;
    let termination = loop {
        let action = policy(env.env().observation());
        let outcome = env.step(&action, &Vec3::zeros()).expect("the loop stops when the episode ends");
        observe(env.env());
        if outcome.terminated || outcome.truncated {
            break outcome.termination;
        }
    };
    let metrics = env.env().last_episode_metrics().expect("a finished episode has metrics");
    Ok(EpisodeResult { seed, metrics, termination })
}

/// One episode of a residual policy (see [`run_residual_with`]).
pub fn run_residual_episode(
    config: &Arc<EnvConfig>,
    spec: &ControllerSpec,
    action_scale: f64,
    seed: u64,
    policy: impl FnMut(&[f32; OBS_DIM]) -> Vec3,
) -> Result<EpisodeResult, ConfigError> {
    run_residual_with(config, spec, action_scale, seed, policy, |_| {})
}

/// Episodes of the residual policy `policy` on top of `spec`, one per seed, in parallel over
/// episodes as [`evaluate`] runs them (same `threads`, results in seed order and identical for any
/// thread count).
pub fn evaluate_residual<P>(
    config: &Arc<EnvConfig>,
    spec: &ControllerSpec,
    action_scale: f64,
    seeds: &[u64],
    threads: usize,
    policy: &P,
) -> Result<Vec<EpisodeResult>, ConfigError>
where
    P: Fn(&[f32; OBS_DIM]) -> Vec3 + Sync,
{
    config.validate()?;
    // Check the scale and build once up front so that a bad argument is reported before any work.
    ResidualEnv::new(Env::new(Arc::clone(config), 0), action_scale, Some(spec))?;
    per_seed(seeds, threads, |seed| run_residual_episode(config, spec, action_scale, seed, policy))
}

/// Runs one episode of the learned policy `policy` on `Env::new(config, seed)` (`config` as
/// [`LearnedPolicy::config_for`] made it), calling `observe(env, τ_policy)` after every step with
/// the policy's own torque s·a·τ_max (N·m, the nominal τ_max; without the residual controller's).
/// `scratch` holds the MLP's activations (reused across episodes).
pub fn run_policy_with(
    config: &Arc<EnvConfig>,
    policy: &LearnedPolicy,
    seed: u64,
    scratch: &mut Scratch,
    mut observe: impl FnMut(&Env, &Vec3),
) -> Result<EpisodeResult, ConfigError> {
    let mlp = &policy.file().mlp;
    let repeat = policy.action_repeat();
    let scale = policy.action_scale();
    let tau_max = config.scenario.nominal.torque_limit_nm;
    let mut env = ResidualEnv::new(Env::new(Arc::clone(config), seed), scale, policy.residual())?;
    let mut held = [0.0f32; 3];
    let termination = loop {
        if env.env().step_index() % repeat == 0 {
            mlp.act_with(Kernel::Dot, env.env().observation(), &mut held, scratch)
                .expect("one observation row and three actions always fit the network");
            // np.clip(a, -1, 1) in float32; NaN stays NaN (the step then ends as non_finite).
            held = held.map(|a| a.clamp(-1.0, 1.0));
        }
        let action = action_to_vec(&held);
        let outcome = env.step(&action, &Vec3::zeros()).expect("the loop stops when the episode ends");
        observe(env.env(), &Vec3::from_fn(|i, _| action[i] * scale * tau_max[i]));
        if outcome.terminated || outcome.truncated {
            break outcome.termination;
        }
    };
    let metrics = env.env().last_episode_metrics().expect("a finished episode has metrics");
    Ok(EpisodeResult { seed, metrics, termination })
}

/// Episodes of the learned policy `policy` on the suite configuration `config` (its observation
/// scales replaced by the policy's), one per seed, in parallel over episodes as [`evaluate`] runs
/// them (same `threads`; results in seed order and identical for any thread count).
pub fn evaluate_policy(
    config: &Arc<EnvConfig>,
    policy: &LearnedPolicy,
    seeds: &[u64],
    threads: usize,
) -> Result<Vec<EpisodeResult>, ConfigError> {
    let config = policy.config_for(config)?;
    // Build the environment wrapper once up front so that a bad argument is reported before any work.
    ResidualEnv::new(Env::new(Arc::clone(&config), 0), policy.action_scale(), policy.residual())?;
    per_seed(seeds, threads, |seed| {
        let mut scratch = policy.file().mlp.scratch(1);
        run_policy_with(&config, policy, seed, &mut scratch, |_, _| {})
    })
}

/// One episode of a learned policy with its [`Trace`] (`tau_cmd`: the policy's own torque, see
/// [`run_policy_with`]; allocates, not the hot path).
pub fn run_policy_trace(
    config: &Arc<EnvConfig>,
    policy: &LearnedPolicy,
    seed: u64,
) -> Result<(EpisodeResult, Trace), ConfigError> {
    let config = policy.config_for(config)?;
    let n = config.horizon_steps as usize;
    let mut trace = Trace {
        t: Vec::with_capacity(n),
        q: Vec::with_capacity(n),
        q_d: Vec::with_capacity(n),
        tau_cmd: Vec::with_capacity(n),
        tau: Vec::with_capacity(n),
    };
    let mut scratch = policy.file().mlp.scratch(1);
    let result = run_policy_with(&config, policy, seed, &mut scratch, |env, tau_cmd| {
        trace.t.push(env.time_s());
        trace.q.push(env.state().q.into());
        trace.q_d.push(env.reference().q.into());
        trace.tau_cmd.push((*tau_cmd).into());
        trace.tau.push(env.applied_torque().into());
    })?;
    Ok((result, trace))
}

/// `episode(seed)` for every seed, in seed order, on `threads` (1: the calling thread, 0: every
/// core, k > 1: a dedicated pool of k threads).
fn per_seed(
    seeds: &[u64],
    threads: usize,
    episode: impl Fn(u64) -> Result<EpisodeResult, ConfigError> + Sync,
) -> Result<Vec<EpisodeResult>, ConfigError> {
    per_task(seeds, threads, |&seed| episode(seed))
}

/// `task(item)` for every item, in order, on `threads` (as [`per_seed`]).
fn per_task<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    task: impl Fn(&T) -> Result<R, ConfigError> + Sync,
) -> Result<Vec<R>, ConfigError> {
    let one = |item: &T| task(item);
    if threads == 1 || items.len() <= 1 {
        return items.iter().map(one).collect();
    }
    let threads =
        if threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { threads };
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(threads.min(items.len())).build().map_err(|e| {
            ConfigError::new("threads", threads, format!("a thread count the system can start ({e})"))
        })?;
    pool.install(|| items.par_iter().map(one).collect())
}
