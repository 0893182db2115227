"""Behaviour that differs between the supported gymnasium releases (1.2 to 1.4).

docs/python.md lists the tested versions; run the suite against gymnasium 1.2 with
``pip install --target /tmp/gym12 gymnasium==1.2.2 --no-deps`` and ``PYTHONPATH=/tmp/gym12``.
"""

from __future__ import annotations

import gc
import sys
from typing import Any

import gymnasium
import pytest

from spherical_gym import SphericalVectorEnv


def test_a_failed_construction_closes_cleanly(monkeypatch: pytest.MonkeyPatch) -> None:
    # gymnasium 1.2's VectorEnv.__del__ closes a half-built instance when its constructor raised;
    # close_extras must not need attributes set after the failing check.
    unraisable: list[Any] = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    with pytest.raises(ValueError, match="render_mode"):
        SphericalVectorEnv(2, render_mode="human")
    gc.collect()
    messages = [f"{u.exc_type.__name__}: {u.exc_value} in {u.object!r}" for u in unraisable]
    assert messages == [], f"gymnasium {gymnasium.__version__}: {messages}"
