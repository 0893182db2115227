"""The vector env's step and reset infos, built natively in one call (``BatchEnv.step_with_info``,
``BatchEnv.true_params_info``), equal what the per-environment path gives: Gymnasium's
``_add_info`` over ``parse_true_params``, ``was_reset()`` and ``final_metrics()`` (every key, key
order, dtype, shape, mask and value, bit for bit)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from conftest import same_info
from spherical_gym import _native
from spherical_gym._common import parse_true_params
from spherical_gym._native import REWARD_TERM_NAMES, TERMINATION_NAMES
from spherical_gym.vector import SphericalVectorEnv, metrics_arrays

N = 24


def _masked(values: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """A dict of per-env arrays with Gymnasium's ``_key`` masks, a copy of ``mask`` each."""
    out: dict[str, np.ndarray] = {}
    for key, value in values.items():
        out[key] = value
        out[f"_{key}"] = mask.copy()
    return out


def _true_params_reference(env: SphericalVectorEnv, mask: np.ndarray) -> dict[str, Any]:
    """Gymnasium's ``_add_info`` over ``parse_true_params`` of each masked environment."""
    out: dict[str, Any] = {}
    for i in np.flatnonzero(mask):
        out = env._add_info(
            out, {"true_params": parse_true_params(env.native.true_params_json(int(i)))}, int(i)
        )
    return out


def _reference_step(env: SphericalVectorEnv, actions: np.ndarray) -> tuple[Any, ...]:
    """The step through the per-environment native calls (the implementation before
    ``step_with_info``): ``BatchEnv.step``, ``was_reset()``, ``final_metrics()``,
    ``final_observations()`` and ``_add_info`` over ``parse_true_params``."""
    batch = env.native
    obs, rewards, terminated, truncated, terms, codes = batch.step(actions)
    ended = terminated | truncated

    def step_info(stepped: np.ndarray, term: np.ndarray, end: np.ndarray) -> dict[str, Any]:
        info: dict[str, Any] = {
            "reward_terms": _masked({name: terms[:, k] for k, name in enumerate(REWARD_TERM_NAMES)}, stepped),
            "_reward_terms": stepped.copy(),
        }
        if term.any():
            reasons = np.full(env.num_envs, None, dtype=object)
            for i in np.flatnonzero(term):
                reasons[i] = TERMINATION_NAMES[int(codes[i])]
            info["termination"], info["_termination"] = reasons, term.copy()
        if end.any():
            mask, rows = batch.final_metrics()
            info["episode_metrics"], info["_episode_metrics"] = _masked(metrics_arrays(rows), mask), mask
        return info

    if env.autoreset_mode == AutoresetMode.SAME_STEP:
        zeros = np.zeros_like(ended)
        info = step_info(~ended, zeros, zeros)
        if ended.any():
            final = step_info(ended, terminated, ended)
            mask, final_obs = batch.final_observations()
            objs = np.full(env.num_envs, None, dtype=object)
            for i in np.flatnonzero(mask):
                objs[i] = final_obs[i].copy()
            info.update(
                {"final_obs": objs, "_final_obs": mask, "final_info": final, "_final_info": ended.copy()}
            )
            info.update(_true_params_reference(env, ended))
    else:
        was_reset = (
            batch.was_reset() if env.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros_like(ended)
        )
        info = step_info(~was_reset, terminated, ended)
        info.update(_true_params_reference(env, was_reset))
    return obs, rewards, terminated, truncated, info


@pytest.mark.parametrize("scenario", _native.SCENARIO_PRESETS)
@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_step_infos_equal_the_per_environment_path(scenario: str, mode: str) -> None:
    # Short episodes and large random actions: every step has ended, reset, terminated rows.
    kwargs: dict[str, Any] = {"num_envs": N, "scenario": scenario, "horizon": 9, "autoreset_mode": mode}
    fast, ref = SphericalVectorEnv(**kwargs), SphericalVectorEnv(**kwargs)
    same_info(fast.reset(seed=3), (ref.reset(seed=3)[0], _true_params_reference(ref, np.ones(N, bool))))
    rng = np.random.default_rng(0)
    seen = {"terminated": 0, "truncated": 0, "metrics": 0, "reset": 0}
    for k in range(40):
        actions = rng.uniform(-1.0, 1.0, (N, 3)).astype(np.float32) * (1.0 if k % 3 else 0.05)
        if mode == "disabled":
            done = fast.native.done()
            if done.any():
                same_info(fast.reset(options={"reset_mask": done}), ref.reset(options={"reset_mask": done}))
        got, want = fast.step(actions), _reference_step(ref, actions)
        same_info(got, want)
        seen["terminated"] += int(got[2].sum())
        seen["truncated"] += int(got[3].sum())
        seen["metrics"] += "episode_metrics" in got[4] or "episode_metrics" in got[4].get("final_info", {})
        seen["reset"] += "true_params" in got[4]
    assert seen["truncated"] > 0 and seen["metrics"] > 0
    assert (seen["reset"] > 0) == (mode != "disabled")
    fast.close()
    ref.close()


def _masks(info: dict[str, Any]) -> list[np.ndarray]:
    """Every ``_key`` mask of ``info``, nested dicts included."""
    out: list[np.ndarray] = []
    for key, value in info.items():
        if isinstance(value, dict):
            out += _masks(value)
        elif key.startswith("_"):
            out.append(value)
    return out


@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_every_mask_of_a_step_info_is_an_array_of_its_own(mode: str) -> None:
    # _add_info allocates a mask per key: writing into one mask (or into terminated) must change
    # no other, whichever of them the native step fills and whichever vector.py copies.
    # Saturated actions on the stress scenario terminate episodes (as in the test below).
    env = SphericalVectorEnv(num_envs=N, scenario="stress", horizon=400, autoreset_mode=mode)
    env.reset(seed=1)
    checked = 0
    for _ in range(400):
        if mode == "disabled" and env.native.done().any():
            env.reset(options={"reset_mask": env.native.done()})
        _, _, terminated, truncated, info = env.step(np.ones((N, 3), np.float32))
        masks = _masks(info)
        assert len(masks) >= 1 + len(REWARD_TERM_NAMES)
        for k, mask in enumerate(masks):
            assert mask.dtype == np.bool_ and mask.shape == (N,)
            assert not np.shares_memory(mask, terminated) and not np.shares_memory(mask, truncated)
            assert not any(np.shares_memory(mask, other) for other in masks[k + 1 :])
        checked += "_termination" in info or "_termination" in info.get("final_info", {})
    assert checked > 0
    env.close()


def test_step_infos_cover_terminations() -> None:
    # The stress scenario with saturated actions terminates some environments before the horizon,
    # so the termination reasons are compared too.
    kwargs: dict[str, Any] = {"num_envs": N, "scenario": "stress", "horizon": 400}
    fast, ref = SphericalVectorEnv(**kwargs), SphericalVectorEnv(**kwargs)
    fast.reset(seed=1)
    ref.reset(seed=1)
    actions = np.ones((N, 3), np.float32)
    terminated = 0
    for _ in range(400):
        got, want = fast.step(actions), _reference_step(ref, actions)
        same_info(got, want)
        terminated += int(got[2].sum())
    assert terminated > 0


@pytest.mark.parametrize("scenario", _native.SCENARIO_PRESETS)
def test_true_params_info_is_what_add_info_builds(scenario: str) -> None:
    env = SphericalVectorEnv(num_envs=N, scenario=scenario)
    env.reset(seed=11)
    rng = np.random.default_rng(1)
    for p in (0.0, 0.1, 0.5, 1.0):
        mask = rng.random(N) < p
        reference = _true_params_reference(env, mask)
        same_info(env.native.true_params_info(mask), reference)
        same_info(env._reset_info(mask), reference)
        same_info(env._reset_info_json(mask), reference)
        # A strided (non-contiguous) mask reads the same.
        strided = np.repeat(mask, 2)[::2]
        same_info(env.native.true_params_info(strided), reference)
    # Every key has its own mask array (as _add_info allocates), not one shared object.
    info = env.native.true_params_info(np.ones(N, bool))
    assert info["_true_params"] is not info["true_params"]["_plant"]


def test_true_params_info_rejects_a_mask_of_the_wrong_length() -> None:
    env = SphericalVectorEnv(num_envs=4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"mask.*\(4,\)"):
        env.native.true_params_info(np.ones(5, bool))
    with pytest.raises(TypeError):
        env.native.true_params_info(np.ones(4, np.float64))


def test_step_with_info_refuses_bad_actions_and_steps_nothing() -> None:
    env = SphericalVectorEnv(num_envs=4)
    env.reset(seed=0)
    before = env.native.step_indices().copy()
    with pytest.raises(ValueError, match="actions"):
        env.native.step_with_info(np.full((4, 3), 2.0, np.float32))
    with pytest.raises(ValueError, match="actions"):
        env.native.step_with_info(np.zeros((3, 3), np.float32))
    assert env.native.step_indices().tolist() == before.tolist()
    out = env.native.step_with_info(np.zeros((4, 3), np.float32))
    assert len(out) == 11 and out[6].dtype == np.bool_ and out[7] is None and out[8] == {} and out[9] is None
    assert len(out[10]) == 1 + len(REWARD_TERM_NAMES)
    assert all(m.dtype == np.bool_ and m.shape == (4,) and m.all() for m in out[10])


def test_next_step_was_reset_after_reset_one_reset_and_plain_steps() -> None:
    # step_with_info looks for the environments next-step autoreset resets among those that ended
    # in the last step; reset_one, reset, a plain BatchEnv.step and a refused step in between must
    # not make it miss or invent one (the reference reads every slot's was_reset()).
    kwargs: dict[str, Any] = {"num_envs": N, "horizon": 5}
    fast, ref = SphericalVectorEnv(**kwargs), SphericalVectorEnv(**kwargs)
    fast.reset(seed=5)
    ref.reset(seed=5)
    rng = np.random.default_rng(2)
    for k in range(60):
        actions = rng.uniform(-0.5, 0.5, (N, 3)).astype(np.float32)
        if k % 7 == 3:
            for env in (fast, ref):
                env.native.reset_one(int(k % N))
                env.native.reset_one(int((k + 1) % N), seed=k)
        if k % 11 == 5:
            for env in (fast, ref):
                env.native.step(actions)
        if k % 13 == 6:
            for env in (fast, ref):
                with pytest.raises(ValueError, match="actions"):
                    env.native.step_with_info(actions * 4.0)
        if k == 30:
            fast.reset()
            ref.reset()
        got, want = fast.step(actions), _reference_step(ref, actions)
        same_info(got, want)
        assert got[4]["_reward_terms"].tolist() == (~ref.native.was_reset()).tolist()
