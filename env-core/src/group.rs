//! A lane group: environments of one configuration whose per-step state lives in lanes.
//!
//! An environment is two parts. Its **lanes** ([`LaneState`], lane j of a group's) hold what every
//! step reads and writes: the plant state, the drawn plant parameters, the previous action and
//! the metric sums with their filter memory. Its **record** ([`Record`], one per environment)
//! holds the rest: the generator, the disturbance and sensor draws, the trajectory, the
//! observation, the counters and flags. A step of the group ([`step_group`]) runs the plant, the
//! verdict, the metrics and the observation over the lanes at once, and visits the records only
//! for what is per environment by nature: the generator's draws (disturbance noise, sensor noise,
//! resets) and the counters.
//!
//! The single [`Env`](crate::env::Env) is a group of one lane (`L = f64`) and the batch a column
//! of groups of eight ([`F64x8`](crate::lanes::F64x8)): both step through [`step_group`] and
//! reset through [`reset_lane`], so a batched environment and a single one with the same seed
//! compute the same bits, for any batch size, thread count or group remainder.
//!
//! Lanes without an environment (past the end of the batch's last group) hold a copy of lane 0
//! and are never stepped; lanes whose environment is not stepped this time (reset instead, or
//! over) take zero substeps and keep their values.

use rand::{RngExt, SeedableRng};

use crate::disturbance::Disturbance;
use crate::dynamics::RotorLanes;
use crate::env::{Shared, Termination};
use crate::lanes::{Real, V3};
use crate::metrics::MetricsLanes;
use crate::observation::{encode, encode_lanes, round_lanes, write_lane, ObservationInputs, OBS_DIM};
use crate::params::{PlantParams, SampledPlant};
use crate::plant::{advance_lanes, substep_count, substep_demand_lanes, ParamLanes, PlantLanes, PlantState};
use crate::rng::EnvRng;
use crate::sensor::Sensor;
use crate::trajectory::{MultiSineLanes, ReferenceLanes, Trajectory, TrajectorySpec};
use crate::verdict::{verdict_lanes, VerdictInputs, VerdictLanes};
use crate::Vec3;

/// The drawn values of the true plant per lane ([`SampledPlant`] in lanes).
#[derive(Clone, Copy, Debug)]
pub(crate) struct DrawnLanes<L: Real> {
    /// Principal inertia, kg·m².
    rotor: RotorLanes<L>,
    /// Scale s of the nominal viscous and Coulomb friction.
    friction_scale: L,
    /// Torque gain per axis.
    torque_gain: V3<L>,
    /// Current-loop time constant, s.
    lag: L,
    /// Unbalance m·g·d, N·m.
    unbalance: L,
}

impl<L: Real> DrawnLanes<L> {
    fn splat(p: &SampledPlant) -> Self {
        DrawnLanes {
            rotor: RotorLanes {
                ixx: L::splat(p.inertia.ixx),
                iyy: L::splat(p.inertia.iyy),
                izz: L::splat(p.inertia.izz),
            },
            friction_scale: L::splat(p.friction_scale),
            torque_gain: p.torque_gain.map(L::splat),
            lag: L::splat(p.actuator_lag_s),
            unbalance: L::splat(p.unbalance_nm),
        }
    }

    fn set_lane(&mut self, j: usize, p: &SampledPlant) {
        self.rotor.ixx.set_lane(j, p.inertia.ixx);
        self.rotor.iyy.set_lane(j, p.inertia.iyy);
        self.rotor.izz.set_lane(j, p.inertia.izz);
        self.friction_scale.set_lane(j, p.friction_scale);
        for i in 0..3 {
            self.torque_gain[i].set_lane(j, p.torque_gain[i]);
        }
        self.lag.set_lane(j, p.actuator_lag_s);
        self.unbalance.set_lane(j, p.unbalance_nm);
    }

    /// Lane `j`'s draw.
    pub(crate) fn lane(&self, j: usize) -> SampledPlant {
        SampledPlant {
            inertia: crate::dynamics::Inertia {
                ixx: self.rotor.ixx.lane(j),
                iyy: self.rotor.iyy.lane(j),
                izz: self.rotor.izz.lane(j),
            },
            friction_scale: self.friction_scale.lane(j),
            torque_gain: [0, 1, 2].map(|i| self.torque_gain[i].lane(j)),
            actuator_lag_s: self.lag.lane(j),
            unbalance_nm: self.unbalance.lane(j),
        }
    }

    /// The true plants of the lanes: the drawn values, the friction b·s and τc·s from the nominal
    /// b and τc ([`SampledPlant::params`]' products, the same bits) and the nominal smoothing
    /// velocity.
    #[inline(always)]
    fn params(&self, nominal: &PlantParams) -> ParamLanes<L> {
        let s = self.friction_scale;
        ParamLanes {
            rotor: self.rotor,
            viscous: nominal.viscous_nms_per_rad.map(|b| L::splat(b) * s),
            coulomb: nominal.coulomb_nm.map(|c| L::splat(c) * s),
            inv_coulomb_velocity: L::splat(1.0 / nominal.coulomb_velocity_rad_s),
            torque_gain: self.torque_gain,
            lag: self.lag,
            unbalance: self.unbalance,
        }
    }
}

/// What every step of an environment reads and writes, per lane (368 bytes per environment).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LaneState<L: Real> {
    /// The true plant's state.
    pub(crate) plant: PlantLanes<L>,
    /// The episode's draw of the true plant.
    pub(crate) drawn: DrawnLanes<L>,
    /// The action of the last step (zero before an episode's first).
    pub(crate) prev_action: V3<L>,
    /// The episode's metric sums and filter memory; after an episode ended, its totals until the
    /// first step of the next one ([`Record::ended_metrics_kept`]).
    pub(crate) metrics: MetricsLanes<L>,
}

impl<L: Real> LaneState<L> {
    /// Zeros in every lane (placeholders until the lanes' environments are reset).
    pub(crate) fn empty() -> Self {
        let zeros = [L::splat(0.0); 3];
        let rotor = RotorLanes { ixx: L::splat(0.0), iyy: L::splat(0.0), izz: L::splat(0.0) };
        LaneState {
            plant: PlantLanes { q: zeros, qd: zeros, actuator_torque: zeros },
            drawn: DrawnLanes {
                rotor,
                friction_scale: L::splat(0.0),
                torque_gain: zeros,
                lag: L::splat(0.0),
                unbalance: L::splat(0.0),
            },
            prev_action: zeros,
            metrics: MetricsLanes::new(),
        }
    }

    /// Lane `j`'s values.
    pub(crate) fn lane(&self, j: usize) -> LaneState<f64> {
        let v3 = |v: &V3<L>| [v[0].lane(j), v[1].lane(j), v[2].lane(j)];
        LaneState {
            plant: PlantLanes {
                q: v3(&self.plant.q),
                qd: v3(&self.plant.qd),
                actuator_torque: v3(&self.plant.actuator_torque),
            },
            drawn: DrawnLanes::splat(&self.drawn.lane(j)),
            prev_action: v3(&self.prev_action),
            metrics: self.metrics.lane(j),
        }
    }

    /// Sets lane `j` to `one`'s values (plain loops: LLVM leaves closures out of line, outside the
    /// `multiversion` clone of `step_lanes`).
    #[inline(always)]
    pub(crate) fn set_lane(&mut self, j: usize, one: &LaneState<f64>) {
        for i in 0..3 {
            self.plant.q[i].set_lane(j, one.plant.q[i]);
            self.plant.qd[i].set_lane(j, one.plant.qd[i]);
            self.plant.actuator_torque[i].set_lane(j, one.plant.actuator_torque[i]);
            self.prev_action[i].set_lane(j, one.prev_action[i]);
            self.drawn.torque_gain[i].set_lane(j, one.drawn.torque_gain[i]);
        }
        let d = &one.drawn;
        self.drawn.rotor.ixx.set_lane(j, d.rotor.ixx);
        self.drawn.rotor.iyy.set_lane(j, d.rotor.iyy);
        self.drawn.rotor.izz.set_lane(j, d.rotor.izz);
        self.drawn.friction_scale.set_lane(j, d.friction_scale);
        self.drawn.lag.set_lane(j, d.lag);
        self.drawn.unbalance.set_lane(j, d.unbalance);
        self.metrics.set_lane(j, &one.metrics);
    }

    /// `one`'s values in the lanes from `first` on: the lanes past a short group's environments,
    /// which hold finite values and are never stepped.
    pub(crate) fn fill_from(&mut self, first: usize, one: &LaneState<f64>) {
        for j in first..L::LANES {
            self.set_lane(j, one);
        }
    }

    /// Writes what a step changes in lane `j` (the plant state, the previous action, the metrics;
    /// not the draw) into `one`.
    #[inline(always)]
    pub(crate) fn store_step(&self, j: usize, one: &mut LaneState<f64>) {
        for i in 0..3 {
            one.plant.q[i] = self.plant.q[i].lane(j);
            one.plant.qd[i] = self.plant.qd[i].lane(j);
            one.plant.actuator_torque[i] = self.plant.actuator_torque[i].lane(j);
            one.prev_action[i] = self.prev_action[i].lane(j);
        }
        one.metrics = self.metrics.lane(j);
    }

    /// Lane `j`'s plant state.
    pub(crate) fn plant_state_of(&self, j: usize) -> PlantState {
        let v = |x: &V3<L>| Vec3::new(x[0].lane(j), x[1].lane(j), x[2].lane(j));
        PlantState {
            q: v(&self.plant.q),
            qd: v(&self.plant.qd),
            actuator_torque: v(&self.plant.actuator_torque),
        }
    }

    fn set_plant(&mut self, j: usize, s: &PlantState) {
        for i in 0..3 {
            self.plant.q[i].set_lane(j, s.q[i]);
            self.plant.qd[i].set_lane(j, s.qd[i]);
            self.plant.actuator_torque[i].set_lane(j, s.actuator_torque[i]);
        }
    }
}

/// What is per environment by nature: the generator and what it draws into, the trajectory, the
/// observation, the counters and flags (about 620 bytes).
#[derive(Clone, Debug)]
pub(crate) struct Record {
    pub(crate) rng: EnvRng,
    /// The episode's disturbance (its noise runs in place).
    pub(crate) disturbance: Disturbance,
    /// The episode's sensors (their memory, the latest sample, runs in place).
    pub(crate) sensor: Sensor,
    pub(crate) trajectory: Trajectory,
    pub(crate) obs: [f32; OBS_DIM],
    /// The seed of the last reset where `seeded`.
    pub(crate) episode_seed: u64,
    pub(crate) step_index: u32,
    /// Steps pushed into the lane's metric sums.
    pub(crate) metric_steps: u32,
    /// The episode (whose metrics the lanes hold) terminated early.
    pub(crate) failed: bool,
    /// The lane's metrics hold the totals of the episode that ended, not (yet) the running one's:
    /// set by a reset after the end, cleared by the next step (so that an environment keeps no
    /// second copy of the ended episode's metrics).
    pub(crate) ended_metrics_kept: bool,
    pub(crate) done: bool,
    pub(crate) seeded: bool,
    /// An episode ended in the last step (the batch's final observation and metrics).
    pub(crate) ended: bool,
    /// The last step reset the environment instead of stepping it (next-step autoreset).
    pub(crate) was_reset: bool,
}

/// A new environment of `shared`'s configuration in lane `j` of `lanes`, reset with `seed`.
pub(crate) fn new_lane<L: Real>(shared: &Shared, lanes: &mut LaneState<L>, j: usize, seed: u64) -> Record {
    let config = &*shared.config;
    // Placeholders until the reset below draws the episode (from the reseeded generator).
    let mut rng = EnvRng::seed_from_u64(seed);
    let draw = config.scenario.draw(&mut rng);
    let trajectory = config.trajectory.instantiate(&mut rng, &config.trajectory_limits);
    let mut record = Record {
        rng,
        disturbance: draw.disturbance,
        sensor: draw.sensor,
        trajectory,
        obs: [0.0; OBS_DIM],
        episode_seed: 0,
        step_index: 0,
        metric_steps: 0,
        failed: false,
        ended_metrics_kept: false,
        done: false,
        seeded: false,
        ended: false,
        was_reset: false,
    };
    lanes.metrics.set_lane(j, &MetricsLanes::new());
    reset_lane(shared, lanes, &mut record, j, Some(seed));
    record
}

/// Starts a new episode in lane `j` (record `r`): draws the true plant, the disturbance, the
/// sensors, the trajectory and the initial offset from the reference, and encodes the first
/// observation. With `seed` the generator is reseeded first; without, it continues.
pub(crate) fn reset_lane<L: Real>(
    shared: &Shared,
    lanes: &mut LaneState<L>,
    r: &mut Record,
    j: usize,
    seed: Option<u64>,
) {
    if let Some(seed) = seed {
        r.rng = EnvRng::seed_from_u64(seed);
    }
    (r.episode_seed, r.seeded) = (seed.unwrap_or(0), seed.is_some());
    let config = &*shared.config;
    let draw = config.scenario.draw(&mut r.rng);
    lanes.drawn.set_lane(j, &draw.plant);
    (r.disturbance, r.sensor) = (draw.disturbance, draw.sensor);
    r.trajectory = config.trajectory.instantiate(&mut r.rng, &config.trajectory_limits);
    let reference = config.trajectory.sample(&r.trajectory, 0.0);
    let (da, dr) = (config.scenario.initial_angle_offset_rad, config.scenario.initial_rate_offset_rad_s);
    let mut offset = |half: f64| Vec3::from_fn(|_, _| half * (2.0 * r.rng.random::<f64>() - 1.0));
    let q0 = reference.q + offset(da);
    let qd0 = reference.qd + offset(dr);
    lanes.set_plant(j, &PlantState::at(q0, qd0));
    r.step_index = 0;
    for i in 0..3 {
        lanes.prev_action[i].set_lane(j, 0.0);
    }
    // The ended episode's totals stay until the next step (`last_episode_metrics`); a reset in
    // the middle of an episode drops the running one's.
    r.ended_metrics_kept |= r.done;
    if !r.ended_metrics_kept {
        clear_metrics(lanes, r, j);
    }
    r.done = false;
    let (qm, qdm) = r.sensor.reset(&q0, &qd0, config.dt_s, &mut r.rng);
    encode(&mut r.obs, &config.observation, &qm, &qdm, &reference, &Vec3::zeros());
}

fn clear_metrics<L: Real>(lanes: &mut LaneState<L>, r: &mut Record, j: usize) {
    lanes.metrics.set_lane(j, &MetricsLanes::new());
    (r.metric_steps, r.failed) = (0, false);
}

/// The records of a group's environments: the batch's column of [`Record`]s, or the single
/// environments `step_lanes` steps together.
pub(crate) trait Records {
    /// How many (at most the group's lanes).
    fn count(&self) -> usize;
    /// Record `j`.
    fn at(&self, j: usize) -> &Record;
    /// Record `j`, to write.
    fn at_mut(&mut self, j: usize) -> &mut Record;
}

impl Records for [Record] {
    #[inline(always)]
    fn count(&self) -> usize {
        self.len()
    }
    #[inline(always)]
    fn at(&self, j: usize) -> &Record {
        &self[j]
    }
    #[inline(always)]
    fn at_mut(&mut self, j: usize) -> &mut Record {
        &mut self[j]
    }
}

/// What a step does to an environment whose episode is over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum WhenOver {
    /// Reset it instead of stepping it (next-step autoreset).
    Reset,
    /// Leave it as it is (`step_lanes`).
    Skip,
    /// Refuse the step ([`step_group`] returns the lane).
    Refuse,
}

/// What a group's step did: the verdicts of its lanes, and which lanes were stepped (bit j for
/// lane j).
pub(crate) struct GroupStep<L: Real> {
    pub(crate) verdicts: VerdictLanes<L>,
    pub(crate) stepped: u32,
}

impl<L: Real> GroupStep<L> {
    /// Lane `j` was stepped.
    #[inline(always)]
    pub(crate) fn stepped(&self, j: usize) -> bool {
        self.stepped >> j & 1 == 1
    }
}

/// Steps the environments of a group (`records[j]` in lane j; at most `L::LANES`, lanes past them
/// are not stepped) with the normalized actions `action` and the torque offsets `offset_nm` (N·m;
/// lanes of environments not stepped are ignored).
///
/// Per environment, in this order ([`Env::step`](crate::env::Env::step) is this with one lane):
/// 1. an environment whose episode is over is reset, skipped or refused (`when_over`; refused:
///    `Err(j)` before any lane moved);
/// 2. τ_cmd = offset + a·τ_max, saturated at ±τ_max (the nominal limits), and the disturbance at
///    the step's start; the plant advanced over the control period (the substeps per lane,
///    [`substep_count`]);
/// 3. the reference at the time after the step, the verdict (termination and reward,
///    [`crate::verdict`]); the disturbance noise advanced, the step counted; the metrics pushed
///    and the sensors read, unless the state is non-finite (the metrics then only hold the
///    applied torque);
/// 4. the observation of the measured state (kept from the last finite step otherwise).
#[inline(always)]
pub(crate) fn step_group<const W: usize, L: Real, S: Records + ?Sized>(
    shared: &Shared,
    lanes: &mut LaneState<L>,
    records: &mut S,
    action: &V3<L>,
    offset_nm: &V3<L>,
    when_over: WhenOver,
) -> Result<GroupStep<L>, usize> {
    const { assert!(W == L::LANES, "one environment per lane") };
    let config = &*shared.config;
    let dt_s = config.dt_s;
    if when_over == WhenOver::Refuse {
        for j in 0..records.count() {
            if records.at(j).done {
                return Err(j);
            }
        }
    }
    let mut stepped = 0u32;
    let mut substeps = L::splat(0.0);
    let mut disturbance = [L::splat(0.0); 3];
    let mut first_push = 0u32;
    for j in 0..records.count() {
        let r = records.at_mut(j);
        (r.ended, r.was_reset) = (false, false);
        if r.done {
            if when_over == WhenOver::Reset {
                reset_lane(shared, lanes, r, j, None);
                r.was_reset = true;
            }
            continue;
        }
        if r.ended_metrics_kept {
            clear_metrics(lanes, r, j);
            r.ended_metrics_kept = false;
        }
        stepped |= 1 << j;
        first_push |= u32::from(r.metric_steps == 0) << j;
        if shared.disturbed {
            let tau_d = r.disturbance.torque(f64::from(r.step_index) * dt_s);
            for i in 0..3 {
                disturbance[i].set_lane(j, tau_d[i]);
            }
        }
    }
    let nominal = &config.scenario.nominal;
    let limit = nominal.torque_limit_nm;
    let tau_sat: V3<L> = crate::each_axis!(|i| {
        let (hi, lo) = (L::splat(limit[i]), L::splat(-limit[i]));
        // `f64::clamp`'s bits, NaN kept: the comparisons are false for NaN.
        let tau_cmd = offset_nm[i] + action[i] * hi;
        L::select(tau_cmd.lt(lo), lo, L::select(tau_cmd.gt(hi), hi, tau_cmd))
    });
    let params = lanes.drawn.params(nominal);
    if stepped != 0 {
        let demand = substep_demand_lanes(&lanes.plant.q, &params, dt_s);
        for j in 0..L::LANES {
            if stepped >> j & 1 == 1 {
                substeps.set_lane(j, f64::from(substep_count(demand.lane(j), config.substeps)));
            }
        }
        advance_lanes(&mut lanes.plant, &tau_sat, &disturbance, &params, dt_s, substeps);
    }
    let references = references(config, records);
    let verdicts = verdict_lanes(
        config,
        &VerdictInputs {
            q: lanes.plant.q,
            qd: lanes.plant.qd,
            q_ref: references.q,
            qd_ref: references.qd,
            action: *action,
            prev_action: lanes.prev_action,
        },
    );
    // Per environment: the disturbance noise, the counters, the flags and the sensors.
    let mut pushed = 0u32;
    let mut measured = (lanes.plant.q, lanes.plant.qd);
    for j in 0..records.count() {
        if stepped >> j & 1 == 0 {
            continue;
        }
        let r = records.at_mut(j);
        r.disturbance.advance(dt_s, &mut r.rng);
        r.step_index += 1;
        let termination = Termination::from_code(verdicts.code.lane(j) as u8);
        let terminated = termination.is_some();
        let truncated = !terminated && r.step_index >= config.horizon_steps;
        if termination != Some(Termination::NonFinite) {
            pushed |= 1 << j;
            r.metric_steps += 1;
            if !shared.perfect_sensors {
                let true_state = lanes.plant_state_of(j);
                let (qm, qdm) = r.sensor.measure(&true_state.q, &true_state.qd, dt_s, &mut r.rng);
                for i in 0..3 {
                    measured.0[i].set_lane(j, qm[i]);
                    measured.1[i].set_lane(j, qdm[i]);
                }
            }
        }
        r.failed |= terminated;
        r.done = terminated || truncated;
        r.ended = r.done;
    }
    push_metrics(shared, lanes, stepped, pushed, lane_mask::<L>(first_push), &verdicts.e, &tau_sat);
    if stepped == all_lanes::<L>() {
        lanes.prev_action = *action;
    } else if stepped != 0 {
        let m = lane_mask::<L>(stepped);
        for (prev, a) in lanes.prev_action.iter_mut().zip(action) {
            *prev = L::select(m, *a, *prev);
        }
    }
    if pushed != 0 {
        let inputs = ObservationInputs {
            q_meas: measured.0,
            qd_meas: measured.1,
            q_ref: references.q,
            qd_ref: references.qd,
            qdd_ref: references.qdd,
            prev_action: *action,
        };
        // Rounded component by component (a vector conversion each), then copied row by row.
        let rounded = round_lanes::<W, L>(&encode_lanes(&config.observation, &inputs));
        for j in 0..records.count() {
            if pushed >> j & 1 == 1 {
                write_lane(&mut records.at_mut(j).obs, &rounded, j);
            }
        }
    }
    Ok(GroupStep { verdicts, stepped })
}

/// The metrics of the step: pushed in the lanes of `pushed` (stepped with a finite state; `first`
/// marks the lanes at their episode's first push), the applied torque held in the other stepped
/// lanes ([`MetricsAccumulator::hold_torque`](crate::metrics::MetricsAccumulator::hold_torque)),
/// the rest unchanged.
#[inline(always)]
fn push_metrics<L: Real>(
    shared: &Shared,
    lanes: &mut LaneState<L>,
    stepped: u32,
    pushed: u32,
    first: L::Mask,
    e: &V3<L>,
    tau_sat: &V3<L>,
) {
    let config = &*shared.config;
    let limits = &config.scenario.nominal.torque_limit_nm;
    if pushed == all_lanes::<L>() {
        lanes.metrics.push(&shared.metrics, first, e, tau_sat, &lanes.plant.qd, limits);
        return;
    }
    if pushed != 0 {
        let mut after = lanes.metrics;
        after.push(&shared.metrics, first, e, tau_sat, &lanes.plant.qd, limits);
        lanes.metrics = MetricsLanes::select(lane_mask::<L>(pushed), &after, &lanes.metrics);
    }
    let held = stepped & !pushed;
    for j in 0..L::LANES {
        if held >> j & 1 == 1 {
            lanes.metrics.hold_torque_lane(j, &[tau_sat[0].lane(j), tau_sat[1].lane(j), tau_sat[2].lane(j)]);
        }
    }
}

/// The references after this step, per lane: the multi-sines of the lanes sampled together
/// ([`MultiSineLanes`]), else each environment's trajectory sampled alone. Lanes past the
/// records repeat lane 0.
#[inline(always)]
fn references<L: Real, S: Records + ?Sized>(
    config: &crate::config::EnvConfig,
    records: &S,
) -> ReferenceLanes<L> {
    let record = |j: usize| -> &Record { records.at(if j < records.count() { j } else { 0 }) };
    let mut t_s = L::splat(0.0);
    for j in 0..L::LANES {
        t_s.set_lane(j, f64::from(record(j).step_index + 1) * config.dt_s);
    }
    if let TrajectorySpec::MultiSine(spec) = &config.trajectory {
        return MultiSineLanes::<L>::gather_with(spec, |j| match &record(j).trajectory {
            Trajectory::MultiSine(m) => m,
            _ => unreachable!("a multi-sine configuration instantiates multi-sines"),
        })
        .sample(t_s);
    }
    let zeros = [L::splat(0.0); 3];
    let mut each = ReferenceLanes { q: zeros, qd: zeros, qdd: zeros };
    for j in 0..L::LANES {
        let r = config.trajectory.sample(&record(j).trajectory, t_s.lane(j));
        for i in 0..3 {
            each.q[i].set_lane(j, r.q[i]);
            each.qd[i].set_lane(j, r.qd[i]);
            each.qdd[i].set_lane(j, r.qdd[i]);
        }
    }
    each
}

/// The mask of the lanes whose bits are set in `bits` (bit j for lane j).
#[inline(always)]
fn lane_mask<L: Real>(bits: u32) -> L::Mask {
    L::from_fn(|j| f64::from(bits >> j & 1)).gt(L::splat(0.5))
}

/// The bits of every lane of `L`.
#[inline(always)]
fn all_lanes<L: Real>() -> u32 {
    (1u32 << L::LANES) - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::EnvConfig;
    use crate::lanes::F64x8;
    use std::sync::Arc;

    /// The shortcuts of a configuration with perfect sensors and no disturbance (the measured
    /// state taken as the true one, the zero torque not evaluated) give the bits of the full
    /// path: a group stepped with the flags cleared (every sensor read, every disturbance
    /// evaluated and advanced) matches the group stepped with them, lane by lane, through episode
    /// ends and next-step resets.
    #[test]
    fn the_perfect_sensor_and_no_disturbance_shortcuts_give_the_full_paths_bits() {
        for preset in ["uncertain", "nominal"] {
            let mut config = EnvConfig::preset(preset).unwrap();
            config.horizon_steps = 25;
            let fast = Shared::new(Arc::new(config));
            assert!(fast.perfect_sensors && !fast.disturbed, "{preset}: the shortcuts apply");
            let full =
                Shared { perfect_sensors: false, disturbed: true, ..Shared::new(Arc::clone(&fast.config)) };
            let group = |shared: &Shared| {
                let mut lanes = LaneState::<F64x8>::empty();
                let records: Vec<Record> =
                    (0..6).map(|j| new_lane(shared, &mut lanes, j, 40 + j as u64)).collect();
                (lanes, records)
            };
            let (mut fast_lanes, mut fast_records) = group(&fast);
            let (mut full_lanes, mut full_records) = group(&full);
            for step in 0..60 {
                let action: V3<F64x8> =
                    [0.9, -0.6, 0.3].map(|a| F64x8::from_fn(|j| a * (0.3 * (step + j) as f64).sin()));
                let zeros = [F64x8::splat(0.0); 3];
                let a = step_group::<8, F64x8, [Record]>(
                    &fast,
                    &mut fast_lanes,
                    &mut fast_records,
                    &action,
                    &zeros,
                    WhenOver::Reset,
                )
                .unwrap();
                let b = step_group::<8, F64x8, [Record]>(
                    &full,
                    &mut full_lanes,
                    &mut full_records,
                    &action,
                    &zeros,
                    WhenOver::Reset,
                )
                .unwrap();
                assert_eq!(a.stepped, b.stepped, "{preset}, step {step}");
                assert_eq!(
                    a.verdicts.reward.to_bits().0,
                    b.verdicts.reward.to_bits().0,
                    "{preset}, step {step}"
                );
                for (j, (x, y)) in fast_records.iter().zip(&full_records).enumerate() {
                    let at = format!("{preset}, step {step}, lane {j}");
                    assert_eq!(x.obs.map(f32::to_bits), y.obs.map(f32::to_bits), "{at}: observation");
                    assert_eq!(
                        (x.step_index, x.done, x.was_reset),
                        (y.step_index, y.done, y.was_reset),
                        "{at}"
                    );
                    let (p, q) = (fast_lanes.plant_state_of(j), full_lanes.plant_state_of(j));
                    assert_eq!(p.q.map(f64::to_bits), q.q.map(f64::to_bits), "{at}: plant state");
                    assert_eq!(p.qd.map(f64::to_bits), q.qd.map(f64::to_bits), "{at}: plant state");
                    assert_eq!(fast_lanes.metrics.lane(j), full_lanes.metrics.lane(j), "{at}: metrics");
                }
            }
            assert!(fast_records.iter().any(|r| r.step_index < 25), "{preset}: episodes restarted");
        }
    }
}
