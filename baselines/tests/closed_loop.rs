//! Closed-loop behaviour of the reference controllers through `evaluate` on the scenario presets.
//!
//! Debug builds run fewer seeds (the loop is ~20× slower unoptimized); release builds the full set.

use std::sync::Arc;

use baselines::action::{action_to_vec, torque_to_action};
use baselines::aflsmc::{Aflsmc, AflsmcGains};
use baselines::closed_loop::{
    evaluate, evaluate_residual, run_episode, run_episode_trace, run_residual_episode, run_with,
    EpisodeResult,
};
use baselines::Controller;
use baselines::{ControllerBatch, ControllerSpec};
use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::interval::Interval;
use env_core::observation::{decode, OBS_DIM};
use env_core::scenario::SCENARIO_PRESETS;
use env_core::trajectory::TrajectorySpec;
use env_core::Vec3;

fn seeds(debug: usize, release: usize) -> Vec<u64> {
    let n = if cfg!(debug_assertions) { debug } else { release };
    (0..n as u64).collect()
}

fn config(name: &str) -> Arc<EnvConfig> {
    Arc::new(EnvConfig::preset(name).unwrap())
}

fn spec(name: &str) -> ControllerSpec {
    ControllerSpec::preset(name).unwrap()
}

fn mean(results: &[EpisodeResult], f: impl Fn(&EpisodeResult) -> f64) -> f64 {
    results.iter().map(f).sum::<f64>() / results.len() as f64
}

#[test]
fn every_controller_converges_on_nominal() {
    let config = config("nominal");
    for name in ControllerSpec::preset_names() {
        let bound = match *name {
            "pid" => 0.5,
            "ctc" => 1.0,
            _ => 0.1,
        };
        for seed in seeds(1, 3) {
            let (r, trace) = run_episode_trace(&config, &spec(name), seed).unwrap();
            assert!(!r.metrics.failed, "{name} failed on seed {seed}: {:?}", r.termination);
            let after = trace.rmse_deg_after(1.0);
            assert!(after < bound, "{name} seed {seed}: rmse after 1 s = {after}° (bound {bound}°)");
            if name.starts_with("smc") || name.starts_with("aflsmc") {
                assert!(after < 0.5, "{name}: {after}");
            }
        }
    }
}

#[test]
fn sign_smc_chatters_and_aflsmc_does_not() {
    let config = config("nominal");
    let seeds = seeds(2, 6);
    let smc = evaluate(&config, &spec("smc"), &seeds, 0).unwrap();
    let afl = evaluate(&config, &spec("aflsmc"), &seeds, 0).unwrap();
    for (s, a) in smc.iter().zip(&afl) {
        let (ms, ma) = (s.metrics, a.metrics);
        assert!(ms.chattering > 300.0, "pure sign SMC should chatter: {}", ms.chattering);
        assert!(ms.hf_power > 0.9, "its torque power is high-frequency: {}", ms.hf_power);
        assert!(
            10.0 * ma.chattering <= ms.chattering,
            "AFLSMC chattering {} not 10× below sign SMC {}",
            ma.chattering,
            ms.chattering
        );
        // On the nominal plant AFLSMC also tracks better than sign SMC (≈ 0.002° against 0.03°).
        assert!(
            ma.rmse_deg <= ms.rmse_deg,
            "AFLSMC rmse {} not below sign SMC's {}",
            ma.rmse_deg,
            ms.rmse_deg
        );
    }
}

/// `smc_sat`'s boundary layer φ was chosen so that it spends the same chattering budget as
/// `aflsmc` on `disturbed` (scan in docs/controllers.md); at that budget AFLSMC tracks better.
#[test]
fn aflsmc_beats_smc_with_boundary_layer_at_matched_chattering_on_disturbed() {
    let config = config("disturbed");
    let seeds = seeds(3, 16);
    let afl = evaluate(&config, &spec("aflsmc"), &seeds, 0).unwrap();
    let sat = evaluate(&config, &spec("smc_sat"), &seeds, 0).unwrap();
    let chat = |r: &[EpisodeResult]| mean(r, |e| e.metrics.chattering);
    let rmse = |r: &[EpisodeResult]| mean(r, |e| e.metrics.rmse_deg);
    let (ca, cs) = (chat(&afl), chat(&sat));
    assert!((ca / cs - 1.0).abs() < 0.15, "chattering budgets differ: AFLSMC {ca}, smc_sat {cs}");
    let (ra, rs) = (rmse(&afl), rmse(&sat));
    assert!(ra < 0.8 * rs, "AFLSMC rmse {ra}° not below 0.8 × smc_sat's {rs}°");
    assert!(afl.iter().chain(&sat).all(|r| !r.metrics.failed));
}

#[test]
fn adaptation_converges_to_a_constant_disturbance_torque() {
    let mut c = EnvConfig::preset("nominal").unwrap();
    c.trajectory = TrajectorySpec::preset("constant").unwrap();
    c.scenario.disturbance.step_amplitude_nm = Interval::fixed(0.12);
    c.scenario.disturbance.step_time_s = Interval::fixed(0.2);
    c.horizon_steps = 2000;
    c.validate().unwrap();
    let config = Arc::new(c);
    let mut controller = Aflsmc::new(&AflsmcGains::default(), &config.scenario.nominal, config.dt_s).unwrap();
    let mut d = None;
    run_with(&config, &mut controller, 5, |env, _| d = Some(env.sampled().disturbance.step));
    // The estimate of the last step: f̂ must have converged to the step torque d (same sign).
    let d = d.unwrap();
    let f = controller.last_estimate();
    for j in 0..3 {
        assert!((f[j] - d[j]).abs() < 0.01, "axis {j}: f̂ = {} but d = {}", f[j], d[j]);
    }
}

#[test]
fn theta_stays_bounded_over_a_60_s_stress_episode() {
    let mut c = EnvConfig::preset("stress").unwrap();
    c.horizon_steps = 60_000;
    let config = Arc::new(c);
    let gains = AflsmcGains::default();
    let mut controller = Aflsmc::new(&gains, &config.scenario.nominal, config.dt_s).unwrap();
    let mut env = Env::new(Arc::clone(&config), 3);
    let tau_max = config.scenario.nominal.torque_limit_nm;
    let mut worst: f64 = 0.0;
    while !env.is_done() {
        let tau = controller.act(&decode(env.observation(), &config.observation));
        assert!(tau.iter().all(|t| t.is_finite()), "non-finite torque at step {}", env.step_index());
        worst = worst.max(controller.theta_max_abs());
        assert!(worst <= gains.theta_max, "|θ| = {worst} > θ_max at step {}", env.step_index());
        env.step(&action_to_vec(&torque_to_action(&tau, &tau_max)), &Vec3::zeros()).unwrap();
    }
    let m = env.last_episode_metrics().unwrap();
    assert!(!m.failed);
    assert_eq!(m.steps, config.horizon_steps);
    assert!(worst > 0.0, "the adaptation was active");
}

#[test]
fn no_controller_produces_non_finite_torque() {
    let seeds = seeds(1, 3);
    for scenario in SCENARIO_PRESETS {
        let mut c = EnvConfig::preset(scenario).unwrap();
        if cfg!(debug_assertions) {
            c.horizon_steps = 1500;
        }
        let config = Arc::new(c);
        for name in ControllerSpec::preset_names() {
            for &seed in &seeds {
                let (r, trace) = run_episode_trace(&config, &spec(name), seed).unwrap();
                assert!(
                    trace.tau_cmd.iter().flatten().all(|t| t.is_finite()),
                    "{name} on {scenario}/{seed}: non-finite torque"
                );
                assert!(r.metrics.rmse_deg.is_finite());
            }
        }
    }
}

#[test]
fn evaluate_is_identical_for_any_thread_count() {
    let config = config("disturbed");
    let seeds: Vec<u64> = (10..10 + seeds(3, 8).len() as u64).collect();
    let one = evaluate(&config, &spec("aflsmc"), &seeds, 1).unwrap();
    assert_eq!(one, evaluate(&config, &spec("aflsmc"), &seeds, 2).unwrap());
    assert_eq!(one, evaluate(&config, &spec("aflsmc"), &seeds, 0).unwrap());
    assert_eq!(one.iter().map(|r| r.seed).collect::<Vec<_>>(), seeds);
}

/// The batched predict path (observations → f32 actions → BatchEnv) gives bit-identical metrics
/// to the Rust closed loop.
#[test]
fn batched_predict_path_matches_the_closed_loop_bit_for_bit() {
    for scenario in ["disturbed", "noisy"] {
        let mut c = EnvConfig::preset(scenario).unwrap();
        c.horizon_steps = 1000;
        let config = Arc::new(c);
        for name in ["smc", "aflsmc", "pid", "ctc"] {
            let n = 4;
            let mut envs = BatchEnv::new(Arc::clone(&config), n, 100, AutoresetMode::Disabled, 1).unwrap();
            let mut batch =
                ControllerBatch::new(&spec(name), &config.scenario.nominal, config.dt_s, n).unwrap();
            let mut obs = vec![0.0f32; n * OBS_DIM];
            let mut actions = vec![0.0f32; 3 * n];
            let mut finals = vec![None; n];
            let mut start = Some(vec![true; n]);
            while finals.iter().any(Option::is_none) {
                envs.write_observations(&mut obs).unwrap();
                batch.act_normalized(&obs, &config.observation, start.as_deref(), &mut actions, 1).unwrap();
                start = None;
                let a: Vec<f64> = actions.iter().map(|&x| f64::from(x)).collect();
                envs.step(&a, None).unwrap();
                for (i, f) in finals.iter_mut().enumerate() {
                    if let Some(m) = envs.final_metrics(i) {
                        *f = Some(m);
                    }
                }
            }
            let seeds: Vec<u64> = (100..100 + n as u64).collect();
            let reference = evaluate(&config, &spec(name), &seeds, 1).unwrap();
            for (r, f) in reference.iter().zip(&finals) {
                assert_eq!(r.metrics, f.unwrap(), "{name} on {scenario}, seed {}", r.seed);
            }
        }
    }
}

#[test]
fn controllers_reset_between_episodes() {
    let config = config("disturbed");
    let s = spec("aflsmc");
    let mut controller = s.build(&config.scenario.nominal, config.dt_s).unwrap();
    let first = run_with(&config, &mut controller, 7, |_, _| {});
    run_with(&config, &mut controller, 8, |_, _| {});
    let again = run_with(&config, &mut controller, 7, |_, _| {});
    assert_eq!(first, again);
    let _: &dyn Controller = &controller;
}

#[test]
fn rate_filter_reduces_noise_driven_chattering() {
    let mut c = EnvConfig::preset("noisy").unwrap();
    c.horizon_steps = 2000;
    let config = Arc::new(c);
    let plain = spec("smc_sat");
    let filtered = plain.with_overrides(r#"{"rate_filter_hz": 100}"#).unwrap();
    let a = evaluate(&config, &plain, &[1], 1).unwrap()[0].metrics;
    let b = evaluate(&config, &filtered, &[1], 1).unwrap()[0].metrics;
    assert!(b.chattering < 0.8 * a.chattering, "filtered {} vs plain {}", b.chattering, a.chattering);
    assert!(!b.failed && b.rmse_deg < 0.5);
}

/// With the zero policy a residual episode is the controller's own closed loop, bit for bit, for
/// any action scale; a non-zero policy changes the episode.
#[test]
fn zero_residual_policy_is_the_controller_bit_for_bit() {
    let mut c = EnvConfig::preset("disturbed").unwrap();
    c.horizon_steps = 1500;
    let config = Arc::new(c);
    let seeds = [7, 8];
    for name in ["smc", "aflsmc", "pid", "ctc", "smc_sat"] {
        let reference = evaluate(&config, &spec(name), &seeds, 1).unwrap();
        for scale in [1.0, 0.2] {
            let zero = evaluate_residual(&config, &spec(name), scale, &seeds, 2, &|_| Vec3::zeros()).unwrap();
            assert_eq!(zero, reference, "{name} at s = {scale}");
        }
    }
    // A policy pushing against the tracking error's first component changes the episode.
    let scales = config.observation;
    let push = |obs: &[f32; OBS_DIM]| Vec3::new(decode(obs, &scales).e.x.signum(), 0.0, 0.0);
    let pushed = run_residual_episode(&config, &spec("ctc"), 0.5, 7, push).unwrap();
    let reference = evaluate(&config, &spec("ctc"), &[7], 1).unwrap()[0];
    assert_ne!(pushed.metrics, reference.metrics);
    assert!(pushed.metrics.rmse_deg > reference.metrics.rmse_deg, "{pushed:?}");
}

/// `evaluate_residual` is `run_residual_episode` per seed, for any thread count, and reports a
/// bad action scale or spec before any work.
#[test]
fn evaluate_residual_is_identical_for_any_thread_count() {
    let mut c = EnvConfig::preset("noisy").unwrap();
    c.horizon_steps = 800;
    let config = Arc::new(c);
    let policy = |obs: &[f32; OBS_DIM]| Vec3::new(-f64::from(obs[0]).clamp(-1.0, 1.0), 0.1, -0.1);
    let seeds = [3, 4, 5];
    let one = evaluate_residual(&config, &spec("aflsmc"), 0.3, &seeds, 1, &policy).unwrap();
    assert_eq!(one, evaluate_residual(&config, &spec("aflsmc"), 0.3, &seeds, 0, &policy).unwrap());
    for (r, &seed) in one.iter().zip(&seeds) {
        assert_eq!(*r, run_residual_episode(&config, &spec("aflsmc"), 0.3, seed, policy).unwrap());
    }
    let err = evaluate_residual(&config, &spec("pid"), 0.0, &seeds, 1, &policy).unwrap_err();
    assert_eq!(err.field, "action_scale");
}

/// `evaluate` steps its episodes in lane groups of eight (`env_core::batch::step_lanes`); every
/// episode's metrics and termination are bit for bit those of the episode run alone, for every
/// group remainder (1–9 seeds), thread count and scenario (stress fails episodes early, so lanes
/// end at different steps). SMC, AFLSMC and CTC take the split path (the group's nominal inverse
/// dynamics at once, `baselines::model::inverse_dynamics_group`), AFLSMC on its lookup surface
/// too.
#[test]
fn lane_group_evaluation_equals_single_episodes() {
    let bits = |m: &env_core::metrics::EpisodeMetrics| format!("{m:?}");
    for name in ["nominal", "noisy", "stress"] {
        let mut config = EnvConfig::preset(name).unwrap();
        config.horizon_steps = 600;
        let config = Arc::new(config);
        let mut specs: Vec<(&str, ControllerSpec)> =
            ["smc", "smc_integral", "aflsmc", "ctc"].iter().map(|&p| (p, spec(p))).collect();
        specs.push(("aflsmc lookup", spec("aflsmc").with_overrides(r#"{"fuzzy_lookup": true}"#).unwrap()));
        for (preset, spec) in &specs {
            let all: Vec<u64> = (0..9).map(|k| 500 + 7 * k).collect();
            for n in [1, 4, 5, 9] {
                for threads in [1, 2] {
                    let results = evaluate(&config, spec, &all[..n], threads).unwrap();
                    assert_eq!(results.len(), n);
                    for (result, &seed) in results.iter().zip(&all[..n]) {
                        let alone = run_episode(&config, spec, seed).unwrap();
                        assert_eq!(result.seed, seed);
                        assert_eq!(result.termination, alone.termination, "{name} {preset} seed {seed}");
                        assert_eq!(
                            bits(&result.metrics),
                            bits(&alone.metrics),
                            "{name} {preset} seed {seed}"
                        );
                        let (a, b) = (result.metrics.rmse_deg.to_bits(), alone.metrics.rmse_deg.to_bits());
                        assert_eq!(a, b, "{name} {preset} seed {seed}");
                    }
                }
            }
        }
    }
}

/// Every controller's [`Controller::needs`] is honest: acting on the observation decoded as far as
/// it says it reads ([`baselines::decode::decode_needed`], the other angles NaN) gives the bits of
/// acting on the full `decode`, step by step along closed-loop episodes, for every preset (the
/// tuned ones behind their estimators included) and each kind behind the rate filter.
#[test]
fn decoding_only_the_needed_angles_changes_no_torque() {
    use baselines::decode::{decode_needed, ObservationNeeds};
    let steps = if cfg!(debug_assertions) { 300 } else { 1500 };
    let mut specs: Vec<(String, ControllerSpec)> =
        ControllerSpec::all_preset_names().into_iter().map(|n| (n.to_string(), spec(n))).collect();
    for kind in ["smc", "aflsmc", "pid", "ctc"] {
        let filtered = spec(kind).with_overrides(r#"{"rate_filter_hz": 40}"#).unwrap();
        specs.push((format!("{kind}+filter"), filtered));
    }
    let mut kinds_without_angles = 0;
    for scenario in ["noisy", "disturbed"] {
        let config = config(scenario);
        let tau_max = config.scenario.nominal.torque_limit_nm;
        for (name, s) in &specs {
            let mut full = s.build(&config.scenario.nominal, config.dt_s).unwrap();
            let mut partial = full.clone();
            let needs = partial.needs();
            kinds_without_angles += usize::from(needs == ObservationNeeds::NO_ANGLES);
            let mut env = Env::new(Arc::clone(&config), 3);
            for k in 0..steps {
                let tau = full.act(&decode(env.observation(), &config.observation));
                let tau_partial = partial.act(&decode_needed(env.observation(), &config.observation, needs));
                let (a, b) = (tau.map(f64::to_bits), tau_partial.map(f64::to_bits));
                assert_eq!(a, b, "{name} on {scenario}, step {k}: {tau} vs {tau_partial} ({needs:?})");
                let outcome =
                    env.step(&action_to_vec(&torque_to_action(&tau, &tau_max)), &Vec3::zeros()).unwrap();
                if outcome.terminated || outcome.truncated {
                    break;
                }
            }
        }
    }
    assert!(kinds_without_angles > 0, "PID decodes no angle (the case that saves both atan2)");
}
