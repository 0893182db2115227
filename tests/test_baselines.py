"""Reference controllers from Python: the SB3-style policy, the Rust closed loop, the residual mode."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

from spherical_gym import SphericalActuatorEnv, SphericalVectorEnv, baselines, make_config
from spherical_gym.sb3 import SphericalVecEnv

CONTROLLERS = ["smc", "smc_sat", "aflsmc", "pid", "ctc"]


def _python_episode(policy: baselines.ControllerPolicy, env: SphericalActuatorEnv, seed: int) -> dict:
    obs, _ = env.reset(seed=seed)
    start = np.array([True])
    while True:
        action, _ = policy.predict(obs, episode_start=start, deterministic=True)
        assert action.shape == (3,) and action.dtype == np.float32
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info["episode_metrics"]


def test_names_and_unknown_controller():
    names = baselines.names()
    assert {"smc", "smc_sat", "aflsmc", "pid", "ctc"} <= set(names)
    with pytest.raises(ValueError, match=r"smc, smc_sat.*aflsmc.*pid, ctc"):
        baselines.make("lqr")
    with pytest.raises(ValueError, match="smc, smc_sat"):
        baselines.evaluate("lqr", "uncertain", [0])


def test_invalid_gains_name_the_field():
    with pytest.raises(ValueError, match=r"k\[0\]"):
        baselines.make("smc", k=-1.0)
    with pytest.raises(ValueError, match=r"gamma.*lambda"):
        baselines.make("smc", gamma=3.0)
    policy = baselines.make("smc", **{"lambda": [10, 20, 30]}, k=0.5)
    assert '"lambda":[10.0,20.0,30.0]' in policy.spec.to_json()


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("scenario", ["uncertain", "noisy"])
def test_python_env_matches_rust_closed_loop(name: str, scenario: str):
    cfg = make_config(scenario, horizon=600)
    seeds = [3, 4]
    rust = baselines.evaluate(name, cfg, seeds, threads=1)
    env = SphericalActuatorEnv(config=cfg)
    policy = baselines.make(name, env)
    for seed, expected in zip(seeds, rust, strict=True):
        assert expected["seed"] == seed
        assert _python_episode(policy, env, seed) == expected["metrics"]  # bit-identical


def test_batched_policy_in_vector_env_matches_rust():
    cfg = make_config("disturbed", horizon=400)
    seeds = [10, 11, 12, 13]
    rust = baselines.evaluate("aflsmc", cfg, seeds, threads=2)
    venv = SphericalVectorEnv(len(seeds), config=cfg, threads=2)
    policy = baselines.make("aflsmc", venv)
    obs, _ = venv.reset(seed=seeds)
    start = np.ones(len(seeds), bool)
    results = [None] * len(seeds)
    while any(r is None for r in results):
        actions, _ = policy.predict(obs, episode_start=start)
        assert actions.shape == (4, 3) and actions.dtype == np.float32
        start = np.zeros(len(seeds), bool)
        obs, _, terminated, truncated, info = venv.step(actions)
        for i in np.flatnonzero(terminated | truncated):
            m = info["episode_metrics"]
            results[i] = {k: m[k][i].item() for k in m if not k.startswith("_")}
    for got, expected in zip(results, rust, strict=True):
        assert got == expected["metrics"]


def test_evaluate_threads_and_trace():
    cfg = make_config("stress", horizon=300)
    a = baselines.evaluate("ctc", cfg, list(range(6)), threads=1)
    b = baselines.evaluate("ctc", cfg, list(range(6)), threads=0)
    assert a == b
    result, trace = baselines.evaluate_trace("ctc", cfg, 2)
    assert result["metrics"] == a[2]["metrics"]
    assert trace["q"].shape == (300, 3) and trace["t"].shape == (300,)
    assert set(trace) == {"t", "q", "q_d", "tau_cmd", "tau"}


def test_episode_start_resets_state():
    env = SphericalActuatorEnv(scenario="disturbed")
    obs, _ = env.reset(seed=0)
    policy = baselines.make("aflsmc", env)
    for _ in range(50):
        obs, *_ = env.step(policy.predict(obs)[0])
    fresh = baselines.make("aflsmc", env)
    stale, _ = policy.predict(obs)
    restarted, _ = policy.predict(obs, episode_start=np.array([True]))
    np.testing.assert_array_equal(restarted, fresh.predict(obs)[0])
    assert not np.array_equal(stale, restarted)


def test_policy_inputs_and_state_passthrough():
    policy = baselines.make("smc", "uncertain")
    obs = np.zeros((5, 26), np.float32)
    actions, state = policy.predict(obs, state="opaque", episode_start=np.ones(5, bool))
    assert actions.shape == (5, 3) and state == "opaque"
    assert policy.torque(obs).shape == (5, 3)
    np.testing.assert_array_equal(policy.act(obs[0]), actions[0])
    with pytest.raises(ValueError, match=r"shape \(26,\) or \(N, 26\)"):
        policy.predict(np.zeros((2, 3, 26)))
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros((2, 25)))
    with pytest.raises(ValueError, match="finite"):
        policy.predict(np.full(26, np.nan))
    with pytest.raises(TypeError, match="observation"):
        policy.predict(np.array(["x"] * 26))
    with pytest.raises(ValueError, match="episode_start"):
        policy.predict(obs, episode_start=np.ones(3, bool))


def test_config_of_accepts_envs_and_names():
    env = gym.make("SphericalActuator-noisy-v0")
    assert baselines.config_of(env).scenario == "noisy"
    assert baselines.config_of("stress").scenario == "stress"
    assert baselines.config_of(SphericalVecEnv(2, scenario="nominal")).scenario == "nominal"
    assert baselines.config_of(None).scenario == "uncertain"
    with pytest.raises(ValueError, match="nominal, uncertain"):
        baselines.config_of("calm")
    with pytest.raises(TypeError):
        baselines.config_of(3)


def test_policy_pickles():
    policy = baselines.make("aflsmc", "disturbed", k=0.4)
    policy.predict(np.zeros((3, 26), np.float32))
    restored = pickle.loads(pickle.dumps(policy))
    assert restored.spec == policy.spec and restored.config == policy.config
    obs = np.zeros((3, 26), np.float32)
    np.testing.assert_array_equal(
        restored.predict(obs)[0], baselines.make("aflsmc", "disturbed", k=0.4).predict(obs)[0]
    )


# ----------------------------------------------------------------------------- residual mode


@pytest.mark.parametrize("controller", ["smc", "aflsmc", "ctc"])
def test_residual_zero_action_is_the_controller(controller: str):
    cfg = make_config("disturbed", horizon=500)
    expected = baselines.evaluate(controller, cfg, [7], threads=1)[0]["metrics"]
    env = SphericalActuatorEnv(
        config=cfg, action_mode="residual", residual_controller=controller, residual_scale=0.2
    )
    env.reset(seed=7)
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        if terminated or truncated:
            break
    assert info["episode_metrics"] == expected
    # the vector and SB3 environments compute the same offsets (autoreset included)
    venv = SphericalVectorEnv(2, config=cfg, action_mode="residual", residual_controller=controller)
    venv.reset(seed=7)
    sb3 = SphericalVecEnv(2, seed=7, config=cfg, action_mode="residual", residual_controller=controller)
    sb3.reset()
    for _ in range(500):
        _, _, te, tr, vinfo = venv.step(np.zeros((2, 3), np.float32))
        _, _, dones, sinfo = sb3.step(np.zeros((2, 3), np.float32))
    assert (te | tr).all() and dones.all()
    assert vinfo["episode_metrics"]["rmse_deg"][0] == expected["rmse_deg"]
    assert sinfo[0]["episode_metrics"] == expected
    second = baselines.evaluate(controller, cfg, [8], threads=1)[0]["metrics"]
    assert vinfo["episode_metrics"]["rmse_deg"][1] == second["rmse_deg"]
    # the next episodes (autoreset, continued generators) start with freshly reset controllers
    for _ in range(500):
        venv.step(np.zeros((2, 3), np.float32))
        sb3.step(np.zeros((2, 3), np.float32))


def test_residual_action_is_scaled_and_validated():
    env = SphericalActuatorEnv(
        scenario="nominal", action_mode="residual", residual_controller="ctc", residual_scale=0.1
    )
    plain = SphericalActuatorEnv(
        scenario="nominal", action_mode="residual", residual_controller="ctc", residual_scale=0.1
    )
    env.reset(seed=1)
    plain.reset(seed=1)
    obs, *_ = env.step(np.array([1.0, -1.0, 0.5], np.float32))
    np.testing.assert_allclose(obs[23:], [0.1, -0.1, 0.05], rtol=1e-6)  # the applied share s·a
    obs0, *_ = plain.step(np.zeros(3, np.float32))
    assert not np.array_equal(obs[:6], obs0[:6])
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        env.step(np.array([2.0, 0.0, 0.0], np.float32))
    copied = copy.deepcopy(env)  # residual mode copies like torque mode (test below)
    zero = np.zeros(3, np.float32)
    np.testing.assert_array_equal(copied.step(zero)[0], env.step(zero)[0])
    restored = pickle.loads(pickle.dumps(env))
    assert restored.action_options == env.action_options
    np.testing.assert_array_equal(restored.reset(seed=1)[0], plain.reset(seed=1)[0])


@pytest.mark.parametrize("controller", ["aflsmc", "pid", "smc_integral"])
def test_residual_env_deep_copies_with_its_controller_state(controller: str):
    # The copy carries the controller's internal state (integrators, adaptive parameters,
    # filters): stepped alike, it continues bit for bit; stepped apart, the two are independent.
    env = gym.make(
        "SphericalActuator-disturbed-v0",
        action_mode="residual",
        residual_controller=controller,
        residual_scale=0.3,
    )
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(150):
        env.step(rng.uniform(-1, 1, 3).astype(np.float32))
    copied = copy.deepcopy(env)
    assert copied.unwrapped.native is not env.unwrapped.native
    for _ in range(300):
        action = rng.uniform(-1, 1, 3).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        c_obs, c_reward, c_terminated, c_truncated, c_info = copied.step(action)
        np.testing.assert_array_equal(obs, c_obs)
        assert (reward, terminated, truncated) == (c_reward, c_terminated, c_truncated)
        assert info["reward_terms"] == c_info["reward_terms"]
    np.testing.assert_array_equal(env.unwrapped.native.state()[0], copied.unwrapped.native.state()[0])
    # Independent: a different action on the copy leaves the original's trajectory alone.
    before = env.unwrapped.native.observation()
    copied.step(np.ones(3, np.float32))
    np.testing.assert_array_equal(env.unwrapped.native.observation(), before)
    assert not np.array_equal(copied.unwrapped.native.observation(), before)


def test_residual_with_custom_spec_and_make():
    spec = baselines.resolve_spec("smc", k=0.1)
    env = SphericalActuatorEnv(action_mode="residual", residual_controller=spec)
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    assert env.native.residual == spec
    venv = gym.make_vec(
        "SphericalActuator-disturbed-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        action_mode="residual",
        residual_controller="aflsmc",
        residual_scale=0.1,
    )
    venv.reset(seed=0)
    venv.step(np.zeros((3, 3), np.float32))
    assert pickle.loads(pickle.dumps(venv.unwrapped)).action_options.residual_scale == 0.1


def test_native_controller_arguments():
    from spherical_gym import _native

    spec, cfg = _native.ControllerSpec.preset("pid"), make_config("nominal")
    with pytest.raises(ValueError, match="`threads` = 5000"):
        _native.ControllerBatch(spec, cfg, 2, threads=5000)
    with pytest.raises(ValueError, match="`n` = 0"):
        _native.ControllerBatch(spec, cfg, 0)
    batch = _native.ControllerBatch(spec, cfg, 2)
    with pytest.raises(ValueError, match=r"`observation` must have shape \(2, 26\)"):
        batch.act(np.zeros((3, 26), np.float32))
    with pytest.raises(ValueError, match="`index` = 2"):
        batch.reset(2)
    with pytest.raises(ValueError, match="`threads` = 5000"):
        _native.evaluate(cfg, spec, [0], threads=5000)
