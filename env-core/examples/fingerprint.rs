//! Behaviour fingerprint of env-core: one 64-bit hash of everything a refactor must keep
//! bit-identical.
//!
//! It hashes (FNV-1a over the raw bits of every f64/f32 and the bytes of every string):
//!
//! 1. the JSON form of every trajectory preset and of a few extra specs (waypoints, a ramped cone,
//!    smooth steps not starting at the offset), and samples q_d, q̇_d, q̈_d of each at 241 times
//!    (before the start, during, far in the future) for several seeds;
//! 2. the error messages of a list of invalid trajectory JSON documents (parse and validation);
//! 3. for every scenario preset × every spec above: two seeded episodes and one unseeded reset of
//!    up to 300 steps each with fixed pseudo-random actions (observations, rewards and their terms,
//!    termination flags, reference, true state, running and final metrics).
//!
//! Run it before and after a change that must not alter behaviour and compare the output:
//!
//! ```text
//! cargo run -p env-core --release --example fingerprint
//! ```
//!
//! Every line names a section or combination with its own hash, so a mismatch points at its cause;
//! the last line is the total. `tests/results_pinned.rs` runs sections 1 and 3 (the results, not
//! the error messages' wording) and holds them to the values pinned for the current
//! `PHYSICS_VERSION`. Everything is built from presets and JSON, not from Rust struct
//! literals, so the example survives refactors of the spec types unchanged.

use std::sync::Arc;

use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::fingerprint::{Fnv, XorShift};
use env_core::scenario::SCENARIO_PRESETS;
use env_core::trajectory::{Reference, TrajectoryLimits, TrajectorySpec, PRESET_NAMES};
use env_core::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What this example hashes beyond the shared [`Fnv`] methods.
trait HashReference {
    fn reference(&mut self, r: &Reference);
}

impl HashReference for Fnv {
    fn reference(&mut self, r: &Reference) {
        self.vec3(&r.q);
        self.vec3(&r.qd);
        self.vec3(&r.qdd);
    }
}

/// The fixed pseudo-random actions.
trait Actions {
    /// An action in [−0.6, 0.6]³.
    fn action(&mut self) -> Vec3;
}

impl Actions for XorShift {
    fn action(&mut self) -> Vec3 {
        Vec3::from_fn(|_, _| 1.2 * self.next_f64() - 0.6)
    }
}

/// Specs beyond the presets, as JSON, with the limits they are designed for.
const EXTRA_SPECS: [(&str, &str); 3] = [
    (
        "waypoints",
        r#"{"kind": "waypoints",
            "points_rad": [[0, 0, 0], [0.1, -0.1, 0.2], [0.2, 0.1, 0.4], [-0.05, 0.05, 0.6], [0, 0, 2]],
            "times_s": [0.0, 0.15, 0.3, 0.45, 4.5]}"#,
    ),
    (
        "ramped_cone",
        r#"{"kind": "cone", "half_angle_rad": 0.3, "frequency_hz": 0.8, "spin_rate_rad_s": -3.0,
            "amplitude_scale": [0.5, 1.0], "phase_rad": 0.3, "random_phase": true,
            "random_direction": true, "ramp_s": 0.25}"#,
    ),
    (
        "steps_random_start",
        r#"{"kind": "smooth_steps", "offset_rad": [0.1, -0.1, 2.0], "amplitude_rad": [0.1, 0.1, 0.2],
            "period_s": 0.2, "transition_s": 0.2, "start_at_offset": false}"#,
    ),
];

/// Invalid trajectory documents, each hashed with its error message.
const INVALID_SPECS: [&str; 12] = [
    r#"{"kind": "constant", "q_rad": [0, 0, 0], "typo": 1}"#,
    r#"{"kind": "multi_sine", "amplitude_rad": [[0.3], [0.2], []], "frequency_hz": [[0.5], [0.4], []], "phase": 1}"#,
    r#"{"kind": "spiral"}"#,
    r#"{"q_rad": [0, 0, 0]}"#,
    r#"{"kind": "cone", "frequency_hz": 0.5}"#,
    r#"{"kind": "multi_sine", "amplitude_rad": [[0.6, 0.5], [0.2], []], "frequency_hz": [[0.5, 0.2], [0.4], []]}"#,
    r#"{"kind": "multi_sine", "amplitude_rad": [[0.3], [0.2], []], "frequency_hz": [[0.5], [], []]}"#,
    r#"{"kind": "smooth_steps", "amplitude_rad": [0.5, 0.5, 0.5], "period_s": 2.0, "transition_s": 0.3}"#,
    r#"{"kind": "cone", "half_angle_rad": 0.5, "frequency_hz": 0.5, "spin_rate_rad_s": 5.0, "ramp_s": 0.1}"#,
    r#"{"kind": "lissajous", "amplitude_rad": [0.5, 0.5, 0.5], "base_frequency_hz": 0.1, "frequency_ratio": [1, 1, 30]}"#,
    r#"{"kind": "waypoints", "points_rad": [[0, 0, 0], [0.98, 0, 0], [0.98, 0, 0], [0, 0, 0]], "times_s": [0, 2, 2.5, 4.5]}"#,
    r#"{"kind": "constant", "q_rad": [0.8, 0, 0], "spread_rad": [0.3, 0, 0]}"#,
];

/// Every spec of the fingerprint: name, spec, limits.
pub fn specs() -> Vec<(String, TrajectorySpec, TrajectoryLimits)> {
    let mut v: Vec<_> = PRESET_NAMES
        .iter()
        .map(|n| {
            let limits =
                if *n == "aggressive" { TrajectoryLimits::stress() } else { TrajectoryLimits::default() };
            (n.to_string(), TrajectorySpec::preset(n).expect("preset"), limits)
        })
        .collect();
    for (name, json) in EXTRA_SPECS {
        let spec: TrajectorySpec = serde_json::from_str(json).expect("extra spec parses");
        let limits = if name == "steps_random_start" {
            TrajectoryLimits::stress()
        } else {
            TrajectoryLimits::default()
        };
        spec.validate(&limits).expect("extra spec validates");
        v.push((name.to_string(), spec, limits));
    }
    v
}

/// Section 1: JSON and samples of every spec.
pub fn trajectory_section(specs: &[(String, TrajectorySpec, TrajectoryLimits)]) -> u64 {
    let mut h = Fnv::new();
    for (name, spec, limits) in specs {
        h.str(name);
        h.str(&serde_json::to_string(spec).expect("spec serializes"));
        h.str(spec.name());
        for seed in 0..4 {
            let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(seed), limits);
            h.str(traj.name());
            for n in -20..=200 {
                h.reference(&spec.sample(&traj, f64::from(n) * 0.0371));
            }
            for t in [1e3, 1e5 + 0.37, 1e6 + 0.5, 1e7 + 1.9, 12345.678, -1e3, 0.0, f64::MIN_POSITIVE] {
                h.reference(&spec.sample(&traj, t));
            }
        }
    }
    h.0
}

/// Section 2: error messages of invalid documents.
fn error_section() -> u64 {
    let mut h = Fnv::new();
    for json in INVALID_SPECS {
        let message = match serde_json::from_str::<TrajectorySpec>(json) {
            Err(e) => format!("parse: {e}"),
            Ok(spec) => match spec.validate(&TrajectoryLimits::default()) {
                Err(e) => format!("validate: {} | {} | {} | {e}", e.field, e.value, e.allowed),
                Ok(()) => panic!("{json} was accepted"),
            },
        };
        println!("  error: {message}");
        h.str(&message);
    }
    h.0
}

/// Up to `steps` steps of `env` with actions from `actions`, hashed into `h`.
fn rollout(h: &mut Fnv, env: &mut Env, actions: &mut XorShift, steps: u32) {
    for x in env.observation() {
        h.f32(*x);
    }
    h.reference(&env.reference());
    for _ in 0..steps {
        if env.is_done() {
            break;
        }
        let out = env.step(&actions.action(), &Vec3::zeros()).expect("episode not over");
        h.f64(out.reward);
        for term in out.terms.to_array() {
            h.f64(term);
        }
        h.u64(u64::from(out.terminated) | u64::from(out.truncated) << 1);
        h.str(out.termination.map_or("none", |t| t.as_str()));
        for x in env.observation() {
            h.f32(*x);
        }
        h.reference(&env.reference());
        h.vec3(&env.state().q);
        h.vec3(&env.state().qd);
        h.vec3(&env.applied_torque());
    }
    for m in env.running_metrics().to_array() {
        h.f64(m);
    }
    if let Some(m) = env.last_episode_metrics() {
        for x in m.to_array() {
            h.f64(x);
        }
    }
}

/// Section 3: episodes of every scenario × spec; prints one line per combination.
pub fn episode_section(specs: &[(String, TrajectorySpec, TrajectoryLimits)]) -> u64 {
    let mut total = Fnv::new();
    for scenario in SCENARIO_PRESETS {
        for (index, (name, spec, limits)) in specs.iter().enumerate() {
            let mut config = EnvConfig::preset(scenario).expect("scenario preset");
            config.trajectory = spec.clone();
            config.trajectory_limits = *limits;
            config.validate().unwrap_or_else(|e| panic!("{scenario} × {name}: {e}"));
            let mut h = Fnv::new();
            let mut actions = XorShift(0x9e37_79b9_7f4a_7c15 ^ (index as u64 + 1));
            let mut env = Env::new(Arc::new(config), 2024);
            rollout(&mut h, &mut env, &mut actions, 300);
            env.reset(Some(7));
            rollout(&mut h, &mut env, &mut actions, 300);
            env.reset(None);
            rollout(&mut h, &mut env, &mut actions, 300);
            println!("{scenario:>10} × {name:<20} {:016x}", h.0);
            total.u64(h.0);
        }
    }
    total.0
}

fn main() {
    let specs = specs();
    let trajectories = trajectory_section(&specs);
    println!("trajectories {trajectories:016x}");
    let errors = error_section();
    println!("errors       {errors:016x}");
    let episodes = episode_section(&specs);
    println!("episodes     {episodes:016x}");
    let mut total = Fnv::new();
    for part in [trajectories, errors, episodes] {
        total.u64(part);
    }
    println!("fingerprint  {:016x}", total.0);
}
