//! Behaviour fingerprint of the baselines: one 64-bit hash of the closed loops and the residual
//! action mode, the sibling of `cargo run -p env-core --release --example fingerprint` (which
//! covers the environments alone). A refactor that must not change behaviour keeps both hashes.
//!
//! It hashes (FNV-1a over the raw bits of every f64/f32 and the bytes of every string):
//!
//! 1. `closed_loop`: for every scenario preset × every controller preset (and a few overridden
//!    specs: each kind behind the rate filter, the tabulated fuzzy surface, the PID anti-windup
//!    variants), two seeded episodes through `baselines::closed_loop::run_episode_trace` (metrics,
//!    termination, the whole trace), and `evaluate` on two threads;
//! 2. `residual_env`: the residual action mode of one environment, τ_cmd = offset + τ_ctrl +
//!    s·a·τ_max, for every scenario × controller preset × s ∈ {1, 0.25}, with pseudo-random
//!    actions and offsets over three episodes (seeded, continued, reseeded), and the scaled
//!    torque mode (no controller, s = 0.5);
//! 3. `residual_batch`: the same mode on a batch of three environments for next-step, same-step
//!    and disabled autoreset (short horizons, so that episodes end and restart), with and without
//!    offsets.
//!
//! ```text
//! cargo run -p baselines --release --example closed_loop_fingerprint
//! ```
//!
//! Every line names a section or combination with its own hash; the last line is the total.
//! `tests/results_pinned.rs` runs the three sections and holds the total to the value pinned for
//! the current `PHYSICS_VERSION`.

use std::sync::Arc;

use baselines::closed_loop::{evaluate, run_episode_trace};
use baselines::residual::{ResidualBatch, ResidualEnv};
use baselines::ControllerSpec;
use env_core::batch::{AutoresetMode, BatchEnv, StepBuffers};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::fingerprint::{Fnv, XorShift};
use env_core::metrics::EpisodeMetrics;
use env_core::observation::OBS_DIM;
use env_core::scenario::SCENARIO_PRESETS;
use env_core::Vec3;

/// What this example hashes beyond the shared [`Fnv`] methods.
trait HashMetrics {
    fn metrics(&mut self, m: &EpisodeMetrics);
}

impl HashMetrics for Fnv {
    fn metrics(&mut self, m: &EpisodeMetrics) {
        m.to_array().iter().for_each(|x| self.f64(*x));
    }
}

/// The fixed pseudo-random actions and offsets.
trait Unit {
    /// A value in [−1, 1].
    fn unit(&mut self) -> f64;
}

impl Unit for XorShift {
    fn unit(&mut self) -> f64 {
        2.0 * self.next_f64() - 1.0
    }
}

/// Controller specs beyond the presets: (name, preset, overrides).
const EXTRA_SPECS: [(&str, &str, &str); 7] = [
    ("smc_filtered", "smc_sat", r#"{"rate_filter_hz": 80}"#),
    ("aflsmc_filtered", "aflsmc", r#"{"rate_filter_hz": 120, "leakage": 0.5}"#),
    ("aflsmc_lookup", "aflsmc", r#"{"fuzzy_lookup": true}"#),
    ("pid_filtered", "pid", r#"{"rate_filter_hz": 60}"#),
    ("pid_back_calculation", "pid", r#"{"anti_windup": "back_calculation"}"#),
    ("pid_plain", "pid", r#"{"anti_windup": "none", "ki": 80}"#),
    ("ctc_filtered", "ctc", r#"{"rate_filter_hz": 90, "zeta": 0.8}"#),
];

/// Every controller spec of the fingerprint.
pub fn specs() -> Vec<(String, ControllerSpec)> {
    let mut v: Vec<_> = ControllerSpec::preset_names()
        .iter()
        .map(|n| (n.to_string(), ControllerSpec::preset(n).expect("preset")))
        .collect();
    for (name, preset, overrides) in EXTRA_SPECS {
        let spec = ControllerSpec::preset(preset).unwrap().with_overrides(overrides).expect("override");
        v.push((name.to_string(), spec));
    }
    v
}

fn config(scenario: &str, horizon_steps: Option<u32>) -> Arc<EnvConfig> {
    let mut c = EnvConfig::preset(scenario).expect("scenario preset");
    if let Some(h) = horizon_steps {
        c.horizon_steps = h;
    }
    c.validate().expect("valid");
    Arc::new(c)
}

/// Section 1: closed loops of every scenario × spec.
pub fn closed_loop_section(specs: &[(String, ControllerSpec)]) -> u64 {
    let mut total = Fnv::new();
    for scenario in SCENARIO_PRESETS {
        let config = config(scenario, Some(1500));
        let mut line = Fnv::new();
        for (name, spec) in specs {
            let mut h = Fnv::new();
            h.str(name);
            h.str(&spec.to_json());
            for seed in [0, 31] {
                let (result, trace) = run_episode_trace(&config, spec, seed).expect("episode");
                h.u64(result.seed);
                h.metrics(&result.metrics);
                h.str(result.termination.map_or("none", |t| t.as_str()));
                for k in 0..trace.len() {
                    h.f64(trace.t[k]);
                    for row in [&trace.q[k], &trace.q_d[k], &trace.tau_cmd[k], &trace.tau[k]] {
                        row.iter().for_each(|x| h.f64(*x));
                    }
                }
            }
            line.u64(h.0);
        }
        let results = evaluate(&config, &ControllerSpec::preset("aflsmc").unwrap(), &[3, 4, 5], 2).unwrap();
        for r in &results {
            line.u64(r.seed);
            line.metrics(&r.metrics);
        }
        println!("closed_loop    {scenario:>10} {:016x}", line.0);
        total.u64(line.0);
    }
    total.0
}

/// Steps one residual environment until its episode ends or `steps` are taken.
fn residual_rollout(h: &mut Fnv, env: &mut ResidualEnv, rng: &mut XorShift, steps: u32) {
    env.env().observation().iter().for_each(|x| h.f32(*x));
    for k in 0..steps {
        let action = Vec3::from_fn(|_, _| rng.unit());
        let offset = if k % 3 == 0 { Vec3::from_fn(|_, _| 0.2 * rng.unit()) } else { Vec3::zeros() };
        let Ok(out) = env.step(&action, &offset) else {
            h.str("episode over");
            break;
        };
        h.f64(out.reward);
        out.terms.to_array().iter().for_each(|x| h.f64(*x));
        h.u64(u64::from(out.terminated) | u64::from(out.truncated) << 1);
        h.str(out.termination.map_or("none", |t| t.as_str()));
        env.env().observation().iter().for_each(|x| h.f32(*x));
        h.vec3(&env.env().state().q);
        h.vec3(&env.env().state().qd);
        h.vec3(&env.env().applied_torque());
        if out.terminated || out.truncated {
            break;
        }
    }
    h.metrics(&env.env().running_metrics());
    if let Some(m) = env.env().last_episode_metrics() {
        h.metrics(&m);
    }
}

/// Section 2: one residual environment per scenario × spec × scale.
pub fn residual_env_section(specs: &[(String, ControllerSpec)]) -> u64 {
    let mut total = Fnv::new();
    for scenario in SCENARIO_PRESETS {
        let config = config(scenario, Some(400));
        let mut line = Fnv::new();
        let mut cases: Vec<(Option<&ControllerSpec>, f64)> = vec![(None, 0.5)];
        for (_, spec) in specs {
            cases.push((Some(spec), 1.0));
            cases.push((Some(spec), 0.25));
        }
        for (index, (spec, scale)) in cases.into_iter().enumerate() {
            let mut h = Fnv::new();
            let mut rng = XorShift(0x9e37_79b9_7f4a_7c15 ^ (index as u64 + 1));
            let env = Env::new(Arc::clone(&config), 11);
            let mut env = ResidualEnv::new(env, scale, spec).expect("residual env");
            residual_rollout(&mut h, &mut env, &mut rng, 1000);
            residual_rollout(&mut h, &mut env, &mut rng, 10);
            env.reset(None);
            residual_rollout(&mut h, &mut env, &mut rng, 150);
            env.reset(Some(3));
            residual_rollout(&mut h, &mut env, &mut rng, 150);
            line.u64(h.0);
        }
        println!("residual_env   {scenario:>10} {:016x}", line.0);
        total.u64(line.0);
    }
    total.0
}

/// Section 3: residual batches.
pub fn residual_batch_section() -> u64 {
    let mut total = Fnv::new();
    let n = 3;
    for scenario in ["disturbed", "noisy", "stress"] {
        let config = config(scenario, Some(120));
        for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep, AutoresetMode::Disabled] {
            let mut line = Fnv::new();
            for (index, preset) in
                [None, Some("smc"), Some("aflsmc"), Some("pid"), Some("ctc"), Some("smc_tanh")]
                    .into_iter()
                    .enumerate()
            {
                let spec = preset.map(|p| ControllerSpec::preset(p).unwrap());
                let scale = if index % 2 == 0 { 0.3 } else { 1.0 };
                let batch = BatchEnv::new(Arc::clone(&config), n, 40, mode, 1).expect("batch");
                let mut batch = ResidualBatch::new(batch, scale, spec.as_ref()).expect("residual batch");
                let mut rng = XorShift(0x2545_f491_4f6c_dd1d ^ (index as u64 + 7));
                let mut h = Fnv::new();
                let (mut actions, mut offsets) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
                let mut obs = vec![0f32; n * OBS_DIM];
                let mut rewards = vec![0f32; n];
                let (mut terminated, mut truncated) = (vec![false; n], vec![false; n]);
                let mut terms = vec![0f32; n * 5];
                let mut codes = vec![0u8; n];
                for k in 0..300 {
                    actions.iter_mut().for_each(|a| *a = rng.unit());
                    offsets.iter_mut().for_each(|o| *o = 0.1 * rng.unit());
                    let with_offsets = k % 2 == 1;
                    if let Err(e) = batch.step(&actions, with_offsets.then_some(offsets.as_slice())) {
                        h.str(&e.to_string());
                        break;
                    }
                    batch
                        .batch()
                        .write_step(StepBuffers {
                            obs: &mut obs,
                            rewards: &mut rewards,
                            terminated: &mut terminated,
                            truncated: &mut truncated,
                            reward_terms: &mut terms,
                            termination: &mut codes,
                        })
                        .unwrap();
                    obs.iter().chain(&rewards).chain(&terms).for_each(|x| h.f32(*x));
                    for i in 0..n {
                        h.u64(u64::from(terminated[i]) | u64::from(truncated[i]) << 1);
                        h.u64(u64::from(codes[i]) | u64::from(batch.batch().was_reset(i)) << 8);
                        if let Some(f) = batch.batch().final_observation(i) {
                            f.iter().for_each(|x| h.f32(*x));
                        }
                        if let Some(m) = batch.batch().final_metrics(i) {
                            h.metrics(&m);
                        }
                        h.vec3(&batch.batch().env(i).applied_torque());
                    }
                }
                line.u64(h.0);
            }
            println!("residual_batch {scenario:>10} {mode:?} {:016x}", line.0);
            total.u64(line.0);
        }
    }
    total.0
}

fn main() {
    let specs = specs();
    let closed_loop = closed_loop_section(&specs);
    println!("closed_loop    {closed_loop:016x}");
    let residual_env = residual_env_section(&specs);
    println!("residual_env   {residual_env:016x}");
    let residual_batch = residual_batch_section();
    println!("residual_batch {residual_batch:016x}");
    let mut total = Fnv::new();
    for part in [closed_loop, residual_env, residual_batch] {
        total.u64(part);
    }
    println!("fingerprint    {:016x}", total.0);
}
