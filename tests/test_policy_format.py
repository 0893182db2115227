"""Issue 15: the safetensors policy format and explicit trust for pickles.

- ``spherical-gym export`` turns a stable-baselines3 model into a policy file whose Rust MLP acts
  as ``predict(deterministic=True)`` with VecNormalize does (<= 1e-5), for a PPO, a SAC and a
  residual SAC (gSDE) trained briefly here, every supported activation, TD3 and A2C;
- the Rust closed loop gives the zip path's leaderboard metrics within float32 tolerance;
- ``evaluate``/``leaderboard`` refuse ``.zip`` and ``.pkl`` without ``--trust-pickle`` and print
  one warning per unpickled file with it; ``.safetensors`` needs no flag;
- bad policy files are one-line errors naming the key or tensor, never a crash.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from spherical_gym.cli import main
from spherical_gym.evaluation.export import export_policy
from spherical_gym.evaluation.policies import PickleRefused, SafetensorsPolicy, SB3Policy, resolve_policy
from spherical_gym.evaluation.runner import evaluate_policy
from spherical_gym.evaluation.suites import get_suite

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "training" / "models"

#: Largest |action difference| the Rust MLP may have from SB3's predict.
ACTION_TOL = 1e-5
#: Relative tolerance of episode metrics between the Rust closed loop and the zip path: actions
#: differ in the last float32 bits, which the plant carries into the metrics.
METRIC_RTOL = 1e-4

RECIPES = {
    "ppo": ("ppo", {}, {"n_steps": 64, "batch_size": 64, "n_epochs": 1}, 3),
    "sac": ("sac", {}, {"learning_starts": 100, "batch_size": 64, "train_freq": 4}, 1),
    "residual_sac": (
        "sac",
        {"action_mode": "residual", "residual_controller": "aflsmc", "residual_scale": 0.3},
        {"learning_starts": 100, "batch_size": 64, "train_freq": 4, "use_sde": True},
        1,
    ),
}


def _train(name: str, stem: Path) -> Path:
    """A model trained for 400 steps as the training code saves it (zip, statistics, sidecar)."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.vec_env import VecNormalize

    from spherical_gym.sb3 import SphericalVecEnv
    from spherical_gym.training import TrainConfig
    from spherical_gym.training.train import _save

    algo, env, hyper, repeat = RECIPES[name]
    cfg = TrainConfig(
        name=name,
        algo=algo,
        total_timesteps=400,
        num_envs=2,
        env={"scenario": "uncertain", **env},
        action_repeat=repeat,
    )
    venv = VecNormalize(SphericalVecEnv(num_envs=2, scenario="uncertain", seed=0, **env))
    cls = {"ppo": sb3.PPO, "sac": sb3.SAC}[algo]
    model = cls("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]}, **hyper)
    model.learn(400)
    _save(model, venv, stem, cfg)
    return stem.with_suffix(".zip")


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("trained")
    return {name: _train(name, root / name) for name in RECIPES}


def _recorded_observations(sb3: SB3Policy, n_steps: int = 60) -> np.ndarray:
    """Observations the policy itself meets: 4 environments driven by it for ``n_steps`` steps."""
    from spherical_gym.vector import SphericalVectorEnv

    venv = SphericalVectorEnv(num_envs=4, scenario="disturbed", **sb3.env_options)
    obs, _ = venv.reset(seed=[3, 4, 5, 6])
    seen = []
    start = np.ones(4, dtype=bool)
    for _ in range(n_steps):
        seen.append(obs.copy())
        obs, *_ = venv.step(np.clip(sb3.act(obs, start), -1.0, 1.0))
        start[:] = False
    venv.close()
    return np.concatenate(seen)


@pytest.mark.parametrize("name", list(RECIPES))
def test_rust_actions_equal_sb3_predict(trained: dict[str, Path], tmp_path: Path, name: str):
    sb3 = SB3Policy(trained[name])
    out = export_policy(trained[name], tmp_path / f"{name}.safetensors")
    policy = SafetensorsPolicy(out)
    obs = _recorded_observations(sb3)
    want, _ = sb3.model.predict(sb3.vecnormalize.normalize_obs(obs), deterministic=True)
    assert np.abs(want).max() > 0.01 and want.std(axis=0).min() > 1e-4, "a policy that acts, not a constant"
    for kernel in ("dot", "gemm", "auto"):
        got = policy.native.predict(obs, kernel=kernel)
        assert got.dtype == np.float32 and got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=ACTION_TOL, err_msg=kernel)
    meta = policy.metadata
    assert meta["algorithm"] == RECIPES[name][0]
    assert json.loads(meta["env_options"]) == sb3.env_options
    assert int(meta["action_repeat"]) == sb3.action_repeat == RECIPES[name][3]
    assert meta["output"] == ("clip" if name == "ppo" else "tanh_rescale")
    source = json.loads(meta["source"])
    assert source["model"] == f"{name}.zip" and len(source["model_sha256"]) == 64
    assert source["vecnormalize"] == f"{name}_vecnormalize.pkl" and source["sidecar"] == f"{name}.json"
    assert json.loads(meta["versions"])["stable_baselines3"]
    if name == "residual_sac":
        assert {"op": "hardtanh", "min": -2.0, "max": 2.0} in json.loads(meta["layers"]), "gSDE's clip_mean"


@pytest.mark.parametrize("name", list(RECIPES))
def test_leaderboard_metrics_equal_the_zip_path(trained: dict[str, Path], tmp_path: Path, name: str):
    suite = get_suite("smoke-v4")
    zip_rows = evaluate_policy(SB3Policy(trained[name]), suite)
    st_rows = evaluate_policy(
        SafetensorsPolicy(export_policy(trained[name], tmp_path / "p.safetensors")), suite
    )
    assert len(zip_rows) == len(st_rows) == len(suite.episodes)
    for a, b in zip(zip_rows, st_rows, strict=True):
        for key in ("scenario", "trajectory", "seed", "failed", "steps", "termination"):
            assert a[key] == b[key], key
        for key in ("rmse_deg", "max_err_deg", "iae", "chattering", "hf_power", "energy_j", "saturation"):
            assert b[key] == pytest.approx(a[key], rel=METRIC_RTOL, abs=1e-12), key


def test_shipped_policy_files_are_the_shipped_zips(tmp_path: Path):
    for zip_path in sorted(MODELS.glob("*.zip")):
        shipped = MODELS / f"{zip_path.stem}.safetensors"
        assert shipped.is_file(), f"{shipped.name} is shipped beside {zip_path.name}"
        policy = SafetensorsPolicy(shipped)
        source = json.loads(policy.metadata["source"])
        assert source["model_sha256"] == __import__("hashlib").sha256(zip_path.read_bytes()).hexdigest()
        sb3 = SB3Policy(zip_path)
        obs = _recorded_observations(sb3, n_steps=20)
        want, _ = sb3.model.predict(sb3.vecnormalize.normalize_obs(obs), deterministic=True)
        np.testing.assert_allclose(policy.native.predict(obs), want, rtol=0, atol=ACTION_TOL)


# Activations and algorithms beyond the trained three: untrained models act through the same
# layers (random weights are a harder test than trained ones: nothing is near zero).


def _untrained(tmp_path: Path, algo: str, **policy_kwargs) -> Path:
    import stable_baselines3 as sb3
    from stable_baselines3.common.vec_env import VecNormalize

    from spherical_gym.sb3 import SphericalVecEnv

    venv = VecNormalize(SphericalVecEnv(num_envs=2, scenario="uncertain", seed=0))
    venv.reset()
    for _ in range(30):
        venv.step(np.full((2, 3), 0.4, dtype=np.float32))
    cls = {"ppo": sb3.PPO, "a2c": sb3.A2C, "td3": sb3.TD3, "sac": sb3.SAC}[algo]
    extra = {"buffer_size": 100} if algo in ("td3", "sac") else {}
    model = cls("MlpPolicy", venv, seed=1, device="cpu", policy_kwargs=policy_kwargs, **extra)
    path = tmp_path / f"{algo}.zip"
    model.save(path)
    venv.save(str(tmp_path / f"{algo}_vecnormalize.pkl"))
    return path


@pytest.mark.parametrize(
    "algo, activation, op",
    [
        ("ppo", "LeakyReLU", "leaky_relu"),
        ("ppo", "ELU", "elu"),
        ("ppo", "Sigmoid", "sigmoid"),
        ("a2c", "ReLU6", "hardtanh"),
        ("td3", "ReLU", "relu"),
        ("sac", "Tanh", "tanh"),
    ],
)
def test_every_activation_and_output_map_matches_predict(tmp_path: Path, algo: str, activation: str, op: str):
    from torch import nn

    model = _untrained(tmp_path, algo, net_arch=[24, 24], activation_fn=getattr(nn, activation))
    out = export_policy(model)
    assert out == model.with_suffix(".safetensors")
    policy = SafetensorsPolicy(out)
    assert op in {layer["op"] for layer in json.loads(policy.metadata["layers"])}
    assert policy.metadata["output"] == {"td3": "rescale", "sac": "tanh_rescale"}.get(algo, "clip")
    sb3 = SB3Policy(model)
    rng = np.random.default_rng(0)
    obs = (sb3.vecnormalize.obs_rms.mean + rng.normal(size=(64, 26)) * 2.0).astype(np.float32)
    want, _ = sb3.model.predict(sb3.vecnormalize.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(policy.native.predict(obs), want, rtol=0, atol=ACTION_TOL)


def test_export_refuses_what_the_format_cannot_say(tmp_path: Path):
    from torch import nn

    model = _untrained(tmp_path, "ppo", activation_fn=nn.GELU)
    with pytest.raises(ValueError, match=r"mlp_extractor\.policy_net\.1 \(GELU\).*Linear, Tanh"):
        export_policy(model)
    assert not model.with_suffix(".safetensors").exists()
    with pytest.raises(ValueError, match=r"\*\.safetensors"):
        export_policy(MODELS / "ppo.zip", tmp_path / "ppo.onnx")
    with pytest.raises(ValueError, match="does not exist"):
        export_policy(tmp_path / "missing.zip")


def test_export_cli_writes_an_umask_honouring_file(tmp_path: Path, capsys):
    out = tmp_path / "sub" / "ppo.safetensors"
    old = os.umask(0o027)
    try:
        assert main(["export", str(MODELS / "ppo.zip"), "--out", str(out)]) == 0
    finally:
        os.umask(old)
    assert capsys.readouterr().out.strip() == str(out)
    assert stat.S_IMODE(out.stat().st_mode) == 0o640
    from safetensors import safe_open

    # The same policy as the shipped file (whose `versions` may name older packages).
    with safe_open(str(out), "np") as new, safe_open(str(MODELS / "ppo.safetensors"), "np") as shipped:
        a, b = dict(new.metadata()), dict(shipped.metadata())
        assert a.pop("versions") and b.pop("versions") and a == b
        assert sorted(new.keys()) == sorted(shipped.keys())
        for key in new.keys():
            np.testing.assert_array_equal(new.get_tensor(key), shipped.get_tensor(key))


# Explicit trust for pickles.


def _eval(policy: str, out: Path, *extra: str) -> list[str]:
    return [
        "evaluate",
        "--suite",
        "smoke-v4",
        "--policy",
        policy,
        "--out",
        str(out),
        "--quiet",
        "--no-figures",
        *extra,
    ]


@pytest.mark.parametrize("spec", [str(MODELS / "ppo.zip"), f"sac:{MODELS / 'sac.zip'}"])
def test_a_zip_is_refused_without_trust(tmp_path: Path, capsys, spec: str):
    assert main(_eval(spec, tmp_path / "o")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    for needle in (
        "refused",
        "unpickles",
        "execute arbitrary code",
        "spherical-gym export",
        "--trust-pickle",
    ):
        assert needle in line, f"{needle!r} not in {line!r}"
    assert not (tmp_path / "o" / "results.json").exists()
    with pytest.raises(PickleRefused):
        resolve_policy(spec)


def test_a_pickle_is_refused_without_trust(tmp_path: Path, capsys):
    pkl = tmp_path / "policy.pkl"
    pkl.write_bytes(b"\x80\x04N.")
    assert main(_eval(str(pkl), tmp_path / "o")) == 2
    line = capsys.readouterr().err.strip()
    assert "policy.pkl" in line and "pickle" in line and "refused" in line and ".safetensors" in line


def test_trusted_pickles_warn_once_per_file_at_run_time(tmp_path: Path, capsys):
    argv = ["leaderboard", "--suite", "smoke-v4", "--out", str(tmp_path / "o"), "--quiet", "--no-figures"]
    policies = ["--policy", str(MODELS / "ppo.zip"), "--policy", str(MODELS / "ppo.safetensors")]
    assert main([*argv, *policies, "--trust-pickle"]) == 0
    warnings = [x for x in capsys.readouterr().err.splitlines() if "warning" in x]
    assert len(warnings) == 2, warnings
    assert "ppo.zip" in warnings[0] and "ppo_vecnormalize.pkl" in warnings[1]
    assert all("--trust-pickle" in w and "execute code" in w for w in warnings)
    doc = json.loads((tmp_path / "o" / "results.json").read_text())
    kinds = sorted(p["kind"] for p in doc["policies"].values())
    assert kinds == ["safetensors", "sb3"]


def test_safetensors_needs_no_flag_and_prints_no_warning(tmp_path: Path, capsys):
    assert main(_eval(str(MODELS / "residual_sac_aflsmc.safetensors"), tmp_path / "o")) == 0
    assert capsys.readouterr().err == ""
    doc = json.loads((tmp_path / "o" / "results.json").read_text())
    ((pid, desc),) = doc["policies"].items()
    assert pid.startswith("safetensors:residual_sac_aflsmc.safetensors:")
    assert desc["kind"] == "safetensors" and desc["env_options"]["action_mode"] == "residual"
    assert desc["architecture"][0] == "linear 26x128" and desc["source"]["model"] == "residual_sac_aflsmc.zip"


# Bad policy files: one line naming the problem.


def test_bad_policy_files_are_one_line_errors(tmp_path: Path, capsys):
    good = (MODELS / "ppo.safetensors").read_bytes()
    cases = {
        "truncated.safetensors": (good[: len(good) // 2], "not a valid safetensors file"),
        "empty.safetensors": (b"", "not a valid safetensors file"),
        "zip.safetensors": ((MODELS / "ppo.zip").read_bytes(), "not a valid safetensors file"),
    }
    from safetensors.numpy import load, save

    tensors = load(good)
    from safetensors import safe_open

    with safe_open(str(MODELS / "ppo.safetensors"), "np") as fh:
        meta = dict(fh.metadata())
    wrong = dict(tensors)
    wrong["action_net.weight"] = np.ascontiguousarray(wrong["action_net.weight"][:, :100])
    cases["shape.safetensors"] = (save(wrong, metadata=meta), "tensor `action_net.weight`")
    cases["key.safetensors"] = (save(tensors, metadata={**meta, "output": "softmax"}), "metadata `output`")
    cases["obs.safetensors"] = (
        save(tensors, metadata={**meta, "observation": '{"version": 1, "dim": 30}'}),
        "observation.dim",
    )
    for name, (data, needle) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(ValueError) as info:
            SafetensorsPolicy(path)
        assert needle in str(info.value) and name in str(info.value), str(info.value)
        assert main(_eval(str(path), tmp_path / "o")) == 2
        line = capsys.readouterr().err.strip()
        assert "\n" not in line and needle in line, line


def test_python_act_holds_decisions_like_the_closed_loop():
    policy = SafetensorsPolicy(MODELS / "ppo.safetensors")
    assert policy.action_repeat == 10
    rng = np.random.default_rng(2)
    obs = [rng.normal(size=(3, 26)).astype(np.float32) for _ in range(21)]
    start = np.ones(3, dtype=bool)
    acted = []
    for k, o in enumerate(obs):
        acted.append(policy.act(o, start if k == 0 else ~start))
    for k, a in enumerate(acted):
        decided_at = k - k % 10
        np.testing.assert_array_equal(a, policy.native.predict(obs[decided_at]), err_msg=f"step {k}")
