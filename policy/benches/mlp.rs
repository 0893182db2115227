//! Per-call cost of the MLP of the shipped agents (26 → 128 → 128 → 3, tanh; VecNormalize) with
//! each dense-layer kernel, over batch sizes: where the sgemm kernel starts to pay
//! (`policy::GEMM_MIN_ROWS`; figures in docs/performance.md).
//!
//! `cargo bench -p policy --bench mlp` (criterion; reports time per call of `act_with`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use policy::{Activation, Kernel, Layer, Linear, Mlp, Normalizer, OutputMap};

fn linear(n_in: usize, n_out: usize, seed: usize) -> Layer {
    let weight =
        (0..n_in * n_out).map(|k| (((k * 7919 + seed) % 2001) as f32 / 1000.0 - 1.0) * 0.2).collect();
    let bias = (0..n_out).map(|k| (k % 5) as f32 * 0.01).collect();
    Layer::Linear(Linear { n_in, n_out, weight, bias })
}

fn shipped_shape() -> Mlp {
    let layers = vec![
        linear(26, 128, 1),
        Layer::Activation(Activation::Tanh),
        linear(128, 128, 2),
        Layer::Activation(Activation::Tanh),
        linear(128, 3, 3),
    ];
    let normalizer = Normalizer::new(vec![0.1; 26], &[2.0; 26], 1e-8, 10.0);
    Mlp::new(26, Some(normalizer), layers, OutputMap::Clip, vec![-1.0; 3], vec![1.0; 3])
}

fn bench(c: &mut Criterion) {
    let mlp = shipped_shape();
    let mut group = c.benchmark_group("mlp_26x128x128x3");
    for rows in [1usize, 2, 4, 8, 16, 32, 64, 256, 1024] {
        let obs: Vec<f32> = (0..rows * 26).map(|k| ((k * 31 % 97) as f32 / 48.0) - 1.0).collect();
        let mut actions = vec![0.0f32; rows * 3];
        let mut scratch = mlp.scratch(rows);
        group.throughput(Throughput::Elements(rows as u64));
        for (name, kernel) in [("dot", Kernel::Dot), ("gemm", Kernel::Gemm)] {
            group.bench_with_input(BenchmarkId::new(name, rows), &rows, |b, _| {
                b.iter(|| mlp.act_with(kernel, &obs, &mut actions, &mut scratch).unwrap())
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(std::time::Duration::from_millis(300))
        .measurement_time(std::time::Duration::from_millis(800));
    targets = bench
}
criterion_main!(benches);
