"""spherical-gym: a 3-DOF spherical actuator simulated in Rust, as Gymnasium and SB3 environments.

Importing the package registers the Gymnasium ids

- ``SphericalActuator-v0``: the paper's uncertain case (scenario ``uncertain``);
- ``SphericalActuator-<scenario>-v0`` for every scenario preset (``nominal``, ``uncertain``,
  ``disturbed``, ``noisy``, ``stress``),

each with a ``vector_entry_point`` to the native batch
(``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``) and without
Gymnasium's ``TimeLimit`` (the environments truncate themselves at their horizon).

Main entry points: :class:`SphericalActuatorEnv` (``spherical_gym.env``),
:class:`SphericalVectorEnv` (``spherical_gym.vector``), ``SphericalVecEnv``
(``spherical_gym.sb3``, imported on demand because it pulls in stable-baselines3 and torch),
:func:`make_config` (``spherical_gym.config``), :class:`EnvOptions` (``spherical_gym.options``, the
options the three environment classes share), the plant functions (``spherical_gym.plant``).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from spherical_gym._native import (
    METRIC_NAMES,
    OBS_DIM,
    OBS_NAMES,
    REWARD_TERM_NAMES,
    SCENARIO_PRESETS,
    TERMINATION_NAMES,
    TRAJECTORY_PRESETS,
    EnvConfig,
    EpisodeOverError,
)
from spherical_gym.config import make_config
from spherical_gym.env import SphericalActuatorEnv
from spherical_gym.options import EnvOptions
from spherical_gym.registration import ENV_IDS, register_envs
from spherical_gym.vector import SphericalVectorEnv

try:
    __version__ = version("spherical-gym")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without metadata
    from spherical_gym._native import __version__

__all__ = [
    "ENV_IDS",
    "METRIC_NAMES",
    "OBS_DIM",
    "OBS_NAMES",
    "REWARD_TERM_NAMES",
    "SCENARIO_PRESETS",
    "TERMINATION_NAMES",
    "TRAJECTORY_PRESETS",
    "EnvConfig",
    "EnvOptions",
    "EpisodeOverError",
    "SphericalActuatorEnv",
    "SphericalVectorEnv",
    "__version__",
    "make_config",
]

register_envs()
