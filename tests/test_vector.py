"""The Gymnasium vector environment over the native batch: make_vec, autoreset, seeding,
equivalence with single environments, info layout, pickling."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from conftest import small_actions
from spherical_gym import METRIC_NAMES, REWARD_TERM_NAMES, SphericalActuatorEnv, SphericalVectorEnv


@pytest.mark.parametrize("env_id", ["SphericalActuator-v0", "SphericalActuator-noisy-v0"])
def test_make_vec_uses_native_batch(env_id: str):
    venv = gym.make_vec(env_id, num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, SphericalVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.num_envs == 5
    assert venv.single_observation_space.shape == (26,)
    assert venv.observation_space.shape == (5, 26) and venv.observation_space.dtype == np.float32
    assert venv.single_action_space.shape == (3,)
    assert venv.action_space.shape == (5, 3)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (5, 26) and obs.dtype == np.float32 and obs in venv.observation_space
    assert info["_true_params"].all()
    assert info["true_params"]["plant"]["torque_gain"].shape == (5, 3)
    venv.action_space.seed(0)
    obs2, rewards, terminated, truncated, info = venv.step(venv.action_space.sample())
    assert obs2.shape == (5, 26) and obs2.dtype == np.float32 and not np.shares_memory(obs, obs2)
    assert rewards.shape == (5,) and rewards.dtype == np.float32
    assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    assert set(info["reward_terms"]) == {*REWARD_TERM_NAMES, *(f"_{n}" for n in REWARD_TERM_NAMES)}
    np.testing.assert_allclose(
        rewards, np.sum([info["reward_terms"][n] for n in REWARD_TERM_NAMES], axis=0), rtol=1e-5, atol=1e-6
    )
    venv.close()


def test_make_vec_kwargs_pass_through():
    venv = gym.make_vec(
        "SphericalActuator-nominal-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        horizon=7,
        threads=2,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    assert venv.unwrapped.config.horizon_steps == 7 and venv.unwrapped.threads == 2
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP


def _single_rollout(scenario: str, seed: int, steps: int, horizon: int, index: int) -> list[tuple]:
    """Single-env trajectory with next-step autoreset semantics."""
    env = SphericalActuatorEnv(scenario=scenario, horizon=horizon)
    obs, _ = env.reset(seed=seed)
    out = [(obs, 0.0, False, False)]
    done = False
    for k in range(steps):
        if done:
            obs, _ = env.reset()
            out.append((obs, 0.0, False, False))
            done = False
            continue
        obs, r, te, tr, _ = env.step(small_actions(k, index + 1)[index])
        out.append((obs, np.float32(r), te, tr))
        done = te or tr
    return out


@pytest.mark.parametrize("threads", [1, 2])
def test_equivalent_to_single_envs_across_autoreset(threads: int):
    n, steps, horizon = 3, 40, 15
    venv = SphericalVectorEnv(n, scenario="noisy", horizon=horizon, threads=threads)
    obs, _ = venv.reset(seed=100)
    trace = [(obs, np.zeros(n, np.float32), np.zeros(n, bool), np.zeros(n, bool))]
    for k in range(steps):
        o, r, te, tr, _ = venv.step(small_actions(k, n))
        trace.append((o, r, te, tr))
    for i in range(n):
        single = _single_rollout("noisy", 100 + i, steps, horizon, i)
        for k, (s, v) in enumerate(zip(single, trace, strict=True)):
            np.testing.assert_array_equal(s[0], v[0][i], err_msg=f"env {i} step {k}")
            assert s[1] == v[1][i], (i, k)
            assert (s[2], s[3]) == (v[2][i], v[3][i])


def test_next_step_autoreset_info():
    venv = SphericalVectorEnv(2, scenario="disturbed", horizon=3)
    venv.reset(seed=1)
    for _ in range(2):
        venv.step(np.zeros((2, 3), np.float32))
    _, _, terminated, truncated, info = venv.step(np.zeros((2, 3), np.float32))
    assert truncated.all() and not terminated.any()
    metrics = info["episode_metrics"]
    assert info["_episode_metrics"].all()
    for name in METRIC_NAMES:
        assert metrics[name].shape == (2,) and metrics[f"_{name}"].all()
    assert (metrics["steps"] == 3).all() and metrics["steps"].dtype == np.int64
    assert metrics["failed"].dtype == np.bool_
    obs, rewards, terminated, truncated, info = venv.step(np.ones((2, 3), np.float32))
    assert (rewards == 0).all() and not terminated.any() and not truncated.any()
    assert not info["_reward_terms"].any() and info["_true_params"].all()
    assert "episode_metrics" not in info
    np.testing.assert_array_equal(obs[:, 23:], 0.0)  # previous action of a fresh episode


def test_same_step_autoreset_info():
    venv = SphericalVectorEnv(2, scenario="uncertain", horizon=3, autoreset_mode="same_step")
    venv.reset(seed=1)
    reference = SphericalVectorEnv(2, scenario="uncertain", horizon=3, autoreset_mode="disabled")
    reference.reset(seed=1)
    for _ in range(2):
        venv.step(np.zeros((2, 3), np.float32))
        reference.step(np.zeros((2, 3), np.float32))
    obs, _, _, truncated, info = venv.step(np.zeros((2, 3), np.float32))
    ref_obs, *_ = reference.step(np.zeros((2, 3), np.float32))
    assert truncated.all()
    assert info["_final_obs"].all() and info["_final_info"].all()
    np.testing.assert_array_equal(np.stack(info["final_obs"]), ref_obs)
    assert (info["final_info"]["episode_metrics"]["steps"] == 3).all()
    assert info["_true_params"].all() and not info["_reward_terms"].any()
    assert not np.array_equal(obs, ref_obs)  # already the next episode
    _, rewards, *_ = venv.step(np.zeros((2, 3), np.float32))
    assert (rewards != 0).all()


def test_disabled_autoreset_and_partial_reset():
    venv = SphericalVectorEnv(3, scenario="nominal", horizon=2, autoreset_mode=AutoresetMode.DISABLED)
    obs0, _ = venv.reset(seed=5)
    venv.step(np.zeros((3, 3), np.float32))
    _, _, _, truncated, _ = venv.step(np.zeros((3, 3), np.float32))
    assert truncated.all()
    from spherical_gym import EpisodeOverError

    with pytest.raises(EpisodeOverError):
        venv.step(np.zeros((3, 3), np.float32))
    mask = np.array([True, False, True])
    obs, info = venv.reset(seed=5, options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[mask], obs0[mask])
    assert info["_true_params"].tolist() == mask.tolist()
    with pytest.raises(EpisodeOverError):
        venv.step(np.zeros((3, 3), np.float32))
    venv.reset(options={"reset_mask": ~mask})
    venv.step(np.zeros((3, 3), np.float32))


def test_seeding_semantics():
    a, b = SphericalVectorEnv(4, scenario="uncertain"), SphericalVectorEnv(4, scenario="uncertain")
    oa, _ = a.reset(seed=10)
    ob, _ = b.reset(seed=[10, 11, 12, 13])
    np.testing.assert_array_equal(oa, ob)
    single = SphericalActuatorEnv(scenario="uncertain")
    for i in range(4):
        np.testing.assert_array_equal(single.reset(seed=10 + i)[0], oa[i])
    # unseeded resets continue every generator identically
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    # the first unseeded reset derives its base seed from np_random
    c, d = SphericalVectorEnv(2), SphericalVectorEnv(2)
    c.np_random, d.np_random = np.random.default_rng(3), np.random.default_rng(3)
    np.testing.assert_array_equal(c.reset()[0], d.reset()[0])
    # mixed list: None continues (here: derives) the generator
    e = SphericalVectorEnv(2)
    obs, _ = e.reset(seed=[7, None])
    np.testing.assert_array_equal(obs[0], single.reset(seed=7)[0])


def test_thread_count_does_not_change_results():
    traces = []
    for threads in (1, 2, 0):
        venv = SphericalVectorEnv(70, scenario="stress", horizon=20, threads=threads)
        obs, _ = venv.reset(seed=3)
        rows = [obs]
        for k in range(30):
            rows.append(venv.step(small_actions(k, 70))[0])
        traces.append(np.stack(rows))
    np.testing.assert_array_equal(traces[0], traces[1])
    np.testing.assert_array_equal(traces[0], traces[2])


def test_termination_reason_in_info():
    venv = SphericalVectorEnv(2, scenario="nominal")
    venv.reset(seed=0)
    actions = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], np.float32)
    for _ in range(3000):
        _, _, terminated, _, info = venv.step(actions)
        if terminated.any():
            break
    assert terminated.tolist() == [True, False]
    assert info["termination"][0] == "workspace" and info["_termination"].tolist() == [True, False]
    assert info["episode_metrics"]["failed"][0] and info["_episode_metrics"].tolist() == [True, False]


def test_render_and_pickle():
    venv = SphericalVectorEnv(3, scenario="nominal", render_mode="rgb_array", render_envs=2, horizon=50)
    venv.reset(seed=0)
    for k in range(3):
        venv.step(small_actions(k, 3))
    frames = venv.render()
    assert len(frames) == 2 and frames[0].ndim == 3 and frames[0].dtype == np.uint8
    venv.close()
    restored = pickle.loads(pickle.dumps(venv))
    assert restored.config == venv.config and restored.num_envs == 3
    assert restored.autoreset_mode == venv.autoreset_mode
    np.testing.assert_array_equal(restored.reset(seed=4)[0], venv.reset(seed=4)[0])
    restored.step(np.zeros((3, 3), np.float32))


def test_returns_fresh_arrays():
    venv = SphericalVectorEnv(2)
    obs_a, _ = venv.reset(seed=0)
    out_a = venv.step(np.zeros((2, 3), np.float32))
    out_b = venv.step(np.zeros((2, 3), np.float32))
    for x, y in zip(out_a[:4], out_b[:4], strict=True):
        assert not np.shares_memory(x, y)
    assert not np.shares_memory(obs_a, out_a[0])
