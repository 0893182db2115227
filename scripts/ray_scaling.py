"""Measures the distributed leaderboard on a local Ray cluster (the numbers in docs/scaling.md).

    PYTHONPATH=py/python .venv-gym12/bin/python scripts/ray_scaling.py [--suite disturbed-v4] [--policies 8]

For one suite and N built-in policies (gain variants of smc, so nothing is cached), it times:
the local run (one process, 1 native thread per unit, the units one after another), the same
units on a fresh local Ray cluster of 1 and of 2 CPUs, and no-op tasks (the cost Ray adds per
unit, and what the driver spends per unit). It prints one JSON object, with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def _policies(n: int) -> list:
    from spherical_gym.evaluation.policies import BuiltinPolicy

    return [BuiltinPolicy("smc", {"k": [20.0 + i, 20.0 + i, 20.0 + i]}) for i in range(n)]


def _noop(x: int) -> int:
    return x


def main() -> None:
    """Runs the measurements and prints them as JSON."""
    import ray

    from spherical_gym.distributed import RayEvaluator
    from spherical_gym.evaluation.leaderboard import _evaluate_local, run_leaderboard
    from spherical_gym.evaluation.suites import get_suite

    parser = argparse.ArgumentParser()
    parser.add_argument("--suite", default="disturbed-v4")
    parser.add_argument("--policies", type=int, default=8)
    parser.add_argument("--noop", type=int, default=2000)
    args = parser.parse_args()
    suite = get_suite(args.suite)
    policies = _policies(args.policies)
    todo = [(p, suite) for p in policies]
    units = len(todo) * len(suite.groups())
    report: dict = {"suite": suite.name, "policies": len(policies), "units": units}
    report["load_before"] = os.getloadavg()

    t = time.perf_counter()
    local_runs, _ = _evaluate_local(todo, threads=1, figures=False, progress=False)
    report["local_s"] = time.perf_counter() - t

    for cpus in (1, 2):
        ray.init(num_cpus=cpus, include_dashboard=False, logging_level="warning")
        ray.get([ray.remote(_noop).remote(i) for i in range(cpus * 4)])  # start the workers
        t = time.perf_counter()
        runs, _ = RayEvaluator(threads=1)(todo, figures=False, progress=False)
        report[f"ray_{cpus}cpu_s"] = time.perf_counter() - t
        assert runs == local_runs, "Ray rows differ from the local rows"
        if cpus == 1:
            task = ray.remote(num_cpus=1)(_noop)
            t = time.perf_counter()
            refs = [task.remote(i) for i in range(args.noop)]
            report["driver_submit_ms_per_task"] = 1e3 * (time.perf_counter() - t) / args.noop
            ray.get(refs)
            report["noop_ms_per_task_1cpu"] = 1e3 * (time.perf_counter() - t) / args.noop
        ray.shutdown()

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        run_leaderboard(policies, [suite], out, threads=1, progress=False, figures=False)
        size = (out / "results.json").stat().st_size
        report["results_json_bytes"] = size
        report["results_json_bytes_per_episode"] = size / (len(policies) * len(suite.episodes))
    report["load_after"] = os.getloadavg()
    report["local_s_per_unit"] = report["local_s"] / units
    report["ray_overhead_s_per_unit"] = (report["ray_1cpu_s"] - report["local_s"]) / units
    report["speedup_2_vs_1"] = report["ray_1cpu_s"] / report["ray_2cpu_s"]
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
