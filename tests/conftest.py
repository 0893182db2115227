"""Shared test settings: headless matplotlib, small helpers."""

from __future__ import annotations

import os
from typing import Any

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


def same_info(a: Any, b: Any, path: str = "") -> None:
    """``a`` and ``b`` are the same info: types, key order, dtypes, shapes and bytes."""
    assert type(a) is type(b), path
    if isinstance(a, tuple):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            same_info(x, y, f"{path}[{k}]")
    elif isinstance(a, dict):
        assert list(a) == list(b), path
        for key in a:
            same_info(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        if a.dtype == object:
            assert len(a) == len(b), path
            for x, y in zip(a, b, strict=True):
                if isinstance(x, np.ndarray):
                    same_info(x, y, path)
                else:
                    assert type(x) is type(y) and x == y, path
        else:
            assert a.tobytes() == b.tobytes(), path
    else:
        assert a == b, path
