"""The reference controllers (SMC, AFLSMC, PID, CTC) as stable-baselines3-style policies.

The controllers live in Rust (the ``baselines`` crate) and act on the same observation an agent
gets, de-scaled by the documented function (``EnvConfig.decode_observation``), with the nominal
model only. Two ways to run them:

- :func:`make` returns a :class:`ControllerPolicy` with SB3's
  ``predict(observation, state=None, episode_start=None, deterministic=True)``, for single (26,)
  or batched (N, 26) observations, keeping one controller (with its internal state: integrators,
  adaptive parameters, filters) per environment, reset where ``episode_start`` is set;
- :func:`evaluate` runs whole closed-loop episodes in Rust (fast, parallel over seeds).

Both compute the action the same way, a = clamp(τ/τ_max, −1, 1) rounded to float32, so an episode
stepped in Python with :meth:`ControllerPolicy.predict` and the Rust closed loop give bit-identical
metrics for the same seed::

    policy = baselines.make("aflsmc", env)
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs, episode_start=np.array([True]))
"""

from __future__ import annotations

import json
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from spherical_gym import _native
from spherical_gym._native import CONTROLLER_PRESETS, ControllerSpec, EnvConfig

__all__ = [
    "CONTROLLER_PRESETS",
    "ControllerPolicy",
    "ControllerSpec",
    "config_of",
    "evaluate",
    "evaluate_trace",
    "make",
    "names",
    "resolve_spec",
]

#: Most worker threads of the native pools (``env_core::batch::MAX_THREADS``).
_MAX_THREADS = 1024


def names() -> tuple[str, ...]:
    """Names of the built-in controllers and their variants (``smc``, ``smc_sat``, ..., ``ctc``)."""
    return tuple(CONTROLLER_PRESETS)


def _plain(value: Any, path: str = "") -> Any:
    """``value`` as JSON-ready data; a non-finite number is a ``ValueError`` naming its field
    (JSON has no NaN or infinity, and no gain may be one)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{path}.{k}" if path else str(k)) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), path)
    if isinstance(value, np.generic):
        return _plain(value.item(), path)
    if isinstance(value, list | tuple):
        return [_plain(v, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, float) and not np.isfinite(value):
        raise ValueError(f"invalid `{path}` = {value}: allowed a finite number")
    return value


def resolve_spec(controller: str | ControllerSpec | Mapping[str, Any], **gains: Any) -> ControllerSpec:
    """The controller description of a preset name, a ``ControllerSpec`` or a full dict, with
    ``gains`` overriding fields (per-axis fields take one number or three).

    Raises:
        ValueError: unknown controller name (the message lists the valid ones), unknown gain or an
            invalid value (the message names the field and its allowed range).
    """
    if isinstance(controller, ControllerSpec):
        spec = controller
    elif isinstance(controller, str):
        if controller not in CONTROLLER_PRESETS:
            raise ValueError(f"unknown controller {controller!r}; valid: {', '.join(CONTROLLER_PRESETS)}")
        spec = ControllerSpec.preset(controller)
    elif isinstance(controller, Mapping):
        spec = ControllerSpec.from_json(json.dumps(_plain(controller)))
    else:
        raise TypeError(
            f"controller must be a name, a ControllerSpec or a dict, got {type(controller).__name__}"
        )
    if gains:
        spec = spec.with_overrides(json.dumps(_plain(gains)))
    return spec


def config_of(env_or_config: Any = None) -> EnvConfig:
    """The environment configuration of ``env_or_config``: an ``EnvConfig``, a scenario preset
    name, a configuration JSON, an environment of this package (single, vector, SB3, possibly
    wrapped), or None (the ``uncertain`` preset)."""
    from spherical_gym.config import SCENARIO_PRESETS, make_config

    if env_or_config is None:
        return make_config("uncertain")
    if isinstance(env_or_config, EnvConfig):
        return env_or_config
    if isinstance(env_or_config, str):
        if env_or_config in SCENARIO_PRESETS:
            return make_config(env_or_config)
        if env_or_config.lstrip().startswith("{"):
            return EnvConfig.from_json(env_or_config)
        raise ValueError(
            f"unknown scenario {env_or_config!r}; valid: {', '.join(SCENARIO_PRESETS)} (or a config JSON)"
        )
    for candidate in (env_or_config, getattr(env_or_config, "unwrapped", None)):
        config = getattr(candidate, "config", None)
        if isinstance(config, EnvConfig):
            return config
    raise TypeError(
        "expected an EnvConfig, a scenario name, a config JSON or a spherical-gym environment, "
        f"got {type(env_or_config).__name__}"
    )


class ControllerPolicy:
    """A reference controller as a policy over batches of observations (Rust ``ControllerBatch``).

    Args:
        spec: the controller description.
        config: the environment configuration (nominal model, control period, observation scales).
        threads: threads for large batches (1: the calling thread; results do not depend on it).

    Per-environment controller state is kept between calls and reset where ``episode_start`` is
    true. A call with a different batch size starts fresh controllers for that size. Pickling
    keeps the spec, the configuration and the batch size (not the controller state).
    """

    def __init__(self, spec: ControllerSpec, config: EnvConfig, threads: int = 1) -> None:
        self.spec = spec
        self.config = config
        self.threads = int(threads)
        self.name = spec.kind
        self._batch: Any = None
        self._n = 0

    def _controllers(self, n: int) -> Any:
        if self._batch is None or self._n != n:
            self._batch = _native.ControllerBatch(self.spec, self.config, n, self.threads)
            self._n = n
        return self._batch

    @staticmethod
    def _as_batch(observation: Any) -> tuple[np.ndarray, bool]:
        obs = np.asarray(observation)
        if obs.dtype.kind not in "fiu":
            raise TypeError(f"`observation` must be a real numeric array, got dtype {obs.dtype}")
        if obs.ndim == 1:
            return obs[None, :], True
        if obs.ndim == 2 and obs.shape[0] > 0:
            return obs, False
        raise ValueError(f"`observation` must have shape (26,) or (N, 26) with N >= 1, got shape {obs.shape}")

    @staticmethod
    def _starts(episode_start: Any, n: int) -> np.ndarray | None:
        if episode_start is None:
            return None
        starts = np.asarray(episode_start)
        if starts.dtype.kind not in "biu":
            raise TypeError(f"`episode_start` must be a bool array, got dtype {starts.dtype}")
        if starts.size == 1:  # one flag for every environment
            return np.repeat(starts.astype(bool).reshape(-1), n)
        # Only (N,): a (2, 3) array for 6 environments is a caller's mistake, not a layout to flatten.
        if starts.shape != (n,):
            raise ValueError(
                f"`episode_start` must have shape ({n},) or be one flag, got {np.shape(episode_start)}"
            )
        return starts.astype(bool)

    def act(self, observation: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions a = clamp(τ/τ_max, −1, 1), float32, (3,) or (N, 3) like the input."""
        obs, single = self._as_batch(observation)
        actions = self._controllers(obs.shape[0]).act(obs, self._starts(episode_start, obs.shape[0]))
        return actions[0] if single else actions

    def torque(self, observation: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """The controllers' torque commands τ (N·m, float64) before the action map."""
        obs, single = self._as_batch(observation)
        tau = self._controllers(obs.shape[0]).act_torque(obs, self._starts(episode_start, obs.shape[0]))
        return tau[0] if single else tau

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's policy interface: ``(actions, state)``; ``state`` is passed through unchanged (the
        controller state lives in Rust), ``deterministic`` is ignored (the laws are deterministic)."""
        return self.act(observation, episode_start), state

    def reset(self) -> None:
        """Resets every controller."""
        if self._batch is not None:
            self._batch.reset()

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Same as :meth:`act` without episode starts."""
        return self.act(observation)

    def __getstate__(self) -> dict[str, Any]:
        return {
            "spec": self.spec.to_json(),
            "config": self.config.to_json(),
            "threads": self.threads,
            "n": self._n,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(  # type: ignore[misc]
            ControllerSpec.from_json(state["spec"]), EnvConfig.from_json(state["config"]), state["threads"]
        )
        if state.get("n"):
            self._controllers(int(state["n"]))

    def __repr__(self) -> str:
        return f"ControllerPolicy({self.spec.kind!r}, scenario={self.config.scenario!r})"


def make(
    name: str | ControllerSpec | Mapping[str, Any],
    env_or_config: Any = None,
    threads: int = 1,
    **gains: Any,
) -> ControllerPolicy:
    """A reference controller as an SB3-style policy.

    Args:
        name: a controller preset (:func:`names`), a ``ControllerSpec`` or a full description dict.
        env_or_config: where the controller takes the nominal model, control period and observation
            scales from (see :func:`config_of`; default the ``uncertain`` preset).
        threads: threads for large batches.
        **gains: gain overrides, e.g. ``k=[0.5, 0.5, 0.5]`` (``lambda`` is a Python keyword: pass
            ``**{"lambda": 20}``).

    Raises:
        ValueError: unknown controller (the message lists the valid ones) or invalid gains.
    """
    return ControllerPolicy(resolve_spec(name, **gains), config_of(env_or_config), threads)


def evaluate(
    name: str | ControllerSpec | Mapping[str, Any],
    config: Any,
    seeds: Sequence[int],
    threads: int = 0,
    **gains: Any,
) -> list[dict[str, Any]]:
    """Closed-loop episodes of a reference controller, entirely in Rust, one per seed.

    Returns:
        One dict per seed, in order: ``seed``, ``metrics`` (the docs/design.md#metrics dict) and
        ``termination`` (reason or None).

    Raises:
        TypeError: a seed or ``threads`` that is not an int (a float or bool is not truncated).
        ValueError: a seed outside [0, 2**64 - 1] or ``threads`` outside [0, 1024] (named).
    """
    checked = [_episode_seed(s, f"seeds[{i}]") for i, s in enumerate(seeds)]
    return _native.evaluate(config_of(config), resolve_spec(name, **gains), checked, _threads(threads))


def evaluate_trace(
    name: str | ControllerSpec | Mapping[str, Any], config: Any, seed: int, **gains: Any
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """One closed-loop episode in Rust with its trace: ``(result, trace)``, the trace holding ``t``
    (s), true angles ``q``, reference ``q_d`` (rad), commands ``tau_cmd`` and applied torques
    ``tau`` (N·m) per step."""
    return _native.evaluate_trace(config_of(config), resolve_spec(name, **gains), _episode_seed(seed, "seed"))


def _episode_seed(seed: Any, name: str) -> int:
    """``seed`` checked to be an integer in [0, 2**64 - 1] (a float or bool is refused, not truncated)."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"`{name}` must be an int, got {type(seed).__name__} ({seed!r})")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"invalid `{name}` = {int(seed)}: allowed an integer in [0, 2**64 - 1]")
    return int(seed)


def _threads(threads: Any) -> int:
    """``threads`` checked to be an integer in [0, 1024] (0 = every core, as the native pools)."""
    if isinstance(threads, bool) or not isinstance(threads, numbers.Integral):
        raise TypeError(f"`threads` must be an int, got {type(threads).__name__} ({threads!r})")
    if not 0 <= int(threads) <= _MAX_THREADS:
        raise ValueError(
            f"invalid `threads` = {int(threads)}: allowed an integer in [0, {_MAX_THREADS}] "
            "(0 = every core, 1 = the calling thread)"
        )
    return int(threads)
