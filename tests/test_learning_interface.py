"""The learning interface of the training recipes: the score-unit reward, the options a recipe
records for the leaderboard (residual over a tuned preset, observation scales), the native-batch
recipes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from spherical_gym.evaluation.policies import POLICY_ENV_OPTIONS, resolve_policy
from spherical_gym.evaluation.report import aggregate
from spherical_gym.evaluation.runner import evaluate_policy
from spherical_gym.evaluation.suites import get_suite
from spherical_gym.sb3 import SphericalVecEnv
from spherical_gym.training import TrainConfig, load_config, train
from spherical_gym.training.reward import DEFAULT_RMSE_REF_DEG, VecScoreReward, score_reward_weights
from spherical_gym.training.train import make_training_env

TAU_MAX, DT, S_E = 1.5, 1e-3, 0.1


def _score_env(n: int, seed: int, ref: float = DEFAULT_RMSE_REF_DEG, **env: object) -> VecScoreReward:
    weights = score_reward_weights(S_E, TAU_MAX, DT, ref, termination_penalty=1e5)
    return VecScoreReward(SphericalVecEnv(num_envs=n, seed=seed, reward_weights=weights, **env), ref)


@pytest.mark.parametrize(
    "env",
    [
        {"scenario": "disturbed"},
        {
            "scenario": "noisy",
            "action_mode": "residual",
            "residual_controller": "aflsmc@noisy",
            "residual_scale": 0.2,
        },
    ],
)
def test_score_reward_is_the_per_step_score_share(env: dict):
    """r = −[Σe²/(3·2·r₀·0.1°) + Σ|Δu|/(100·dt) + K·R_m·Σ(u·τ_max)²·dt]: checked against the
    true errors of a twin environment (default weights, reward terms in infos)."""
    n, ref = 4, 0.07
    scored = _score_env(n, 3, ref, horizon=200, **env)
    twin = SphericalVecEnv(num_envs=n, seed=3, horizon=200, **env)
    scored.reset(), twin.reset()
    rng = np.random.default_rng(0)
    s = twin.action_options.action_scale
    prev = np.zeros((n, 3))
    for _ in range(150):
        a = rng.uniform(-0.3, 0.3, (n, 3)).astype(np.float32)
        _, r, dones, _ = scored.step(a)
        _, _, twin_dones, infos = twin.step(a)
        np.testing.assert_array_equal(dones, twin_dones)
        e2_rad = np.array([-info["reward_terms"]["tracking"] for info in infos]) * S_E**2  # weight 1
        u = a.astype(np.float64) * s
        expected = -(
            np.degrees(np.sqrt(e2_rad)) ** 2 / (3 * 2 * ref * 0.1)
            + np.abs(u - prev).sum(axis=1) / (100 * DT)
            + 5000 * 4.0 * ((u * TAU_MAX) ** 2).sum(axis=1) * DT
        )
        np.testing.assert_allclose(r, expected, rtol=2e-5, atol=1e-6)
        prev = np.where(dones[:, None], 0.0, u)


def test_score_reward_charges_a_failure_its_penalty():
    """Full torque on every axis leaves the workspace: that step costs the termination penalty."""
    venv = _score_env(2, 5, scenario="disturbed")
    venv.reset()
    for _ in range(3000):
        _, r, dones, infos = venv.step(np.ones((2, 3), dtype=np.float32))
        if dones.any():
            break
    assert dones.any() and infos[int(np.flatnonzero(dones)[0])].get("termination"), "no termination"
    assert r[dones].max() < -0.99e5


def test_score_reward_refuses_other_weights():
    venv = SphericalVecEnv(num_envs=1, scenario="disturbed")
    with pytest.raises(ValueError, match="rate, effort, smoothness differ"):
        VecScoreReward(venv)


@pytest.mark.parametrize(
    "name, value", [("rmse_ref_deg", 0.0), ("dt_s", math.nan), ("torque_limit_nm", -1.0)]
)
def test_score_reward_weights_reject_bad_arguments(name: str, value: float):
    args = {"angle_error_scale_rad": 0.1, "torque_limit_nm": 1.5, "dt_s": 1e-3, "rmse_ref_deg": 0.05}
    args[name] = value
    with pytest.raises(ValueError, match=f"invalid `{name}`.*finite number > 0"):
        score_reward_weights(**args)


@pytest.mark.parametrize(
    "head, env, needles",
    [
        ('reward = "scor"', "", ["unknown reward 'scor'", "env, score"]),
        ("score_rmse_ref_deg = 0", "", ["score_rmse_ref_deg = 0", "> 0"]),
        ('reward = "score"', "[env.reward_weights]\ntracking = 1.0\n", ["remove [env.reward_weights]"]),
    ],
)
def test_recipe_reward_is_validated(tmp_path: Path, head: str, env: str, needles: list[str]):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'algo = "ppo"\ntotal_timesteps = 10\n{head}\n\n[env]\nscenario = "noisy"\n{env}')
    with pytest.raises(ValueError) as err:
        load_config(bad)
    for needle in needles:
        assert needle in str(err.value), (needle, str(err.value))


def test_training_env_of_a_score_recipe_is_wrapped():
    cfg = TrainConfig(
        name="t",
        algo="ppo",
        total_timesteps=10,
        num_envs=2,
        reward="score",
        env={"scenario": "noisy", "horizon": 100},
    )
    venv = make_training_env(cfg, 0)
    assert isinstance(venv.venv.venv, VecScoreReward)
    weights = json.loads(venv.venv.venv.venv.config.to_json())["reward"]
    assert weights["termination_penalty"] * venv.venv.venv._k == pytest.approx(100.0 * 5000)


def test_recipe_records_every_policy_option_for_the_leaderboard():
    """Regression: the observation scales a recipe trains with reach the sidecar (they were dropped,
    so the leaderboard evaluated such an agent on observations it was not trained on)."""
    env = {
        "scenario": "noisy",
        "horizon": 300,
        "action_mode": "residual",
        "residual_controller": "aflsmc@noisy",
        "residual_scale": 0.1,
        "observation_scales": {"angle_error_rad": 0.01},
        "threads": 1,
    }
    cfg = TrainConfig(name="t", algo="ppo", total_timesteps=10, env=env)
    assert cfg.env_options == {k: env[k] for k in POLICY_ENV_OPTIONS}


def test_residual_over_a_tuned_preset_round_trips_through_the_policy_file(tmp_path: Path):
    """A residual agent over `aflsmc@noisy` trained on the score reward: its policy file carries the
    options, and the Rust closed loop scores it as the zip path (Python batch) does."""
    from spherical_gym.evaluation.export import export_policy

    env = {
        "scenario": "noisy",
        "horizon": 300,
        "action_mode": "residual",
        "residual_controller": "aflsmc@noisy",
        "residual_scale": 0.1,
        "observation_scales": {"rate_rad_s": 2.0},
    }
    cfg = TrainConfig(
        name="t",
        algo="ppo",
        total_timesteps=1024,
        num_envs=4,
        env=env,
        reward="score",
        hyperparams={"n_steps": 64, "batch_size": 128, "n_epochs": 1},
        policy_kwargs={"net_arch": [16, 16]},
        validation_suite="smoke-v4",
        eval_every=512,
        checkpoint_every=512,
    )
    best = train(cfg, tmp_path / "run", progress=False)
    path = export_policy(best, tmp_path / "agent.safetensors")
    policy = resolve_policy(str(path))
    assert policy.env_options == cfg.env_options
    suite = get_suite("smoke-v4")
    rust = aggregate("a", suite.name, evaluate_policy(policy, suite, threads=1))
    zipped = aggregate(
        "b", suite.name, evaluate_policy(resolve_policy(str(best), trust_pickle=True), suite, threads=1)
    )
    assert rust.rmse_deg == pytest.approx(zipped.rmse_deg, rel=1e-4)
    assert rust.score == pytest.approx(zipped.score, rel=1e-4)


# ---------------------------------------------------------------------------------- imitation
def _imitation_recipe(tmp_path: Path, imitation: str, head: str = 'algo = "ppo"', env: str = "") -> Path:
    path = tmp_path / "bc.toml"
    path.write_text(
        f'{head}\ntotal_timesteps = 10\n\n[env]\nscenario = "disturbed"\n{env}\n[imitation]\n{imitation}\n'
    )
    return path


@pytest.mark.parametrize(
    "imitation, head, env, needles",
    [
        ('teacher = "aflsmc"', 'algo = "ppo"', "", ["internal state", "adaptive", "smc_sat"]),
        ('teacher = "smc_integral"', 'algo = "ppo"', "", ["internal state", "integral = true"]),
        ('teacher = "aflsmc@noisy"', 'algo = "ppo"', "", ["an estimator"]),
        ('teacher = "nope"', 'algo = "ppo"', "", ["invalid imitation.teacher", "unknown policy 'nope'"]),
        ("iterations = 3", 'algo = "ppo"', "", ["needs `teacher`"]),
        ('teacher = "smc_sat"\niterations = 0', 'algo = "ppo"', "", ["imitation.iterations = 0", "[1, 100]"]),
        (
            'teacher = "smc_sat"\nbeta_decay = 1.0',
            'algo = "ppo"',
            "",
            ["imitation.beta_decay = 1.0", "[0, 1)"],
        ),
        ('teacher = "smc_sat"\nlog_std = nan', 'algo = "ppo"', "", ["imitation.log_std = nan", "finite"]),
        (
            'teacher = "smc_sat"\nepoch = 3',
            'algo = "ppo"',
            "",
            ["unknown [imitation] keys ['epoch']", "epochs"],
        ),
        (
            'teacher = "smc_sat"\nscenarios = ["windy"]',
            'algo = "ppo"',
            "",
            ["unknown imitation.scenarios", "stress"],
        ),
        (
            'teacher = "smc_sat"\nscenarios = "noisy"',
            'algo = "ppo"',
            "",
            ["imitation.scenarios must be a list"],
        ),
        ('teacher = "smc_sat"', 'algo = "sac"', "", ["PPO agents only", "'sac'"]),
        ('teacher = "smc_sat"', 'algo = "ppo"\naction_repeat = 5', "", ["action_repeat = 1", "got 5"]),
        ('teacher = "smc_sat"', 'algo = "ppo"', 'action_mode = "residual"\n', ["action_mode 'torque'"]),
    ],
)
def test_imitation_table_is_validated_when_loaded(tmp_path: Path, imitation, head, env, needles):
    path = _imitation_recipe(tmp_path, imitation, head, env)
    with pytest.raises(ValueError) as err:
        load_config(path)
    for needle in needles:
        assert needle in str(err.value), (needle, str(err.value))
    assert str(path) in str(err.value)


def test_dagger_fits_the_teacher_on_the_agents_own_states(tmp_path: Path):
    """After DAgger the agent's deterministic action is close to smc_sat's on states its own closed
    loop visits (not only on the teacher's), and the statistics come from the rollouts."""
    from stable_baselines3 import PPO

    from spherical_gym.baselines import ControllerPolicy, resolve_spec

    cfg = TrainConfig(
        name="bc",
        algo="ppo",
        total_timesteps=0,
        seed=4,
        num_envs=16,
        env={"scenario": "disturbed", "horizon": 300},
        hyperparams={"n_steps": 64, "batch_size": 256, "n_epochs": 1},
        policy_kwargs={"net_arch": [64, 64]},
        validation_suite="smoke-v4",
        imitation={"teacher": "smc_sat", "iterations": 3, "epochs": 30, "batch_size": 512},
    )
    from spherical_gym.training.imitation import pretrain

    venv = make_training_env(cfg, cfg.seed)
    model = PPO(
        "MlpPolicy", venv, seed=cfg.seed, device="cpu", policy_kwargs=cfg.policy_kwargs, **cfg.hyperparams
    )
    out = tmp_path / "run"
    out.mkdir()
    steps = pretrain(model, venv, cfg, out, log=lambda _: None)
    assert steps == 3 * 16 * 300
    rows = (out / "imitation.csv").read_text().strip().splitlines()
    assert len(rows) == 4 and rows[0].startswith("iteration,env_steps")
    assert float(np.exp(model.policy.log_std.detach().numpy()).max()) == pytest.approx(np.exp(-4.0))
    # The agent's own closed loop, labelled by the teacher.
    env = SphericalVecEnv(num_envs=8, seed=77, scenario="disturbed", horizon=300)
    teacher = ControllerPolicy(resolve_spec("smc_sat"), env.config)
    obs, errors, targets = env.reset(), [], []
    for _ in range(300):
        act, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
        target = teacher.act(obs)
        errors.append(act - target)
        targets.append(target)
        obs, _, _, _ = env.step(act)
    err, tgt = np.concatenate(errors), np.concatenate(targets)
    # An untrained agent (mean action ≈ 0) errs by at least var(tgt); the fit is 10x closer here.
    assert np.mean(err**2) < 0.25 * np.var(tgt), (np.mean(err**2), np.var(tgt))


def test_learning_curve_of_an_imitation_run_starts_with_its_iterations(tmp_path: Path):
    from spherical_gym.training import read_curve

    (tmp_path / "imitation.csv").write_text(
        "iteration,env_steps,samples,beta,fit_mse,wall_s,score,rmse_deg\n"
        "0,1000,1000,1.0,1e-5,1.0,3.0,0.3\n1,2000,2000,0.5,1e-5,2.0,2.0,0.2\n"
    )
    (tmp_path / "validation.csv").write_text("timesteps,wall_s,score,rmse_deg\n0,1,2.0,0.2\n500,2,1.5,0.15\n")
    assert read_curve(tmp_path) == ([1000, 2000, 2000, 2500], [3.0, 2.0, 2.0, 1.5], [0.3, 0.2, 0.2, 0.15])
    (tmp_path / "imitation.csv").unlink()
    assert read_curve(tmp_path) == ([0, 500], [2.0, 1.5], [0.2, 0.15])
