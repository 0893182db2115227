//! Batched control and single `act` calls must not touch the heap.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;

use baselines::{ControllerBatch, ControllerSpec};
use env_core::batch::{AutoresetMode, BatchEnv};
use env_core::config::EnvConfig;
use env_core::observation::OBS_DIM;

/// Counts the allocations of each thread that opted in, per thread (the test threads only: the
/// test harness's main thread allocates concurrently at the start of a test, and the tests of
/// this file run concurrently). Every loop measured here runs on its test thread (`threads` = 1).
struct Counting;

thread_local! {
    static COUNTED: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// Allocations made so far by the calling thread while it opted in.
fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.try_with(Cell::get).unwrap_or(false) {
            let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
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
        let before = allocations();
        for _ in 0..500 {
            envs.write_observations(&mut obs).unwrap();
            batch.act(&obs, &config.observation, Some(&starts), &mut torques, 1).unwrap();
            batch.act_normalized(&obs, &config.observation, None, &mut actions, 1).unwrap();
            for (d, s) in a64.iter_mut().zip(&actions) {
                *d = f64::from(*s);
            }
            envs.step(&a64, None).unwrap();
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{name}: {} allocations in the control loop", after - before);
    }
}

#[test]
fn residual_stepping_does_not_allocate() {
    use baselines::{ResidualBatch, ResidualEnv};
    use env_core::env::Env;
    use env_core::Vec3;

    COUNTED.with(|c| c.set(true));
    let config = Arc::new(EnvConfig::preset("noisy").unwrap());
    let n = 8;
    let actions = vec![0.1f64; 3 * n];
    let offsets = vec![0.01f64; 3 * n];
    for name in ControllerSpec::preset_names() {
        let spec = ControllerSpec::preset(name).unwrap();
        let batch = BatchEnv::new(Arc::clone(&config), n, 1, AutoresetMode::NextStep, 1).unwrap();
        let mut batch = ResidualBatch::new(batch, 0.5, Some(&spec)).unwrap();
        let mut env = ResidualEnv::new(Env::new(Arc::clone(&config), 1), 0.5, Some(&spec)).unwrap();
        let before = allocations();
        for k in 0..500 {
            batch.step(&actions, (k % 2 == 0).then_some(offsets.as_slice())).unwrap();
            if env.env().is_done() {
                env.reset(None);
            }
            env.step(&Vec3::new(0.1, -0.1, 0.2), &Vec3::zeros()).unwrap();
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{name}: {} allocations in the residual loop", after - before);
    }
}
