//! Cost of one Mamdani inference: exact (`MamdaniEngine::infer`) against the bilinear lookup
//! table (`LookupSurface::eval`), at one point and over a sweep of scattered points.

use std::hint::black_box;

use baselines::fuzzy::{Aggregation, Defuzzifier, LookupSurface, MamdaniEngine};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

/// Deterministic scattered inputs in [−1.2, 1.2]² (a small LCG, no extra dependency).
fn inputs(n: usize) -> Vec<(f64, f64)> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.4 - 1.2
    };
    (0..n).map(|_| (next(), next())).collect()
}

fn bench_infer(c: &mut Criterion) {
    let base = MamdaniEngine::paper_default();
    let engines = [
        ("maxmin_cog", base.clone()),
        ("summin_cog", base.clone().with_aggregation(Aggregation::SumMin)),
        ("maxmin_coa", base.with_defuzzifier(Defuzzifier::CenterOfArea)),
    ];
    let points = inputs(1024);

    let mut single = c.benchmark_group("fuzzy_infer_single");
    for (name, engine) in &engines {
        single.bench_function(BenchmarkId::new("exact", name), |b| {
            b.iter(|| engine.infer(black_box(0.5), black_box(-0.1)))
        });
    }
    let lut = LookupSurface::build_default(&engines[0].1);
    single.bench_function("lookup_121", |b| b.iter(|| lut.eval(black_box(0.5), black_box(-0.1))));
    single.finish();

    let mut sweep = c.benchmark_group("fuzzy_infer_sweep");
    sweep.throughput(Throughput::Elements(points.len() as u64));
    for (name, engine) in &engines {
        sweep.bench_function(BenchmarkId::new("exact", name), |b| {
            b.iter(|| points.iter().map(|&(x, y)| engine.infer(black_box(x), black_box(y))).sum::<f64>())
        });
    }
    sweep.bench_function("lookup_121", |b| {
        b.iter(|| points.iter().map(|&(x, y)| lut.eval(black_box(x), black_box(y))).sum::<f64>())
    });
    sweep.finish();
}

criterion_group!(benches, bench_infer);
criterion_main!(benches);
