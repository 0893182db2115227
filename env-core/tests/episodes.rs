//! Episode-level behaviour: seeding, batching, validation and guards.

use std::sync::Arc;

use env_core::batch::{ActionRows, AutoresetMode, BatchEnv, StepBuffers};
use env_core::config::EnvConfig;
use env_core::env::{Env, Termination};
use env_core::observation::OBS_DIM;
use env_core::scenario::SCENARIO_PRESETS;
use env_core::Vec3;

fn config(name: &str) -> Arc<EnvConfig> {
    Arc::new(EnvConfig::preset(name).unwrap())
}

/// A deterministic open-loop action sequence that excites all axes without leaving the workspace.
fn action(k: u32, i: usize) -> Vec3 {
    let t = f64::from(k) * 1e-3 + i as f64;
    Vec3::new(0.05 * (7.0 * t).sin(), 0.05 * (5.0 * t).cos(), 0.1 * (3.0 * t).sin())
}

fn run_episode(env: &mut Env, seed: u64, steps: u32) -> Vec<[f32; OBS_DIM]> {
    let mut trace = vec![*env.reset(Some(seed))];
    for k in 0..steps {
        if env.is_done() {
            break;
        }
        env.step(&action(k, 0), &Vec3::zeros()).unwrap();
        trace.push(*env.observation());
    }
    trace
}

#[test]
fn same_seed_gives_bit_identical_episodes() {
    for name in SCENARIO_PRESETS {
        let mut a = Env::new(config(name), 0);
        let mut b = Env::new(config(name), 99);
        let ta = run_episode(&mut a, 42, 500);
        let tb = run_episode(&mut b, 42, 500);
        assert_eq!(ta, tb, "{name}");
        assert_eq!(a.running_metrics(), b.running_metrics(), "{name}");
        let tc = run_episode(&mut b, 43, 500);
        if name != "nominal" {
            assert_ne!(ta, tc, "{name}: different seeds must differ");
            assert_ne!(a.sampled().plant, b.sampled().plant, "{name}");
        }
    }
}

/// Environment i of `n`, stepped alone as the next-step batch steps it: a finished episode is
/// reset by the next step (its action ignored). The observation and reward after each step.
fn next_step_reference(
    cfg: &Arc<EnvConfig>,
    n: usize,
    seed: u64,
    steps: u32,
) -> Vec<Vec<([f32; OBS_DIM], f32)>> {
    (0..n)
        .map(|i| {
            let mut env = Env::new(Arc::clone(cfg), seed + i as u64);
            (0..steps)
                .map(|k| {
                    if env.is_done() {
                        env.reset(None);
                        (*env.observation(), 0.0)
                    } else {
                        let out = env.step(&action(k, i), &Vec3::zeros()).unwrap();
                        (*env.observation(), out.reward as f32)
                    }
                })
                .collect()
        })
        .collect()
}

/// A batch equals its environments stepped alone, for every thread count, through `step` and
/// `step_into`: a small batch (the serial path) over 300 noisy steps, and one large enough for the
/// parallel path (runs of 64 handed to the threads, a short last run and a short last lane group)
/// with episodes ending and resetting on the way.
#[test]
fn batch_equals_sequential_for_any_thread_count() {
    for (preset, n, steps, horizon) in [("noisy", 37, 300, None), ("stress", 203, 90, Some(40))] {
        let mut cfg = EnvConfig::preset(preset).unwrap();
        if let Some(horizon) = horizon {
            cfg.horizon_steps = horizon;
        }
        check_batch_against_lone_envs(&Arc::new(cfg), n, steps);
    }
}

fn check_batch_against_lone_envs(cfg: &Arc<EnvConfig>, n: usize, steps: u32) {
    let seed = 1000;
    let reference = next_step_reference(cfg, n, seed, steps);
    for threads in [2, 3, 0, 1] {
        for into in [false, true] {
            let mut batch =
                BatchEnv::new(Arc::clone(cfg), n, seed, AutoresetMode::NextStep, threads).unwrap();
            let mut obs = vec![f32::NAN; n * OBS_DIM];
            let (mut rew, mut term, mut trunc, mut terms, mut codes) =
                (vec![f32::NAN; n], vec![false; n], vec![false; n], vec![0.0f32; 5 * n], vec![0u8; n]);
            for k in 0..steps {
                let actions: Vec<f64> =
                    (0..n).flat_map(|i| action(k, i).iter().copied().collect::<Vec<_>>()).collect();
                let out = StepBuffers {
                    obs: &mut obs,
                    rewards: &mut rew,
                    terminated: &mut term,
                    truncated: &mut trunc,
                    reward_terms: &mut terms,
                    termination: &mut codes,
                };
                if into {
                    batch.step_into(ActionRows::f64(&actions), None, out).unwrap();
                } else {
                    batch.step(&actions, None).unwrap();
                    batch.write_step(out).unwrap();
                }
                for i in 0..n {
                    let (want_obs, want_reward) = &reference[i][k as usize];
                    let at = format!("n {n}, threads {threads}, step_into {into}, env {i}, step {k}");
                    assert_eq!(&obs[i * OBS_DIM..(i + 1) * OBS_DIM], &want_obs[..], "{at}");
                    assert_eq!(rew[i].to_bits(), want_reward.to_bits(), "{at}");
                }
            }
        }
    }
}

/// With autoreset disabled, stepping ended environments is an error naming the first of them
/// that leaves every environment as it was, for every thread count.
#[test]
fn stepping_ended_environments_names_the_first_for_any_thread_count() {
    let mut cfg = EnvConfig::preset("uncertain").unwrap();
    cfg.horizon_steps = 5;
    let cfg = Arc::new(cfg);
    let n = 300;
    let zeros = vec![0.0; 3 * n];
    for threads in [1, 2, 3, 0] {
        let mut batch = BatchEnv::new(Arc::clone(&cfg), n, 1, AutoresetMode::Disabled, threads).unwrap();
        for _ in 0..5 {
            batch.step(&zeros, None).unwrap();
        }
        for i in [0, 150, 299] {
            batch.reset_one(i, Some(3));
        }
        match batch.step(&zeros, None) {
            Err(env_core::batch::BatchError::EpisodeOver { index }) => {
                assert_eq!(index, 1, "threads {threads}")
            }
            other => panic!("threads {threads}: expected EpisodeOver, got {other:?}"),
        }
        for (i, steps) in [(0, 0), (1, 5), (150, 0), (298, 5)] {
            assert_eq!(batch.env(i).step_index(), steps, "threads {threads}: environment {i} moved");
        }
    }
}

/// Same-step autoreset on the parallel path (runs of 64 on several threads): an environment whose
/// episode ends in a step shows the observation that ended it as its final observation and the
/// next episode's first as its observation, a lone environment's bits; the others show none.
#[test]
fn same_step_final_observations_match_lone_envs_for_any_thread_count() {
    let mut cfg = EnvConfig::preset("stress").unwrap();
    cfg.horizon_steps = 150;
    let cfg = Arc::new(cfg);
    let (n, seed) = (203, 40);
    // A full-torque push on every third environment ends its episodes early (workspace, rate
    // guard), each at its own step; the others reach the horizon.
    let push = |k: u32, i: usize| if i.is_multiple_of(3) { Vec3::new(0.3, 1.0, -0.5) } else { action(k, i) };
    for threads in [2, 3, 1] {
        let mut batch = BatchEnv::new(Arc::clone(&cfg), n, seed, AutoresetMode::SameStep, threads).unwrap();
        let mut lone: Vec<Env> = (0..n).map(|i| Env::new(Arc::clone(&cfg), seed + i as u64)).collect();
        let (mut ended, mut early) = (0, 0);
        for k in 0..400 {
            let actions: Vec<f64> =
                (0..n).flat_map(|i| push(k, i).iter().copied().collect::<Vec<_>>()).collect();
            batch.step(&actions, None).unwrap();
            for (i, env) in lone.iter_mut().enumerate() {
                let out = env.step(&push(k, i), &Vec3::zeros()).unwrap();
                let at = format!("threads {threads}, env {i}, step {k}");
                if out.terminated || out.truncated {
                    assert_eq!(batch.final_observation(i), Some(env.observation()), "{at}");
                    env.reset(None);
                    (ended, early) = (ended + 1, early + usize::from(out.terminated));
                } else {
                    assert_eq!(batch.final_observation(i), None, "{at}");
                }
                assert_eq!(batch.env(i).observation(), env.observation(), "{at}");
            }
        }
        assert!(ended > 2 * n && early > n / 3, "threads {threads}: {ended} ends, {early} early");
    }
}

#[test]
fn truncation_at_horizon_and_autoreset_modes() {
    let mut cfg = EnvConfig::preset("uncertain").unwrap();
    cfg.horizon_steps = 10;
    let cfg = Arc::new(cfg);
    let zeros = vec![0.0; 6];
    let mut next = BatchEnv::new(Arc::clone(&cfg), 2, 5, AutoresetMode::NextStep, 1).unwrap();
    for _ in 0..9 {
        next.step(&zeros, None).unwrap();
    }
    assert!(!next.env(0).is_done());
    next.step(&zeros, None).unwrap();
    assert!(next.env(0).is_done() && next.final_metrics(0).is_some());
    assert_eq!(next.final_metrics(0).unwrap().steps, 10);
    next.step(&zeros, None).unwrap();
    assert!(next.was_reset(0) && next.env(0).step_index() == 0);

    let mut same = BatchEnv::new(Arc::clone(&cfg), 2, 5, AutoresetMode::SameStep, 1).unwrap();
    for _ in 0..10 {
        same.step(&zeros, None).unwrap();
    }
    assert!(same.final_observation(1).is_some());
    assert_eq!(same.env(1).step_index(), 0, "same-step mode resets at once");

    let mut off = BatchEnv::new(cfg, 2, 5, AutoresetMode::Disabled, 1).unwrap();
    for _ in 0..10 {
        off.step(&zeros, None).unwrap();
    }
    assert!(off.step(&zeros, None).is_err());
    assert!(off.step(&zeros[..3], None).is_err(), "wrong action length is rejected");
}

#[test]
fn leaving_the_workspace_terminates_with_reason() {
    let mut env = Env::new(config("nominal"), 3);
    let mut reason = None;
    for _ in 0..5000 {
        let out = env.step(&Vec3::new(0.0, 1.0, 0.0), &Vec3::zeros()).unwrap();
        if out.terminated {
            reason = out.termination;
            break;
        }
    }
    assert_eq!(reason, Some(Termination::Workspace));
    assert!(env.last_episode_metrics().unwrap().failed);
    assert!(env.step(&Vec3::zeros(), &Vec3::zeros()).is_err(), "stepping a finished episode is an error");
    assert!(env.observation().iter().all(|v| v.is_finite()));
}

#[test]
fn the_ended_episodes_metrics_last_until_the_next_episode_steps() {
    let mut cfg = EnvConfig::preset("uncertain").unwrap();
    cfg.horizon_steps = 40;
    let mut env = Env::new(Arc::new(cfg), 5);
    assert_eq!(env.last_episode_metrics(), None, "no episode has ended yet");
    for k in 0..40 {
        env.step(&action(k, 0), &Vec3::zeros()).unwrap();
    }
    assert!(env.is_done());
    let ended = env.last_episode_metrics().expect("the episode ended");
    assert_eq!(ended.steps, 40);
    assert_eq!(env.running_metrics(), ended, "until a reset the running metrics are the ended ones");
    // Resets (with or without a seed) keep them; the new episode's own metrics start empty.
    env.reset(None);
    env.reset(Some(9));
    assert_eq!(env.last_episode_metrics(), Some(ended));
    assert_eq!(env.running_metrics().steps, 0);
    assert_eq!(env.reference(), Env::new(Arc::clone(env.config()), 9).reference(), "time 0 again");
    // The next episode's first step drops them and counts from one.
    env.step(&action(0, 0), &Vec3::zeros()).unwrap();
    assert_eq!(env.last_episode_metrics(), None);
    assert_eq!(env.running_metrics().steps, 1);
    // A reset in the middle of an episode keeps nothing of it.
    env.reset(None);
    assert_eq!((env.last_episode_metrics(), env.running_metrics().steps), (None, 0));
}

#[test]
fn non_finite_action_ends_with_non_finite_reason_and_finite_observation() {
    let mut env = Env::new(config("nominal"), 3);
    let out = env.step(&Vec3::new(f64::NAN, 0.0, 0.0), &Vec3::zeros()).unwrap();
    // NaN saturates to NaN and makes the state non-finite: the guard must catch it.
    assert!(out.terminated);
    assert_eq!(out.termination, Some(Termination::NonFinite));
    assert!(env.observation().iter().all(|v| v.is_finite()));
    // The observation kept is the reset's: so is the reference reported with it (time 0, not
    // the time after the step that diverged).
    assert_eq!(env.step_index(), 1);
    assert_eq!(env.reference(), env.config().trajectory.sample(env.trajectory(), 0.0));
}

#[test]
fn the_reference_is_the_trajectory_at_the_observations_time() {
    // On a trajectory whose reference moves every step, through an episode and a reset.
    let mut config = (*config("uncertain")).clone();
    config.horizon_steps = 50;
    let config = Arc::new(config);
    let mut env = Env::new(Arc::clone(&config), 5);
    for episode in 0..2 {
        let at = |env: &Env| config.trajectory.sample(env.trajectory(), env.time_s());
        assert_eq!(env.reference(), at(&env), "episode {episode} at its reset");
        while !env.is_done() {
            env.step(&Vec3::new(0.1, -0.2, 0.3), &Vec3::zeros()).unwrap();
            assert_eq!(env.reference(), at(&env), "episode {episode}, step {}", env.step_index());
        }
        assert_ne!(env.reference(), config.trajectory.sample(env.trajectory(), 0.0));
        env.reset(None);
    }
}

#[test]
fn invalid_configs_name_the_field() {
    let base = EnvConfig::preset("disturbed").unwrap();
    type Mutation = Box<dyn Fn(&mut EnvConfig)>;
    let cases: Vec<(Mutation, &str)> = vec![
        (Box::new(|c| c.dt_s = 0.0), "dt_s"),
        (Box::new(|c| c.dt_s = f64::NAN), "dt_s"),
        (Box::new(|c| c.substeps = 0), "substeps"),
        (Box::new(|c| c.horizon_steps = 0), "horizon_steps"),
        (Box::new(|c| c.workspace_beta_rad = 1.6), "workspace_beta_rad"),
        (Box::new(|c| c.scenario.nominal.inertia.izz = -1.0), "scenario.nominal.inertia.izz"),
        (Box::new(|c| c.scenario.nominal.torque_limit_nm[2] = 0.0), "scenario.nominal.torque_limit_nm[2]"),
        (
            Box::new(|c| c.scenario.friction_scale = env_core::interval::Interval(2.0, 1.0)),
            "scenario.friction_scale",
        ),
        (
            Box::new(|c| c.scenario.disturbance.noise_std_nm = env_core::interval::Interval(-1.0, 1.0)),
            "scenario.disturbance.noise_std_nm",
        ),
        (Box::new(|c| c.scenario.sensor.delay_steps = 3), "scenario.sensor.delay_steps"),
        (Box::new(|c| c.reward.tracking = -1.0), "reward.tracking"),
        (Box::new(|c| c.metrics.hf_cutoff_hz = 900.0), "metrics.hf_cutoff_hz"),
        (Box::new(|c| c.observation.rate_rad_s = 0.0), "observation.rate_rad_s"),
    ];
    for (mutate, field) in cases {
        let mut c = base.clone();
        mutate(&mut c);
        let err = c.validate().unwrap_err();
        assert_eq!(err.field, field, "{err}");
        assert!(!err.allowed.is_empty());
    }
    let err = EnvConfig::from_json("{\"dt_s\": 0.001}").unwrap_err();
    assert!(err.to_string().starts_with("missing field `"), "{err}");
    let mut json: serde_json::Value = serde_json::from_str(&base.to_json()).unwrap();
    json["substepz"] = serde_json::json!(2);
    let err = EnvConfig::from_json(&json.to_string()).unwrap_err();
    assert!(err.to_string().starts_with("unknown field `substepz`"), "{err}");
    assert!(err.allowed.contains("substeps"), "the message lists the allowed fields: {err}");
    assert_eq!(EnvConfig::from_json(&base.to_json()).unwrap(), base);
}

#[test]
fn observations_stay_inside_their_bounds_under_random_actions() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for name in SCENARIO_PRESETS {
        let cfg = config(name);
        let (low, high) = cfg.observation_bounds();
        let mut env = Env::new(Arc::clone(&cfg), 5);
        for _ in 0..20_000 {
            if env.is_done() {
                env.reset(None);
            }
            let a = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            env.step(&a, &Vec3::zeros()).unwrap();
            for (k, v) in env.observation().iter().enumerate() {
                assert!(
                    *v >= low[k] && *v <= high[k],
                    "{name}: obs[{k}] = {v} outside [{}, {}]",
                    low[k],
                    high[k]
                );
            }
        }
    }
}

/// Batches stepped from inside parallel tasks (rayon workers of the global pool, the pool the
/// batches with `threads` = 0 share) neither deadlock nor change their results.
#[test]
fn batches_stepped_inside_parallel_tasks_finish_with_the_same_results() {
    use rayon::prelude::*;
    let cfg = config("uncertain");
    let (n, steps) = (150, 30);
    let reference = next_step_reference(&cfg, n, 11, steps);
    let observations: Vec<Vec<f32>> = [0usize, 2, 0, 3]
        .par_iter()
        .map(|&threads| {
            let mut batch = BatchEnv::new(Arc::clone(&cfg), n, 11, AutoresetMode::NextStep, threads).unwrap();
            for k in 0..steps {
                let actions: Vec<f64> =
                    (0..n).flat_map(|i| action(k, i).iter().copied().collect::<Vec<_>>()).collect();
                batch.step(&actions, None).unwrap();
            }
            let mut obs = vec![0.0f32; n * OBS_DIM];
            batch.write_observations(&mut obs).unwrap();
            obs
        })
        .collect();
    for obs in &observations {
        for i in 0..n {
            assert_eq!(
                &obs[i * OBS_DIM..(i + 1) * OBS_DIM],
                &reference[i][steps as usize - 1].0[..],
                "env {i}"
            );
        }
    }
}
