//! Closed-loop behaviour of the estimation stage, the model-based CTC and the noise-robust
//! adaptation (issue 13). Debug builds run fewer seeds and shorter episodes.

use std::sync::Arc;

use baselines::aflsmc::{Aflsmc, AflsmcGains};
use baselines::closed_loop::{evaluate, run_with, EpisodeResult};
use baselines::{ControllerBatch, ControllerSpec};
use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::observation::OBS_DIM;
use env_core::scenario::ScenarioSpec;
use env_core::trajectory::TrajectorySpec;

fn seeds(debug: usize, release: usize) -> Vec<u64> {
    let n = if cfg!(debug_assertions) { debug } else { release };
    (0..n as u64).collect()
}

fn config(name: &str) -> Arc<EnvConfig> {
    let mut c = EnvConfig::preset(name).unwrap();
    if cfg!(debug_assertions) {
        c.horizon_steps = 1500;
    }
    Arc::new(c)
}

fn spec(name: &str, overrides: &str) -> ControllerSpec {
    ControllerSpec::preset(name).unwrap().with_overrides(overrides).unwrap()
}

fn mean(results: &[EpisodeResult], f: impl Fn(&EpisodeResult) -> f64) -> f64 {
    results.iter().map(f).sum::<f64>() / results.len() as f64
}

/// A low-bandwidth Kalman filter (σ_a = 1 rad/s², σ_d = 100 rad/s³).
const KALMAN: &str =
    r#"{"estimator": {"kind": "kalman", "accel_noise_rad_s2": 1, "disturbance_drift_rad_s3": 100}}"#;

/// On `noisy` (quantized, noisy, finite-differenced angles) the Kalman filter in front of the
/// sliding-mode laws removes most of the noise-driven chattering and energy, at a bounded cost in
/// accuracy. Levant's model-free differentiator keeps the loops stable only with an L above the
/// jerk of the loop's own transients (≈ 1e5 rad/s³ here), where it filters little
/// (docs/controllers.md): it is checked for stability, not for a gain.
#[test]
fn estimators_cut_noise_driven_chattering() {
    let config = config("noisy");
    let seeds = seeds(2, 6);
    for name in ["smc_sat", "aflsmc"] {
        let raw = evaluate(&config, &spec(name, "{}"), &seeds, 0).unwrap();
        let kf = evaluate(&config, &spec(name, KALMAN), &seeds, 0).unwrap();
        let lev_spec = spec(name, r#"{"estimator": {"kind": "levant", "lipschitz": 1e5}}"#);
        let lev = evaluate(&config, &lev_spec, &seeds, 0).unwrap();
        let chat = |r: &[EpisodeResult]| mean(r, |e| e.metrics.chattering);
        let energy = |r: &[EpisodeResult]| mean(r, |e| e.metrics.energy_j);
        let rmse = |r: &[EpisodeResult]| mean(r, |e| e.metrics.rmse_deg);
        assert!(chat(&kf) < 0.05 * chat(&raw), "{name}: Kalman {} vs raw {}", chat(&kf), chat(&raw));
        assert!(energy(&kf) < 0.5 * energy(&raw), "{name}: energy {} vs {}", energy(&kf), energy(&raw));
        assert!(rmse(&kf) < 0.15, "{name}: rmse {}°", rmse(&kf));
        assert!(rmse(&lev) < 0.5, "{name}: Levant rmse {}°", rmse(&lev));
        assert!(kf.iter().chain(&lev).all(|r| !r.metrics.failed));
    }
}

/// With perfect sensors the estimators stay out of the way: the nominal-scenario accuracy of
/// AFLSMC is kept within a small factor (the filter's model ignores nothing there but its lag).
#[test]
fn estimators_keep_clean_sensor_accuracy() {
    let config = config("nominal");
    let seeds = seeds(1, 3);
    let raw = evaluate(&config, &spec("aflsmc", "{}"), &seeds, 0).unwrap();
    let fast_kf = r#"{"estimator": {"kind": "kalman"}}"#;
    let kf = evaluate(&config, &spec("aflsmc", fast_kf), &seeds, 0).unwrap();
    let rmse = |r: &[EpisodeResult]| mean(r, |e| e.metrics.rmse_deg);
    assert!(rmse(&kf) < 3.0 * rmse(&raw) + 1e-3, "Kalman {}° vs raw {}°", rmse(&kf), rmse(&raw));
}

/// The paper's adaptation integrates s, noise included: on a noise-only problem (nominal plant
/// with the model exact, no disturbance, a set-point, the `stress` sensors) θ drifts to its
/// projection bound. A dead zone above the noise level of s with a little leakage keeps it near 0.
#[test]
fn dead_zone_and_leakage_stop_parameter_drift_on_noise() {
    let mut c = EnvConfig::preset("nominal").unwrap();
    c.trajectory = TrajectorySpec::preset("constant").unwrap();
    c.scenario.sensor = ScenarioSpec::preset("stress").unwrap().sensor;
    c.horizon_steps = if cfg!(debug_assertions) { 5_000 } else { 20_000 };
    c.validate().unwrap();
    let config = Arc::new(c);
    let run = |gains: AflsmcGains| {
        let mut controller = Aflsmc::new(&gains, &config.scenario.nominal, config.dt_s).unwrap();
        run_with(&config, &mut controller, 2, |_, _| {});
        controller.theta_max_abs()
    };
    let paper = AflsmcGains::default();
    let drift = run(paper.clone());
    assert!(drift >= 0.99 * paper.theta_max, "the paper's law drifts to the bound: |θ| = {drift}");
    let robust = run(AflsmcGains { dead_zone: [1.0; 3], leakage: 1.0, ..paper.clone() });
    assert!(robust < 0.05 * paper.theta_max, "dead zone + leakage: |θ| = {robust}");
}

/// With the nominal friction and the integral term, CTC beats PID where the model is right
/// (`nominal`) and where it is merely uncertain (`uncertain`). Before issue 13 the frictionless,
/// integrator-free CTC had 0.39° on `nominal` against PID's 0.07°.
#[test]
fn ctc_beats_pid_where_the_model_is_right() {
    for scenario in ["nominal", "uncertain"] {
        let config = config(scenario);
        let seeds = seeds(2, 8);
        let ctc = evaluate(&config, &spec("ctc", "{}"), &seeds, 0).unwrap();
        let pid = evaluate(&config, &spec("pid", "{}"), &seeds, 0).unwrap();
        let (rc, rp) = (mean(&ctc, |e| e.metrics.rmse_deg), mean(&pid, |e| e.metrics.rmse_deg));
        assert!(rc < 0.75 * rp, "{scenario}: CTC {rc}° not below 0.75 × PID's {rp}°");
    }
    // Without friction compensation CTC is the old straw man on `nominal`.
    let config = config("nominal");
    let old =
        evaluate(&config, &spec("ctc", r#"{"friction": false, "ki": 0, "omega_n": 30}"#), &[0], 1).unwrap();
    assert!(old[0].metrics.rmse_deg > 0.2, "{}", old[0].metrics.rmse_deg);
}

/// The estimator lives in the controller: the batched predict path (observations → f32 actions
/// → BatchEnv) still gives bit-identical metrics to the Rust closed loop, and so do the shipped
/// tuned presets.
#[test]
fn estimated_controllers_match_the_batched_path_bit_for_bit() {
    let mut c = EnvConfig::preset("stress").unwrap();
    c.horizon_steps = 800;
    let config = Arc::new(c);
    let mut specs = vec![
        spec("aflsmc", r#"{"estimator": {"kind": "kalman", "delay_steps": 1}}"#),
        spec("smc_sat", r#"{"estimator": {"kind": "levant", "lipschitz": 1e5}, "rate_filter_hz": 200}"#),
        spec("ctc", KALMAN),
    ];
    specs.extend(baselines::tuned::tuned_preset_names().iter().map(|n| ControllerSpec::preset(n).unwrap()));
    for spec in &specs {
        let n = 3;
        let mut envs = BatchEnv::new(Arc::clone(&config), n, 100, AutoresetMode::Disabled, 1).unwrap();
        let mut batch = ControllerBatch::new(spec, &config.scenario.nominal, config.dt_s, n).unwrap();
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
        let reference = evaluate(&config, spec, &seeds, 1).unwrap();
        for (r, f) in reference.iter().zip(&finals) {
            assert_eq!(r.metrics, f.unwrap(), "{} seed {}", spec.to_json(), r.seed);
        }
    }
}

/// Bad estimator descriptions are errors naming the field.
#[test]
fn estimator_errors_name_the_field() {
    let afl = ControllerSpec::preset("aflsmc").unwrap();
    let e = afl.with_overrides(r#"{"estimator": "kalmann"}"#).unwrap_err();
    assert_eq!(e.field, "estimator");
    assert!(e.allowed.contains("none, kalman, levant"), "{e}");
    let e =
        afl.with_overrides(r#"{"estimator": {"kind": "kalman", "measurement_noise_rad": 0}}"#).unwrap_err();
    assert_eq!(e.field, "estimator.measurement_noise_rad");
    let e = afl.with_overrides(r#"{"estimator": {"kind": "levant", "lipschitz": -5}}"#).unwrap_err();
    assert_eq!(e.field, "estimator.lipschitz");
    let e = afl.with_overrides(r#"{"estimator": {"kind": "kalman", "noise": 1}}"#).unwrap_err();
    assert_eq!(e.field, "estimator");
    assert!(e.allowed.contains("noise"), "{e}");
    let ctc = ControllerSpec::preset("ctc").unwrap();
    assert_eq!(ctc.with_overrides(r#"{"ki": 1e9}"#).unwrap_err().field, "ki[0]");
    // Every kind accepts the estimator.
    for name in ["smc", "aflsmc", "pid", "ctc"] {
        let s = spec(name, r#"{"estimator": "kalman"}"#);
        assert!(s.to_json().contains(r#""estimator":{"kind":"kalman""#), "{}", s.to_json());
        assert_eq!(ControllerSpec::from_json(&s.to_json()).unwrap(), s);
    }
}

/// A clone of a controller behind an estimator carries the estimator's state: it continues bit for
/// bit where the original is (residual-mode environments deep-copy their controller).
#[test]
fn a_clone_of_an_estimated_controller_continues_bit_for_bit() {
    use baselines::Controller;
    use env_core::env::Env;
    use env_core::observation::decode;
    let config = config("noisy");
    for name in ["aflsmc@noisy", "ctc@stress"] {
        let mut c =
            ControllerSpec::preset(name).unwrap().build(&config.scenario.nominal, config.dt_s).unwrap();
        let mut env = Env::new(Arc::clone(&config), 4);
        let tau_max = config.scenario.nominal.torque_limit_nm;
        let mut observations = Vec::new();
        for _ in 0..400 {
            let obs = decode(env.observation(), &config.observation);
            observations.push(obs);
            let tau = c.act(&obs);
            let a = env_core::Vec3::from_fn(|i, _| (tau[i] / tau_max[i]).clamp(-1.0, 1.0));
            env.step(&a, &env_core::Vec3::zeros()).unwrap();
        }
        let mut copy = c.clone();
        for obs in &observations {
            assert_eq!(c.act(obs), copy.act(obs), "{name}");
        }
        copy.reset();
        assert_ne!(copy.act(&observations[0]), c.act(&observations[0]), "{name}: the copy is independent");
    }
}

/// On `stress` the paper's law has θ at (≥ 90 % of) its projection bound at the end of an episode
/// even with *perfect* sensors: there θ follows the large model error of the scenario (±60 %
/// inertia on the aggressive trajectory), not noise (the noise-only drift is the test above).
#[test]
fn theta_reaches_its_bound_on_stress_without_noise_too() {
    let mut c = (*config("stress")).clone();
    c.scenario.sensor = env_core::sensor::SensorSpec::PERFECT;
    let config = Arc::new(c);
    let paper = AflsmcGains::default();
    for seed in seeds(1, 3) {
        let mut raw = Aflsmc::new(&paper, &config.scenario.nominal, config.dt_s).unwrap();
        run_with(&config, &mut raw, seed, |_, _| {});
        let end = raw.theta_max_abs();
        assert!(end >= 0.9 * paper.theta_max, "seed {seed}: |θ| = {end} at the end with perfect sensors");
    }
}
