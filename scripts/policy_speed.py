"""Times the shipped PPO on a 32-episode suite through both paths (issue 15's target: the
safetensors path at least 3x faster than the zip path, with the same rmse to 2 %).

``python scripts/policy_speed.py [--suite disturbed-v4] [--repeats 3] [--threads 0]``: for each
path, the median over repeats of (a) loading the policy and (b) ``evaluate_policy`` on the suite,
interleaved (zip, safetensors, zip, ...), and the mean rmse of each path. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from spherical_gym.evaluation.policies import SafetensorsPolicy, SB3Policy
from spherical_gym.evaluation.runner import evaluate_policy
from spherical_gym.evaluation.suites import get_suite

MODELS = Path(__file__).resolve().parents[1] / "training" / "models"


def main() -> None:
    """Runs the comparison and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--suite", default="disturbed-v4")
    parser.add_argument("--model", default="ppo")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0)
    args = parser.parse_args()
    suite = get_suite(args.suite)
    makers = {
        "zip": lambda: SB3Policy(MODELS / f"{args.model}.zip"),
        "safetensors": lambda: SafetensorsPolicy(MODELS / f"{args.model}.safetensors"),
    }
    times: dict[str, dict[str, list[float]]] = {k: {"load_s": [], "evaluate_s": []} for k in makers}
    rmse: dict[str, float] = {}
    load_start = os.getloadavg()[0]
    for _ in range(args.repeats):
        for name, make in makers.items():
            t0 = time.perf_counter()
            policy = make()
            t1 = time.perf_counter()
            rows = evaluate_policy(policy, suite, threads=args.threads)
            t2 = time.perf_counter()
            times[name]["load_s"].append(t1 - t0)
            times[name]["evaluate_s"].append(t2 - t1)
            rmse[name] = float(np.mean([r["rmse_deg"] for r in rows]))
    med = {n: {k: statistics.median(v) for k, v in t.items()} for n, t in times.items()}
    report = {
        "suite": suite.name,
        "episodes": len(suite.episodes),
        "model": args.model,
        "threads": args.threads,
        "nproc": os.cpu_count(),
        "loadavg_start_end": [round(load_start, 2), round(os.getloadavg()[0], 2)],
        "median": med,
        "speedup_evaluate": med["zip"]["evaluate_s"] / med["safetensors"]["evaluate_s"],
        "speedup_load_and_evaluate": sum(med["zip"].values()) / sum(med["safetensors"].values()),
        "mean_rmse_deg": rmse,
        "rmse_rel_diff": abs(rmse["zip"] - rmse["safetensors"]) / rmse["zip"],
        "samples": times,
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
