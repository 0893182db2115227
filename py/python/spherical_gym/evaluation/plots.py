"""Figures of a leaderboard run, drawn headless (matplotlib Agg) from results data and traces."""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .io import atomic_write
from .report import LeaderboardRow

__all__ = ["plot_error_distributions", "plot_metric_bars", "plot_torques", "plot_tracking", "save_figure"]

AXES = ("α", "β", "γ")


def save_figure(fig: plt.Figure, path: Path) -> None:
    """Saves a figure as PNG atomically and closes it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write(path, lambda fh: fh.write(buf.getvalue()), mode="wb")


def plot_tracking(trace: dict[str, np.ndarray], title: str, path: Path) -> None:
    """Reference vs actual angle per axis (degrees), with the error below."""
    t, q, q_ref = trace["t"], np.degrees(trace["q"]), np.degrees(trace["q_ref"])
    fig, axes = plt.subplots(2, 3, figsize=(13, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for i in range(3):
        axes[0, i].plot(t, q_ref[:, i], "k--", lw=1.2, label="reference")
        axes[0, i].plot(t, q[:, i], lw=1.0, label="actual")
        axes[0, i].set_title(f"{AXES[i]} [°]")
        err = q[:, i] - q_ref[:, i]
        err = (err + 180.0) % 360.0 - 180.0
        axes[1, i].plot(t, err, lw=0.8, color="tab:red")
        axes[1, i].set_xlabel("t [s]")
        axes[1, i].set_ylabel("error [°]")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def plot_torques(
    traces: dict[str, dict[str, np.ndarray]], title: str, path: Path, window_s: float = 0.25
) -> None:
    """Applied torque per axis for each policy: the full episode and a zoomed window that shows chattering."""
    fig, axes = plt.subplots(3, 2, figsize=(13, 8), sharex="col", gridspec_kw={"width_ratios": [3, 1]})
    for label, tr in traces.items():
        t, tau = tr["t"], tr["tau"]
        t0 = t[len(t) // 2]
        zoom = (t >= t0) & (t <= t0 + window_s)
        for i in range(3):
            axes[i, 0].plot(t, tau[:, i], lw=0.6, label=label)
            axes[i, 1].plot(t[zoom], tau[zoom, i], lw=0.8, drawstyle="steps-post")
            axes[i, 0].set_ylabel(f"τ{AXES[i]} [N·m]")
    axes[2, 0].set_xlabel("t [s]")
    axes[2, 1].set_xlabel(f"t [s] (zoom, {window_s * 1000:.0f} ms)")
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def plot_metric_bars(rows: list[LeaderboardRow], path: Path) -> None:
    """Grouped bars of the main metrics: one group per suite, one bar per policy (log scale)."""
    metrics = [
        ("rmse_deg", "rmse [°]"),
        ("chattering", "chattering [1/s]"),
        ("energy_j", "energy [J]"),
        ("score", "score"),
    ]
    suites = sorted({r.suite for r in rows}, key=lambda s: [r.suite for r in rows].index(s))
    policies = sorted({r.policy for r in rows}, key=lambda p: [r.policy for r in rows].index(p))
    lookup = {(r.suite, r.policy): r for r in rows}
    fig, axes = plt.subplots(
        len(metrics), 1, figsize=(max(8, 1.6 * len(suites) * max(1, len(policies)) / 3), 11)
    )
    width = 0.8 / max(1, len(policies))
    x = np.arange(len(suites))
    for ax, (metric, label) in zip(axes, metrics, strict=False):
        for j, pol in enumerate(policies):
            vals = [getattr(lookup[(s, pol)], metric) if (s, pol) in lookup else math.nan for s in suites]
            ax.bar(x + (j - (len(policies) - 1) / 2) * width, np.maximum(vals, 1e-6), width, label=pol)
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_xticks(x, suites)
        ax.grid(axis="y", which="both", alpha=0.3)
    axes[0].legend(fontsize=7, ncol=min(4, len(policies)), loc="upper left")
    fig.suptitle("Metrics per policy and suite (lower is better)")
    fig.tight_layout()
    save_figure(fig, path)


def plot_error_distributions(episodes: dict[tuple[str, str], list[dict]], path: Path) -> None:
    """Box plots of the per-episode rmse of every policy, one panel per suite."""
    suites = list(dict.fromkeys(s for s, _ in episodes))
    fig, axes = plt.subplots(1, len(suites), figsize=(3.2 * len(suites) + 1, 4.5), squeeze=False)
    for ax, suite in zip(axes[0], suites, strict=False):
        pols = [p for s, p in episodes if s == suite]
        data = [[e["rmse_deg"] for e in episodes[(suite, p)]] for p in pols]
        ax.boxplot(data, tick_labels=pols, showfliers=True)
        ax.set_yscale("log")
        ax.set_title(suite)
        ax.tick_params(axis="x", rotation=60, labelsize=7)
    axes[0][0].set_ylabel("rmse per episode [°]")
    fig.suptitle("Distribution of the tracking error over each suite's episodes")
    fig.tight_layout()
    save_figure(fig, path)
