//! Steady-state stepping must not touch the heap (single and batched).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::observation::OBS_DIM;
use env_core::scenario::SCENARIO_PRESETS;
use env_core::Vec3;

/// Normalized PD action on the scaled error and rate error of the observation.
fn pd(obs: &[f32]) -> Vec3 {
    Vec3::from_fn(|i, _| (-0.5 * f64::from(obs[i]) - 0.05 * f64::from(obs[3 + i])).clamp(-1.0, 1.0))
}

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Only the measuring thread counts: the test harness allocates on its own threads at any time.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_does_not_allocate() {
    for name in SCENARIO_PRESETS {
        let config = Arc::new(EnvConfig::preset(name).unwrap());
        let mut env = Env::new(Arc::clone(&config), 1);
        let mut batch = BatchEnv::new(config, 8, 1, AutoresetMode::SameStep, 1).unwrap();
        let mut actions = vec![0.0; 24];
        let mut obs = vec![0.0f32; 8 * OBS_DIM];
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        COUNTING.with(|c| c.set(true));
        // Within one 5000-step episode: resets may allocate (a waypoint spline is built there).
        // A PD law on the observation keeps every episode alive, so no autoreset happens.
        for _ in 0..4000 {
            let a = pd(env.observation());
            env.step(&a, &Vec3::zeros()).unwrap();
            batch.write_observations(&mut obs).unwrap();
            for (row, act) in obs.chunks_exact(OBS_DIM).zip(actions.chunks_exact_mut(3)) {
                act.copy_from_slice(pd(row).as_slice());
            }
            batch.step(&actions, None).unwrap();
        }
        assert!(!env.is_done());
        COUNTING.with(|c| c.set(false));
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(after - before, 0, "{name}: {} allocations in the step loop", after - before);
    }
}
