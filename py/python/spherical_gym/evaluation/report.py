"""Aggregation of per-episode metrics into leaderboard rows, the composite score and the tables.

Composite score (``score-v1``, lower is better), with every term normalized by a fixed constant so
that a policy's score never depends on which other policies are on the board::

    score = rmse_deg / 0.1° + chattering / 100 s⁻¹ + energy_j / 1 J + 100 · failure_rate

Tracking accuracy, smoothness and effort weigh about equally for a good controller; a failed
episode (workspace left, divergence) costs as much as a 10° rmse, so failing fast never pays.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

__all__ = [
    "METRICS",
    "SCORE_WEIGHTS",
    "LeaderboardRow",
    "aggregate",
    "episodes_csv",
    "leaderboard_markdown",
    "rank_rows",
    "t_quantile_975",
]

METRICS = ("rmse_deg", "max_err_deg", "iae", "chattering", "hf_power", "energy_j", "saturation", "failed")

# score-v1: metric -> divisor; failure rate enters with weight FAILURE_WEIGHT.
SCORE_WEIGHTS = {"rmse_deg": 0.1, "chattering": 100.0, "energy_j": 1.0}
FAILURE_WEIGHT = 100.0


def t_quantile_975(dof: int) -> float:
    """The 97.5% quantile of Student's t with ``dof`` degrees of freedom.

    Tabulated for dof < 10, otherwise the Cornish–Fisher expansion around the normal quantile
    (within 3e-4 of the exact value for dof ≥ 10, exact in the limit 1.95996).
    """
    if dof <= 0:
        return float("nan")
    table = {
        1: 12.7062,
        2: 4.3027,
        3: 3.1824,
        4: 2.7764,
        5: 2.5706,
        6: 2.4469,
        7: 2.3646,
        8: 2.3060,
        9: 2.2622,
    }
    if dof in table:
        return table[dof]
    z = 1.959963984540054
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    return z + g1 / dof + g2 / dof**2 + g3 / dof**3


@dataclass
class LeaderboardRow:
    """Aggregate of one policy on one suite."""

    policy: str
    suite: str
    episodes: int
    rmse_deg: float
    rmse_ci95: float
    max_err_deg: float
    chattering: float
    hf_power: float
    energy_j: float
    saturation: float
    failure_rate: float
    score: float
    rank: int = 0


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else float("nan")


def aggregate(policy: str, suite: str, episodes: list[dict]) -> LeaderboardRow:
    """Means over the episodes, the 95% confidence half-width of the rmse and the score."""
    n = len(episodes)
    col = {m: [float(e[m]) for e in episodes] for m in METRICS}
    rmse = col["rmse_deg"]
    mean_rmse = _mean(rmse)
    if n > 1:
        sd = math.sqrt(sum((x - mean_rmse) ** 2 for x in rmse) / (n - 1))
        ci = t_quantile_975(n - 1) * sd / math.sqrt(n)
    else:
        ci = float("nan")
    row = LeaderboardRow(
        policy=policy,
        suite=suite,
        episodes=n,
        rmse_deg=mean_rmse,
        rmse_ci95=ci,
        max_err_deg=_mean(col["max_err_deg"]),
        chattering=_mean(col["chattering"]),
        hf_power=_mean(col["hf_power"]),
        energy_j=_mean(col["energy_j"]),
        saturation=_mean(col["saturation"]),
        failure_rate=_mean(col["failed"]),
        score=0.0,
    )
    row.score = sum(getattr(row, m) / w for m, w in SCORE_WEIGHTS.items()) + FAILURE_WEIGHT * row.failure_rate
    return row


def rank_rows(rows: list[LeaderboardRow]) -> list[LeaderboardRow]:
    """Ranks rows within each suite by score (ties share the better rank); sorted by suite, rank.

    A row whose score is NaN (no episodes, or a NaN metric in a results file) ranks after every
    scored row: NaN compares false with everything, so sorting on it would put it anywhere,
    first included.
    """
    by_suite: dict[str, list[LeaderboardRow]] = {}
    for r in rows:
        by_suite.setdefault(r.suite, []).append(r)
    out = []
    for suite in by_suite:
        ordered = sorted(
            by_suite[suite],
            key=lambda r: (math.isnan(r.score), 0.0 if math.isnan(r.score) else r.score, r.policy),
        )
        for i, r in enumerate(ordered):
            tied = i and (
                r.score == ordered[i - 1].score or (math.isnan(r.score) and math.isnan(ordered[i - 1].score))
            )
            r.rank = ordered[i - 1].rank if tied else i + 1
        out += ordered
    return out


def _fmt(x: float, digits: int = 3) -> str:
    if isinstance(x, float) and math.isnan(x):
        return "–"
    if abs(x) >= 1000:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def leaderboard_markdown(rows: list[LeaderboardRow], header: str = "") -> str:
    """The leaderboard as a Markdown table (one row per policy and suite, ranked in each suite)."""
    cols = (
        "suite | rank | policy | rmse [°] (95% CI) | max err [°] | chattering [1/s] | hf power | "
        "energy [J] | saturation | failure | score"
    )
    lines = [header] if header else []
    lines += [f"| {cols} |", "|" + "---|" * (cols.count("|") + 1)]
    for r in rank_rows(rows):
        lines.append(
            f"| {r.suite} | {r.rank} | {r.policy} | {_fmt(r.rmse_deg)} ± {_fmt(r.rmse_ci95, 2)} | "
            f"{_fmt(r.max_err_deg)} | {_fmt(r.chattering)} | {_fmt(r.hf_power, 2)} | {_fmt(r.energy_j)} | "
            f"{r.saturation:.1%} | {r.failure_rate:.0%} | {_fmt(r.score)} |"
        )
    lines += [
        "",
        "score = rmse/0.1° + chattering/100 s⁻¹ + energy/1 J + 100·failure rate (lower is better).",
    ]
    return "\n".join(lines) + "\n"


def episodes_csv(runs: list[dict]) -> str:
    """One CSV row per (policy, suite, episode) with every metric."""
    buf = io.StringIO()
    fields = ["policy", "suite", "scenario", "trajectory", "seed", *METRICS, "steps", "termination"]
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for run in runs:
        for ep in run["episodes"]:
            writer.writerow({"policy": run["policy"], "suite": run["suite"], **ep})
    return buf.getvalue()
