"""The estimation stage and the Optuna tuner from Python (issue 13): `spherical-gym tune`, its
resumable storage, its refusals, and the tuned presets as policies."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spherical_gym import baselines
from spherical_gym.cli import main
from spherical_gym.evaluation.policies import BuiltinPolicy, resolve_policy
from spherical_gym.tuning import TuneSettings, tune

optuna = pytest.importorskip("optuna")


def _tune(tmp_path: Path, *extra: str, trials: int = 2, controller: str = "smc_sat") -> int:
    return main(
        [
            "tune",
            controller,
            "--suite",
            "smoke-v4",
            "--trials",
            str(trials),
            "--out",
            str(tmp_path / "g.json"),
            "--threads",
            "1",
            "--quiet",
            *extra,
        ]
    )


def test_tune_writes_the_best_and_resumes(tmp_path: Path):
    assert _tune(tmp_path) == 0
    doc = json.loads((tmp_path / "g.json").read_text())
    assert doc["base"] == "smc_sat" and doc["suite"] == "smoke-v4" and doc["trials"] == 2
    assert doc["overrides"]["estimator"]["kind"] == "kalman"  # auto: Kalman for a model-based law
    assert "spherical-gym tune smc_sat --suite smoke-v4 --trials 2" in doc["command"]
    # The overrides are a policy the leaderboard evaluates to the same score.
    policy = resolve_policy("smc_sat@" + json.dumps(doc["overrides"]))
    assert isinstance(policy, BuiltinPolicy)
    assert json.loads(baselines.resolve_spec("smc_sat", **doc["overrides"]).to_json()) == doc["spec"]
    # The study is on disk: the same command with more trials continues it.
    assert (tmp_path / "g.optuna.db").is_file()
    assert _tune(tmp_path, trials=3) == 0
    again = json.loads((tmp_path / "g.json").read_text())
    assert again["trials"] == 3
    assert again["validation_score"] <= doc["validation_score"]


def test_the_first_trial_is_the_base_preset(tmp_path: Path):
    doc = tune(
        TuneSettings(
            "pid", "smoke-v4", tmp_path / "p.json", trials=1, threads=1, estimator="none", progress=False
        )
    )
    assert doc["overrides"] == {"kp": 10.0, "ki": 50.0, "kd": 0.4, "estimator": "none"}
    assert doc["spec"] == json.loads(baselines.resolve_spec("pid").to_json())


def test_an_interrupted_tuning_keeps_its_best(tmp_path: Path, monkeypatch, capsys):
    from spherical_gym.evaluation import runner

    calls = {"n": 0}
    real = runner.evaluate_policy

    def interrupt_on_second(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "evaluate_policy", interrupt_on_second)
    assert _tune(tmp_path, trials=5) == 130
    assert "interrupted" in capsys.readouterr().err
    doc = json.loads((tmp_path / "g.json").read_text())
    assert doc["trials"] == 1  # the first trial's result survived the interruption
    monkeypatch.setattr(runner, "evaluate_policy", real)
    assert _tune(tmp_path, trials=2) == 0
    assert json.loads((tmp_path / "g.json").read_text())["trials"] == 2


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--suite", "noisy-v4", "--out", "x.json"], "leaderboard suites are never tuned on"),
        (["--suite", "bogus-v4", "--out", "x.json"], "unknown suite 'bogus-v4'"),
        (["--suite", "validation-noisy-v1", "--out", "x.json"], "physics v1"),
        (["--suite", "validation-noisy-v3", "--out", "x.json"], "physics v3"),
        (
            ["--suite", "smoke-v4", "--out", "x.txt"],
            "invalid `out` = 'x.txt': allowed a path ending in .json",
        ),
    ],
)
def test_bad_tuner_inputs_are_one_line_errors(tmp_path: Path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(["tune", "aflsmc", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "x.json").exists()
    assert main(["tune", "lqr", "--suite", "smoke-v4", "--out", "x.json"]) == 2
    assert "invalid controller 'lqr'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--trials", "0"], "--trials: invalid value 0: allowed an integer in [1, 100000]"),
        (["--trials", "many"], "--trials: invalid value 'many'"),
        (["--estimator", "ekf"], "--estimator: invalid choice: 'ekf'"),
        (["--seed", "-1"], "--seed: invalid value -1"),
    ],
)
def test_bad_tuner_arguments_are_usage_errors(tmp_path: Path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(["tune", "aflsmc", "--suite", "smoke-v4", "--out", str(tmp_path / "x.json"), *argv])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_settings_validate_each_field(tmp_path: Path):
    ok = TuneSettings("aflsmc", "validation-noisy-v4", tmp_path / "a.json")
    assert ok.check() is ok and ok.storage_path == tmp_path / "a.optuna.db"
    for field, value, message in [
        ("trials", 0, "`trials`"),
        ("trials", True, "`trials`"),
        ("seed", -1, "`seed`"),
        ("threads", 2000, "`threads`"),
        ("estimator", "ekf", "`estimator`"),
    ]:
        bad = TuneSettings(**{**ok.__dict__, field: value})
        with pytest.raises(ValueError, match=message):
            bad.check()


def test_estimator_errors_name_the_field():
    with pytest.raises(
        ValueError, match=r"`estimator`.*unknown estimator kind \"kalmann\".*none, kalman, levant"
    ):
        baselines.make("aflsmc", estimator="kalmann")
    with pytest.raises(ValueError, match=r"`estimator\.measurement_noise_rad` = -1"):
        baselines.make("aflsmc", estimator={"kind": "kalman", "measurement_noise_rad": -1})
    with pytest.raises(ValueError, match=r"`estimator\.lipschitz` = nan: allowed a finite number"):
        baselines.make("smc", estimator={"kind": "levant", "lipschitz": float("nan")})
    with pytest.raises(ValueError, match=r"`k\[1\]` = inf"):
        baselines.make("smc", k=[0.3, float("inf"), 0.3])
    with pytest.raises(ValueError, match=r"`dead_zone\[0\]`"):
        baselines.make("aflsmc", dead_zone=-1.0)
    with pytest.raises(ValueError, match=r"`ki\[0\]`.*stable"):
        baselines.make("ctc", ki=1e9)


def test_tuned_presets_are_policies():
    tuned = [n for n in baselines.names() if "@" in n]
    assert "aflsmc@noisy" in tuned and "aflsmc@stress" in tuned
    policy = resolve_policy("aflsmc@noisy")
    assert isinstance(policy, BuiltinPolicy) and policy.name == "aflsmc@noisy" and not policy.gains
    ablation = resolve_policy('aflsmc@noisy@{"estimator": "none"}')
    assert ablation.name == "aflsmc@noisy" and ablation.gains == {"estimator": "none"}
    assert json.loads(baselines.resolve_spec("aflsmc@noisy").to_json())["estimator"]["kind"] == "kalman"
    with pytest.raises(ValueError, match="not a built-in controller or tuned preset"):
        resolve_policy("aflsmc@noisyy")
