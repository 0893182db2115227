"""Regression tests of the fourth audit for silent wrong answers: inputs that were accepted and
reinterpreted, and results that could be stale."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from spherical_gym.evaluation.leaderboard import run_leaderboard
from spherical_gym.evaluation.policies import resolve_policy
from spherical_gym.evaluation.suites import get_suite

# A callable policy whose gain lives in a file beside it: its module's source never changes.
_GAIN_POLICY = """
import json
import pathlib

import numpy as np


def act(obs):
    gain = json.loads((pathlib.Path(__file__).parent / "gain.json").read_text())["gain"]
    return np.clip(-gain * obs[:, 0:3], -1.0, 1.0).astype(np.float32)
"""


def _gain_policy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, gain: float) -> None:
    (tmp_path / "gain.json").write_text(json.dumps({"gain": gain}))
    if not (tmp_path / "sg_gain_policy.py").exists():
        (tmp_path / "sg_gain_policy.py").write_text(_GAIN_POLICY)
        monkeypatch.syspath_prepend(str(tmp_path))
        importlib.invalidate_caches()
        monkeypatch.delitem(sys.modules, "sg_gain_policy", raising=False)


def _episodes(doc: dict, label: str) -> list[dict]:
    (run,) = [r for r in doc["runs"] if doc["policies"][r["policy"]]["label"] == label]
    return run["episodes"]


def test_a_callable_policy_is_evaluated_again_not_served_a_stale_cached_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    suite = get_suite("smoke-v4")
    out = tmp_path / "board"
    _gain_policy(tmp_path, monkeypatch, 0.5)
    before = resolve_policy("sg_gain_policy:act")
    first_doc, _, first = run_leaderboard(
        [before, resolve_policy("pid")], [suite], out, progress=False, figures=False
    )
    assert len(first) == 2
    # New weights, same module source (hence the same policy id).
    _gain_policy(tmp_path, monkeypatch, 0.0)
    policy = resolve_policy("sg_gain_policy:act")
    assert policy.id == before.id
    doc, _, evaluated = run_leaderboard(
        [policy, resolve_policy("pid")], [suite], out, progress=False, figures=False
    )
    assert evaluated == [(policy.id, suite.name)], "the callable is evaluated again, pid is cached"
    fresh_doc, _, _ = run_leaderboard([policy], [suite], tmp_path / "fresh", progress=False, figures=False)
    assert _episodes(doc, "act") == _episodes(fresh_doc, "act")
    assert _episodes(doc, "act") != _episodes(first_doc, "act")
    on_disk = json.loads((out / "results.json").read_text())
    assert _episodes(on_disk, "act") == _episodes(fresh_doc, "act")
    assert _episodes(on_disk, "pid") == _episodes(first_doc, "pid")


# Seeds: a float or bool was truncated by int(), a seed >= 2**64 aliased a smaller one.


def test_a_seed_of_2_to_the_64_is_refused_not_aliased_to_seed_0():
    import gymnasium as gym

    import spherical_gym  # noqa: F401

    env = gym.make("SphericalActuator-v0").unwrapped
    for seed in (2**64, 2**64 + 5):
        with pytest.raises(
            ValueError, match=r"^invalid `seed` = \d+: allowed an integer in \[0, 2\*\*64 - 1\]$"
        ):
            env.reset(seed=seed)
    top, _ = env.reset(seed=2**64 - 1)
    zero, _ = env.reset(seed=0)
    assert not np.array_equal(top, zero)


def test_sb3_seed_refuses_floats_bools_and_overflow_instead_of_truncating():
    from spherical_gym.sb3 import SphericalVecEnv

    venv = SphericalVecEnv(num_envs=2)
    with pytest.raises(TypeError, match=r"^`seed` must be an int, got float$"):
        venv.seed(2.7)
    with pytest.raises(TypeError, match=r"^`seed` must be an int, got bool$"):
        venv.seed(True)
    # The base seed of num_envs environments: one range for negative and too large alike.
    with pytest.raises(
        ValueError,
        match=r"^invalid `seed` = -3: allowed an integer in \[0, 2\*\*64 - num_envs\] \(environment i gets "
        r"seed \+ i; num_envs = 2\)$",
    ):
        venv.seed(-3)
    with pytest.raises(ValueError, match=r"allowed an integer in \[0, 2\*\*64 - num_envs\]"):
        venv.seed(2**64 - 1)
    assert venv.seed(np.int64(7)) == [7, 8]
    assert venv.seed(2**64 - 2) == [2**64 - 2, 2**64 - 1]


def test_baselines_evaluate_refuses_non_integer_seeds_and_names_threads():
    from spherical_gym import baselines

    with pytest.raises(TypeError, match=r"^`seeds\[1\]` must be an int, got float \(1\.7\)$"):
        baselines.evaluate("smc", "uncertain", [1, 1.7], threads=1)
    with pytest.raises(TypeError, match=r"^`seeds\[0\]` must be an int, got bool \(True\)$"):
        baselines.evaluate("smc", "uncertain", [True], threads=1)
    with pytest.raises(
        ValueError, match=r"^invalid `seeds\[0\]` = -1: allowed an integer in \[0, 2\*\*64 - 1\]$"
    ):
        baselines.evaluate("smc", "uncertain", [-1], threads=1)
    with pytest.raises(
        ValueError, match=r"^invalid `seeds\[0\]` = \d+: allowed an integer in \[0, 2\*\*64 - 1\]$"
    ):
        baselines.evaluate("smc", "uncertain", [2**64], threads=1)
    with pytest.raises(ValueError, match=r"^invalid `threads` = -1: allowed an integer in \[0, 1024\]"):
        baselines.evaluate("smc", "uncertain", [1], threads=-1)
    with pytest.raises(TypeError, match=r"^`threads` must be an int, got float \(2\.5\)$"):
        baselines.evaluate("smc", "uncertain", [1], threads=2.5)
    with pytest.raises(ValueError, match=r"^invalid `seed` = -1: allowed an integer in \[0, 2\*\*64 - 1\]$"):
        baselines.evaluate_trace("smc", "uncertain", -1)
    with pytest.raises(TypeError, match=r"^`seed` must be an int, got float \(3\.0\)$"):
        baselines.evaluate_trace("smc", "uncertain", 3.0)
    (one,) = baselines.evaluate("smc", "uncertain", [np.int64(3)], threads=1)
    assert one["seed"] == 3


def test_controller_policy_episode_start_of_another_shape_is_refused_not_flattened():
    from spherical_gym import baselines

    policy = baselines.make("smc", "uncertain")
    obs = np.zeros((6, 26), np.float32)
    with pytest.raises(
        ValueError, match=r"^`episode_start` must have shape \(6,\) or be one flag, got \(2, 3\)$"
    ):
        policy.predict(obs, episode_start=np.ones((2, 3), bool))
    with pytest.raises(ValueError, match=r"got \(6, 1\)$"):
        policy.predict(obs, episode_start=np.ones((6, 1), bool))
    assert policy.predict(obs, episode_start=np.ones(6, bool))[0].shape == (6, 3)
    assert policy.predict(obs, episode_start=True)[0].shape == (6, 3)
