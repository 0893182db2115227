"""The benchmark harness (quick mode), the NumPy reference plant and the native bench helpers."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import numpy as np
import pytest

from conftest import same_info
from spherical_gym import _native, plant
from spherical_gym.bench import evaluate_targets, format_report, run_benchmarks
from spherical_gym.numpy_plant import (
    NOMINAL_PARAMS,
    NumpyPlant,
    PlantArrays,
    acceleration,
    centrifugal_matrix,
    check_against_rust,
    coriolis_matrix,
    mass_matrix,
)

SECTIONS = (
    "single_env",
    "vector",
    "kernel",
    "sb3",
    "evaluation",
    "memory",
    "numpy_check",
    "profile",
    "targets",
)


def _numbers(value: Any) -> list[float]:
    if isinstance(value, bool):
        return []
    if isinstance(value, int | float):
        return [float(value)]
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in _numbers(v)]
    return []


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], dict[str, Any]]:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    returned = run_benchmarks(out, quick=True)
    return returned, json.loads(out.read_text(encoding="utf-8"))


def test_quick_harness_writes_every_section_with_finite_numbers(quick_report: Any) -> None:
    returned, written = quick_report
    for name in SECTIONS:
        assert name in written, name
        numbers = _numbers(written[name])
        assert numbers, name
        assert all(math.isfinite(x) for x in numbers), name
    assert written["settings"]["quick"] is True
    assert written["targets"].keys() == returned["targets"].keys()
    for target in written["targets"].values():
        assert isinstance(target["met"], bool)
    rows = written["vector"]["rows"]
    assert [r["n"] for r in rows] == [r["n"] for r in written["kernel"]["rows"]]
    for row in rows:
        for key in ("native_t1", "native_t2", "numpy", "numpy_closed_form"):
            assert row[key]["median"] > 0
    assert any("sync" in r for r in rows)
    check = written["numpy_check"]
    assert check["passed"] is True
    for case in ("nominal", "asymmetric_lag_unbalance_substeps2"):
        assert check[case]["variant"] == "general"
        assert check["closed_form"][case]["variant"] == "closed_form"
        for part in (check[case], check["closed_form"][case], check["variants"][case]):
            assert part["max_abs_diff_q_rad"] < 1e-12
    sources = {name: t["source"] for name, t in returned["targets"].items()}  # (the JSON sorts keys)
    assert [name for name, src in sources.items() if src == "issue 14"] == list(ISSUE_TARGETS)
    assert written["sb3"]["spherical_vec_env"]["steps_per_s"]["median"] > 0
    assert 0 < written["sb3"]["dummy_vec_env"]["env_share"]["median"] < 1
    assert written["memory"]["env_state_bytes"] == _native.env_state_bytes()


#: Issue 14's targets, in the report's order, with their thresholds.
ISSUE_TARGETS = {
    "native_vector_1t_vs_numpy_closed_form": (">=", 2.0),
    "kernel_1t_vs_numpy_closed_form": (">=", 5.0),
    "two_threads_vs_one_kernel": (">=", 1.8),
    "two_threads_vs_one_vector_env": (">=", 1.8),
    "single_env_step_vs_pendulum": ("<=", 0.25),
    "closed_loop_smc_episodes_per_s": (">=", 1000.0),
    "closed_loop_aflsmc_episodes_per_s": (">=", 400.0),
    "closed_loop_pid_episodes_per_s": (">=", 1000.0),
    "closed_loop_ctc_episodes_per_s": (">=", 1000.0),
    "rust_state_per_env": ("<=", 1024.0),
}


def _synthetic_report() -> dict[str, Any]:
    """A full-size report with made-up rates (env-steps/s), for the target arithmetic."""

    def m(x: float) -> dict[str, float]:
        return {"median": x}

    sizes = (1, 16, 256, 1024, 4096, 16384)
    rows, krows = [], []
    for n in sizes:
        row = {"n": n, "native_t1": m(1000.0), "native_t2": m(1900.0), "numpy": m(100.0)}
        row["numpy_closed_form"] = m(400.0)
        if n <= 1024:
            row["sync"] = m(10.0)
        rows.append(row)
        krows.append({"n": n, "kernel_t1": m(2100.0), "kernel_t2": m(3700.0 if n == 16384 else 4000.0)})
    controllers = {"smc": 1200.0, "aflsmc": 390.0, "pid": 1000.0, "ctc": 999.0}
    return {
        "settings": {"quick": False, "threads": [1, 2]},
        "vector": {"rows": rows},
        "kernel": {"rows": krows},
        "single_env": {"ratio_spherical_over_pendulum": 0.2},
        "evaluation": {
            "episode_s": 5.0,
            "steps_per_episode": 5000,
            "episodes_per_call": 16,
            "rows": [{"controller": c, "t1": m(r / 2), "t2": m(r)} for c, r in controllers.items()],
        },
        "memory": {"env_state_bytes": 1000, "rss_growth_beyond_outputs_bytes_per_env": 1100.0, "n": 16384},
    }


def test_targets_are_the_issues_against_the_closed_form_numpy_plant() -> None:
    targets = evaluate_targets(_synthetic_report())
    assert list(targets)[: len(ISSUE_TARGETS)] == list(ISSUE_TARGETS)
    for name, (op, threshold) in ISSUE_TARGETS.items():
        assert (targets[name]["op"], targets[name]["threshold"], targets[name]["source"]) == (
            op,
            threshold,
            "issue 14",
        ), name
    value = {name: t["value"] for name, t in targets.items()}
    met = {name: t["met"] for name, t in targets.items()}
    assert value["native_vector_1t_vs_numpy_closed_form"] == pytest.approx(2.5)  # 1000 / 400
    assert value["kernel_1t_vs_numpy_closed_form"] == pytest.approx(5.25)  # 2100 / 400
    assert value["kernel_1t_vs_numpy_general"] == pytest.approx(21.0)  # against the general plant
    # Two threads: the worst of N = 4096 (4000/2100) and 16384 (3700/2100), both named.
    assert value["two_threads_vs_one_kernel"] == pytest.approx(3700 / 2100)
    assert not met["two_threads_vs_one_kernel"]
    assert "4096" in targets["two_threads_vs_one_kernel"]["at"]
    assert "16384" in targets["two_threads_vs_one_kernel"]["at"]
    assert (
        value["two_threads_vs_one_vector_env"] == pytest.approx(1.9) and met["two_threads_vs_one_vector_env"]
    )
    assert met["single_env_step_vs_pendulum"]
    # Closed loop at 2 threads: 1000 is met (>=), 999 is not; AFLSMC has its own 400.
    assert met["closed_loop_smc_episodes_per_s"] and met["closed_loop_pid_episodes_per_s"]
    assert not met["closed_loop_ctc_episodes_per_s"] and not met["closed_loop_aflsmc_episodes_per_s"]
    assert "5-s episodes at 1000 Hz" in targets["closed_loop_smc_episodes_per_s"]["at"]
    # The Rust state meets 1 KiB while the stricter earlier row (with the RSS growth) does not.
    assert met["rust_state_per_env"] and not met["memory_per_env"]
    assert all(t["source"] == "earlier target" for name, t in targets.items() if name not in ISSUE_TARGETS)


def test_numpy_plant_agrees_with_rust_plant() -> None:
    check = check_against_rust(steps=1000, n=3, seed=4)
    assert check["passed"]
    assert check["max_abs_diff_q_rad"] < 1e-9
    assert check["saturated_fraction"] > 0  # the saturation is exercised


def test_numpy_plant_general_model_agrees_with_rust_plant() -> None:
    params = dict(NOMINAL_PARAMS)
    params.update(
        inertia={"ixx": 3e-3, "iyy": 5e-3, "izz": 2e-3},
        torque_gain=[0.9, 1.1, 1.0],
        actuator_lag_s=2e-3,
        unbalance_nm=0.002,
    )
    check = check_against_rust(steps=500, n=2, seed=5, params=params, substeps=3)
    assert check["passed"], check


def test_numpy_terms_match_native_terms(rng: np.random.Generator) -> None:
    q = rng.uniform(-1.0, 1.0, (16, 3))
    qd = rng.uniform(-5.0, 5.0, (16, 3))
    tau = rng.uniform(-1.0, 1.0, (16, 3))
    inertia = np.array([3e-3, 5e-3, 2e-3])
    np.testing.assert_allclose(mass_matrix(q, inertia), plant.mass_matrix(q, inertia), rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        coriolis_matrix(q, inertia), plant.coriolis_matrix(q, inertia), rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        centrifugal_matrix(q, inertia), plant.centrifugal_matrix(q, inertia), rtol=0, atol=1e-15
    )
    ideal = PlantArrays.from_params({**NOMINAL_PARAMS, "inertia": list(inertia)}, friction=False)
    np.testing.assert_allclose(
        acceleration(q, qd, tau, np.zeros_like(tau), ideal),
        plant.forward_dynamics(q, qd, tau, inertia),
        rtol=1e-12,
        atol=1e-9,
    )


def test_numpy_plant_per_plant_parameters_and_saturation() -> None:
    params = {**NOMINAL_PARAMS, "torque_limit_nm": np.array([[1.5, 1.5, 1.5], [0.5, 0.5, 0.5]])}
    p = NumpyPlant(2, params)
    p.step(np.full((2, 3), 3.0))
    assert p.qd[1, 0] < p.qd[0, 0]  # the second plant saturates lower
    assert np.all(np.isfinite(p.q))


def test_kernel_throughput_is_positive() -> None:
    config = _native.EnvConfig.preset("uncertain")
    for threads in (1, 2):
        rate = _native.kernel_throughput(config, 64, 20, threads)
        assert math.isfinite(rate) and rate > 0
    assert _native.kernel_throughput(config, 8, 5, 1, autoreset_mode="same_step", action_scale=0.0) > 0


def test_kernel_throughput_rejects_invalid_arguments() -> None:
    config = _native.EnvConfig.preset("nominal")
    with pytest.raises(ValueError, match="`n`"):
        _native.kernel_throughput(config, 0, 10)
    with pytest.raises(ValueError, match="`steps`"):
        _native.kernel_throughput(config, 4, 0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        _native.kernel_throughput(config, 4, 10, autoreset_mode="disabled")
    with pytest.raises(ValueError, match="action_scale"):
        _native.kernel_throughput(config, 4, 10, action_scale=2.0)


def test_hot_path_profile_reports_every_piece() -> None:
    prof = _native.hot_path_profile(_native.EnvConfig.preset("uncertain"), iters=500, repeats=3)
    for key in ("env_step", "rk4_advance", "dynamics_eval", "observation_encode"):
        assert prof[key] > 0
    assert prof["substeps"] == 1


def test_env_state_bytes_breakdown_is_consistent() -> None:
    parts = _native.env_state_breakdown()
    assert _native.env_state_bytes() == parts["total"] == parts["slot"] + parts["binding"]
    # A single environment is a lane group of one (its lanes, its record and a pointer to the
    # configuration), the batch's state per environment its record and its share of a group of
    # eight.
    assert parts["env"] <= 1024
    # Regression guard at the current layout: 1000 B (1016 B before the batch stored its
    # environments as lane groups; 1304 B before the environment kept only the
    # drawn values of its plant, one sensor memory, no copy of the ended episode's metrics, of the
    # applied torque or of the metrics' filter, and the slot no outcome row, and the binding read
    # the actions in place; 2160 B before the one-block generator,
    # env-core/src/rng.rs, the sensor copy in Env and the slot's copy of the final metrics; 1784 B
    # before the multi-sine kept only its draws, the slot its f32 outcome row and the batch its
    # same-step final observations beside the slots; 1400 B before the reference was sampled on
    # request and the metrics accumulator read its settings from the configuration;
    # docs/performance.md).
    assert _native.env_state_bytes() <= 1000


def test_env_state_bytes_meets_the_one_kib_target() -> None:
    assert _native.env_state_bytes() <= 1024


@pytest.mark.parametrize("scenario", ["nominal", "uncertain", "noisy", "stress"])
def test_vector_reset_info_is_what_add_info_builds(scenario: str, rng: np.random.Generator) -> None:
    # The vector env builds the true_params reset info column-wise (natively); it must equal
    # Gymnasium's _add_info over parse_true_params of each environment, bit for bit.
    from spherical_gym._common import parse_true_params
    from spherical_gym.vector import SphericalVectorEnv

    env = SphericalVectorEnv(num_envs=40, scenario=scenario)
    env.reset(seed=7)
    for p in (0.0, 0.05, 0.5, 1.0):
        mask = rng.random(40) < p
        reference: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            info = {"true_params": parse_true_params(env.native.true_params_json(int(i)))}
            reference = env._add_info(reference, info, int(i))
        same_info(reference, env._reset_info(mask))
        texts = [json.loads(env.native.true_params_json(int(i))) for i in np.flatnonzero(mask)]
        generic = env._stack_infos(
            [{"true_params": t} for t in texts], [int(i) for i in np.flatnonzero(mask)], lists_as_arrays=True
        )
        same_info(reference, generic)


def test_stack_infos_matches_add_info_on_irregular_infos() -> None:
    from spherical_gym.vector import SphericalVectorEnv

    env = SphericalVectorEnv(num_envs=6)
    infos = [
        {"a": 1.5, "b": {"c": np.arange(3.0), "d": "x", "e": 2}, "f": True},
        {"a": 2, "g": np.float32(1.0)},
        {"b": {"c": np.ones(3), "h": None}, "f": False},
    ]
    rows = [0, 3, 5]
    reference: dict[str, Any] = {}
    for i, info in zip(rows, infos, strict=True):
        reference = env._add_info(reference, info, i)
    same_info(reference, env._stack_infos(infos, rows))


def test_a_layer_below_the_noise_is_printed_as_such(quick_report: Any) -> None:
    # A layer of the step profile is a difference of two medians measured apart: a negative one
    # is printed as under the noise, not as a negative time (the JSON keeps the raw figure).
    _, written = quick_report
    report = copy.deepcopy(written)
    report["profile"]["per_step_ns"]["PyO3 binding"] = -55.0
    text = format_report(report)
    assert "| PyO3 binding | < noise (-55) |" in text
    assert "| PyO3 binding | -55 |" not in text


def test_targets_say_when_the_host_was_unsteady(quick_report: Any) -> None:
    # The synthetic medians carry no spread: every target reads as steady, nothing is added.
    steady = evaluate_targets(_synthetic_report())
    assert all(t["steady"] and t["spread"] is None and t["fastest"] is None for t in steady.values())
    # Repeats of the closed loop that halve (a shared guest slowed during the run): the median
    # misses 1000, the fastest repeats meet it, and the report says which one it is.
    report = _synthetic_report()
    smc = next(r for r in report["evaluation"]["rows"] if r["controller"] == "smc")
    smc["t2"] = {"median": 700.0, "min": 520.0, "max": 1100.0}
    kernel = next(r for r in report["kernel"]["rows"] if r["n"] == 1024)
    kernel["kernel_t1"] = {"median": 2100.0, "min": 2000.0, "max": 2200.0}
    targets = evaluate_targets(report)
    t = targets["closed_loop_smc_episodes_per_s"]
    assert (t["value"], t["met"], t["steady"]) == (700.0, False, False)
    assert t["spread"] == pytest.approx(1100 / 520)
    assert (t["fastest"], t["fastest_met"]) == (1100.0, True)
    # A spread within the bound (x1.1) is steady; its ratio's fastest figure is max over max.
    k = targets["kernel_1t_vs_numpy_closed_form"]
    assert k["steady"] and k["spread"] == pytest.approx(1.1) and k["fastest"] is None
    # The table marks the unsteady figure and the report ends with the warning naming it.
    _, written = quick_report
    full = copy.deepcopy(written)
    full["targets"] = targets
    text = format_report(full)
    assert "| x2.12 UNSTEADY, fastest repeats 1.1e+03 (met) |" in text
    assert "UNSTEADY HOST: the repeats of 1 of these figures" in text
    assert "(closed_loop_smc_episodes_per_s)" in text
    full["targets"] = steady
    assert "UNSTEADY" not in format_report(full)


def test_two_thread_targets_say_when_the_host_gave_no_second_core(quick_report: Any) -> None:
    # The host's parallel capacity probed between the repeats: 1.1 (the two vCPUs shared a core)
    # at N = 4096 and during the closed loop, 1.95 at N = 16384.
    report = _synthetic_report()
    for row in report["kernel"]["rows"] + report["vector"]["rows"]:
        row["host_parallel_capacity"] = {"median": 1.1 if row["n"] == 4096 else 1.95}
    report["evaluation"]["host_parallel_capacity"] = {"median": 1.1}
    targets = evaluate_targets(report)
    # The worst kernel ratio is at N = 16384 (3700/2100): the host gave that one two cores.
    kernel = targets["two_threads_vs_one_kernel"]
    assert (kernel["host_capacity"], kernel["host_limited"]) == (1.95, False)
    # The vector env's ratios are equal at both N: the first (4096) is the worst, on a shared core.
    vector = targets["two_threads_vs_one_vector_env"]
    assert (vector["host_capacity"], vector["host_limited"]) == (1.1, True)
    smc = targets["closed_loop_smc_episodes_per_s"]
    assert smc["host_limited"] and smc["met"]  # met stays the median's
    assert targets["kernel_1t_vs_numpy_closed_form"]["host_capacity"] is None
    _, written = quick_report
    full = copy.deepcopy(written)
    full["targets"] = targets
    text = format_report(full)
    assert "HOST SHARED: while 5 two-thread figures were measured" in text
    assert "x1.10 (two_threads_vs_one_vector_env)" in text and "(two_threads_vs_one_kernel)" not in text
    assert "| host capacity x1.10 |" in text
    full["targets"] = evaluate_targets(_synthetic_report())
    assert "HOST SHARED" not in format_report(full)


def test_parallel_capacity_names_its_bad_arguments() -> None:
    assert 0.0 < _native.parallel_capacity(2, 100_000) < 6.0
    with pytest.raises(ValueError, match="threads"):
        _native.parallel_capacity(0)
    with pytest.raises(ValueError, match="rounds"):
        _native.parallel_capacity(2, 0)
