"""The evaluation protocol: suites, aggregation, the CLI end to end, caching, errors, atomicity."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from spherical_gym._native import PHYSICS_VERSION
from spherical_gym.cli import main
from spherical_gym.evaluation import io as eval_io
from spherical_gym.evaluation.leaderboard import load_results, resolve_suites, run_leaderboard
from spherical_gym.evaluation.policies import BuiltinPolicy, CallablePolicy, resolve_policy
from spherical_gym.evaluation.report import aggregate, t_quantile_975
from spherical_gym.evaluation.runner import evaluate_policy
from spherical_gym.evaluation.suites import SUITES, SUPERSEDED_SUITES, VALIDATION_SUITES, get_suite

# Released suite definitions must never change: a change is a new version.
RELEASED_DIGESTS = {
    "nominal-v4": "cae8ce25fa4540b7",
    "uncertain-v4": "c3024271a3473e81",
    "disturbed-v4": "75bc469d00d41209",
    "noisy-v4": "e6c3fc29041e2517",
    "stress-v4": "2c2a2b4634f421ed",
}
# The superseded physics-1, physics-2 and physics-3 suites keep the digests they were released with
# (old results files).
SUPERSEDED_DIGESTS = {
    "nominal-v3": "7f0a82fd1326bd54",
    "uncertain-v3": "0c9f98fde95032fc",
    "disturbed-v3": "b1a9b4efc60490fd",
    "noisy-v3": "f70ab87cd1b892b7",
    "stress-v3": "5678b3cfe2ae67f6",
    "nominal-v2": "a7733f479aa27ce7",
    "uncertain-v2": "bc11afe6d17e001c",
    "disturbed-v2": "df6171932e0ee13c",
    "noisy-v2": "7c5ca8b95a8e8700",
    "stress-v2": "9515608a1e7175c8",
    "nominal-v1": "ff7235a6e722af3c",
    "uncertain-v1": "2297b4b57f7662c3",
    "disturbed-v1": "4009a6e3a8a85576",
    "noisy-v1": "e0e833ddd9963ccf",
    "stress-v1": "8ae9f0436e1446aa",
}


def test_suites_are_frozen_and_large_enough():
    assert set(SUITES) == set(RELEASED_DIGESTS)
    for name, suite in SUITES.items():
        assert len(suite.episodes) >= 32
        assert suite.horizon_steps == 5000 and suite.dt_s == 1e-3
        assert suite.physics_version == PHYSICS_VERSION == 4
        assert len({e.seed for e in suite.episodes}) == len(suite.episodes)
        assert suite.digest == RELEASED_DIGESTS[name], f"{name} changed: release a new version instead"


def test_superseded_suites_keep_their_digests_and_refuse_evaluation(tmp_path: Path):
    for name, digest in SUPERSEDED_DIGESTS.items():
        suite = get_suite(name)
        version = int(name[-1])
        assert suite.digest == digest and suite.physics_version == version
        assert suite.superseded_by == name.replace(f"-v{version}", "-v4")
        # Same episodes as the replacement, different digest: the physics version is covered.
        replacement = get_suite(suite.superseded_by)
        assert suite.episodes == replacement.episodes and suite.digest != replacement.digest
        with pytest.raises(ValueError, match=rf"physics v{version}.*use {suite.superseded_by}"):
            resolve_suites(name)
        with pytest.raises(ValueError, match=f"physics v{version}"):
            evaluate_policy(resolve_policy("pid"), suite)
    assert set(SUPERSEDED_SUITES) >= set(SUPERSEDED_DIGESTS)
    assert _run_cli("evaluate", "--suite", "stress-v1", "--policy", "pid", "--out", str(tmp_path)) == 2


def test_validation_seeds_are_disjoint_from_leaderboard_seeds():
    board = {e.seed for s in SUITES.values() for e in s.episodes}
    validation = {e.seed for s in VALIDATION_SUITES.values() for e in s.episodes}
    assert validation and not board & validation


def test_unknown_suite_lists_known_ones():
    with pytest.raises(ValueError, match="nominal-v4"):
        get_suite("nominal-v9")


def test_t_quantile_matches_tables():
    for dof, exact in [(5, 2.5706), (10, 2.2281), (31, 2.0395), (100, 1.9840), (10_000, 1.9602)]:
        assert abs(t_quantile_975(dof) - exact) < 2e-3


def test_aggregate_and_score_by_hand():
    eps = [
        {
            "rmse_deg": 0.1,
            "max_err_deg": 1,
            "iae": 0,
            "chattering": 100,
            "hf_power": 0,
            "energy_j": 1,
            "saturation": 0,
            "failed": False,
        },
        {
            "rmse_deg": 0.3,
            "max_err_deg": 3,
            "iae": 0,
            "chattering": 300,
            "hf_power": 0,
            "energy_j": 3,
            "saturation": 0.5,
            "failed": True,
        },
    ]
    row = aggregate("p", "s", eps)
    assert row.rmse_deg == pytest.approx(0.2)
    assert row.failure_rate == 0.5
    assert row.score == pytest.approx(0.2 / 0.1 + 200 / 100 + 2 / 1 + 100 * 0.5)
    assert row.rmse_ci95 == pytest.approx(12.7062 * np.std([0.1, 0.3], ddof=1) / np.sqrt(2), rel=1e-4)


def _run_cli(*args: str) -> int:
    return main(list(args))


def test_cli_end_to_end_on_smoke_suite(tmp_path: Path, capsys):
    out = tmp_path / "board"
    assert (
        _run_cli(
            "leaderboard", "--suite", "smoke-v4", "--policy", "smc", "--policy", "pid", "--out", str(out)
        )
        == 0
    )
    table = (out / "leaderboard.md").read_text()
    assert "| smoke-v4 | 1 |" in table and "smc" in table and "pid" in table
    doc = json.loads((out / "results.json").read_text())
    assert doc["schema"] == "spherical-gym/results" and doc["schema_version"] == 1
    assert {"package_version", "git_commit", "created_utc", "suites", "policies", "runs"} <= set(doc)
    assert doc["suites"]["smoke-v4"]["digest"] == get_suite("smoke-v4").digest
    for run in doc["runs"]:
        assert len(run["episodes"]) == 2
        for ep in run["episodes"]:
            assert {"scenario", "trajectory", "seed", "rmse_deg", "chattering", "energy_j", "failed"} <= set(
                ep
            )
    csv_lines = (out / "results.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 1 + 2 * 2
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "metrics.png" in figures and "rmse_distribution.png" in figures
    assert (
        "tracking_smc.png" in figures and "tracking_pid.png" in figures and "torque_smoke-v4.png" in figures
    )
    assert _run_cli("plot", "--out", str(out)) == 0
    assert "metrics.png" in capsys.readouterr().out
    assert _run_cli("suites") == 0
    listed = capsys.readouterr().out
    assert "disturbed-v4" in listed and not any(f"disturbed-v{v}" in listed for v in (1, 2, 3))
    assert _run_cli("suites", "--all") == 0
    listed = capsys.readouterr().out
    assert "physics v1, digest 4009a6e3a8a85576, superseded by disturbed-v4" in listed


def test_same_command_gives_same_results(tmp_path: Path):
    docs = []
    for name in ("a", "b"):
        main(
            [
                "evaluate",
                "--suite",
                "smoke-v4",
                "--policy",
                "aflsmc",
                "--out",
                str(tmp_path / name),
                "--quiet",
                "--no-figures",
            ]
        )
        doc = json.loads((tmp_path / name / "results.json").read_text())
        doc.pop("created_utc")
        docs.append(doc)
    assert docs[0] == docs[1]


def test_adding_a_policy_reuses_cached_runs(tmp_path: Path):
    suite = get_suite("smoke-v4")
    _, _, first = run_leaderboard([resolve_policy("smc")], [suite], tmp_path, progress=False, figures=False)
    assert first == [("builtin:smc", "smoke-v4")]
    _doc, rows, second = run_leaderboard(
        [resolve_policy("smc"), resolve_policy("ctc")], [suite], tmp_path, progress=False, figures=False
    )
    assert second == [("builtin:ctc", "smoke-v4")]
    assert {r.policy for r in rows} == {"smc", "ctc"}
    _, _, third = run_leaderboard(
        [resolve_policy('smc@{"k": [0.5, 0.5, 0.5]}')], [suite], tmp_path, progress=False, figures=False
    )
    assert len(third) == 1, "different gains are a different policy"


def test_rust_and_batched_paths_agree(tmp_path: Path):
    from spherical_gym import baselines

    suite = get_suite("smoke-v4")
    rust = evaluate_policy(BuiltinPolicy("aflsmc"), suite)
    wrapped = CallablePolicy.__new__(CallablePolicy)
    config_policy = baselines.make("aflsmc", "uncertain")
    wrapped.obj, wrapped._state, wrapped.env_options = config_policy, None, {}
    wrapped.id, wrapped.label = "callable:test", "aflsmc-python"
    batched = evaluate_policy(wrapped, suite)
    for a, b in zip(rust, batched, strict=False):
        for key in ("rmse_deg", "max_err_deg", "chattering", "energy_j", "saturation", "failed", "steps"):
            assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-12), key


@pytest.mark.parametrize(
    "policy, message",
    [
        ("not_a_controller", "unknown policy"),
        ("missing/model.zip", "does not exist"),
        ("smc@{bad json", "not valid JSON"),
        ("no_such_module_xyz:fn", "cannot import"),
    ],
)
def test_cli_errors_are_clear(tmp_path: Path, capsys, policy: str, message: str):
    assert (
        _run_cli("evaluate", "--suite", "smoke-v4", "--policy", policy, "--out", str(tmp_path), "--quiet")
        == 2
    )
    assert message in capsys.readouterr().err


def test_corrupt_model_and_unknown_suite(tmp_path: Path, capsys):
    bad = tmp_path / "model.zip"
    bad.write_bytes(b"this is not a zip archive")
    argv = ("evaluate", "--suite", "smoke-v4", "--policy", str(bad), "--out", str(tmp_path), "--trust-pickle")
    assert _run_cli(*argv) == 2
    assert "not a readable stable-baselines3 model" in capsys.readouterr().err
    assert _run_cli("leaderboard", "--suite", "bogus-v1", "--out", str(tmp_path)) == 2
    assert "unknown suite" in capsys.readouterr().err


def test_interrupted_write_keeps_previous_results(tmp_path: Path, monkeypatch):
    suite = get_suite("smoke-v4")
    run_leaderboard([resolve_policy("smc")], [suite], tmp_path, progress=False, figures=False)
    before = (tmp_path / "results.json").read_bytes()

    def explode(fh):
        fh.write('{"half": ')
        raise KeyboardInterrupt("interrupted midway")

    real = eval_io.atomic_write

    def failing_atomic_write(path, write, mode="w"):
        if Path(path).name == "results.json":
            return real(path, explode, mode)
        return real(path, write, mode)

    monkeypatch.setattr(eval_io, "atomic_write", failing_atomic_write)
    with pytest.raises(KeyboardInterrupt):
        eval_io.atomic_write_json(tmp_path / "results.json", {"new": True})
    assert (tmp_path / "results.json").read_bytes() == before
    assert not list(tmp_path.glob(".results.json.*")), "temporary file is cleaned up"
    assert load_results(tmp_path)["runs"]


def test_sb3_model_file_is_evaluated_with_vecnormalize(tmp_path: Path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from spherical_gym.sb3 import SphericalVecEnv

    venv = VecNormalize(SphericalVecEnv(num_envs=2, scenario="uncertain", seed=0))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(32)
    model.save(tmp_path / "ppo_tiny.zip")
    venv.save(str(tmp_path / "ppo_tiny_vecnormalize.pkl"))
    policy = resolve_policy(str(tmp_path / "ppo_tiny.zip"), trust_pickle=True)
    assert policy.describe()["algorithm"] == "ppo" and policy.describe()["vecnormalize"]
    out = tmp_path / "board"
    assert (
        main(
            [
                "evaluate",
                "--suite",
                "smoke-v4",
                "--policy",
                str(tmp_path / "ppo_tiny.zip"),
                "--out",
                str(out),
                "--quiet",
                "--no-figures",
                "--trust-pickle",
            ]
        )
        == 0
    )
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["runs"][0]["episodes"]) == 2
