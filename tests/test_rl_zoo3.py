"""rl-zoo3 trains on the registered ids with the shipped hyperparameter files (training/hyperparams)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from spherical_gym.registration import ENV_IDS

yaml = pytest.importorskip("yaml")  # installed with rl_zoo3 (the test extra)

ROOT = Path(__file__).resolve().parents[1]
HYPERPARAMS = ROOT / "training" / "hyperparams"


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_hyperparameter_files_cover_every_id(algo: str) -> None:
    """Every registered id has an entry, and its env_kwargs are valid environment options."""
    from spherical_gym.options import EnvOptions

    params = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())
    missing = sorted(set(ENV_IDS) - set(params))
    assert not missing, f"{algo}.yml has no entry for {missing}"
    for env_id in ENV_IDS:
        entry = params[env_id]
        assert entry["policy"] == "MlpPolicy"
        assert float(entry["n_timesteps"]) > 0
        EnvOptions(scenario=ENV_IDS[env_id], **entry.get("env_kwargs", {}))


@pytest.mark.parametrize(
    ("algo", "env_id"),
    [
        ("ppo", "SphericalActuator-disturbed-v0"),
        ("ppo", "SphericalActuator-noisy-v0"),
        ("sac", "SphericalActuator-disturbed-v0"),
    ],
)
def test_rl_zoo3_trains(algo: str, env_id: str, tmp_path: Path) -> None:
    """`python -m rl_zoo3.train ... -conf training/hyperparams/<algo>.yml` trains and saves a model."""
    pytest.importorskip("rl_zoo3")
    small = {
        "ppo": ["n_envs:2", "n_steps:32", "batch_size:64", "n_epochs:1"],
        "sac": ["n_envs:2", "learning_starts:50", "batch_size:32"],
    }[algo]
    cmd = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        algo,
        "--env",
        env_id,
        "--gym-packages",
        "spherical_gym",
        "-conf",
        str(HYPERPARAMS / f"{algo}.yml"),
        "-n",
        "200",
        "--eval-freq",
        "-1",
        "--seed",
        "0",
        "-f",
        str(tmp_path),
        "-params",
        *small,
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    runs = list((tmp_path / algo).glob(f"{env_id}_*"))
    assert len(runs) == 1, list(tmp_path.rglob("*"))
    assert (runs[0] / f"{env_id}.zip").is_file()
    # The entry's environment options reached the run (rl-zoo3 records the hyperparameters).
    saved = (runs[0] / env_id / "config.yml").read_text()
    expected = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())[env_id]["env_kwargs"]
    assert "env_kwargs" in saved and f"horizon: {expected['horizon']}" in saved, saved
    _export_run(runs[0], env_id, algo, expected, tmp_path / "agent.safetensors")


def _export_run(run: Path, env_id: str, algo: str, env_kwargs: dict, out: Path) -> None:
    """The export recipe of docs/training.md: statistics and a sidecar beside the model, then
    `spherical-gym export`; the policy file carries the decision hold and the action options."""
    import shutil

    from spherical_gym.cli import main as cli_main
    from spherical_gym.evaluation.policies import POLICY_ENV_OPTIONS, resolve_policy

    model = run / f"{env_id}.zip"
    shutil.copy(run / env_id / "vecnormalize.pkl", run / f"{env_id}_vecnormalize.pkl")
    repeat = 10 if "action_mode" not in env_kwargs else 1
    options = {k: v for k, v in env_kwargs.items() if k in POLICY_ENV_OPTIONS}
    sidecar = {"env_options": options, "action_repeat": repeat, "vecnormalize": True}
    (run / f"{env_id}.json").write_text(json.dumps(sidecar))
    assert cli_main(["export", f"{algo}:{model}", "--out", str(out)]) == 0
    policy = resolve_policy(str(out))
    assert policy.action_repeat == repeat and policy.env_options == options
