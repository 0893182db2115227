//! Rigid-rotor dynamics in intrinsic XYZ Euler angles q = (α, β, γ), R = Rx(α)·Ry(β)·Rz(γ).
//!
//! The rotor has principal inertia J = diag(Ixx, Iyy, Izz) in its body frame. Its body angular
//! velocity is ω = E(q)·q̇ with
//!
//! ```text
//! E(q) = [[ cβ·cγ,  sγ, 0],
//!         [-cβ·sγ,  cγ, 0],
//!         [ sβ,     0,  1]]
//! ```
//!
//! and the kinetic energy T = ½ ωᵀJω. The Euler–Lagrange equations take the paper's form (eq. 1)
//!
//! ```text
//! H(q)·q̈ + B(q)·[α̇β̇, α̇γ̇, β̇γ̇]ᵀ + C(q)·[α̇², β̇², γ̇²]ᵀ = τ
//! ```
//!
//! with H = EᵀJE and the velocity term B·v_b + C·v_c = Eᵀ(J·Ė·q̇ + ω × Jω). The closed forms of B
//! and C below were derived symbolically for a general diagonal J (the split into the two monomial
//! groups is exact); with d = Ixx − Iyy, I₁ = Ixx·cγ² + Iyy·sγ², I₂ = Ixx·sγ² + Iyy·cγ²:
//!
//! ```text
//! H = [[cβ²·I₁ + Izz·sβ²,  d·cβ·sγcγ,  Izz·sβ],
//!      [d·cβ·sγcγ,         I₂,         0     ],
//!      [Izz·sβ,            0,          Izz   ]]
//! B = [[2(Izz − I₁)·sβcβ,  −d·s2γ·cβ²,  (Izz + d·c2γ)·cβ],
//!      [0,                 (d·c2γ − Izz)·cβ,  d·s2γ     ],
//!      [(Izz − d·c2γ)·cβ,  0,            0              ]]
//! C = [[0,                 −d·sβ·sγcγ,   0],
//!      [(I₁ − Izz)·sβcβ,   0,            0],
//!      [d·cβ²·sγcγ,        −d·sγcγ,      0]]
//! ```
//!
//! For the symmetric rotor (d = 0) these reduce to the closed forms of docs/design.md#plant-model.

use serde::{Deserialize, Serialize};

use crate::error::{check_positive, ConfigError};
use crate::{Mat3, Vec3};

/// Principal moments of inertia of the rotor, in kg·m².
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertia {
    /// Moment about the body x axis, kg·m².
    pub ixx: f64,
    /// Moment about the body y axis, kg·m².
    pub iyy: f64,
    /// Moment about the body z axis (the shaft), kg·m².
    pub izz: f64,
}

impl Inertia {
    /// The design's default rotor: Ixx = Iyy = 4.0e-3 kg·m², Izz = 2.5e-3 kg·m².
    pub const DEFAULT: Inertia = Inertia { ixx: 4.0e-3, iyy: 4.0e-3, izz: 2.5e-3 };

    /// Checks every moment is finite and in (0, 10] kg·m².
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive("ixx", self.ixx, 10.0, "kg·m²")?;
        check_positive("iyy", self.iyy, 10.0, "kg·m²")?;
        check_positive("izz", self.izz, 10.0, "kg·m²")
    }

    /// The inertia scaled per axis (payload variation).
    pub fn scaled(&self, scale: [f64; 3]) -> Inertia {
        Inertia { ixx: self.ixx * scale[0], iyy: self.iyy * scale[1], izz: self.izz * scale[2] }
    }

    /// J = diag(Ixx, Iyy, Izz).
    pub fn matrix(&self) -> Mat3 {
        Mat3::from_diagonal(&Vec3::new(self.ixx, self.iyy, self.izz))
    }
}

impl Default for Inertia {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Trigonometric values of β and γ that every term below shares.
#[derive(Clone, Copy, Debug)]
struct Trig {
    sb: f64,
    cb: f64,
    sg: f64,
    cg: f64,
}

impl Trig {
    #[inline]
    fn of(q: &Vec3) -> Self {
        let (sb, cb) = q.y.sin_cos();
        let (sg, cg) = q.z.sin_cos();
        Self { sb, cb, sg, cg }
    }
}

/// E(q), the map from Euler-angle rates to body angular velocity: ω = E(q)·q̇.
pub fn body_rate_matrix(q: &Vec3) -> Mat3 {
    let t = Trig::of(q);
    Mat3::new(t.cb * t.cg, t.sg, 0.0, -t.cb * t.sg, t.cg, 0.0, t.sb, 0.0, 1.0)
}

/// Ė(q, q̇) = Σⱼ ∂E/∂qⱼ·q̇ⱼ (E depends on β and γ only).
pub fn body_rate_matrix_derivative(q: &Vec3, qd: &Vec3) -> Mat3 {
    let t = Trig::of(q);
    let (bd, gd) = (qd.y, qd.z);
    Mat3::new(
        -t.sb * t.cg * bd - t.cb * t.sg * gd,
        t.cg * gd,
        0.0,
        t.sb * t.sg * bd - t.cb * t.cg * gd,
        -t.sg * gd,
        0.0,
        t.cb * bd,
        0.0,
        0.0,
    )
}

/// Body angular velocity ω = E(q)·q̇, rad/s.
pub fn body_angular_velocity(q: &Vec3, qd: &Vec3) -> Vec3 {
    body_rate_matrix(q) * qd
}

/// Mass matrix H(q) = E(q)ᵀ·J·E(q) (symmetric, positive definite for |β| < π/2).
pub fn mass_matrix(q: &Vec3, inertia: &Inertia) -> Mat3 {
    mass_matrix_of(&Trig::of(q), inertia)
}

#[inline]
fn mass_matrix_of(t: &Trig, inertia: &Inertia) -> Mat3 {
    let d = inertia.ixx - inertia.iyy;
    let i1 = inertia.ixx * t.cg * t.cg + inertia.iyy * t.sg * t.sg;
    let i2 = inertia.ixx * t.sg * t.sg + inertia.iyy * t.cg * t.cg;
    let h01 = d * t.cb * t.sg * t.cg;
    let h02 = inertia.izz * t.sb;
    Mat3::new(t.cb * t.cb * i1 + inertia.izz * t.sb * t.sb, h01, h02, h01, i2, 0.0, h02, 0.0, inertia.izz)
}

/// A cheap lower bound of the smallest eigenvalue of H(q), kg·m²: min(Ixx, Iyy, Izz)·(1 − |sin β|).
///
/// H = EᵀJE ⪰ min(J)·EᵀE, and EᵀE = [[1, 0, sβ], [0, 1, 0], [sβ, 0, 1]] has the eigenvalues 1 and
/// 1 ± sβ. Exact at β = 0 for the default rotor (λ_min = Izz); looser than
/// [`mass_matrix_min_eigenvalue_bound`] at large |β|, at the cost of one sine.
#[inline]
pub fn mass_matrix_min_eigenvalue_quick_bound(q: &Vec3, inertia: &Inertia) -> f64 {
    inertia.ixx.min(inertia.iyy).min(inertia.izz) * (1.0 - q.y.sin().abs())
}

/// A lower bound of the smallest eigenvalue of H(q), kg·m² (the inertia the stiffest mode sees).
///
/// With the invariants of H, I₁ = tr H, I₂ = Σ principal 2×2 minors and I₃ = det H =
/// cos²β·Ixx·Iyy·Izz (det E = cos β), the characteristic polynomial p(λ) = I₃ − I₂λ + I₁λ² − λ³ is
/// positive, decreasing and convex on [0, λ_min] (p'' = 2I₁ − 6λ > 0 below the mean eigenvalue
/// I₁/3). Newton's iteration from λ = 0 therefore climbs monotonically towards λ_min from below:
/// the first iterate is I₃/I₂, and every iterate is a lower bound. After four iterations the bound
/// is ≥ 0.82·λ_min for any inertia ratio up to 10 (a test against nalgebra’s eigen-solver; 0.98 for
/// the default rotor at β = 0), at the cost of a few multiplications (no eigen-solver in the step).
/// Returns 0 at the singularity |β| = π/2.
#[inline]
pub fn mass_matrix_min_eigenvalue_bound(q: &Vec3, inertia: &Inertia) -> f64 {
    let h = mass_matrix(q, inertia);
    let i1 = h[(0, 0)] + h[(1, 1)] + h[(2, 2)];
    let i2 = h[(0, 0)] * h[(1, 1)] - h[(0, 1)] * h[(0, 1)] + h[(0, 0)] * h[(2, 2)] - h[(0, 2)] * h[(0, 2)]
        + h[(1, 1)] * h[(2, 2)]
        - h[(1, 2)] * h[(1, 2)];
    let cb = q.y.cos();
    let i3 = cb * cb * inertia.ixx * inertia.iyy * inertia.izz;
    let mut lambda = 0.0;
    for _ in 0..4 {
        let p = i3 - lambda * (i2 - lambda * (i1 - lambda));
        let dp = -i2 + lambda * (2.0 * i1 - 3.0 * lambda);
        lambda -= p / dp;
    }
    lambda.max(0.0)
}

/// Coriolis matrix B(q), the coefficients of the rate products v_b = [α̇β̇, α̇γ̇, β̇γ̇].
pub fn coriolis_matrix(q: &Vec3, inertia: &Inertia) -> Mat3 {
    coriolis_matrix_of(&Trig::of(q), inertia)
}

#[inline]
fn coriolis_matrix_of(t: &Trig, inertia: &Inertia) -> Mat3 {
    let d = inertia.ixx - inertia.iyy;
    let izz = inertia.izz;
    let i1 = inertia.ixx * t.cg * t.cg + inertia.iyy * t.sg * t.sg;
    let s2g = 2.0 * t.sg * t.cg;
    let c2g = t.cg * t.cg - t.sg * t.sg;
    Mat3::new(
        2.0 * (izz - i1) * t.sb * t.cb,
        -d * s2g * t.cb * t.cb,
        (izz + d * c2g) * t.cb,
        0.0,
        (d * c2g - izz) * t.cb,
        d * s2g,
        (izz - d * c2g) * t.cb,
        0.0,
        0.0,
    )
}

/// Centrifugal matrix C(q), the coefficients of the squared rates v_c = [α̇², β̇², γ̇²].
pub fn centrifugal_matrix(q: &Vec3, inertia: &Inertia) -> Mat3 {
    centrifugal_matrix_of(&Trig::of(q), inertia)
}

#[inline]
fn centrifugal_matrix_of(t: &Trig, inertia: &Inertia) -> Mat3 {
    let d = inertia.ixx - inertia.iyy;
    let i1 = inertia.ixx * t.cg * t.cg + inertia.iyy * t.sg * t.sg;
    let sgcg = t.sg * t.cg;
    Mat3::new(
        0.0,
        -d * t.sb * sgcg,
        0.0,
        (i1 - inertia.izz) * t.sb * t.cb,
        0.0,
        0.0,
        d * t.cb * t.cb * sgcg,
        -d * sgcg,
        0.0,
    )
}

/// The rate products of the paper's eq. (1): v_b = [α̇β̇, α̇γ̇, β̇γ̇] and v_c = [α̇², β̇², γ̇²].
#[inline]
pub fn rate_products(qd: &Vec3) -> (Vec3, Vec3) {
    (Vec3::new(qd.x * qd.y, qd.x * qd.z, qd.y * qd.z), Vec3::new(qd.x * qd.x, qd.y * qd.y, qd.z * qd.z))
}

/// Velocity term B(q)·v_b + C(q)·v_c (Coriolis and centrifugal torques), N·m.
pub fn velocity_term(q: &Vec3, qd: &Vec3, inertia: &Inertia) -> Vec3 {
    velocity_term_of(&Trig::of(q), qd, inertia)
}

#[inline]
fn velocity_term_of(t: &Trig, qd: &Vec3, inertia: &Inertia) -> Vec3 {
    let (vb, vc) = rate_products(qd);
    coriolis_matrix_of(t, inertia) * vb + centrifugal_matrix_of(t, inertia) * vc
}

/// The same velocity term by Newton–Euler, Eᵀ(J·Ė·q̇ + ω × Jω): the independent reference that
/// the exact B/C split is tested against.
pub fn velocity_term_newton_euler(q: &Vec3, qd: &Vec3, inertia: &Inertia) -> Vec3 {
    let e = body_rate_matrix(q);
    let j = inertia.matrix();
    let omega = e * qd;
    e.transpose() * (j * (body_rate_matrix_derivative(q, qd) * qd) + omega.cross(&(j * omega)))
}

/// Kinetic energy T = ½·ωᵀJω, J.
pub fn kinetic_energy(q: &Vec3, qd: &Vec3, inertia: &Inertia) -> f64 {
    let w = body_angular_velocity(q, qd);
    0.5 * (inertia.ixx * w.x * w.x + inertia.iyy * w.y * w.y + inertia.izz * w.z * w.z)
}

/// Forward dynamics of the ideal rotor (paper eq. 2): q̈ = H⁻¹(τ − B·v_b − C·v_c).
///
/// `tau` is the total generalized torque (actuation, friction, gravity, disturbance already
/// summed). Returns NaN components where H is singular (|β| = π/2), which the environment's
/// non-finite guard catches.
pub fn forward_dynamics(q: &Vec3, qd: &Vec3, tau: &Vec3, inertia: &Inertia) -> Vec3 {
    // No unbalance adds nothing: the same operations as composing H, B and C, with the sines and
    // cosines of β and γ computed once.
    forward_dynamics_unbalanced(q, qd, tau, inertia, 0.0)
}

/// Forward dynamics with the unbalance torque added: q̈ = H⁻¹(τ + τ_g(q) − B·v_b − C·v_c), the
/// same as `forward_dynamics(q, qd, &(tau + unbalance_torque(q, unbalance_nm)), inertia)` (bit
/// for bit) with sin β and cos β computed once for H, B, C and τ_g. `unbalance_nm` = 0 adds
/// nothing.
#[inline]
pub fn forward_dynamics_unbalanced(
    q: &Vec3,
    qd: &Vec3,
    tau: &Vec3,
    inertia: &Inertia,
    unbalance_nm: f64,
) -> Vec3 {
    let t = Trig::of(q);
    let mut tau = *tau;
    if unbalance_nm != 0.0 {
        let (sa, ca) = q.x.sin_cos();
        tau += Vec3::new(unbalance_nm * sa * t.cb, unbalance_nm * ca * t.sb, 0.0);
    }
    let rhs = tau - velocity_term_of(&t, qd, inertia);
    solve_spd(&mass_matrix_of(&t, inertia), &rhs)
}

/// Inverse dynamics of the ideal rotor (paper eq. 1): τ = H(q)·q̈ + B(q)·v_b + C(q)·v_c, N·m, the
/// torque that gives the acceleration `qdd` (rad/s²) at (q, q̇).
///
/// The same as `mass_matrix(q, inertia) * qdd + velocity_term(q, qd, inertia)` bit for bit, with
/// the sines and cosines of β and γ computed once for H, B and C (the model-based controllers
/// call it every control step).
#[inline]
pub fn inverse_dynamics(q: &Vec3, qd: &Vec3, qdd: &Vec3, inertia: &Inertia) -> Vec3 {
    let t = Trig::of(q);
    mass_matrix_of(&t, inertia) * qdd + velocity_term_of(&t, qd, inertia)
}

/// Solves H·x = b for a symmetric positive-definite 3×3 H by its Cholesky factor, on the stack.
///
/// Only the lower triangle of `h` is read. Returns NaN components where the factorization fails
/// (a pivot zero, negative or NaN). This is nalgebra's `h.cholesky()?.solve(b)` written out for
/// 3×3 with exactly its floating-point operations in its order (the result is bit-identical,
/// which a test checks), without the generic dynamic-size loops.
#[inline]
pub fn solve_spd(h: &Mat3, b: &Vec3) -> Vec3 {
    // A pivot is usable when it is non-zero and its square root exists (nalgebra's `try_sqrt`):
    // v > 0 (false for ±0, negatives and NaN).
    #[inline(always)]
    fn pivot(v: f64) -> Option<f64> {
        (v > 0.0).then(|| v.sqrt())
    }
    let factor = || -> Option<[f64; 6]> {
        let l00 = pivot(h[(0, 0)])?;
        let (l10, l20) = (h[(1, 0)] / l00, h[(2, 0)] / l00);
        let l11 = pivot(-l10 * l10 + h[(1, 1)])?;
        let l21 = (-l10 * l20 + h[(2, 1)]) / l11;
        let m22 = -l20 * l20 + h[(2, 2)];
        let l22 = pivot(-l21 * l21 + m22)?;
        Some([l00, l10, l20, l11, l21, l22])
    };
    let Some([l00, l10, l20, l11, l21, l22]) = factor() else {
        return Vec3::repeat(f64::NAN);
    };
    // L·y = b (forward substitution, nalgebra's axpy form)...
    let y0 = b.x / l00;
    let y1 = (-y0 * l10 + b.y) / l11;
    let y2 = (-y1 * l21 + (-y0 * l20 + b.z)) / l22;
    // ...then Lᵀ·x = y (nalgebra's dot products start from +0.0: kept for the sign of zero).
    let x2 = (y2 - 0.0) / l22;
    let x1 = (y1 - (0.0 + l21 * x2)) / l11;
    let x0 = (y0 - ((0.0 + l10 * x1) + l20 * x2)) / l00;
    Vec3::new(x0, x1, x2)
}

/// Generalized gravity torque of a centre-of-mass offset along the shaft, N·m.
///
/// With the shaft up at q = 0 and the centre of mass at distance d on the shaft, the potential is
/// U = m·g·d·cα·cβ; `unbalance_nm` is m·g·d. The returned torque is −∂U/∂q.
pub fn unbalance_torque(q: &Vec3, unbalance_nm: f64) -> Vec3 {
    let (sa, ca) = q.x.sin_cos();
    let (sb, cb) = q.y.sin_cos();
    Vec3::new(unbalance_nm * sa * cb, unbalance_nm * ca * sb, 0.0)
}

/// Potential energy U = m·g·d·cα·cβ of the unbalance, J.
pub fn unbalance_potential(q: &Vec3, unbalance_nm: f64) -> f64 {
    unbalance_nm * q.x.cos() * q.y.cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_case(rng: &mut ChaCha8Rng) -> (Vec3, Vec3, Inertia) {
        let q =
            Vec3::new(rng.random_range(-3.0..3.0), rng.random_range(-1.3..1.3), rng.random_range(-6.0..6.0));
        let qd = Vec3::new(
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
            rng.random_range(-30.0..30.0),
        );
        let inertia = Inertia {
            ixx: rng.random_range(1e-3..1e-2),
            iyy: rng.random_range(1e-3..1e-2),
            izz: rng.random_range(1e-3..1e-2),
        };
        (q, qd, inertia)
    }

    #[test]
    fn min_eigenvalue_bound_is_a_tight_lower_bound() {
        // Against nalgebra's symmetric eigen-solver over random poses and inertias, |β| < 1.3.
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let mut worst_ratio = 1.0f64;
        for _ in 0..10_000 {
            let (q, _, inertia) = random_case(&mut rng);
            let exact = mass_matrix(&q, &inertia).symmetric_eigen().eigenvalues.min();
            let bound = mass_matrix_min_eigenvalue_bound(&q, &inertia);
            assert!(bound <= exact * (1.0 + 1e-12), "bound {bound:e} above λ_min {exact:e} at {q}");
            let quick = mass_matrix_min_eigenvalue_quick_bound(&q, &inertia);
            assert!(quick <= exact * (1.0 + 1e-12), "quick bound {quick:e} above λ_min {exact:e} at {q}");
            worst_ratio = worst_ratio.min(bound / exact);
        }
        assert!(worst_ratio > 0.8, "bound as low as {worst_ratio} of λ_min");
        let home = Vec3::new(0.3, 0.0, -1.0);
        let exact = mass_matrix(&home, &Inertia::DEFAULT).symmetric_eigen().eigenvalues.min();
        assert_eq!(mass_matrix_min_eigenvalue_quick_bound(&home, &Inertia::DEFAULT), exact);
    }

    #[test]
    fn bc_split_is_exact_for_asymmetric_inertia() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..10_000 {
            let (q, qd, inertia) = random_case(&mut rng);
            let split = velocity_term(&q, &qd, &inertia);
            let reference = velocity_term_newton_euler(&q, &qd, &inertia);
            let scale = 1.0 + reference.norm();
            assert!((split - reference).norm() <= 1e-12 * scale, "{split} vs {reference}");
        }
    }

    #[test]
    fn mass_matrix_is_ejte_symmetric_positive_definite() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..10_000 {
            let (q, _, inertia) = random_case(&mut rng);
            let h = mass_matrix(&q, &inertia);
            let e = body_rate_matrix(&q);
            assert!((h - e.transpose() * inertia.matrix() * e).norm() < 1e-15);
            assert!((h - h.transpose()).norm() == 0.0);
            let eig = h.symmetric_eigenvalues();
            assert!(eig.iter().all(|&l| l > 0.0), "not PD at {q}: {eig}");
        }
    }

    #[test]
    fn symmetric_rotor_closed_forms() {
        let inertia = Inertia::DEFAULT;
        let (ia, ic) = (inertia.ixx, inertia.izz);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..1000 {
            let (q, _, _) = random_case(&mut rng);
            let (s, c) = q.y.sin_cos();
            let h = Mat3::new(ia * c * c + ic * s * s, 0.0, ic * s, 0.0, ia, 0.0, ic * s, 0.0, ic);
            let b = Mat3::new(2.0 * (ic - ia) * s * c, 0.0, ic * c, 0.0, -ic * c, 0.0, ic * c, 0.0, 0.0);
            let cm = Mat3::new(0.0, 0.0, 0.0, (ia - ic) * s * c, 0.0, 0.0, 0.0, 0.0, 0.0);
            assert!((mass_matrix(&q, &inertia) - h).norm() < 1e-15);
            assert!((coriolis_matrix(&q, &inertia) - b).norm() < 1e-15);
            assert!((centrifugal_matrix(&q, &inertia) - cm).norm() < 1e-15);
        }
    }

    #[test]
    fn mass_matrix_rate_matches_finite_difference_of_velocity_term_identity() {
        // Ḣ q̇ − ∂T/∂q = B v_b + C v_c (Euler–Lagrange), checked with finite differences of H and T.
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..200 {
            let (q, qd, inertia) = random_case(&mut rng);
            let h = 1e-6;
            let hdot =
                (mass_matrix(&(q + qd * h), &inertia) - mass_matrix(&(q - qd * h), &inertia)) / (2.0 * h);
            let mut grad_t = Vec3::zeros();
            for i in 0..3 {
                let mut dq = Vec3::zeros();
                dq[i] = h;
                grad_t[i] = (kinetic_energy(&(q + dq), &qd, &inertia)
                    - kinetic_energy(&(q - dq), &qd, &inertia))
                    / (2.0 * h);
            }
            let lagrange = hdot * qd - grad_t;
            let v = velocity_term(&q, &qd, &inertia);
            assert!((lagrange - v).norm() < 1e-6 * (1.0 + v.norm()), "{lagrange} vs {v}");
        }
    }

    #[test]
    fn unbalance_torque_is_minus_gradient_of_potential() {
        let q = Vec3::new(0.3, -0.4, 1.0);
        let h = 1e-6;
        for i in 0..3 {
            let mut dq = Vec3::zeros();
            dq[i] = h;
            let grad =
                (unbalance_potential(&(q + dq), 0.05) - unbalance_potential(&(q - dq), 0.05)) / (2.0 * h);
            assert!((unbalance_torque(&q, 0.05)[i] + grad).abs() < 1e-9);
        }
    }

    #[test]
    fn solve_spd_is_bit_identical_to_nalgebra_cholesky() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let reference = |h: &Mat3, b: &Vec3| match h.cholesky() {
            Some(chol) => chol.solve(b),
            None => Vec3::repeat(f64::NAN),
        };
        let same = |a: &Vec3, b: &Vec3| a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits());
        for k in 0..200_000 {
            let (q, qd, inertia) = random_case(&mut rng);
            let h = if k % 4 == 3 {
                // Arbitrary symmetric matrices too: indefinite, singular, zero pivots.
                let m = Mat3::from_fn(|_, _| rng.random_range(-1.0..1.0));
                let mut s = m + m.transpose();
                if k % 8 == 7 {
                    s[(0, 0)] = 0.0;
                }
                s
            } else {
                mass_matrix(&q, &inertia)
            };
            let b = if k % 16 == 5 { Vec3::zeros() } else { velocity_term(&q, &qd, &inertia) };
            let (ours, theirs) = (solve_spd(&h, &b), reference(&h, &b));
            assert!(same(&ours, &theirs), "{h} {b}: {ours} vs {theirs}");
        }
        let nan = Mat3::from_element(f64::NAN);
        assert!(solve_spd(&nan, &Vec3::x()).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn unbalanced_forward_dynamics_is_bit_identical_to_composition() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for k in 0..20_000 {
            let (q, qd, inertia) = random_case(&mut rng);
            let tau = Vec3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            let ub = if k % 3 == 0 { 0.0 } else { rng.random_range(0.0..0.1) };
            let composed = forward_dynamics(&q, &qd, &(tau + unbalance_torque(&q, ub)), &inertia);
            let fused = forward_dynamics_unbalanced(&q, &qd, &tau, &inertia, ub);
            assert!(composed.iter().zip(fused.iter()).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn inverse_dynamics_is_bit_identical_to_composition() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..20_000 {
            let (q, qd, inertia) = random_case(&mut rng);
            let qdd = Vec3::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
            );
            let composed = mass_matrix(&q, &inertia) * qdd + velocity_term(&q, &qd, &inertia);
            let fused = inverse_dynamics(&q, &qd, &qdd, &inertia);
            assert!(composed.iter().zip(fused.iter()).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn forward_dynamics_inverts_equation_of_motion() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..1000 {
            let (q, qd, inertia) = random_case(&mut rng);
            let tau = Vec3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            let qdd = forward_dynamics(&q, &qd, &tau, &inertia);
            let back = mass_matrix(&q, &inertia) * qdd + velocity_term(&q, &qd, &inertia);
            assert!(
                (back - tau).norm() < 1e-9 * (1.0 + tau.norm() + velocity_term(&q, &qd, &inertia).norm())
            );
        }
    }
}
