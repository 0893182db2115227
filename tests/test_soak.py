"""Smoke test of the soak script (scripts/soak.py; the full 10^8-step run is not part of CI)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from spherical_gym import SCENARIO_PRESETS

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "soak.py"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, check=False
    )


def test_soak_smoke(tmp_path: Path):
    out = tmp_path / "soak.json"
    result = _run("--steps", "10000", "--num-envs", "64", "--out", str(out), "--sample-every", "0.001")
    assert result.returncode == 0, result.stderr
    record = json.loads(out.read_text())
    rows = record["scenarios"]
    assert [r["scenario"] for r in rows] == list(SCENARIO_PRESETS)
    # 2000 env-steps per preset in whole batch steps of 64 environments: 32 steps = 2048
    assert [r["env_steps"] for r in rows] == [2048] * len(SCENARIO_PRESETS)
    assert record["env_steps"] == 2048 * len(SCENARIO_PRESETS) and record["requested_steps"] == 10000
    assert record["nonfinite_values"] == 0
    assert all(r["nonfinite_obs"] == 0 and r["nonfinite_rewards"] == 0 for r in rows)
    assert all(r["steps_per_s"] > 0 for r in rows)
    assert 0 < record["rss_start_mib"] <= record["rss_max_sampled_mib"] <= record["rss_peak_mib"]
    assert len(record["samples"]) >= 3 and record["samples"][-1]["env_steps"] == record["env_steps"]
    assert len(record["load_average_start"]) == 3
    for scenario in SCENARIO_PRESETS:
        assert scenario in result.stdout
    assert "non-finite values: 0" in result.stdout


def test_soak_rejects_bad_arguments(tmp_path: Path):
    for args, message in [
        (["--steps", "0"], "--steps: expected an integer in [1, 2^53]"),
        (["--steps", "1.5"], "--steps: expected an integer"),
        (["--scenarios", "nominal,bogus"], "--scenarios: unknown ['bogus']"),
    ]:
        result = _run(*args, "--out", str(tmp_path / "x.json"))
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert not (tmp_path / "x.json").exists()
