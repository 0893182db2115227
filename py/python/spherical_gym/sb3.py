"""A stable-baselines3 ``VecEnv`` over the native Rust batch (same-step autoreset)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from spherical_gym import _native
from spherical_gym._common import (
    ActionOptions,
    action_space,
    batch_seed,
    metrics_from_row,
    native_seed,
    observation_space,
    parse_true_params,
    refuse_masked,
)
from spherical_gym._native import REWARD_TERM_NAMES, TERMINATION_NAMES
from spherical_gym.config import ConfigLike
from spherical_gym.options import EnvOptions

__all__ = ["SphericalVecEnv"]


class _EnvView:
    """What ``get_attr``/``set_attr``/``env_method`` see as sub-environment ``index``."""

    def __init__(self, owner: SphericalVecEnv, index: int) -> None:
        self._owner = owner
        self._index = index
        self.render_mode = owner.render_mode
        self.observation_space = owner.observation_space
        self.action_space = owner.action_space
        self.config = owner.config
        self.options = owner.options
        self.spec = None

    def true_params(self) -> dict[str, Any]:
        """The sampled true parameters of this environment's current episode."""
        return parse_true_params(self._owner.native.true_params_json(self._index))

    def episode_metrics(self) -> dict[str, Any]:
        """The metrics of this environment's running episode so far."""
        return metrics_from_row(self._owner.native.running_metrics()[self._index])

    def true_state(self) -> dict[str, Any]:
        """The true state: ``t``, ``q``, ``qd``, ``q_ref``, ``qd_ref``, ``tau``."""
        b = self._owner.native
        q, qd = b.states()
        q_ref, qd_ref, _ = b.references()
        i = self._index
        t = float(b.step_indices()[i]) * b.config.dt_s
        return {
            "t": t,
            "q": q[i],
            "qd": qd[i],
            "q_ref": q_ref[i],
            "qd_ref": qd_ref[i],
            "tau": b.applied_torques()[i],
        }

    def render(self) -> np.ndarray | None:
        """This environment's frame (``rgb_array``)."""
        return self._owner._frame(self._index)


class SphericalVecEnv(VecEnv):
    """N spherical-actuator environments as a stable-baselines3 ``VecEnv``, stepped in Rust.

    Same arguments, observation, action and reward as
    :class:`spherical_gym.env.SphericalActuatorEnv`; the options (every argument but
    ``num_envs``, ``seed``, ``threads``, ``render_mode`` and ``info_reward_terms``) are an
    :class:`~spherical_gym.options.EnvOptions`, ``venv.options``. Episodes that end are reset
    within the same step (stable-baselines3's convention): ``dones[i]`` is
    ``terminated or truncated`` and ``infos[i]`` carries

    - ``terminal_observation``: the last observation of the ended episode (float32 (26,));
    - ``TimeLimit.truncated``: the episode hit its horizon (and did not terminate);
    - ``episode_metrics``: the Rust metrics of the ended episode (docs/design.md#metrics);
    - ``termination``: the reason, when it terminated early;
    - ``reward_terms``: every step, unless ``info_reward_terms=False`` (saves Python work).

    ``reset_infos[i]`` holds ``true_params`` of the new episode. Works under ``VecMonitor``,
    ``VecNormalize``, ``VecCheckNan``.

    Args:
        num_envs: number of environments N.
        seed: base seed of the first reset (environment i gets seed + i); None draws one at
            random. ``seed(s)`` sets the seeds of the next ``reset()`` the same way.
        threads: 1 (calling thread), 0 (every core) or k threads; results do not depend on it.
        render_mode: ``"rgb_array"`` enables ``render()`` / ``get_images()``.
        info_reward_terms: put the per-step ``reward_terms`` in ``infos`` (default True); a bool
            (or a NumPy bool), else ``TypeError``.
        options: an :class:`~spherical_gym.options.EnvOptions` instead of the option keywords
            one by one (not both).
        other arguments: as :class:`~spherical_gym.env.SphericalActuatorEnv`.

    ``get_attr``, ``set_attr`` and ``env_method`` address lightweight per-environment views
    (attributes ``render_mode``, ``observation_space``, ``action_space``, ``config``,
    ``options``; methods ``true_params()``, ``episode_metrics()``, ``true_state()``,
    ``render()``). Pickling keeps the options and the batch settings; the restored environment
    must be reset.
    """

    def __init__(
        self,
        num_envs: int = 1,
        seed: int | None = None,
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
        threads: int = 1,
        render_mode: str | None = None,
        info_reward_terms: bool = True,
        options: EnvOptions | None = None,
    ) -> None:
        # A bool, not any truthy value: "no" or 0.0 read through bool() would mean the opposite.
        if not isinstance(info_reward_terms, bool | np.bool_):
            raise TypeError(
                f"`info_reward_terms` must be a bool (True or False), got {type(info_reward_terms).__name__}"
            )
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
        #: The resolved native configuration (``options.env_config``).
        self.config: _native.EnvConfig = self.options.env_config
        if render_mode is not None and render_mode != "rgb_array":
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: rgb_array")
        self._init_seed = None if seed is None else native_seed(seed)
        self._batch = self.options.native_batch(num_envs, 0, "same_step", threads)
        self.threads = int(threads)
        self.info_reward_terms = bool(info_reward_terms)
        self.render_mode = render_mode
        self._renderers: dict[int, Any] = {}
        self._actions: np.ndarray | None = None
        self._views: list[_EnvView] = []
        n = self._batch.num_envs
        single_obs, single_act = observation_space(self.config), action_space()
        self.observation_space, self.action_space = single_obs, single_act
        self._views = [_EnvView(self, i) for i in range(n)]
        super().__init__(n, single_obs, single_act)
        if self._init_seed is not None:
            self.seed(self._init_seed)

    @property
    def action_options(self) -> ActionOptions:
        """How actions are read (``options.action``: mode, controller, scale, clipping)."""
        return self.options.action

    @property
    def native(self) -> _native.BatchEnv:
        """The underlying Rust batch."""
        return self._batch

    # -------------------------------------------------------------- VecEnv API
    def reset(self) -> np.ndarray:
        """Resets every environment with the seeds set by ``seed()`` (or continues the generators)."""
        seeds = self._seeds
        n = self.num_envs
        if all(s is None for s in seeds):
            if self._batch_seeded:
                self._batch.reset(None)
            else:
                self._batch.reset(int(np.random.randint(0, 2**31 - 1 - n)))
        elif all(s is not None for s in seeds) and all(seeds[i] == seeds[0] + i for i in range(n)):  # type: ignore[operator]
            self._batch.reset(native_seed(seeds[0]))  # type: ignore[arg-type]
        else:
            for i, s in enumerate(seeds):
                self._batch.reset_one(i, None if s is None else native_seed(s))
        self._batch_seeded = True
        self._reset_seeds()
        self._reset_options()
        for i in range(n):
            self.reset_infos[i] = {"true_params": parse_true_params(self._batch.true_params_json(i))}
        for r in self._renderers.values():
            r.clear()
        return self._batch.observations()

    _batch_seeded = False

    def step_async(self, actions: np.ndarray) -> None:
        """Stores the actions (N, 3) of the next ``step_wait``.

        Raises:
            TypeError: ``actions`` is a numpy masked array (its mask would be ignored); pass
                ``np.ma.filled(a, value)`` or ``a.data``.
        """
        refuse_masked(actions, "actions")
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Steps every environment; returns ``(obs, rewards, dones, infos)``."""
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, terms, codes = self._batch.step(actions)
        dones = terminated | truncated
        if self.info_reward_terms:
            names = REWARD_TERM_NAMES
            infos: list[dict[str, Any]] = [
                {"reward_terms": dict(zip(names, row, strict=True))} for row in terms.tolist()
            ]
        else:
            infos = [{} for _ in range(self.num_envs)]
        if dones.any():
            _, final_obs = self._batch.final_observations()
            _, metrics = self._batch.final_metrics()
            for i in np.flatnonzero(dones):
                info = infos[i]
                info["terminal_observation"] = final_obs[i].copy()
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                info["episode_metrics"] = metrics_from_row(metrics[i])
                if terminated[i]:
                    info["termination"] = TERMINATION_NAMES[int(codes[i])]
                self.reset_infos[i] = {"true_params": parse_true_params(self._batch.true_params_json(int(i)))}
                if i in self._renderers:
                    self._renderers[i].clear()
        if self._renderers:
            self._record()
        return obs, rewards, dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Sets the seeds of the next ``reset()``: environment i gets ``seed + i``."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        # Checked here, not at reset(): a float or a bool would be truncated by int().
        base = batch_seed(seed, self.num_envs)
        self._seeds = [base + i for i in range(self.num_envs)]
        return self._seeds

    def close(self) -> None:
        """Releases the renderers."""
        for r in self._renderers.values():
            r.close()
        self._renderers = {}

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute ``attr_name`` of the per-environment views."""
        return [getattr(self._views[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Sets attribute ``attr_name`` on the per-environment views (the simulation is not affected)."""
        for i in self._get_indices(indices):
            setattr(self._views[i], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Calls method ``method_name`` of the per-environment views."""
        return [
            getattr(self._views[i], method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """No environment is wrapped (there are no Python sub-environments)."""
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        out = list(super()._get_indices(indices))
        for i in out:
            if not 0 <= int(i) < self.num_envs:
                raise ValueError(
                    f"invalid environment index {i}: allowed an integer in [0, {self.num_envs - 1}]"
                )
        return out

    # -------------------------------------------------------------- rendering
    def _renderer(self, index: int) -> Any:
        if index not in self._renderers:
            from spherical_gym.render import Renderer

            self._renderers[index] = Renderer("rgb_array")
        return self._renderers[index]

    def _record(self) -> None:
        q, _ = self._batch.states()
        q_ref = self._batch.references()[0]
        tau = self._batch.applied_torques()
        t = self._batch.step_indices().astype(np.float64) * self.config.dt_s
        err = np.angle(np.exp(1j * (q - q_ref)))
        for i, r in self._renderers.items():
            r.record(t[i], err[i], tau[i])

    def _frame(self, index: int) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        q, _ = self._batch.states()
        q_ref = self._batch.references()[0]
        t = float(self._batch.step_indices()[index]) * self.config.dt_s
        limit = np.asarray(self.config.torque_limit_nm)
        return self._renderer(index).draw(t, q[index], q_ref[index], limit)

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per environment (``rgb_array`` mode; traces start at the first call)."""
        return [self._frame(i) for i in range(self.num_envs)]

    # -------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        return {
            "kwargs": {
                "num_envs": self.num_envs,
                "seed": self._init_seed,
                "options": self.options,
                "threads": self.threads,
                "render_mode": self.render_mode,
                "info_reward_terms": self.info_reward_terms,
            }
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])  # type: ignore[misc]

    def __repr__(self) -> str:
        return f"SphericalVecEnv(num_envs={self.num_envs}, scenario={self.config.scenario!r})"
