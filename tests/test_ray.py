"""Ray: the distributed leaderboard, training sweeps on Ray Tune, RLlib's new API stack.

One local cluster (``ray.init(num_cpus=2)``) serves the whole module. Skipped where the ``ray``
extra is absent; ``make test-gym12`` (run by ``make test`` and CI) installs it.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from spherical_gym.cli import main  # noqa: E402
from spherical_gym.distributed import CRASH_ONCE_ENV  # noqa: E402
from spherical_gym.evaluation.policies import Policy, SafetensorsPolicy, resolve_policy  # noqa: E402
from spherical_gym.evaluation.runner import evaluate_policy  # noqa: E402
from spherical_gym.evaluation.suites import get_suite  # noqa: E402

MODELS = Path(__file__).resolve().parents[1] / "training" / "models"


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory):
    """A local two-CPU cluster whose workers see the crash hook's marker path (unarmed)."""
    marker = tmp_path_factory.mktemp("crash") / "crash-once"
    mp = pytest.MonkeyPatch()
    mp.setenv(CRASH_ONCE_ENV, str(marker))  # workers inherit the environment of ray.init
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning")
    yield marker
    ray.shutdown()
    mp.undo()


@pytest.fixture(scope="module")
def policy_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Copies of shipped policy files, in a directory of their own (they reach workers as bytes)."""
    root = tmp_path_factory.mktemp("policies")
    for name in ("ppo.safetensors", "ppo.zip", "ppo.json", "ppo_vecnormalize.pkl"):
        shutil.copy(MODELS / name, root / name)
    return {"safetensors": root / "ppo.safetensors", "zip": root / "ppo.zip"}


def _leaderboard(out: Path, policies: list[str], *extra: str) -> int:
    argv = ["leaderboard", "--suite", "smoke-v4", "--out", str(out), "--quiet", "--trust-pickle"]
    for p in policies:
        argv += ["--policy", p]
    return main([*argv, *extra])


def _doc(out: Path) -> dict:
    doc = json.loads((out / "results.json").read_text())
    doc.pop("created_utc")  # the only field that differs between two runs
    return doc


def _traces(out: Path) -> dict[str, np.ndarray]:
    with np.load(out / "traces.npz") as data:
        return {k: data[k] for k in data.files}


def test_ray_leaderboard_is_bit_identical_to_the_local_run(cluster, policy_files, tmp_path: Path):
    # A reference controller (Rust closed loop), a policy file (Rust closed loop) and a
    # stable-baselines3 zip (native batch, Python inference): each path's rows, traces, tables.
    policies = [
        "smc",
        "aflsmc",
        str(policy_files["safetensors"]),
        str(policy_files["zip"]),
    ]
    assert _leaderboard(tmp_path / "local", policies) == 0
    assert _leaderboard(tmp_path / "ray", policies, "--ray") == 0
    local, distributed = _doc(tmp_path / "local"), _doc(tmp_path / "ray")
    assert distributed == local  # rows compared exactly: floats as JSON writes them
    assert len(local["runs"]) == 4 and all(len(r["episodes"]) == 2 for r in local["runs"])
    a, b = _traces(tmp_path / "local"), _traces(tmp_path / "ray")
    assert a.keys() == b.keys() and len(a) == 16
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    for name in ("results.csv", "leaderboard.md"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()


def test_ray_leaderboard_caches_like_the_local_run(cluster, tmp_path: Path, capsys):
    out = tmp_path / "out"
    assert _leaderboard(out, ["smc"], "--ray", "--no-figures") == 0
    first = _doc(out)
    main(
        [
            "leaderboard",
            "--suite",
            "smoke-v4",
            "--out",
            str(out),
            "--policy",
            "smc",
            "--policy",
            "pid",
            "--ray",
            "--no-figures",
        ]
    )
    assert "(1 runs evaluated, 1 cached)" in capsys.readouterr().out
    doc = _doc(out)
    assert doc["runs"][0] == first["runs"][0]
    assert [r["policy"] for r in doc["runs"]] == ["builtin:smc", "builtin:pid"]
    # The row Ray computed for pid is the one the local evaluation computes.
    suite = get_suite("smoke-v4")
    assert doc["runs"][1]["episodes"] == json.loads(json.dumps(evaluate_policy(resolve_policy("pid"), suite)))


def test_a_killed_worker_is_retried_without_lost_or_duplicated_rows(cluster, policy_files, tmp_path: Path):
    policies = ["smc", str(policy_files["safetensors"])]
    assert _leaderboard(tmp_path / "local", policies, "--no-figures") == 0
    cluster.write_text("armed")  # the first unit to start kills its worker process
    try:
        assert _leaderboard(tmp_path / "ray", policies, "--ray", "--no-figures") == 0
        assert not cluster.exists() and Path(f"{cluster}.fired").exists(), "no worker was killed"
    finally:
        cluster.unlink(missing_ok=True)
        Path(f"{cluster}.fired").unlink(missing_ok=True)
    doc = _doc(tmp_path / "ray")
    assert doc == _doc(tmp_path / "local")
    for run in doc["runs"]:
        seeds = [(e["scenario"], e["trajectory"], e["seed"]) for e in run["episodes"]]
        assert len(seeds) == len(set(seeds)) == len(get_suite("smoke-v4").episodes)


def test_a_failing_unit_is_an_error_not_a_retry(cluster, tmp_path: Path, capsys):
    # A policy object whose unit raises on the worker: the command fails with one line, naming it.
    from spherical_gym.distributed import RayEvaluator
    from spherical_gym.evaluation.leaderboard import run_leaderboard

    class Broken(Policy):
        id, label, env_options = "test:broken", "broken", {}

        def describe(self):
            return {"kind": "test"}

        def act(self, obs, episode_start):
            raise RuntimeError("the policy is broken")

    with pytest.raises(
        ValueError, match=r"unit \('test:broken', 'smoke-v4'.*RuntimeError: the policy is broken"
    ):
        run_leaderboard(
            [Broken()],
            [get_suite("smoke-v4")],
            tmp_path / "out",
            progress=False,
            figures=False,
            evaluate=RayEvaluator(),
        )


# Sweeps


def test_sweep_trains_two_trials_and_exports_their_best_models(cluster, tmp_path: Path, capsys):
    out = tmp_path / "sweep"
    status = main(
        [
            "sweep",
            "ppo",
            "--ray",
            "--seeds",
            "1,2",
            "--timesteps",
            "1024",
            "--set",
            "eval_every=512",
            "--set",
            "num_envs=4",
            "--set",
            "checkpoint_every=1000000",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    captured = capsys.readouterr()
    assert status == 0, captured.err
    # --quiet: none of Tune's terminal output (its configuration box, its progress tables).
    assert "Configuration for experiment" not in captured.out + captured.err
    assert "Trial status" not in captured.out + captured.err
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert sorted(int(r["seed"]) for r in rows) == [1, 2]
    assert all(r["status"] == "ok" for r in rows)
    scores = [float(r["validation_score"]) for r in rows]
    assert scores == sorted(scores) and all(math.isfinite(s) for s in scores)
    assert all(int(r["validations"]) >= 2 for r in rows)  # reported at least at 512 and at the end
    assert "validation-disturbed-v4" in (out / "sweep.md").read_text()
    for row in rows:
        policy = SafetensorsPolicy(out / row["policy"])  # a valid policy file, rankable as is
        sidecar = json.loads((out / row["policy"]).with_suffix(".json").read_text())
        assert sidecar["validation_suite"] == "validation-disturbed-v4"
        assert sidecar["validation_score"] == pytest.approx(float(row["validation_score"]), rel=1e-5)
        assert sidecar["timesteps"] == int(row["timesteps_at_best"])
        assert len(evaluate_policy(policy, get_suite("smoke-v4"))) == 2


def test_a_failed_trial_is_a_row_and_an_error(cluster, tmp_path: Path, capsys):
    # A hyperparameter the algorithm does not take: the trial fails inside stable-baselines3.
    out = tmp_path / "sweep"
    argv = ["sweep", "ppo", "--ray", "--seeds", "1", "--timesteps", "64", "--set", "not_a_ppo_argument=1"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "1 of 1 trials failed" in err and "not_a_ppo_argument" in err
    (row,) = list(csv.DictReader((out / "sweep.csv").open()))
    assert row["status"] != "ok" and row["policy"] == "" and row["validation_score"] == "nan"


# RLlib


@pytest.mark.parametrize("env", ["spherical_gym:SphericalActuator-v0", "spherical_gym"])
def test_rllib_ppo_iteration_on_the_native_vector_env(cluster, env: str):
    from ray.rllib.algorithms.ppo import PPOConfig

    import spherical_gym.rllib

    spherical_gym.rllib.register()  # only the name "spherical_gym" needs it
    config = (
        PPOConfig()
        .environment(env, env_config={"scenario": "disturbed", "horizon": 50})
        .env_runners(
            num_env_runners=1,
            num_envs_per_env_runner=4,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=50,
        )
        .training(train_batch_size_per_learner=200, minibatch_size=100, num_epochs=1)
        .rl_module(model_config={"fcnet_hiddens": [16]})
    )
    algo = config.build_algo()
    try:
        result = algo.train()
        envs = algo.env_runner_group.foreach_env_runner(
            lambda runner: (type(runner.env.unwrapped).__name__, runner.env.unwrapped.num_envs),
            local_env_runner=False,
        )
    finally:
        algo.stop()
    assert envs == [("SphericalVectorEnv", 4)]  # one native batch in the remote EnvRunner
    assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 200
    # 50-step episodes in 200 steps: episodes ended and were reset (next-step autoreset).
    assert math.isfinite(result["env_runners"]["episode_return_mean"])
    assert result["env_runners"]["num_episodes_lifetime"] >= 4
