//! Steady-state stepping must not touch the heap (single and batched).

use std::sync::Arc;

use env_core::batch::{ActionRows, AutoresetMode, BatchEnv, StepBuffers};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::observation::OBS_DIM;
use env_core::scenario::SCENARIO_PRESETS;
use env_core::Vec3;

/// Normalized PD action on the scaled error and rate error of the observation.
fn pd(obs: &[f32]) -> Vec3 {
    Vec3::from_fn(|i, _| (-0.5 * f64::from(obs[i]) - 0.05 * f64::from(obs[3 + i])).clamp(-1.0, 1.0))
}

#[test]
fn stepping_does_not_allocate() {
    for name in SCENARIO_PRESETS {
        let config = Arc::new(EnvConfig::preset(name).unwrap());
        let mut env = Env::new(Arc::clone(&config), 1);
        let mut batch = BatchEnv::new(config, 8, 1, AutoresetMode::SameStep, 1).unwrap();
        let mut actions = vec![0.0; 24];
        let mut obs = vec![0.0f32; 8 * OBS_DIM];
        let (mut rewards, mut terminated, mut truncated) = (vec![0f32; 8], vec![false; 8], vec![false; 8]);
        let (mut terms, mut codes) = (vec![0f32; 40], vec![0u8; 8]);
        // The first `step` allocates the batch's outcome column (once, outside the loop).
        batch.step(&actions, None).unwrap();
        // allocation-counter counts the allocations of this thread only (the harness allocates on
        // its own threads at any time).
        let counted = allocation_counter::measure(|| {
            // Within one 5000-step episode: resets may allocate (a waypoint spline is built there).
            // A PD law on the observation keeps every episode alive, so no autoreset happens.
            for k in 0..4000 {
                let a = pd(env.observation());
                env.step(&a, &Vec3::zeros()).unwrap();
                batch.write_observations(&mut obs).unwrap();
                for (row, act) in obs.chunks_exact(OBS_DIM).zip(actions.chunks_exact_mut(3)) {
                    act.copy_from_slice(pd(row).as_slice());
                }
                // Both the stepping that keeps the rows and the one that writes them in place.
                if k % 2 == 0 {
                    batch.step(&actions, None).unwrap();
                } else {
                    let out = StepBuffers {
                        obs: &mut obs,
                        rewards: &mut rewards,
                        terminated: &mut terminated,
                        truncated: &mut truncated,
                        reward_terms: &mut terms,
                        termination: &mut codes,
                    };
                    batch.step_into(ActionRows::f64(&actions), None, out).unwrap();
                }
            }
        });
        assert!(!env.is_done());
        assert_eq!(counted.count_total, 0, "{name}: {} allocations in the step loop", counted.count_total);
    }
}
