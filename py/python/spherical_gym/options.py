"""The options of an environment: one validated, immutable value shared by the environment classes.

:class:`EnvOptions` holds everything that defines what an environment simulates and how it reads
its actions: the configuration keywords of :func:`spherical_gym.make_config` (``scenario`` or
``config``, ``trajectory``, ``dt``, ``substeps``, ``horizon``, ``reward_weights``,
``observation_scales``, ``overrides``) and the action keywords (``action_mode``,
``residual_controller``, ``residual_scale``, ``action_clip``). It is validated once, when it is
built, and resolves to the native configuration (:attr:`EnvOptions.env_config`) and the action
settings (:attr:`EnvOptions.action`)::

    opts = EnvOptions(scenario="disturbed", horizon=1000, action_mode="residual", residual_scale=0.2)
    env = SphericalActuatorEnv(options=opts)          # or SphericalActuatorEnv(scenario="disturbed", ...)
    venv = SphericalVectorEnv(num_envs=64, options=opts)
    assert env.options == venv.options == opts

What is specific to one class (``render_mode``, ``num_envs``, ``threads``, ``autoreset_mode``,
``seed``, ...) stays a keyword of that class.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from spherical_gym import _native
from spherical_gym._common import ActionOptions, batch_seed
from spherical_gym.config import ConfigLike, parse_config, resolve_config
from spherical_gym.registration import RegisteredScenario, scenario_for

__all__ = ["OPTION_NAMES", "EnvOptions", "native_batch"]

#: The mapping-valued options (kept as read-only copies).
_MAPPINGS = ("reward_weights", "observation_scales", "overrides")


@dataclass(frozen=True, eq=False)
class EnvOptions:
    """What an environment simulates and how it reads its actions (validated, immutable).

    Building the options validates every value and resolves the configuration; an invalid one
    raises at once, naming the option and what it allows. The environment classes
    (:class:`~spherical_gym.env.SphericalActuatorEnv`,
    :class:`~spherical_gym.vector.SphericalVectorEnv`, :class:`~spherical_gym.sb3.SphericalVecEnv`)
    take these keywords one by one (as ``gymnasium.make`` passes them) or as ``options=``, and
    expose theirs as ``env.options``.

    Attributes:
        scenario: scenario preset, one of :data:`~spherical_gym.SCENARIO_PRESETS` (``nominal``,
            ``uncertain``, ``disturbed``, ``noisy``, ``stress``). With neither ``scenario`` nor
            ``config`` the base is ``uncertain`` (the paper's uncertain case).
        config: a full configuration instead of a preset: an ``EnvConfig``, its JSON text or its
            dict (stored as the parsed ``EnvConfig``). Not together with ``scenario``; it replaces
            a registered id's default scenario.
        trajectory: a trajectory preset name (:data:`~spherical_gym.TRAJECTORY_PRESETS`) or a
            trajectory dict (see :func:`~spherical_gym.make_config`).
        dt: control period in s, in (0, 0.1].
        substeps: the minimum number of RK4 substeps per control period, in [1, 1000] (more are
            added where the friction mode is stiff; docs/physics.md).
        horizon: episode length in control steps (truncation).
        reward_weights: any of ``tracking``, ``rate``, ``effort``, ``smoothness``,
            ``termination_penalty`` (merged into the base's weights; a read-only copy).
        observation_scales: any of ``angle_error_rad``, ``rate_error_rad_s``, ``angle_rad``,
            ``rate_rad_s``, ``accel_rad_s2`` (a read-only copy).
        overrides: a nested dict deep-merged into the configuration JSON last (a read-only copy).
        action_mode: ``"torque"`` (default; τ_cmd = a·τ_max) or ``"residual"``
            (τ_cmd = τ_ctrl + s·a·τ_max, τ_ctrl from ``residual_controller``).
        residual_controller: residual mode only: a controller preset name (``smc``, ``aflsmc``,
            ``ctc``, any of :data:`~spherical_gym._common.RESIDUAL_CONTROLLERS`, the tuned presets
            ``<base>@<scenario>`` such as ``aflsmc@noisy`` with their estimators included) or a
            ``ControllerSpec``; None means ``aflsmc``. A policy file records the name and the
            leaderboard builds the same controller.
        residual_scale: residual mode only: s ∈ (0, 1]; None means 1.
        action_clip: clip actions to [-1, 1] instead of rejecting out-of-range ones.
        env_config: the resolved native configuration (derived, not an argument).
        action: the resolved action settings, defaults filled in (derived, not an argument).

    Raises:
        ValueError: an unknown name or key, an out-of-range value, ``scenario`` together with
            ``config``, or a residual option in torque mode (the message names the option and
            lists or bounds the allowed values).
        TypeError: an option of the wrong type.

    Two options are equal when they hold the same values (``EnvOptions(horizon=5000)`` and
    ``EnvOptions()`` describe the same environment but are not equal; compare ``env_config`` and
    ``action`` for that). Options pickle, copy and hash by their values.
    """

    scenario: str | None = None
    config: ConfigLike | None = None
    trajectory: str | Mapping[str, Any] | None = None
    dt: float | None = None
    substeps: int | None = None
    horizon: int | None = None
    reward_weights: Mapping[str, float] | None = None
    observation_scales: Mapping[str, float] | None = None
    overrides: Mapping[str, Any] | None = None
    action_mode: str = "torque"
    residual_controller: str | _native.ControllerSpec | None = None
    residual_scale: float | None = None
    action_clip: bool = False
    env_config: _native.EnvConfig = field(init=False, repr=False)
    action: ActionOptions = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # An id's registered default scenario yields to an explicit `config` (registration.py).
        scenario = scenario_for(self.scenario, self.config)
        config = None if self.config is None else parse_config(self.config)
        env_config = resolve_config(
            scenario=scenario,
            config=config,
            trajectory=self.trajectory,
            dt=self.dt,
            substeps=self.substeps,
            horizon=self.horizon,
            reward_weights=self.reward_weights,
            observation_scales=self.observation_scales,
            overrides=self.overrides,
        )
        action = ActionOptions.build(
            self.action_mode, self.residual_controller, self.residual_scale, self.action_clip
        )
        # Validated: store the normalized values (plain names, read-only copies of mappings).
        values: dict[str, Any] = {
            "scenario": None if scenario is None else str(scenario),
            "config": config,
            "trajectory": _frozen(self.trajectory),
            "action_clip": action.action_clip,
            "residual_scale": None if self.residual_scale is None else action.residual_scale,
            "env_config": env_config,
            "action": action,
        }
        values.update({name: _frozen(getattr(self, name)) for name in _MAPPINGS})
        for name, value in values.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_keywords(cls, options: EnvOptions | None = None, **keywords: Any) -> EnvOptions:
        """The options of an environment constructor: ``options``, or the keywords one by one.

        Args:
            options: prebuilt options; every other keyword must then keep its default (an id's
                registered scenario, which ``gymnasium.make`` always passes, is dropped).
            **keywords: the fields of :class:`EnvOptions` (see its attributes).

        Raises:
            TypeError: ``options`` is not an ``EnvOptions``, or an unknown keyword.
            ValueError: ``options`` together with other option keywords, or an invalid value.
        """
        if options is None:
            return cls(**keywords)
        if not isinstance(options, EnvOptions):
            raise TypeError(f"`options` must be an EnvOptions, got {type(options).__name__}")
        unknown = sorted(set(keywords) - set(OPTION_NAMES))
        if unknown:
            raise TypeError(f"unknown option keyword(s) {unknown}; valid: {', '.join(OPTION_NAMES)}")
        given = [
            name
            for name, value in keywords.items()
            if not _is_default(name, value) and not (name == "scenario" and type(value) is RegisteredScenario)
        ]
        if given:
            names = ", ".join(f"`{n}`" for n in given)
            raise ValueError(f"pass either `options` or the option keyword(s) {names}, not both")
        return options

    def replace(self, **changes: Any) -> EnvOptions:
        """New options with ``changes`` applied (validated like the constructor)."""
        return dataclasses.replace(self, **changes)

    def to_kwargs(self) -> dict[str, Any]:
        """The options that differ from their defaults, as constructor keywords (mappings as dicts).

        ``EnvOptions(**opts.to_kwargs()) == opts``; the dict also works as the keywords of any
        environment class and of ``gymnasium.make``.
        """
        out: dict[str, Any] = {}
        for name in OPTION_NAMES:
            value = getattr(self, name)
            if not _is_default(name, value):
                out[name] = _thawed(value)
        return out

    def native_env(self) -> _native.Env:
        """A new native single environment (``spherical_gym._native.Env``) for these options."""
        action = self.action
        if action.action_mode == "residual":
            from spherical_gym import _residual

            return _residual.make_env(self.env_config, action)
        return _native.Env(
            self.env_config, 0, action_clip=action.action_clip, action_scale=action.action_scale
        )

    def native_batch(
        self, num_envs: int, seed: int = 0, autoreset_mode: str = "next_step", threads: int = 1
    ) -> _native.BatchEnv:
        """A new native batch of ``num_envs`` environments for these options.

        Args:
            num_envs: number of environments, an integer >= 1.
            seed: base seed of the native generators (environment i gets ``seed + i``), an integer
                in [0, 2**64 - num_envs].
            autoreset_mode: ``"next_step"``, ``"same_step"`` or ``"disabled"``.
            threads: 1 (calling thread), 0 (every core) or k > 1 worker threads.

        Raises:
            TypeError: ``num_envs``, ``threads`` or ``seed`` is not an int.
            ValueError: ``num_envs`` < 1, ``threads`` < 0 or ``seed`` outside
                [0, 2**64 - num_envs] (it would wrap).
        """
        return native_batch(self.env_config, num_envs, seed, autoreset_mode, threads, self.action)

    # ------------------------------------------------------------------ value semantics
    def _key(self) -> tuple[Any, ...]:
        """The options' values in a comparable, hashable form."""
        return tuple(_comparable(getattr(self, name)) for name in OPTION_NAMES)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, EnvOptions):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        given = ", ".join(f"{k}={v!r}" for k, v in self.to_kwargs().items())
        return f"EnvOptions({given})"

    def __reduce__(self) -> tuple[Any, ...]:
        # The read-only mappings do not pickle: rebuild (and revalidate) from the plain values.
        return (_rebuild, (self.to_kwargs(),))


#: The option keywords, in constructor order.
OPTION_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EnvOptions) if f.init)

_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(EnvOptions) if f.init}


def _rebuild(kwargs: dict[str, Any]) -> EnvOptions:
    """Unpickling: the options of ``kwargs``."""
    return EnvOptions(**kwargs)


def _is_default(name: str, value: Any) -> bool:
    default = _DEFAULTS[name]
    if default is None:
        return value is None
    return type(value) is type(default) and value == default


def _frozen(value: Any) -> Any:
    """A mapping as a read-only deep copy (the caller's later changes do not reach the options)."""
    if isinstance(value, Mapping):
        return MappingProxyType(copy.deepcopy(dict(value)))
    return value


def _thawed(value: Any) -> Any:
    """A read-only mapping as a plain (deep-copied) dict."""
    if isinstance(value, MappingProxyType):
        return copy.deepcopy(dict(value))
    return value


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serializable")


def _comparable(value: Any) -> Any:
    """A hashable stand-in of an option value (mappings and controller specs by their JSON)."""
    if isinstance(value, Mapping):
        return ("mapping", json.dumps(dict(value), sort_keys=True, default=_json_default))
    if isinstance(value, _native.ControllerSpec):
        return ("controller", value.to_json())
    return value


def native_batch(
    config: _native.EnvConfig,
    num_envs: int,
    seed: int,
    autoreset_mode: str,
    threads: int,
    action: ActionOptions,
) -> _native.BatchEnv:
    """The native batch of ``config`` and ``action`` (residual mode adds the built-in controller).

    Raises:
        TypeError: ``num_envs``, ``threads`` or ``seed`` is not an int.
        ValueError: ``num_envs`` < 1, ``threads`` < 0 or ``seed`` outside [0, 2**64 - num_envs]
            (environment i gets ``seed + i``; a larger base would wrap).
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer):
        raise TypeError(f"`num_envs` must be an int, got {type(num_envs).__name__}")
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer):
        raise TypeError(f"`threads` must be an int, got {type(threads).__name__}")
    if num_envs < 1:
        raise ValueError(f"invalid `num_envs` = {num_envs}: allowed an integer >= 1")
    if threads < 0:
        raise ValueError(f"invalid `threads` = {threads}: allowed an integer >= 0 (0 = every core)")
    # The native batch seeds environment i with seed.wrapping_add(i): refuse what would wrap.
    seed = batch_seed(seed, int(num_envs))
    if action.action_mode == "residual":
        from spherical_gym import _residual

        return _residual.make_batch(config, int(num_envs), seed, autoreset_mode, int(threads), action)
    return _native.BatchEnv(
        config,
        int(num_envs),
        seed=seed,
        autoreset_mode=autoreset_mode,
        threads=int(threads),
        action_clip=action.action_clip,
        action_scale=action.action_scale,
    )
