//! Controller benchmarks: ns per `act` call of every preset, and closed-loop `evaluate`
//! throughput (5 s episodes at 1 kHz) on 1 and 2 threads.
//!
//! `cargo bench -p baselines --bench controllers`

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use baselines::closed_loop::evaluate;
use baselines::{Controller, ControllerSpec};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use env_core::config::EnvConfig;
use env_core::env::Env;
use env_core::observation::{decode, DecodedObservation};
use env_core::Vec3;

/// Observations along a real closed-loop `disturbed` episode (so adaptive state and branches are
/// exercised as in use).
fn recorded_observations(n: usize) -> Vec<DecodedObservation> {
    let config = Arc::new(EnvConfig::preset("disturbed").unwrap());
    let mut env = Env::new(Arc::clone(&config), 1);
    let mut controller =
        ControllerSpec::preset("smc_sat").unwrap().build(&config.scenario.nominal, config.dt_s).unwrap();
    let tau_max = config.scenario.nominal.torque_limit_nm;
    let mut out = Vec::with_capacity(n);
    while out.len() < n && !env.is_done() {
        let obs = decode(env.observation(), &config.observation);
        out.push(obs);
        let tau = controller.act(&obs);
        let a = Vec3::from_fn(|i, _| (tau[i] / tau_max[i]).clamp(-1.0, 1.0));
        env.step(&a, &Vec3::zeros()).unwrap();
    }
    out
}

fn act(c: &mut Criterion) {
    let config = EnvConfig::preset("disturbed").unwrap();
    let observations = recorded_observations(1000);
    let mut group = c.benchmark_group("act");
    group.sample_size(20).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(1));
    group.throughput(Throughput::Elements(observations.len() as u64));
    // The built-in presets, then the tuned ones (`aflsmc@noisy`, …: the law behind its estimator).
    for name in &ControllerSpec::all_preset_names() {
        let mut controller =
            ControllerSpec::preset(name).unwrap().build(&config.scenario.nominal, config.dt_s).unwrap();
        group.bench_function(*name, |b| {
            b.iter(|| {
                for obs in &observations {
                    black_box(controller.act(black_box(obs)));
                }
            })
        });
    }
    let lookup =
        ControllerSpec::preset("aflsmc").unwrap().with_overrides(r#"{"fuzzy_lookup": true}"#).unwrap();
    let mut controller = lookup.build(&config.scenario.nominal, config.dt_s).unwrap();
    group.bench_function("aflsmc_lookup", |b| {
        b.iter(|| {
            for obs in &observations {
                black_box(controller.act(black_box(obs)));
            }
        })
    });
    let levant =
        ControllerSpec::preset("smc_sat").unwrap().with_overrides(r#"{"estimator": "levant"}"#).unwrap();
    let mut controller = levant.build(&config.scenario.nominal, config.dt_s).unwrap();
    group.bench_function("smc_sat+levant", |b| {
        b.iter(|| {
            for obs in &observations {
                black_box(controller.act(black_box(obs)));
            }
        })
    });
    group.finish();
}

fn closed_loop(c: &mut Criterion) {
    let config = Arc::new(EnvConfig::preset("disturbed").unwrap());
    let seeds: Vec<u64> = (0..8).collect();
    let mut group = c.benchmark_group("evaluate_5s_episodes");
    group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(4));
    group.throughput(Throughput::Elements(seeds.len() as u64));
    for name in ["smc", "aflsmc", "pid", "ctc"] {
        let spec = ControllerSpec::preset(name).unwrap();
        for threads in [1usize, 2] {
            group.bench_function(format!("{name}/threads={threads}"), |b| {
                b.iter(|| black_box(evaluate(&config, &spec, &seeds, threads).unwrap()))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, act, closed_loop);
criterion_main!(benches);
