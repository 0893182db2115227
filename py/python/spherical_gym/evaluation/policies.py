"""Policies the evaluation can rank: built-in controllers, stable-baselines3 models, callables.

Policy strings accepted by the CLI:

- a built-in controller name (``smc``, ``aflsmc``, ``pid``, ``ctc``, their variants), optionally
  with gain overrides as JSON after ``@``: ``smc_sat@{"phi": [0.05, 0.05, 0.05]}``;
- the path of a stable-baselines3 ``.zip`` model file. The algorithm is read from the file (or
  given as ``ALGO:PATH``, e.g. ``sac:models/sac.zip``); VecNormalize statistics saved beside it
  (``<stem>_vecnormalize.pkl`` or ``vecnormalize.pkl``) are applied to the observations, and a
  ``<stem>.json`` sidecar may set environment options (``{"action_mode": "residual",
  "residual_controller": "aflsmc"}``). **Loading a model file unpickles objects from it and can
  execute code: load only files you trust.**
- ``module:callable``: a function ``f(obs (N, 26) float32) -> actions (N, 3)``, or an object (or a
  zero-argument factory returning one) with a stable-baselines3 style ``predict``.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import json
import pickle
import zipfile
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["BuiltinPolicy", "CallablePolicy", "Policy", "SB3Policy", "builtin_names", "resolve_policy"]

SB3_ALGORITHMS = ("ppo", "sac", "td3", "a2c", "ddpg", "dqn", "tqc", "trpo", "ars", "crossq", "recurrentppo")


def builtin_names() -> list[str]:
    """Names of the built-in reference controllers and their variants."""
    from spherical_gym import baselines

    return list(baselines.names())


class Policy(ABC):
    """Something that maps a batch of observations to a batch of actions in [-1, 1]."""

    #: Stable identity used for caching results (changes when the policy changes).
    id: str
    #: Short name shown in tables and plots.
    label: str
    #: Environment options the policy needs (e.g. residual action mode).
    env_options: dict[str, Any]

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """Plain-data description stored in results.json."""

    @abstractmethod
    def act(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Actions (N, 3) for observations (N, 26); ``episode_start`` marks new episodes."""


class BuiltinPolicy(Policy):
    """A reference controller computed in Rust (closed-loop evaluation runs entirely in Rust)."""

    def __init__(self, name: str, gains: dict[str, Any] | None = None) -> None:
        known = builtin_names()
        if name not in known:
            raise ValueError(
                f"unknown policy {name!r}: not a built-in controller ({', '.join(known)}), "
                "a model file path, or module:callable"
            )
        self.name = name
        self.gains = dict(gains or {})
        suffix = "@" + json.dumps(self.gains, sort_keys=True, separators=(",", ":")) if self.gains else ""
        self.id = f"builtin:{name}{suffix}"
        self.label = f"{name}{suffix}"
        self.env_options = {}

    def describe(self) -> dict[str, Any]:
        """Plain-data description stored in results.json."""
        return {"kind": "builtin", "name": self.name, "gains": self.gains}

    def act(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Actions (N, 3) for observations (N, 26)."""
        raise RuntimeError("built-in controllers run in the Rust closed loop (evaluation.runner)")


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def detect_algorithm(path: Path) -> str:
    """Reads the algorithm of a stable-baselines3 model file from its stored policy class.

    Raises:
        ValueError: the file is missing, not a zip archive, or not a stable-baselines3 model.
    """
    if not path.is_file():
        raise ValueError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{str(path)!r} is not a readable stable-baselines3 model file ({err})") from None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")
    for algo in SB3_ALGORITHMS:
        if algo in parts:
            return algo
    # On-policy algorithms share stable_baselines3.common.policies: tell them by their parameters.
    if "clip_range" in data:
        return "ppo"
    if "cg_max_steps" in data:
        return "trpo"
    if "normalize_advantage" in data or "rms_prop_eps" in data:
        return "a2c"
    raise ValueError(
        f"cannot tell the algorithm of {str(path)!r} (policy module {module!r}); "
        f"give it as ALGO:PATH with ALGO one of {', '.join(SB3_ALGORITHMS)}"
    )


def _algorithm_class(algo: str) -> type:
    if algo in ("ppo", "sac", "td3", "a2c", "ddpg", "dqn"):
        module = importlib.import_module("stable_baselines3")
    else:
        try:
            module = importlib.import_module("sb3_contrib")
        except ImportError:
            raise ValueError(f"algorithm {algo!r} needs sb3-contrib (pip install sb3-contrib)") from None
    classes = {name.lower(): getattr(module, name) for name in dir(module) if name[:1].isupper()}
    return classes[algo]


class SB3Policy(Policy):
    """A stable-baselines3 model file, with VecNormalize statistics when saved beside it."""

    def __init__(self, path: str | Path, algo: str | None = None) -> None:
        self.path = Path(path)
        self.algo = (algo or detect_algorithm(self.path)).lower()
        if self.algo not in SB3_ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; one of {', '.join(SB3_ALGORITHMS)}")
        digest = _file_digest(self.path)
        try:
            self.model = _algorithm_class(self.algo).load(self.path, device="cpu")
        except Exception as err:
            raise ValueError(
                f"cannot load {str(self.path)!r} as a {self.algo.upper()} model: {err}"
            ) from None
        self.vecnormalize = None
        for stats in (
            self.path.with_name(self.path.stem + "_vecnormalize.pkl"),
            self.path.with_name("vecnormalize.pkl"),
        ):
            if stats.is_file():
                with open(stats, "rb") as fh:
                    self.vecnormalize = pickle.load(fh)
                digest += "+" + _file_digest(stats)
                break
        sidecar = self.path.with_suffix(".json")
        self.env_options = {}
        self.action_repeat = 1
        if sidecar.is_file():
            try:
                meta = json.loads(sidecar.read_text())
            except json.JSONDecodeError as err:
                raise ValueError(f"{str(sidecar)!r} is not valid JSON: {err}") from None
            self.env_options = dict(meta.get("env_options", {}))
            self.action_repeat = int(meta.get("action_repeat", 1))
            digest += "+" + _file_digest(sidecar)
        self._hold = None
        if self.action_repeat > 1:
            from spherical_gym.wrappers import ActionHold

            self._hold = ActionHold(self._predict, self.action_repeat)
        self.id = f"sb3:{self.algo}:{self.path.name}:{digest}"
        self.label = self.path.stem
        self._state = None

    def describe(self) -> dict[str, Any]:
        """Plain-data description stored in results.json."""
        return {
            "kind": "sb3",
            "algorithm": self.algo,
            "path": str(self.path),
            "vecnormalize": self.vecnormalize is not None,
            "env_options": self.env_options,
            "action_repeat": self.action_repeat,
        }

    def act(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Actions (N, 3) for observations (N, 26) (held for ``action_repeat`` steps)."""
        if self._hold is not None:
            return self._hold(obs, episode_start)
        return self._predict(obs, episode_start)

    def _predict(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs)
        actions, self._state = self.model.predict(
            obs, state=self._state, episode_start=episode_start, deterministic=True
        )
        return np.asarray(actions, dtype=np.float32)


class CallablePolicy(Policy):
    """``module:callable`` — a function of the observations or an object with ``predict``."""

    def __init__(self, target: str) -> None:
        module_name, _, attr = target.partition(":")
        try:
            module = importlib.import_module(module_name)
            obj = getattr(module, attr)
        except (ImportError, AttributeError) as err:
            raise ValueError(f"cannot import policy {target!r}: {err}") from None
        if inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict") and _takes_no_args(obj)):
            obj = obj()
        self.obj: Any = obj
        source = ""
        try:
            source = inspect.getsource(module)
        except (OSError, TypeError):
            pass
        self.id = f"callable:{target}:{hashlib.sha256(source.encode()).hexdigest()[:12]}"
        self.label = attr
        self.env_options = dict(getattr(obj, "env_options", {}) or {})
        self._state = None

    def describe(self) -> dict[str, Any]:
        """Plain-data description stored in results.json."""
        return {"kind": "callable", "target": self.id.split(":", 1)[1].rsplit(":", 1)[0]}

    def act(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Actions (N, 3) for observations (N, 26)."""
        if hasattr(self.obj, "predict"):
            actions, self._state = self.obj.predict(
                obs, state=self._state, episode_start=episode_start, deterministic=True
            )
        else:
            actions = self.obj(obs)
        return np.asarray(actions, dtype=np.float32)


def _takes_no_args(fn: Callable[..., Any]) -> bool:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return False
    return all(
        p.default is not p.empty or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        for p in sig.parameters.values()
    )


def resolve_policy(spec: str) -> Policy:
    """Turns a CLI policy string into a :class:`Policy` (see the module docstring).

    Raises:
        ValueError: unknown name, missing or corrupt model file, bad gain JSON, import failure.
    """
    if "@" in spec and not spec.endswith(".zip"):
        name, _, gains_json = spec.partition("@")
        try:
            gains = json.loads(gains_json)
        except json.JSONDecodeError as err:
            raise ValueError(f"gains of policy {name!r} are not valid JSON: {err}") from None
        if not isinstance(gains, dict):
            raise ValueError(f"gains of policy {name!r} must be a JSON object, got {gains_json!r}")
        return BuiltinPolicy(name, gains)
    head, sep, tail = spec.partition(":")
    if sep and head.lower() in SB3_ALGORITHMS:
        return SB3Policy(tail, head)
    if spec.endswith(".zip") or Path(spec).suffix == ".zip":
        return SB3Policy(spec)
    if sep and head and tail and "/" not in head:
        return CallablePolicy(spec)
    return BuiltinPolicy(spec)
