//! Batched control and single `act` calls must not touch the heap.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use baselines::{ControllerBatch, ControllerSpec};
use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::observation::OBS_DIM;

/// Counts allocations made by threads that opted in (the test thread only: the test harness's
/// main thread allocates concurrently at the start of a test).
struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.try_with(Cell::get).unwrap_or(false) {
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
fn batched_act_does_not_allocate() {
    COUNTED.with(|c| c.set(true));
    let config = Arc::new(EnvConfig::preset("disturbed").unwrap());
    let n = 16;
    let mut envs = BatchEnv::new(Arc::clone(&config), n, 1, AutoresetMode::SameStep, 1).unwrap();
    let mut obs = vec![0.0f32; n * OBS_DIM];
    let mut actions = vec![0.0f32; 3 * n];
    let mut torques = vec![0.0f64; 3 * n];
    let mut a64 = vec![0.0f64; 3 * n];
    let starts = vec![false; n];
    for name in ControllerSpec::preset_names() {
        let spec = ControllerSpec::preset(name).unwrap();
        let mut batch = ControllerBatch::new(&spec, &config.scenario.nominal, config.dt_s, n).unwrap();
        envs.reset(Some(1));
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        for _ in 0..500 {
            envs.write_observations(&mut obs).unwrap();
            batch.act(&obs, &config.observation, Some(&starts), &mut torques, 1).unwrap();
            batch.act_normalized(&obs, &config.observation, None, &mut actions, 1).unwrap();
            for (d, s) in a64.iter_mut().zip(&actions) {
                *d = f64::from(*s);
            }
            envs.step(&a64, None).unwrap();
        }
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(after - before, 0, "{name}: {} allocations in the control loop", after - before);
    }
}
