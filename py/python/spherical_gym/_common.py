"""Pieces shared by the single, Gymnasium-vector and stable-baselines3 environments."""

from __future__ import annotations

import json
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from spherical_gym._native import CONTROLLER_PRESETS, METRIC_NAMES, OBS_DIM, ControllerSpec, EnvConfig

__all__ = [
    "ACTION_MODES",
    "RESIDUAL_CONTROLLERS",
    "ActionOptions",
    "action_space",
    "batch_seed",
    "metrics_from_row",
    "native_seed",
    "observation_space",
    "parse_true_params",
    "refuse_masked",
]

#: Action modes: the action is the (normalized) torque, or a correction on a built-in controller.
ACTION_MODES = ("torque", "residual")
#: Built-in controllers the residual mode can add its correction to (every controller preset;
#: ``smc``, ``aflsmc`` and ``ctc`` are the usual ones).
RESIDUAL_CONTROLLERS: tuple[str, ...] = tuple(CONTROLLER_PRESETS)

_U64 = 2**64


@dataclass(frozen=True)
class ActionOptions:
    """How actions are interpreted.

    Attributes:
        action_mode: ``"torque"``: τ_cmd = a·τ_max. ``"residual"``: τ_cmd = τ_ctrl + s·a·τ_max with
            τ_ctrl the torque of ``residual_controller`` computed in Rust from the current observation.
        residual_controller: the built-in controller of the residual mode: a preset name (``smc``,
            ``aflsmc``, ``ctc``, any of :data:`RESIDUAL_CONTROLLERS`) or a ``ControllerSpec``.
        residual_scale: s ∈ (0, 1], the share of τ_max the residual may add (residual mode only).
        action_clip: clip actions to [-1, 1] instead of rejecting out-of-range ones.
    """

    action_mode: str = "torque"
    residual_controller: str | ControllerSpec | None = None
    residual_scale: float = 1.0
    action_clip: bool = False

    @classmethod
    def build(
        cls,
        action_mode: str = "torque",
        residual_controller: str | ControllerSpec | None = None,
        residual_scale: float | None = None,
        action_clip: bool = False,
    ) -> ActionOptions:
        """Validated options (``ValueError``/``TypeError`` naming the argument)."""
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; valid: {', '.join(ACTION_MODES)}")
        if not isinstance(action_clip, bool | np.bool_):
            raise TypeError(f"`action_clip` must be a bool, got {type(action_clip).__name__}")
        if action_mode == "torque":
            if residual_controller is not None:
                raise ValueError("`residual_controller` is only used with action_mode='residual'")
            if residual_scale is not None and residual_scale != 1.0:
                raise ValueError("`residual_scale` is only used with action_mode='residual'")
            return cls("torque", None, 1.0, bool(action_clip))
        controller = "aflsmc" if residual_controller is None else residual_controller
        if not isinstance(controller, ControllerSpec) and controller not in RESIDUAL_CONTROLLERS:
            raise ValueError(
                f"unknown residual_controller {controller!r}; valid: {', '.join(RESIDUAL_CONTROLLERS)}"
            )
        scale = 1.0 if residual_scale is None else residual_scale
        if isinstance(scale, bool) or not isinstance(scale, numbers.Real):
            raise TypeError(f"`residual_scale` must be a real number, got {type(scale).__name__}")
        if not 0.0 < float(scale) <= 1.0:
            raise ValueError(f"invalid `residual_scale` = {scale}: allowed finite, in (0, 1]")
        return cls("residual", controller, float(scale), bool(action_clip))

    @property
    def action_scale(self) -> float:
        """Scale s of the applied action (1 in torque mode)."""
        return self.residual_scale if self.action_mode == "residual" else 1.0


def observation_space(config: EnvConfig, shape: tuple[int, ...] = (OBS_DIM,)) -> spaces.Box:
    """The Box of the observation under ``config`` (env-core's bounds), broadcast to ``shape``."""
    low, high = config.observation_bounds()
    return spaces.Box(
        low=np.broadcast_to(low, shape).copy(), high=np.broadcast_to(high, shape).copy(), dtype=np.float32
    )


def action_space(shape: tuple[int, ...] = (3,)) -> spaces.Box:
    """The normalized action Box [-1, 1]."""
    return spaces.Box(low=-1.0, high=1.0, shape=shape, dtype=np.float32)


def _integer_seed(seed: int) -> int:
    """``seed`` as a Python int; a bool or a float is refused (TypeError), not truncated."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"`seed` must be an int, got {type(seed).__name__}")
    return int(seed)


def native_seed(seed: int) -> int:
    """A Gymnasium seed as the native generator's 64-bit seed.

    Raises:
        TypeError: not an integer (a bool or a float is refused, not truncated).
        ValueError: outside [0, 2**64 - 1]: a larger seed would alias a smaller one (2**64 and 0
            would give the same episode).
    """
    seed = _integer_seed(seed)
    if not 0 <= seed < _U64:
        raise ValueError(f"invalid `seed` = {seed}: allowed an integer in [0, 2**64 - 1]")
    return seed


def batch_seed(seed: int, num_envs: int) -> int:
    """A base seed of ``num_envs`` environments seeded ``seed + i``, as the native 64-bit seed.

    Raises:
        TypeError: not an integer (a bool or a float is refused, not truncated).
        ValueError: outside [0, 2**64 - num_envs]: environment i's seed ``seed + i`` would wrap
            modulo 2**64 and repeat another seed's episode (2**64 - 1 and 0 for environment 1).
    """
    seed, n = _integer_seed(seed), int(num_envs)
    if not 0 <= seed <= _U64 - n:
        raise ValueError(
            f"invalid `seed` = {seed}: allowed an integer in [0, 2**64 - num_envs] "
            f"(environment i gets seed + i; num_envs = {n})"
        )
    return seed


def refuse_masked(value: Any, name: str) -> None:
    """Refuses a NumPy masked array as argument ``name``.

    A masked array is an ``ndarray`` subclass: read as an array, its masked entries' values are
    used as if valid and the mask is silently dropped. Cheap (no copy, no import on the usual
    path): an exact ``ndarray`` or a non-array costs one or two type checks; only another
    ``ndarray`` subclass is checked against ``numpy.ma.MaskedArray``.

    Raises:
        TypeError: ``value`` is a ``numpy.ma.MaskedArray``; the message says what to pass instead.
    """
    if type(value) is np.ndarray or not isinstance(value, np.ndarray):
        return
    if isinstance(value, np.ma.MaskedArray):
        raise TypeError(
            f"`{name}` must not be a numpy masked array ({type(value).__name__}): its mask would be "
            "ignored and the masked values used; pass np.ma.filled(a, value) to choose the masked "
            "entries' values, or a.data for the raw values"
        )


def _arrays(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _arrays(v) for k, v in value.items()}
    if isinstance(value, list):
        return np.asarray(value, dtype=np.float64)
    return value


def parse_true_params(text: str) -> dict[str, Any]:
    """The sampled true parameters (``plant``, ``disturbance``, ``sensor``) as nested dicts of
    floats and float64 arrays (per-axis values)."""
    return _arrays(json.loads(text))


def metrics_from_row(row: np.ndarray) -> dict[str, Any]:
    """One row of native metrics (in ``METRIC_NAMES`` order) as the metrics dict."""
    out: dict[str, Any] = {}
    for name, value in zip(METRIC_NAMES, row, strict=True):
        if name == "failed":
            out[name] = bool(value)
        elif name == "steps":
            out[name] = int(value)
        else:
            out[name] = float(value)
    return out
