//! ns per control step of one environment, and env-steps/s of the batch (keeping its rows, and
//! writing them in place).
//!
//! `cargo bench -p env-core --bench env_step`

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use env_core::batch::{ActionRows, AutoresetMode, BatchEnv, StepBuffers};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::observation::OBS_DIM;
use env_core::Vec3;

fn single_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group.throughput(Throughput::Elements(1));
    for scenario in ["nominal", "noisy"] {
        let mut env = Env::new(Arc::new(EnvConfig::preset(scenario).unwrap()), 1);
        let action = Vec3::new(0.01, -0.01, 0.01);
        group.bench_function(scenario, |b| {
            b.iter(|| {
                if env.is_done() {
                    env.reset(None);
                }
                black_box(env.step(black_box(&action), &Vec3::zeros()).unwrap())
            })
        });
    }
    group.finish();
}

fn batch_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("batch_step");
    let config = Arc::new(EnvConfig::preset("uncertain").unwrap());
    for n in [1usize, 64, 1024, 16384] {
        group.throughput(Throughput::Elements(n as u64));
        let actions = vec![0.0; 3 * n];
        for threads in [1usize, 2] {
            let mut batch =
                BatchEnv::new(Arc::clone(&config), n, 0, AutoresetMode::SameStep, threads).unwrap();
            group.bench_with_input(BenchmarkId::new(format!("threads{threads}"), n), &n, |b, _| {
                b.iter(|| batch.step(black_box(&actions), None).unwrap())
            });
            // The same step writing every row into the caller's buffers on the stepping threads.
            let mut obs = vec![0f32; n * OBS_DIM];
            let (mut rewards, mut terminated, mut truncated) =
                (vec![0f32; n], vec![false; n], vec![false; n]);
            let (mut terms, mut codes) = (vec![0f32; 5 * n], vec![0u8; n]);
            group.bench_with_input(BenchmarkId::new(format!("step_into_threads{threads}"), n), &n, |b, _| {
                b.iter(|| {
                    let out = StepBuffers {
                        obs: &mut obs,
                        rewards: &mut rewards,
                        terminated: &mut terminated,
                        truncated: &mut truncated,
                        reward_terms: &mut terms,
                        termination: &mut codes,
                    };
                    batch.step_into(ActionRows::f64(black_box(&actions)), None, out).unwrap()
                })
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    targets = single_step, batch_step
}
criterion_main!(benches);
