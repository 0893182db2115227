//! The true plant: rotor dynamics plus friction, actuator, unbalance and disturbance torques,
//! integrated by classic RK4 with a zero-order hold.

use crate::dynamics::forward_dynamics_unbalanced;
use crate::params::PlantParams;
use crate::Vec3;

/// Continuous state of the plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState {
    /// Euler angles q = (α, β, γ), rad.
    pub q: Vec3,
    /// Euler-angle rates q̇, rad/s.
    pub qd: Vec3,
    /// Torque delivered by the actuator after gain error and current-loop lag, N·m.
    pub actuator_torque: Vec3,
}

impl PlantState {
    /// State at rest with no actuator torque.
    pub fn at(q: Vec3, qd: Vec3) -> Self {
        Self { q, qd, actuator_torque: Vec3::zeros() }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.q.iter().chain(self.qd.iter()).all(|v| v.is_finite())
    }
}

/// Friction torque b·q̇ + τc·tanh(q̇/v_s), per axis, N·m (opposes motion).
#[inline]
pub fn friction_torque(qd: &Vec3, params: &PlantParams) -> Vec3 {
    Vec3::from_fn(|i, _| {
        params.viscous_nms_per_rad[i] * qd[i]
            + params.coulomb_nm[i] * (qd[i] / params.coulomb_velocity_rad_s).tanh()
    })
}

/// Saturates a commanded torque at ±τ_max per axis.
#[inline]
pub fn saturate(tau_cmd: &Vec3, params: &PlantParams) -> Vec3 {
    Vec3::from_fn(|i, _| tau_cmd[i].clamp(-params.torque_limit_nm[i], params.torque_limit_nm[i]))
}

/// q̈ of the true plant: H⁻¹(τ_a + τ_d + τ_g(q) − τ_f(q̇) − B·v_b − C·v_c).
#[inline]
pub fn acceleration(
    q: &Vec3,
    qd: &Vec3,
    actuator_torque: &Vec3,
    disturbance: &Vec3,
    params: &PlantParams,
) -> Vec3 {
    let tau = actuator_torque + disturbance - friction_torque(qd, params);
    forward_dynamics_unbalanced(q, qd, &tau, &params.inertia, params.unbalance_nm)
}

/// Advances the plant by one control period `dt_s` in `substeps` RK4 steps.
///
/// The saturated command `tau_sat` and the disturbance are held constant over the period (zero-order
/// hold). The actuator output follows gain·τ_sat through a first-order lag discretized exactly per
/// substep, τ_a ← g·τ_sat + (τ_a − g·τ_sat)·exp(−h/T), and is held within the substep.
pub fn advance(
    state: &mut PlantState,
    tau_sat: &Vec3,
    disturbance: &Vec3,
    params: &PlantParams,
    dt_s: f64,
    substeps: u32,
) {
    let h = dt_s / f64::from(substeps);
    let target = Vec3::from_fn(|i, _| params.torque_gain[i] * tau_sat[i]);
    let lag_keep = if params.actuator_lag_s > 0.0 { (-h / params.actuator_lag_s).exp() } else { 0.0 };
    for _ in 0..substeps {
        state.actuator_torque = target + (state.actuator_torque - target) * lag_keep;
        rk4_step(state, disturbance, params, h);
    }
}

/// One classic fourth-order Runge–Kutta step of (q, q̇) with the actuator torque held.
#[inline]
pub fn rk4_step(state: &mut PlantState, disturbance: &Vec3, params: &PlantParams, h: f64) {
    let tau = state.actuator_torque;
    let accel = |q: &Vec3, qd: &Vec3| acceleration(q, qd, &tau, disturbance, params);
    let (q0, v0) = (state.q, state.qd);
    let a1 = accel(&q0, &v0);
    let (q2, v2) = (q0 + v0 * (0.5 * h), v0 + a1 * (0.5 * h));
    let a2 = accel(&q2, &v2);
    let (q3, v3) = (q0 + v2 * (0.5 * h), v0 + a2 * (0.5 * h));
    let a3 = accel(&q3, &v3);
    let (q4, v4) = (q0 + v3 * h, v0 + a3 * h);
    let a4 = accel(&q4, &v4);
    state.q = q0 + (v0 + (v2 + v3) * 2.0 + v4) * (h / 6.0);
    state.qd = v0 + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{kinetic_energy, unbalance_potential, Inertia};

    fn frictionless() -> PlantParams {
        PlantParams { viscous_nms_per_rad: [0.0; 3], coulomb_nm: [0.0; 3], ..PlantParams::NOMINAL }
    }

    #[test]
    fn kinetic_energy_is_conserved_without_torque() {
        for inertia in [Inertia::DEFAULT, Inertia { ixx: 3e-3, iyy: 5e-3, izz: 2e-3 }] {
            let params = PlantParams { inertia, ..frictionless() };
            let mut state = PlantState::at(Vec3::new(0.2, -0.3, 0.1), Vec3::new(0.4, -0.3, 2.0));
            let e0 = kinetic_energy(&state.q, &state.qd, &params.inertia);
            for _ in 0..10_000 {
                advance(&mut state, &Vec3::zeros(), &Vec3::zeros(), &params, 1e-3, 1);
                assert!(state.q.y.abs() < 1.3, "left the regular region: {}", state.q);
            }
            let e1 = kinetic_energy(&state.q, &state.qd, &params.inertia);
            assert!(((e1 - e0) / e0).abs() < 1e-8, "relative drift {}", (e1 - e0) / e0);
        }
    }

    #[test]
    fn friction_never_increases_energy() {
        let params = PlantParams::NOMINAL;
        let mut state = PlantState::at(Vec3::new(0.1, 0.2, 0.0), Vec3::new(3.0, -2.0, 8.0));
        let mut e_prev = kinetic_energy(&state.q, &state.qd, &params.inertia);
        for _ in 0..10_000 {
            advance(&mut state, &Vec3::zeros(), &Vec3::zeros(), &params, 1e-3, 1);
            let e = kinetic_energy(&state.q, &state.qd, &params.inertia);
            assert!(e <= e_prev * (1.0 + 1e-12) + 1e-18, "energy grew: {e_prev} -> {e}");
            e_prev = e;
        }
        assert!(e_prev < 1e-3 * kinetic_energy(&Vec3::zeros(), &Vec3::new(3.0, -2.0, 8.0), &params.inertia));
    }

    #[test]
    fn total_energy_is_conserved_with_unbalance() {
        let params = PlantParams { unbalance_nm: 0.02, ..frictionless() };
        let mut state = PlantState::at(Vec3::new(0.05, 0.02, 0.0), Vec3::new(0.0, 0.0, 1.0));
        let energy =
            |s: &PlantState| kinetic_energy(&s.q, &s.qd, &params.inertia) + unbalance_potential(&s.q, 0.02);
        let e0 = energy(&state);
        for _ in 0..2_000 {
            advance(&mut state, &Vec3::zeros(), &Vec3::zeros(), &params, 1e-3, 2);
        }
        assert!((energy(&state) - e0).abs() < 1e-9 * e0.abs().max(1e-3));
    }

    #[test]
    fn actuator_lag_approaches_command_exponentially() {
        let params = PlantParams { actuator_lag_s: 2e-3, ..PlantParams::NOMINAL };
        let mut state = PlantState::at(Vec3::zeros(), Vec3::zeros());
        let cmd = Vec3::new(1.0, 0.0, 0.0);
        advance(&mut state, &cmd, &Vec3::zeros(), &params, 2e-3, 4);
        assert!((state.actuator_torque.x - (1.0 - (-1.0f64).exp())).abs() < 1e-12);
    }

    #[test]
    fn saturation_clamps_per_axis() {
        let tau = saturate(&Vec3::new(2.0, -3.0, 0.5), &PlantParams::NOMINAL);
        assert_eq!(tau, Vec3::new(1.5, -1.5, 0.5));
    }
}
