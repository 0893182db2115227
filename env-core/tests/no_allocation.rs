//! Steady-state stepping must not touch the heap (single and batched).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::scenario::SCENARIO_PRESETS;
use env_core::Vec3;


struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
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
        let mut batch = BatchEnv::new(config, 8, 1, AutoresetMode::SameStep, 1);
        let actions = vec![0.01; 24];
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        // Within one 5000-step episode: resets may allocate (a waypoint spline is built there).
        for _ in 0..4000 {
            env.step(&Vec3::new(0.01, -0.01, 0.02), &Vec3::zeros()).unwrap();
            batch.step(&actions, None).unwrap();
        }
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(after - before, 0, "{name}: {} allocations in the step loop", after - before);
    }
}
