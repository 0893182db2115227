//! The nominal model the model-based controllers and observers use: Ĥ(q), v̂(q, q̇) = B̂(q)·v_b +
//! Ĉ(q)·v_c with the nominal inertia, and the nominal friction f̂(q̇) = b̂·q̇ + τ̂c·tanh(q̇/v_s)
//! (never the sampled true plant).

use env_core::dynamics::{
    forward_dynamics, inverse_dynamics, velocity_term_lanes, Inertia, RotorLanes, Trig,
};
use env_core::lanes::{BatchLanes, Real, V3, WIDTH};
use env_core::params::PlantParams;
use env_core::Vec3;
use multiversion::multiversion;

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

/// [`env_core::dynamics::inverse_dynamics`] per lane: Ĥ(q)·a + v̂(q, q̇), N·m, with the same
/// operations in the same order (`Trig::of_lanes`, the mass matrix's entries as
/// `dynamics::mass_matrix` forms them, nalgebra's matrix-vector product
/// (H₂·a₂ + (H₁·a₁ + H₀·a₀) per row, the structural zeros of H multiplied too, so that a
/// non-finite a gives the same NaN), then `velocity_term_lanes`), so every lane has the bits of
/// the scalar function, NaN payloads included (tested).
#[inline(always)]
pub fn inverse_dynamics_lanes<L: Real>(q: &V3<L>, qd: &V3<L>, accel: &V3<L>, rotor: &RotorLanes<L>) -> V3<L> {
    let t = Trig::of_lanes(q);
    let (ixx, iyy, izz) = (rotor.ixx, rotor.iyy, rotor.izz);
    let d = ixx - iyy;
    let i1 = ixx * t.cg * t.cg + iyy * t.sg * t.sg;
    let i2 = ixx * t.sg * t.sg + iyy * t.cg * t.cg;
    let h00 = t.cb * t.cb * i1 + izz * t.sb * t.sb;
    let h01 = d * t.cb * t.sg * t.cg;
    let h02 = izz * t.sb;
    let zero = L::splat(0.0);
    let [a0, a1, a2] = *accel;
    // nalgebra's gemv: y = H₀·a₀, then y = H_k·a_k + y (the new product the first operand, which
    // decides the NaN an x86 addition of two NaNs returns).
    let row = |h0: L, h1: L, h2: L| h2 * a2 + (h1 * a1 + h0 * a0);
    let h_a = [row(h00, h01, h02), row(h01, i2, zero), row(h02, zero, izz)];
    let v = velocity_term_lanes(&t, qd, rotor);
    [h_a[0] + v[0], h_a[1] + v[1], h_a[2] + v[2]]
}

/// [`NominalModel::inverse_dynamics`] of up to [`WIDTH`] lanes at once (`q[j]`, `qd[j]`,
/// `accel[j]` for lane j; lanes past the slices' length are computed on zeros and dropped): the
/// closed loop's lane groups evaluate the model-based laws' nominal inverse dynamics this way
/// (sin/cos and the products as vector operations). Bit for bit the scalar result per lane.
///
/// The lanes are gathered here and handed to a kernel compiled for AVX-512, AVX2 + FMA and SSE4.1
/// and selected at run time, like the batch's (`env_core::batch`); every clone computes the same
/// bits. (The kernel takes and writes whole lane vectors: with the strided gather and scatter
/// inside it, LLVM leaves the arithmetic scalar.) Panics if the slices' lengths differ or exceed
/// [`WIDTH`].
pub fn inverse_dynamics_group(inertia: &Inertia, q: &[Vec3], qd: &[Vec3], accel: &[Vec3], out: &mut [Vec3]) {
    let n = q.len();
    assert!(
        n <= WIDTH && qd.len() == n && accel.len() == n && out.len() == n,
        "inverse_dynamics_group: at most {WIDTH} lanes, one q, q̇, a and output each"
    );
    let gather = |v: &[Vec3], i: usize| BatchLanes::from_fn(|j| if j < n { v[j][i] } else { 0.0 });
    let lanes = |v: &[Vec3]| [gather(v, 0), gather(v, 1), gather(v, 2)];
    let rotor = RotorLanes {
        ixx: BatchLanes::splat(inertia.ixx),
        iyy: BatchLanes::splat(inertia.iyy),
        izz: BatchLanes::splat(inertia.izz),
    };
    let mut tau = [BatchLanes::splat(0.0); 3];
    inverse_dynamics_kernel(&lanes(q), &lanes(qd), &lanes(accel), &rotor, &mut tau);
    for (j, o) in out.iter_mut().enumerate() {
        *o = Vec3::new(tau[0].0[j], tau[1].0[j], tau[2].0[j]);
    }
}

/// [`inverse_dynamics_lanes`] over one lane group, dispatched for the CPU.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx2+fma", "x86_64+avx2+fma", "x86_64+sse4.1"))]
fn inverse_dynamics_kernel(
    q: &V3<BatchLanes>,
    qd: &V3<BatchLanes>,
    accel: &V3<BatchLanes>,
    rotor: &RotorLanes<BatchLanes>,
    out: &mut V3<BatchLanes>,
) {
    *out = inverse_dynamics_lanes(q, qd, accel, rotor);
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

    /// The lanes inverse dynamics has the scalar function's bits in every lane, for the f64
    /// instantiation and the dispatched group, on random and non-finite inputs.
    #[test]
    fn lanes_inverse_dynamics_is_the_scalar_bit_for_bit() {
        let mut rng = env_core::fingerprint::XorShift(0x2545_f491_4f6c_dd1d);
        let mut u = |scale: f64| scale * (2.0 * rng.next_f64() - 1.0);
        let specials =
            [f64::NAN, f64::INFINITY, -f64::INFINITY, -0.0, 0.0, 1e300, std::f64::consts::FRAC_PI_2];
        let inertia = Inertia { ixx: 4.2e-3, iyy: 3.9e-3, izz: 2.6e-3 };
        let bits = |v: &Vec3| v.map(f64::to_bits);
        for k in 0..3000usize {
            let n = 1 + k % WIDTH;
            let mut q: Vec<Vec3> = (0..n).map(|_| Vec3::new(u(4.0), u(1.6), u(10.0))).collect();
            let qd: Vec<Vec3> = (0..n).map(|_| Vec3::new(u(30.0), u(30.0), u(80.0))).collect();
            let mut accel: Vec<Vec3> = (0..n).map(|_| Vec3::new(u(1e4), u(1e4), u(1e4))).collect();
            if k % 7 == 0 {
                q[k % n][k % 3] = specials[k % specials.len()];
                accel[(k / 3) % n][(k + 1) % 3] = specials[(k / 7) % specials.len()];
            }
            let mut out = vec![Vec3::zeros(); n];
            inverse_dynamics_group(&inertia, &q, &qd, &accel, &mut out);
            for j in 0..n {
                let want = inverse_dynamics(&q[j], &qd[j], &accel[j], &inertia);
                assert_eq!(bits(&out[j]), bits(&want), "case {k} lane {j}: {} vs {want}", out[j]);
                let one = inverse_dynamics_lanes(
                    &[q[j].x, q[j].y, q[j].z],
                    &[qd[j].x, qd[j].y, qd[j].z],
                    &[accel[j].x, accel[j].y, accel[j].z],
                    &RotorLanes::from(&inertia),
                );
                assert_eq!(bits(&Vec3::from(one)), bits(&want), "case {k} lane {j} (f64)");
            }
        }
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
