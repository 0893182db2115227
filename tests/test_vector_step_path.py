"""The vector env's per-step fast paths behave as the general ones: actions read and checked in
one pass (C-contiguous float32/float64), output arrays filled by the stepping threads without a
memset first, termination reasons built natively (``BatchEnv.step_with_info``)."""

from __future__ import annotations

import numpy as np
import pytest

from spherical_gym import SphericalActuatorEnv
from spherical_gym._native import TERMINATION_NAMES
from spherical_gym.vector import SphericalVectorEnv

N = 6


def _error(env: SphericalVectorEnv, actions: object) -> tuple[type[BaseException], str]:
    """The exception type and message of stepping ``env`` with ``actions``."""
    with pytest.raises((ValueError, TypeError)) as caught:
        env.step(actions)  # type: ignore[arg-type]
    return caught.type, str(caught.value)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("clip", [False, True])
def test_one_pass_check_reports_what_the_general_path_reports(dtype: type, clip: bool) -> None:
    # The first non-finite value wins over an earlier out-of-range one (finiteness is checked
    # first), then the first out-of-range value; a Fortran-ordered copy (the general path) must
    # give the same message as the C-ordered array (the one-pass path).
    env = SphericalVectorEnv(num_envs=N, action_clip=clip)
    env.reset(seed=0)
    cases = []
    late_nan = np.zeros((N, 3), dtype)
    late_nan[0, 1], late_nan[4, 2] = 3.0, np.nan
    cases.append((late_nan, r"`actions` must be finite, got NaN at index [4, 2]"))
    inf = np.zeros((N, 3), dtype)
    inf[2, 0] = -np.inf
    cases.append((inf, r"`actions` must be finite, got -inf at index [2, 0]"))
    if not clip:
        out = np.zeros((N, 3), dtype)
        out[1, 2], out[3, 0] = -1.5, 2.0
        cases.append((out, "`actions` must lie in [-1, 1], got -1.5 at index [1, 2]"))
    for actions, message in cases:
        for layout in (actions, np.asfortranarray(actions)):
            kind, text = _error(env, layout)
            assert kind is ValueError and text.startswith(message), (text, message)
    before = env.native.step_indices().tolist()
    assert before == [0] * N  # nothing was stepped by the refused calls
    kind, text = _error(env, np.zeros((N + 1, 3), dtype))
    assert kind is ValueError and "`actions` must have shape (6, 3), got shape (7, 3)" in text


@pytest.mark.parametrize("layout", ["c", "float32", "fortran", "strided", "list", "int"])
def test_every_action_layout_steps_the_same(layout: str) -> None:
    # "c" and "float32" are read in place by the stepping threads, the others copied first.
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1.0, 1.0, (10, N, 3))
    ref, env = SphericalVectorEnv(num_envs=N), SphericalVectorEnv(num_envs=N)
    ref.reset(seed=4)
    env.reset(seed=4)
    for a in actions:
        if layout == "int":
            a = np.round(a).astype(np.int64)
        elif layout == "float32":
            a = a.astype(np.float32)
        want = ref.step(np.ascontiguousarray(a, dtype=np.float64))
        given = {
            "c": a,
            "float32": a,
            "fortran": np.asfortranarray(a),
            "strided": np.repeat(a, 2, axis=0)[::2],
            "list": a.tolist(),
            "int": a,
        }[layout]
        got = env.step(given)
        for x, y in zip(got[:4], want[:4], strict=True):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes()


def test_clipped_actions_step_as_clipped_by_hand() -> None:
    rng = np.random.default_rng(5)
    clip, ref = SphericalVectorEnv(num_envs=N, action_clip=True), SphericalVectorEnv(num_envs=N)
    clip.reset(seed=1)
    ref.reset(seed=1)
    for _ in range(10):
        a = rng.uniform(-3.0, 3.0, (N, 3)).astype(np.float32)
        got, want = clip.step(a), ref.step(np.clip(a, -1.0, 1.0))
        assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()


def test_outputs_are_fully_written_over_recycled_memory() -> None:
    # The float32 outputs are not zeroed before the step writes them: memory the allocator hands
    # back (here: freshly freed arrays of the same sizes, full of NaN) must never show through.
    # Each environment's rows must equal a single environment's (same seed, same actions).
    n, steps = 70, 40  # 70: a remainder past the lane groups and parallel runs of 64
    rng = np.random.default_rng(6)
    for threads in (1, 2):
        venv = SphericalVectorEnv(num_envs=n, threads=threads, horizon=15)
        venv.reset(seed=10)
        singles = [SphericalActuatorEnv(horizon=15) for _ in range(n)]
        for i, env in enumerate(singles):
            env.reset(seed=10 + i)
        over = [False] * n
        for _ in range(steps):
            actions = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32)
            poison = [np.full(shape, np.nan, np.float32) for shape in ((n, 26), (n,), (n, 5))]
            del poison
            obs, rewards, terminated, truncated, info = venv.step(actions)
            assert np.isfinite(obs).all() and np.isfinite(rewards).all()
            for i, env in enumerate(singles):
                if over[i]:
                    want_obs, _ = env.reset()
                    want = (want_obs, 0.0, False, False)
                else:
                    o, r, te, tr, single_info = env.step(actions[i])
                    want = (o, r, te, tr)
                    want_terms = single_info["reward_terms"]
                    terms = [info["reward_terms"][k][i] for k in want_terms]
                    assert np.allclose(terms, list(want_terms.values()), rtol=1e-6, atol=1e-7)
                assert obs[i].tobytes() == np.asarray(want[0], np.float32).tobytes(), i
                assert rewards[i] == np.float32(want[1]), i
                assert (bool(terminated[i]), bool(truncated[i])) == (want[2], want[3]), i
                over[i] = bool(terminated[i] or truncated[i])


def test_termination_reasons_are_the_names_of_the_codes() -> None:
    env = SphericalVectorEnv(num_envs=N)
    env.reset(seed=2)
    seen = 0
    for _ in range(400):
        out = env.native.step_with_info(np.ones((N, 3), np.float32))
        terminated, codes, termination = out[2], out[5], out[9]
        if not terminated.any():
            assert termination is None
            continue
        seen += 1
        mask, reasons = termination
        assert mask.dtype == np.bool_ and mask.tobytes() == terminated.tobytes()
        assert not np.shares_memory(mask, terminated)
        assert reasons.dtype == object and reasons.shape == (N,)
        for i in range(N):
            want = TERMINATION_NAMES[int(codes[i])] if terminated[i] else None
            assert type(reasons[i]) is type(want) and reasons[i] == want, (i, reasons[i], want)
    assert seen > 0
