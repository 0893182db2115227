"""Building environment configurations: presets, trajectory choice, timing and overrides.

Every environment of the package is defined by one :class:`spherical_gym._native.EnvConfig`, a
validated JSON document (docs/design.md: plant model, scenarios, trajectories, observation and
reward). :func:`make_config` builds one from a scenario preset with the usual knobs as arguments;
anything else can be changed with ``overrides``, a (nested) dict deep-merged into the preset's
JSON::

    cfg = make_config("disturbed", trajectory="cone", horizon=2000,
                      overrides={"scenario": {"friction_scale": [0.5, 3.0]}})

Invalid values raise ``ValueError`` naming the field by its dotted path and the allowed range
(e.g. ``invalid `dt_s` = -1: allowed finite, in [1e-6, 0.1] s``); unknown preset names and unknown
keys list the valid ones.
"""

from __future__ import annotations

import copy
import json
import math
import numbers
from collections.abc import Mapping
from typing import Any

from spherical_gym._native import SCENARIO_PRESETS, TRAJECTORY_PRESETS, EnvConfig, trajectory_preset_json

__all__ = [
    "SCENARIO_PRESETS",
    "TRAJECTORY_PRESETS",
    "ConfigLike",
    "config_to_dict",
    "make_config",
    "parse_config",
    "resolve_config",
    "trajectory_preset",
]

#: What the environment classes accept as ``config``: a native config, its JSON text or its dict.
ConfigLike = EnvConfig | str | Mapping[str, Any]


def config_to_dict(config: EnvConfig) -> dict[str, Any]:
    """The configuration as a plain (JSON) dict."""
    return json.loads(config.to_json())


def trajectory_preset(name: str) -> dict[str, Any]:
    """The JSON dict of trajectory preset ``name`` (one of :data:`TRAJECTORY_PRESETS`).

    Raises:
        ValueError: unknown name (the message lists the valid ones).
    """
    if not isinstance(name, str):
        raise TypeError(f"trajectory preset name must be a str, got {type(name).__name__}")
    if name not in TRAJECTORY_PRESETS:
        raise ValueError(f"unknown trajectory preset {name!r}; valid: {', '.join(TRAJECTORY_PRESETS)}")
    return json.loads(trajectory_preset_json(name))


def _deep_merge(base: dict[str, Any], update: Mapping[str, Any], path: str) -> dict[str, Any]:
    """``base`` updated by ``update`` recursively; keys must exist in ``base``.

    A ``trajectory`` update that names another ``kind`` replaces the trajectory instead (its
    fields differ); missing fields then take their documented defaults.
    """
    out = dict(base)
    for key, value in update.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in base:
            valid = ", ".join(sorted(base)) or "(none)"
            raise ValueError(f"unknown configuration key {where!r}; valid keys here: {valid}")
        current = base[key]
        if key == "trajectory" and not path and isinstance(value, Mapping):
            kind = value.get("kind", current.get("kind"))
            if kind != current.get("kind"):
                out[key] = dict(value)
                continue
        if isinstance(current, dict) and isinstance(value, Mapping):
            out[key] = _deep_merge(current, value, where)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _number(name: str, value: Any, integer: bool = False, field: str | None = None) -> float | int:
    """``value`` as a float (or int), rejecting other types and non-finite values by name."""
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind):
        wanted = "an int" if integer else "a real number"
        raise TypeError(f"`{name}` must be {wanted}, got {type(value).__name__} ({value!r})")
    field = field or name
    if integer:
        # The range is checked by `EnvConfig.from_json`, whose error names the field and states
        # the validated range (e.g. `horizon_steps` in [1, 100000000]).
        return int(value)
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"invalid `{field}` = {value}: allowed a finite number")
    return value


def _check_finite(doc: Any, path: str) -> None:
    """Rejects NaN/inf anywhere in a JSON document, naming the field (JSON cannot carry them)."""
    if isinstance(doc, Mapping):
        for key, value in doc.items():
            _check_finite(value, f"{path}.{key}" if path else str(key))
    elif isinstance(doc, list | tuple):
        for i, value in enumerate(doc):
            _check_finite(value, f"{path}[{i}]")
    elif isinstance(doc, numbers.Real) and not isinstance(doc, numbers.Integral) and not math.isfinite(doc):
        raise ValueError(f"invalid `{path}` = {doc}: allowed a finite number")


def _checked_mapping(name: str, value: Any, allowed: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise TypeError(f"`{name}` must be a dict, got {type(value).__name__}")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ValueError(f"unknown `{name}` keys {unknown}; valid: {', '.join(allowed)}")
    section = {"reward_weights": "reward", "observation_scales": "observation"}.get(name, name)
    return {key: _number(f"{name}[{key!r}]", v, field=f"{section}.{key}") for key, v in value.items()}


def parse_config(config: ConfigLike) -> EnvConfig:
    """``config`` as a native configuration: an ``EnvConfig`` as is, its JSON text or dict parsed.

    Raises:
        ValueError: invalid JSON or an invalid configuration (the message names the field).
        TypeError: ``config`` is none of these types.
    """
    if isinstance(config, EnvConfig):
        return config
    if isinstance(config, str):
        return EnvConfig.from_json(config)
    if isinstance(config, Mapping):
        return EnvConfig.from_json(json.dumps(config, default=_json_default))
    raise TypeError(f"`config` must be an EnvConfig, a JSON str or a dict, got {type(config).__name__}")


def _from_config_like(config: ConfigLike) -> dict[str, Any]:
    return config_to_dict(parse_config(config))


def resolve_config(
    scenario: str | None = None,
    config: ConfigLike | None = None,
    trajectory: str | Mapping[str, Any] | None = None,
    dt: float | None = None,
    substeps: int | None = None,
    horizon: int | None = None,
    reward_weights: Mapping[str, float] | None = None,
    observation_scales: Mapping[str, float] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> EnvConfig:
    """The configuration of the environment options' configuration keywords.

    :class:`spherical_gym.options.EnvOptions` resolves its configuration with this function (the
    environment classes build their options, so they resolve through it too).

    ``config`` (a native config, its JSON or its dict) replaces the scenario preset as the base;
    passing both ``scenario`` and ``config`` is an error. The other arguments modify the base as
    in :func:`make_config`. With neither, the base is the ``uncertain`` preset (the paper's case).
    """
    if config is not None and scenario is not None:
        raise ValueError("pass either `scenario` (a preset name) or `config`, not both")
    if config is None:
        return make_config(
            scenario if scenario is not None else "uncertain",
            trajectory=trajectory,
            dt=dt,
            substeps=substeps,
            horizon=horizon,
            reward_weights=reward_weights,
            observation_scales=observation_scales,
            overrides=overrides,
        )
    base = _from_config_like(config)
    if all(
        v is None for v in (trajectory, dt, substeps, horizon, reward_weights, observation_scales, overrides)
    ):
        return config if isinstance(config, EnvConfig) else EnvConfig.from_json(json.dumps(base))
    return _build(base, trajectory, dt, substeps, horizon, reward_weights, observation_scales, overrides)


def make_config(
    scenario: str = "uncertain",
    trajectory: str | Mapping[str, Any] | None = None,
    dt: float | None = None,
    substeps: int | None = None,
    horizon: int | None = None,
    reward_weights: Mapping[str, float] | None = None,
    observation_scales: Mapping[str, float] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> EnvConfig:
    """A validated configuration from scenario preset ``scenario`` and modifications.

    Args:
        scenario: scenario preset, one of :data:`SCENARIO_PRESETS` (``nominal``, ``uncertain``,
            ``disturbed``, ``noisy``, ``stress``). The preset brings its trajectory (``multi_sine``;
            ``aggressive`` for ``stress``), 5 s episodes at dt = 1 ms.
        trajectory: a trajectory preset name (:data:`TRAJECTORY_PRESETS`) or a trajectory dict
            (``{"kind": "cone", "half_angle_rad": 0.3, "frequency_hz": 0.5}``; omitted fields take
            their defaults). A dict without ``kind`` is merged into the current trajectory. Naming
            ``aggressive`` raises the trajectory limits to at least the stress limits it is
            designed for.
        dt: control period ``dt_s`` in s, in (0, 0.1].
        substeps: the minimum number of RK4 substeps per control period, in [1, 1000] (more are
            added where the friction mode is stiff; docs/physics.md).
        horizon: episode length ``horizon_steps`` in control steps (truncation).
        reward_weights: any of ``tracking``, ``rate``, ``effort``, ``smoothness``,
            ``termination_penalty`` (merged into the preset's weights).
        observation_scales: any of ``angle_error_rad``, ``rate_error_rad_s``, ``angle_rad``,
            ``rate_rad_s``, ``accel_rad_s2``.
        overrides: a nested dict deep-merged into the configuration JSON last (see
            ``EnvConfig.to_json()`` for the keys).

    Returns:
        The native, validated configuration.

    Raises:
        ValueError: unknown preset or key, or an invalid value (the message names the field and its
            allowed range).
        TypeError: an argument of the wrong type.
    """
    if not isinstance(scenario, str):
        raise TypeError(f"`scenario` must be a preset name (str), got {type(scenario).__name__}")
    if scenario not in SCENARIO_PRESETS:
        raise ValueError(f"unknown scenario preset {scenario!r}; valid: {', '.join(SCENARIO_PRESETS)}")
    base = config_to_dict(EnvConfig.preset(scenario))
    return _build(base, trajectory, dt, substeps, horizon, reward_weights, observation_scales, overrides)


def _build(
    base: dict[str, Any],
    trajectory: str | Mapping[str, Any] | None,
    dt: float | None,
    substeps: int | None,
    horizon: int | None,
    reward_weights: Mapping[str, float] | None,
    observation_scales: Mapping[str, float] | None,
    overrides: Mapping[str, Any] | None,
) -> EnvConfig:
    doc = copy.deepcopy(base)
    if trajectory is not None:
        if isinstance(trajectory, str):
            doc["trajectory"] = trajectory_preset(trajectory)
            if trajectory == "aggressive":
                stress = json.loads(_native_limits("stress"))
                doc["trajectory_limits"] = {
                    k: max(float(doc["trajectory_limits"][k]), float(v)) for k, v in stress.items()
                }
        elif isinstance(trajectory, Mapping):
            doc = _deep_merge(doc, {"trajectory": trajectory}, "")
        else:
            raise TypeError(f"`trajectory` must be a preset name or a dict, got {type(trajectory).__name__}")
    if dt is not None:
        doc["dt_s"] = _number("dt", dt, field="dt_s")
    if substeps is not None:
        doc["substeps"] = _number("substeps", substeps, integer=True)
    if horizon is not None:
        doc["horizon_steps"] = _number("horizon", horizon, integer=True, field="horizon_steps")
    if reward_weights is not None:
        doc["reward"].update(_checked_mapping("reward_weights", reward_weights, doc["reward"]))
    if observation_scales is not None:
        doc["observation"].update(
            _checked_mapping("observation_scales", observation_scales, doc["observation"])
        )
    if overrides is not None:
        if not isinstance(overrides, Mapping):
            raise TypeError(f"`overrides` must be a dict, got {type(overrides).__name__}")
        doc = _deep_merge(doc, overrides, "")
    _check_finite(doc, "")
    try:
        text = json.dumps(doc, allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as err:
        raise TypeError(f"configuration values must be JSON-serializable: {err}") from None
    return EnvConfig.from_json(text)


def _json_default(obj: Any) -> Any:
    """NumPy scalars and arrays in overrides become plain JSON values."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serializable")


def _native_limits(name: str) -> str:
    from spherical_gym._native import trajectory_limits_json

    return trajectory_limits_json(name)
