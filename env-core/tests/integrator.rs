//! Integrator accuracy and stability where friction is stiff (large |β|, light rotor, strong
//! friction) and through the actuator lag, against fine-step references of the same model.

use env_core::dynamics::{kinetic_energy, Inertia};
use env_core::params::PlantParams;
use env_core::plant::{advance, PlantState};
use env_core::Vec3;

/// The stiffest corner the `stress` preset can draw: inertia ×0.6, friction ×3.
fn stress_corner() -> PlantParams {
    let n = PlantParams::NOMINAL;
    PlantParams {
        inertia: n.inertia.scaled([0.6; 3]),
        viscous_nms_per_rad: n.viscous_nms_per_rad.map(|b| 3.0 * b),
        coulomb_nm: n.coulomb_nm.map(|c| 3.0 * c),
        ..n
    }
}

/// Unforced path from β₀ with q̇₀ = (0.4, −0.2, 0.4) rad/s over `seconds` at 1 ms control steps.
fn unforced_path(params: &PlantParams, beta0: f64, substeps: u32, seconds: f64) -> Vec<PlantState> {
    let mut state = PlantState::at(Vec3::new(0.1, beta0, 0.0), Vec3::new(0.4, -0.2, 0.4));
    let steps = (seconds / 1e-3).round() as usize;
    let mut path = Vec::with_capacity(steps);
    for _ in 0..steps {
        advance(&mut state, &Vec3::zeros(), &Vec3::zeros(), params, 1e-3, substeps);
        path.push(state);
    }
    path
}

const BETAS_DEG: [f64; 5] = [0.0, 30.0, 45.0, 60.0, 68.0];

#[test]
fn unforced_stress_rotor_comes_to_rest_at_every_beta() {
    for beta_deg in BETAS_DEG {
        let path = unforced_path(&stress_corner(), beta_deg.to_radians(), 1, 3.0);
        let rate = path.last().unwrap().qd.norm();
        assert!(rate < 1e-6, "β₀ = {beta_deg}°: |q̇| = {rate:.3e} rad/s after 3 s (not at rest)");
    }
}

#[test]
fn unforced_stress_path_matches_fine_reference() {
    for beta_deg in BETAS_DEG {
        let params = stress_corner();
        let coarse = unforced_path(&params, beta_deg.to_radians(), 1, 3.0);
        let fine = unforced_path(&params, beta_deg.to_radians(), 200, 3.0);
        let worst = coarse.iter().zip(&fine).map(|(a, b)| (a.q - b.q).amax()).fold(0.0, f64::max);
        assert!(worst <= 1e-4, "β₀ = {beta_deg}°: path differs from 200 substeps by {worst:.3e} rad");
    }
}

#[test]
fn energy_never_increases_under_friction_at_any_beta() {
    for params in [PlantParams::NOMINAL, stress_corner()] {
        for beta_deg in BETAS_DEG {
            let mut state =
                PlantState::at(Vec3::new(0.1, beta_deg.to_radians(), 0.0), Vec3::new(3.0, -2.0, 8.0));
            let mut e_prev = kinetic_energy(&state.q, &state.qd, &params.inertia);
            for k in 0..3000 {
                advance(&mut state, &Vec3::zeros(), &Vec3::zeros(), &params, 1e-3, 1);
                let e = kinetic_energy(&state.q, &state.qd, &params.inertia);
                assert!(
                    e <= e_prev * (1.0 + 1e-12) + 1e-18,
                    "β₀ = {beta_deg}°, step {k}: energy grew {e_prev:.6e} -> {e:.6e}"
                );
                e_prev = e;
            }
        }
    }
}

/// A torque step through the current-loop lag: rates from rest under a constant command.
fn lag_step_rates(lag_s: f64, substeps: u32) -> Vec<Vec3> {
    let params = PlantParams { actuator_lag_s: lag_s, ..PlantParams::NOMINAL };
    let mut state = PlantState::at(Vec3::new(0.0, 0.3, 0.0), Vec3::zeros());
    let cmd = Vec3::new(0.5, -0.3, 0.2);
    (0..50)
        .map(|_| {
            advance(&mut state, &cmd, &Vec3::zeros(), &params, 1e-3, substeps);
            state.qd
        })
        .collect()
}

#[test]
fn torque_step_through_lag_matches_fine_reference() {
    for lag_s in [0.5e-3, 1e-3, 2e-3, 4e-3] {
        let coarse = lag_step_rates(lag_s, 1);
        let fine = lag_step_rates(lag_s, 200);
        let scale = fine.iter().map(|v| v.amax()).fold(0.0, f64::max);
        let worst = coarse.iter().zip(&fine).map(|(a, b)| (a - b).amax()).fold(0.0, f64::max);
        assert!(worst <= 1e-3 * scale, "lag {lag_s} s: relative deviation {:.3e}", worst / scale);
    }
}

#[test]
fn first_step_impulse_of_the_lag_is_exact() {
    // Impulse of τ_a over the first step, from the change of momentum H·q̇ at rest (β = 0, no
    // friction): ∫₀ʰ (1 − e^{−t/T}) dt = h − T(1 − e^{−h/T}); h = 1 ms, T = 0.5 ms gives 0.568·h.
    let params = PlantParams {
        actuator_lag_s: 0.5e-3,
        viscous_nms_per_rad: [0.0; 3],
        coulomb_nm: [0.0; 3],
        ..PlantParams::NOMINAL
    };
    let mut state = PlantState::at(Vec3::zeros(), Vec3::zeros());
    advance(&mut state, &Vec3::new(1.0, 0.0, 0.0), &Vec3::zeros(), &params, 1e-3, 1);
    let impulse_share = params.inertia.ixx * state.qd.x / 1e-3;
    let exact = 1.0 - 0.5 * (1.0 - (-2.0f64).exp());
    assert!(
        (impulse_share - exact).abs() < 5e-3 * exact,
        "impulse share {impulse_share:.4}, exact {exact:.4}"
    );
    let _ = Inertia::DEFAULT;
}
