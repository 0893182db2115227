"""Policies the evaluation can rank: built-in controllers, stable-baselines3 models, callables.

Policy strings accepted by the CLI:

- a built-in controller name (``smc``, ``aflsmc``, ``pid``, ``ctc``, their variants, and the
  presets tuned per scenario on the validation splits, ``aflsmc@noisy``), optionally with gain
  overrides as JSON after ``@``: ``smc_sat@{"phi": [0.05, 0.05, 0.05]}``,
  ``aflsmc@noisy@{"adaptation": false}``;
- the path of a safetensors policy file (``PATH.safetensors``, written by ``spherical-gym export``):
  the network's weights, the observation statistics and how to act with them
  (:class:`SafetensorsPolicy`). Loading it runs no code from the file, and the evaluation runs it
  in the Rust closed loop;
- the path of a stable-baselines3 ``.zip`` model file. The algorithm is read from the file (or
  given as ``ALGO:PATH``, e.g. ``sac:models/sac.zip``); VecNormalize statistics saved beside it
  (``<stem>_vecnormalize.pkl`` or ``vecnormalize.pkl``) are applied to the observations. A
  ``<stem>.json`` sidecar (a JSON object, as the training recipes write it) may give the
  decision hold ``action_repeat`` (an integer in [1, 1000]), whether the model was trained with
  VecNormalize (``vecnormalize``: true/false; without the key, or without a sidecar, it is taken
  to be true, so missing statistics are an error unless ``normalization=False``) and
  ``env_options`` limited to :data:`POLICY_ENV_OPTIONS`. **Loading a model file unpickles objects
  from it and can execute code**: :func:`resolve_policy` refuses ``.zip`` and ``.pkl`` files unless
  ``trust_pickle=True`` (``--trust-pickle``), and says how to export them instead;
- ``module:callable``: a function ``f(obs (N, 26) float32) -> actions (N, 3)``, or an object (or a
  zero-argument factory returning one) with a stable-baselines3 style ``predict``; an
  ``env_options`` attribute is limited to :data:`POLICY_ENV_OPTIONS` as well.

The suite defines the environment (scenario, trajectory, horizon, control period, physics,
metrics): a policy only brings how its actions become torque and how its observations are scaled.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import io
import json
import pickle
import zipfile
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "MAX_ACTION_REPEAT",
    "POLICY_ENV_OPTIONS",
    "SIDECAR_KEYS",
    "BuiltinPolicy",
    "CallablePolicy",
    "PickleRefused",
    "Policy",
    "SB3Policy",
    "SafetensorsPolicy",
    "builtin_names",
    "check_env_options",
    "resolve_policy",
]

SB3_ALGORITHMS = ("ppo", "sac", "td3", "a2c", "ddpg", "dqn", "tqc", "trpo", "ars", "crossq", "recurrentppo")

#: Environment options a policy may bring to a suite: how its action becomes torque (the action
#: mode, the residual mode's controller and share of τ_max) and how its observations are scaled.
#: None of them changes the plant, the trajectory, the horizon, the control period or the metrics,
#: which the suite (and its digest) define; observation scales change only what the policy sees
#: and the (unscored) training reward.
POLICY_ENV_OPTIONS = ("action_mode", "residual_controller", "residual_scale", "observation_scales")

#: Largest decision hold (control steps per decision) a sidecar may ask for: 1 s at 1 kHz.
MAX_ACTION_REPEAT = 1000

#: Keys of a model sidecar: the evaluation reads ``env_options``, ``action_repeat`` and
#: ``vecnormalize``; the others are what the training recipes record about the run.
SIDECAR_KEYS = (
    "env_options",
    "action_repeat",
    "vecnormalize",
    "config",
    "algo",
    "timesteps",
    "validation_score",
    "validation_suite",
)


def check_env_options(options: Any, source: str) -> dict[str, Any]:
    """Validates the environment options a policy brings; returns them as a new dict.

    Args:
        options: the options (a mapping).
        source: what they come from, for the messages (a sidecar path, a policy name).

    Raises:
        ValueError: not a mapping, a key outside :data:`POLICY_ENV_OPTIONS` (the message names
            the keys and lists the allowed ones), or an invalid value.
    """
    if not isinstance(options, Mapping):
        raise ValueError(f"{source}: `env_options` must be a JSON object, got {type(options).__name__}")
    unknown = sorted((k for k in options if k not in POLICY_ENV_OPTIONS), key=str)
    if unknown:
        raise ValueError(
            f"{source}: `env_options` key(s) {', '.join(repr(k) for k in unknown)} not allowed: the suite "
            f"defines the environment; a policy may set only {', '.join(POLICY_ENV_OPTIONS)}"
        )
    from spherical_gym._common import ActionOptions
    from spherical_gym.config import make_config

    try:
        ActionOptions.build(
            options.get("action_mode", "torque"),
            options.get("residual_controller"),
            options.get("residual_scale"),
        )
        if "observation_scales" in options:
            make_config(observation_scales=options["observation_scales"])
    except (ValueError, TypeError) as err:
        raise ValueError(f"{source}: invalid `env_options`: {err}") from None
    return dict(options)


def _check_action_repeat(value: Any, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_ACTION_REPEAT:
        raise ValueError(
            f"{source}: invalid `action_repeat` = {value!r}: allowed an integer in [1, {MAX_ACTION_REPEAT}]"
        )
    return value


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
    #: Whether :attr:`id` covers everything the actions depend on, so that a cached row of the
    #: same id may be reused. False for ``module:callable`` policies: their id covers only the
    #: module's source, not the weights or other files the callable may read.
    cacheable: bool = True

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


def _read_bytes(path: Path) -> bytes:
    """The whole content of ``path``, read once: a policy is loaded from, and its id hashed
    over, these same bytes (a file replaced between two reads would give an id describing
    another file than the one evaluated)."""
    return path.read_bytes()


def _digest(data: bytes) -> str:
    """The full SHA-256 hex digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def detect_algorithm(path: Path, data: bytes | None = None) -> str:
    """Reads the algorithm of a stable-baselines3 model file from its stored policy class.

    Args:
        path: the model file (named in messages).
        data: the file's content when already read (then ``path`` is not read again).

    Raises:
        ValueError: the file is missing, not a zip archive, or not a stable-baselines3 model.
    """
    if data is None:
        if not path.is_file():
            raise ValueError(f"model file {str(path)!r} does not exist")
        data = _read_bytes(path)
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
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


def _read_sidecar(path: Path, data: bytes | None) -> dict[str, Any]:
    """The validated sidecar ``path`` of a model from its content ``data`` (``{}`` when there is
    none: ``data`` None)."""
    if data is None:
        return {}
    try:
        meta = json.loads(data.decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{str(path)!r} is not valid JSON: {err}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{str(path)!r}: a model sidecar must be a JSON object, got a {type(meta).__name__}")
    unknown = sorted(k for k in meta if k not in SIDECAR_KEYS)
    if unknown:
        raise ValueError(
            f"{str(path)!r}: unknown sidecar key(s) {', '.join(map(repr, unknown))}; allowed: "
            f"{', '.join(SIDECAR_KEYS)} (environment options go under env_options)"
        )
    if "vecnormalize" in meta and not isinstance(meta["vecnormalize"], bool):
        raise ValueError(
            f"{str(path)!r}: invalid `vecnormalize` = {meta['vecnormalize']!r}: allowed true or false"
        )
    return meta


def _load_vecnormalize(path: Path, data: bytes) -> Any:
    """VecNormalize statistics from ``data``, the content of ``path``, checked to be VecNormalize
    for 26 observations.

    Raises:
        ValueError: corrupt or of another type (one line naming the file).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from spherical_gym._native import OBS_DIM

    try:
        stats = pickle.loads(data)
    except Exception as err:  # unpickling corrupt data fails with arbitrary exception types
        reason = " ".join(f"{type(err).__name__}: {err}".split())
        raise ValueError(f"{str(path)!r} is not readable VecNormalize statistics ({reason})") from None
    if not isinstance(stats, VecNormalize):
        raise ValueError(f"{str(path)!r} holds a {type(stats).__name__}, not VecNormalize statistics")
    mean = getattr(getattr(stats, "obs_rms", None), "mean", None)
    if stats.norm_obs and np.shape(mean) != (OBS_DIM,):
        raise ValueError(
            f"{str(path)!r}: VecNormalize statistics for observations of shape {np.shape(mean)}, "
            f"this environment's are ({OBS_DIM},)"
        )
    stats.training = False
    return stats


class SB3Policy(Policy):
    """A stable-baselines3 model file, with the VecNormalize statistics saved beside it.

    Args:
        path: the ``.zip`` model file.
        algo: the algorithm (read from the file when omitted).
        normalization: apply the VecNormalize statistics. Statistics are required unless the
            sidecar says ``"vecnormalize": false``; ``False`` evaluates on raw observations
            (the policy's id and label then say ``unnormalized``).

    Raises:
        TypeError: ``normalization`` is not a bool.
        ValueError: missing, corrupt or wrong-type model, statistics or sidecar (one line naming
            the file and the field).
    """

    def __init__(
        self,
        path: str | Path,
        algo: str | None = None,
        normalization: bool = True,
        on_unpickle: Callable[[Path], None] | None = None,
    ) -> None:
        # A truthy string such as "no" must not switch the statistics on.
        if not isinstance(normalization, bool | np.bool_):
            raise TypeError(f"`normalization` must be a bool, got {type(normalization).__name__}")
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"model file {str(self.path)!r} is a directory, not a model file (PATH.zip)")
        if not self.path.is_file():
            raise ValueError(f"model file {str(self.path)!r} does not exist")
        # Every file is read once: what is loaded and what the id (and ``sha256``) hashes are
        # the same bytes, even if a file is replaced meanwhile.
        model_bytes = _read_bytes(self.path)
        self.algo = (algo or detect_algorithm(self.path, model_bytes)).lower()
        if self.algo not in SB3_ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; one of {', '.join(SB3_ALGORITHMS)}")
        sidecar = self.path.with_suffix(".json")
        sidecar_bytes = _read_bytes(sidecar) if sidecar.is_file() else None
        meta = _read_sidecar(sidecar, sidecar_bytes)
        self.env_options = check_env_options(meta.get("env_options", {}), repr(str(sidecar)))
        self.action_repeat = _check_action_repeat(meta.get("action_repeat", 1), repr(str(sidecar)))
        # Without the key (or without a sidecar) the model is taken to be trained with
        # VecNormalize, as every training recipe is: missing statistics must not pass unnoticed.
        trained_normalized = meta.get("vecnormalize", True)
        candidates = (
            self.path.with_name(self.path.stem + "_vecnormalize.pkl"),
            self.path.with_name("vecnormalize.pkl"),
        )
        stats_path = next((c for c in candidates if c.is_file()), None)
        self.sidecar_path = sidecar if sidecar_bytes is not None else None
        self.stats_path: Path | None = None
        self.vecnormalize_skipped = not normalization and trained_normalized
        if normalization and trained_normalized and stats_path is None:
            why = (
                "its sidecar says it was trained with VecNormalize"
                if "vecnormalize" in meta
                else "it has no sidecar saying it was trained without VecNormalize"
            )
            looked = " or ".join(c.name for c in candidates)
            raise ValueError(
                f"no VecNormalize statistics for {str(self.path)!r} ({looked} beside it), and {why}: "
                "restore the statistics, or pass --no-normalization "
                "(normalization=False) to evaluate on raw observations"
            )
        #: Full SHA-256 of the bytes loaded, per file: ``model``, ``vecnormalize``, ``sidecar``.
        self.sha256: dict[str, str] = {"model": _digest(model_bytes)}
        if on_unpickle is not None:
            on_unpickle(self.path)
        try:
            self.model = _algorithm_class(self.algo).load(io.BytesIO(model_bytes), device="cpu")
        except Exception as err:
            reason = " ".join(str(err).split())
            raise ValueError(
                f"cannot load {str(self.path)!r} as a {self.algo.upper()} model: {reason}"
            ) from None
        self.vecnormalize = None
        if normalization and trained_normalized and stats_path is not None:
            if on_unpickle is not None:
                on_unpickle(stats_path)
            stats_bytes = _read_bytes(stats_path)
            self.vecnormalize = _load_vecnormalize(stats_path, stats_bytes)
            self.stats_path = stats_path
            self.sha256["vecnormalize"] = _digest(stats_bytes)
        if sidecar_bytes is not None:
            self.sha256["sidecar"] = _digest(sidecar_bytes)
        digest = "+".join(value[:16] for value in self.sha256.values())  # model+stats+sidecar
        self._hold = None
        if self.action_repeat > 1:
            from spherical_gym.wrappers import ActionHold

            self._hold = ActionHold(self._predict, self.action_repeat)
        self.id = f"sb3:{self.algo}:{self.path.name}:{digest}"
        self.label = self.path.stem
        if self.vecnormalize_skipped:
            self.id += ":unnormalized"
            self.label += "-unnormalized"
        self._state = None

    def describe(self) -> dict[str, Any]:
        """Plain-data description stored in results.json."""
        return {
            "kind": "sb3",
            "algorithm": self.algo,
            "path": str(self.path),
            "vecnormalize": self.vecnormalize is not None,
            "vecnormalize_skipped": self.vecnormalize_skipped,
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


class SafetensorsPolicy(Policy):
    """A safetensors policy file (``spherical-gym export`` writes them), evaluated in Rust.

    The file holds the deterministic actor's weights, the VecNormalize statistics and the metadata
    to act as stable-baselines3's ``predict(deterministic=True)`` does (``policy/src/format.rs``);
    every key and tensor is validated when it is loaded, and loading runs no code from it. The
    evaluation runs it in the Rust closed loop (:meth:`evaluate`), threads included, with no
    Python per step; :meth:`act` is the same network on a batch, for other uses.

    Raises:
        ValueError: missing file, a directory, or an invalid policy file (the message names the
            metadata key or the tensor and what is expected).
    """

    def __init__(self, path: str | Path) -> None:
        from spherical_gym._native import PolicyFile

        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"policy file {str(self.path)!r} is a directory, not a PATH.safetensors file")
        if not self.path.is_file():
            raise ValueError(f"policy file {str(self.path)!r} does not exist")
        # Read once: the id hashes the very bytes that are loaded (a file replaced between two
        # reads would give an id describing another file than the one evaluated).
        data = _read_bytes(self.path)
        self.native = PolicyFile.from_bytes(data, source=json.dumps(str(self.path)))
        self.metadata: dict[str, str] = dict(self.native.metadata)
        self.env_options = check_env_options(json.loads(self.native.env_options_json), repr(str(self.path)))
        self.action_repeat = int(self.native.action_repeat)
        #: Full SHA-256 of the bytes loaded.
        self.sha256 = _digest(data)
        self.digest = self.sha256[:16]
        self.id = f"safetensors:{self.path.name}:{self.digest}"
        self.label = self.path.stem
        self._hold: Any = None  # made by the first act(): the closed loop in Rust needs none

    def describe(self) -> dict[str, Any]:
        """Plain-data description stored in results.json."""

        def _json(key: str) -> Any:
            return json.loads(self.metadata[key]) if key in self.metadata else None

        return {
            "kind": "safetensors",
            "path": str(self.path),
            "sha256_16": self.digest,
            "algorithm": self.metadata.get("algorithm", ""),
            "architecture": list(self.native.architecture),
            "obs_normalization": _json("obs_normalization") is not None,
            "env_options": self.env_options,
            "action_repeat": self.action_repeat,
            "source": _json("source") or {},
        }

    def evaluate(self, config: Any, seeds: list[int], threads: int = 0) -> list[dict[str, Any]]:
        """Closed-loop episodes on ``config``, in Rust (``{"seed", "metrics", "termination"}``)."""
        return self.native.evaluate(config, [int(s) for s in seeds], threads=threads)

    def evaluate_trace(self, config: Any, seed: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """One closed-loop episode in Rust with its per-step trace (as ``baselines.evaluate_trace``)."""
        return self.native.evaluate_trace(config, int(seed))

    def act(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Actions (N, 3) for observations (N, 26), held for ``action_repeat`` steps."""
        if self.action_repeat == 1:
            return self._predict(obs, episode_start)
        if self._hold is None:
            from spherical_gym.wrappers import ActionHold

            self._hold = ActionHold(self._predict, self.action_repeat)
        return self._hold(obs, episode_start)

    def _predict(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        return self.native.predict(np.asarray(obs, dtype=np.float32))


class PickleRefused(ValueError):
    """A policy that needs unpickling was given without ``trust_pickle`` (``--trust-pickle``)."""


def _refuse_pickle(spec: str, path: Path) -> PickleRefused:
    if path.suffix == ".pkl":
        what = "a pickle file"
        how = (
            "a policy is a PATH.safetensors file (export a stable-baselines3 model with "
            "`spherical-gym export MODEL.zip --out POLICY.safetensors`; its statistics are read from "
            "MODEL_vecnormalize.pkl beside it)"
        )
    else:
        what = (
            "a stable-baselines3 model: loading it unpickles objects from it "
            "(and from its *_vecnormalize.pkl)"
        )
        out = path.with_suffix(".safetensors")
        how = (
            f"export it where it is trusted with `spherical-gym export {spec} --out {out}` and evaluate "
            f"{out}, or pass --trust-pickle (trust_pickle=True) if you trust this file"
        )
    return PickleRefused(f"policy {spec!r} is {what}, which can execute arbitrary code: refused; {how}")


class CallablePolicy(Policy):
    """``module:callable`` — a function of the observations or an object with ``predict``.

    Its id holds a hash of the module's source, but what the callable computes may also depend on
    files it reads (weights), other modules or the environment: its rows are never reused from a
    results file (:attr:`Policy.cacheable` is False); every run evaluates it again.
    """

    cacheable = False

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
        self.env_options = check_env_options(getattr(obj, "env_options", None) or {}, f"policy {target!r}")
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


def resolve_policy(
    spec: str,
    normalization: bool = True,
    trust_pickle: bool = False,
    on_unpickle: Callable[[Path], None] | None = None,
) -> Policy:
    """Turns a CLI policy string into a :class:`Policy` (see the module docstring).

    ``normalization=False`` evaluates stable-baselines3 models without their VecNormalize
    statistics (``--no-normalization``); other policies ignore it. A stable-baselines3 ``.zip``
    (or ``ALGO:PATH``) and any ``.pkl`` are refused (:class:`PickleRefused`, a ``ValueError``
    saying how to export) unless ``trust_pickle``; then ``on_unpickle(path)`` is called before
    each file is unpickled.

    Raises:
        ValueError: unknown name, a directory or non-model file, missing or corrupt model file or
            statistics, bad sidecar, bad gain JSON, import failure, an invalid policy file, a
            pickle without ``trust_pickle``.
    """
    if spec in builtin_names():  # a preset, tuned presets (NAME@SCENARIO) included
        return BuiltinPolicy(spec)
    if "@" in spec and not spec.endswith((".zip", ".safetensors", ".pkl")):
        # NAME@{gains} or NAME@SCENARIO@{gains}: the gains are the JSON after the last preset '@'.
        at = spec.find("@{")
        if at < 0:
            raise ValueError(
                f"unknown policy {spec!r}: not a built-in controller or tuned preset "
                f"({', '.join(builtin_names())}); gain overrides go after '@' as a JSON object"
            )
        name, gains_json = spec[:at], spec[at + 1 :]
        try:
            gains = json.loads(gains_json)
        except json.JSONDecodeError as err:
            raise ValueError(f"gains of policy {name!r} are not valid JSON: {err}") from None
        if not isinstance(gains, dict):
            raise ValueError(f"gains of policy {name!r} must be a JSON object, got {gains_json!r}")
        return BuiltinPolicy(name, gains)
    head, sep, tail = spec.partition(":")
    if sep and head.lower() in SB3_ALGORITHMS:
        if not trust_pickle and Path(tail).is_file():
            raise _refuse_pickle(spec, Path(tail))
        if not trust_pickle:
            raise ValueError(f"model file {tail!r} does not exist")
        return SB3Policy(tail, head, normalization=normalization, on_unpickle=on_unpickle)
    if spec in builtin_names():
        return BuiltinPolicy(spec)
    path = Path(spec)
    if spec and path.is_dir():
        models = sorted(p.name for p in path.glob("*.safetensors"))[:3]
        hint = f", e.g. {', '.join(str(path / m) for m in models)}" if models else ""
        raise ValueError(
            f"policy {spec!r} is a directory: give a policy file (PATH.safetensors, or a stable-baselines3 "
            f"PATH.zip with --trust-pickle){hint}"
        )
    if path.suffix == ".safetensors":
        return SafetensorsPolicy(spec)
    if path.suffix in (".zip", ".pkl") and not path.is_file():
        kind = "is a directory, not a model file" if path.is_dir() else "does not exist"
        raise ValueError(f"model file {spec!r} {kind}")
    if path.suffix in (".zip", ".pkl") and not trust_pickle:
        raise _refuse_pickle(spec, path)
    if path.suffix == ".zip":
        return SB3Policy(spec, normalization=normalization, on_unpickle=on_unpickle)
    if spec and path.is_file():
        raise ValueError(
            f"policy {spec!r} is a file but not a policy file: give a PATH.safetensors policy (or a "
            "stable-baselines3 PATH.zip model, ALGO:PATH for one saved under another name, "
            "with --trust-pickle)"
        )
    if sep and head and tail and "/" not in head:
        return CallablePolicy(spec)
    return BuiltinPolicy(spec)
