"""The rotor's dynamics terms and an open-loop simulator (computed by env-core in Rust).

Coordinates q = (α, β, γ) are intrinsic XYZ Euler angles (rad). The equation of motion is the
source paper's eq. (1),

    H(q)·q̈ + B(q)·[α̇β̇, α̇γ̇, β̇γ̇]ᵀ + C(q)·[α̇², β̇², γ̇²]ᵀ = τ,

with H = EᵀJE and the body rate ω = E(q)·q̇. Every function accepts one state ``(3,)`` or a
batch ``(N, 3)`` and returns the matching shape; ``inertia`` is ``(Ixx, Iyy, Izz)`` in kg·m²
(default the design's rotor, 4.0e-3, 4.0e-3, 2.5e-3). Inputs are validated (shape, numeric
dtype, finiteness): errors are ``ValueError``/``TypeError`` naming the argument.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from spherical_gym import _native

__all__ = [
    "DEFAULT_INERTIA",
    "body_rate_matrix",
    "centrifugal_matrix",
    "coriolis_matrix",
    "forward_dynamics",
    "kinetic_energy",
    "mass_matrix",
    "simulate",
    "unbalance_potential",
    "velocity_term",
]

#: The design's rotor (Ixx, Iyy, Izz), kg·m².
DEFAULT_INERTIA = (4.0e-3, 4.0e-3, 2.5e-3)

ArrayLike = npt.ArrayLike


def mass_matrix(q: ArrayLike, inertia: ArrayLike | None = None) -> np.ndarray:
    """Mass matrix H(q) = EᵀJE (symmetric positive definite for |β| < π/2), (3, 3) or (N, 3, 3)."""
    return _native.mass_matrix(q, inertia)


def coriolis_matrix(q: ArrayLike, inertia: ArrayLike | None = None) -> np.ndarray:
    """Coriolis matrix B(q), the coefficients of v_b = [α̇β̇, α̇γ̇, β̇γ̇], (3, 3) or (N, 3, 3)."""
    return _native.coriolis_matrix(q, inertia)


def centrifugal_matrix(q: ArrayLike, inertia: ArrayLike | None = None) -> np.ndarray:
    """Centrifugal matrix C(q), the coefficients of v_c = [α̇², β̇², γ̇²], (3, 3) or (N, 3, 3)."""
    return _native.centrifugal_matrix(q, inertia)


def body_rate_matrix(q: ArrayLike) -> np.ndarray:
    """E(q), with the body angular velocity ω = E(q)·q̇, (3, 3) or (N, 3, 3)."""
    return _native.body_rate_matrix(q)


def velocity_term(q: ArrayLike, qd: ArrayLike, inertia: ArrayLike | None = None) -> np.ndarray:
    """B(q)·v_b + C(q)·v_c, the Coriolis and centrifugal torques (N·m), (3,) or (N, 3)."""
    return _native.velocity_term(q, qd, inertia)


def forward_dynamics(
    q: ArrayLike, qd: ArrayLike, tau: ArrayLike, inertia: ArrayLike | None = None
) -> np.ndarray:
    """q̈ = H⁻¹(τ − B·v_b − C·v_c) of the ideal rotor (rad/s²), (3,) or (N, 3)."""
    return _native.forward_dynamics(q, qd, tau, inertia)


def kinetic_energy(q: ArrayLike, qd: ArrayLike, inertia: ArrayLike | None = None) -> float | np.ndarray:
    """T = ½·ωᵀJω (J): a float for one state, (N,) for a batch."""
    return _native.kinetic_energy(q, qd, inertia)


def unbalance_potential(q: ArrayLike, unbalance_nm: float) -> float | np.ndarray:
    """Potential energy m·g·d·cos α·cos β of a centre-of-mass offset (J); ``unbalance_nm`` = m·g·d."""
    return _native.unbalance_potential(q, float(unbalance_nm))


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def simulate(
    q0: ArrayLike,
    qd0: ArrayLike,
    torques: ArrayLike,
    dt: float,
    substeps: int = 1,
    config: _native.EnvConfig | None = None,
    params: Mapping[str, Any] | None = None,
    friction: bool = True,
    saturation: bool = True,
    unbalance: bool = True,
    actuator: bool = True,
    disturbance: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulates the plant open loop under commanded torques with env-core's RK4 integrator.

    Each torque row is held for one control period ``dt`` (zero-order hold) integrated in
    ``substeps`` RK4 steps, through the same ``env_core::plant::advance`` the environments use.

    Args:
        q0, qd0: initial angles (rad) and rates (rad/s), (3,).
        torques: commanded torques (T, 3), N·m.
        dt: control period, s, in (0, 1].
        substeps: RK4 steps per period, in [1, 1000].
        config: take the plant parameters from this configuration's nominal model (default: the
            design's nominal actuator).
        params: explicit plant parameters instead, e.g. ``info["true_params"]["plant"]`` of an
            episode (all ``PlantParams`` fields).
        friction, saturation, unbalance, actuator: switch off viscous + Coulomb friction, the
            ±τ_max saturation, the unbalance torque, or the actuator's gain error and lag.
        disturbance: optional external torque (T, 3), N·m, held like the commands.

    Returns:
        ``(q, qd)``, each (T + 1, 3), starting with (q0, qd0).
    """
    params_json = None if params is None else json.dumps(_plain(params))
    return _native.simulate(
        q0,
        qd0,
        torques,
        float(dt),
        substeps=substeps,
        config=config,
        params_json=params_json,
        friction=friction,
        saturation=saturation,
        unbalance=unbalance,
        actuator=actuator,
        disturbance=disturbance,
    )
