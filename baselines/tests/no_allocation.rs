//! Batched control and single `act` calls must not touch the heap.
//!
//! allocation-counter counts the allocations of the calling thread only (the harness and the
//! other test of this file allocate concurrently); every loop measured here runs on its test
//! thread (`threads` = 1).

use std::sync::Arc;

use baselines::{ControllerBatch, ControllerSpec};
use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::observation::OBS_DIM;

#[test]
fn batched_act_does_not_allocate() {
    let config = Arc::new(EnvConfig::preset("disturbed").unwrap());
    let n = 16;
    let mut envs = BatchEnv::new(Arc::clone(&config), n, 1, AutoresetMode::SameStep, 1).unwrap();
    let mut obs = vec![0.0f32; n * OBS_DIM];
    let mut actions = vec![0.0f32; 3 * n];
    let mut torques = vec![0.0f64; 3 * n];
    let mut a64 = vec![0.0f64; 3 * n];
    let starts = vec![false; n];
    let estimated = ControllerSpec::preset("aflsmc")
        .unwrap()
        .with_overrides(r#"{"estimator": {"kind": "kalman", "delay_steps": 1}, "rate_filter_hz": 100}"#)
        .unwrap();
    let levant =
        ControllerSpec::preset("smc_sat").unwrap().with_overrides(r#"{"estimator": "levant"}"#).unwrap();
    let mut specs: Vec<ControllerSpec> =
        ControllerSpec::all_preset_names().iter().map(|n| ControllerSpec::preset(n).unwrap()).collect();
    specs.extend([estimated, levant]);
    // The first step allocates the batch's outcome column (once).
    envs.step(&a64, None).unwrap();
    for spec in specs {
        let name = spec.to_json();
        let mut batch = ControllerBatch::new(&spec, &config.scenario.nominal, config.dt_s, n).unwrap();
        envs.reset(Some(1));
        let counted = allocation_counter::measure(|| {
            for _ in 0..500 {
                envs.write_observations(&mut obs).unwrap();
                batch.act(&obs, &config.observation, Some(&starts), &mut torques, 1).unwrap();
                batch.act_normalized(&obs, &config.observation, None, &mut actions, 1).unwrap();
                for (d, s) in a64.iter_mut().zip(&actions) {
                    *d = f64::from(*s);
                }
                envs.step(&a64, None).unwrap();
            }
        });
        let n_alloc = counted.count_total;
        assert_eq!(n_alloc, 0, "{name}: {n_alloc} allocations in the control loop");
    }
}

#[test]
fn residual_stepping_does_not_allocate() {
    use baselines::{ResidualBatch, ResidualEnv};
    use env_core::env::Env;
    use env_core::Vec3;

    let config = Arc::new(EnvConfig::preset("noisy").unwrap());
    let n = 8;
    let actions = vec![0.1f64; 3 * n];
    let offsets = vec![0.01f64; 3 * n];
    for name in ControllerSpec::preset_names() {
        let spec = ControllerSpec::preset(name).unwrap();
        let batch = BatchEnv::new(Arc::clone(&config), n, 1, AutoresetMode::NextStep, 1).unwrap();
        let mut batch = ResidualBatch::new(batch, 0.5, Some(&spec)).unwrap();
        let mut env = ResidualEnv::new(Env::new(Arc::clone(&config), 1), 0.5, Some(&spec)).unwrap();
        // The first step allocates the batch's outcome column (once).
        batch.step(&actions, None).unwrap();
        let counted = allocation_counter::measure(|| {
            for k in 0..500 {
                batch.step(&actions, (k % 2 == 0).then_some(offsets.as_slice())).unwrap();
                if env.env().is_done() {
                    env.reset(None);
                }
                env.step(&Vec3::new(0.1, -0.1, 0.2), &Vec3::zeros()).unwrap();
            }
        });
        let n_alloc = counted.count_total;
        assert_eq!(n_alloc, 0, "{name}: {n_alloc} allocations in the residual loop");
    }
}

/// A learned policy's closed loop allocates per episode (the environment, the residual
/// controller), never per step; the MLP's dot-product kernel allocates nothing once its scratch
/// is sized. The sgemm kernel's packing buffers are matrixmultiply's (allocated per call).
#[test]
fn learned_policy_steps_do_not_allocate() {
    use baselines::closed_loop::run_policy_with;
    use baselines::LearnedPolicy;
    use policy::Kernel;

    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../policy/tests/fixtures");
    for name in ["ppo_like.safetensors", "sac_residual_like.safetensors"] {
        // On top of AFLSMC with a small share, so that the episodes run to their horizon.
        let mut file = policy::PolicyFile::load(fixtures.join(name)).unwrap();
        file.env_options.action_mode = policy::ActionMode::Residual;
        file.env_options.residual_controller = Some(serde_json::json!("aflsmc"));
        file.env_options.residual_scale = 0.05;
        let policy = LearnedPolicy::new(file).unwrap();
        let mlp = &policy.file().mlp;
        let rows = 64;
        let obs = vec![0.1f32; rows * OBS_DIM];
        let mut actions = vec![0.0f32; rows * 3];
        let mut scratch = mlp.scratch(rows);
        let counted = allocation_counter::measure(|| {
            for k in 1..=rows {
                mlp.act_with(Kernel::Dot, &obs[..k * OBS_DIM], &mut actions[..k * 3], &mut scratch).unwrap();
            }
        });
        assert_eq!(counted.count_total, 0, "{name}: the dot kernel allocated");

        let per_episode = |horizon_steps: u32| {
            let mut c = EnvConfig::preset("disturbed").unwrap();
            c.horizon_steps = horizon_steps;
            let config = Arc::new(c);
            let mut scratch = mlp.scratch(1);
            let mut steps = 0;
            let counted = allocation_counter::measure(|| {
                let r = run_policy_with(&config, &policy, 5, &mut scratch, |_, _| {}).unwrap();
                steps = r.metrics.steps;
            });
            assert_eq!(steps, horizon_steps, "{name}: the episode runs to its horizon");
            counted.count_total
        };
        assert_eq!(per_episode(200), per_episode(2000), "{name}: allocations grow with the steps");
    }
}
