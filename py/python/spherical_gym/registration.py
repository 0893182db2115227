"""Gymnasium registration of the spherical-actuator environments.

Every id's spec carries its scenario preset as ``kwargs={"scenario": name}``. Gymnasium merges
those kwargs with the caller's, so the environment classes cannot tell the id's scenario from one
the caller passed: the registered value is therefore a :class:`RegisteredScenario`, a ``str``
that marks it as the id's default. An explicit ``config`` replaces that default
(``gymnasium.make("SphericalActuator-v0", config=cfg)``, also through ``make_vec``); a
``scenario`` the caller names is a plain ``str``, and passing it together with ``config`` stays an
error.
"""

from __future__ import annotations

import gymnasium

from spherical_gym._native import SCENARIO_PRESETS

__all__ = ["ENV_IDS", "RegisteredScenario", "register_envs", "scenario_for"]

ENTRY_POINT = "spherical_gym.env:SphericalActuatorEnv"
VECTOR_ENTRY_POINT = "spherical_gym.vector:SphericalVectorEnv"

#: Registered ids and their scenario presets.
ENV_IDS: dict[str, str] = {
    "SphericalActuator-v0": "uncertain",
    **{f"SphericalActuator-{name}-v0": name for name in SCENARIO_PRESETS},
}


class RegisteredScenario(str):
    """A scenario preset name injected by an id's registration (its default, not the caller's choice).

    It equals, hashes, prints and serializes as the plain name, and survives the deep copies and
    pickles Gymnasium makes of spec kwargs; only the environment classes look at the type, through
    :func:`scenario_for`.
    """

    __slots__ = ()


def scenario_for(scenario: str | None, config: object | None) -> str | None:
    """The scenario argument to resolve: None when an explicit ``config`` replaces the id's default.

    A plain ``scenario`` (the caller's) is returned unchanged, so ``scenario`` and ``config``
    together still raise in :func:`spherical_gym.config.resolve_config`.
    """
    if config is not None and isinstance(scenario, RegisteredScenario):
        return None
    return scenario


def register_envs() -> None:
    """Registers every id of :data:`ENV_IDS` (idempotent)."""
    for env_id, scenario in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            kwargs={"scenario": RegisteredScenario(scenario)},
            max_episode_steps=None,
            nondeterministic=False,
        )
