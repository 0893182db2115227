//! ns per env-step of the bare lane plant (`advance_lanes` over groups of 8, nominal parameters,
//! 1 substep, no gather/scatter), with the same runtime dispatch as the batch:
//! `cargo run --release -p env-core --example plant_lanes_speed`.
use std::hint::black_box;
use std::time::Instant;

use env_core::lanes::{BatchLanes, Real, WIDTH};
use env_core::params::PlantParams;
use env_core::plant::{advance_lanes, substep_demand_lanes, ParamLanes, PlantLanes};
use multiversion::multiversion;

#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
fn run(
    groups: &mut [PlantLanes<BatchLanes>],
    tau: &[[BatchLanes; 3]],
    p: &ParamLanes<BatchLanes>,
    steps: usize,
    demand: bool,
) {
    let zero = [BatchLanes::splat(0.0); 3];
    for s in 0..steps {
        for (g, state) in groups.iter_mut().enumerate() {
            let n = if demand {
                substep_demand_lanes(&state.q, p, 1e-3).max(BatchLanes::splat(1.0))
            } else {
                BatchLanes::splat(1.0)
            };
            let n = BatchLanes::from_fn(|j| n.0[j].ceil().min(1.0));
            advance_lanes(state, &tau[(g + s) % tau.len()], &zero, p, 1e-3, n);
        }
    }
}

fn main() {
    let p = ParamLanes::<BatchLanes>::splat(&PlantParams::NOMINAL);
    let groups0: Vec<PlantLanes<BatchLanes>> = (0..128)
        .map(|g| {
            let q = [0, 1, 2].map(|i| BatchLanes::from_fn(|j| 0.01 * ((g * WIDTH + j + i) % 17) as f64));
            PlantLanes { q, qd: q, actuator_torque: [BatchLanes::splat(0.0); 3] }
        })
        .collect();
    let tau: Vec<[BatchLanes; 3]> = (0..16)
        .map(|k| [0, 1, 2].map(|i| BatchLanes::from_fn(|j| 0.1 * (((k * 7 + j * 3 + i) % 11) as f64 - 5.0))))
        .collect();
    for demand in [false, true] {
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let mut groups = groups0.clone();
            let steps = 200;
            let t = Instant::now();
            run(black_box(&mut groups), &tau, &p, steps, demand);
            let ns = t.elapsed().as_secs_f64() * 1e9 / (steps * groups.len() * WIDTH) as f64;
            black_box(&groups);
            best = best.min(ns);
        }
        println!(
            "advance_lanes{}: {best:.1} ns per env-step (best of 5)",
            if demand { " + substep demand" } else { "" }
        );
    }
}
