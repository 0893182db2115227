"""Registered ids with an explicit configuration: ``gymnasium.make(id, config=cfg)`` and
``gymnasium.make_vec(id, ..., config=cfg)`` build ``cfg``, not the id's registered scenario."""

from __future__ import annotations

import copy
import json
import pickle

import gymnasium as gym
import numpy as np
import pytest

from spherical_gym import SphericalActuatorEnv, SphericalVectorEnv, make_config
from spherical_gym.registration import ENV_IDS

# A configuration no registered id has: another scenario than the ids' and a short horizon.
CONFIG_SCENARIO = "nominal"


def _config():
    return make_config(CONFIG_SCENARIO, trajectory="cone", horizon=13)


@pytest.mark.parametrize("env_id", ["SphericalActuator-v0", "SphericalActuator-stress-v0"])
@pytest.mark.parametrize("as_", ["native", "json", "dict"])
def test_make_with_config_uses_the_config(env_id: str, as_: str):
    cfg = _config()
    value = {"native": cfg, "json": cfg.to_json(), "dict": json.loads(cfg.to_json())}[as_]
    env = gym.make(env_id, config=value)
    assert env.unwrapped.config == cfg
    assert env.unwrapped.config.scenario == CONFIG_SCENARIO
    assert env.unwrapped.config.horizon_steps == 13
    obs, _ = env.reset(seed=0)
    reference = SphericalActuatorEnv(config=cfg)
    ref_obs, _ = reference.reset(seed=0)
    np.testing.assert_array_equal(obs, ref_obs)
    action = np.array([0.1, -0.2, 0.3], np.float32)
    np.testing.assert_array_equal(env.step(action)[0], reference.step(action)[0])
    # the spec Gymnasium records rebuilds the same environment
    again = gym.make(env.spec)
    assert again.unwrapped.config == cfg


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
def test_make_vec_with_config_uses_the_config(mode: str):
    cfg = _config()
    venv = gym.make_vec("SphericalActuator-stress-v0", num_envs=3, vectorization_mode=mode, config=cfg)
    if mode == "vector_entry_point":
        assert isinstance(venv.unwrapped, SphericalVectorEnv)
        configs = [venv.unwrapped.config]
    else:
        assert isinstance(venv, gym.vector.SyncVectorEnv)
        configs = [e.unwrapped.config for e in venv.envs]
    assert configs and all(c == cfg for c in configs)
    obs, _ = venv.reset(seed=5)
    reference = SphericalVectorEnv(num_envs=3, config=cfg)
    ref_obs, _ = reference.reset(seed=5)
    np.testing.assert_array_equal(obs, ref_obs)
    venv.close()


def test_make_with_config_and_other_kwargs():
    cfg = _config()
    env = gym.make("SphericalActuator-noisy-v0", config=cfg, horizon=21, action_clip=True)
    assert env.unwrapped.config.scenario == CONFIG_SCENARIO
    assert env.unwrapped.config.horizon_steps == 21
    assert env.unwrapped.action_options.action_clip


@pytest.mark.parametrize("factory", ["make", "make_vec", "class", "vector_class"])
def test_explicit_scenario_and_config_is_still_an_error(factory: str):
    cfg = _config()
    with pytest.raises(ValueError, match=r"either `scenario` \(a preset name\) or `config`, not both"):
        if factory == "make":
            gym.make("SphericalActuator-v0", scenario="nominal", config=cfg)
        elif factory == "make_vec":
            gym.make_vec(
                "SphericalActuator-v0",
                num_envs=2,
                vectorization_mode="vector_entry_point",
                scenario="nominal",
                config=cfg,
            )
        elif factory == "class":
            SphericalActuatorEnv(scenario="nominal", config=cfg)
        else:
            SphericalVectorEnv(num_envs=2, scenario="nominal", config=cfg)


@pytest.mark.parametrize("env_id, scenario", sorted(ENV_IDS.items()))
def test_registered_scenario_without_config(env_id: str, scenario: str):
    """Without `config` each id still builds its scenario, and an explicit scenario replaces it."""
    assert gym.make(env_id).unwrapped.config.scenario == scenario
    assert gym.make(env_id, scenario="noisy").unwrapped.config.scenario == "noisy"


def test_registered_scenario_marker_behaves_as_its_name():
    from spherical_gym.registration import RegisteredScenario

    spec = gym.spec("SphericalActuator-v0")
    value = spec.kwargs["scenario"]
    assert isinstance(value, RegisteredScenario)
    assert value == "uncertain" and hash(value) == hash("uncertain") and repr(value) == "'uncertain'"
    assert spec.kwargs == {"scenario": "uncertain"}
    # Gymnasium deep-copies spec kwargs (make, make_vec) and environments pickle their spec
    for copied in (copy.deepcopy(value), pickle.loads(pickle.dumps(value))):
        assert type(copied) is RegisteredScenario and copied == "uncertain"
    env = gym.make("SphericalActuator-v0", config=_config())
    restored = pickle.loads(pickle.dumps(env.unwrapped))
    assert restored.config == env.unwrapped.config
