"""Regression tests of the fourth audit: render settings are checked, not truncated."""

from __future__ import annotations

import numpy as np
import pytest

# Render settings: a negative, float or string size was truncated or passed on unchecked.


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (
            {"render_width": -5},
            ValueError,
            r"^invalid `render_width` = -5: allowed an integer in \[16, 8192\]$",
        ),
        (
            {"render_height": 0},
            ValueError,
            r"^invalid `render_height` = 0: allowed an integer in \[16, 8192\]$",
        ),
        ({"render_width": 1.9}, TypeError, r"^`render_width` must be an int, got float \(1\.9\)$"),
        ({"render_width": "320"}, TypeError, r"^`render_width` must be an int, got str \('320'\)$"),
        (
            {"render_window": 0},
            ValueError,
            r"^invalid `render_window` = 0: allowed an integer in \[1, 10000000\]$",
        ),
        ({"render_window": True}, TypeError, r"^`render_window` must be an int, got bool \(True\)$"),
    ],
)
def test_render_settings_are_checked_not_truncated(kwargs: dict, error: type, message: str):
    from spherical_gym.env import SphericalActuatorEnv

    with pytest.raises(error, match=message):
        SphericalActuatorEnv(render_mode="rgb_array", **kwargs)


def test_valid_render_settings_keep_their_values():
    from spherical_gym.env import SphericalActuatorEnv

    env = SphericalActuatorEnv(render_mode="rgb_array", render_width=np.int64(320), render_height=240)
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    assert env.render().shape == (240, 320, 3)
    assert env._init_kwargs()["render_width"] == 320
