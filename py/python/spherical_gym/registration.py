"""Gymnasium registration of the spherical-actuator environments."""

from __future__ import annotations

import gymnasium

from spherical_gym._native import SCENARIO_PRESETS

__all__ = ["ENV_IDS", "register_envs"]

ENTRY_POINT = "spherical_gym.env:SphericalActuatorEnv"
VECTOR_ENTRY_POINT = "spherical_gym.vector:SphericalVectorEnv"

#: Registered ids and their scenario presets.
ENV_IDS: dict[str, str] = {
    "SphericalActuator-v0": "uncertain",
    **{f"SphericalActuator-{name}-v0": name for name in SCENARIO_PRESETS},
}


def register_envs() -> None:
    """Registers every id of :data:`ENV_IDS` (idempotent)."""
    for env_id, scenario in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            kwargs={"scenario": scenario},
            max_episode_steps=None,
            nondeterministic=False,
        )
