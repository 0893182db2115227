"""The zeroed arrays of the vector env's info (``BatchEnv.step_with_info``,
``BatchEnv.true_params_info``) are allocated uninitialized and zero-filled in row ranges on the
batch's threads (``BatchEnv::for_each_row_range``, 1024 rows per task), with streaming stores when
an info zero-fills 1 MiB or more (``fill::zero_bytes``): the infos must be those of the
per-environment path for every thread count and autoreset mode, for N that is not a multiple of
the task size (a short last range), on both sides of the streaming threshold, with resets,
truncations and terminations in the steps, and no step may write into the arrays of an earlier
one."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from conftest import same_info
from spherical_gym.vector import SphericalVectorEnv
from test_vector_infos import _reference_step, _true_params_reference

#: Three zero-fill tasks of 1024, 1024 and 52 rows, about 0.9 MB of info per step: ordinary stores.
N = 2100
#: Five tasks, the last of 4 rows, 1.8 MB (443 B per row) of step info and 1.5 MB of reset info:
#: streaming stores.
N_STREAMING = 4100


def _dirty_heap(n: int = N) -> None:
    """Frees arrays of the info arrays' sizes full of 0xFF, so that the allocator hands out dirty
    memory next: a row range the zero-fill missed then shows up as nonzero bytes (fresh memory
    from the system would be zero anyway)."""
    dirty = [np.full(size, -1, np.int8) for size in (n, 8 * n, 24 * n) for _ in range(40)]
    del dirty


@pytest.mark.parametrize("n", [N, N_STREAMING])
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_zero_filled_infos_equal_the_per_environment_path(mode: str, threads: int, n: int) -> None:
    kwargs: dict[str, Any] = {"num_envs": n, "scenario": "stress", "horizon": 45, "autoreset_mode": mode}
    fast = SphericalVectorEnv(**kwargs, threads=threads)
    ref = SphericalVectorEnv(**kwargs)
    _dirty_heap(n)
    same_info(fast.reset(seed=2), (ref.reset(seed=2)[0], _true_params_reference(ref, np.ones(n, bool))))
    rng = np.random.default_rng(7)
    # Saturated actions in the even rows terminate some episodes before the horizon.
    actions = np.ones((n, 3), np.float32)
    seen = {"terminated": 0, "truncated": 0, "reset": 0}
    earlier: list[tuple[Any, Any]] = []
    for k in range(100):
        actions[1::2] = rng.uniform(-1.0, 1.0, (n // 2, 3))
        if mode == "disabled":
            done = fast.native.done()
            if done.any():
                _dirty_heap(n)
                same_info(fast.reset(options={"reset_mask": done}), ref.reset(options={"reset_mask": done}))
        if k % 17 == 5:
            # Environments reset out of turn: next-step autoreset must not report them.
            for env in (fast, ref):
                env.native.reset_one(k, seed=k)
        _dirty_heap(n)
        got, want = fast.step(actions), _reference_step(ref, actions)
        same_info(got, want)
        seen["terminated"] += int(got[2].sum())
        seen["truncated"] += int(got[3].sum())
        seen["reset"] += "true_params" in got[4]
        if k % 10 == 0:
            earlier.append((got, copy.deepcopy(got)))
    # The arrays of earlier steps, still referenced here, were not written by later steps.
    for kept, snapshot in earlier:
        same_info(kept, snapshot)
    assert seen["terminated"] > 0 and seen["truncated"] > 0
    assert (seen["reset"] > 0) == (mode != "disabled")


@pytest.mark.parametrize("n", [N, N_STREAMING])
@pytest.mark.parametrize("threads", [1, 2, 0])
def test_zero_filled_reset_info_equals_what_add_info_builds(threads: int, n: int) -> None:
    env = SphericalVectorEnv(num_envs=n, scenario="uncertain", threads=threads)
    env.reset(seed=4)
    rng = np.random.default_rng(3)
    for p in (0.0, 0.001, 0.3, 1.0):
        mask = rng.random(n) < p
        mask[-1] = p == 1.0  # the last row, in the short last range, set or not
        reference = _true_params_reference(env, mask)
        _dirty_heap(n)
        same_info(env.native.true_params_info(mask), reference)
