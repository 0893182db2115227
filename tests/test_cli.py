"""The ``spherical-gym`` command line at the user's level: what a policy may bring to a suite,
VecNormalize statistics, concurrent leaderboard runs, one-line errors and file modes.

Each failure case asserts the exit status and that stderr is exactly one line naming the field.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from spherical_gym.cli import main
from spherical_gym.evaluation import io as eval_io
from spherical_gym.evaluation import policies as eval_policies
from spherical_gym.evaluation.policies import resolve_policy

CLI = str(Path(sys.executable).with_name("spherical-gym"))
REPO = Path(__file__).resolve().parents[1]


def _one_line(text: str) -> str:
    lines = text.strip("\n").splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{text}"
    return lines[0]


def _evaluate(policy: str, out: Path, *extra: str) -> list[str]:
    """``evaluate`` on smoke-v4, trusting pickles (the models these tests make are their own)."""
    argv = ["evaluate", "--suite", "smoke-v4", "--policy", policy, "--out", str(out), "--quiet"]
    return [*argv, "--trust-pickle", *extra]


def _fails(capsys, argv: list[str], *needles: str) -> str:
    """Runs the CLI in-process; asserts exit status 2 and one stderr line containing every needle."""
    assert main(argv) == 2
    # The per-file warnings of --trust-pickle come before the error (tests of them: test_policy_format.py).
    err = capsys.readouterr().err
    line = _one_line("\n".join(x for x in err.splitlines() if ": warning: unpickling " not in x))
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    return line


@pytest.fixture(scope="module")
def trained_model(tmp_path_factory) -> Path:
    """A tiny PPO model saved by the training code: ``m.zip``, ``m_vecnormalize.pkl``, ``m.json``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from spherical_gym.sb3 import SphericalVecEnv
    from spherical_gym.training import TrainConfig
    from spherical_gym.training.train import _save

    cfg = TrainConfig(name="tiny", algo="ppo", total_timesteps=16, num_envs=2, env={"scenario": "uncertain"})
    venv = VecNormalize(SphericalVecEnv(num_envs=2, scenario="uncertain", seed=0))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    venv.reset()
    for _ in range(20):  # statistics that differ from the identity
        venv.step(np.full((2, 3), 0.5, dtype=np.float32))
    stem = tmp_path_factory.mktemp("model") / "m"
    _save(model, venv, stem, cfg)
    return stem.with_suffix(".zip")


def _model_copy(trained_model: Path, tmp_path: Path, sidecar=..., stats: bool | bytes = True) -> Path:
    """A copy of the tiny model with the sidecar replaced (``...``: keep the trained one, ``None``:
    none, dict/list/str: written as JSON) and the statistics kept, removed or replaced by bytes."""
    model = tmp_path / "model" / "m.zip"
    model.parent.mkdir(parents=True)
    shutil.copy(trained_model, model)
    if stats is True:
        shutil.copy(trained_model.with_name("m_vecnormalize.pkl"), model.with_name("m_vecnormalize.pkl"))
    elif isinstance(stats, bytes):
        model.with_name("m_vecnormalize.pkl").write_bytes(stats)
    if sidecar is ...:
        shutil.copy(trained_model.with_suffix(".json"), model.with_suffix(".json"))
    elif sidecar is not None:
        model.with_suffix(".json").write_text(json.dumps(sidecar))
    return model


# 1. What a policy may bring: the suite defines the environment.


def test_training_sidecar_records_normalization(trained_model: Path):
    meta = json.loads(trained_model.with_suffix(".json").read_text())
    assert meta["vecnormalize"] is True
    assert meta["env_options"] == {} and meta["action_repeat"] == 1


@pytest.mark.parametrize(
    "env_options, named",
    [
        ({"trajectory": "constant", "horizon": 50}, "horizon"),
        ({"scenario": "nominal"}, "scenario"),
        ({"overrides": {"plant": {"torque_limit_nm": [9, 9, 9]}}}, "overrides"),
        ({"action_mode": "residual", "dt": 0.002}, "dt"),
    ],
)
def test_sidecar_cannot_change_the_suite_environment(
    trained_model: Path, tmp_path: Path, capsys, env_options: dict, named: str
):
    model = _model_copy(trained_model, tmp_path, sidecar={"env_options": env_options, "vecnormalize": True})
    line = _fails(capsys, _evaluate(str(model), tmp_path / "out"), named, "env_options")
    for allowed in eval_policies.POLICY_ENV_OPTIONS:
        assert allowed in line, "the message lists the allowed keys"
    assert not (tmp_path / "out" / "results.json").exists()


def test_sidecar_with_protocol_options_is_evaluated(trained_model: Path, tmp_path: Path):
    options = {"action_mode": "residual", "residual_controller": "aflsmc", "residual_scale": 0.2}
    sidecar = {"env_options": options, "action_repeat": 10, "vecnormalize": True}
    model = _model_copy(trained_model, tmp_path, sidecar=sidecar)
    assert main(_evaluate(str(model), tmp_path / "out", "--no-figures")) == 0
    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    (desc,) = doc["policies"].values()
    assert desc["env_options"] == options and desc["action_repeat"] == 10 and desc["vecnormalize"]
    assert [r["suite_digest"] for r in doc["runs"]] == [doc["suites"]["smoke-v4"]["digest"]]


@pytest.mark.parametrize(
    "sidecar, needles",
    [
        ([1, 2], ("JSON object", "list")),
        ("residual", ("JSON object", "str")),
        ({"env_options": ["action_mode"], "vecnormalize": True}, ("env_options", "JSON object")),
        ({"action_repeat": 0, "vecnormalize": True}, ("action_repeat", "[1, 1000]")),
        ({"action_repeat": 1001, "vecnormalize": True}, ("action_repeat", "[1, 1000]")),
        ({"action_repeat": 2.5, "vecnormalize": True}, ("action_repeat", "[1, 1000]")),
        ({"action_repeat": "10", "vecnormalize": True}, ("action_repeat", "[1, 1000]")),
        ({"action_repeat": True, "vecnormalize": True}, ("action_repeat", "[1, 1000]")),
        ({"vecnormalize": "yes"}, ("vecnormalize", "true or false")),
        ({"env_options": {"action_mode": "bogus"}, "vecnormalize": True}, ("action_mode", "bogus")),
        ({"env_options": {"residual_scale": 0.5}, "vecnormalize": True}, ("residual_scale",)),
        ({"horizon": 50, "vecnormalize": True}, ("horizon", "env_options", "action_repeat")),
    ],
)
def test_bad_sidecar_is_one_clear_line(trained_model: Path, tmp_path: Path, capsys, sidecar, needles):
    model = _model_copy(trained_model, tmp_path, sidecar=sidecar)
    _fails(capsys, _evaluate(str(model), tmp_path / "out"), "m.json", *needles)


def test_callable_env_options_cannot_change_the_suite_environment(tmp_path: Path, capsys, monkeypatch):
    (tmp_path / "sneaky_policy.py").write_text(
        textwrap.dedent(
            """
            import numpy as np

            class Short:
                env_options = {"horizon": 50, "action_mode": "residual"}

                def predict(self, obs, state=None, episode_start=None, deterministic=True):
                    return np.zeros((obs.shape[0], 3), np.float32), None

            class Residual(Short):
                env_options = {"action_mode": "residual", "residual_controller": "smc"}
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    _fails(capsys, _evaluate("sneaky_policy:Short", tmp_path / "out"), "horizon", "action_mode")
    assert main(_evaluate("sneaky_policy:Residual", tmp_path / "ok", "--no-figures")) == 0


def test_evaluation_refuses_env_options_set_behind_the_resolver(tmp_path: Path, monkeypatch):
    from spherical_gym.evaluation.runner import evaluate_policy, record_trace
    from spherical_gym.evaluation.suites import get_suite

    (tmp_path / "zero_policy.py").write_text(
        "import numpy as np\n\ndef zero(obs):\n    return np.zeros((obs.shape[0], 3), np.float32)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    policy = resolve_policy("zero_policy:zero")
    policy.env_options = {"horizon": 10}
    suite = get_suite("smoke-v4")
    with pytest.raises(ValueError, match="horizon"):
        evaluate_policy(policy, suite)
    with pytest.raises(ValueError, match="horizon"):
        record_trace(policy, suite, suite.episodes[0])


# 2. VecNormalize statistics.


def test_missing_statistics_of_a_normalized_model_is_an_error(trained_model: Path, tmp_path: Path, capsys):
    model = _model_copy(trained_model, tmp_path, stats=False)
    _fails(capsys, _evaluate(str(model), tmp_path / "out"), "VecNormalize", "--no-normalization")
    assert not (tmp_path / "out" / "results.json").exists()


def test_missing_statistics_without_sidecar_is_an_error(trained_model: Path, tmp_path: Path, capsys):
    model = _model_copy(trained_model, tmp_path, sidecar=None, stats=False)
    _fails(capsys, _evaluate(str(model), tmp_path / "out"), "VecNormalize", "--no-normalization")


def test_no_normalization_flag_evaluates_on_raw_observations(trained_model: Path, tmp_path: Path):
    model = _model_copy(trained_model, tmp_path, stats=False)
    assert main(_evaluate(str(model), tmp_path / "out", "--no-figures", "--no-normalization")) == 0
    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    (pid, desc) = next(iter(doc["policies"].items()))
    assert not desc["vecnormalize"] and desc["vecnormalize_skipped"]
    assert "unnormalized" in desc["label"] and pid.endswith(":unnormalized")
    # With the statistics present, the flag still skips them, under a different identity.
    normalized = _model_copy(trained_model, tmp_path / "b")
    raw = resolve_policy(str(normalized), normalization=False, trust_pickle=True)
    applied = resolve_policy(str(normalized), trust_pickle=True)
    assert raw.vecnormalize is None and applied.vecnormalize is not None and raw.id != applied.id
    obs = np.full((2, 26), 3.0, dtype=np.float32)
    start = np.ones(2, dtype=bool)
    assert not np.array_equal(raw.act(obs, start), applied.act(obs, start))
    assert (
        main(
            [
                "leaderboard",
                "--suite",
                "smoke-v4",
                "--policy",
                str(model),
                "--out",
                str(tmp_path / "board"),
                "--quiet",
                "--no-figures",
                "--no-normalization",
                "--trust-pickle",
            ]
        )
        == 0
    )


def test_sidecar_saying_unnormalized_needs_no_statistics(trained_model: Path, tmp_path: Path):
    model = _model_copy(trained_model, tmp_path, sidecar={"vecnormalize": False}, stats=False)
    policy = resolve_policy(str(model), trust_pickle=True)
    assert policy.vecnormalize is None and policy.describe()["vecnormalize"] is False


@pytest.mark.parametrize(
    "stats, needles",
    [
        (b"not a pickle at all", ("m_vecnormalize.pkl", "VecNormalize")),
        (b"", ("m_vecnormalize.pkl", "VecNormalize")),
        (pickle.dumps({"obs_rms": [0.0] * 26}), ("m_vecnormalize.pkl", "dict")),
    ],
)
def test_corrupt_or_wrong_statistics_are_one_line(
    trained_model: Path, tmp_path: Path, capsys, stats, needles
):
    model = _model_copy(trained_model, tmp_path, stats=stats)
    _fails(capsys, _evaluate(str(model), tmp_path / "out"), *needles)


def test_shipped_models_load_with_their_statistics():
    for path in sorted((REPO / "training" / "models").glob("*.zip")):
        meta = json.loads(path.with_suffix(".json").read_text())
        assert meta["vecnormalize"] is True, path
        policy = resolve_policy(str(path), trust_pickle=True)
        assert policy.vecnormalize is not None, path
        assert policy.env_options == meta["env_options"]


# 3. Concurrent leaderboard runs into one --out.


_SLOW_POLICY = '''
"""A policy that, on its first call, signals that it started and waits for a go file."""
import os
import time
from pathlib import Path

import numpy as np

SIGNALS = Path(os.environ["SG_TEST_SIGNALS"])


def slow(obs):
    started = SIGNALS / "started"
    if not started.exists():
        started.touch()
        deadline = time.monotonic() + 120
        while not (SIGNALS / "go").exists():
            if time.monotonic() > deadline:
                raise SystemExit("no go signal")
            time.sleep(0.05)
    return np.zeros((obs.shape[0], 3), np.float32)


def interrupt(obs):
    import signal
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(30)
'''


def _env_with(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "sg_slow_policy.py").write_text(_SLOW_POLICY)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    env["SG_TEST_SIGNALS"] = str(tmp_path)
    return env


def test_two_concurrent_leaderboard_runs_keep_every_row(tmp_path: Path):
    out = tmp_path / "board"
    env = _env_with(tmp_path)
    board = [CLI, "leaderboard", "--suite", "smoke-v4", "--out", str(out), "--quiet"]
    first = subprocess.Popen(
        [*board, "--policy", "sg_slow_policy:slow"], env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "started").exists():
            assert first.poll() is None, first.communicate()[1]
            assert time.monotonic() < deadline, "the first run never started evaluating"
            time.sleep(0.05)
        # The first run has read the (empty) results and is evaluating: the second runs to the end.
        second = subprocess.run(
            [*board, "--policy", "smc", "--policy", "pid"], env=env, capture_output=True, text=True
        )
        assert second.returncode == 0, second.stderr
        (tmp_path / "go").touch()
        _, err = first.communicate(timeout=120)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
    doc = json.loads((out / "results.json").read_text())
    labels = {doc["policies"][r["policy"]]["label"] for r in doc["runs"]}
    assert labels == {"slow", "smc", "pid"}
    assert len((out / "results.csv").read_text().strip().splitlines()) == 1 + 3 * 2
    table = (out / "leaderboard.md").read_text()
    assert all(f"| {label} |" in table for label in labels)
    with np.load(out / "traces.npz") as traces:
        assert {k.rpartition("/")[0] for k in traces.files} == {
            f"{r['policy']}|smoke-v4" for r in doc["runs"]
        }
    figures = {p.name for p in (out / "figures").glob("*.png")}
    assert {"tracking_slow.png", "tracking_smc.png", "tracking_pid.png", "metrics.png"} <= figures


def _board(out: Path, *policies: str, figures: bool = True) -> None:
    argv = ["leaderboard", "--suite", "smoke-v4", "--out", str(out), "--quiet"]
    for p in policies:
        argv += ["--policy", p]
    assert main(argv + ([] if figures else ["--no-figures"])) == 0


def _age_row(out: Path, label: str) -> None:
    """Marks one row as computed on an older definition of its suite (another suite digest)."""
    path = out / "results.json"
    doc = json.loads(path.read_text())
    for run in doc["runs"]:
        if doc["policies"][run["policy"]]["label"] == label:
            run["suite_digest"] = "0123456789abcdef"
    path.write_text(json.dumps(doc))


def test_superseded_and_stale_rows_leave_no_figures_or_traces(tmp_path: Path):
    out = tmp_path / "board"
    _board(out, "smc", "pid")
    assert {"tracking_smc.png", "tracking_pid.png"} <= {p.name for p in (out / "figures").iterdir()}
    # A pid row from an older suite definition is not a row of the current suite: dropped, with its
    # trace and its figure, even though this run does not name pid.
    _age_row(out, "pid")
    _board(out, "smc")
    doc = json.loads((out / "results.json").read_text())
    assert [doc["policies"][r["policy"]]["label"] for r in doc["runs"]] == ["smc"]
    with np.load(out / "traces.npz") as traces:
        assert {k.rpartition("/")[0] for k in traces.files} == {"builtin:smc|smoke-v4"}
    figures = {p.name for p in (out / "figures").iterdir()}
    assert "tracking_pid.png" not in figures and "tracking_smc.png" in figures
    # smc re-evaluated without figures: its old trace and every figure showing the old row go.
    _age_row(out, "smc")
    _board(out, "smc", figures=False)
    assert not (out / "traces.npz").exists()
    assert not list((out / "figures").glob("*.png"))
    assert main(["plot", "--out", str(out)]) == 0
    assert {p.name for p in (out / "figures").iterdir()} == {"metrics.png", "rmse_distribution.png"}


def test_out_is_locked_while_results_are_merged(tmp_path: Path):
    from filelock import FileLock

    from spherical_gym.evaluation import leaderboard

    out = tmp_path / "board"
    out.mkdir()
    with FileLock(str(out / leaderboard.LOCK_NAME)):
        with pytest.raises(ValueError, match="lock"):
            leaderboard.run_leaderboard(
                [resolve_policy("smc")],
                [leaderboard.get_suite("smoke-v4")],
                out,
                progress=False,
                figures=False,
                lock_timeout_s=0.2,
            )


# 4. Errors, not tracebacks.


@pytest.mark.parametrize("value", ["-1", "1025", "two", "1.5"])
def test_threads_out_of_range_is_one_line(tmp_path: Path, capsys, value: str):
    with pytest.raises(SystemExit) as exit_info:
        main(
            ["evaluate", "--policy", "smc", "--suite", "smoke-v4", "--out", str(tmp_path), "--threads", value]
        )
    assert exit_info.value.code == 2
    line = _one_line(capsys.readouterr().err)
    assert "--threads" in line and "[0, 1024]" in line


def test_threads_minus_one_in_a_real_process(tmp_path: Path):
    run = subprocess.run(
        [CLI, "leaderboard", "--suite", "smoke-v4", "--threads", "-1", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2
    assert "--threads" in _one_line(run.stderr) and "Traceback" not in run.stderr


def test_out_naming_a_file_is_one_line(tmp_path: Path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("mine")
    with pytest.raises(SystemExit) as exit_info:
        main(["leaderboard", "--suite", "smoke-v4", "--policy", "smc", "--out", str(target)])
    assert exit_info.value.code == 2
    line = _one_line(capsys.readouterr().err)
    assert "--out" in line and "results.txt" in line and "not a directory" in line
    assert target.read_text() == "mine"


def test_out_naming_a_file_from_the_library(tmp_path: Path):
    from spherical_gym.evaluation.leaderboard import get_suite, run_leaderboard

    target = tmp_path / "results.txt"
    target.write_text("mine")
    with pytest.raises(ValueError, match="not a directory"):
        run_leaderboard([resolve_policy("smc")], [get_suite("smoke-v4")], target, progress=False)


@pytest.mark.parametrize("suite", ["", " , ", ","])
def test_empty_suite_is_one_line(tmp_path: Path, capsys, suite: str):
    _fails(capsys, ["leaderboard", "--suite", suite, "--out", str(tmp_path / "o")], "--suite", "empty")
    assert not (tmp_path / "o").exists()


def test_directory_as_policy_is_named(tmp_path: Path, capsys):
    line = _fails(capsys, _evaluate(str(REPO / "training" / "models"), tmp_path / "o"), "is a directory")
    assert ".zip" in line, "the message says what to give instead"


def test_non_zip_file_as_policy_is_named(tmp_path: Path, capsys):
    bad = tmp_path / "model.pkl"
    bad.write_bytes(b"\x80\x04N.")
    _fails(capsys, _evaluate(str(bad), tmp_path / "o"), "model.pkl", ".zip")


def test_duplicate_policies_are_evaluated_and_reported_once(tmp_path: Path, capsys):
    out = tmp_path / "board"
    argv = ["leaderboard", "--suite", "smoke-v4", "--out", str(out), "--no-figures"]
    assert main([*argv, "--policy", "smc", "--policy", "pid", "--policy", "smc", "--policy", "smc@{}"]) == 0
    captured = capsys.readouterr()
    notices = [line for line in captured.err.splitlines() if "note:" in line]
    assert notices == [
        "spherical-gym leaderboard: note: policy smc given 3 times (as smc, smc@{}): evaluated once"
    ]
    assert "(2 runs evaluated, 0 cached)" in captured.out
    doc = json.loads((out / "results.json").read_text())
    assert sorted(doc["policies"][r["policy"]]["label"] for r in doc["runs"]) == ["pid", "smc"]
    assert captured.out.count("| smoke-v4 |") == 2
    assert (
        main(["evaluate", "--suite", "smoke-v4, smoke-v4", "--policy", "smc", "--out", str(out), "--quiet"])
        == 0
    )
    assert _one_line(capsys.readouterr().err) == (
        "spherical-gym evaluate: note: suite smoke-v4 given 2 times: evaluated once"
    )


def test_broken_pipe_is_quiet():
    proc = subprocess.Popen([CLI, "suites", "--all"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # like `| head -1` that has already exited: every write fails
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 141
    assert err == b""


def _default_sigint() -> None:
    # A test run started in the background of a non-interactive shell (`make test &`, nohup)
    # inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler: the child
    # must start with the disposition of an interactive terminal, whatever the runner's.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_is_exit_130_and_one_line(tmp_path: Path):
    run = subprocess.run(
        [CLI, *_evaluate("sg_slow_policy:interrupt", tmp_path / "out")],
        env=_env_with(tmp_path),
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_default_sigint,
    )
    assert run.returncode == 130
    assert "interrupted" in _one_line(run.stderr)
    assert not (tmp_path / "out" / "results.json").exists()


def test_keyboard_interrupt_in_process(monkeypatch, capsys):
    from spherical_gym import cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_cmd_suites", interrupted)
    assert main(["suites"]) == 130
    assert _one_line(capsys.readouterr().err) == "spherical-gym suites: interrupted"


def test_unexpected_errors_keep_their_traceback(monkeypatch):
    from spherical_gym import cli

    def bug(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "_cmd_suites", bug)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["suites"])


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["train", "ppo", "--timesteps", "0"], "--timesteps"),
        (["train", "ppo", "--seed", "-3"], "--seed"),
        (["bogus-command"], "invalid choice"),
        (["evaluate", "--suite", "smoke-v4"], "--policy"),
    ],
)
def test_usage_errors_are_one_line(capsys, argv: list[str], needle: str):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert needle in _one_line(capsys.readouterr().err)


# 5. Output files honour the umask.


def _modes(root: Path) -> dict[str, int]:
    return {
        str(p.relative_to(root)): stat.S_IMODE(p.stat().st_mode)
        for p in root.rglob("*")
        if p.is_file() and not p.name.startswith(".")
    }


@pytest.fixture
def umask():
    """Sets the process umask for one test and restores it."""
    saved = os.umask(0o022)
    os.umask(saved)
    yield lambda value: os.umask(value)
    os.umask(saved)


def test_leaderboard_outputs_honour_the_umask(tmp_path: Path, umask):
    umask(0o022)
    out = tmp_path / "board"
    _board(out, "smc")
    modes = _modes(out)
    expected = {"results.json", "results.csv", "leaderboard.md", "traces.npz", "figures/metrics.png"}
    assert expected <= set(modes)
    assert set(modes.values()) == {0o644}, modes


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664), (0o027, 0o640)])
def test_atomic_write_honours_the_umask(tmp_path: Path, umask, mask: int, mode: int):
    umask(mask)
    eval_io.atomic_write_json(tmp_path / "a.json", {"x": 1})
    eval_io.atomic_write(tmp_path / "b.bin", lambda fh: fh.write(b"x"), mode="wb")
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == mode
    assert stat.S_IMODE((tmp_path / "b.bin").stat().st_mode) == mode
    assert json.loads((tmp_path / "a.json").read_text()) == {"x": 1}
    assert not list(tmp_path.glob(".*.tmp"))
