"""What the Ray features check without Ray: arguments, payloads, the RLlib env creator.

These run in every environment (tests/test_ray.py needs the ``ray`` extra and skips without it).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import spherical_gym.distributed
from spherical_gym.cli import main
from spherical_gym.distributed import PolicyPayload
from spherical_gym.evaluation.policies import resolve_policy

MODELS = Path(__file__).resolve().parents[1] / "training" / "models"


@pytest.fixture
def policy_files(tmp_path: Path) -> dict[str, Path]:
    shutil.copy(MODELS / "ppo.safetensors", tmp_path / "ppo.safetensors")
    return {"safetensors": tmp_path / "ppo.safetensors"}


def _leaderboard(out: Path, policies: list[str], *extra: str) -> int:
    argv = ["leaderboard", "--suite", "smoke-v4", "--out", str(out), "--quiet"]
    for p in policies:
        argv += ["--policy", p]
    return main([*argv, *extra])


def test_ray_without_the_extra_is_a_one_line_error(tmp_path: Path, capsys, monkeypatch):
    monkeypatch.setattr(spherical_gym.distributed, "ray_available", lambda: False)
    assert _leaderboard(tmp_path / "out", ["smc"], "--ray", "local") == 2
    err = capsys.readouterr().err
    assert "--ray: the ray extra is not installed: pip install 'spherical-gym[ray]'" in err
    assert err.count("\n") == 1 and not (tmp_path / "out").exists()


def test_payload_refuses_a_policy_that_differs_on_the_worker(policy_files, tmp_path: Path):
    payload = PolicyPayload.of(resolve_policy(str(policy_files["safetensors"])))
    (tmp_path / "a").mkdir()
    assert payload.build(tmp_path / "a").id == payload.policy_id
    data = bytearray(payload.files["ppo.safetensors"])
    data[-1] ^= 0x01  # another file under the same name (a flipped bit in the last tensor)
    changed = PolicyPayload(payload.policy_id, payload.kind, payload.args, {"ppo.safetensors": bytes(data)})
    (tmp_path / "b").mkdir()
    with pytest.raises(ValueError, match="rebuilt on a Ray worker as"):
        changed.build(tmp_path / "b")


def test_ray_cpus_needs_ray(tmp_path: Path, capsys):
    assert _leaderboard(tmp_path, ["smc"], "--ray-cpus", "2") == 2
    assert "--ray-cpus sets the size of a local Ray cluster" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--grid", "seed=1,2"], "parameter 'seed' cannot be swept"),
        (["--grid", "validation_suite=disturbed-v4"], "parameter 'validation_suite' cannot be swept"),
        (["--grid", "num_envs=0,4"], "'num_envs' must be a positive integer"),
        (["--grid", "env.horizon=-5"], "invalid [env]"),
        (["--grid", "learning_rate"], "expected KEY=VALUES"),
        (["--search", "learning_rate=gauss:0:1"], "unknown distribution 'gauss'"),
        (["--search", "learning_rate=loguniform:0:1"], "loguniform needs LOW > 0"),
        (["--search", "learning_rate=uniform:1:0"], "LOW < HIGH"),
        (["--seeds", "1,x"], "--seeds '1,x': expected integers"),
        (["--seeds", "1,1"], "a seed is repeated"),
        (["--grid", "gamma=0.9,0.99", "--set", "gamma=0.95"], "gamma given in more than one"),
    ],
)
def test_sweep_arguments_are_checked_before_any_trial(tmp_path: Path, capsys, argv: list[str], message: str):
    # No cluster: every check runs before Ray is touched.
    assert main(["sweep", "ppo", "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_sweep_refuses_a_recipe_validated_on_a_leaderboard_suite(tmp_path: Path, capsys):
    recipe = tmp_path / "r.toml"
    recipe.write_text('algo = "ppo"\ntotal_timesteps = 100\nvalidation_suite = "disturbed-v4"\n')
    assert main(["sweep", str(recipe), "--out", str(tmp_path / "o")]) == 2
    assert "is not a validation split" in capsys.readouterr().err


def test_env_creator_from_a_plain_dict():
    from spherical_gym.env import SphericalActuatorEnv
    from spherical_gym.rllib import env_creator
    from spherical_gym.vector import SphericalVectorEnv

    single = env_creator({"scenario": "noisy", "horizon": 20})
    assert isinstance(single, SphericalActuatorEnv)
    vec = env_creator({"scenario": "noisy", "horizon": 20, "num_envs": 3})
    assert isinstance(vec, SphericalVectorEnv) and vec.num_envs == 3
    with pytest.raises(ValueError, match="needs next_step"):
        env_creator({"num_envs": 2, "autoreset_mode": "same_step"})
    with pytest.raises(ValueError, match=r"env_config\['num_envs'\] must be a positive integer"):
        env_creator({"num_envs": 0})
    with pytest.raises(ValueError, match="env_config must be a dict"):
        env_creator([("scenario", "noisy")])
