"""Shared test settings: headless matplotlib, small helpers."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def small_actions(k: int, n: int = 1) -> np.ndarray:
    """A deterministic open-loop action sequence that stays well inside the workspace."""
    t = k * 1e-3 + np.arange(n)[:, None]
    return np.concatenate([0.05 * np.sin(7 * t), 0.05 * np.cos(5 * t), 0.1 * np.sin(3 * t)], axis=1).astype(
        np.float32
    )
