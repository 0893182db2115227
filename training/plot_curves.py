"""Learning curves of training runs: validation score and rmse against timesteps.

    python -m training.plot_curves runs/ppo runs/sac runs/residual_sac_aflsmc --out docs/learning_curves.png

Reference lines show the reference controllers' scores on the same validation suite.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def read_curve(run: Path) -> tuple[list[int], list[float], list[float]]:
    """(timesteps, score, rmse) of a run's validation.csv."""
    rows = list(csv.DictReader(open(run / "validation.csv")))
    return (
        [int(r["timesteps"]) for r in rows],
        [float(r["score"]) for r in rows],
        [float(r["rmse_deg"]) for r in rows],
    )


def reference_scores(suite_name: str, names: list[str]) -> dict[str, float]:
    """Scores of built-in controllers on a (validation) suite, from the Rust closed loop."""
    from spherical_gym.evaluation.policies import BuiltinPolicy
    from spherical_gym.evaluation.report import aggregate
    from spherical_gym.evaluation.runner import evaluate_policy
    from spherical_gym.evaluation.suites import get_suite

    suite = get_suite(suite_name)
    return {n: aggregate(n, suite.name, evaluate_policy(BuiltinPolicy(n), suite)).score for n in names}


def main(argv: list[str] | None = None) -> int:
    """Draws the learning curves of the given run directories into one PNG."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/learning_curves.png"))
    parser.add_argument("--suite", default="validation-disturbed-v1")
    parser.add_argument("--reference", nargs="*", default=["smc", "aflsmc", "pid"])
    args = parser.parse_args(argv)
    fig, (ax_score, ax_rmse) = plt.subplots(1, 2, figsize=(13, 4.5))
    for run in args.runs:
        steps, score, rmse = read_curve(run)
        ax_score.plot(steps, score, marker="o", ms=3, label=run.name)
        ax_rmse.plot(steps, rmse, marker="o", ms=3, label=run.name)
    for i, (name, value) in enumerate(reference_scores(args.suite, args.reference).items()):
        ax_score.axhline(value, ls="--", lw=1, color=f"C{len(args.runs) + i}", label=f"{name} (reference)")
    for ax, label in ((ax_score, "validation score (lower is better)"), (ax_rmse, "validation rmse [°]")):
        ax.set_yscale("log")
        ax.set_xlabel("timesteps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    ax_score.legend(fontsize=8)
    fig.suptitle(f"Learning curves on {args.suite}")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
