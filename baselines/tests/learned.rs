//! Learned policies in the Rust closed loop (`evaluate_policy`, `run_policy_trace`), with the
//! policy files of `policy/tests/fixtures` (written by `safetensors.numpy`) and hand-built ones.

use std::path::PathBuf;
use std::sync::Arc;

use baselines::closed_loop::{evaluate, evaluate_policy, run_policy_trace};
use baselines::residual::ResidualEnv;
use baselines::{ControllerSpec, LearnedPolicy};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::Vec3;
use policy::{ActionMode, EnvOptions, Layer, Linear, Mlp, OutputMap, PolicyFile};
use serde_json::{json, Map};

fn fixture(name: &str) -> LearnedPolicy {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../policy/tests/fixtures").join(name);
    LearnedPolicy::load(path).unwrap()
}

fn config(name: &str, horizon_steps: u32) -> Arc<EnvConfig> {
    let mut c = EnvConfig::preset(name).unwrap();
    c.horizon_steps = horizon_steps;
    Arc::new(c)
}

/// A policy whose network outputs zero for every observation.
fn zero_policy(options: EnvOptions, action_repeat: u32) -> PolicyFile {
    let layer = Layer::Linear(Linear { n_in: 26, n_out: 3, weight: vec![0.0; 78], bias: vec![0.0; 3] });
    let mlp = Mlp::new(26, None, vec![layer], OutputMap::Clip, vec![-1.0; 3], vec![1.0; 3]);
    PolicyFile { mlp, action_repeat, env_options: options, metadata: Default::default() }
}

fn residual(controller: &str, scale: f64) -> EnvOptions {
    EnvOptions {
        action_mode: ActionMode::Residual,
        residual_controller: Some(json!(controller)),
        residual_scale: scale,
        observation_scales: Vec::new(),
        raw: Map::new(),
    }
}

/// The closed loop as the Python evaluation runs a stable-baselines3 model: a decision every
/// `action_repeat` steps, clipped to [-1, 1] in float32, held in between.
fn reference_loop(
    config: &Arc<EnvConfig>,
    policy: &LearnedPolicy,
    seed: u64,
) -> env_core::metrics::EpisodeMetrics {
    let config = policy.config_for(config).unwrap();
    let mut env = ResidualEnv::new(Env::new(config, seed), policy.action_scale(), policy.residual()).unwrap();
    let mlp = &policy.file().mlp;
    let mut scratch = mlp.scratch(1);
    let mut a = [0.0f32; 3];
    for k in 0.. {
        if k % policy.action_repeat() == 0 {
            mlp.act(env.env().observation(), &mut a, &mut scratch).unwrap();
            a = a.map(|x| x.clamp(-1.0, 1.0));
        }
        let action = Vec3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]));
        let out = env.step(&action, &Vec3::zeros()).unwrap();
        if out.terminated || out.truncated {
            break;
        }
    }
    env.env().last_episode_metrics().unwrap()
}

#[test]
fn a_zero_residual_policy_is_the_controller_bit_for_bit() {
    let config = config("disturbed", 2000);
    let seeds = [0, 1, 2, 3];
    for (name, repeat) in [("aflsmc", 1), ("smc_sat", 7)] {
        let policy = LearnedPolicy::new(zero_policy(residual(name, 0.2), repeat)).unwrap();
        let learned = evaluate_policy(&config, &policy, &seeds, 2).unwrap();
        let controller = evaluate(&config, &ControllerSpec::preset(name).unwrap(), &seeds, 1).unwrap();
        assert_eq!(learned, controller, "{name}");
    }
}

#[test]
fn the_closed_loop_is_the_reference_loop_for_any_thread_count() {
    let config = config("disturbed", 1500);
    let seeds = [11, 12, 13, 14, 15];
    for name in ["ppo_like.safetensors", "sac_residual_like.safetensors", "plain_activations.safetensors"] {
        let policy = fixture(name);
        let one = evaluate_policy(&config, &policy, &seeds, 1).unwrap();
        assert_eq!(one, evaluate_policy(&config, &policy, &seeds, 2).unwrap(), "{name}");
        assert_eq!(one, evaluate_policy(&config, &policy, &seeds, 0).unwrap(), "{name}");
        for r in &one {
            assert_eq!(r.metrics, reference_loop(&config, &policy, r.seed), "{name} seed {}", r.seed);
        }
    }
}

#[test]
fn decisions_are_held_for_action_repeat_steps() {
    let policy = fixture("ppo_like.safetensors");
    assert_eq!(policy.action_repeat(), 10);
    let (result, trace) = run_policy_trace(&config("nominal", 300), &policy, 3).unwrap();
    assert_eq!(trace.len(), result.metrics.steps as usize);
    let mut changes = 0;
    for k in 1..trace.len() {
        if k % 10 != 0 {
            assert_eq!(trace.tau_cmd[k], trace.tau_cmd[k - 1], "step {k} is inside a hold");
        } else if trace.tau_cmd[k] != trace.tau_cmd[k - 1] {
            changes += 1;
        }
    }
    assert!(changes > 20, "the policy decides anew every 10 steps ({changes} changes)");
}

#[test]
fn the_policys_observation_scales_replace_the_suites() {
    let config = config("nominal", 500);
    let policy = fixture("plain_activations.safetensors");
    assert_eq!(policy.config_for(&config).unwrap().observation.angle_error_rad, 0.05);
    let mut file = policy.file().clone();
    file.env_options.observation_scales.clear();
    let unscaled = LearnedPolicy::new(file).unwrap();
    assert_eq!(unscaled.config_for(&config).unwrap().observation, config.observation);
    let a = evaluate_policy(&config, &policy, &[1], 1).unwrap();
    let b = evaluate_policy(&config, &unscaled, &[1], 1).unwrap();
    assert_ne!(a[0].metrics, b[0].metrics, "the policy sees observations scaled its way");
}

#[test]
fn an_unknown_residual_controller_is_named() {
    let err = LearnedPolicy::new(zero_policy(residual("lqr", 0.5), 1)).unwrap_err().to_string();
    assert!(err.contains("env_options.residual_controller") && err.contains("aflsmc"), "{err}");
    let mut options = residual("x", 0.5);
    options.residual_controller = Some(json!({"kind": "smc", "lambda": -1}));
    let err = LearnedPolicy::new(zero_policy(options, 1)).unwrap_err().to_string();
    assert!(err.contains("env_options.residual_controller") && err.contains("lambda"), "{err}");
    let mut options = residual("x", 0.5);
    options.residual_controller = Some(json!({"kind": "pid"}));
    let policy = LearnedPolicy::new(zero_policy(options, 1)).unwrap();
    assert_eq!(policy.residual().unwrap().kind(), "pid");
}
