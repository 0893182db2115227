//! Property tests (proptest) of the configuration parser and the simulator.
//!
//! * random valid configurations (a scenario preset, a trajectory preset, and random overrides
//!   of numeric fields anywhere inside their validated ranges, endpoints and tiny values
//!   included) with random actions never produce a non-finite observation or reward;
//! * a [`BatchEnv`] step equals stepping the same environments one by one, bit for bit, on the
//!   calling thread and on a pool;
//! * a configuration's JSON reads back as the same configuration;
//! * arbitrary JSON values, mutated configuration documents and arbitrary strings never panic
//!   the parser, the validator or a first step of an accepted configuration.
//!
//! Case counts are small (the argument of each [`cases`]) so that `cargo test --workspace
//! --release` stays fast; `PROPTEST_CASES=N` sets them all for a longer local run.

use std::sync::Arc;

use env_core::batch::{ActionRows, AutoresetMode, BatchEnv, StepBuffers};
use env_core::config::{EnvConfig, MAX_DT_S, MIN_DT_S};
use env_core::env::{Env, Termination};
use env_core::observation::{MIN_SCALE, OBS_DIM};
use env_core::scenario::SCENARIO_PRESETS;
use env_core::trajectory::{TrajectoryLimits, TrajectorySpec, PRESET_NAMES as TRAJECTORY_PRESETS};
use env_core::Vec3;
use proptest::prelude::*;
use proptest::test_runner::Config;
use serde_json::{json, Value};

/// A numeric field of the configuration document: JSON pointer, lower and upper bound, and
/// whether the lower bound is excluded (`(0, hi]`).
struct Field {
    at: &'static str,
    lo: f64,
    hi: f64,
    open: bool,
}

const fn closed(at: &'static str, lo: f64, hi: f64) -> Field {
    Field { at, lo, hi, open: false }
}

const fn positive(at: &'static str, hi: f64) -> Field {
    Field { at, lo: 0.0, hi, open: true }
}

/// Scalar fields with the ranges their validators accept (scenario, disturbance, sensor,
/// nominal model, reward, observation scales, metrics).
const SCALARS: &[Field] = &[
    closed("/scenario/initial_angle_offset_rad", 0.0, 0.5),
    closed("/scenario/initial_rate_offset_rad_s", 0.0, 10.0),
    positive("/scenario/nominal/inertia/ixx", 10.0),
    positive("/scenario/nominal/inertia/iyy", 10.0),
    positive("/scenario/nominal/inertia/izz", 10.0),
    closed("/scenario/nominal/viscous_nms_per_rad/0", 0.0, 10.0),
    closed("/scenario/nominal/viscous_nms_per_rad/2", 0.0, 10.0),
    closed("/scenario/nominal/coulomb_nm/1", 0.0, 10.0),
    positive("/scenario/nominal/coulomb_velocity_rad_s", 10.0),
    closed("/scenario/nominal/torque_gain/0", 0.1, 10.0),
    closed("/scenario/nominal/actuator_lag_s", 0.0, 1.0),
    positive("/scenario/nominal/torque_limit_nm/0", 1000.0),
    positive("/scenario/nominal/torque_limit_nm/2", 1000.0),
    closed("/scenario/nominal/unbalance_nm", 0.0, 10.0),
    closed("/scenario/disturbance/impulse_duration_s", 0.0, 10.0),
    closed("/scenario/disturbance/noise_correlation_s", 1e-6, 100.0),
    closed("/scenario/sensor/encoder_resolution_rad", 0.0, 0.1),
    closed("/reward/tracking", 0.0, 1e6),
    closed("/reward/rate", 0.0, 1e6),
    closed("/reward/effort", 0.0, 1e6),
    closed("/reward/smoothness", 0.0, 1e6),
    closed("/reward/termination_penalty", 0.0, 1e9),
    closed("/observation/angle_error_rad", MIN_SCALE, 1e3),
    closed("/observation/rate_error_rad_s", MIN_SCALE, 1e3),
    closed("/observation/angle_rad", MIN_SCALE, 1e3),
    closed("/observation/rate_rad_s", MIN_SCALE, 1e3),
    closed("/observation/accel_rad_s2", MIN_SCALE, 1e5),
    closed("/metrics/copper_loss_w_per_nm2", 0.0, 1e6),
];

/// The control period (its draw also sets the high-pass cut-off below Nyquist).
const DT_S: Field = closed("/dt_s", MIN_DT_S, MAX_DT_S);

/// `[min, max]` interval fields and the range both ends must lie in.
const INTERVALS: &[Field] = &[
    closed("/scenario/inertia_scale/0", 0.1, 10.0),
    closed("/scenario/inertia_scale/2", 0.1, 10.0),
    closed("/scenario/friction_scale", 0.0, 100.0),
    closed("/scenario/torque_gain", 0.1, 10.0),
    closed("/scenario/actuator_lag_s", 0.0, 1.0),
    closed("/scenario/unbalance_nm", 0.0, 10.0),
    closed("/scenario/disturbance/sine_amplitude_nm", 0.0, 100.0),
    closed("/scenario/disturbance/sine_frequency_hz", 0.0, 500.0),
    closed("/scenario/disturbance/step_amplitude_nm", 0.0, 100.0),
    closed("/scenario/disturbance/step_time_s", 0.0, 1e6),
    closed("/scenario/disturbance/impulse_amplitude_nm", 0.0, 100.0),
    closed("/scenario/disturbance/noise_std_nm", 0.0, 100.0),
    closed("/scenario/sensor/angle_noise_rad", 0.0, 0.1),
    closed("/scenario/sensor/rate_noise_rad_s", 0.0, 10.0),
];

/// Where in a field's range a value is drawn.
#[derive(Clone, Copy, Debug)]
enum Draw {
    /// `lo + u·(hi − lo)`.
    Uniform(f64),
    /// `hi·10^(−12u)`, clamped into the range: the small end of a `(0, hi]` or `[0, hi]` range.
    Small(f64),
    /// The lower bound (the smallest positive double for an open one).
    Low,
    /// The upper bound.
    High,
}

fn draw() -> impl Strategy<Value = Draw> {
    prop_oneof![
        4 => (0.0..=1.0f64).prop_map(Draw::Uniform),
        2 => (0.0..=1.0f64).prop_map(Draw::Small),
        1 => Just(Draw::Low),
        1 => Just(Draw::High),
    ]
}

impl Field {
    fn value(&self, d: Draw) -> f64 {
        let lo = if self.open { f64::MIN_POSITIVE } else { self.lo };
        let v = match d {
            Draw::Uniform(u) => self.lo + u * (self.hi - self.lo),
            Draw::Small(u) => self.hi * 10f64.powf(-12.0 * u),
            Draw::Low => lo,
            Draw::High => self.hi,
        };
        v.clamp(lo, self.hi)
    }
}

/// Everything a random valid configuration is drawn from.
#[derive(Clone, Debug)]
struct Recipe {
    scenario: usize,
    trajectory: usize,
    scalars: Vec<(usize, Draw)>,
    intervals: Vec<(usize, Draw, Draw)>,
    /// Control period, anywhere in its validated range.
    dt: Draw,
    /// High-pass cut-off as a share of Nyquist, in (0, 1).
    cutoff_share: f64,
    substeps: u32,
    horizon_steps: u32,
    /// Workspace and rate guard as shares of the room above the trajectory limits.
    workspace_share: f64,
    rate_share: Draw,
    delay_steps: u32,
    finite_difference: bool,
}

fn recipe() -> impl Strategy<Value = Recipe> {
    (
        (0..SCENARIO_PRESETS.len(), 0..TRAJECTORY_PRESETS.len()),
        prop::collection::vec((0..SCALARS.len(), draw()), 0..8),
        prop::collection::vec((0..INTERVALS.len(), draw(), draw()), 0..6),
        (draw(), 0.001..0.999f64),
        (prop_oneof![9 => 1..=4u32, 1 => 5..=1000u32], 1..=200u32),
        (0.0..=1.0f64, draw(), 0..=1u32, any::<bool>()),
    )
        .prop_map(
            |((scenario, trajectory), scalars, intervals, (dt, cutoff), (substeps, horizon), guards)| {
                let (workspace_share, rate_share, delay_steps, finite_difference) = guards;
                Recipe {
                    scenario,
                    trajectory,
                    scalars,
                    intervals,
                    dt,
                    cutoff_share: cutoff,
                    substeps,
                    horizon_steps: horizon,
                    workspace_share,
                    rate_share,
                    delay_steps,
                    finite_difference,
                }
            },
        )
}

impl Recipe {
    /// The configuration document: the preset, the trajectory preset with the stress limits
    /// (every trajectory preset fits them), then the overrides.
    fn document(&self) -> Value {
        let mut config = EnvConfig::preset(SCENARIO_PRESETS[self.scenario]).unwrap();
        config.trajectory = TrajectorySpec::preset(TRAJECTORY_PRESETS[self.trajectory]).unwrap();
        config.trajectory_limits = TrajectoryLimits::stress();
        let mut doc: Value = serde_json::from_str(&config.to_json()).unwrap();
        let mut set = |at: &str, v: Value| *doc.pointer_mut(at).unwrap_or_else(|| panic!("{at}")) = v;
        for &(i, d) in &self.scalars {
            set(SCALARS[i].at, json!(SCALARS[i].value(d)));
        }
        for &(i, a, b) in &self.intervals {
            let (a, b) = (INTERVALS[i].value(a), INTERVALS[i].value(b));
            set(INTERVALS[i].at, json!([a.min(b), a.max(b)]));
        }
        let dt_s = DT_S.value(self.dt);
        set("/dt_s", json!(dt_s));
        set("/metrics/hf_cutoff_hz", json!(self.cutoff_share * 0.5 / dt_s));
        set("/substeps", json!(self.substeps));
        set("/horizon_steps", json!(self.horizon_steps));
        let limits = TrajectoryLimits::stress();
        let workspace = limits.angle_rad + 1e-9 + self.workspace_share * (1.45 - limits.angle_rad - 1e-9);
        set("/workspace_beta_rad", json!(workspace));
        let rate =
            Field { at: "/max_rate_rad_s", lo: limits.rate_rad_s * (1.0 + 1e-9), hi: 1e4, open: false };
        set(rate.at, json!(rate.value(self.rate_share)));
        set("/scenario/sensor/delay_steps", json!(self.delay_steps));
        let velocity = if self.finite_difference { "finite_difference" } else { "noisy" };
        set("/scenario/sensor/velocity", json!(velocity));
        doc
    }

    fn config(&self) -> Arc<EnvConfig> {
        let json = self.document().to_string();
        Arc::new(EnvConfig::from_json(&json).unwrap_or_else(|e| panic!("a valid draw was rejected: {e}")))
    }
}

/// Normalized actions in [−1, 1]³, with the corners (full torque) over-represented.
fn actions(max_len: usize) -> impl Strategy<Value = Vec<[f64; 3]>> {
    let axis = prop_oneof![3 => -1.0..=1.0f64, 1 => Just(-1.0), 1 => Just(1.0), 1 => Just(0.0)];
    prop::collection::vec([axis.clone(), axis.clone(), axis], 1..=max_len)
}

/// proptest's configuration with `default` cases, or `PROPTEST_CASES` when it is set.
fn cases(default: u32) -> Config {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default);
    Config { cases, ..Config::default() }
}

fn vec3(a: &[f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

proptest! {
    #![proptest_config(cases(64))]

    /// Every observation and reward is finite, at every step, up to and including the one that
    /// ends the episode (a `non_finite` termination keeps the last finite observation).
    #[test]
    fn valid_configurations_keep_observations_finite(recipe in recipe(), actions in actions(64), seed: u64) {
        let config = recipe.config();
        let mut env = Env::new(Arc::clone(&config), seed);
        prop_assert!(env.observation().iter().all(|v| v.is_finite()), "reset: {:?}", env.observation());
        for k in 0..config.horizon_steps as usize {
            let outcome = env.step(&vec3(&actions[k % actions.len()]), &Vec3::zeros()).unwrap();
            let obs = env.observation();
            prop_assert!(
                obs.iter().all(|v| v.is_finite()),
                "step {}: non-finite observation {:?} (termination {:?})", k, obs, outcome.termination
            );
            prop_assert!(outcome.reward.is_finite(), "step {}: reward {}", k, outcome.reward);
            if outcome.termination == Some(Termination::NonFinite) {
                prop_assert!(outcome.terminated);
            }
            if outcome.terminated || outcome.truncated {
                break;
            }
        }
    }

    /// Row i of a batch step is bit for bit what environment i stepped alone gives, on the calling
    /// thread and on a pool of 2 (more than 64 environments take the parallel path), for every lane
    /// position and group remainder (1–9 and 65–72 environments, 8 lanes per group), with the rows
    /// written in place or gathered; and so is the float64 plant state.
    #[test]
    fn batch_step_equals_single_steps(
        recipe in recipe(),
        actions in actions(16),
        n in prop_oneof![1..=9usize, 65..=72usize],
        threads in prop_oneof![Just(1usize), Just(2usize)],
        seed: u64,
    ) {
        let config = recipe.config();
        let steps = config.horizon_steps.min(40) as usize;
        let action = |k: usize, i: usize| actions[(k + i) % actions.len()];
        let mut batch = BatchEnv::new(Arc::clone(&config), n, seed, AutoresetMode::NextStep, threads).unwrap();
        let mut singles: Vec<Env> = (0..n).map(|i| Env::new(Arc::clone(&config), seed.wrapping_add(i as u64))).collect();
        let (mut obs, mut rewards) = (vec![0f32; n * OBS_DIM], vec![0f32; n]);
        let (mut terminated, mut truncated) = (vec![false; n], vec![false; n]);
        let (mut terms, mut codes) = (vec![0f32; 5 * n], vec![0u8; n]);
        let mut flat = vec![0.0; 3 * n];
        for k in 0..steps {
            for (i, a) in flat.chunks_exact_mut(3).enumerate() {
                a.copy_from_slice(&action(k, i));
            }
            let buffers = StepBuffers {
                obs: &mut obs,
                rewards: &mut rewards,
                terminated: &mut terminated,
                truncated: &mut truncated,
                reward_terms: &mut terms,
                termination: &mut codes,
            };
            // Both ways of getting the rows: written in place, and gathered afterwards.
            if k % 2 == 0 {
                batch.step_into(ActionRows::f64(&flat), None, buffers).unwrap();
            } else {
                batch.step(&flat, None).unwrap();
                batch.write_step(buffers).unwrap();
            }
            for (i, env) in singles.iter_mut().enumerate() {
                let (reward, ended, cut, code) = if env.is_done() {
                    env.reset(None);
                    (0.0, false, false, 0)
                } else {
                    let o = env.step(&vec3(&action(k, i)), &Vec3::zeros()).unwrap();
                    (o.reward as f32, o.terminated, o.truncated, Termination::code(o.termination))
                };
                let row = &obs[i * OBS_DIM..(i + 1) * OBS_DIM];
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                prop_assert_eq!(bits(row), bits(env.observation()), "step {} env {}", k, i);
                prop_assert_eq!(rewards[i].to_bits(), reward.to_bits(), "step {} env {}", k, i);
                prop_assert_eq!((terminated[i], truncated[i], codes[i]), (ended, cut, code), "step {} env {}", k, i);
                // The float64 state too (the float32 observation would hide the last bits).
                let state = |s: &env_core::plant::PlantState| {
                    s.q.iter().chain(s.qd.iter()).chain(s.actuator_torque.iter()).map(|v| v.to_bits()).collect::<Vec<_>>()
                };
                prop_assert_eq!(state(&batch.env(i).state()), state(&env.state()), "step {} env {}", k, i);
            }
        }
    }

    /// `to_json` then `from_json` gives back an equal configuration, and the same text.
    #[test]
    fn config_json_round_trips(recipe in recipe()) {
        let config = recipe.config();
        let text = config.to_json();
        let back = EnvConfig::from_json(&text).unwrap();
        prop_assert_eq!(&back, &*config);
        prop_assert_eq!(back.to_json(), text);
    }
}

/// Arbitrary JSON: scalars (numbers of every magnitude, strings that name fields and presets),
/// nested arrays and objects whose keys are often real field names.
fn any_json() -> impl Strategy<Value = Value> {
    let key = prop_oneof![
        3 => prop::sample::select(vec![
            "scenario", "trajectory", "kind", "dt_s", "substeps", "horizon_steps", "name", "nominal",
            "inertia", "ixx", "friction_scale", "sensor", "delay_steps", "velocity", "amplitude_rad",
            "frequency_hz", "times_s", "q_rad", "reward", "observation", "metrics",
        ]).prop_map(str::to_string),
        1 => "[a-z_]{0,12}",
    ];
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::from),
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        any::<f64>().prop_filter("JSON numbers are finite", |v| v.is_finite()).prop_map(Value::from),
        prop_oneof![Just(0.0), Just(-0.0), Just(1e-320), Just(1e300), Just(-1e300), Just(f64::MAX)]
            .prop_map(Value::from),
        prop::sample::select(vec![
            "multi_sine",
            "waypoints",
            "stress",
            "noisy",
            "finite_difference",
            "",
            "\u{0}"
        ])
        .prop_map(Value::from),
        ".{0,8}".prop_map(Value::from),
    ];
    leaf.prop_recursive(5, 64, 8, move |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..8).prop_map(Value::Array),
            prop::collection::vec((key.clone(), inner), 0..8)
                .prop_map(|fields| Value::Object(fields.into_iter().collect())),
        ]
    })
}

/// Parses `text`; an accepted configuration must also build an environment and step once.
fn parse_and_step(text: &str) {
    if let Ok(config) = EnvConfig::from_json(text) {
        let mut env = Env::new(Arc::new(config), 0);
        env.step(&Vec3::new(1.0, -1.0, 0.5), &Vec3::zeros()).unwrap();
    }
}

/// Every leaf (and node) of `doc` by JSON pointer.
fn pointers(doc: &Value, here: String, out: &mut Vec<String>) {
    match doc {
        Value::Object(fields) => {
            for (k, v) in fields {
                pointers(v, format!("{here}/{k}"), out);
            }
        }
        Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                pointers(v, format!("{here}/{i}"), out);
            }
        }
        _ => {}
    }
    out.push(here);
}

proptest! {
    #![proptest_config(cases(256))]

    /// An arbitrary JSON value is an error or a configuration, never a panic.
    #[test]
    fn arbitrary_json_never_panics(doc in any_json()) {
        parse_and_step(&doc.to_string());
    }

    /// A preset's document with up to three nodes replaced by arbitrary JSON (so most of it is
    /// valid and the validators, not only the parser, see the odd values) never panics.
    #[test]
    fn mutated_configurations_never_panic(
        scenario in 0..SCENARIO_PRESETS.len(),
        trajectory in 0..TRAJECTORY_PRESETS.len(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any_json()), 1..=3),
    ) {
        let mut config = EnvConfig::preset(SCENARIO_PRESETS[scenario]).unwrap();
        config.trajectory = TrajectorySpec::preset(TRAJECTORY_PRESETS[trajectory]).unwrap();
        config.trajectory_limits = TrajectoryLimits::stress();
        let mut doc: Value = serde_json::from_str(&config.to_json()).unwrap();
        for (index, value) in edits {
            let mut all = Vec::new();
            pointers(&doc, String::new(), &mut all);
            let at = index.get(&all).clone();
            if let Some(node) = doc.pointer_mut(&at) {
                *node = value;
            }
        }
        parse_and_step(&doc.to_string());
    }

    /// Arbitrary text, and a configuration's text with a slice cut out or replaced, is an error or
    /// a configuration, never a panic.
    #[test]
    fn arbitrary_text_never_panics(
        text in ".{0,64}",
        cut in any::<prop::sample::Index>(),
        len in 0..16usize,
        insert in ".{0,4}",
    ) {
        parse_and_step(&text);
        let json = EnvConfig::preset("noisy").unwrap().to_json();
        let start = cut.index(json.len());
        let end = (start + len).min(json.len());
        if json.is_char_boundary(start) && json.is_char_boundary(end) {
            parse_and_step(&format!("{}{}{}", &json[..start], insert, &json[end..]));
        }
    }
}

// Defects the properties above found, pinned as plain tests.

/// An observation scale of 1e-40 passed validation and made π/scale `inf` in f32.
#[test]
fn tiny_observation_scales_are_rejected() {
    let mut config = EnvConfig::preset("nominal").unwrap();
    config.observation.angle_error_rad = 1e-40;
    let e = config.validate().unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid `observation.angle_error_rad` = 1e-40: allowed finite, in [1e-6, 1000] rad"
    );
    config.observation.angle_error_rad = MIN_SCALE;
    config.validate().unwrap();
}

/// A control period of 1e-300 s passed validation; a finite-difference rate (angle change / dt)
/// then overflowed to `inf`.
#[test]
fn tiny_control_periods_are_rejected() {
    let mut config = EnvConfig::preset("noisy").unwrap();
    config.dt_s = 1e-300;
    assert_eq!(
        config.validate().unwrap_err().to_string(),
        "invalid `dt_s` = 1e-300: allowed finite, in [1e-6, 0.1] s"
    );
    config.dt_s = MIN_DT_S;
    config.validate().unwrap();
}

/// A step whose integration blows up to a huge but finite state (here, found by
/// `valid_configurations_keep_observations_finite`: a heavy rotor, strong friction and a 75 ms
/// control period; |β| ~ 1e25 rad after one step) ended as `workspace` with `inf` in the f32
/// observation; it now ends as `non_finite` with the last finite observation.
#[test]
fn a_diverged_step_ends_as_non_finite_with_a_finite_observation() {
    let recipe = Recipe {
        scenario: 0,
        trajectory: 5,
        scalars: vec![(8, Draw::Uniform(0.7860462616742104)), (2, Draw::Uniform(0.1945257440622692))],
        intervals: vec![(2, Draw::Uniform(0.0), Draw::Uniform(0.18732288093521582))],
        dt: Draw::Uniform(0.7492214478715903),
        cutoff_share: 0.001,
        substeps: 1,
        horizon_steps: 1,
        workspace_share: 0.0,
        rate_share: Draw::Uniform(0.0),
        delay_steps: 0,
        finite_difference: false,
    };
    let mut env = Env::new(recipe.config(), 14077591104838852763);
    let before = *env.observation();
    let outcome = env.step(&Vec3::new(0.0, -1.0, -1.0), &Vec3::zeros()).unwrap();
    let state = env.state();
    assert!(state.is_finite() && state.qd.amax() > env_core::env::DIVERGED_RATE_RAD_S, "{state:?}");
    assert!(env.observation().iter().all(|v| v.is_finite()), "{:?}", env.observation());
    assert_eq!(outcome.termination, Some(Termination::NonFinite));
    assert_eq!(*env.observation(), before);
    assert!(outcome.reward.is_finite());
}
