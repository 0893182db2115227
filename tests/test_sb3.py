"""The stable-baselines3 VecEnv over the native batch: API, same-step autoreset infos, wrappers,
equivalence with single environments, a short PPO run."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecCheckNan, VecEnv, VecMonitor, VecNormalize

from conftest import small_actions
from spherical_gym import METRIC_NAMES, SphericalActuatorEnv
from spherical_gym.sb3 import SphericalVecEnv


def test_shapes_dtypes_and_reset_infos():
    venv = SphericalVecEnv(num_envs=4, scenario="disturbed", seed=0)
    assert isinstance(venv, VecEnv) and venv.num_envs == 4
    assert venv.observation_space.shape == (26,) and venv.action_space.shape == (3,)
    obs = venv.reset()
    assert obs.shape == (4, 26) and obs.dtype == np.float32
    assert all("true_params" in info for info in venv.reset_infos)
    obs, rewards, dones, infos = venv.step(np.zeros((4, 3), np.float32))
    assert obs.shape == (4, 26) and rewards.shape == (4,) and dones.dtype == np.bool_
    assert len(infos) == 4 and all("reward_terms" in i for i in infos)


def test_same_step_autoreset_infos():
    venv = SphericalVecEnv(num_envs=2, scenario="uncertain", seed=3, horizon=5)
    venv.reset()
    single = SphericalActuatorEnv(scenario="uncertain", horizon=5)
    single.reset(seed=3)
    for k in range(5):
        obs, _, dones, infos = venv.step(small_actions(k, 2))
        last = single.step(small_actions(k, 2)[0])
    assert dones.all()
    info = infos[0]
    np.testing.assert_array_equal(info["terminal_observation"], last[0])
    assert info["TimeLimit.truncated"] is True
    assert list(info["episode_metrics"]) == list(METRIC_NAMES)
    assert info["episode_metrics"] == pytest.approx(last[4]["episode_metrics"])
    # the returned observation already belongs to the next episode (the generator continued)
    np.testing.assert_array_equal(obs[0], single.reset()[0])
    assert "true_params" in venv.reset_infos[0]


def test_terminated_episode_is_not_a_timeout():
    venv = SphericalVecEnv(num_envs=1, scenario="nominal", seed=0)
    venv.reset()
    for _ in range(3000):
        _, _, dones, infos = venv.step(np.array([[0.0, 1.0, 0.0]], np.float32))
        if dones[0]:
            break
    assert dones[0] and infos[0]["TimeLimit.truncated"] is False
    assert infos[0]["termination"] == "workspace" and infos[0]["episode_metrics"]["failed"]


def test_equivalent_to_single_envs():
    n = 3
    venv = SphericalVecEnv(num_envs=n, scenario="noisy", seed=50, horizon=12, threads=2)
    obs = venv.reset()
    singles = [SphericalActuatorEnv(scenario="noisy", horizon=12) for _ in range(n)]
    expected = [s.reset(seed=50 + i)[0] for i, s in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(expected))
    for k in range(30):
        actions = small_actions(k, n)
        obs, rewards, dones, infos = venv.step(actions)
        for i, s in enumerate(singles):
            o, r, te, tr, _ = s.step(actions[i])
            assert np.float32(r) == rewards[i]
            if te or tr:
                assert dones[i]
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                o, _ = s.reset()
            np.testing.assert_array_equal(obs[i], o)


def test_seed_method_and_determinism():
    a = SphericalVecEnv(num_envs=2, scenario="uncertain")
    b = SphericalVecEnv(num_envs=2, scenario="uncertain")
    assert a.seed(7) == [7, 8]
    b.seed(7)
    np.testing.assert_array_equal(a.reset(), b.reset())
    assert a._seeds == [None, None]
    np.testing.assert_array_equal(a.reset(), b.reset())  # continued generators


def test_attr_and_method_access():
    venv = SphericalVecEnv(num_envs=3, scenario="uncertain", seed=0)
    venv.reset()
    assert venv.get_attr("render_mode") == [None] * 3
    assert venv.get_attr("observation_space", indices=1)[0] == venv.observation_space
    params = venv.env_method("true_params", indices=[0, 2])
    assert len(params) == 2 and "plant" in params[0]
    assert set(venv.env_method("true_state", indices=0)[0]) == {"t", "q", "qd", "q_ref", "qd_ref", "tau"}
    venv.set_attr("note", "hello", indices=[1])
    assert venv.get_attr("note", indices=[1]) == ["hello"]
    assert venv.env_is_wrapped(VecMonitor) == [False] * 3
    assert venv.has_attr("config") and not venv.has_attr("nope")
    with pytest.raises(ValueError, match="index 5"):
        venv.get_attr("render_mode", indices=[5])


def test_vec_check_nan_monitor_normalize():
    venv = VecNormalize(
        VecMonitor(VecCheckNan(SphericalVecEnv(num_envs=4, seed=0, horizon=20), raise_exception=True))
    )
    venv.reset()
    episodes = 0
    for k in range(45):
        obs, rewards, _, infos = venv.step(np.clip(small_actions(k, 4) * 5, -1, 1))
        assert np.isfinite(obs).all() and np.isfinite(rewards).all()
        for info in infos:
            if "episode" in info:
                episodes += 1
                assert info["episode"]["l"] == 20
                assert "terminal_observation" in info and "episode_metrics" in info
    assert episodes == 8


def test_render_images():
    venv = SphericalVecEnv(num_envs=2, seed=0, render_mode="rgb_array")
    venv.reset()
    venv.step(np.zeros((2, 3), np.float32))
    image = venv.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
    venv.close()


def test_pickle_round_trip():
    venv = SphericalVecEnv(num_envs=2, scenario="stress", seed=9, horizon=100, info_reward_terms=False)
    obs = venv.reset()
    restored = pickle.loads(pickle.dumps(venv))
    assert restored.config == venv.config and restored.num_envs == 2
    np.testing.assert_array_equal(restored.reset(), obs)
    _, _, _, infos = restored.step(np.zeros((2, 3), np.float32))
    assert infos == [{}, {}]


def test_ppo_runs_end_to_end():
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    venv = VecNormalize(VecMonitor(SphericalVecEnv(num_envs=8, scenario="disturbed", seed=0, horizon=200)))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048
    actions, _ = model.predict(venv.reset(), deterministic=True)
    assert actions.shape == (8, 3)
