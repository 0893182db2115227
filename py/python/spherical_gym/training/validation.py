"""Model selection on a validation split: the score of the model being trained.

The training loop (:mod:`spherical_gym.training.train`) validates the current model every
``eval_every`` decisions on the recipe's validation suite (seeds disjoint from every leaderboard
suite) and keeps the best one; leaderboard suites are never used for selection.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spherical_gym.training.config import TrainConfig

__all__ = ["SnapshotPolicy", "validation_score"]


class SnapshotPolicy:
    """Evaluation adapter: the current model with a frozen copy of the normalization statistics.

    Args:
        model: the stable-baselines3 model being trained.
        vecnormalize: its ``VecNormalize`` (the statistics are copied now, so later training
            steps do not change the observations this policy sees).
        env_options: the environment options the evaluation must use (residual agents).
        action_repeat: decisions every ``action_repeat`` control steps, as in training.
    """

    def __init__(
        self, model: Any, vecnormalize: Any, env_options: dict[str, Any], action_repeat: int = 1
    ) -> None:
        self.model = model
        self.obs_rms = vecnormalize.obs_rms.copy()
        self.clip, self.eps = vecnormalize.clip_obs, vecnormalize.epsilon
        self.id, self.label, self.env_options = "training-snapshot", "snapshot", env_options
        self._state = None
        self._hold: Any = None
        if action_repeat > 1:
            from spherical_gym.wrappers import ActionHold

            self._hold = ActionHold(self._predict, action_repeat)

    def describe(self) -> dict[str, Any]:
        """Plain-data description (the evaluation's policy protocol)."""
        return {"kind": "snapshot"}

    def act(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Deterministic actions (N, 3) for observations ``obs`` (N, 26)."""
        if self._hold is not None:
            return self._hold(obs, episode_start)
        return self._predict(obs, episode_start)

    def _predict(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        norm = np.clip(
            (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps), -self.clip, self.clip
        )
        actions, self._state = self.model.predict(
            norm.astype(np.float32), state=self._state, episode_start=episode_start, deterministic=True
        )
        return np.asarray(actions, dtype=np.float32)


def validation_score(model: Any, vecnormalize: Any, cfg: TrainConfig) -> tuple[float, float]:
    """(score, mean rmse in °) of the model on the recipe's validation suite (lower is better)."""
    from spherical_gym.evaluation.report import aggregate
    from spherical_gym.evaluation.runner import evaluate_policy
    from spherical_gym.evaluation.suites import get_suite

    suite = get_suite(cfg.validation_suite)
    policy = SnapshotPolicy(model, vecnormalize, cfg.env_options, cfg.action_repeat)
    rows = evaluate_policy(policy, suite)  # type: ignore[arg-type]
    agg = aggregate("model", suite.name, rows)
    return agg.score, agg.rmse_deg
