//! A measured bound for a structure-of-arrays batch: the lane math of a step run over per-group
//! columns, without the batch's per-environment rows.
//!
//! [`soa_step_ns`] keeps, for every lane group of environments, the plant state, the drawn
//! parameters, the multi-sine episode, the metric sums and the previous action in lanes (as a
//! structure-of-arrays batch would store them) and steps them with the batch's own lane functions:
//! the substep demand and RK4 ([`advance_lanes`]), the reference ([`MultiSineLanes::sample`]),
//! the verdict and reward (`verdict_lanes`), the metrics ([`MetricsLanes::push`]) and the
//! observation ([`encode_lanes`], [`round_lanes`]), writing the observation and reward rows into
//! output buffers as `step_into` does. Nothing moves between rows and lanes except the actions in
//! and the outputs out.
//!
//! It is a bound, not a batch: it applies to configurations with perfect sensors, no disturbance
//! and a multi-sine reference (the `uncertain` and `nominal` presets); an ended episode starts
//! again from its initial state in its lanes (the batch draws a new episode, with a new plant and
//! reference: that work is not in the bound), and it checks nothing per step. What it measures is how fast the
//! step's arithmetic runs with nothing but the lanes; the gap to
//! [`kernel_throughput`](crate::bench::kernel_throughput) on the same configuration is what the
//! rest of the batch's step costs. It measured the rows of the batch before the batch stored its
//! environments as lane groups (1.57×); since then it measures the records' per-environment work
//! (the generator, the counters and flags, the observation and outcome rows, the resets: 1.19×;
//! docs/performance.md).

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use multiversion::multiversion;

use crate::batch::{AutoresetMode, BatchEnv};
use crate::bench::{action_pool, BenchError, ACTION_POOL, MAX_ENVS, MAX_STEPS};
use crate::config::EnvConfig;
use crate::disturbance::DisturbanceSpec;
use crate::error::ConfigError;
use crate::lanes::{F64x4, F64x8, Real, V3};
use crate::metrics::{MetricsConstants, MetricsLanes};
use crate::observation::{encode_lanes, round_lanes, write_lane, ObservationInputs, OBS_DIM};
use crate::plant::{advance_lanes, substep_count, substep_demand_lanes, ParamLanes, PlantLanes};
use crate::sensor::SensorSpec;
use crate::trajectory::{MultiSineLanes, MultiSineTrajectory, Trajectory, TrajectorySpec};
use crate::verdict::{verdict_lanes, VerdictInputs};

/// ns per env-step of the step's lane math over per-group columns (the module's bound): `n`
/// environments of `config` (a multiple of 8; seeded `seed + i`, their first episodes drawn as
/// the batch draws them) stepped `warmup` untimed and then `steps` timed steps on the calling
/// thread, with the kernel bench's actions ([`action_pool`] of `seed`). Lane groups of 8 with
/// AVX-512, of 4 otherwise, as the batch.
///
/// Errors name the argument: `n` not a positive multiple of 8 (at most [`MAX_ENVS`]), `steps`
/// outside [1, [`MAX_STEPS`]], or a configuration with a disturbance, imperfect sensors or
/// another reference than a multi-sine (`config.scenario.disturbance`, `config.scenario.sensor`,
/// `config.trajectory`).
pub fn soa_step_ns(
    config: Arc<EnvConfig>,
    n: usize,
    steps: usize,
    warmup: usize,
    seed: u64,
) -> Result<f64, BenchError> {
    if n == 0 || n > MAX_ENVS || !n.is_multiple_of(8) {
        return Err(ConfigError::new("n", n, format!("a multiple of 8 in [8, {MAX_ENVS}]")).into());
    }
    if !(1..=MAX_STEPS).contains(&steps) {
        return Err(ConfigError::new("steps", steps, format!("an integer in [1, {MAX_STEPS}]")).into());
    }
    if config.scenario.disturbance != DisturbanceSpec::NONE {
        return Err(
            ConfigError::new("scenario.disturbance", "a disturbance", "none (the bound has none)").into()
        );
    }
    if config.scenario.sensor != SensorSpec::PERFECT {
        return Err(ConfigError::new(
            "scenario.sensor",
            "imperfect sensors",
            "perfect (the bound has no sensors)",
        )
        .into());
    }
    let TrajectorySpec::MultiSine(_) = &config.trajectory else {
        return Err(ConfigError::new("trajectory", config.trajectory.name(), "multi_sine").into());
    };
    let (elapsed, out) = run(&config, n, steps, warmup, seed)?;
    black_box(&out);
    Ok(elapsed * 1e9 / (n * steps) as f64)
}

/// The bound's run (arguments checked): the timed seconds and the last step's rows.
fn run(
    config: &Arc<EnvConfig>,
    n: usize,
    steps: usize,
    warmup: usize,
    seed: u64,
) -> Result<(f64, Outputs), BenchError> {
    let batch = BatchEnv::new(Arc::clone(config), n, seed, AutoresetMode::NextStep, 1)?;
    let pool = action_pool(n, seed);
    let mut out = Outputs { obs: vec![0.0; n * OBS_DIM], rewards: vec![0.0; n] };
    let elapsed = run_groups(config, &batch, &pool, warmup, steps, &mut out);
    Ok((elapsed, out))
}

/// The rows the bound writes each step.
struct Outputs {
    obs: Vec<f32>,
    rewards: Vec<f32>,
}

/// One lane group's columns.
struct Columns<'a, L: Real> {
    state: PlantLanes<L>,
    /// The episodes' initial states, which an ended episode starts again from.
    initial: PlantLanes<L>,
    params: ParamLanes<L>,
    reference: MultiSineLanes<'a, L>,
    metrics: MetricsLanes<L>,
    prev_action: V3<L>,
    step_index: L,
}

/// Runs `warmup` untimed and `steps` timed steps of every group; returns the timed seconds.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
fn run_groups(
    config: &EnvConfig,
    batch: &BatchEnv,
    pool: &[Vec<f64>],
    warmup: usize,
    steps: usize,
    out: &mut Outputs,
) -> f64 {
    if multiversion::target::selected_target!().supports_feature_str("avx512f") {
        run_groups_in::<8, F64x8>(config, batch, pool, warmup, steps, out)
    } else {
        run_groups_in::<4, F64x4>(config, batch, pool, warmup, steps, out)
    }
}

#[inline(always)]
fn run_groups_in<const W: usize, L: Real>(
    config: &EnvConfig,
    batch: &BatchEnv,
    pool: &[Vec<f64>],
    warmup: usize,
    steps: usize,
    out: &mut Outputs,
) -> f64 {
    let TrajectorySpec::MultiSine(spec) = &config.trajectory else { unreachable!("checked by soa_step_ns") };
    let mut groups: Vec<Columns<'_, L>> = (0..batch.len() / W).map(|g| columns(spec, batch, g * W)).collect();
    let metric_constants = MetricsConstants::new(&config.metrics, config.dt_s);
    // Plain loops, not a closure: LLVM leaves closures out of line, outside the `multiversion`
    // clone's instruction set.
    let mut start = Instant::now();
    for k in 0..warmup + steps {
        if k == warmup {
            start = Instant::now();
        }
        let actions = &pool[k % ACTION_POOL];
        for (g, columns) in groups.iter_mut().enumerate() {
            let rows = &actions[3 * W * g..3 * W * (g + 1)];
            step_group::<W, L>(config, &metric_constants, columns, rows, g * W, out);
        }
    }
    start.elapsed().as_secs_f64()
}

/// The columns of the group of environments `first..first + L::LANES`, from their first episodes.
fn columns<'a, L: Real>(
    spec: &'a crate::trajectory::MultiSineSpec,
    batch: &BatchEnv,
    first: usize,
) -> Columns<'a, L> {
    let zeros = [L::splat(0.0); 3];
    let mut state = PlantLanes { q: zeros, qd: zeros, actuator_torque: zeros };
    let mut params = ParamLanes::<L>::splat(&batch.env(first).sampled().plant);
    let mut episodes: Vec<&MultiSineTrajectory> = Vec::with_capacity(L::LANES);
    for j in 0..L::LANES {
        let env = batch.env(first + j);
        let s = env.state();
        for i in 0..3 {
            state.q[i].set_lane(j, s.q[i]);
            state.qd[i].set_lane(j, s.qd[i]);
            state.actuator_torque[i].set_lane(j, s.actuator_torque[i]);
        }
        params.set_lane(j, &env.sampled().plant);
        let Trajectory::MultiSine(m) = env.trajectory() else { unreachable!("a multi-sine configuration") };
        episodes.push(m);
    }
    Columns {
        state,
        initial: state,
        params,
        reference: MultiSineLanes::gather(spec, &episodes),
        metrics: MetricsLanes::new(),
        prev_action: zeros,
        step_index: L::splat(0.0),
    }
}

/// One step of one group over its columns: `actions` are its rows (3 per environment), `first`
/// its first environment's row in `out`.
#[inline(always)]
fn step_group<const W: usize, L: Real>(
    config: &EnvConfig,
    metric_constants: &MetricsConstants,
    c: &mut Columns<'_, L>,
    actions: &[f64],
    first: usize,
    out: &mut Outputs,
) {
    let limits = config.scenario.nominal.torque_limit_nm;
    let action: V3<L> = crate::each_axis!(|i| L::from_fn(|j| actions[3 * j + i]));
    let tau_sat: V3<L> = crate::each_axis!(|i| {
        let limit = L::splat(limits[i]);
        (action[i] * limit).max(-limit).min(limit)
    });
    let demand = substep_demand_lanes(&c.state.q, &c.params, config.dt_s);
    let substeps = L::from_fn(|j| f64::from(substep_count(demand.lane(j), config.substeps)));
    let zeros = [L::splat(0.0); 3];
    advance_lanes(&mut c.state, &tau_sat, &zeros, &c.params, config.dt_s, substeps);
    c.step_index = c.step_index + L::splat(1.0);
    let reference = c.reference.sample(c.step_index * L::splat(config.dt_s));
    let verdict = verdict_lanes(
        config,
        &VerdictInputs {
            q: c.state.q,
            qd: c.state.qd,
            q_ref: reference.q,
            qd_ref: reference.qd,
            action,
            prev_action: c.prev_action,
        },
    );
    let first_step = c.step_index.lt(L::splat(1.5));
    c.metrics.push(metric_constants, first_step, &verdict.e, &tau_sat, &c.state.qd, &limits);
    let inputs = ObservationInputs {
        q_meas: c.state.q,
        qd_meas: c.state.qd,
        q_ref: reference.q,
        qd_ref: reference.qd,
        qdd_ref: reference.qdd,
        prev_action: action,
    };
    let rounded = round_lanes::<W, L>(&encode_lanes(&config.observation, &inputs));
    for j in 0..W {
        let row: &mut [f32; OBS_DIM] =
            (&mut out.obs[OBS_DIM * (first + j)..OBS_DIM * (first + j + 1)]).try_into().expect("a row");
        write_lane(row, &rounded, j);
        out.rewards[first + j] = verdict.reward.lane(j) as f32;
    }
    c.prev_action = action;
    // An ended episode (terminated, or at the horizon) starts again from its initial state, so
    // that the lanes stay where the batch's episodes are (the batch draws a new episode instead).
    let horizon = L::splat(f64::from(config.horizon_steps));
    let ended = L::or(verdict.code.ne(L::splat(0.0)), c.step_index.ge(horizon));
    if L::any(ended) {
        for i in 0..3 {
            c.state.q[i] = L::select(ended, c.initial.q[i], c.state.q[i]);
            c.state.qd[i] = L::select(ended, c.initial.qd[i], c.state.qd[i]);
            c.state.actuator_torque[i] =
                L::select(ended, c.initial.actuator_torque[i], c.state.actuator_torque[i]);
            c.prev_action[i] = L::select(ended, L::splat(0.0), c.prev_action[i]);
        }
        c.step_index = L::select(ended, L::splat(0.0), c.step_index);
        c.metrics = MetricsLanes::select(ended, &MetricsLanes::new(), &c.metrics);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::StepBuffers;
    use crate::interval::Interval;

    fn config(edit: impl FnOnce(&mut EnvConfig)) -> Arc<EnvConfig> {
        let mut config = EnvConfig::preset("uncertain").unwrap();
        edit(&mut config);
        Arc::new(config)
    }

    #[test]
    fn arguments_and_configurations_out_of_its_scope_are_refused_by_name() {
        let field = |r: Result<f64, BenchError>| match r.unwrap_err() {
            BenchError::Config(e) => e.field,
            BenchError::Batch(e) => panic!("{e}"),
        };
        let plain = config(|_| ());
        assert_eq!(field(soa_step_ns(Arc::clone(&plain), 0, 1, 0, 0)), "n");
        assert_eq!(field(soa_step_ns(Arc::clone(&plain), 12, 1, 0, 0)), "n");
        assert_eq!(field(soa_step_ns(Arc::clone(&plain), 8, 0, 0, 0)), "steps");
        let disturbed = config(|c| c.scenario.disturbance.noise_std_nm = Interval::fixed(0.01));
        assert_eq!(field(soa_step_ns(disturbed, 8, 1, 0, 0)), "scenario.disturbance");
        let noisy = config(|c| c.scenario.sensor.angle_noise_rad = Interval::fixed(1e-4));
        assert_eq!(field(soa_step_ns(noisy, 8, 1, 0, 0)), "scenario.sensor");
        let steps = config(|c| c.trajectory = TrajectorySpec::preset("steps").unwrap());
        assert_eq!(field(soa_step_ns(steps, 8, 1, 0, 0)), "trajectory");
        assert!(soa_step_ns(plain, 16, 3, 2, 0).unwrap() > 0.0);
    }

    /// The bound computes the batch's step: its first step's observation and reward rows are the
    /// batch's, bit for bit (the same lane functions on the same episodes and actions).
    #[test]
    fn its_first_step_is_the_batchs() {
        let n = 24;
        let config = config(|_| ());
        let (_, bound) = run(&config, n, 1, 0, 3).unwrap();
        let mut batch = BatchEnv::new(Arc::clone(&config), n, 3, AutoresetMode::NextStep, 1).unwrap();
        batch.step(&action_pool(n, 3)[0], None).unwrap();
        let (mut obs, mut rewards) = (vec![0.0f32; n * OBS_DIM], vec![0.0f32; n]);
        let (mut terminated, mut truncated, mut codes) = (vec![false; n], vec![false; n], vec![0u8; n]);
        let mut terms = vec![0.0f32; 5 * n];
        batch
            .write_step(StepBuffers {
                obs: &mut obs,
                rewards: &mut rewards,
                terminated: &mut terminated,
                truncated: &mut truncated,
                reward_terms: &mut terms,
                termination: &mut codes,
            })
            .unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&bound.obs), bits(&obs));
        assert_eq!(bits(&bound.rewards), bits(&rewards));
    }
}
