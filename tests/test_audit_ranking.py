"""Regression test of the fourth audit: a NaN score never outranks a scored policy."""

from __future__ import annotations

from spherical_gym.evaluation.report import aggregate, leaderboard_markdown, rank_rows


def _episode(rmse: float) -> dict:
    return {
        "rmse_deg": rmse,
        "max_err_deg": 1.0,
        "iae": 1.0,
        "chattering": 1.0,
        "hf_power": 0.0,
        "energy_j": 0.2,
        "saturation": 0.0,
        "failed": False,
    }


def test_nan_scores_rank_after_every_scored_row():
    rows = [
        aggregate("nan_metric", "s", [_episode(float("nan")), _episode(5.0)]),
        aggregate("good", "s", [_episode(0.01)] * 3),
        aggregate("no_episodes", "s", []),
        aggregate("mid", "s", [_episode(1.0)] * 3),
    ]
    ranked = rank_rows(rows)
    assert [(r.policy, r.rank) for r in ranked] == [
        ("good", 1),
        ("mid", 2),
        ("nan_metric", 3),
        ("no_episodes", 3),
    ]
    table = leaderboard_markdown(rows)
    order = [line.split(" | ")[2] for line in table.splitlines() if line.startswith("| s |")]
    assert order == ["good", "mid", "nan_metric", "no_episodes"]


def test_finite_ranking_is_unchanged():
    rows = [aggregate(name, "s", [_episode(r)] * 2) for name, r in (("b", 1.0), ("a", 1.0), ("c", 0.5))]
    assert [(r.policy, r.rank) for r in rank_rows(rows)] == [("c", 1), ("a", 2), ("b", 2)]
