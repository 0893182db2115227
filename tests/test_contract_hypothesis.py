"""Property tests of the array contract at every entry point (hypothesis).

Arbitrary arrays (dtypes float16/32/64, big-endian float64, integers, bool, complex, object, str;
shapes at and near the expected one; C, F, reversed and strided layouts; values in range, out of
range, NaN, ±inf, huge) go into every array argument of the native module and its Python wrappers.
The documented contract decides the outcome of each example:

- a bool, complex, object or str dtype is a ``TypeError``;
- a wrong shape, a NaN/inf, or an action outside [-1, 1] is a ``ValueError``;
- both name the argument (```name``` in the message) and change nothing: the environment then
  steps exactly like an untouched twin;
- anything else gives exactly what the C-ordered float32 (for float32 input) or float64 copy gives.

Deterministic (``derandomize=True``, no example database) and small (``max_examples`` below).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from spherical_gym import EnvConfig, SphericalActuatorEnv, SphericalVectorEnv, _native, baselines, plant
from spherical_gym.fuzzy import MamdaniEngine

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

N = 4
DTYPES = [
    np.dtype(np.float16),
    np.dtype(np.float32),
    np.dtype(np.float64),
    np.dtype(">f8"),
    np.dtype(np.int8),
    np.dtype(np.int64),
    np.dtype(np.uint64),
    np.dtype(np.bool_),
    np.dtype(np.complex128),
    np.dtype(object),
    np.dtype("<U4"),
]
LAYOUTS = ["C", "F", "negative", "strided"]
NOMINAL = EnvConfig.preset("nominal")


# ----------------------------------------------------------------------------- strategies
def _elements(dtype: np.dtype, regime: str) -> st.SearchStrategy[Any]:
    """Element values: ``unit`` in [-1, 1], ``wide`` anything the dtype holds (NaN, ±inf, huge)."""
    kind = dtype.kind
    if kind == "f":
        unit = st.floats(-1, 1, width=8 * dtype.itemsize)
    elif kind == "i":
        unit = st.integers(-1, 1)
    elif kind == "u":
        unit = st.integers(0, 1)
    elif kind == "b":
        return st.booleans()
    elif kind == "c":
        unit = st.complex_numbers(max_magnitude=1)
    elif kind == "O":
        return st.floats(-1, 1)
    else:
        return st.sampled_from(["0.5", "-1", "nan", "abc"])
    return unit if regime == "unit" else hnp.from_dtype(dtype)


def _arrange(a: np.ndarray, layout: str) -> np.ndarray:
    """The values of ``a`` in memory layout ``layout`` (as tests/test_layouts.py)."""
    if a.ndim == 0 or layout == "C":
        return a
    if layout == "F":
        return np.asfortranarray(a)
    if layout == "negative":
        flip = (slice(None, None, -1),) * a.ndim
        return np.ascontiguousarray(a[flip])[flip]
    big = np.zeros(tuple(2 * d + 1 for d in a.shape), dtype=a.dtype)
    view = big[(slice(1, None, 2),) * a.ndim]
    view[...] = a
    return view


def near_shapes(expected: tuple[int, ...]) -> list[tuple[int, ...]]:
    """The expected shape and shapes one mistake away: a dimension off by one, transposed, one
    dimension more or less, zero-size, a scalar."""
    shapes = {expected, (), (*expected, 1), (1, *expected), expected[:-1], expected[1:], expected[::-1]}
    for i in range(len(expected)):
        for d in (expected[i] - 1, expected[i] + 1, 0):
            shapes.add((*expected[:i], max(d, 0), *expected[i + 1 :]))
    return sorted(shapes, key=lambda s: (s != expected, len(s), s))


@st.composite
def arrays_for(draw: st.DrawFn, shapes: list[tuple[int, ...]]) -> np.ndarray:
    """An array of a drawn dtype, shape (the first, expected one, half of the time), values and
    layout."""
    dtype = draw(st.sampled_from(DTYPES))
    shape = draw(st.one_of(st.just(shapes[0]), st.sampled_from(shapes)))
    regime = draw(st.sampled_from(["unit", "unit", "one_wide", "wide"]))
    a = draw(hnp.arrays(dtype, shape, elements=_elements(dtype, "wide" if regime == "wide" else "unit")))
    if regime == "one_wide" and a.size:
        index = draw(st.integers(0, a.size - 1))
        a.flat[index] = draw(_elements(dtype, "wide"))
    return _arrange(a, draw(st.sampled_from(LAYOUTS)))


# ----------------------------------------------------------------------------- the contract
def expected_error(value: np.ndarray, target: Target) -> type[Exception] | None:
    """The error the documented contract requires for ``value``, None when it must be accepted."""
    if value.dtype.kind not in target.kinds:
        return TypeError
    if not target.shape_ok(value.shape):
        return ValueError
    if target.kinds == "biu":
        return None
    as64 = value.astype(np.float64)
    if not target.values_ok(as64):
        return ValueError
    if target.unit_range and np.any(np.abs(as64) > 1):
        return ValueError
    return None


def reference_copy(value: np.ndarray, target: Target) -> np.ndarray:
    """The C-ordered float32 (float32 input) or float64 copy; a C-ordered copy of the same dtype
    for flag arguments (bool or integer)."""
    # np.array, not np.ascontiguousarray: that one turns a 0-d array into shape (1,).
    dtype = value.dtype if value.dtype == np.float32 or target.kinds == "biu" else np.float64
    return np.array(value, dtype=dtype, order="C")


def outcome(fn: Callable[[Any], Any], value: Any) -> tuple[Any, ...]:
    """``("ok", result)`` or ``("error", type, message)``; a Rust panic (PanicException, a
    BaseException) is never acceptable and propagates."""
    try:
        return ("ok", fn(value))
    except (TypeError, ValueError, ArithmeticError, RuntimeError) as err:
        return ("error", type(err), str(err))


def assert_same(x: Any, y: Any, where: str = "result") -> None:
    """Bit-identical results (nested tuples, lists, dicts, arrays, numbers, types, strings)."""
    if isinstance(x, dict):
        assert isinstance(y, dict) and x.keys() == y.keys(), where
        for k in x:
            assert_same(x[k], y[k], f"{where}[{k!r}]")
    elif isinstance(x, tuple | list):
        assert type(x) is type(y) and len(x) == len(y), where
        for i, (a, b) in enumerate(zip(x, y, strict=True)):
            assert_same(a, b, f"{where}[{i}]")
    elif isinstance(x, str | type):
        assert x == y, where
    else:
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=where, strict=True)


@dataclass
class Target:
    """One array argument of one entry point.

    ``call(value)`` runs the entry point with ``value`` for the argument (on the subject, for
    stateful targets), ``call_reference(copy)`` the same on the twin; ``snapshot()`` is the state
    a rejected call must leave unchanged; ``usable()`` runs a normal call on subject and twin and
    returns both results; ``prepare()`` runs first (resets ended episodes).
    """

    names: tuple[str, ...]
    shapes: list[tuple[int, ...]]
    call: Callable[[Any], Any]
    call_reference: Callable[[Any], Any] | None = None
    shape_ok: Callable[[tuple[int, ...]], bool] = lambda s: False
    values_ok: Callable[[np.ndarray], bool] = lambda a: bool(np.isfinite(a).all())
    unit_range: bool = False
    kinds: str = "fiu"
    snapshot: Callable[[], Any] = lambda: None
    usable: Callable[[], tuple[Any, Any]] | None = None
    prepare: Callable[[], None] = lambda: None

    def __post_init__(self) -> None:
        if self.call_reference is None:
            self.call_reference = self.call


def check_contract(target: Target, value: np.ndarray) -> None:
    """The contract of the module docstring for one example."""
    target.prepare()
    error = expected_error(value, target)
    event("accepted" if error is None else f"{error.__name__} expected")
    if error is not None:
        before = target.snapshot()
        with pytest.raises(error) as info:
            target.call(value)
        message = str(info.value)
        assert any(f"`{name}`" in message for name in target.names), message
        assert_same(target.snapshot(), before, "state after a rejected call")
    else:
        got = outcome(target.call, value)
        want = outcome(target.call_reference, reference_copy(value, target))
        assert_same(got, want)
        if got[0] == "error":  # a valid input may only fail the way its C-ordered copy does,
            assert got[1] in (TypeError, ValueError), got  # with the documented error types
    if target.usable is not None:
        subject, twin = target.usable()
        assert_same(subject, twin, "a normal call afterwards")


def _exact(shape: tuple[int, ...]) -> Callable[[tuple[int, ...]], bool]:
    return lambda s: s == shape


def _rows(width: int, allow_empty: bool = True) -> Callable[[tuple[int, ...]], bool]:
    """(width,) or (N, width)."""
    return lambda s: s == (width,) or (len(s) == 2 and s[1] == width and (allow_empty or s[0] > 0))


# ----------------------------------------------------------------------------- stateful targets
class VectorPair:
    """A Gymnasium vector env and its twin in lockstep (same seed, same accepted actions)."""

    def __init__(self) -> None:
        self.envs = [SphericalVectorEnv(num_envs=N, scenario="uncertain") for _ in range(2)]
        for env in self.envs:
            env.reset(seed=7)
        self.good = np.linspace(-0.5, 0.5, 3 * N).reshape(N, 3)

    def target(self) -> Target:
        subject, twin = self.envs
        return Target(
            names=("actions",),
            shapes=near_shapes((N, 3)),
            call=lambda v: subject.step(v)[:4],
            call_reference=lambda v: twin.step(v)[:4],
            shape_ok=_exact((N, 3)),
            unit_range=True,
            snapshot=lambda: (subject.native.step_indices(), subject.native.observations()),
            usable=lambda: (subject.step(self.good)[:4], twin.step(self.good)[:4]),
        )


class Sb3Pair:
    """The stable-baselines3 VecEnv and its twin in lockstep."""

    def __init__(self) -> None:
        from spherical_gym.sb3 import SphericalVecEnv

        self.envs = [SphericalVecEnv(num_envs=N, seed=7, scenario="uncertain") for _ in range(2)]
        for env in self.envs:
            env.reset()
        self.good = np.linspace(0.5, -0.5, 3 * N).reshape(N, 3).astype(np.float32)

    @staticmethod
    def _step(env: Any, actions: Any) -> Any:
        env.step_async(actions)
        return env.step_wait()[:3]

    def target(self) -> Target:
        subject, twin = self.envs
        return Target(
            names=("actions",),
            shapes=near_shapes((N, 3)),
            call=lambda v: self._step(subject, v),
            call_reference=lambda v: self._step(twin, v),
            shape_ok=_exact((N, 3)),
            unit_range=True,
            snapshot=lambda: (subject.native.step_indices(), subject.native.observations()),
            usable=lambda: (self._step(subject, self.good), self._step(twin, self.good)),
        )


class BatchPair:
    """Native batches in lockstep, for the torque ``offsets`` (N·m, any finite value)."""

    def __init__(self) -> None:
        self.envs = [_native.BatchEnv(NOMINAL, N, seed=7) for _ in range(2)]
        for env in self.envs:
            env.reset()
        self.actions = np.zeros((N, 3))

    def target(self) -> Target:
        subject, twin = self.envs
        return Target(
            names=("offsets",),
            shapes=near_shapes((N, 3)),
            call=lambda v: subject.step(self.actions, v)[:5],
            call_reference=lambda v: twin.step(self.actions, v)[:5],
            shape_ok=_exact((N, 3)),
            snapshot=lambda: (subject.step_indices(), subject.observations()),
            usable=lambda: (subject.step(self.actions)[:5], twin.step(self.actions)[:5]),
        )


class EnvPair:
    """Single environments in lockstep: the Gymnasium env's ``action``, the native ``offset``."""

    def __init__(self, native: bool) -> None:
        self.native = native
        if native:
            self.envs: list[Any] = [_native.Env(NOMINAL, 7) for _ in range(2)]
        else:
            self.envs = [SphericalActuatorEnv(scenario="nominal") for _ in range(2)]
        self._reset()
        self.good = np.array([0.2, -0.1, 0.05])

    def _reset(self) -> None:
        for env in self.envs:
            env.reset(seed=7) if not self.native else env.reset(7)

    def _done(self) -> bool:
        env = self.envs[0]
        return env.is_done if self.native else env.native.is_done

    def _step(self, env: Any, action: Any, offset: Any = None) -> Any:
        if self.native:
            return env.step(action, offset)[:5]
        return env.step(action)[:4]

    def _prepare(self) -> None:
        if self._done():
            self._reset()

    def _usable(self) -> tuple[Any, Any]:
        self._prepare()
        return self._step(self.envs[0], self.good), self._step(self.envs[1], self.good)

    def _snapshot(self) -> Any:
        native = self.envs[0] if self.native else self.envs[0].native
        return native.step_index, native.observation()

    def target(self) -> Target:
        subject, twin = self.envs
        if self.native:
            return Target(
                names=("offset",),
                shapes=near_shapes((3,)),
                call=lambda v: self._step(subject, self.good, v),
                call_reference=lambda v: self._step(twin, self.good, v),
                shape_ok=_exact((3,)),
                snapshot=self._snapshot,
                usable=self._usable,
                prepare=self._prepare,
            )
        return Target(
            names=("action",),
            shapes=near_shapes((3,)),
            call=lambda v: self._step(subject, v),
            call_reference=lambda v: self._step(twin, v),
            shape_ok=_exact((3,)),
            unit_range=True,
            snapshot=self._snapshot,
            usable=self._usable,
            prepare=self._prepare,
        )


class ControllerPair:
    """Native controller batches in lockstep, for ``episode_start`` (a flag array: bool or int)."""

    def __init__(self) -> None:
        spec = _native.ControllerSpec.preset("aflsmc")
        self.batches = [_native.ControllerBatch(spec, NOMINAL, N) for _ in range(2)]
        batch = _native.BatchEnv(NOMINAL, N, seed=3)
        batch.reset()
        batch.step(np.full((N, 3), 0.4))
        self.obs = batch.observations()

    def target(self) -> Target:
        subject, twin = self.batches
        return Target(
            names=("episode_start",),
            shapes=near_shapes((N,)),
            call=lambda v: subject.act(self.obs, v),
            call_reference=lambda v: twin.act(self.obs, v),
            shape_ok=_exact((N,)),
            kinds="biu",
            usable=lambda: (subject.act(self.obs), twin.act(self.obs)),
        )


# ----------------------------------------------------------------------------- stateless targets
Q = np.linspace(-0.6, 0.7, 3 * N).reshape(N, 3)
TORQUES = np.linspace(-0.05, 0.05, 15).reshape(5, 3)
ENGINE = MamdaniEngine.paper_default()
POLICY = baselines.make("smc", NOMINAL)


def _fuzzy_values_ok(a: np.ndarray) -> bool:
    """The wrapper's scalar path takes ±inf (not NaN); arrays must be finite."""
    return not np.isnan(a) if a.ndim == 0 else bool(np.isfinite(a).all())


STATELESS = {
    "plant.mass_matrix(q)": Target(
        names=("q",), shapes=[*near_shapes((N, 3)), (3,)], call=plant.mass_matrix, shape_ok=_rows(3)
    ),
    "plant.body_rate_matrix(q)": Target(
        names=("q",), shapes=near_shapes((3,)), call=plant.body_rate_matrix, shape_ok=_rows(3)
    ),
    "plant.forward_dynamics(qd)": Target(
        names=("qd",),
        shapes=near_shapes((N, 3)),
        call=lambda v: plant.forward_dynamics(Q, v, 0.01 * Q),
        shape_ok=_exact((N, 3)),
    ),
    "plant.kinetic_energy(qd)": Target(
        names=("qd",),
        shapes=near_shapes((3,)),
        call=lambda v: plant.kinetic_energy(Q[0], v),
        shape_ok=_exact((3,)),
    ),
    "plant.simulate(torques)": Target(
        names=("torques",),
        shapes=near_shapes((5, 3)),
        call=lambda v: plant.simulate(np.zeros(3), np.zeros(3), v, 1e-3, config=NOMINAL),
        shape_ok=lambda s: len(s) == 2 and s[1] == 3,
    ),
    "plant.simulate(disturbance)": Target(
        names=("disturbance",),
        shapes=near_shapes((5, 3)),
        call=lambda v: plant.simulate(np.zeros(3), np.zeros(3), TORQUES, 1e-3, disturbance=v),
        shape_ok=_exact((5, 3)),
    ),
    "plant.simulate(q0)": Target(
        names=("q0",),
        shapes=near_shapes((3,)),
        call=lambda v: plant.simulate(v, np.zeros(3), TORQUES, 1e-3),
        shape_ok=_exact((3,)),
    ),
    "baselines.predict(observation)": Target(
        names=("observation",),
        shapes=[*near_shapes((N, 26)), (26,)],
        call=lambda v: POLICY.predict(v, episode_start=np.array([True]))[0],
        shape_ok=_rows(26, allow_empty=False),
    ),
    "EnvConfig.decode_observation(obs)": Target(
        names=("obs",),
        shapes=[*near_shapes((N, 26)), (26,)],
        call=NOMINAL.decode_observation,
        shape_ok=_rows(26),
    ),
    "MamdaniEngine.infer_many(xs)": Target(
        names=("xs",),
        shapes=near_shapes((7,)),
        call=lambda v: ENGINE.native.infer_many(v, v),
        shape_ok=lambda s: len(s) == 1,
    ),
    "MamdaniEngine.surface(xs)": Target(
        names=("xs",),
        shapes=near_shapes((7,)),
        call=lambda v: ENGINE.surface(v, np.linspace(-1, 1, 3)),
        shape_ok=lambda s: len(s) == 1,
    ),
    "MamdaniEngine.infer(x)": Target(
        names=("x", "xs"),
        shapes=near_shapes((2, 3)),
        call=lambda v: ENGINE.infer(v, 0.25),
        shape_ok=lambda s: True,
        values_ok=_fuzzy_values_ok,
    ),
}


@SETTINGS
@given(data=st.data())
@pytest.mark.parametrize("name", list(STATELESS))
def test_stateless_entry_points(name: str, data: st.DataObject):
    target = STATELESS[name]
    check_contract(target, data.draw(arrays_for(target.shapes), label=name))


STATEFUL: dict[str, Callable[[], Any]] = {
    "SphericalVectorEnv.step(actions)": VectorPair,
    "SphericalVecEnv.step(actions)": Sb3Pair,
    "BatchEnv.step(offsets)": BatchPair,
    "SphericalActuatorEnv.step(action)": lambda: EnvPair(native=False),
    "Env.step(offset)": lambda: EnvPair(native=True),
    "ControllerBatch.act(episode_start)": ControllerPair,
}


@pytest.mark.parametrize("name", list(STATEFUL))
def test_stateful_entry_points(name: str):
    """One subject/twin pair per test, kept in lockstep over every example."""
    target = STATEFUL[name]().target()
    examples = []

    @SETTINGS
    @given(value=arrays_for(target.shapes))
    def run(value: np.ndarray) -> None:
        examples.append(value)
        check_contract(target, value)

    run()
    assert len(examples) >= SETTINGS.max_examples


def test_near_shapes_are_near():
    assert near_shapes((4, 3))[0] == (4, 3)
    assert {(3, 4), (5, 3), (4, 2), (4,), (), (0, 3), (4, 3, 1)} <= set(near_shapes((4, 3)))


# ----------------------------------------------------------------------------- found by the above
@pytest.mark.parametrize(
    "value", [np.array([0.5 + 1j]), np.array(["0.5"]), np.array([True]), np.array([0.5], dtype=object)]
)
def test_fuzzy_wrappers_reject_non_real_dtypes(value: np.ndarray):
    """``MamdaniEngine.infer``/``surface`` converted with ``np.asarray(x, dtype=float64)``: complex
    values lost their imaginary part, strings were parsed, bools and objects accepted."""
    with pytest.raises(TypeError, match="`x` must be a real numeric array"):
        ENGINE.infer(value, 0.0)
    with pytest.raises(TypeError, match="`y` must be a real numeric array"):
        ENGINE.infer(0.0, value.reshape(()))
    with pytest.raises(TypeError, match="`xs` must be a real numeric array"):
        ENGINE.surface(value, np.zeros(2))
    assert ENGINE.infer(np.array([0.5]), 0.0) == ENGINE.infer(0.5, 0.0)


def test_predict_without_observations_names_the_argument():
    """An empty batch (0, 26) reported the internal batch size `n` instead of `observation`."""
    with pytest.raises(ValueError, match=r"`observation` must have shape \(26,\) or \(N, 26\) with N >= 1"):
        POLICY.predict(np.zeros((0, 26)))
