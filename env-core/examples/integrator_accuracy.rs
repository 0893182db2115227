//! Prints the integrator's accuracy against 200-substep references (the figures of
//! docs/physics.md, "Integration"): `cargo run --release -p env-core --example integrator_accuracy`.

use env_core::dynamics::{mass_matrix_min_eigenvalue_bound, mass_matrix_min_eigenvalue_quick_bound};
use env_core::params::PlantParams;
use env_core::plant::{advance, substeps_for, PlantState};
use env_core::Vec3;

fn corner(inertia_scale: f64, friction_scale: f64) -> PlantParams {
    let n = PlantParams::NOMINAL;
    PlantParams {
        inertia: n.inertia.scaled([inertia_scale; 3]),
        viscous_nms_per_rad: n.viscous_nms_per_rad.map(|b| friction_scale * b),
        coulomb_nm: n.coulomb_nm.map(|c| friction_scale * c),
        ..n
    }
}

/// Unforced path from β₀, q̇₀ = (0.4, −0.2, 0.4) rad/s, 3 s at 1 ms; returns (path, substeps used).
fn path(params: &PlantParams, beta0: f64, min_substeps: u32) -> (Vec<PlantState>, u32) {
    let mut state = PlantState::at(Vec3::new(0.1, beta0, 0.0), Vec3::new(0.4, -0.2, 0.4));
    let mut most = 0;
    let states = (0..3000)
        .map(|_| {
            most = most.max(advance(&mut state, &Vec3::zeros(), &Vec3::zeros(), params, 1e-3, min_substeps));
            state
        })
        .collect();
    (states, most)
}

fn main() {
    println!("unforced rotor, 3 s at dt = 1 ms, default settings vs 200 substeps");
    println!("| plant | β₀ [°] | λ̲_min [kg·m²] | substeps | max |Δq| [rad] | final |q̇| [rad/s] |");
    println!("|---|---|---|---|---|---|");
    for (name, params) in
        [("nominal", corner(1.0, 1.0)), ("stress corner (J×0.6, friction×3)", corner(0.6, 3.0))]
    {
        for beta_deg in [0.0f64, 30.0, 45.0, 60.0, 68.0] {
            let beta = beta_deg.to_radians();
            let (coarse, n) = path(&params, beta, 1);
            let (fine, _) = path(&params, beta, 200);
            let dq = coarse.iter().zip(&fine).map(|(a, b)| (a.q - b.q).amax()).fold(0.0, f64::max);
            let q0 = Vec3::new(0.1, beta, 0.0);
            let lambda = mass_matrix_min_eigenvalue_bound(&q0, &params.inertia)
                .max(mass_matrix_min_eigenvalue_quick_bound(&q0, &params.inertia));
            let rest = coarse.last().unwrap().qd.norm();
            println!("| {name} | {beta_deg} | {lambda:.3e} | {n} | {dq:.2e} | {rest:.1e} |");
        }
    }
    println!();
    println!("torque step (0.5, −0.3, 0.2) N·m through the lag from rest at β = 0.3 rad, 50 ms");
    println!("| lag T [ms] | substeps | max |Δq̇| / max |q̇| vs 200 substeps |");
    println!("|---|---|---|");
    for lag_ms in [0.5, 1.0, 2.0, 4.0] {
        let params = PlantParams { actuator_lag_s: lag_ms * 1e-3, ..PlantParams::NOMINAL };
        let run = |substeps: u32| {
            let mut s = PlantState::at(Vec3::new(0.0, 0.3, 0.0), Vec3::zeros());
            (0..50)
                .map(|_| {
                    advance(&mut s, &Vec3::new(0.5, -0.3, 0.2), &Vec3::zeros(), &params, 1e-3, substeps);
                    s.qd
                })
                .collect::<Vec<_>>()
        };
        let (coarse, fine) = (run(1), run(200));
        let scale = fine.iter().map(|v| v.amax()).fold(0.0, f64::max);
        let dev = coarse.iter().zip(&fine).map(|(a, b)| (a - b).amax()).fold(0.0, f64::max) / scale;
        let n = substeps_for(&Vec3::new(0.0, 0.3, 0.0), &params, 1e-3, 1);
        println!("| {lag_ms} | {n} | {dev:.2e} |");
    }
}
