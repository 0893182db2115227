"""Training recipes: every algorithm trains a few thousand steps, saves, reloads and is evaluated
through the leaderboard path; a reloaded model with its VecNormalize statistics acts identically.
The training library and the shipped recipes work from outside the checkout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import spherical_gym
from spherical_gym.cli import main as cli_main
from spherical_gym.evaluation.policies import resolve_policy
from spherical_gym.training import RECIPE_DIR, TrainConfig, load_config, recipe_names, train

REPO = Path(__file__).resolve().parents[1]


def _tiny(algo: str, **env: object) -> TrainConfig:
    hyper = (
        {"n_steps": 64, "batch_size": 128, "n_epochs": 1}
        if algo == "ppo"
        else {
            "learning_starts": 200,
            "batch_size": 64,
            "buffer_size": 5000,
            "train_freq": 4,
            "gradient_steps": 1,
        }
    )
    return TrainConfig(
        name=f"tiny_{algo}",
        algo=algo,
        total_timesteps=1024,
        num_envs=4,
        env={"scenario": "uncertain", "horizon": 300, **env},
        hyperparams=hyper,
        policy_kwargs={"net_arch": [16, 16]},
        validation_suite="smoke-v4",
        eval_every=512,
        checkpoint_every=512,
    )


@pytest.mark.parametrize(
    "algo, env",
    [
        ("ppo", {}),
        ("sac", {}),
        ("td3", {}),
        ("sac", {"action_mode": "residual", "residual_controller": "aflsmc"}),
    ],
)
def test_train_save_reload_and_evaluate(tmp_path: Path, algo: str, env: dict):
    cfg = _tiny(algo, **env)
    best = train(cfg, tmp_path / "run", progress=False)
    assert best.is_file() and (tmp_path / "run" / "best_model_vecnormalize.pkl").is_file()
    assert (tmp_path / "run" / "validation.csv").read_text().count("\n") >= 3
    assert list((tmp_path / "run" / "checkpoints").glob("step_*.zip"))
    meta = json.loads((tmp_path / "run" / "best_model.json").read_text())
    assert meta["env_options"] == cfg.env_options
    out = tmp_path / "board"
    assert (
        cli_main(
            [
                "evaluate",
                "--suite",
                "smoke-v4",
                "--policy",
                str(best),
                "--out",
                str(out),
                "--quiet",
                "--trust-pickle",
            ]
        )
        == 0
    )
    doc = json.loads((out / "results.json").read_text())
    (policy,) = doc["policies"].values()
    assert policy["algorithm"] == algo and policy["vecnormalize"] and policy["env_options"] == cfg.env_options


def test_reloaded_model_acts_identically(tmp_path: Path):
    cfg = _tiny("sac")
    train(cfg, tmp_path / "run", progress=False)
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from spherical_gym.sb3 import SphericalVecEnv

    venv = VecNormalize.load(
        str(tmp_path / "run" / "final_model_vecnormalize.pkl"), SphericalVecEnv(num_envs=4)
    )
    venv.training = False
    model = SAC.load(tmp_path / "run" / "final_model.zip", device="cpu")
    obs = SphericalVecEnv(num_envs=4, scenario="disturbed", seed=9).reset()
    expected, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    reloaded = resolve_policy(str(tmp_path / "run" / "final_model.zip"), trust_pickle=True)
    np.testing.assert_array_equal(reloaded.act(obs, np.ones(4, dtype=bool)), expected.astype(np.float32))


def test_resume_continues_from_checkpoint(tmp_path: Path):
    cfg = _tiny("ppo")
    train(cfg, tmp_path / "run", progress=False)
    cfg.total_timesteps = 1536
    train(cfg, tmp_path / "run", resume=True, progress=False)
    rows = (tmp_path / "run" / "validation.csv").read_text().strip().splitlines()
    assert int(rows[-1].split(",")[0]) >= 1536


def test_shipped_configs_load_and_bad_configs_are_rejected(tmp_path: Path):
    assert recipe_names() == [
        "ppo",
        "ppo_dagger_smc_sat",
        "ppo_dagger_smc_tanh",
        "ppo_native",
        "residual_ppo_noisy",
        "residual_sac_aflsmc",
        "sac",
        "td3",
    ]
    for name in recipe_names():
        cfg = load_config(name)
        assert cfg.name == name and load_config(RECIPE_DIR / f"{name}.toml") == cfg
        assert cfg.validation_suite.startswith("validation-"), "select models on the validation split only"
    bad = tmp_path / "bad.toml"
    bad.write_text('algo = "ppo"\ntotal_timesteps = 10\nlearning_rat = 1\n')
    with pytest.raises(ValueError, match="unknown keys"):
        load_config(str(bad))
    with pytest.raises(ValueError, match="not found"):
        load_config("no_such_recipe")


def test_recipes_are_package_data_with_no_copy_in_the_checkout():
    package = Path(spherical_gym.__file__).resolve().parent
    assert RECIPE_DIR == package / "training" / "recipes"
    assert not (REPO / "training" / "configs").exists(), "the recipes live in the package only"


@pytest.mark.parametrize(
    "env, needles",
    [
        ("horizon = -1", ["invalid [env]", "horizon_steps"]),
        ('scenario = "windy"', ["invalid [env]", "windy", "nominal"]),
        ('action_mode = "residual"\nresidual_scale = 3.0', ["invalid [env]", "residual_scale", "(0, 1]"]),
        ("horizn = 100", ["unknown [env] keys ['horizn']", "horizon"]),
    ],
)
def test_recipe_env_is_validated_when_loaded(tmp_path: Path, env: str, needles: list[str]):
    bad = tmp_path / "bad_env.toml"
    bad.write_text(f'algo = "sac"\ntotal_timesteps = 10\n\n[env]\n{env}\n')
    with pytest.raises(ValueError) as err:
        load_config(bad)
    for needle in needles:
        assert needle in str(err.value), (needle, str(err.value))
    assert str(bad) in str(err.value)


def test_unknown_recipe_says_where_it_looked(tmp_path: Path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli_main(["train", "training/configs/sac.toml", "--timesteps", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not found" in err
    assert f"relative to {tmp_path}" in err and str(RECIPE_DIR) in err
    assert ", ".join(recipe_names()) in err and "did you mean the shipped recipe 'sac'" in err
    with pytest.raises(ValueError, match="is a directory"):
        load_config(tmp_path)


def _outside_checkout_env() -> dict[str, str]:
    """The environment of a process that sees the installed package, not the checkout."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    return env


def test_training_package_imports_outside_the_checkout(tmp_path: Path):
    code = """
import importlib.util, json, sys
import spherical_gym.training as t
heavy = [m for m in ("stable_baselines3", "torch", "matplotlib") if m in sys.modules]
checkout = importlib.util.find_spec("training") is not None
print(json.dumps({"file": t.__file__, "recipes": t.recipe_names(), "checkout": checkout, "heavy": heavy}))
"""
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=_outside_checkout_env(),
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout)
    assert not seen["checkout"], "the checkout's top-level training/ must not be importable here"
    assert Path(seen["file"]).resolve().parent == RECIPE_DIR.parent
    assert seen["recipes"] == recipe_names()
    assert seen["heavy"] == [], "importing spherical_gym.training stays light"


def test_cli_trains_a_shipped_recipe_outside_the_checkout(tmp_path: Path):
    script = Path(sys.executable).with_name("spherical-gym")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "spherical_gym.cli"]
    # td3 (8 environments, decisions every 10 steps): one decision per environment, no update,
    # a validation before and after; the run directory is complete.
    done = subprocess.run(
        [*command, "train", "td3", "--timesteps", "8", "--out", "run", "--quiet"],
        cwd=tmp_path,
        env=_outside_checkout_env(),
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    run = tmp_path / "run"
    assert done.stdout.strip() == f"best model: {Path('run') / 'best_model.zip'}"
    assert (run / "best_model.zip").is_file() and (run / "final_model_vecnormalize.pkl").is_file()
    meta = json.loads((run / "final_model.json").read_text())
    assert meta["config"] == "td3" and meta["algo"] == "td3" and meta["action_repeat"] == 10
    assert json.loads((run / "config.json").read_text())["total_timesteps"] == 8
    assert len((run / "validation.csv").read_text().strip().splitlines()) == 3, "header + 2 validations"


def test_action_repeat_sums_rewards_and_keeps_final_infos():
    from spherical_gym.sb3 import SphericalVecEnv
    from spherical_gym.wrappers import VecActionRepeat

    inner, reference = (
        SphericalVecEnv(num_envs=2, seed=4, horizon=25),
        SphericalVecEnv(num_envs=2, seed=4, horizon=25),
    )
    venv = VecActionRepeat(inner, 10)
    np.testing.assert_array_equal(venv.reset(), reference.reset())
    actions = np.full((2, 3), 0.05, dtype=np.float32)
    for block in range(3):
        obs, rewards, dones, infos = venv.step(actions)
        expected = np.zeros(2, dtype=np.float32)
        ref_dones = np.zeros(2, dtype=bool)
        for _ in range(10):
            ref_obs, r, d, _ = reference.step(actions)
            expected += np.where(ref_dones, 0.0, r).astype(np.float32)
            ref_dones |= d
        np.testing.assert_allclose(rewards, expected, rtol=1e-6)
        np.testing.assert_array_equal(obs, ref_obs)
        assert list(dones) == [block == 2] * 2, "horizon 25 ends inside the third repeat"
    assert all("terminal_observation" in info and info["TimeLimit.truncated"] for info in infos)
    with pytest.raises(ValueError, match="repeat"):
        VecActionRepeat(inner, 0)


def test_action_hold_decides_every_k_steps_and_at_episode_start():
    from spherical_gym.wrappers import ActionHold

    calls = []

    def act(obs, start):
        calls.append(start.copy())
        return np.full((obs.shape[0], 3), float(len(calls)), dtype=np.float32)

    hold = ActionHold(act, 3)
    obs = np.zeros((2, 26), dtype=np.float32)
    seen = [hold(obs, np.array([k == 0, k == 0])) for k in range(7)]
    assert [a[0, 0] for a in seen] == [1, 1, 1, 2, 2, 2, 3]
    restarted = hold(obs, np.array([True, False]))
    assert restarted[0, 0] == 4 and restarted[1, 0] == 3, "env 0 restarts its hold, env 1 keeps its action"
