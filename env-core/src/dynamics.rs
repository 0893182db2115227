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
use crate::lanes::{math, Real, V3};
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

/// Trigonometric values of β and γ that every term below shares, per lane.
#[derive(Clone, Copy, Debug)]
pub struct Trig<L: Real = f64> {
    /// sin β.
    pub sb: L,
    /// cos β.
    pub cb: L,
    /// sin γ.
    pub sg: L,
    /// cos γ.
    pub cg: L,
}

impl<L: Real> Trig<L> {
    /// The sines and cosines of β = `q[1]` and γ = `q[2]` ([`crate::lanes::math::sin_cos`]).
    #[inline(always)]
    pub fn of_lanes(q: &V3<L>) -> Self {
        let (sb, cb) = math::sin_cos(q[1]);
        let (sg, cg) = math::sin_cos(q[2]);
        Self { sb, cb, sg, cg }
    }
}

impl Trig {
    #[inline]
    fn of(q: &Vec3) -> Self {
        Trig::of_lanes(&[q.x, q.y, q.z])
    }
}

/// The principal inertia per lane, kg·m².
#[derive(Clone, Copy, Debug)]
pub struct RotorLanes<L: Real> {
    /// Ixx, kg·m².
    pub ixx: L,
    /// Iyy, kg·m².
    pub iyy: L,
    /// Izz, kg·m².
    pub izz: L,
}

impl From<&Inertia> for RotorLanes<f64> {
    fn from(inertia: &Inertia) -> Self {
        RotorLanes { ixx: inertia.ixx, iyy: inertia.iyy, izz: inertia.izz }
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
    min_eigenvalue_quick_bound_lanes(q.y, &RotorLanes::from(inertia))
}

/// [`mass_matrix_min_eigenvalue_quick_bound`] per lane, from β and the rotor.
#[inline(always)]
pub fn min_eigenvalue_quick_bound_lanes<L: Real>(beta: L, rotor: &RotorLanes<L>) -> L {
    rotor.ixx.min(rotor.iyy).min(rotor.izz) * (L::splat(1.0) - math::sin(beta).abs())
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
    min_eigenvalue_bound_lanes(&Trig::of(q), &RotorLanes::from(inertia))
}

/// [`mass_matrix_min_eigenvalue_bound`] per lane, from the trigonometric values of β and γ and the
/// rotor: the entries of H as [`mass_matrix`] forms them, then the invariants and four Newton steps.
#[inline(always)]
pub fn min_eigenvalue_bound_lanes<L: Real>(t: &Trig<L>, rotor: &RotorLanes<L>) -> L {
    let (ixx, iyy, izz) = (rotor.ixx, rotor.iyy, rotor.izz);
    let d = ixx - iyy;
    let i1 = ixx * t.cg * t.cg + iyy * t.sg * t.sg;
    let (h00, h11, h22) = (t.cb * t.cb * i1 + izz * t.sb * t.sb, ixx * t.sg * t.sg + iyy * t.cg * t.cg, izz);
    let (h01, h02, h12) = (d * t.cb * t.sg * t.cg, izz * t.sb, L::splat(0.0));
    let inv1 = h00 + h11 + h22;
    let inv2 = h00 * h11 - h01 * h01 + h00 * h22 - h02 * h02 + h11 * h22 - h12 * h12;
    let cb = t.cb;
    let inv3 = cb * cb * ixx * iyy * izz;
    let (two, three) = (L::splat(2.0), L::splat(3.0));
    let mut lambda = L::splat(0.0);
    for _ in 0..4 {
        let p = inv3 - lambda * (inv2 - lambda * (inv1 - lambda));
        let dp = -inv2 + lambda * (two * inv1 - three * lambda);
        lambda = lambda - p / dp;
    }
    lambda.max(L::splat(0.0))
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
    Vec3::from(velocity_term_lanes(t, &[qd.x, qd.y, qd.z], &RotorLanes::from(inertia)))
}

/// B(q)·v_b + C(q)·v_c per lane, N·m: the products of the closed forms in the module
/// documentation written out term by term (the structural zeros of B and C skipped).
#[inline(always)]
pub fn velocity_term_lanes<L: Real>(t: &Trig<L>, qd: &V3<L>, rotor: &RotorLanes<L>) -> V3<L> {
    let two = L::splat(2.0);
    let d = rotor.ixx - rotor.iyy;
    let izz = rotor.izz;
    let (sg2, cg2) = (t.sg * t.sg, t.cg * t.cg);
    let i1 = rotor.ixx * cg2 + rotor.iyy * sg2;
    let sgcg = t.sg * t.cg;
    let s2g = two * sgcg;
    let c2g = cg2 - sg2;
    let (ad, bd, gd) = (qd[0], qd[1], qd[2]);
    let (ab, ag, bg) = (ad * bd, ad * gd, bd * gd);
    let (aa, bb) = (ad * ad, bd * bd);
    let sbcb = t.sb * t.cb;
    let b_rows = [
        two * (izz - i1) * sbcb * ab - d * s2g * t.cb * t.cb * ag + (izz + d * c2g) * t.cb * bg,
        (d * c2g - izz) * t.cb * ag + d * s2g * bg,
        (izz - d * c2g) * t.cb * ab,
    ];
    let c_rows = [-d * t.sb * sgcg * bb, (i1 - izz) * sbcb * aa, d * t.cb * t.cb * sgcg * aa - d * sgcg * bb];
    [b_rows[0] + c_rows[0], b_rows[1] + c_rows[1], b_rows[2] + c_rows[2]]
}

/// x = H(q)⁻¹·r per lane, by the explicit inverse of the mass matrix's structure.
///
/// H = [[a, b, c], [b, e, 0], [c, 0, f]] with a = cβ²I₁ + Izz·sβ², b = d·cβ·sγcγ, c = Izz·sβ,
/// e = I₂, f = Izz. Eliminating x₁ and x₂ with the last two rows leaves the Schur complement
/// a − b²/e − c²/f = cβ²·(I₁I₂ − d²sγ²cγ²)/I₂ = cβ²·Ixx·Iyy/I₂ (the identity
/// I₁I₂ − d²sγ²cγ² = Ixx·Iyy holds for every γ), so
///
/// ```text
/// x₀ = (r₀ − (b/e)·r₁ − sβ·r₂) · I₂ / (cβ²·Ixx·Iyy),   x₁ = (r₁ − b·x₀)/I₂,   x₂ = r₂/Izz − sβ·x₀
/// ```
///
/// Two divisions and no square roots (the Cholesky factorization takes three of each, in a
/// serial chain), and no cancellation: the complement is formed in closed form. At the Euler
/// singularity cβ = 0 the result is non-finite, which the environment's guard catches. Checked
/// against nalgebra's Cholesky solve in the tests.
#[inline(always)]
pub fn solve_mass_matrix_lanes<L: Real>(t: &Trig<L>, rotor: &RotorLanes<L>, r: &V3<L>) -> V3<L> {
    let i2 = rotor.ixx * t.sg * t.sg + rotor.iyy * t.cg * t.cg;
    let b = (rotor.ixx - rotor.iyy) * t.cb * t.sg * t.cg;
    let inv_i2 = L::splat(1.0) / i2;
    let x0 =
        (-b).mul_add(r[1], (-t.sb * r[2]).mul_add(i2, r[0] * i2)) / (t.cb * t.cb * rotor.ixx * rotor.iyy);
    let x1 = (-b).mul_add(x0, r[1]) * inv_i2;
    let x2 = (-t.sb).mul_add(x0, r[2] / rotor.izz);
    [x0, x1, x2]
}

/// The sines and cosines of a pose per lane: β and γ's ([`Trig`]) and, where the pose's lanes
/// need it (an unbalance in some lane), α's; 0 otherwise.
#[derive(Clone, Copy, Debug)]
pub struct PoseTrig<L: Real = f64> {
    /// sin β, cos β, sin γ, cos γ.
    pub t: Trig<L>,
    /// sin α (0 unless computed `with_alpha`).
    pub sa: L,
    /// cos α (0 unless computed `with_alpha`).
    pub ca: L,
}

/// Above this |δ| (rad), [`PoseTrig::shifted`] evaluates sin and cos of q + δ directly.
pub const SHIFT_LIMIT_RAD: f64 = 0.125;

impl<L: Real> PoseTrig<L> {
    /// The sines and cosines of `q` ([`math::sin_cos`]); α's only `with_alpha`.
    #[inline(always)]
    pub fn of_lanes(q: &V3<L>, with_alpha: bool) -> Self {
        let (sa, ca) = if with_alpha { math::sin_cos(q[0]) } else { (L::splat(0.0), L::splat(0.0)) };
        PoseTrig { t: Trig::of_lanes(q), sa, ca }
    }

    /// The sines and cosines of the pose q + δ from this pose's (those of `q`) by angle addition,
    ///
    /// ```text
    /// sin(x + δ) = sin x + (sin x·(cos δ − 1) + cos x·sin δ)
    /// cos(x + δ) = cos x + (cos x·(cos δ − 1) − sin x·sin δ)
    /// ```
    ///
    /// with sin δ and cos δ − 1 by their Taylor series to δ⁹ and δ¹⁰ (truncation below 3·10⁻¹⁸
    /// for |δ| ≤ [`SHIFT_LIMIT_RAD`]); a lane whose |δ| exceeds the limit (or is NaN) takes
    /// [`math::sin_cos`] of q + δ instead. The RK4 stages move the angles by v·h/2 or v·h, a few
    /// hundredths of a radian at the rate guard, so a stage costs a few multiply-adds per angle
    /// instead of a reduction and two kernels.
    #[inline(always)]
    pub fn shifted(&self, q: &V3<L>, delta: &V3<L>, with_alpha: bool) -> Self {
        let (sb, cb) = shift(self.t.sb, self.t.cb, q[1], delta[1]);
        let (sg, cg) = shift(self.t.sg, self.t.cg, q[2], delta[2]);
        let (sa, ca) = if with_alpha { shift(self.sa, self.ca, q[0], delta[0]) } else { (self.sa, self.ca) };
        PoseTrig { t: Trig { sb, cb, sg, cg }, sa, ca }
    }
}

/// (sin(x + δ), cos(x + δ)) from (sin x, cos x) = (`s`, `c`) ([`PoseTrig::shifted`]).
#[inline(always)]
fn shift<L: Real>(s: L, c: L, x: L, delta: L) -> (L, L) {
    let z = delta * delta;
    let sin_series = z.mul_add(
        z.mul_add(z.mul_add(L::splat(1.0 / 362_880.0), L::splat(-1.0 / 5040.0)), L::splat(1.0 / 120.0)),
        L::splat(-1.0 / 6.0),
    );
    let sin_d = (delta * z).mul_add(sin_series, delta);
    let cos_series = z.mul_add(
        z.mul_add(
            z.mul_add(
                z.mul_add(L::splat(-1.0 / 3_628_800.0), L::splat(1.0 / 40_320.0)),
                L::splat(-1.0 / 720.0),
            ),
            L::splat(1.0 / 24.0),
        ),
        L::splat(-0.5),
    );
    let cos_d_m1 = z * cos_series;
    let sin = s + s.mul_add(cos_d_m1, c * sin_d);
    let cos = c + c.mul_add(cos_d_m1, -(s * sin_d));
    // Comparisons are false for NaN, so a NaN δ takes the direct path (and gives NaN).
    let near = delta.abs().lt(L::splat(SHIFT_LIMIT_RAD));
    if L::all(near) {
        return (sin, cos);
    }
    let (direct_sin, direct_cos) = math::sin_cos(x + delta);
    (L::select(near, sin, direct_sin), L::select(near, cos, direct_cos))
}

/// Forward dynamics with the unbalance torque per lane: q̈ = H⁻¹(τ + τ_g(q) − B·v_b − C·v_c),
/// τ_g = m·g·d·(sα·cβ, cα·sβ, 0). Lanes whose unbalance is 0 add nothing (not even +0.0).
#[inline(always)]
pub fn forward_dynamics_lanes<L: Real>(
    q: &V3<L>,
    qd: &V3<L>,
    tau: &V3<L>,
    rotor: &RotorLanes<L>,
    unbalance_nm: L,
) -> V3<L> {
    let pose = PoseTrig::of_lanes(q, L::any(unbalance_nm.ne(L::splat(0.0))));
    forward_dynamics_at_lanes(&pose, qd, tau, rotor, unbalance_nm)
}

/// [`forward_dynamics_lanes`] at a pose given by its sines and cosines (α's are read only where
/// a lane has an unbalance).
#[inline(always)]
pub fn forward_dynamics_at_lanes<L: Real>(
    pose: &PoseTrig<L>,
    qd: &V3<L>,
    tau: &V3<L>,
    rotor: &RotorLanes<L>,
    unbalance_nm: L,
) -> V3<L> {
    let t = &pose.t;
    let mut tau = *tau;
    let unbalanced = unbalance_nm.ne(L::splat(0.0));
    if L::any(unbalanced) {
        tau[0] = L::select(unbalanced, tau[0] + unbalance_nm * pose.sa * t.cb, tau[0]);
        tau[1] = L::select(unbalanced, tau[1] + unbalance_nm * pose.ca * t.sb, tau[1]);
    }
    let v = velocity_term_lanes(t, qd, rotor);
    solve_mass_matrix_lanes(t, rotor, &[tau[0] - v[0], tau[1] - v[1], tau[2] - v[2]])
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

/// Forward dynamics with the unbalance torque added: q̈ = H⁻¹(τ + τ_g(q) − B·v_b − C·v_c)
/// ([`forward_dynamics_lanes`] with one lane). `unbalance_nm` = 0 adds nothing.
#[inline]
pub fn forward_dynamics_unbalanced(
    q: &Vec3,
    qd: &Vec3,
    tau: &Vec3,
    inertia: &Inertia,
    unbalance_nm: f64,
) -> Vec3 {
    Vec3::from(forward_dynamics_lanes(
        &[q.x, q.y, q.z],
        &[qd.x, qd.y, qd.z],
        &[tau.x, tau.y, tau.z],
        &RotorLanes::from(inertia),
        unbalance_nm,
    ))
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

/// Generalized gravity torque of a centre-of-mass offset along the shaft, N·m.
///
/// With the shaft up at q = 0 and the centre of mass at distance d on the shaft, the potential is
/// U = m·g·d·cα·cβ; `unbalance_nm` is m·g·d. The returned torque is −∂U/∂q.
pub fn unbalance_torque(q: &Vec3, unbalance_nm: f64) -> Vec3 {
    let (sa, ca) = math::sin_cos(q.x);
    let (sb, cb) = math::sin_cos(q.y);
    Vec3::new(unbalance_nm * sa * cb, unbalance_nm * ca * sb, 0.0)
}

/// Potential energy U = m·g·d·cα·cβ of the unbalance, J.
pub fn unbalance_potential(q: &Vec3, unbalance_nm: f64) -> f64 {
    unbalance_nm * math::cos(q.x) * math::cos(q.y)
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
    fn explicit_inverse_agrees_with_nalgebra_cholesky() {
        use crate::lanes::F64x4;
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut worst = 0.0f64;
        for _ in 0..100_000 {
            let (q, qd, inertia) = random_case(&mut rng);
            let h = mass_matrix(&q, &inertia);
            let r = velocity_term(&q, &qd, &inertia) + Vec3::new(0.3, -0.2, 0.1);
            let reference = h.cholesky().expect("H is positive definite for |β| < 1.3").solve(&r);
            let t = Trig::of(&q);
            let ours = Vec3::from(solve_mass_matrix_lanes(&t, &RotorLanes::from(&inertia), &[r.x, r.y, r.z]));
            // Relative to the solution's size: H's condition number grows like 1/cos²β.
            let scale = reference.amax() * (1.0 / q.y.cos().powi(2));
            worst = worst.max((ours - reference).amax() / scale);
        }
        assert!(worst < 1e-14, "explicit inverse off by {worst:e} (relative)");
        // Four lanes give the one-lane results bit for bit.
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        for _ in 0..10_000 {
            let cases: Vec<_> = (0..4).map(|_| random_case(&mut rng)).collect();
            let lanes = |f: &dyn Fn(&(Vec3, Vec3, Inertia)) -> f64| F64x4::from_fn(|k| f(&cases[k]));
            let q = [lanes(&|c| c.0.x), lanes(&|c| c.0.y), lanes(&|c| c.0.z)];
            let qd = [lanes(&|c| c.1.x), lanes(&|c| c.1.y), lanes(&|c| c.1.z)];
            let rotor =
                RotorLanes { ixx: lanes(&|c| c.2.ixx), iyy: lanes(&|c| c.2.iyy), izz: lanes(&|c| c.2.izz) };
            let ub = F64x4([0.0, 0.05, 0.0, 0.02]);
            let tau = [F64x4::splat(0.1), F64x4::splat(-0.4), F64x4::splat(0.7)];
            let out = forward_dynamics_lanes(&q, &qd, &tau, &rotor, ub);
            for (k, (q1, qd1, inertia)) in cases.iter().enumerate() {
                let one = forward_dynamics_unbalanced(q1, qd1, &Vec3::new(0.1, -0.4, 0.7), inertia, ub.0[k]);
                for i in 0..3 {
                    assert_eq!(out[i].0[k].to_bits(), one[i].to_bits(), "lane {k}, axis {i}");
                }
            }
        }
    }

    #[test]
    fn shifted_poses_match_the_direct_sines_and_cosines() {
        // Angle addition against sin/cos of q + δ (δ exact here, so both evaluate the same
        // angle up to q + δ's rounding): within 2.5·10⁻¹⁶ absolute below the limit; beyond it
        // and for NaN the direct path, bit for bit; four lanes as one lane.
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let mut worst = 0.0f64;
        for k in 0..50_000 {
            let q: V3<f64> = std::array::from_fn(|_| rng.random_range(-4.0..4.0));
            let limit = if k % 10 == 0 { 0.5 } else { SHIFT_LIMIT_RAD };
            let mut delta: V3<f64> = std::array::from_fn(|_| rng.random_range(-limit..limit));
            if k % 1000 == 1 {
                delta[1] = f64::NAN;
            }
            let pose = PoseTrig::of_lanes(&q, true).shifted(&q, &delta, true);
            let got = [(pose.sa, pose.ca), (pose.t.sb, pose.t.cb), (pose.t.sg, pose.t.cg)];
            for i in 0..3 {
                let (s, c) = math::sin_cos(q[i] + delta[i]);
                if delta[i].abs() < SHIFT_LIMIT_RAD {
                    // sin(q + δ) moves by at most |q|·2⁻⁵³ with the rounding of q + δ.
                    let slack = q[i].abs().max(1.0) * f64::EPSILON / 2.0;
                    let err = (got[i].0 - s).abs().max((got[i].1 - c).abs()) - slack;
                    worst = worst.max(err);
                } else {
                    assert_eq!((got[i].0.to_bits(), got[i].1.to_bits()), (s.to_bits(), c.to_bits()));
                }
            }
            let lanes = |v: &V3<f64>| v.map(|x| crate::lanes::F64x4([x, 0.1, -0.2, 0.3]));
            let four = PoseTrig::of_lanes(&lanes(&q), true).shifted(&lanes(&q), &lanes(&delta), true);
            let lane0 =
                [four.sa.0[0], four.ca.0[0], four.t.sb.0[0], four.t.cb.0[0], four.t.sg.0[0], four.t.cg.0[0]];
            let one = [pose.sa, pose.ca, pose.t.sb, pose.t.cb, pose.t.sg, pose.t.cg];
            assert_eq!(lane0.map(f64::to_bits), one.map(f64::to_bits));
        }
        assert!(worst < 2.5e-16, "angle addition off by {worst:e}");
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
