"""A Gymnasium vector environment over the native Rust batch (``gymnasium.make_vec`` entry point)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from spherical_gym import _native
from spherical_gym._common import (
    ActionOptions,
    action_space,
    batch_seed,
    metrics_from_row,
    native_seed,
    observation_space,
    parse_true_params,
)
from spherical_gym._native import METRIC_NAMES, REWARD_TERM_NAMES
from spherical_gym.config import ConfigLike
from spherical_gym.options import EnvOptions, native_batch

__all__ = ["SphericalVectorEnv", "make_native_batch"]

_MODES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def _autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    names = {
        "next_step": AutoresetMode.NEXT_STEP,
        "same_step": AutoresetMode.SAME_STEP,
        "disabled": AutoresetMode.DISABLED,
    }
    for m in AutoresetMode:
        names[m.value] = m
        names[m.name] = m
    if isinstance(mode, str) and mode in names:
        return names[mode]
    raise ValueError(f"unknown autoreset_mode {mode!r}; valid: next_step, same_step, disabled")


def make_native_batch(
    config: _native.EnvConfig,
    num_envs: int,
    seed: int,
    autoreset_mode: str,
    threads: int,
    options: ActionOptions,
) -> _native.BatchEnv:
    """The native batch for the given action options (residual mode adds the built-in controller).

    Kept for callers with a configuration and ``ActionOptions``; :meth:`EnvOptions.native_batch
    <spherical_gym.options.EnvOptions.native_batch>` is the same for an ``EnvOptions``.
    """
    return native_batch(config, num_envs, seed, autoreset_mode, threads, options)


#: The reward terms' info keys and the keys of their masks.
_TERM_KEYS = [(name, f"_{name}") for name in REWARD_TERM_NAMES]


def _mask_copies(mask: np.ndarray) -> tuple[np.ndarray, ...]:
    """``mask`` as ``step_with_info``'s ``stepped``: 1 + ``len(REWARD_TERM_NAMES)`` copies (one
    array per mask key, as ``_add_info`` gives)."""
    return tuple(mask.copy() for _ in range(1 + len(REWARD_TERM_NAMES)))


def metrics_arrays(rows: np.ndarray) -> dict[str, np.ndarray]:
    """Native metrics rows (N, 9) as per-metric arrays (``failed`` bool, ``steps`` int64)."""
    out: dict[str, np.ndarray] = {}
    for k, name in enumerate(METRIC_NAMES):
        col = rows[:, k]
        if name == "failed":
            out[name] = col != 0.0
        elif name == "steps":
            out[name] = col.astype(np.int64)
        else:
            out[name] = col.copy()
    return out


class SphericalVectorEnv(VectorEnv):
    """N spherical-actuator environments stepped together in Rust (one call per step).

    The vector counterpart of :class:`spherical_gym.env.SphericalActuatorEnv` (same arguments,
    same observation, action, reward, termination; see its docstring), used by
    ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``. The options
    (every argument but ``num_envs``, ``autoreset_mode``, ``threads`` and the render settings) are
    an :class:`~spherical_gym.options.EnvOptions`, ``venv.options``.

    Args:
        num_envs: number of environments N.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default, Gymnasium's), ``SAME_STEP`` or
            ``DISABLED`` (or their names ``"next_step"``, ``"same_step"``, ``"disabled"``).
        threads: 1 steps on the calling thread (default), 0 uses every core, k > 1 a pool of k
            threads. Results do not depend on it; the GIL is released while Rust steps.
        max_episode_steps: alias of ``horizon`` (the environments truncate themselves).
        render_envs: how many environments (the first ones) ``render()`` draws.
        options: an :class:`~spherical_gym.options.EnvOptions` instead of the option keywords
            one by one (not both; ``max_episode_steps`` then sets its horizon).
        other arguments: as :class:`~spherical_gym.env.SphericalActuatorEnv`.

    Seeding (as ``SyncVectorEnv``): ``reset(seed=s)`` seeds environment i with s + i (s an integer
    in [0, 2**64 - num_envs]: a larger one would wrap and repeat other seeds); a list gives
    one seed per environment (None entries continue their generator); ``reset()`` continues every
    generator; the first ``reset()`` without a seed draws the base seed from ``np_random``.
    Same seeds give the same observations and rewards as single environments.

    Info (dict of arrays with Gymnasium's boolean ``_key`` masks):

    - ``reward_terms``: per-term (N,) float32 arrays, masked to the environments that stepped;
    - ``termination``: (N,) object array of reasons, masked to the terminated environments;
    - ``episode_metrics``: per-metric arrays, masked to the environments whose episode ended;
    - ``true_params``: nested per-env arrays, masked to the environments that were (auto)reset.

    With ``SAME_STEP`` the ending step's ``reward_terms``, ``termination`` and
    ``episode_metrics`` are under ``final_info`` and its observation under ``final_obs`` (object
    array), as Gymnasium's ``SyncVectorEnv`` does.

    Rewards are float32 (the native batch's precision). Pickling keeps the options and the
    vector settings; the restored environment must be reset.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 30,
    }

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | None = None,
        config: ConfigLike | None = None,
        trajectory: str | Mapping[str, Any] | None = None,
        dt: float | None = None,
        substeps: int | None = None,
        horizon: int | None = None,
        reward_weights: Mapping[str, float] | None = None,
        observation_scales: Mapping[str, float] | None = None,
        overrides: Mapping[str, Any] | None = None,
        action_mode: str = "torque",
        residual_controller: str | _native.ControllerSpec | None = None,
        residual_scale: float | None = None,
        action_clip: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        threads: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        render_envs: int = 1,
        options: EnvOptions | None = None,
    ) -> None:
        # First, so that close() works on an instance whose construction failed below: gymnasium
        # 1.2's VectorEnv.__del__ closes such a half-built instance.
        self._renderer: Any = None
        if max_episode_steps is not None and options is None:
            if horizon is not None and horizon != max_episode_steps:
                raise ValueError("pass either `horizon` or `max_episode_steps`, not both")
            horizon = max_episode_steps
        #: The validated options (configuration and action settings) of every environment.
        self.options: EnvOptions = EnvOptions.from_keywords(
            options,
            scenario=scenario,
            config=config,
            trajectory=trajectory,
            dt=dt,
            substeps=substeps,
            horizon=horizon,
            reward_weights=reward_weights,
            observation_scales=observation_scales,
            overrides=overrides,
            action_mode=action_mode,
            residual_controller=residual_controller,
            residual_scale=residual_scale,
            action_clip=action_clip,
        )
        if max_episode_steps is not None and options is not None:
            if options.horizon is not None and options.horizon != max_episode_steps:
                raise ValueError("pass either `options.horizon` or `max_episode_steps`, not both")
            self.options = options.replace(horizon=max_episode_steps)
        #: The resolved native configuration (``options.env_config``).
        self.config: _native.EnvConfig = self.options.env_config
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: rgb_array")
        self._batch = self.options.native_batch(num_envs, 0, _MODES[self.autoreset_mode], threads)
        self.num_envs = self._batch.num_envs
        self.threads = int(threads)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = observation_space(self.config)
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self._render_envs = int(render_envs)
        self._needs_reset = True
        self._native_seeded = False

    @property
    def action_options(self) -> ActionOptions:
        """How actions are read (``options.action``: mode, controller, scale, clipping)."""
        return self.options.action

    @property
    def native(self) -> _native.BatchEnv:
        """The underlying Rust batch."""
        return self._batch

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Resets the environments (see Seeding); returns ``(obs (N, 26), info)``.

        ``options={"reset_mask": mask}`` (a (N,) bool array) resets only the masked environments
        (Gymnasium's partial reset, for ``DISABLED`` autoreset).
        """
        options = dict(options or {})
        reset_mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; valid: reset_mask")
        n = self.num_envs
        if reset_mask is not None:
            reset_mask = np.asarray(reset_mask)
            if reset_mask.shape != (n,) or reset_mask.dtype != np.bool_:
                raise ValueError(f"`options['reset_mask']` must be a bool array of shape ({n},)")
        # Checked before anything is seeded: a refused seed leaves the environments as they were.
        seeds = self._seeds(seed)
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        if reset_mask is None and seeds is not None and isinstance(seeds, int):
            self._batch.reset(seeds)
        elif reset_mask is None and seeds is None:
            self._batch.reset(None)
        else:
            per_env = (
                seeds if isinstance(seeds, list) else [None if seeds is None else seeds + i for i in range(n)]
            )
            for i in range(n):
                if reset_mask is None or reset_mask[i]:
                    self._batch.reset_one(i, per_env[i])
        self._native_seeded = True
        self._needs_reset = False
        mask = np.ones(n, dtype=bool) if reset_mask is None else reset_mask.copy()
        info = self._reset_info(mask)
        if self._renderer is not None:
            self._renderer.clear(mask)
        return self._batch.observations(), info

    def _seeds(self, seed: int | Sequence[int | None] | None) -> int | list[int | None] | None:
        """The native base seed (int), per-env seeds (list) or None (continue)."""
        n = self.num_envs

        def derive() -> int | None:
            return None if self._native_seeded else int(self.np_random.integers(0, 2**63 - n))

        if seed is None:
            return derive()
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            # Environment i gets seed + i: a base above 2**64 - n would wrap (2**64 - 1 + 1 -> 0).
            return batch_seed(int(seed), n)
        if isinstance(seed, Sequence) and not isinstance(seed, str):
            if len(seed) != n:
                raise ValueError(f"`seed` as a list must have num_envs = {n} entries, got {len(seed)}")
            derived = derive() if any(s is None for s in seed) else None
            return [
                native_seed(s) if s is not None else (None if derived is None else derived + i)
                for i, s in enumerate(seed)
            ]
        raise TypeError(f"`seed` must be an int, a list of ints or None, got {type(seed).__name__}")

    def _reset_info(self, mask: np.ndarray) -> dict[str, Any]:
        """``{"true_params": ..., "_true_params": mask}`` of the environments in ``mask``: what
        Gymnasium's ``_add_info`` gives for ``parse_true_params`` of each, built as columns by the
        native batch (``true_params_info``), or by ``_reset_info_json`` where it declines (a
        parameter that is not finite)."""
        info = self._batch.true_params_info(mask)
        return self._reset_info_json(mask) if info is None else info

    def _reset_info_json(self, mask: np.ndarray) -> dict[str, Any]:
        """``_reset_info`` through ``true_params_json`` and ``_stack_infos`` (the general path)."""
        indices = [int(i) for i in np.flatnonzero(mask)]
        if not indices:
            return {}
        # One JSON parse for all; lists stay lists here and become float64 arrays column-wise
        # (parse_true_params's float64 arrays).
        texts = [self._batch.true_params_json(i) for i in indices]
        params = json.loads("[" + ",".join(texts) + "]")
        return self._stack_infos([{"true_params": p} for p in params], indices, lists_as_arrays=True)

    def _stack_infos(
        self, infos: list[dict[str, Any]], indices: list[int], lists_as_arrays: bool = False
    ) -> dict[str, Any]:
        """What Gymnasium's ``_add_info`` builds from ``infos[k]`` of environment ``indices[k]``
        (ascending), added one by one to an empty dict: the same keys in the same order, arrays
        of the same dtypes and values, ``_key`` masks. Built key by key, every array and mask
        allocated once per call (``_add_info`` allocates a mask of N for every key of every
        environment: O(N) per reset environment). With ``lists_as_arrays``, a list value stands
        for ``np.asarray(value, dtype=np.float64)``."""
        n = self.num_envs
        keys: dict[str, None] = {}
        for info in infos:
            keys.update(dict.fromkeys(info))
        all_rows = np.asarray(indices, dtype=np.intp)
        all_mask = np.zeros(n, dtype=np.bool_)
        all_mask[all_rows] = True
        out: dict[str, Any] = {}
        for key in keys:
            if all(key in info for info in infos):
                rows, row_index, mask = indices, all_rows, all_mask.copy()
                values = [info[key] for info in infos]
            else:
                rows = [i for i, info in zip(indices, infos, strict=True) if key in info]
                values = [info[key] for info in infos if key in info]
                row_index = np.asarray(rows, dtype=np.intp)
                mask = np.zeros(n, dtype=np.bool_)
                mask[row_index] = True
            first = values[0]
            same_type = all(type(v) is type(first) for v in values)
            if lists_as_arrays and isinstance(first, list):
                if same_type and all(len(v) == len(first) for v in values):
                    array: Any = np.zeros((n, len(first)), dtype=np.float64)
                    array[row_index] = np.asarray(values, dtype=np.float64)
                    out[key], out[f"_{key}"] = array, mask
                    continue
                values = [np.asarray(v, dtype=np.float64) if isinstance(v, list) else v for v in values]
                first = values[0]
                same_type = all(type(v) is type(first) for v in values)
            nested = [isinstance(v, dict) for v in values]
            if key == "final_obs" or (any(nested) and not all(nested)):
                # Outside the regular case: the reference implementation, environment by environment.
                sub: dict[str, Any] = {}
                for i, value in zip(rows, values, strict=True):
                    sub = self._add_info(sub, {key: value}, i)
                out.update(sub)
                continue
            if all(nested):
                array = self._stack_infos(values, rows, lists_as_arrays)
            else:
                if type(first) in [int, float, bool] or issubclass(type(first), np.number):
                    array = np.zeros(n, dtype=type(first))
                elif isinstance(first, np.ndarray):
                    array = np.zeros((n, *first.shape), dtype=first.dtype)
                else:
                    array = np.full(n, fill_value=None, dtype=object)
                if (
                    array.dtype != object
                    and same_type
                    and (not isinstance(first, np.ndarray) or all(v.shape == first.shape for v in values))
                ):
                    array[row_index] = np.asarray(values, dtype=array.dtype)
                else:
                    for i, value in zip(rows, values, strict=True):
                        array[i] = value
            out[key], out[f"_{key}"] = array, mask
        return out

    # ------------------------------------------------------------------ step
    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Steps every environment with ``actions`` (N, 3); returns ``(obs, rewards, terminations,
        truncations, info)``.

        Raises:
            ValueError / TypeError: invalid actions (nothing is stepped); a numpy masked array is
                refused (``TypeError``: pass ``np.ma.filled(a, value)`` or ``a.data``).
            spherical_gym.EpisodeOverError: with ``DISABLED`` autoreset, an ended environment was
                stepped before being reset (the message names the first; nothing is stepped).
        """
        if self._needs_reset:
            raise ResetNeeded("call reset() before step()")
        # One native call: the step's arrays, was_reset, the ended episodes' metrics, the
        # started episodes' true parameters, the termination reasons and the reward terms' masks,
        # already as info columns.
        (
            obs,
            rewards,
            terminated,
            truncated,
            terms,
            _codes,
            was_reset,
            metrics,
            reset_info,
            termination,
            stepped,
        ) = self._batch.step_with_info(actions)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            ended = terminated | truncated
            info = self._same_step_info(ended, terms, stepped, termination, metrics, reset_info)
        else:
            info = self._step_info(terms, stepped, termination, metrics)
            # `reset_info` is {} when no environment was reset, and None (the JSON path) only
            # when some were: the same test as was_reset.any(), without reading the mask.
            if reset_info is None or reset_info:
                info.update(self._reset_info_json(was_reset) if reset_info is None else reset_info)
                if self._renderer is not None:
                    self._renderer.clear(was_reset)
        if self._renderer is not None:
            self._renderer.record()
        return obs, rewards, terminated, truncated, info

    def _step_info(
        self,
        terms: np.ndarray,
        stepped: tuple[np.ndarray, ...],
        termination: tuple[np.ndarray, np.ndarray] | None,
        metrics: tuple[np.ndarray, dict[str, np.ndarray]] | None,
    ) -> dict[str, Any]:
        """The info of a step: ``reward_terms`` (views of the columns of ``terms``) with the masks
        ``stepped`` (``_reward_terms``, then one per term, as ``step_with_info`` returns them),
        ``termination`` (``(mask, reasons)`` from ``step_with_info``, None: no environment
        terminated) and ``metrics`` (``(mask, masked per-metric dict)`` from ``step_with_info``,
        None: no episode ended) as ``episode_metrics``."""
        reward_terms: dict[str, np.ndarray] = {}
        for k, (name, mask_key) in enumerate(_TERM_KEYS):
            reward_terms[name] = terms[:, k]
            reward_terms[mask_key] = stepped[k + 1]
        info: dict[str, Any] = {"reward_terms": reward_terms, "_reward_terms": stepped[0]}
        if termination is not None:
            mask, reasons = termination
            info["termination"] = reasons
            info["_termination"] = mask
        if metrics is not None:
            mask, columns = metrics
            info["episode_metrics"] = columns
            info["_episode_metrics"] = mask
        return info

    def _same_step_info(
        self,
        ended: np.ndarray,
        terms: np.ndarray,
        stepped: tuple[np.ndarray, ...],
        termination: tuple[np.ndarray, np.ndarray] | None,
        metrics: tuple[np.ndarray, dict[str, np.ndarray]] | None,
        reset_info: dict[str, Any] | None,
    ) -> dict[str, Any]:
        """The info of a same-step autoreset step: the reward terms of the environments that did
        not end (``stepped``), and under ``final_info`` those of the ended ones with their
        termination reasons and metrics, ``final_obs`` and their new episodes' ``reset_info``."""
        info = self._step_info(terms, stepped, None, None)
        if ended.any():
            final = self._step_info(terms, _mask_copies(ended), termination, metrics)
            mask, final_obs = self._batch.final_observations()
            objs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(mask):
                objs[i] = final_obs[i].copy()
            info["final_obs"] = objs
            info["_final_obs"] = mask
            info["final_info"] = final
            info["_final_info"] = ended.copy()
            info.update(self._reset_info_json(ended) if reset_info is None else reset_info)
            if self._renderer is not None:
                self._renderer.clear(ended)
        return info

    # ------------------------------------------------------------------ extras
    def episode_metrics(self) -> list[dict[str, Any]]:
        """The metrics of every environment's running episode so far."""
        return [metrics_from_row(row) for row in self._batch.running_metrics()]

    def true_params(self, index: int) -> dict[str, Any]:
        """The sampled true parameters of environment ``index``'s current episode."""
        return parse_true_params(self._batch.true_params_json(index))

    def decode_observation(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Physical values of observations (see ``SphericalActuatorEnv.decode_observation``)."""
        return self.config.decode_observation(obs)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Frames of the first ``render_envs`` environments (``rgb_array``), else None."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from spherical_gym.render import BatchRenderer

            self._renderer = BatchRenderer(self._batch, self._render_envs)
        return self._renderer.frames()

    def close_extras(self, **kwargs: Any) -> None:
        """Releases the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        kwargs = {
            "num_envs": self.num_envs,
            "options": self.options,
            "autoreset_mode": _MODES[self.autoreset_mode],
            "threads": self.threads,
            "render_mode": self.render_mode,
            "render_envs": self._render_envs,
        }
        rng = self._np_random.bit_generator.state if self._np_random is not None else None
        return {"kwargs": kwargs, "np_random_state": rng, "spec": getattr(self, "spec", None)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])  # type: ignore[misc]
        self.spec = state.get("spec")
        if state.get("np_random_state") is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["np_random_state"]

    def __repr__(self) -> str:
        return f"SphericalVectorEnv(num_envs={self.num_envs}, scenario={self.config.scenario!r})"
