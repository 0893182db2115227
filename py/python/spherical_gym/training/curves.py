"""Learning curves of training runs: validation score and rmse against timesteps.

    python -m spherical_gym.training.curves runs/ppo runs/sac runs/residual_sac_aflsmc \
        --out docs/learning_curves.png

Reference lines show the reference controllers' scores on the same validation suite.
matplotlib is imported when a figure is drawn.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main", "plot_curves", "read_curve", "reference_scores"]

#: The suite of the reference lines (the shipped recipes' validation suite).
DEFAULT_SUITE = "validation-disturbed-v4"


def read_curve(run: Path) -> tuple[list[int], list[float], list[float]]:
    """(timesteps, score, rmse) of a run's ``validation.csv``.

    A run that started with imitation (``imitation.csv``, :mod:`spherical_gym.training.imitation`)
    starts with its DAgger iterations, at the environment steps they took; the validations of the
    reinforcement-learning phase follow, their timesteps counted after those steps.
    """
    steps: list[int] = []
    score: list[float] = []
    rmse: list[float] = []
    offset = 0
    if (run / "imitation.csv").exists():
        with open(run / "imitation.csv", newline="") as fh:
            for r in csv.DictReader(fh):
                steps.append(int(r["env_steps"]))
                score.append(float(r["score"]))
                rmse.append(float(r["rmse_deg"]))
        offset = steps[-1] if steps else 0
    with open(run / "validation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        steps.append(offset + int(r["timesteps"]))
        score.append(float(r["score"]))
        rmse.append(float(r["rmse_deg"]))
    return steps, score, rmse


def reference_scores(suite_name: str, names: Sequence[str]) -> dict[str, float]:
    """Scores of built-in controllers on a (validation) suite, from the Rust closed loop."""
    from spherical_gym.evaluation.policies import BuiltinPolicy
    from spherical_gym.evaluation.report import aggregate
    from spherical_gym.evaluation.runner import evaluate_policy
    from spherical_gym.evaluation.suites import get_suite

    suite = get_suite(suite_name)
    return {n: aggregate(n, suite.name, evaluate_policy(BuiltinPolicy(n), suite)).score for n in names}


def plot_curves(
    runs: Sequence[Path],
    out: Path,
    suite: str = DEFAULT_SUITE,
    reference: Sequence[str] = ("smc", "aflsmc", "pid"),
) -> Path:
    """Draws the learning curves of run directories ``runs`` into the PNG ``out``; returns ``out``.

    Args:
        runs: run directories, each with a ``validation.csv``.
        out: the PNG to write (its directory is created).
        suite: the validation suite of the reference lines.
        reference: built-in controllers drawn as dashed reference lines.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.5))
    ax_score, ax_rmse = fig.subplots(1, 2)
    for run in runs:
        steps, score, rmse = read_curve(run)
        ax_score.plot(steps, score, marker="o", ms=3, label=run.name)
        ax_rmse.plot(steps, rmse, marker="o", ms=3, label=run.name)
    for i, (name, value) in enumerate(reference_scores(suite, reference).items()):
        ax_score.axhline(value, ls="--", lw=1, color=f"C{len(runs) + i}", label=f"{name} (reference)")
    for ax, label in ((ax_score, "validation score (lower is better)"), (ax_rmse, "validation rmse [°]")):
        ax.set_yscale("log")
        # Runs of a few hundred thousand and of tens of millions of steps on one axis.
        ax.set_xscale("symlog", linthresh=1e4)
        ax.set_xlim(left=0)
        ax.set_xlabel("timesteps (decisions; imitation: environment steps)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    ax_score.legend(fontsize=8)
    fig.suptitle(f"Learning curves on {suite}")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m spherical_gym.training.curves`` (and ``training.plot_curves``)."""
    parser = argparse.ArgumentParser(
        prog="python -m spherical_gym.training.curves",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (each with a validation.csv)")
    parser.add_argument("--out", type=Path, default=Path("learning_curves.png"), help="the PNG to write")
    parser.add_argument("--suite", default=DEFAULT_SUITE, help="validation suite of the reference lines")
    parser.add_argument("--reference", nargs="*", default=["smc", "aflsmc", "pid"])
    args = parser.parse_args(argv)
    print(plot_curves(args.runs, args.out, args.suite, args.reference))
    return 0


if __name__ == "__main__":
    sys.exit(main())
