"""RLlib (new API stack) with the spherical-actuator environments: an env creator for ``register_env``.

Two ways, both built from a plain ``env_config`` dict in every EnvRunner (docs/scaling.md):

- By Gymnasium id, no registration with Ray::

      config = (
          PPOConfig()
          .environment("spherical_gym:SphericalActuator-v0", env_config={"scenario": "disturbed"})
          .env_runners(num_envs_per_env_runner=8, gym_env_vectorize_mode="vector_entry_point")
      )

  Each EnvRunner calls ``gymnasium.make_vec(id, num_envs, vectorization_mode, **env_config)``;
  Gymnasium imports ``spherical_gym`` there (the ``module:`` prefix), which registers the ids.
  ``vector_entry_point`` builds one native batch (:class:`~spherical_gym.vector.SphericalVectorEnv`)
  instead of ``num_envs`` Python environments.

- By a name registered with :func:`register` (``ray.tune.register_env``)::

      spherical_gym.rllib.register()            # the name "spherical_gym"
      config = PPOConfig().environment("spherical_gym", env_config={"scenario": "noisy", "horizon": 2000})

  RLlib calls :func:`env_creator` with ``env_config`` (and, in vector mode, ``num_envs``).

RLlib's EnvRunner expects Gymnasium's next-step autoreset (the step after an episode ends only
resets that sub-environment), which is :class:`~spherical_gym.vector.SphericalVectorEnv`'s
default; :func:`env_creator` refuses another ``autoreset_mode``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["ENV_NAME", "env_creator", "register"]

#: The name :func:`register` gives the environment in Ray's registry.
ENV_NAME = "spherical_gym"


def env_creator(env_config: Mapping[str, Any]) -> Any:
    """The environment for an RLlib ``env_config``: a vector env when it has ``num_envs``.

    ``env_config`` holds keywords of :class:`~spherical_gym.env.SphericalActuatorEnv` (scenario,
    trajectory, horizon, reward weights, action mode, ...); with ``num_envs`` (RLlib adds it in
    ``gym_env_vectorize_mode="vector_entry_point"``) those of
    :class:`~spherical_gym.vector.SphericalVectorEnv` (``threads`` too). RLlib's ``EnvContext``
    (a dict subclass carrying worker indices) is accepted as a plain dict.

    Raises:
        ValueError: ``env_config`` is not a mapping, ``num_envs`` is not a positive integer, an
            ``autoreset_mode`` other than next_step, or an invalid option (the environment's
            own message, naming it).
    """
    from spherical_gym.env import SphericalActuatorEnv
    from spherical_gym.vector import SphericalVectorEnv

    if not isinstance(env_config, Mapping):
        raise ValueError(f"env_config must be a dict of environment options, got {type(env_config).__name__}")
    kwargs = dict(env_config)
    if "num_envs" not in kwargs:
        return SphericalActuatorEnv(**kwargs)
    num_envs = kwargs.pop("num_envs")
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ValueError(f"env_config['num_envs'] must be a positive integer, got {num_envs!r}")
    from gymnasium.vector import AutoresetMode

    from spherical_gym.vector import _autoreset_mode

    if _autoreset_mode(kwargs.get("autoreset_mode", AutoresetMode.NEXT_STEP)) != AutoresetMode.NEXT_STEP:
        raise ValueError(
            f"env_config['autoreset_mode'] = {kwargs['autoreset_mode']!r}: RLlib's EnvRunner needs "
            "next_step (Gymnasium's default)"
        )
    return SphericalVectorEnv(num_envs=num_envs, **kwargs)


def register(name: str = ENV_NAME) -> str:
    """Registers :func:`env_creator` in Ray's registry under ``name``; returns the name.

    Raises:
        ValueError: the ``ray`` extra is not installed.
    """
    try:
        from ray.tune.registry import register_env
    except ImportError:
        raise ValueError("the ray extra is not installed: pip install 'spherical-gym[ray]'") from None
    register_env(name, env_creator)
    return name
