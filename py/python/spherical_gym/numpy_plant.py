"""The spherical actuator's plant in batched NumPy: the reference a Python user would write.

The same model as env-core's true plant (``env_core::plant``, docs/physics.md): the rotor's
mass matrix H(q) = EᵀJE, the exact Coriolis/centrifugal split B(q)·v_b + C(q)·v_c for a general
diagonal inertia, viscous plus smooth Coulomb friction b·q̇ + τc·tanh(q̇/v_s), the actuator's
torque-gain error and first-order current-loop lag, saturation at ±τ_max and the unbalance
torque, integrated by classic RK4 with a zero-order hold on the command and physics v2's
stiffness-bounded substeps (at least ``substeps`` RK4 steps per control period, more where the
friction mode is stiff; the lagged actuator torque exact at every RK4 stage). Parameters may be
shared (3,) or per plant (N, 3).

Two implementations of the same plant, both vectorized over N plants:

- :class:`NumpyPlant`, the general one: it builds H, B and C as (N, 3, 3) arrays and evaluates
  q̈ with ``np.einsum`` and ``np.linalg.solve`` (the model as written in docs/physics.md);
- :class:`ClosedFormPlant`, the code a careful NumPy user would write for speed: the state as
  (3, N) rows, the explicit inverse of H by its Schur complement (the formula env-core's kernel
  uses, ``dynamics::solve_mass_matrix_lanes``), B·v_b + C·v_c written out term by term, the sines,
  cosines and tanh computed once per evaluation on whole (2, N)/(3, N) blocks, and the substep
  count from the closed-form invariants of H.

They exist to measure what the Rust kernel buys (``spherical_gym.bench``: the closed-form one is
the yardstick of the targets) and as executable, readable statements of the model;
:func:`check_against_rust` verifies either against ``spherical_gym.plant.simulate``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "NOMINAL_PARAMS",
    "PLANT_VARIANTS",
    "ClosedFormPlant",
    "NumpyPlant",
    "PlantArrays",
    "acceleration",
    "centrifugal_matrix",
    "check_against_rust",
    "compare_variants",
    "coriolis_matrix",
    "mass_matrix",
    "min_eigenvalue_bound",
    "quick_min_eigenvalue_bound",
    "substeps_for",
]

#: The design's nominal actuator (``PlantParams::NOMINAL``), in the layout of ``PlantParams`` JSON.
NOMINAL_PARAMS: dict[str, Any] = {
    "inertia": {"ixx": 4.0e-3, "iyy": 4.0e-3, "izz": 2.5e-3},
    "viscous_nms_per_rad": [2e-3, 2e-3, 2e-3],
    "coulomb_nm": [0.02, 0.02, 0.02],
    "coulomb_velocity_rad_s": 0.02,
    "torque_gain": [1.0, 1.0, 1.0],
    "actuator_lag_s": 0.0,
    "torque_limit_nm": [1.5, 1.5, 1.5],
    "unbalance_nm": 0.0,
}


def _col(x: npt.ArrayLike) -> np.ndarray:
    """A per-axis parameter as (3,) or (N, 3) float64."""
    return np.asarray(x, dtype=np.float64)


def _scalar(x: npt.ArrayLike) -> np.ndarray:
    """A scalar parameter as () or (N, 1) float64 (broadcasts against (N, 3))."""
    a = np.asarray(x, dtype=np.float64)
    return a if a.ndim == 0 else a.reshape(-1, 1)


@dataclass
class PlantArrays:
    """Plant parameters as arrays: per-axis ones (3,) or (N, 3), scalar ones () or (N, 1)."""

    inertia: np.ndarray  # (Ixx, Iyy, Izz), kg·m²
    viscous: np.ndarray  # b, N·m·s/rad
    coulomb: np.ndarray  # τc, N·m
    coulomb_velocity: np.ndarray  # v_s, rad/s
    torque_gain: np.ndarray  # g
    actuator_lag: np.ndarray  # T, s (0 = none)
    torque_limit: np.ndarray  # τ_max, N·m
    unbalance: np.ndarray  # m·g·d, N·m
    has_unbalance: bool = field(init=False)
    has_lag: bool = field(init=False)

    def __post_init__(self) -> None:
        self.has_unbalance = bool(np.any(self.unbalance != 0.0))
        self.has_lag = bool(np.any(self.actuator_lag > 0.0))

    @classmethod
    def from_params(
        cls,
        params: Mapping[str, Any] | None = None,
        *,
        friction: bool = True,
        unbalance: bool = True,
        actuator: bool = True,
    ) -> PlantArrays:
        """From a ``PlantParams`` dict (e.g. ``info["true_params"]["plant"]``; default nominal).

        Every leaf may also be a per-plant array (N, 3) / (N,). ``friction``, ``unbalance`` and
        ``actuator`` switch those parts off as ``spherical_gym.plant.simulate`` does.
        """
        p = NOMINAL_PARAMS if params is None else params
        inertia = p["inertia"]
        if isinstance(inertia, Mapping):
            j = np.stack([_col(inertia["ixx"]), _col(inertia["iyy"]), _col(inertia["izz"])], axis=-1)
        else:
            j = _col(inertia)
        viscous, coulomb = _col(p["viscous_nms_per_rad"]), _col(p["coulomb_nm"])
        gain, lag = _col(p["torque_gain"]), _scalar(p["actuator_lag_s"])
        ub = _scalar(p["unbalance_nm"])
        if not friction:
            viscous, coulomb = np.zeros_like(viscous), np.zeros_like(coulomb)
        if not unbalance:
            ub = np.zeros_like(ub)
        if not actuator:
            gain, lag = np.ones_like(gain), np.zeros_like(lag)
        return cls(
            inertia=j,
            viscous=viscous,
            coulomb=coulomb,
            coulomb_velocity=_scalar(p["coulomb_velocity_rad_s"]),
            torque_gain=gain,
            actuator_lag=lag,
            torque_limit=_col(p["torque_limit_nm"]),
            unbalance=ub,
        )


Trig = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _trig(q: np.ndarray) -> Trig:
    """(sin β, cos β, sin γ, cos γ), each (N,): computed once per evaluation and shared."""
    return np.sin(q[:, 1]), np.cos(q[:, 1]), np.sin(q[:, 2]), np.cos(q[:, 2])


def _inertia_columns(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    j = np.asarray(inertia, dtype=np.float64)
    return j[..., 0], j[..., 1], j[..., 2]


def mass_matrix(q: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """H(q) = EᵀJE for q (N, 3) and inertia (3,) or (N, 3): (N, 3, 3)."""
    return _mass_matrix(_trig(q), q.shape[0], inertia)


def _mass_matrix(trig: Trig, n: int, inertia: np.ndarray) -> np.ndarray:
    sb, cb, sg, cg = trig
    ixx, iyy, izz = _inertia_columns(inertia)
    d = ixx - iyy
    i1 = ixx * cg * cg + iyy * sg * sg
    i2 = ixx * sg * sg + iyy * cg * cg
    h = np.zeros((n, 3, 3))
    h[:, 0, 0] = cb * cb * i1 + izz * sb * sb
    h[:, 0, 1] = h[:, 1, 0] = d * cb * sg * cg
    h[:, 0, 2] = h[:, 2, 0] = izz * sb
    h[:, 1, 1] = i2
    h[:, 2, 2] = izz
    return h


def min_eigenvalue_bound(q: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """A lower bound of λ_min(H(q)) per plant, (N,) kg·m² (env-core's
    ``mass_matrix_min_eigenvalue_bound``): four Newton steps from 0 on the characteristic
    polynomial I₃ − I₂λ + I₁λ² − λ³, with I₃ = det H = cos²β·Ixx·Iyy·Izz."""
    h = mass_matrix(q, inertia)
    ixx, iyy, izz = _inertia_columns(inertia)
    i1 = h[:, 0, 0] + h[:, 1, 1] + h[:, 2, 2]
    i2 = (
        h[:, 0, 0] * h[:, 1, 1]
        - h[:, 0, 1] * h[:, 0, 1]
        + h[:, 0, 0] * h[:, 2, 2]
        - h[:, 0, 2] * h[:, 0, 2]
        + h[:, 1, 1] * h[:, 2, 2]
        - h[:, 1, 2] * h[:, 1, 2]
    )
    cb = np.cos(q[:, 1])
    i3 = cb * cb * ixx * iyy * izz
    lam = np.zeros(q.shape[0])
    for _ in range(4):
        p = i3 - lam * (i2 - lam * (i1 - lam))
        dp = -i2 + lam * (2.0 * i1 - 3.0 * lam)
        lam = lam - p / dp
    return np.maximum(lam, 0.0)


def quick_min_eigenvalue_bound(q: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """min(Ixx, Iyy, Izz)·(1 − |sin β|) ≤ λ_min(H(q)), (N,) kg·m² (env-core's
    ``mass_matrix_min_eigenvalue_quick_bound``)."""
    return np.min(np.broadcast_to(inertia, q.shape), axis=1) * (1.0 - np.abs(np.sin(q[:, 1])))


#: h·k_f/λ_min(H) and h/T limits of a substep and the cap on automatic substeps (env-core's
#: ``FRICTION_STEP_RATIO``, ``LAG_STEP_RATIO``, ``MAX_AUTO_SUBSTEPS``; docs/physics.md).
FRICTION_STEP_RATIO = 1.5
LAG_STEP_RATIO = 2.0
MAX_AUTO_SUBSTEPS = 1000


def substeps_for(q: np.ndarray, p: PlantArrays, dt: float, min_substeps: int = 1) -> np.ndarray:
    """RK4 substeps per plant for one control period from state q (N, 3): (N,) int.

    n = max(min_substeps, ⌈dt·k_f / (1.5·λ̲_min(H))⌉, ⌈dt / (2·T)⌉), capped at 1000, with the
    friction slope k_f = maxᵢ(bᵢ + τcᵢ/v_s), λ̲_min the larger of the two lower bounds and the
    actuator lag T (docs/physics.md).
    """
    n = q.shape[0]
    slope = np.broadcast_to(p.viscous + p.coulomb / p.coulomb_velocity, (n, 3)).max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.maximum(min_eigenvalue_bound(q, p.inertia), quick_min_eigenvalue_bound(q, p.inertia))
        need = np.where(slope > 0.0, dt * slope / (FRICTION_STEP_RATIO * lam), 1.0)
        lag = np.broadcast_to(p.actuator_lag, (n, 1))[:, 0]
        need = np.maximum(
            need, np.where(lag > 0.0, dt / (LAG_STEP_RATIO * np.where(lag > 0.0, lag, 1.0)), 1.0)
        )
    auto = np.where(np.isfinite(need), np.minimum(np.ceil(need), MAX_AUTO_SUBSTEPS), MAX_AUTO_SUBSTEPS)
    return np.maximum(int(min_substeps), np.maximum(auto, 1.0)).astype(np.int64)


def coriolis_matrix(q: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """B(q), the coefficients of v_b = [α̇β̇, α̇γ̇, β̇γ̇]: (N, 3, 3)."""
    return _coriolis_matrix(_trig(q), q.shape[0], inertia)


def _coriolis_matrix(trig: Trig, n: int, inertia: np.ndarray) -> np.ndarray:
    sb, cb, sg, cg = trig
    ixx, iyy, izz = _inertia_columns(inertia)
    d = ixx - iyy
    i1 = ixx * cg * cg + iyy * sg * sg
    s2g, c2g = 2.0 * sg * cg, cg * cg - sg * sg
    b = np.zeros((n, 3, 3))
    b[:, 0, 0] = 2.0 * (izz - i1) * sb * cb
    b[:, 0, 1] = -d * s2g * cb * cb
    b[:, 0, 2] = (izz + d * c2g) * cb
    b[:, 1, 1] = (d * c2g - izz) * cb
    b[:, 1, 2] = d * s2g
    b[:, 2, 0] = (izz - d * c2g) * cb
    return b


def centrifugal_matrix(q: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """C(q), the coefficients of v_c = [α̇², β̇², γ̇²]: (N, 3, 3)."""
    return _centrifugal_matrix(_trig(q), q.shape[0], inertia)


def _centrifugal_matrix(trig: Trig, n: int, inertia: np.ndarray) -> np.ndarray:
    sb, cb, sg, cg = trig
    ixx, iyy, izz = _inertia_columns(inertia)
    d = ixx - iyy
    i1 = ixx * cg * cg + iyy * sg * sg
    sgcg = sg * cg
    c = np.zeros((n, 3, 3))
    c[:, 0, 1] = -d * sb * sgcg
    c[:, 1, 0] = (i1 - izz) * sb * cb
    c[:, 2, 0] = d * cb * cb * sgcg
    c[:, 2, 1] = -d * sgcg
    return c


def acceleration(
    q: np.ndarray, qd: np.ndarray, tau_actuator: np.ndarray, disturbance: np.ndarray, p: PlantArrays
) -> np.ndarray:
    """q̈ = H⁻¹(τ_a + τ_d + τ_g(q) − τ_f(q̇) − B·v_b − C·v_c), (N, 3)."""
    n = q.shape[0]
    trig = _trig(q)
    friction = p.viscous * qd + p.coulomb * np.tanh(qd / p.coulomb_velocity)
    tau = tau_actuator + disturbance - friction
    if p.has_unbalance:
        sa, ca = np.sin(q[:, 0]), np.cos(q[:, 0])
        sb, cb = trig[0], trig[1]
        ub = p.unbalance.reshape(-1)
        tau = tau + np.stack([ub * sa * cb, ub * ca * sb, np.zeros_like(sa)], axis=-1)
    vb = np.stack([qd[:, 0] * qd[:, 1], qd[:, 0] * qd[:, 2], qd[:, 1] * qd[:, 2]], axis=-1)
    vc = qd * qd
    rhs = (
        tau
        - np.einsum("nij,nj->ni", _coriolis_matrix(trig, n, p.inertia), vb)
        - np.einsum("nij,nj->ni", _centrifugal_matrix(trig, n, p.inertia), vc)
    )
    return np.linalg.solve(_mass_matrix(trig, n, p.inertia), rhs[..., None])[..., 0]


class NumpyPlant:
    """N plants stepped together in NumPy (the state is float64 (N, 3) arrays).

    Args:
        n: number of plants.
        params: a ``PlantParams`` dict (default nominal), leaves optionally per plant.
        dt: control period, s; ``substeps``: RK4 steps per period.
        friction, saturation, unbalance, actuator: as ``spherical_gym.plant.simulate``.
    """

    def __init__(
        self,
        n: int,
        params: Mapping[str, Any] | None = None,
        dt: float = 1e-3,
        substeps: int = 1,
        *,
        friction: bool = True,
        saturation: bool = True,
        unbalance: bool = True,
        actuator: bool = True,
    ) -> None:
        self.n = int(n)
        self.params = PlantArrays.from_params(
            params, friction=friction, unbalance=unbalance, actuator=actuator
        )
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.saturation = bool(saturation)
        self.q = np.zeros((self.n, 3))
        self.qd = np.zeros((self.n, 3))
        self.actuator_torque = np.zeros((self.n, 3))
        self._zeros = np.zeros((self.n, 3))

    def reset(self, q: npt.ArrayLike | None = None, qd: npt.ArrayLike | None = None) -> None:
        """Sets the state (broadcast to (N, 3); default at rest at 0) and zeroes the actuator torque."""
        self.q = np.broadcast_to(np.asarray(0.0 if q is None else q, dtype=np.float64), (self.n, 3)).copy()
        self.qd = np.broadcast_to(np.asarray(0.0 if qd is None else qd, dtype=np.float64), (self.n, 3)).copy()
        self.actuator_torque = np.zeros((self.n, 3))

    def step(self, tau_cmd: np.ndarray, disturbance: np.ndarray | None = None) -> None:
        """Advances every plant by one control period under commanded torques (N, 3), N·m.

        Plant i takes n_i = :func:`substeps_for` RK4 substeps of h_i = dt/n_i; plants that need
        fewer than the most are held once they are done (``np.where``), so each follows exactly its
        own substep sequence.
        """
        p = self.params
        counts = substeps_for(self.q, p, self.dt, self.substeps)
        h = (self.dt / counts)[:, None]
        tau_sat = np.clip(tau_cmd, -p.torque_limit, p.torque_limit) if self.saturation else tau_cmd
        target = p.torque_gain * tau_sat
        lag = np.broadcast_to(p.actuator_lag, (self.n, 1))
        lagged = lag > 0.0
        safe_lag = np.where(lagged, lag, 1.0)
        keep_half = np.where(lagged, np.exp(-0.5 * h / safe_lag), 0.0)
        keep_full = np.where(lagged, np.exp(-h / safe_lag), 0.0)
        dist = self._zeros if disturbance is None else disturbance
        q, v, tau_a = self.q, self.qd, self.actuator_torque
        for k in range(int(counts.max())):
            active = (k < counts)[:, None]
            start = np.where(lagged, tau_a, target)
            tau_half = target + (start - target) * keep_half
            tau_end = target + (start - target) * keep_full
            a1 = acceleration(q, v, start, dist, p)
            q2, v2 = q + v * (0.5 * h), v + a1 * (0.5 * h)
            a2 = acceleration(q2, v2, tau_half, dist, p)
            q3, v3 = q + v2 * (0.5 * h), v + a2 * (0.5 * h)
            a3 = acceleration(q3, v3, tau_half, dist, p)
            q4, v4 = q + v3 * h, v + a3 * h
            a4 = acceleration(q4, v4, tau_end, dist, p)
            q = np.where(active, q + (v + (v2 + v3) * 2.0 + v4) * (h / 6.0), q)
            v = np.where(active, v + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0), v)
            tau_a = np.where(active, tau_end, tau_a)
        self.q, self.qd, self.actuator_torque = q, v, tau_a

    def simulate(
        self, torques: np.ndarray, disturbance: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Steps through torques (T, N, 3); returns q and q̇ trajectories (T + 1, N, 3)."""
        qs, qds = [self.q.copy()], [self.qd.copy()]
        for k in range(torques.shape[0]):
            self.step(torques[k], None if disturbance is None else disturbance[k])
            qs.append(self.q.copy())
            qds.append(self.qd.copy())
        return np.stack(qs), np.stack(qds)


# ---------------------------------------------------------------------------------------------
# The closed-form variant


def _check_setup(n: Any, dt: Any, substeps: Any) -> tuple[int, float, int]:
    """Validates the plant count, control period and minimum substeps (ValueError naming each)."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"`n` must be an integer >= 1, got {n!r}")
    dt_f = float(dt)
    if not (np.isfinite(dt_f) and dt_f > 0.0):
        raise ValueError(f"`dt` must be a finite number > 0 (s), got {dt!r}")
    if (
        isinstance(substeps, bool)
        or not isinstance(substeps, int | np.integer)
        or not 1 <= substeps <= 10_000
    ):
        raise ValueError(f"`substeps` must be an integer in [1, 10000], got {substeps!r}")
    return int(n), dt_f, int(substeps)


Lane = float | np.ndarray  # one value for every plant, or one per plant (N,)


def _rows(x: np.ndarray, n: int, name: str) -> np.ndarray:
    """A per-axis parameter (3,) or (N, 3) as rows (3, 1) or (3, N) against the (3, N) state."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape == (3,):
        return a.reshape(3, 1).copy()
    if a.shape == (n, 3):
        return np.ascontiguousarray(a.T)
    raise ValueError(f"`{name}` must have shape (3,) or ({n}, 3), got {a.shape}")


def _axis_param(x: np.ndarray, n: int, name: str) -> Lane | np.ndarray:
    """:func:`_rows`, or one float where every plant and axis share the value (a scalar operand
    is the cheapest in NumPy: no broadcast of a (3, 1) column)."""
    rows = _rows(x, n, name)
    return float(rows[0, 0]) if rows.shape[1] == 1 and np.all(rows == rows[0, 0]) else rows


def _lane(x: np.ndarray, n: int, name: str) -> Lane:
    """A scalar parameter (), (1,) or (N,)/(N, 1) as a float or a contiguous (N,) array."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 1 and a.ndim <= 1:
        return float(a.reshape(()))
    if a.size == n and a.shape in ((n,), (n, 1)):
        return np.ascontiguousarray(a.reshape(n))
    raise ValueError(f"`{name}` must be a scalar or have shape ({n},), got {a.shape}")


def _take(x: Lane, idx: np.ndarray) -> Lane:
    """The plants ``idx`` of a lane value (a shared float stays itself)."""
    return x if isinstance(x, float) else x[idx]


@dataclass(frozen=True)
class _Coefficients:
    """What q̈ and the actuator lag read, per plant: floats where shared, (N,) lanes or (3, N)
    rows (per-axis values) where not."""

    ixx: Lane
    iyy: Lane
    izz: Lane
    d: Lane  # Ixx − Iyy
    ixx_iyy: Lane  # Ixx·Iyy
    viscous: Lane
    coulomb: Lane
    vs: Lane
    unbalance: Lane
    lag: Lane

    def take(self, idx: np.ndarray) -> _Coefficients:
        """The coefficients of the plants ``idx`` (shared values stay shared)."""

        def pick(x: Lane) -> Lane:
            if isinstance(x, float) or x.shape[-1] == 1:
                return x
            return x[..., idx]

        return _Coefficients(**{f.name: pick(getattr(self, f.name)) for f in fields(self)})


class ClosedFormPlant:
    """N plants stepped together in NumPy with the closed forms of q̈ (the fast variant).

    The same plant, integrator and interface as :class:`NumpyPlant` (``q``, ``qd`` and
    ``actuator_torque`` read as (N, 3) arrays; they are views of the (3, N) rows the integration
    works on, so writing a plant's row resets it). Per evaluation of q̈: one ``np.sin`` and one
    ``np.cos`` of the (2, N) block (β, γ), one ``np.tanh`` of the (3, N) rates, about 80
    elementwise operations on (N,) rows, no (N, 3, 3) matrix and no solve:

    - H = [[a, b, c], [b, e, 0], [c, 0, f]] (a = cβ²I₁ + Izz·sβ², b = (Ixx − Iyy)·cβ·sγcγ,
      c = Izz·sβ, e = I₂ = Ixx·sγ² + Iyy·cγ², f = Izz) is inverted by its Schur complement
      a − b²/e − c²/f = cβ²·Ixx·Iyy/I₂: x₀ = (r₀ − (b/e)·r₁ − sβ·r₂)·I₂/(cβ²·Ixx·Iyy),
      x₁ = (r₁ − b·x₀)/I₂, x₂ = r₂/Izz − sβ·x₀ (env-core's ``solve_mass_matrix_lanes``);
    - B·v_b + C·v_c is written out term by term (the structural zeros of B and C skipped), in the
      order of env-core's ``velocity_term_lanes``;
    - the substep count (:func:`substeps_for`) takes the quick eigenvalue bound of H for every
      plant and the four-step Newton bound only for the plants the quick one gives more than one
      substep (the same count, as env-core computes it).

    It agrees with env-core's plant to rounding (the last bits differ: other sin/cos/tanh, other
    association of a few products; :func:`check_against_rust`).

    Args:
        n: number of plants (>= 1).
        params: a ``PlantParams`` dict (default nominal), leaves optionally per plant.
        dt: control period, s (> 0); ``substeps``: minimum RK4 steps per period (>= 1).
        friction, saturation, unbalance, actuator: as ``spherical_gym.plant.simulate``.

    Raises:
        ValueError: naming the argument or parameter with a wrong value or shape.
    """

    def __init__(
        self,
        n: int,
        params: Mapping[str, Any] | None = None,
        dt: float = 1e-3,
        substeps: int = 1,
        *,
        friction: bool = True,
        saturation: bool = True,
        unbalance: bool = True,
        actuator: bool = True,
    ) -> None:
        self.n, self.dt, self.substeps = _check_setup(n, dt, substeps)
        n = self.n
        self.params = p = PlantArrays.from_params(
            params, friction=friction, unbalance=unbalance, actuator=actuator
        )
        self.saturation = bool(saturation)
        inertia = _rows(p.inertia, n, "inertia")
        ixx, iyy, izz = (_lane(inertia[i], n, "inertia") for i in range(3))
        self._coef = c = _Coefficients(
            ixx=ixx,
            iyy=iyy,
            izz=izz,
            d=ixx - iyy,
            ixx_iyy=ixx * iyy,
            viscous=_axis_param(p.viscous, n, "viscous_nms_per_rad"),
            coulomb=_axis_param(p.coulomb, n, "coulomb_nm"),
            vs=_lane(p.coulomb_velocity, n, "coulomb_velocity_rad_s"),
            unbalance=_lane(p.unbalance, n, "unbalance_nm"),
            lag=_lane(p.actuator_lag, n, "actuator_lag_s"),
        )
        self._gain = _axis_param(p.torque_gain, n, "torque_gain")
        self._limit = _axis_param(p.torque_limit, n, "torque_limit_nm")
        self._has_lag, self._has_unbalance = p.has_lag, p.has_unbalance
        self._has_friction = bool(np.any(c.coulomb != 0.0) or np.any(c.viscous != 0.0))
        # Substep bound (env-core's plant::substeps_for): per-plant friction slope and its step.
        slope = np.broadcast_to(c.viscous + c.coulomb / c.vs, (3, n)).max(axis=0)
        per_inertia = self.dt * slope / FRICTION_STEP_RATIO
        self._per_inertia: Lane = (
            float(per_inertia[0]) if np.all(per_inertia == per_inertia[0]) else per_inertia
        )
        self._min_inertia = np.minimum(np.minimum(ixx, iyy), izz)
        self._q = np.zeros((3, n))
        self._qd = np.zeros((3, n))
        self._tau_a = np.zeros((3, n))

    # The state as (N, 3) views of the (3, N) rows.
    @property
    def q(self) -> np.ndarray:
        """Euler angles (N, 3), rad (a view: writes reach the plant)."""
        return self._q.T

    @property
    def qd(self) -> np.ndarray:
        """Euler-angle rates (N, 3), rad/s (a view)."""
        return self._qd.T

    @property
    def actuator_torque(self) -> np.ndarray:
        """Delivered actuator torque (N, 3), N·m (a view)."""
        return self._tau_a.T

    def reset(self, q: npt.ArrayLike | None = None, qd: npt.ArrayLike | None = None) -> None:
        """Sets the state (broadcast to (N, 3); default at rest at 0) and zeroes the actuator torque."""
        self._q = self._state_rows(q, "q")
        self._qd = self._state_rows(qd, "qd")
        self._tau_a = np.zeros((3, self.n))

    def _state_rows(self, x: npt.ArrayLike | None, name: str) -> np.ndarray:
        a = np.asarray(0.0 if x is None else x, dtype=np.float64)
        try:
            rows = np.ascontiguousarray(np.broadcast_to(a, (self.n, 3)).T)
        except ValueError:
            raise ValueError(f"`{name}` must broadcast to ({self.n}, 3), got shape {a.shape}") from None
        if not np.all(np.isfinite(rows)):
            raise ValueError(f"`{name}` must be finite")
        return rows

    def substeps_for(self) -> np.ndarray:
        """RK4 substeps per plant for the next control period from the current state: (N,) int."""
        return self._substeps(self._q)

    def _substeps(self, q: np.ndarray) -> np.ndarray:
        n = self.n
        needed = np.ones(n)
        if self._has_friction:
            with np.errstate(divide="ignore", invalid="ignore"):
                quick = self._min_inertia * (1.0 - np.abs(np.sin(q[1])))
                friction = self._per_inertia / quick
                stiff = np.flatnonzero(friction > 1.0)
                if stiff.size:
                    bound = self._newton_bound(q[:, stiff], stiff)
                    friction[stiff] = _take(self._per_inertia, stiff) / np.maximum(quick[stiff], bound)
            needed = np.fmax(needed, friction)  # fmax: NaN (a non-finite state) counts as 1, as f64::max
        if self._has_lag:
            lag = self._coef.lag
            with np.errstate(divide="ignore"):
                needed = np.fmax(
                    needed, np.where(np.asarray(lag) > 0.0, self.dt / (LAG_STEP_RATIO * lag), 1.0)
                )
        auto = np.where(
            np.isfinite(needed), np.minimum(np.ceil(needed), MAX_AUTO_SUBSTEPS), MAX_AUTO_SUBSTEPS
        )
        return np.maximum(self.substeps, auto).astype(np.int64)

    def _newton_bound(self, q: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """:func:`min_eigenvalue_bound` from the closed-form entries of H, for the plants ``idx``."""
        c = self._coef
        ixx, iyy, izz = _take(c.ixx, idx), _take(c.iyy, idx), _take(c.izz, idx)
        sb, cb, sg, cg = np.sin(q[1]), np.cos(q[1]), np.sin(q[2]), np.cos(q[2])
        sg2, cg2 = sg * sg, cg * cg
        a = cb * cb * (ixx * cg2 + iyy * sg2) + izz * sb * sb
        b = (ixx - iyy) * cb * sg * cg
        c = izz * sb
        e = ixx * sg2 + iyy * cg2
        i1 = a + e + izz
        i2 = a * e - b * b + a * izz - c * c + e * izz
        i3 = cb * cb * ixx * iyy * izz
        lam = np.zeros(q.shape[1])
        for _ in range(4):
            lam = lam - (i3 - lam * (i2 - lam * (i1 - lam))) / (-i2 + lam * (2.0 * i1 - 3.0 * lam))
        return np.maximum(lam, 0.0)

    def _acceleration(
        self, q: np.ndarray, v: np.ndarray, tau_a: np.ndarray, dist: np.ndarray | None, k: _Coefficients
    ) -> np.ndarray:
        """q̈ (3, N) = H⁻¹(τ_a + τ_d + τ_g(q) − τ_f(q̇) − B·v_b − C·v_c) from rows (3, N)."""
        ixx, iyy, izz, d = k.ixx, k.iyy, k.izz, k.d
        s, c = np.sin(q[1:]), np.cos(q[1:])  # (sβ, sγ), (cβ, cγ)
        sb, sg, cb = s[0], s[1], c[0]
        # Generalized torque without the velocity term: τ_a + τ_d − (b·q̇ + τc·tanh(q̇/v_s)) + τ_g.
        f = np.tanh(v / k.vs)
        f *= k.coulomb
        f += k.viscous * v
        r = tau_a - f if dist is None else tau_a + dist - f
        if self._has_unbalance:
            ub = k.unbalance
            r[0] += ub * np.sin(q[0]) * cb
            r[1] += ub * np.cos(q[0]) * sb
        # Shared factors: c·c = (cβ², cγ²), s·c = (sβcβ, sγcγ).
        cc, sc = c * c, s * c
        cbcb, cg2, sbcb, sgcg = cc[0], cc[1], sc[0], sc[1]
        sg2 = sg * sg
        i1 = ixx * cg2 + iyy * sg2
        i2 = ixx * sg2 + iyy * cg2
        dc2g = d * (cg2 - sg2)
        dsgcg = d * sgcg
        ds2g = 2.0 * dsgcg
        # Rate products: v₀·v = (α̇², α̇β̇, α̇γ̇), v₁·v[1:] = (β̇², β̇γ̇).
        av, bv = v[0] * v, v[1] * v[1:]
        aa, ab, ag, bb, bg = av[0], av[1], av[2], bv[0], bv[1]
        # r − (B·v_b + C·v_c), row by row.
        r[0] -= 2.0 * (izz - i1) * sbcb * ab - ds2g * cbcb * ag + (izz + dc2g) * cb * bg - d * sb * sgcg * bb
        r[1] -= (dc2g - izz) * cb * ag + ds2g * bg + (i1 - izz) * sbcb * aa
        r[2] -= (izz - dc2g) * cb * ab + dsgcg * cbcb * aa - dsgcg * bb
        # x = H⁻¹·r by the Schur complement cβ²·Ixx·Iyy/I₂.
        out = np.empty_like(r)
        inv_i2 = 1.0 / i2
        b = dsgcg * cb
        x0 = out[0]
        np.divide((r[0] - b * inv_i2 * r[1] - sb * r[2]) * i2, cbcb * k.ixx_iyy, out=x0)
        np.multiply(r[1] - b * x0, inv_i2, out=out[1])
        np.subtract(r[2] / izz, sb * x0, out=out[2])
        return out

    def step(self, tau_cmd: npt.ArrayLike, disturbance: npt.ArrayLike | None = None) -> None:
        """Advances every plant by one control period under commanded torques (N, 3), N·m.

        Plant i takes n_i RK4 substeps of h_i = dt/n_i (:meth:`substeps_for`). All plants take the
        smallest count together; the few that need more (large |β|) take the rest on their own
        (gathered by index), so one stiff plant does not make the whole batch substep.

        Raises:
            ValueError: ``tau_cmd`` or ``disturbance`` is not (N, 3).
        """
        tau = np.asarray(tau_cmd, dtype=np.float64)
        if tau.shape != (self.n, 3):
            raise ValueError(f"`tau_cmd` must have shape ({self.n}, 3), got {tau.shape}")
        dist = None
        if disturbance is not None:
            dist_a = np.asarray(disturbance, dtype=np.float64)
            if dist_a.shape != (self.n, 3):
                raise ValueError(f"`disturbance` must have shape ({self.n}, 3), got {dist_a.shape}")
            dist = np.ascontiguousarray(dist_a.T)
        tau_rows = tau.T
        if self.saturation:
            tau_rows = np.clip(tau_rows, -self._limit, self._limit)
        target = self._gain * tau_rows
        counts = self._substeps(self._q)
        n_min = int(counts.min())
        q, v, tau_a = self._run(self._q, self._qd, self._tau_a, target, dist, self._coef, counts, 0, n_min)
        if counts.max() > n_min:
            idx = np.flatnonzero(counts > n_min)
            sub = self._run(
                q[:, idx],
                v[:, idx],
                tau_a[:, idx],
                target[:, idx],
                None if dist is None else dist[:, idx],
                self._coef.take(idx),
                counts[idx],
                n_min,
                int(counts.max()),
            )
            tau_a = np.array(tau_a)  # (without lag it is `target` itself)
            q[:, idx], v[:, idx], tau_a[:, idx] = sub
        self._q, self._qd, self._tau_a = q, v, tau_a

    def _run(
        self,
        q: np.ndarray,
        v: np.ndarray,
        tau_a: np.ndarray,
        target: np.ndarray,
        dist: np.ndarray | None,
        k: _Coefficients,
        counts: np.ndarray,
        first: int,
        stop: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Substeps ``first`` … ``stop − 1`` of plants with ``counts`` (M,) substeps of
        h = dt/count each, from rows (3, M); a plant whose count is reached is held (``np.where``).
        Returns q, q̇ and the actuator torque (3, M)."""
        uniform = bool(counts.min() == counts.max())
        h: Lane = self.dt / int(counts[0]) if uniform else self.dt / counts
        half, sixth = 0.5 * h, h / 6.0
        if self._has_lag:
            lagged = np.asarray(k.lag) > 0.0
            lag = np.where(lagged, k.lag, 1.0)
            keep_half = np.where(lagged, np.exp(-half / lag), 0.0)
            keep_full = np.where(lagged, np.exp(-h / lag), 0.0)
        for step in range(first, stop):
            if self._has_lag:
                start = np.where(lagged, tau_a, target)
                gap = start - target
                tau_half, tau_end = target + gap * keep_half, target + gap * keep_full
            else:
                start = tau_half = tau_end = target
            a1 = self._acceleration(q, v, start, dist, k)
            q2, v2 = q + v * half, v + a1 * half
            a2 = self._acceleration(q2, v2, tau_half, dist, k)
            q3, v3 = q + v2 * half, v + a2 * half
            a3 = self._acceleration(q3, v3, tau_half, dist, k)
            q4, v4 = q + v3 * h, v + a3 * h
            a4 = self._acceleration(q4, v4, tau_end, dist, k)
            q_new = q + (v + (v2 + v3) * 2.0 + v4) * sixth
            v_new = v + (a1 + (a2 + a3) * 2.0 + a4) * sixth
            if uniform or step < counts.min():
                q, v, tau_a = q_new, v_new, tau_end
            else:  # only the plants with more substeps move on
                active = step < counts
                q, v = np.where(active, q_new, q), np.where(active, v_new, v)
                tau_a = np.where(active, tau_end, tau_a)
        return q, v, tau_a

    def simulate(
        self, torques: np.ndarray, disturbance: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Steps through torques (T, N, 3); returns q and q̇ trajectories (T + 1, N, 3)."""
        qs, qds = [self.q.copy()], [self.qd.copy()]
        for k in range(torques.shape[0]):
            self.step(torques[k], None if disturbance is None else disturbance[k])
            qs.append(self.q.copy())
            qds.append(self.qd.copy())
        return np.stack(qs), np.stack(qds)


#: The NumPy implementations of the plant by name (``check_against_rust``'s ``variant``).
PLANT_VARIANTS: dict[str, type[NumpyPlant] | type[ClosedFormPlant]] = {
    "general": NumpyPlant,
    "closed_form": ClosedFormPlant,
}


def _max_abs_diff(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b|, infinite when either holds a non-finite value (a diverged run never agrees)."""
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return float("inf")
    return float(np.max(np.abs(a - b)))


def _random_inputs(steps: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The checks' inputs: torques (steps, n, 3) uniform in ±0.1 N·m with 2 % of the samples at
    ±2.5 N·m, the mask of those, and initial states (|q| ≤ 0.5 rad, |q̇| ≤ 1 rad/s)."""
    rng = np.random.default_rng(seed)
    torques = rng.uniform(-0.1, 0.1, (steps, n, 3))
    spikes = rng.random((steps, n, 3)) < 0.02
    torques[spikes] = rng.choice([-2.5, 2.5], size=int(spikes.sum()))
    q0 = rng.uniform(-0.5, 0.5, (n, 3))
    qd0 = rng.uniform(-1.0, 1.0, (n, 3))
    return torques, spikes, q0, qd0


def compare_variants(
    steps: int = 1000,
    n: int = 4,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    dt: float = 1e-3,
    substeps: int = 1,
) -> dict[str, Any]:
    """Runs :class:`NumpyPlant` and :class:`ClosedFormPlant` through the same inputs as
    :func:`check_against_rust` (all ``n`` plants in one batch) and compares their trajectories.

    Returns ``max_abs_diff_q_rad``, ``max_abs_diff_qd_rad_s`` (infinite if either diverged), the
    setup and ``passed`` (angles within 1e-9 rad, rates within 1e-6 rad/s).
    """
    torques, _, q0, qd0 = _random_inputs(steps, n, seed)
    runs = []
    for cls in (NumpyPlant, ClosedFormPlant):
        plant = cls(n, params, dt, substeps)
        plant.reset(q0, qd0)
        runs.append(plant.simulate(torques))
    (q_g, qd_g), (q_c, qd_c) = runs
    diff_q, diff_qd = _max_abs_diff(q_g, q_c), _max_abs_diff(qd_g, qd_c)
    return {
        "steps": steps,
        "plants": n,
        "seed": seed,
        "max_abs_diff_q_rad": diff_q,
        "max_abs_diff_qd_rad_s": diff_qd,
        "tolerance_rad": 1e-9,
        "passed": bool(diff_q < 1e-9 and diff_qd < 1e-6),
    }


def check_against_rust(
    steps: int = 1000,
    n: int = 4,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    dt: float = 1e-3,
    substeps: int = 1,
    variant: str = "general",
) -> dict[str, Any]:
    """Simulates ``n`` plants for ``steps`` control periods of random torques in NumPy and with
    ``spherical_gym.plant.simulate`` (env-core's RK4), and compares the angles and rates.

    ``variant`` picks the NumPy implementation: ``"general"`` (:class:`NumpyPlant`) or
    ``"closed_form"`` (:class:`ClosedFormPlant`). The torques are uniform in ±0.1 N·m with 2 % of
    the samples at ±2.5 N·m (beyond τ_max, so the saturation is exercised); the initial states are
    random (|q| ≤ 0.5 rad, |q̇| ≤ 1 rad/s). Returns ``max_abs_diff_q_rad``,
    ``max_abs_diff_qd_rad_s`` (infinite if a run diverged), the setup and ``passed`` (angles within
    1e-9 rad, rates within 1e-6 rad/s).

    Raises:
        ValueError: ``variant`` is not one of :data:`PLANT_VARIANTS`.
    """
    from spherical_gym.plant import simulate

    if variant not in PLANT_VARIANTS:
        raise ValueError(f"`variant` must be one of {sorted(PLANT_VARIANTS)}, got {variant!r}")
    torques, spikes, q0, qd0 = _random_inputs(steps, n, seed)
    plant = PLANT_VARIANTS[variant](n, params, dt, substeps)
    plant.reset(q0, qd0)
    q_np, qd_np = plant.simulate(torques)
    diff_q = diff_qd = 0.0
    for i in range(n):
        q_rs, qd_rs = simulate(q0[i], qd0[i], torques[:, i, :], dt, substeps, params=params)
        diff_q = max(diff_q, _max_abs_diff(q_rs, q_np[:, i]))
        diff_qd = max(diff_qd, _max_abs_diff(qd_rs, qd_np[:, i]))
    return {
        "variant": variant,
        "steps": steps,
        "plants": n,
        "seed": seed,
        "max_abs_diff_q_rad": diff_q,
        "max_abs_diff_qd_rad_s": diff_qd,
        "max_abs_q_rad": float(np.max(np.abs(q_np))),
        "saturated_fraction": float(spikes.mean()),
        "tolerance_rad": 1e-9,
        "passed": bool(diff_q < 1e-9 and diff_qd < 1e-6),
    }
