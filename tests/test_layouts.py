"""Array layouts at every array entry point: C order, Fortran order, negative strides and
non-contiguous views of the same values give bit-identical results.

Regression: the native module used to read float32/float64 arrays in memory order whenever they
were contiguous, which includes Fortran order (``np.asfortranarray(actions)``, ``(K @ obs.T).T``),
so (N, k) arguments were assigned to the wrong environments and axes. The entry points are every
``read_f64``/``read_vec3``/``read_vec3_rows`` call of py/src and the Python wrappers in front of
them. ``test_fortran_order_is_not_memory_order`` shows that each (N, k) argument's F-order case
would fail if the binding read memory order (what the old code did for F-contiguous arrays).
1-D arguments could not be misread (a 1-D F-contiguous array is C-contiguous; strided and reversed
ones were always copied element by element); they are covered so that stays true.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from spherical_gym import EnvConfig, SphericalActuatorEnv, SphericalVectorEnv, _native, baselines, plant
from spherical_gym.fuzzy import MamdaniEngine

LAYOUTS = ["C", "F", "negative", "strided"]
DTYPES = [np.float32, np.float64]
N = 4


def with_layout(a: np.ndarray, layout: str) -> np.ndarray:
    """The values of ``a`` (same shape and dtype) in memory layout ``layout``."""
    if layout == "C":
        out = np.ascontiguousarray(a)
    elif layout == "F":
        out = np.asfortranarray(a)
    elif layout == "negative":
        flip = (slice(None, None, -1),) * a.ndim
        out = np.ascontiguousarray(a[flip])[flip]
    elif layout == "strided":
        big = np.full(tuple(2 * d + 1 for d in a.shape), -7, dtype=a.dtype)
        out = big[(slice(1, None, 2),) * a.ndim]
        out[...] = a
    else:
        raise ValueError(layout)
    np.testing.assert_array_equal(out, a)
    assert out.dtype == a.dtype and out.shape == a.shape
    return out


def check_layout_flags(a: np.ndarray, layout: str) -> None:
    """The view really has the layout it is named after."""
    matrix = a.ndim >= 2 and min(a.shape) > 1
    if layout == "C":
        assert a.flags.c_contiguous
    elif layout == "F":
        assert a.flags.f_contiguous
        assert not a.flags.c_contiguous or not matrix
    elif layout == "negative":
        assert all(s < 0 for s in a.strides) and not a.flags.c_contiguous
    else:
        assert not a.flags.c_contiguous and not a.flags.f_contiguous


def memory_order(a: np.ndarray) -> np.ndarray:
    """A C-ordered array holding ``a``'s elements in memory order: what a binding reading the
    buffer of an F-contiguous ``a`` as C order would see."""
    return np.ravel(a, order="K").reshape(a.shape)


def assert_same(x: Any, y: Any, where: str = "result") -> None:
    """Bit-identical results (nested tuples, lists, dicts, arrays, numbers)."""
    if isinstance(x, dict):
        assert isinstance(y, dict) and x.keys() == y.keys(), where
        for k in x:
            assert_same(x[k], y[k], f"{where}[{k!r}]")
    elif isinstance(x, tuple | list):
        assert type(x) is type(y) and len(x) == len(y), where
        for i, (a, b) in enumerate(zip(x, y, strict=True)):
            assert_same(a, b, f"{where}[{i}]")
    else:
        a, b = np.asarray(x), np.asarray(y)
        assert a.dtype == b.dtype and a.shape == b.shape, where
        np.testing.assert_array_equal(a, b, err_msg=where, strict=True)


def same(x: Any, y: Any) -> bool:
    try:
        assert_same(x, y)
    except AssertionError:
        return False
    return True


# ----------------------------------------------------------------------------- inputs
RNG = np.random.default_rng(20261215)


def unit(*shape: int) -> np.ndarray:
    """Distinct values in [-0.9, 0.9] (no symmetry a transposed read could hide behind)."""
    return RNG.uniform(-0.9, 0.9, size=shape)


def observations(n: int) -> np.ndarray:
    """Real observations (n, 26) of a few steps of the nominal scenario, float64."""
    batch = _native.BatchEnv(EnvConfig.preset("uncertain"), n, seed=11)
    batch.reset()
    for _ in range(5):
        batch.step(np.full((n, 3), 0.3))
    return batch.observations().astype(np.float64)


OBS = observations(N)
NOMINAL = EnvConfig.preset("nominal")


# ----------------------------------------------------------------------------- entry points
@dataclass(frozen=True)
class Case:
    """One entry point: ``run(**arrays)`` on fresh state, and its C-ordered float64 arguments."""

    run: Callable[..., Any]
    arrays: dict[str, np.ndarray]


def _vector_step(actions):
    venv = SphericalVectorEnv(num_envs=N, scenario="uncertain")
    venv.reset(seed=3)
    obs, rewards, terminated, truncated, info = venv.step(actions)
    terms = {k: v for k, v in info["reward_terms"].items() if not k.startswith("_")}
    return obs, rewards, terminated, truncated, terms, venv.native.applied_torques()


def _sb3_step(actions):
    from spherical_gym.sb3 import SphericalVecEnv

    venv = SphericalVecEnv(num_envs=N, seed=3, scenario="uncertain")
    venv.reset()
    venv.step_async(actions)
    obs, rewards, dones, _ = venv.step_wait()
    return obs, rewards, dones, venv.native.applied_torques()


def _batch_step(actions, offsets):
    batch = _native.BatchEnv(EnvConfig.preset("uncertain"), N, seed=3)
    batch.reset()
    return batch.step(actions, offsets)[:5], batch.applied_torques()


def _env_step(action):
    env = SphericalActuatorEnv(scenario="uncertain")
    env.reset(seed=3)
    obs, reward, _, _, info = env.step(action)
    return obs, reward, info["reward_terms"], env.true_state()["tau"]


def _native_env_step(action, offset):
    env = _native.Env(EnvConfig.preset("uncertain"), 3)
    obs, reward, _, _, terms, _ = env.step(action, offset)
    return obs, reward, terms, env.applied_torque()


def _predict(observation):
    out = []
    for name in ("smc", "aflsmc"):
        policy = baselines.make(name, NOMINAL)
        action, _ = policy.predict(observation, episode_start=np.ones(len(np.atleast_2d(observation)), bool))
        out.append((action, policy.torque(observation)))
    return out


def _matrices(q):
    inertia = (4.1e-3, 3.9e-3, 2.4e-3)
    return (
        plant.mass_matrix(q, inertia),
        plant.coriolis_matrix(q, inertia),
        plant.centrifugal_matrix(q, inertia),
        plant.body_rate_matrix(q),
        plant.unbalance_potential(q, 0.02),
    )


def _rates(q, qd, tau):
    return (
        plant.velocity_term(q, qd),
        plant.forward_dynamics(q, qd, tau),
        plant.kinetic_energy(q, qd),
        _native.velocity_term(q, qd, None),
    )


Q_FOR_INERTIA = unit(N, 3)


def _inertia(inertia):
    q = Q_FOR_INERTIA
    return plant.mass_matrix(q, inertia), plant.forward_dynamics(q, 0.5 * q, 0.05 * q, inertia)


def _simulate(q0, qd0, torques, disturbance):
    return plant.simulate(q0, qd0, torques, 1e-3, substeps=2, config=NOMINAL, disturbance=disturbance)


def _decode(obs):
    return (
        NOMINAL.decode_observation(obs),
        SphericalActuatorEnv(config=NOMINAL).decode_observation(obs),
        SphericalVectorEnv(num_envs=1, config=NOMINAL).decode_observation(obs),
    )


ENGINE = MamdaniEngine.paper_default()


def _fuzzy_native(xs, ys):
    return ENGINE.native.infer_many(xs, ys), ENGINE.native.surface(xs, ys[:3])


def _fuzzy_wrapper(x, y):
    return ENGINE.infer(x, y), ENGINE.surface(x[:, 0], y[0])


CASES = {
    "vector_env.step": Case(_vector_step, {"actions": unit(N, 3)}),
    "sb3.step": Case(_sb3_step, {"actions": unit(N, 3)}),
    "BatchEnv.step": Case(_batch_step, {"actions": unit(N, 3), "offsets": 0.05 * unit(N, 3)}),
    "env.step": Case(_env_step, {"action": unit(3)}),
    "Env.step": Case(_native_env_step, {"action": unit(3), "offset": 0.05 * unit(3)}),
    "baselines.predict": Case(_predict, {"observation": OBS}),
    "baselines.predict_one": Case(_predict, {"observation": OBS[2]}),
    "plant.matrices": Case(_matrices, {"q": unit(N, 3)}),
    "plant.matrices_one": Case(_matrices, {"q": unit(3)}),
    "plant.rates": Case(_rates, {"q": unit(N, 3), "qd": unit(N, 3), "tau": 0.05 * unit(N, 3)}),
    "plant.inertia": Case(_inertia, {"inertia": np.array([4.1e-3, 3.9e-3, 2.4e-3])}),
    "plant.simulate": Case(
        _simulate,
        {"q0": unit(3), "qd0": unit(3), "torques": 0.05 * unit(6, 3), "disturbance": 0.01 * unit(6, 3)},
    ),
    "decode_observation": Case(_decode, {"obs": OBS}),
    "decode_observation_one": Case(_decode, {"obs": OBS[1]}),
    "fuzzy.native": Case(_fuzzy_native, {"xs": unit(7), "ys": unit(7)}),
    "fuzzy.wrapper": Case(_fuzzy_wrapper, {"x": unit(5, 3), "y": unit(5, 3)}),
}
MATRIX_ARGS = [(name, arg) for name, case in CASES.items() for arg, a in case.arrays.items() if a.ndim >= 2]


def _typed(case: Case, dtype: type) -> dict[str, np.ndarray]:
    return {k: v.astype(dtype) for k, v in case.arrays.items()}


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: d.__name__)
@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("name", list(CASES))
def test_layouts_give_identical_results(name: str, layout: str, dtype: type):
    case = CASES[name]
    c_order = _typed(case, dtype)
    arranged = {k: with_layout(v, layout) for k, v in c_order.items()}
    for v in arranged.values():
        check_layout_flags(v, layout)
    assert_same(case.run(**arranged), case.run(**c_order))


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: d.__name__)
@pytest.mark.parametrize("name, arg", MATRIX_ARGS, ids=[f"{n}-{a}" for n, a in MATRIX_ARGS])
def test_fortran_order_is_not_memory_order(name: str, arg: str, dtype: type):
    """Each (N, k) argument's F-order case can fail: reading its buffer in memory order (as the
    old binding did for F-contiguous arrays) changes the result."""
    case = CASES[name]
    c_order = _typed(case, dtype)
    fortran = with_layout(c_order[arg], "F")
    assert not fortran.flags.c_contiguous
    misread = memory_order(fortran)
    assert not np.array_equal(misread, c_order[arg])
    expected = case.run(**c_order)
    assert_same(case.run(**{**c_order, arg: fortran}), expected)
    assert not same(case.run(**{**c_order, arg: misread}), expected)


def test_transposed_matmul_result_is_read_logically():
    """The issue's example: actions computed as ``(K @ obs.T).T`` (F-ordered) from a gain matrix."""
    gain = RNG.uniform(-0.02, 0.02, size=(3, 26))
    actions = np.clip((gain @ OBS.T).T, -1, 1)
    assert actions.flags.f_contiguous and not actions.flags.c_contiguous
    assert_same(_vector_step(actions), _vector_step(np.ascontiguousarray(actions)))
    assert_same(_sb3_step(actions), _sb3_step(np.ascontiguousarray(actions)))


def test_float32_and_float64_inputs_agree_where_exact():
    """Values exact in float32 give the same result as float32 or float64 arrays."""
    q = unit(N, 3).astype(np.float32)
    assert_same(_matrices(with_layout(q, "F")), _matrices(q.astype(np.float64)))
    actions = unit(N, 3).astype(np.float32)
    assert_same(_vector_step(with_layout(actions, "F")), _vector_step(actions.astype(np.float64)))
