"""Regression tests of the fifth audit, item 4: boolean constructor arguments accept bools only
(``info_reward_terms="no"`` was read as True by ``bool(...)``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import spherical_gym  # noqa: F401  (registers the ids)
from spherical_gym.sb3 import SphericalVecEnv


@pytest.mark.parametrize("value", ["no", "False", 0, 1, 0.0, None, [], np.int64(1)])
def test_info_reward_terms_must_be_a_bool(value: object):
    with pytest.raises(TypeError, match=r"`info_reward_terms` must be a bool"):
        SphericalVecEnv(num_envs=1, info_reward_terms=value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [False, np.False_])
def test_info_reward_terms_false_leaves_the_terms_out(value: object):
    venv = SphericalVecEnv(num_envs=2, seed=0, info_reward_terms=value)  # type: ignore[arg-type]
    assert venv.info_reward_terms is False
    venv.reset()
    *_, infos = venv.step(np.zeros((2, 3), np.float32))
    assert all("reward_terms" not in info for info in infos)
    assert SphericalVecEnv(num_envs=1, info_reward_terms=np.True_).info_reward_terms is True  # type: ignore[arg-type]


@pytest.mark.parametrize("value", ["no", 1, 0.0])
def test_action_clip_must_be_a_bool_in_every_constructor(value: object):
    match = r"`action_clip` must be a bool"
    with pytest.raises(TypeError, match=match):
        gym.make("SphericalActuator-v0", action_clip=value)
    with pytest.raises(TypeError, match=match):
        gym.make_vec(
            "SphericalActuator-v0", num_envs=2, vectorization_mode="vector_entry_point", action_clip=value
        )
    with pytest.raises(TypeError, match=match):
        SphericalVecEnv(num_envs=1, action_clip=value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", ["no", 0, 1, None])
def test_sb3_policy_normalization_must_be_a_bool(value, tmp_path):
    from spherical_gym.evaluation.policies import SB3Policy

    model = tmp_path / "model.zip"
    model.write_bytes(b"not read: the flag is checked first")
    with pytest.raises(TypeError, match=r"^`normalization` must be a bool, got "):
        SB3Policy(model, normalization=value)
