"""The residual action mode: native environments that add a built-in controller's torque in Rust.

Each step the controller acts on the environment's current observation (reset at the first step
of every episode) and its command, clamped to ±τ_max exactly as the controller alone would apply
it, is the torque offset: τ_cmd = τ_ctrl + s·a·τ_max, saturated. With a zero action the residual
environment reproduces the controller's own closed loop step for step.
"""

from __future__ import annotations

from typing import Any

from spherical_gym import _native
from spherical_gym._common import ActionOptions

__all__ = ["make_batch", "make_env", "residual_spec"]


def residual_spec(options: ActionOptions) -> _native.ControllerSpec:
    """The controller description of the residual options."""
    from spherical_gym.baselines import resolve_spec

    assert options.residual_controller is not None
    return resolve_spec(options.residual_controller)


def make_env(config: _native.EnvConfig, options: ActionOptions) -> Any:
    """Builds a native single environment in residual mode."""
    return _native.Env(
        config,
        0,
        action_clip=options.action_clip,
        action_scale=options.action_scale,
        residual=residual_spec(options),
    )


def make_batch(
    config: _native.EnvConfig, n: int, seed: int, autoreset_mode: str, threads: int, options: ActionOptions
) -> Any:
    """Builds a native batch in residual mode."""
    return _native.BatchEnv(
        config,
        n,
        seed=seed,
        autoreset_mode=autoreset_mode,
        threads=threads,
        action_clip=options.action_clip,
        action_scale=options.action_scale,
        residual=residual_spec(options),
    )
