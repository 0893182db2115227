"""The spherical actuator's plant in batched NumPy: the reference a Python user would write.

The same model as env-core's true plant (``env_core::plant``, docs/physics.md): the rotor's
mass matrix H(q) = EᵀJE, the exact Coriolis/centrifugal split B(q)·v_b + C(q)·v_c for a general
diagonal inertia, viscous plus smooth Coulomb friction b·q̇ + τc·tanh(q̇/v_s), the actuator's
torque-gain error and first-order current-loop lag, saturation at ±τ_max and the unbalance
torque, integrated by classic RK4 with a zero-order hold on the command and physics v2's
stiffness-bounded substeps (at least ``substeps`` RK4 steps per control period, more where the
friction mode is stiff; the lagged actuator torque exact at every RK4 stage). Everything is
vectorized over N plants with ``np.einsum`` and ``np.linalg.solve``; parameters may be shared
(3,) or per plant (N, 3).

It exists to measure what the Rust kernel buys (``spherical_gym.bench``) and as an executable,
readable statement of the model; :func:`check_against_rust` verifies it against
``spherical_gym.plant.simulate``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "NOMINAL_PARAMS",
    "NumpyPlant",
    "PlantArrays",
    "acceleration",
    "centrifugal_matrix",
    "check_against_rust",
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


def _max_abs_diff(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b|, infinite when either holds a non-finite value (a diverged run never agrees)."""
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return float("inf")
    return float(np.max(np.abs(a - b)))


def check_against_rust(
    steps: int = 1000,
    n: int = 4,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    dt: float = 1e-3,
    substeps: int = 1,
) -> dict[str, Any]:
    """Simulates ``n`` plants for ``steps`` control periods of random torques in NumPy and with
    ``spherical_gym.plant.simulate`` (env-core's RK4), and compares the angles and rates.

    The torques are uniform in ±0.1 N·m with 2 % of the samples at ±2.5 N·m (beyond τ_max, so
    the saturation is exercised); the initial states are random (|q| ≤ 0.5 rad, |q̇| ≤ 1 rad/s).
    Returns ``max_abs_diff_q_rad``, ``max_abs_diff_qd_rad_s`` (infinite if a run diverged), the
    setup and ``passed`` (angles within 1e-9 rad, rates within 1e-6 rad/s).
    """
    from spherical_gym.plant import simulate

    rng = np.random.default_rng(seed)
    torques = rng.uniform(-0.1, 0.1, (steps, n, 3))
    spikes = rng.random((steps, n, 3)) < 0.02
    torques[spikes] = rng.choice([-2.5, 2.5], size=int(spikes.sum()))
    q0 = rng.uniform(-0.5, 0.5, (n, 3))
    qd0 = rng.uniform(-1.0, 1.0, (n, 3))
    plant = NumpyPlant(n, params, dt, substeps)
    plant.reset(q0, qd0)
    q_np, qd_np = plant.simulate(torques)
    diff_q = diff_qd = 0.0
    for i in range(n):
        q_rs, qd_rs = simulate(q0[i], qd0[i], torques[:, i, :], dt, substeps, params=params)
        diff_q = max(diff_q, _max_abs_diff(q_rs, q_np[:, i]))
        diff_qd = max(diff_qd, _max_abs_diff(qd_rs, qd_np[:, i]))
    return {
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
