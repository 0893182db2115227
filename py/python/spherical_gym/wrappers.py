"""Wrappers for training at a lower decision rate than the 1 kHz control rate.

At 1 kHz a single action changes the state by O(dt²): white exploration noise is filtered out by the
rotor's inertia and a learner sees almost no effect of its choices. Holding each action for ``k``
control periods (a zero-order hold at 1000/k Hz) restores the signal. The environment and every
metric still run at 1 kHz; :class:`ActionHold` applies the same hold when a policy is evaluated.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn, VecEnvWrapper

__all__ = ["ActionHold", "VecActionRepeat"]


class VecActionRepeat(VecEnvWrapper):
    """Repeats every action for ``repeat`` steps of the wrapped VecEnv and sums the rewards.

    When an episode ends inside the repeat, its final ``info`` (``terminal_observation``,
    ``TimeLimit.truncated``, ``episode_metrics``) is returned with ``done=True`` and its later
    rewards are dropped; the returned observation is the current one of the new episode, which
    the held action has already driven for the rest of the repeat (at most ``repeat - 1`` steps).
    Wrap VecMonitor / VecNormalize *around* this wrapper so they count decisions.
    """

    def __init__(self, venv: VecEnv, repeat: int) -> None:
        if not isinstance(repeat, int) or repeat < 1:
            raise ValueError(f"repeat must be an integer >= 1, got {repeat!r}")
        super().__init__(venv)
        self.repeat = repeat
        self._actions: np.ndarray | None = None

    def reset(self) -> Any:
        """Resets the wrapped VecEnv."""
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        """Stores the actions to repeat."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Steps the wrapped VecEnv ``repeat`` times with the stored actions."""
        n = self.num_envs
        total = np.zeros(n, dtype=np.float32)
        ended = np.zeros(n, dtype=bool)
        final_infos: list[dict | None] = [None] * n
        obs, infos = None, [{} for _ in range(n)]
        for _ in range(self.repeat):
            obs, rewards, dones, infos = self.venv.step(self._actions)
            total += np.where(ended, 0.0, rewards).astype(np.float32)
            for i in np.flatnonzero(dones & ~ended):
                final_infos[i] = infos[i]
            ended |= dones
        merged = [final_infos[i] if ended[i] else infos[i] for i in range(n)]
        return obs, total, ended, merged


class ActionHold:
    """Evaluation-side zero-order hold: calls ``act`` every ``repeat`` steps per environment.

    ``act(obs, episode_start) -> actions`` is the policy; held actions are reset at episode start.
    """

    def __init__(self, act: Callable[[np.ndarray, np.ndarray], np.ndarray], repeat: int) -> None:
        self.act, self.repeat = act, int(repeat)
        self._held: np.ndarray | None = None
        self._count: np.ndarray | None = None

    def __call__(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Actions (N, 3): fresh where a decision is due, held elsewhere."""
        n = obs.shape[0]
        start = np.asarray(episode_start, dtype=bool).reshape(n)
        if self._held is None or self._held.shape[0] != n:
            self._held, self._count = None, np.zeros(n, dtype=np.int64)
            start = np.ones(n, dtype=bool)
        assert self._count is not None
        self._count[start] = 0
        due = self._count % self.repeat == 0
        if self._held is None or due.any():
            fresh = np.asarray(self.act(obs, start), dtype=np.float32)
            self._held = fresh if self._held is None else np.where(due[:, None], fresh, self._held)
        self._count += 1
        return self._held.copy()
