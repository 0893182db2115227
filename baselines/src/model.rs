//! The nominal model the model-based controllers and observers use: Ĥ(q), v̂(q, q̇) = B̂(q)·v_b +
//! Ĉ(q)·v_c with the nominal inertia, and the nominal friction f̂(q̇) = b̂·q̇ + τ̂c·tanh(q̇/v_s)
//! (never the sampled true plant).

use env_core::dynamics::{forward_dynamics, inverse_dynamics, Inertia};
use env_core::params::PlantParams;
use env_core::Vec3;

/// The nominal rigid-rotor model with its nominal friction (gain errors, lag, unbalance and
/// disturbances are the uncertainty the feedback must handle; which law uses the friction is
/// said by each law).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NominalModel {
    /// Nominal principal inertia, kg·m².
    pub inertia: Inertia,
    /// Nominal torque limit τ_max per axis, N·m.
    pub torque_limit_nm: [f64; 3],
    /// Nominal viscous friction b̂ per axis, N·m·s/rad.
    pub viscous_nms_per_rad: [f64; 3],
    /// Nominal Coulomb friction τ̂c per axis, N·m.
    pub coulomb_nm: [f64; 3],
    /// Smoothing velocity v_s of the Coulomb term, rad/s.
    pub coulomb_velocity_rad_s: f64,
}

impl NominalModel {
    /// The model of a nominal parameter set.
    pub fn new(nominal: &PlantParams) -> Self {
        Self {
            inertia: nominal.inertia,
            torque_limit_nm: nominal.torque_limit_nm,
            viscous_nms_per_rad: nominal.viscous_nms_per_rad,
            coulomb_nm: nominal.coulomb_nm,
            coulomb_velocity_rad_s: nominal.coulomb_velocity_rad_s,
        }
    }

    /// Inverse dynamics of the nominal rotor: Ĥ(q)·a + v̂(q, q̇), N·m, for the acceleration `accel`
    /// (rad/s²), without friction.
    #[inline]
    pub fn inverse_dynamics(&self, q: &Vec3, qd: &Vec3, accel: &Vec3) -> Vec3 {
        inverse_dynamics(q, qd, accel, &self.inertia)
    }

    /// Nominal friction torque f̂(q̇) = b̂·q̇ + τ̂c·tanh(q̇/v_s) per axis, N·m (the plant's law with
    /// the nominal coefficients; it opposes motion), with [`fast_tanh`] (within 2 ulp of the
    /// plant's `tanh`, at half its cost: CTC evaluates it every step).
    #[inline]
    pub fn friction(&self, qd: &Vec3) -> Vec3 {
        let inv_vs = 1.0 / self.coulomb_velocity_rad_s;
        Vec3::from_fn(|i, _| {
            self.viscous_nms_per_rad[i] * qd[i] + self.coulomb_nm[i] * fast_tanh(qd[i] * inv_vs)
        })
    }

    /// Forward dynamics of the nominal rotor under the torque `tau` (N·m), rad/s²:
    /// Ĥ(q)⁻¹(τ − v̂(q, q̇) − f̂(q̇)), with the friction only when `friction` is set.
    #[inline]
    pub fn acceleration(&self, q: &Vec3, qd: &Vec3, tau: &Vec3, friction: bool) -> Vec3 {
        let tau = if friction { tau - self.friction(qd) } else { *tau };
        forward_dynamics(q, qd, &tau, &self.inertia)
    }

    /// `tau` clamped to ±τ_max per axis: the command the actuator receives, N·m.
    #[inline]
    pub fn saturate(&self, tau: &Vec3) -> Vec3 {
        Vec3::from_fn(|i, _| tau[i].clamp(-self.torque_limit_nm[i], self.torque_limit_nm[i]))
    }
}

/// tanh(x) as 1 − 2/(exp(2|x|) + 1) with the sign of x (expm1(2|x|)/(expm1(2|x|) + 2) below
/// |x| = 1, where that form would cancel), and ±1 for |x| ≥ 20 (where tanh rounds to ±1):
/// within 2 ulp of `f64::tanh` (tested), exact at 0, cheaper.
#[inline]
pub fn fast_tanh(x: f64) -> f64 {
    let y = x.abs();
    if y >= 20.0 {
        return 1f64.copysign(x);
    }
    if y < 1.0 {
        // Small |x|: expm1 keeps the relative accuracy where 1 − 2/(e + 1) would cancel.
        let e = (2.0 * y).exp_m1();
        return (e / (e + 2.0)).copysign(x);
    }
    (1.0 - 2.0 / ((2.0 * y).exp() + 1.0)).copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use env_core::plant::{acceleration, friction_torque};

    /// With the nominal parameters as the true plant, the model's forward dynamics with friction
    /// is the plant's acceleration (no disturbance, no unbalance).
    #[test]
    fn model_matches_the_nominal_plant() {
        let p = PlantParams::NOMINAL;
        let m = NominalModel::new(&p);
        let (q, qd, tau) =
            (Vec3::new(0.3, -0.4, 2.0), Vec3::new(0.5, -0.01, 3.0), Vec3::new(0.2, -0.1, 0.05));
        assert!((m.friction(&qd) - friction_torque(&qd, &p)).amax() < 1e-16);
        let a = m.acceleration(&q, &qd, &tau, true);
        assert!((a - acceleration(&q, &qd, &tau, &Vec3::zeros(), &p)).amax() < 1e-9);
        // Inverse of the frictionless forward dynamics.
        let a0 = m.acceleration(&q, &qd, &tau, false);
        assert!((m.inverse_dynamics(&q, &qd, &a0) - tau).amax() < 1e-12);
        assert_eq!(m.saturate(&Vec3::new(3.0, -2.0, 0.5)), Vec3::new(1.5, -1.5, 0.5));
    }

    #[test]
    fn fast_tanh_is_within_two_ulp_of_tanh() {
        assert_eq!(fast_tanh(0.0), 0.0);
        assert_eq!(fast_tanh(25.0), 1.0);
        assert_eq!(fast_tanh(-1e300), -1.0);
        assert!(fast_tanh(f64::NAN).is_nan());
        for k in -20_000..=20_000 {
            let x = f64::from(k) * 1e-3 * (1.0 + 1e-7 * f64::from(k % 7));
            let (fast, exact) = (fast_tanh(x), x.tanh());
            assert!((fast - exact).abs() <= 2.0 * f64::EPSILON * exact.abs(), "x = {x}: {fast} vs {exact}");
        }
        for x in [1e-300, 1e-12, 3e-8, 19.5, 20.5] {
            assert!((fast_tanh(x) - x.tanh()).abs() <= 2.0 * f64::EPSILON * x.tanh(), "{x}");
        }
    }
}
