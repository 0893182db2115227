"""The single Gymnasium environment: API checks, spaces, info, seeding, rendering, pickling."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import spherical_gym
from conftest import small_actions
from spherical_gym import ENV_IDS, METRIC_NAMES, OBS_NAMES, REWARD_TERM_NAMES, SphericalActuatorEnv


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_gymnasium_check_env(env_id: str):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings count as failures
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_sb3_check_env(env_id: str):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped, warn=True)


def test_registration():
    assert ENV_IDS["SphericalActuator-v0"] == "uncertain"
    for name in spherical_gym.SCENARIO_PRESETS:
        spec = gym.spec(f"SphericalActuator-{name}-v0")
        assert spec.max_episode_steps is None
        assert spec.vector_entry_point == "spherical_gym.vector:SphericalVectorEnv"
        assert spec.kwargs == {"scenario": name}
    env = gym.make("SphericalActuator-v0")
    assert env.unwrapped.config.scenario == "uncertain"
    assert "TimeLimit" not in str(env)


def test_spaces_and_dtypes():
    env = SphericalActuatorEnv(scenario="nominal")
    assert env.observation_space.shape == (26,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (3,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    low, high = env.config.observation_bounds()
    np.testing.assert_array_equal(env.observation_space.low, low)
    np.testing.assert_array_equal(env.observation_space.high, high)
    assert len(OBS_NAMES) == 26
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (26,)
    obs2, reward, terminated, truncated, _ = env.step(np.zeros(3, np.float32))
    assert obs2.dtype == np.float32 and isinstance(reward, float)
    assert terminated is False and truncated is False
    assert obs2 is not obs and not np.shares_memory(obs, obs2)


def test_reset_info_has_true_params():
    env = SphericalActuatorEnv(scenario="uncertain")
    _, info = env.reset(seed=3)
    params = info["true_params"]
    assert set(params) == {"plant", "disturbance", "sensor"}
    plant = params["plant"]
    assert set(plant["inertia"]) == {"ixx", "iyy", "izz"}
    assert plant["torque_gain"].shape == (3,)
    np.testing.assert_allclose(plant["torque_limit_nm"], env.torque_limit_nm)
    _, info2 = env.reset(seed=4)
    assert info2["true_params"]["plant"]["inertia"] != plant["inertia"]


def test_step_info_terms_sum_to_reward():
    env = SphericalActuatorEnv(scenario="disturbed")
    env.reset(seed=5)
    for k in range(20):
        _, reward, _, _, info = env.step(small_actions(k)[0])
        terms = info["reward_terms"]
        assert list(terms) == list(REWARD_TERM_NAMES)
        assert reward == pytest.approx(sum(terms.values()), rel=1e-12, abs=1e-15)
        assert all(v <= 0 for v in terms.values())


def test_truncation_at_horizon_and_episode_metrics():
    env = SphericalActuatorEnv(scenario="uncertain", horizon=50)
    env.reset(seed=0)
    for k in range(50):
        _, _, terminated, truncated, info = env.step(small_actions(k)[0])
        assert not terminated
        if k < 49:
            assert not truncated and "episode_metrics" not in info
    assert truncated
    metrics = info["episode_metrics"]
    assert list(metrics) == list(METRIC_NAMES)
    assert metrics["steps"] == 50 and metrics["failed"] is False
    assert metrics["rmse_deg"] > 0 and metrics["energy_j"] > 0
    with pytest.raises(spherical_gym.EpisodeOverError):
        env.step(np.zeros(3, np.float32))
    env.reset()
    env.step(np.zeros(3, np.float32))


def test_termination_workspace_reason():
    env = SphericalActuatorEnv(scenario="nominal")
    env.reset(seed=0)
    for _ in range(5000):
        _, _, terminated, truncated, info = env.step(np.array([0.0, 1.0, 0.0], np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["termination"] == "workspace"
    assert info["reward_terms"]["termination"] == -100.0
    assert info["episode_metrics"]["failed"] is True


def test_seeding_reproduces_episodes():
    a, b = SphericalActuatorEnv(scenario="noisy"), SphericalActuatorEnv(scenario="noisy")
    oa, _ = a.reset(seed=42)
    ob, _ = b.reset(seed=42)
    np.testing.assert_array_equal(oa, ob)
    for k in range(100):
        ra = a.step(small_actions(k)[0])
        rb = b.step(small_actions(k)[0])
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1] == rb[1]
    # continuing without a seed is deterministic too
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    assert not np.array_equal(a.reset(seed=43)[0], b.reset(seed=42)[0])


def test_first_unseeded_reset_derives_from_np_random():
    a, b = SphericalActuatorEnv(), SphericalActuatorEnv()
    a.np_random = np.random.default_rng(7)
    b.np_random = np.random.default_rng(7)
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    c = SphericalActuatorEnv()
    c.np_random = np.random.default_rng(8)
    assert not np.array_equal(c.reset()[0], SphericalActuatorEnv().reset(seed=0)[0])


def test_step_before_reset_is_an_error():
    env = SphericalActuatorEnv()
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(3, np.float32))


def test_decode_and_true_state():
    env = SphericalActuatorEnv(scenario="nominal")
    obs, _ = env.reset(seed=1)
    d = env.decode_observation(obs)
    state = env.true_state()
    np.testing.assert_allclose(d["q_ref"][:2], state["q_ref"][:2], atol=1e-6)
    np.testing.assert_allclose(d["q"][:2], state["q"][:2], atol=1e-6)  # perfect sensors
    batch = env.decode_observation(np.stack([obs, obs]))
    assert batch["e"].shape == (2, 3)


def test_render_rgb_array():
    env = SphericalActuatorEnv(render_mode="rgb_array", render_width=320, render_height=240)
    env.reset(seed=0)
    for k in range(5):
        env.step(small_actions(k)[0])
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 0
    env.close()
    env.close()


def test_render_human_headless():
    env = SphericalActuatorEnv(render_mode="human", render_width=200, render_height=150)
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    assert env.render() is None
    env.close()


def test_unknown_render_mode():
    with pytest.raises(ValueError, match="rgb_array"):
        SphericalActuatorEnv(render_mode="ansi")


def test_pickle_round_trip():
    env = SphericalActuatorEnv(
        scenario="disturbed", horizon=300, reward_weights={"smoothness": 0.5}, action_clip=True
    )
    env.reset(seed=11)
    env.step(np.zeros(3, np.float32))
    restored = pickle.loads(pickle.dumps(env))
    assert restored.config == env.config
    assert restored.action_options == env.action_options
    assert restored.np_random.bit_generator.state == env.np_random.bit_generator.state
    np.testing.assert_array_equal(restored.reset(seed=11)[0], env.reset(seed=11)[0])
    for k in range(10):
        np.testing.assert_array_equal(restored.step(small_actions(k)[0])[0], env.step(small_actions(k)[0])[0])
    wrapped = pickle.loads(pickle.dumps(gym.make("SphericalActuator-stress-v0")))
    wrapped.reset(seed=0)
    wrapped.step(wrapped.action_space.sample())


def test_deepcopy_keeps_running_state():
    env = SphericalActuatorEnv(scenario="noisy")
    env.reset(seed=2)
    for k in range(30):
        env.step(small_actions(k)[0])
    twin = copy.deepcopy(env)
    for k in range(30, 60):
        a, b = env.step(small_actions(k)[0]), twin.step(small_actions(k)[0])
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]


def test_config_argument_and_overrides():
    cfg = spherical_gym.make_config("nominal", trajectory="cone", dt=2e-3, substeps=2, horizon=100)
    env = SphericalActuatorEnv(config=cfg)
    assert env.config.trajectory == "cone" and env.dt == 2e-3 and env.horizon == 100
    env2 = SphericalActuatorEnv(config=cfg.to_json(), horizon=10)
    assert env2.horizon == 10 and env2.config.trajectory == "cone"
    with pytest.raises(ValueError, match="either"):
        SphericalActuatorEnv(scenario="nominal", config=cfg)


def test_residual_mode_options_are_validated():
    with pytest.raises(ValueError, match=r"smc, smc_sat.*aflsmc.*ctc"):
        SphericalActuatorEnv(action_mode="residual", residual_controller="lqr")
    with pytest.raises(ValueError, match="residual_scale"):
        SphericalActuatorEnv(action_mode="residual", residual_scale=1.5)
    with pytest.raises(ValueError, match="torque, residual"):
        SphericalActuatorEnv(action_mode="velocity")
    with pytest.raises(ValueError, match="only used with action_mode='residual'"):
        SphericalActuatorEnv(residual_controller="smc")
