"""EnvOptions: one validated, immutable options type behind the three environment classes."""

from __future__ import annotations

import copy
import dataclasses
import inspect
import pickle

import gymnasium as gym
import numpy as np
import pytest

import spherical_gym
from conftest import small_actions
from spherical_gym import baselines
from spherical_gym.env import SphericalActuatorEnv
from spherical_gym.options import OPTION_NAMES, EnvOptions
from spherical_gym.sb3 import SphericalVecEnv
from spherical_gym.vector import SphericalVectorEnv

OPTS = EnvOptions(
    scenario="disturbed",
    trajectory="cone",
    horizon=40,
    reward_weights={"smoothness": 0.5},
    observation_scales={"rate_rad_s": 4.0},
    overrides={"scenario": {"friction_scale": [0.5, 2.0]}},
)
RESIDUAL = EnvOptions(scenario="noisy", horizon=40, action_mode="residual", residual_scale=0.3)


def test_the_option_names_are_the_constructor_keywords():
    assert OPTION_NAMES == (
        "scenario",
        "config",
        "trajectory",
        "dt",
        "substeps",
        "horizon",
        "reward_weights",
        "observation_scales",
        "overrides",
        "action_mode",
        "residual_controller",
        "residual_scale",
        "action_clip",
    )
    for cls in (SphericalActuatorEnv, SphericalVectorEnv, SphericalVecEnv):
        params = inspect.signature(cls).parameters
        assert set(OPTION_NAMES) <= set(params) and "options" in params, cls


def test_options_resolve_as_make_config_and_the_action_settings():
    expected = spherical_gym.make_config(
        "disturbed",
        trajectory="cone",
        horizon=40,
        reward_weights={"smoothness": 0.5},
        observation_scales={"rate_rad_s": 4.0},
        overrides={"scenario": {"friction_scale": [0.5, 2.0]}},
    )
    assert OPTS.env_config == expected
    assert OPTS.action.action_mode == "torque" and OPTS.action.action_scale == 1.0
    assert EnvOptions().env_config == spherical_gym.make_config("uncertain")
    assert RESIDUAL.action.residual_controller == "aflsmc" and RESIDUAL.action.action_scale == 0.3
    cfg = spherical_gym.make_config("nominal")
    for config in (cfg, cfg.to_json(), spherical_gym.config.config_to_dict(cfg)):
        options = EnvOptions(config=config, horizon=7)
        assert options.config == cfg, "a JSON or dict config is stored parsed"
        assert options.env_config.horizon_steps == 7 and options.env_config.scenario == "nominal"


@pytest.mark.parametrize(
    "kwargs, error, needles",
    [
        ({"scenario": "windy"}, ValueError, ["scenario preset 'windy'", "nominal, uncertain"]),
        ({"scenario": 3}, TypeError, ["`scenario`", "str"]),
        ({"config": 3.0}, TypeError, ["`config`", "EnvConfig"]),
        ({"config": "{"}, ValueError, ["config", "JSON"]),
        ({"scenario": "nominal", "config": spherical_gym.make_config()}, ValueError, ["either `scenario`"]),
        ({"trajectory": 5}, TypeError, ["`trajectory`"]),
        ({"trajectory": "zigzag"}, ValueError, ["trajectory preset 'zigzag'", "multi_sine"]),
        ({"dt": -1}, ValueError, ["`dt_s` = -1", "0.1] s"]),
        ({"dt": "x"}, TypeError, ["`dt`", "real number"]),
        ({"substeps": 0}, ValueError, ["`substeps` = 0", "[1, 1000]"]),
        ({"horizon": 0}, ValueError, ["`horizon_steps` = 0", "[1, "]),
        ({"reward_weights": {"trackin": 1.0}}, ValueError, ["reward_weights", "trackin", "tracking"]),
        ({"observation_scales": [1.0]}, TypeError, ["`observation_scales`", "dict"]),
        ({"overrides": {"dt": 1}}, ValueError, ["configuration key 'dt'", "dt_s"]),
        ({"action_mode": "force"}, ValueError, ["action_mode 'force'", "torque, residual"]),
        (
            {"action_mode": "residual", "residual_controller": "lqr"},
            ValueError,
            ["residual_controller 'lqr'", "aflsmc"],
        ),
        ({"residual_controller": "smc"}, ValueError, ["`residual_controller`", "action_mode='residual'"]),
        ({"residual_scale": 0.5}, ValueError, ["`residual_scale`", "action_mode='residual'"]),
        (
            {"action_mode": "residual", "residual_scale": 0.0},
            ValueError,
            ["`residual_scale` = 0", "(0, 1]"],
        ),
        ({"action_clip": "yes"}, TypeError, ["`action_clip`", "bool"]),
    ],
)
def test_every_bad_option_is_one_clear_error(kwargs: dict, error: type, needles: list[str]):
    with pytest.raises(error) as raised:
        EnvOptions(**kwargs)
    for needle in needles:
        assert needle in str(raised.value), (needle, str(raised.value))
    # The environment classes raise the same, before anything is built.
    for make in (SphericalActuatorEnv, SphericalVectorEnv, SphericalVecEnv):
        with pytest.raises(error) as again:
            make(**kwargs)
        assert str(again.value) == str(raised.value)


def test_options_are_immutable_copies():
    weights = {"tracking": 2.0}
    options = EnvOptions(reward_weights=weights, overrides={"reward": {"rate": 0.5}})
    weights["tracking"] = 3.0
    assert options.reward_weights == {"tracking": 2.0}, "the caller's dict is copied"
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.horizon = 10  # type: ignore[misc]
    with pytest.raises(TypeError):
        options.reward_weights["tracking"] = 5.0  # type: ignore[index]
    assert options.env_config == spherical_gym.make_config(
        reward_weights={"tracking": 2.0}, overrides={"reward": {"rate": 0.5}}
    )


def test_options_have_value_semantics():
    same = EnvOptions(
        scenario="disturbed",
        trajectory="cone",
        horizon=40,
        reward_weights={"smoothness": 0.5},
        observation_scales={"rate_rad_s": 4.0},
        overrides={"scenario": {"friction_scale": [0.5, 2.0]}},
    )
    assert same == OPTS and hash(same) == hash(OPTS)
    assert OPTS != OPTS.replace(horizon=41) and OPTS != EnvOptions()
    assert EnvOptions(horizon=5000) != EnvOptions(), "equality compares the values given"
    assert EnvOptions(horizon=5000).env_config == EnvOptions().env_config
    for copied in (pickle.loads(pickle.dumps(OPTS)), copy.deepcopy(OPTS), copy.copy(OPTS)):
        assert copied == OPTS and copied.env_config == OPTS.env_config
    spec = baselines.resolve_spec("smc", k=0.2)
    with_spec = EnvOptions(action_mode="residual", residual_controller=spec)
    assert pickle.loads(pickle.dumps(with_spec)) == with_spec
    assert hash(with_spec) == hash(copy.copy(with_spec))
    assert EnvOptions(**OPTS.to_kwargs()) == OPTS
    assert EnvOptions().to_kwargs() == {}
    assert (
        repr(RESIDUAL)
        == "EnvOptions(scenario='noisy', horizon=40, action_mode='residual', residual_scale=0.3)"
    )
    with pytest.raises(ValueError, match="horizon_steps"):
        OPTS.replace(horizon=0)


def _rollout(env, steps: int = 30) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=5)
    observations, rewards = [obs], []
    for k in range(steps):
        obs, reward, *_ = env.step(small_actions(k)[0])
        observations.append(obs)
        rewards.append(reward)
    return np.asarray(observations), np.asarray(rewards)


@pytest.mark.parametrize("options", [OPTS, RESIDUAL], ids=["torque", "residual"])
def test_the_three_classes_share_the_options_and_simulate_the_same(options: EnvOptions):
    by_options = SphericalActuatorEnv(options=options)
    by_keywords = SphericalActuatorEnv(**options.to_kwargs())
    assert by_options.options == by_keywords.options == options
    assert by_options.config == options.env_config and by_options.action_options == options.action
    obs, rewards = _rollout(by_options)
    obs_kw, rewards_kw = _rollout(by_keywords)
    np.testing.assert_array_equal(obs, obs_kw)
    np.testing.assert_array_equal(rewards, rewards_kw)

    vector = SphericalVectorEnv(num_envs=2, options=options)
    sb3 = SphericalVecEnv(num_envs=2, seed=5, options=options)
    assert vector.options == sb3.options == options
    assert sb3.get_attr("options") == [options, options]
    v_obs, _ = vector.reset(seed=5)
    s_obs = sb3.reset()
    np.testing.assert_array_equal(v_obs[0], obs[0])
    np.testing.assert_array_equal(s_obs[0], obs[0])
    for k in range(30):
        actions = np.repeat(small_actions(k), 2, axis=0)
        v_obs, v_rewards, *_ = vector.step(actions)
        s_obs, s_rewards, *_ = sb3.step(actions)
        np.testing.assert_array_equal(v_obs[0], obs[k + 1])
        np.testing.assert_array_equal(s_obs[0], obs[k + 1])
        assert v_rewards[0] == s_rewards[0] == np.float32(rewards[k])


def test_options_and_keywords_are_not_mixed():
    for make in (SphericalActuatorEnv, SphericalVectorEnv, SphericalVecEnv):
        with pytest.raises(ValueError, match=r"either `options` or the option keyword\(s\) `horizon`"):
            make(options=OPTS, horizon=10)
        with pytest.raises(TypeError, match="`options` must be an EnvOptions, got dict"):
            make(options={"horizon": 10})
    with pytest.raises(ValueError, match="`action_mode`, `action_clip`"):
        SphericalActuatorEnv(options=OPTS, action_mode="residual", action_clip=True)
    with pytest.raises(TypeError, match="unknown option keyword"):
        EnvOptions.from_keywords(OPTS, horizn=3)
    assert EnvOptions.from_keywords(None, horizon=3) == EnvOptions(horizon=3)


def test_gymnasium_make_takes_options_or_keywords():
    env = gym.make("SphericalActuator-stress-v0", options=OPTS)
    assert env.unwrapped.options == OPTS, "the id's registered scenario yields to the options"
    cfg = spherical_gym.make_config("nominal", horizon=30)
    env = gym.make("SphericalActuator-stress-v0", config=cfg, action_clip=True)
    assert env.unwrapped.options == EnvOptions(config=cfg, action_clip=True)
    assert gym.make("SphericalActuator-noisy-v0").unwrapped.options == EnvOptions(scenario="noisy")
    venv = gym.make_vec(
        "SphericalActuator-v0", num_envs=2, vectorization_mode="vector_entry_point", options=RESIDUAL
    )
    assert venv.unwrapped.options == RESIDUAL
    unlimited = OPTS.replace(horizon=None)
    venv = SphericalVectorEnv(num_envs=2, options=unlimited, max_episode_steps=12)
    assert venv.options == OPTS.replace(horizon=12) and venv.config.horizon_steps == 12
    with pytest.raises(ValueError, match="max_episode_steps"):
        SphericalVectorEnv(num_envs=2, options=OPTS, max_episode_steps=12)


def test_pickled_environments_keep_their_options():
    single = SphericalActuatorEnv(options=OPTS, render_width=320)
    restored = pickle.loads(pickle.dumps(single))
    assert restored.options == OPTS and restored._render_size == (320, 480, 1000)
    assert copy.deepcopy(single).options is single.options, "immutable: shared by a deep copy"
    for venv in (SphericalVectorEnv(num_envs=2, options=RESIDUAL), SphericalVecEnv(num_envs=2, options=OPTS)):
        restored = pickle.loads(pickle.dumps(venv))
        assert restored.options == venv.options and restored.num_envs == 2


def test_states_pickled_before_the_options_type_still_load():
    # The state an environment pickled before EnvOptions existed: the option keywords.
    env = SphericalActuatorEnv.__new__(SphericalActuatorEnv)
    kwargs = {
        "config": OPTS.env_config.to_json(),
        "action_mode": "torque",
        "residual_controller": None,
        "residual_scale": None,
        "action_clip": True,
        "render_mode": None,
        "render_width": 720,
        "render_height": 480,
        "render_window": 1000,
    }
    env.__setstate__({"kwargs": kwargs, "np_random_state": None, "spec": None})
    assert env.config == OPTS.env_config and env.action_options.action_clip
