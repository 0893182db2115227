"""A training reward in the leaderboard's units (``reward = "score"`` in a recipe).

The leaderboard ranks by ``score-v1 = rmse/0.1° + chattering/100 s⁻¹ + energy/1 J + 100·failure``
(docs/evaluation.md). The environment's default reward (squared errors and squared action changes
with free weights) ranks policies differently: a quadratic action-change penalty is negligible
against the score's total variation for the small, noise-driven changes that make up chattering,
so agents trained on it trade a little rmse for a lot of chattering. :class:`VecScoreReward`
makes the per-step reward minus the per-step share of the score, linearized around a reference
rmse r₀:

    r_k = −[ Σᵢ eᵢ² / (3·2·r₀·0.1°)              (rmse term: d(rmse/0.1°)/d(mean e²) at r₀, e in °)
            + Σᵢ |uₖᵢ − uₖ₋₁ᵢ| / (100 s⁻¹ · dt)    (chattering term, u the applied share of τ_max)
            + K·R_m·Σᵢ (uₖᵢ·τ_maxᵢ)²·dt / 1 J       (copper-loss part of the energy term)
            + P·1[terminated] ]

with K the steps of a leaderboard episode (5000): the score's energy term is an episode's total
energy, while its rmse and chattering terms are per-step means, so a step's share of the energy
term is K times its energy. Summed over K steps the reward is −K times the score's chattering and
copper-loss terms, and its rmse term is K·rmse²/(2·r₀·0.1°): the score's rmse term rmse/0.1° to
first order around r₀ (equal slope; at r₀ the value is half).
The tracking error is the true one (as the metric); u is the applied share s·a of the agent's
action (in residual mode the built-in controller's own torque changes are not seen: what the
agent is charged for is what it adds). The native environment computes e² (its tracking weight
is set to 1, every other weight to 0, the copper loss through its effort weight); the wrapper
scales it and adds the total-variation term, which the native reward (quadratic) cannot express.
The reward is a training setting only: evaluation never sees it, so nothing goes into the policy
file.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn, VecEnvWrapper

from spherical_gym.training.config import REWARD_KINDS

__all__ = [
    "DEFAULT_RMSE_REF_DEG",
    "LEADERBOARD_EPISODE_STEPS",
    "REWARD_KINDS",
    "VecScoreReward",
    "score_reward_weights",
]

#: Default reference rmse r₀ (°) the rmse term is linearized around (AFLSMC's order on v2).
DEFAULT_RMSE_REF_DEG = 0.05
#: Score divisors (docs/evaluation.md): rmse 0.1°, chattering 100 1/s, energy 1 J.
_RMSE_UNIT_DEG, _CHATTER_UNIT, _ENERGY_UNIT_J = 0.1, 100.0, 1.0
#: Copper-loss coefficient of the energy metric, W/(N·m)² (docs/design.md#metrics).
_COPPER_W_PER_NM2 = 4.0
#: Steps of a leaderboard episode (5 s at 1 kHz): the energy term's per-step share scales with it.
LEADERBOARD_EPISODE_STEPS = 5000


def _tracking_scale(angle_error_scale_rad: float, rmse_ref_deg: float) -> float:
    """k: the score's rmse term per step is k·Σ(e/s_e)² (the native tracking term with weight 1)."""
    s_e_deg = math.degrees(angle_error_scale_rad)
    return s_e_deg**2 / (3.0 * 2.0 * rmse_ref_deg * _RMSE_UNIT_DEG)


def score_reward_weights(
    angle_error_scale_rad: float,
    torque_limit_nm: float,
    dt_s: float,
    rmse_ref_deg: float = DEFAULT_RMSE_REF_DEG,
    termination_penalty: float = 100.0,
) -> dict[str, float]:
    """The native reward weights :class:`VecScoreReward` needs (the native reward times k).

    Args:
        angle_error_scale_rad: the observation scale s_e of the tracking error (rad).
        torque_limit_nm: τ_max (N·m; one value, the nominal limit of every axis).
        dt_s: the control period (s).
        rmse_ref_deg: the reference rmse r₀ (°), > 0.
        termination_penalty: P in the reward's units (K times the score: a failure rate of 1
            costs 100 score points, so P = 100·K is its share; what make_training_env uses).

    Raises:
        ValueError: a non-positive or non-finite argument (the message names it).
    """
    for name, value in (
        ("angle_error_scale_rad", angle_error_scale_rad),
        ("torque_limit_nm", torque_limit_nm),
        ("dt_s", dt_s),
        ("rmse_ref_deg", rmse_ref_deg),
        ("termination_penalty", termination_penalty),
    ):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"invalid `{name}` = {value!r}: allowed a finite number > 0")
    k = _tracking_scale(angle_error_scale_rad, rmse_ref_deg)
    copper = _COPPER_W_PER_NM2 * torque_limit_nm**2 * dt_s * LEADERBOARD_EPISODE_STEPS / _ENERGY_UNIT_J
    return {
        "tracking": 1.0,
        "rate": 0.0,
        "effort": copper / k,
        "smoothness": 0.0,
        "termination_penalty": termination_penalty / k,
    }


class VecScoreReward(VecEnvWrapper):
    """Rewards in the leaderboard's units (see the module docs) on a :class:`SphericalVecEnv`.

    Args:
        venv: a ``SphericalVecEnv`` built with :func:`score_reward_weights` (checked), not
            wrapped in an action repeat (the chattering term needs every control step).
        rmse_ref_deg: the reference rmse r₀ (°) the weights were computed with.

    Raises:
        ValueError: the environment's reward weights are not those of :func:`score_reward_weights`
            for its configuration and ``rmse_ref_deg``.
    """

    def __init__(self, venv: VecEnv, rmse_ref_deg: float = DEFAULT_RMSE_REF_DEG) -> None:
        super().__init__(venv)
        self._s_e = _angle_error_scale(venv)
        self._k = _tracking_scale(self._s_e, rmse_ref_deg)
        self._scale = float(venv.action_options.action_scale)  # type: ignore[attr-defined]
        self._dt = _dt(venv)
        self._chatter = 1.0 / (_CHATTER_UNIT * self._dt)
        weights = _reward_weights(venv)
        expected = score_reward_weights(
            self._s_e, _torque_limit(venv), self._dt, rmse_ref_deg, weights["termination_penalty"] * self._k
        )
        bad = [k for k, v in expected.items() if not math.isclose(weights[k], v, rel_tol=1e-9, abs_tol=1e-12)]
        if bad:
            got, want = ({k: w[k] for k in bad} for w in (weights, expected))
            raise ValueError(
                f"VecScoreReward needs the reward weights of score_reward_weights(); the environment's "
                f"{', '.join(bad)} differ ({got} vs {want})"
            )
        self._prev = np.zeros((venv.num_envs, 3), dtype=np.float64)
        self._actions: np.ndarray | None = None

    def reset(self) -> Any:
        """Resets the wrapped VecEnv (and the previous actions)."""
        self._prev[:] = 0.0
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        """Passes the actions on, keeping them for the chattering term."""
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Steps; the reward is k times the native one minus the total-variation term."""
        obs, rewards, dones, infos = self.venv.step_wait()
        assert self._actions is not None
        applied = np.clip(self._actions, -1.0, 1.0) * self._scale
        change = np.abs(applied - self._prev).sum(axis=1)
        self._prev = applied
        self._prev[dones] = 0.0  # the next step starts an episode from a zero previous action
        out = self._k * np.asarray(rewards, dtype=np.float64) - self._chatter * change
        return obs, out.astype(np.float32), dones, infos


def _unwrapped(venv: Any) -> Any:
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return venv


def _config_dict(venv: Any) -> dict[str, Any]:
    import json

    return json.loads(_unwrapped(venv).config.to_json())


def _angle_error_scale(venv: Any) -> float:
    return float(_config_dict(venv)["observation"]["angle_error_rad"])


def _dt(venv: Any) -> float:
    return float(_config_dict(venv)["dt_s"])


def _torque_limit(venv: Any) -> float:
    limits = _config_dict(venv)["scenario"]["nominal"]["torque_limit_nm"]
    values = set(float(v) for v in limits) if isinstance(limits, list) else {float(limits)}
    if len(values) != 1:
        raise ValueError(f"VecScoreReward needs one torque limit for every axis, got {sorted(values)}")
    return values.pop()


def _reward_weights(venv: Any) -> dict[str, float]:
    return {k: float(v) for k, v in _config_dict(venv)["reward"].items()}
