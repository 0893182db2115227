//! The true plant: rotor dynamics plus friction, actuator, unbalance and disturbance torques,
//! integrated by classic RK4 with a zero-order hold and stiffness-bounded automatic substeps.

use crate::dynamics::{
    forward_dynamics_at_lanes, min_eigenvalue_bound_lanes, min_eigenvalue_quick_bound_lanes, PoseTrig,
    RotorLanes, Trig,
};
use crate::lanes::{math, Real, V3};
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

/// The plant state per lane: q (rad), q̇ (rad/s) and the delivered actuator torque (N·m).
#[derive(Clone, Copy, Debug)]
pub struct PlantLanes<L: Real> {
    /// Euler angles q = (α, β, γ), rad.
    pub q: V3<L>,
    /// Euler-angle rates q̇, rad/s.
    pub qd: V3<L>,
    /// Torque delivered by the actuator, N·m.
    pub actuator_torque: V3<L>,
}

impl From<&PlantState> for PlantLanes<f64> {
    fn from(s: &PlantState) -> Self {
        PlantLanes { q: s.q.into(), qd: s.qd.into(), actuator_torque: s.actuator_torque.into() }
    }
}

/// The plant parameters per lane (the fields of [`PlantParams`] the integration reads).
#[derive(Clone, Copy, Debug)]
pub struct ParamLanes<L: Real> {
    /// Principal inertia, kg·m².
    pub rotor: RotorLanes<L>,
    /// Viscous friction b, N·m·s/rad.
    pub viscous: V3<L>,
    /// Coulomb friction τc, N·m.
    pub coulomb: V3<L>,
    /// 1/v_s, the reciprocal of the Coulomb term's smoothing velocity, s/rad (a multiplication
    /// in every RK4 stage instead of a division).
    pub inv_coulomb_velocity: L,
    /// Torque gain g of the actuator.
    pub torque_gain: V3<L>,
    /// Actuator lag T, s (0 = none).
    pub lag: L,
    /// Unbalance m·g·d, N·m.
    pub unbalance: L,
}

impl<L: Real> ParamLanes<L> {
    /// The parameters `p` in every lane.
    pub fn splat(p: &PlantParams) -> Self {
        let v3 = |v: [f64; 3]| v.map(L::splat);
        ParamLanes {
            rotor: RotorLanes {
                ixx: L::splat(p.inertia.ixx),
                iyy: L::splat(p.inertia.iyy),
                izz: L::splat(p.inertia.izz),
            },
            viscous: v3(p.viscous_nms_per_rad),
            coulomb: v3(p.coulomb_nm),
            inv_coulomb_velocity: L::splat(1.0 / p.coulomb_velocity_rad_s),
            torque_gain: v3(p.torque_gain),
            lag: L::splat(p.actuator_lag_s),
            unbalance: L::splat(p.unbalance_nm),
        }
    }

    /// Sets lane `j` to the parameters `p`.
    pub fn set_lane(&mut self, j: usize, p: &PlantParams) {
        for i in 0..3 {
            self.viscous[i].set_lane(j, p.viscous_nms_per_rad[i]);
            self.coulomb[i].set_lane(j, p.coulomb_nm[i]);
            self.torque_gain[i].set_lane(j, p.torque_gain[i]);
        }
        self.rotor.ixx.set_lane(j, p.inertia.ixx);
        self.rotor.iyy.set_lane(j, p.inertia.iyy);
        self.rotor.izz.set_lane(j, p.inertia.izz);
        self.inv_coulomb_velocity.set_lane(j, 1.0 / p.coulomb_velocity_rad_s);
        self.lag.set_lane(j, p.actuator_lag_s);
        self.unbalance.set_lane(j, p.unbalance_nm);
    }
}

impl From<&PlantParams> for ParamLanes<f64> {
    fn from(p: &PlantParams) -> Self {
        ParamLanes::splat(p)
    }
}

/// Friction torque b·q̇ + τc·tanh(q̇/v_s) per axis and lane, N·m (opposes motion;
/// [`math::tanh`]).
#[inline(always)]
pub fn friction_lanes<L: Real>(qd: &V3<L>, p: &ParamLanes<L>) -> V3<L> {
    crate::each_axis!(
        |i| p.viscous[i].mul_add(qd[i], p.coulomb[i] * math::tanh(qd[i] * p.inv_coulomb_velocity))
    )
}

/// q̈ of the true plant per lane: H⁻¹(τ_a + τ_d + τ_g(q) − τ_f(q̇) − B·v_b − C·v_c).
#[inline(always)]
pub fn acceleration_lanes<L: Real>(
    q: &V3<L>,
    qd: &V3<L>,
    actuator_torque: &V3<L>,
    disturbance: &V3<L>,
    p: &ParamLanes<L>,
) -> V3<L> {
    let pose = PoseTrig::of_lanes(q, L::any(p.unbalance.ne(L::splat(0.0))));
    acceleration_at_lanes(&pose, qd, actuator_torque, disturbance, p)
}

/// [`acceleration_lanes`] at a pose given by its sines and cosines.
#[inline(always)]
fn acceleration_at_lanes<L: Real>(
    pose: &PoseTrig<L>,
    qd: &V3<L>,
    actuator_torque: &V3<L>,
    disturbance: &V3<L>,
    p: &ParamLanes<L>,
) -> V3<L> {
    let f = friction_lanes(qd, p);
    let tau = crate::each_axis!(|i| actuator_torque[i] + disturbance[i] - f[i]);
    forward_dynamics_at_lanes(pose, qd, &tau, &p.rotor, p.unbalance)
}

/// Friction torque b·q̇ + τc·tanh(q̇/v_s), per axis, N·m (opposes motion).
#[inline]
pub fn friction_torque(qd: &Vec3, params: &PlantParams) -> Vec3 {
    Vec3::from(friction_lanes(&(*qd).into(), &ParamLanes::from(params)))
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
    Vec3::from(acceleration_lanes(
        &(*q).into(),
        &(*qd).into(),
        &(*actuator_torque).into(),
        &(*disturbance).into(),
        &ParamLanes::from(params),
    ))
}

/// Largest h·k_f/λ_min(H) a substep may take (dimensionless): the friction mode's RK4 step size.
///
/// Near q̇ = 0 the smooth Coulomb term acts as a damper of slope k_f = max_i(b_i + τc_i/v_s)
/// (N·m·s/rad) on an inertia as small as λ_min(H), which shrinks like cos²β: the mode decays at
/// rate k_f/λ_min, up to ≈ 2·10⁴ /s at the stress corner near the workspace bound. Explicit RK4 is
/// stable for h·rate below ≈ 2.79, and its amplification 1 + z + z²/2 + z³/6 + z⁴/24 is positive
/// (monotone decay, no overshoot) for every real z in that range. 1.5 leaves room for the two
/// approximations of [`substeps_for`]: λ_min is taken at the period's start (within a period β moves
/// by at most 0.05 rad at the rate guard, which can raise the rate by 31 % at β = 68°) and the bound
/// is below the true λ_min (which only adds substeps). The stiff mode is a fast transient, so its
/// first-order-looking amplification error (0.47 against e^{−1.5} = 0.22 per substep) barely moves
/// the path: it agrees with a 200-substep reference to ≤ 3e-8 rad (docs/physics.md).
pub const FRICTION_STEP_RATIO: f64 = 1.5;

/// Largest h/T of a substep through the actuator lag T (dimensionless).
///
/// The lagged torque is exact at every RK4 stage (it is a known exponential), so RK4 integrates its
/// effect as Simpson's rule integrates e^{−t/T}: the impulse of the transient is off by ≈ (h/T)⁴/2880
/// relative, 0.56 % of the transient at h/T = 2 (0.2 % of the first period's impulse at T = 0.5 ms),
/// and a torque step's rate response agrees with a 200-substep reference to 1e-4 (docs/physics.md).
/// The presets' lags (≥ 0.5 ms at dt = 1 ms) never need an extra substep.
pub const LAG_STEP_RATIO: f64 = 2.0;

/// Upper bound on the automatic substep count (the configured count may be larger). Reached only
/// next to the Euler singularity |β| → π/2, far outside every workspace.
pub const MAX_AUTO_SUBSTEPS: u32 = 1000;

/// Substeps for one control period `dt_s` from state `q`: at least `min_substeps`, and enough that
/// each substep h keeps h·k_f/λ̲ ≤ [`FRICTION_STEP_RATIO`] and h/T ≤ [`LAG_STEP_RATIO`]
/// ([`substep_demand_lanes`] with one lane, rounded up by [`substep_count`]).
#[inline]
pub fn substeps_for(q: &Vec3, params: &PlantParams, dt_s: f64, min_substeps: u32) -> u32 {
    substep_count(substep_demand_lanes(&[q.x, q.y, q.z], &ParamLanes::from(params), dt_s), min_substeps)
}

/// The substep demand per lane before rounding: max(1, h-bound of the friction, h-bound of the
/// lag), the number of substeps of h = `dt_s`/n that would meet both ratios exactly:
///
/// n_f = dt·k_f / (1.5·λ̲),  k_f = max(0, maxᵢ(bᵢ + τcᵢ/v_s)),  n_T = dt / (2·T)  (T > 0).
///
/// λ̲ = max(quick, Newton) of the two lower bounds of λ_min(H(q)) at the period's start
/// ([`crate::dynamics::mass_matrix_min_eigenvalue_quick_bound`],
/// [`crate::dynamics::mass_matrix_min_eigenvalue_bound`]; β moves by at
/// most |β̇|·dt ≤ 0.05 rad within a period at the rate guard). The Newton bound is evaluated only
/// when the quick bound asks for more than one substep in some lane (never in the default
/// scenario), which keeps the common case at one sine and a few flops per lane; the demand is the
/// same as if both bounds were always evaluated.
#[inline(always)]
pub fn substep_demand_lanes<L: Real>(q: &V3<L>, p: &ParamLanes<L>, dt_s: f64) -> L {
    let (zero, one) = (L::splat(0.0), L::splat(1.0));
    let mut slope = zero;
    for i in 0..3 {
        slope = slope.max(p.coulomb[i].mul_add(p.inv_coulomb_velocity, p.viscous[i]));
    }
    let has_friction = slope.gt(zero);
    let per_inertia = L::splat(dt_s) * slope / L::splat(FRICTION_STEP_RATIO);
    let quick = min_eigenvalue_quick_bound_lanes(q[1], &p.rotor);
    let mut friction = per_inertia / quick;
    let loose = L::and(has_friction, friction.gt(one));
    if L::any(loose) {
        let tight = min_eigenvalue_bound_lanes(&Trig::of_lanes(q), &p.rotor);
        friction = L::select(loose, per_inertia / quick.max(tight), friction);
    }
    let mut needed = L::select(has_friction, one.max(friction), one);
    let lagged = p.lag.gt(zero);
    let lag = L::select(lagged, p.lag, one);
    needed = L::select(lagged, needed.max(L::splat(dt_s) / (L::splat(LAG_STEP_RATIO) * lag)), needed);
    needed
}

/// The substep count of a demand ([`substep_demand_lanes`]): ⌈demand⌉, at least `min_substeps`,
/// at most [`MAX_AUTO_SUBSTEPS`] automatic ones (a demand of +∞ or NaN, at the singularity, maps to
/// the cap).
#[inline]
pub fn substep_count(demand: f64, min_substeps: u32) -> u32 {
    let auto = if demand.is_finite() { demand.ceil().min(f64::from(MAX_AUTO_SUBSTEPS)) } else { 1e9 };
    min_substeps.max((auto as u32).min(MAX_AUTO_SUBSTEPS))
}

/// Advances the plant by one control period `dt_s`; returns the number of RK4 substeps taken.
///
/// The saturated command `tau_sat` and the disturbance are held constant over the period (zero-order
/// hold). The period is split into n = [`substeps_for`] equal substeps of length h (at least
/// `min_substeps`), integrated by [`advance_lanes`] (the batch's kernel, with one lane).
pub fn advance(
    state: &mut PlantState,
    tau_sat: &Vec3,
    disturbance: &Vec3,
    params: &PlantParams,
    dt_s: f64,
    min_substeps: u32,
) -> u32 {
    let n = substeps_for(&state.q, params, dt_s, min_substeps);
    advance_substeps(state, tau_sat, disturbance, params, dt_s, n);
    n
}

/// [`advance`] with the substep count `n` given (as [`substeps_for`] returns it).
#[inline]
pub fn advance_substeps(
    state: &mut PlantState,
    tau_sat: &Vec3,
    disturbance: &Vec3,
    params: &PlantParams,
    dt_s: f64,
    n: u32,
) {
    let mut lanes = PlantLanes::from(&*state);
    advance_lanes(
        &mut lanes,
        &(*tau_sat).into(),
        &(*disturbance).into(),
        &ParamLanes::from(params),
        dt_s,
        f64::from(n),
    );
    state.q = lanes.q.into();
    state.qd = lanes.qd.into();
    state.actuator_torque = lanes.actuator_torque.into();
}

/// Advances each lane's plant by one control period `dt_s` in `substeps` (per lane, a whole
/// number ≥ 0; 0 leaves the lane unchanged) RK4 substeps of h = `dt_s`/n.
///
/// The actuator output follows the target g·τ_sat through the first-order lag
/// T·τ̇_a = g·τ_sat − τ_a, whose exact solution over a substep,
///
/// ```text
/// τ_a(t₀ + θ) = g·τ_sat + (τ_a(t₀) − g·τ_sat)·e^{−θ/T},   θ ∈ [0, h],
/// ```
///
/// is evaluated at the RK4 stage times θ = 0, h/2, h (no lag: τ_a = g·τ_sat over the whole period).
/// Lanes with fewer substeps than the largest count of the group are masked out of the later
/// substeps, so each lane computes exactly what it computes alone.
#[inline(always)]
pub fn advance_lanes<L: Real>(
    state: &mut PlantLanes<L>,
    tau_sat: &V3<L>,
    disturbance: &V3<L>,
    p: &ParamLanes<L>,
    dt_s: f64,
    substeps: L,
) {
    let (zero, one) = (L::splat(0.0), L::splat(1.0));
    let h = L::splat(dt_s) / substeps.max(one);
    let target: V3<L> = crate::each_axis!(|i| p.torque_gain[i] * tau_sat[i]);
    let lagged = p.lag.gt(zero);
    // Unlagged lanes take e^0 (instead of e^{−h/0}) and discard it.
    let lag = L::select(lagged, p.lag, one);
    let keep_half = L::select(lagged, math::exp(-(L::splat(0.5) * h) / lag), zero);
    let keep_full = L::select(lagged, math::exp(-h / lag), zero);
    let n_max = substeps.reduce_max();
    let mut k = 0.0;
    while k < n_max {
        let active = L::splat(k).lt(substeps);
        let start: V3<L> = crate::each_axis!(|i| L::select(lagged, state.actuator_torque[i], target[i]));
        let stage =
            |keep: L| -> V3<L> { crate::each_axis!(|i| (start[i] - target[i]).mul_add(keep, target[i])) };
        let stages = [start, stage(keep_half), stage(keep_full)];
        let (q, qd) = rk4_step_lanes(&state.q, &state.qd, &stages, disturbance, p, h);
        for i in 0..3 {
            state.q[i] = L::select(active, q[i], state.q[i]);
            state.qd[i] = L::select(active, qd[i], state.qd[i]);
            state.actuator_torque[i] = L::select(active, stages[2][i], state.actuator_torque[i]);
        }
        k += 1.0;
    }
}

/// One classic fourth-order Runge–Kutta step of (q, q̇) over h per lane, with the actuator torque
/// given at the stage times: `tau = [τ_a(0), τ_a(h/2), τ_a(h)]`. Returns (q, q̇) at the end.
///
/// ```text
/// k₁ = f(q₀, v₀),  k₂ = f(q₀ + v₀h/2, v₀ + k₁h/2),  k₃ = f(q₀ + v₂h/2, v₀ + k₂h/2),
/// k₄ = f(q₀ + v₃h, v₀ + k₃h),  q = q₀ + (v₀ + 2v₂ + 2v₃ + v₄)h/6,  v = v₀ + (k₁ + 2k₂ + 2k₃ + k₄)h/6
/// ```
#[inline(always)]
pub fn rk4_step_lanes<L: Real>(
    q0: &V3<L>,
    v0: &V3<L>,
    tau: &[V3<L>; 3],
    disturbance: &V3<L>,
    p: &ParamLanes<L>,
    h: L,
) -> (V3<L>, V3<L>) {
    let half = L::splat(0.5) * h;
    let axpy = |x: &V3<L>, y: &V3<L>, s: L| -> V3<L> { crate::each_axis!(|i| y[i].mul_add(s, x[i])) };
    let scaled = |y: &V3<L>, s: L| -> V3<L> { crate::each_axis!(|i| y[i] * s) };
    // The stages' poses q₀ + v·s from q₀'s sines and cosines by angle addition.
    let with_alpha = L::any(p.unbalance.ne(L::splat(0.0)));
    let pose0 = PoseTrig::of_lanes(q0, with_alpha);
    let a1 = acceleration_at_lanes(&pose0, v0, &tau[0], disturbance, p);
    let v2 = axpy(v0, &a1, half);
    let pose2 = pose0.shifted(q0, &scaled(v0, half), with_alpha);
    let a2 = acceleration_at_lanes(&pose2, &v2, &tau[1], disturbance, p);
    let v3 = axpy(v0, &a2, half);
    let pose3 = pose0.shifted(q0, &scaled(&v2, half), with_alpha);
    let a3 = acceleration_at_lanes(&pose3, &v3, &tau[1], disturbance, p);
    let v4 = axpy(v0, &a3, h);
    let pose4 = pose0.shifted(q0, &scaled(&v3, h), with_alpha);
    let a4 = acceleration_at_lanes(&pose4, &v4, &tau[2], disturbance, p);
    let sixth = h / L::splat(6.0);
    let two = L::splat(2.0);
    let q = crate::each_axis!(|i| ((v2[i] + v3[i]).mul_add(two, v0[i]) + v4[i]).mul_add(sixth, q0[i]));
    let v = crate::each_axis!(|i| ((a2[i] + a3[i]).mul_add(two, a1[i]) + a4[i]).mul_add(sixth, v0[i]));
    (q, v)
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
