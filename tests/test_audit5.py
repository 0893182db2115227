"""Regression tests of the fifth audit, item 1: vector and batch base seeds that would wrap
modulo 2**64 (environment i gets seed + i) are refused, not wrapped onto other seeds."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import spherical_gym  # noqa: F401  (registers the ids)
from spherical_gym import SphericalActuatorEnv, SphericalVectorEnv, _native
from spherical_gym.options import EnvOptions
from spherical_gym.sb3 import SphericalVecEnv
from spherical_gym.vector import make_native_batch

U64 = 2**64


# ----------------------------------------------------------------------------- 1. seeds wrap
def _vec(n: int = 3) -> gym.vector.VectorEnv:
    return gym.make_vec("SphericalActuator-v0", num_envs=n, vectorization_mode="vector_entry_point")


def test_vector_reset_refuses_a_base_seed_that_would_wrap():
    venv = _vec(3)
    # Before: env 1 got seed (2**64 - 1) + 1 = 0 mod 2**64, the episode of reset(seed=0).
    for seed in (U64 - 1, U64 - 2):
        with pytest.raises(ValueError, match=r"`seed`.*\[0, 2\*\*64 - num_envs\]"):
            venv.reset(seed=seed)
    # The largest allowed base: env i gets 2**64 - 3 + i, every one distinct from reset(seed=0).
    obs, _ = venv.reset(seed=U64 - 3)
    single = SphericalActuatorEnv()
    single_obs, _ = single.reset(seed=0)
    assert not any(np.array_equal(obs[i], single_obs) for i in range(3))
    last, _ = single.reset(seed=U64 - 1)
    np.testing.assert_array_equal(obs[2], last)


def test_a_refused_vector_seed_changes_nothing():
    venv = SphericalVectorEnv(num_envs=2)
    venv.reset(seed=7)
    state = venv.np_random.bit_generator.state
    with pytest.raises(ValueError, match="`seed`"):
        venv.reset(seed=U64 - 1)
    assert venv.np_random.bit_generator.state == state


def test_native_batch_builders_refuse_a_wrapping_base_seed():
    options = EnvOptions()
    with pytest.raises(ValueError, match=r"`seed`.*\[0, 2\*\*64 - num_envs\]"):
        options.native_batch(3, U64 - 2)
    with pytest.raises(ValueError, match="`seed`"):
        make_native_batch(options.env_config, 3, U64 - 1, "next_step", 1, options.action)
    with pytest.raises(TypeError, match="`seed`"):
        options.native_batch(3, 1.5)  # type: ignore[arg-type]
    residual = EnvOptions(action_mode="residual")
    with pytest.raises(ValueError, match="`seed`"):
        residual.native_batch(2, U64 - 1)
    assert options.native_batch(3, U64 - 3).num_envs == 3


def test_sb3_vec_env_refuses_a_wrapping_seed():
    with pytest.raises(ValueError, match=r"`seed`.*\[0, 2\*\*64 - num_envs\]"):
        SphericalVecEnv(num_envs=3, seed=U64 - 1)
    venv = SphericalVecEnv(num_envs=3)
    with pytest.raises(ValueError, match="`seed`"):
        venv.seed(U64 - 2)


def test_native_kernel_benchmarks_refuse_a_wrapping_base_seed():
    config = EnvOptions().env_config
    with pytest.raises(ValueError, match=r"`seed`.*\[0, 2\*\*64 - n\]"):
        _native.KernelBench(config, 3, seed=U64 - 2)
    with pytest.raises(ValueError, match=r"`seed`.*\[0, 2\*\*64 - n\]"):
        _native.kernel_throughput(config, 2, 1, seed=U64 - 1, warmup=0)
    assert _native.KernelBench(config, 3, seed=U64 - 3).num_envs == 3


def test_native_batch_env_refuses_a_wrapping_base_seed():
    config = EnvOptions().env_config
    with pytest.raises(ValueError, match="`seed`"):
        _native.BatchEnv(config, 3, seed=U64 - 1)
    with pytest.raises(ValueError, match="`seed`"):
        _native.BatchEnv(config, 3).reset(U64 - 1)
