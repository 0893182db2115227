"""Regression tests of the fifth audit, item 2: NumPy masked arrays are refused as actions
(their mask was dropped and the masked values used), with a TypeError saying what to pass."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import spherical_gym  # noqa: F401  (registers the ids)
from spherical_gym import _native
from spherical_gym.options import EnvOptions
from spherical_gym.sb3 import SphericalVecEnv


def _vec(n: int = 3) -> gym.vector.VectorEnv:
    return gym.make_vec("SphericalActuator-v0", num_envs=n, vectorization_mode="vector_entry_point")


MASKED = np.ma.masked_array([0.1, 0.9, 0.2], mask=[0, 1, 0])
MASK_MESSAGE = r"`actions?` must not be a numpy masked array.*np\.ma\.filled\(a, value\).*a\.data"


def test_single_env_refuses_a_masked_action_and_is_left_unchanged():
    env = gym.make("SphericalActuator-v0")
    reference = gym.make("SphericalActuator-v0")
    env.reset(seed=3)
    reference.reset(seed=3)
    for action in (MASKED, MASKED.astype(np.float32), np.ma.masked_array(np.zeros(3), mask=False)):
        with pytest.raises(TypeError, match=MASK_MESSAGE):
            env.step(action)
    filled = np.ma.filled(MASKED, 0.0)
    np.testing.assert_array_equal(env.step(filled)[0], reference.step(filled)[0])
    # The native environment itself refuses it too (read_f64).
    native = env.unwrapped.native
    with pytest.raises(TypeError, match=MASK_MESSAGE):
        native.step(MASKED)


def test_vector_env_refuses_masked_actions():
    venv = _vec(3)
    venv.reset(seed=1)
    actions = np.ma.masked_array(np.tile([0.1, 0.9, 0.2], (3, 1)), mask=np.tile([0, 1, 0], (3, 1)))
    for a in (actions, actions.astype(np.float32)):
        with pytest.raises(TypeError, match=MASK_MESSAGE):
            venv.step(a)
    # A plain array still steps.
    venv.step(np.ma.filled(actions, 0.0).astype(np.float32))


def test_sb3_vec_env_refuses_masked_actions():
    venv = SphericalVecEnv(num_envs=2, seed=0)
    venv.reset()
    actions = np.ma.masked_array(np.tile([0.1, 0.9, 0.2], (2, 1)), mask=np.tile([0, 1, 0], (2, 1)))
    with pytest.raises(TypeError, match=MASK_MESSAGE):
        venv.step_async(actions)
    with pytest.raises(TypeError, match=MASK_MESSAGE):
        venv.step(actions.astype(np.float32))
    venv.step(actions.data)


def test_masked_arrays_are_refused_by_every_native_reader():
    # read_f64, the reader of every array argument but the batch's fast action path.
    config = EnvOptions().env_config
    with pytest.raises(TypeError, match=r"`obs` must not be a numpy masked array"):
        config.decode_observation(np.ma.masked_array(np.zeros(26), mask=False))

    # A plain ndarray subclass that is not masked still reads.
    class Sub(np.ndarray):
        pass

    native = _native.Env(config, 0)
    native.step(np.array([0.1, 0.0, 0.0]).view(Sub))


def test_native_batch_env_refuses_masked_actions():
    batch = _native.BatchEnv(EnvOptions().env_config, 2)
    batch.reset(0)
    with pytest.raises(TypeError, match="masked"):
        batch.step(np.ma.masked_array(np.zeros((2, 3)), mask=False))
