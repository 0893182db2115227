"""The Mamdani fuzzy inference engine of the AFLSMC controller, usable and inspectable on its own.

A two-input, one-output system (paper eqs. 41-49): crisp inputs (x, y) are fuzzified by the
terms of two linguistic variables; rule (i, j) ``IF x is X_i AND y is Y_j THEN u is U_ij`` fires
with strength w_ij = AND(μ_Xi(x), μ_Yj(y)) (min or product), clips its output set, the clipped
sets are aggregated on the discretized output universe u_0 … u_{P−1} (max-min or sum-min) and
defuzzified (centroid u* = Σ u_p μ(u_p) / Σ μ(u_p), or the bisector of area). The engine runs in
Rust; this module builds it from membership functions and a rule table, evaluates it on scalars
or arrays and plots its control surface::

    engine = MamdaniEngine.paper_default()
    engine.infer(0.3, -0.1)                       # a float
    engine.infer(np.array([0.1, 0.2]), 0.0)       # broadcast arrays
    engine.surface(np.linspace(-1, 1, 41), np.linspace(-1, 1, 41))
    engine.plot_surface()

Membership functions are dicts, built by :func:`triangle` (optionally a shoulder), :func:`trapezoid`
and :func:`gaussian`; a variable is ``{"name", "min", "max", "terms": [{"name", "mf"}, ...]}``
(:func:`variable`, :func:`seven_terms`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from spherical_gym import _native

__all__ = [
    "SEVEN_TERM_NAMES",
    "MamdaniEngine",
    "gaussian",
    "seven_terms",
    "trapezoid",
    "triangle",
    "variable",
]

#: The paper's seven linguistic terms.
SEVEN_TERM_NAMES = ("NB", "NM", "NS", "Z", "PS", "PM", "PB")


def _real(name: str, value: Any) -> np.ndarray:
    """``value`` as a float64 array; bool, complex, str and object dtypes raise ``TypeError`` naming
    ``name``, as in the native module (``np.asarray(value, dtype=np.float64)`` would accept them:
    complex numbers lose their imaginary part, strings are parsed)."""
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise TypeError(
            f"`{name}` must be a real numeric array (float32 or float64), got dtype {array.dtype}"
        )
    return array.astype(np.float64, copy=False)


def triangle(a: float, b: float, c: float, shoulder: str | None = None) -> dict[str, Any]:
    """A triangular set with feet ``a``, ``c`` and peak ``b``; ``shoulder`` ``"left"`` keeps degree 1
    for x ≤ b, ``"right"`` for x ≥ b."""
    mf: dict[str, Any] = {"type": "triangle", "a": float(a), "b": float(b), "c": float(c)}
    if shoulder is not None:
        if shoulder not in ("left", "right"):
            raise ValueError(f"unknown shoulder {shoulder!r}; valid: left, right")
        mf["shoulder"] = shoulder
    return mf


def trapezoid(a: float, b: float, c: float, d: float) -> dict[str, Any]:
    """A trapezoidal set with feet ``a``, ``d`` and plateau [``b``, ``c``]."""
    return {"type": "trapezoid", "a": float(a), "b": float(b), "c": float(c), "d": float(d)}


def gaussian(mean: float, sigma: float) -> dict[str, Any]:
    """A Gaussian set exp(−½((x − mean)/sigma)²)."""
    return {"type": "gaussian", "mean": float(mean), "sigma": float(sigma)}


def variable(
    name: str, lo: float, hi: float, terms: Mapping[str, Mapping[str, Any]] | Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """A linguistic variable over [``lo``, ``hi``]; ``terms`` maps term names to membership
    functions (or is a list of ``{"name", "mf"}``)."""
    if isinstance(terms, Mapping):
        items = [{"name": str(k), "mf": dict(v)} for k, v in terms.items()]
    else:
        items = [{"name": str(t["name"]), "mf": dict(t["mf"])} for t in terms]
    return {"name": str(name), "min": float(lo), "max": float(hi), "terms": items}


def seven_terms(name: str, lo: float = -1.0, hi: float = 1.0, output: bool = False) -> dict[str, Any]:
    """The paper's seven evenly spaced triangles NB … PB over [``lo``, ``hi``], each reaching 0 at its
    neighbours' peaks; for an input (``output=False``) NB and PB are shoulders (degree 1 beyond
    the universe), for an output they are plain triangles centred on the ends."""
    n = len(SEVEN_TERM_NAMES)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)

    def peak(k: int) -> float:
        return mid + half * ((2 * k - (n - 1)) / (n - 1))

    terms = {}
    for k, label in enumerate(SEVEN_TERM_NAMES):
        shoulder = None
        if not output and k == 0:
            shoulder = "left"
        elif not output and k == n - 1:
            shoulder = "right"
        terms[label] = triangle(peak(k - 1), peak(k), peak(k + 1), shoulder)
    return variable(name, lo, hi, terms)


class MamdaniEngine:
    """A Mamdani fuzzy system (Rust ``baselines::fuzzy::MamdaniEngine``).

    Args:
        input_x, input_y, output: linguistic variables (dicts, see :func:`variable`).
        rules: the rule table, ``len(x terms)`` rows of ``len(y terms)`` output-term labels (or
            indices): ``rules[i][j]`` is the output of (x is X_i, y is Y_j).
        and_op: ``"min"`` (the paper's) or ``"product"``.
        aggregation: ``"max_min"`` (eq. 46) or ``"sum_min"`` (eq. 47).
        defuzzifier: ``"centroid"`` (eqs. 48/49) or ``"center_of_area"`` (bisector).
        output_points: size P of the discretized output universe (the paper: 13).

    Raises:
        ValueError: an invalid part, named by its path (``input_x.terms[2].mf.b``, ``rules[3][4]``).
    """

    def __init__(
        self,
        input_x: Mapping[str, Any],
        input_y: Mapping[str, Any],
        output: Mapping[str, Any],
        rules: Sequence[Sequence[str | int]],
        and_op: str = "min",
        aggregation: str = "max_min",
        defuzzifier: str = "centroid",
        output_points: int = 13,
    ) -> None:
        doc = {
            "input_x": dict(input_x),
            "input_y": dict(input_y),
            "output": dict(output),
            "rules": [list(row) for row in rules],
            "and_op": and_op,
            "aggregation": aggregation,
            "defuzzifier": defuzzifier,
            "output_points": int(output_points),
        }
        self._native = _native.MamdaniEngine.from_json(json.dumps(doc))

    @classmethod
    def _wrap(cls, native: Any) -> MamdaniEngine:
        engine = cls.__new__(cls)
        engine._native = native
        return engine

    @classmethod
    def paper_default(cls) -> MamdaniEngine:
        """The paper's engine: seven terms on x, y, u ∈ [−1, 1], the anti-diagonal 7 × 7 table,
        AND = min, max-min, centroid over 13 output levels {−1, −0.83, …, 1}."""
        return cls._wrap(_native.MamdaniEngine.paper_default())

    @classmethod
    def from_json(cls, text: str) -> MamdaniEngine:
        """An engine from its JSON description (as written by :meth:`to_json`)."""
        return cls._wrap(_native.MamdaniEngine.from_json(text))

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> MamdaniEngine:
        """An engine from its dict description."""
        return cls.from_json(json.dumps(doc))

    def to_json(self) -> str:
        """The JSON description (rules by output-term label)."""
        return self._native.to_json()

    def to_dict(self) -> dict[str, Any]:
        """The description as a dict."""
        return json.loads(self.to_json())

    @property
    def native(self) -> Any:
        """The underlying Rust engine."""
        return self._native

    def with_options(
        self,
        and_op: str | None = None,
        aggregation: str | None = None,
        defuzzifier: str | None = None,
        output_points: int | None = None,
    ) -> MamdaniEngine:
        """A copy with some inference options changed."""
        return self._wrap(self._native.with_options(and_op, aggregation, defuzzifier, output_points))

    # ------------------------------------------------------------------ inference
    def infer(self, x: float | np.ndarray, y: float | np.ndarray) -> float | np.ndarray:
        """Crisp output u*(x, y): a float for scalars, else an array of the broadcast shape."""
        x, y = _real("x", x), _real("y", y)
        if x.ndim == 0 and y.ndim == 0:
            return float(self._native.infer(float(x), float(y)))
        xs, ys = np.broadcast_arrays(x, y)
        out = self._native.infer_many(np.ascontiguousarray(xs).ravel(), np.ascontiguousarray(ys).ravel())
        return out.reshape(xs.shape)

    def surface(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """The control surface on the grid ``xs × ys``: (len(xs), len(ys)), x along rows."""
        return self._native.surface(_real("xs", xs), _real("ys", ys))

    def aggregated(self, x: float, y: float) -> np.ndarray:
        """The aggregated output set μ(u_p) at every point of :attr:`universe`."""
        return self._native.aggregated(float(x), float(y))

    def fired_rules(self, x: float, y: float) -> list[tuple[str, str, str, float]]:
        """The rules firing at (x, y) as ``(x term, y term, output term, strength)``."""
        xn, yn, un = self.term_names("x"), self.term_names("y"), self.term_names("output")
        return [(xn[i], yn[j], un[k], w) for i, j, k, w in self._native.fired_rules(float(x), float(y))]

    def fuzzify(self, which: str, value: float) -> dict[str, float]:
        """Degrees of every term of variable ``which`` (``x``, ``y``, ``output``) at ``value``."""
        return dict(self._native.fuzzify(which, float(value)))

    def term_names(self, which: str) -> list[str]:
        """Term names of variable ``which`` (``x``, ``y``, ``output``)."""
        return self._native.term_names(which)

    @property
    def rules(self) -> list[list[str]]:
        """The rule table by output-term label."""
        names = self.term_names("output")
        return [[names[k] for k in row] for row in self._native.rule_indices()]

    @property
    def universe(self) -> np.ndarray:
        """The discretized output universe u_p."""
        return self._native.universe

    @property
    def and_op(self) -> str:
        """The AND operator."""
        return self._native.and_op

    @property
    def aggregation(self) -> str:
        """The aggregation."""
        return self._native.aggregation

    @property
    def defuzzifier(self) -> str:
        """The defuzzifier."""
        return self._native.defuzzifier

    def describe(self) -> str:
        """A human-readable description: variables, terms and the rule table."""
        return self._native.describe()

    # ------------------------------------------------------------------ plots
    def plot_surface(
        self,
        xs: np.ndarray | None = None,
        ys: np.ndarray | None = None,
        n: int = 61,
        kind: str = "surface",
        ax: Any = None,
        title: str | None = None,
    ) -> Any:
        """Plots the control surface u*(x, y) with matplotlib and returns the figure.

        Args:
            xs, ys: grid points (default ``n`` points over each input's universe).
            n: grid size when ``xs``/``ys`` are not given.
            kind: ``"surface"`` (3D) or ``"contour"`` (filled contours).
            ax: an axes to draw into (3D for ``surface``); a new figure when None.
            title: the axes title.
        """
        if kind not in ("surface", "contour"):
            raise ValueError(f"unknown kind {kind!r}; valid: surface, contour")
        doc = self.to_dict()
        if xs is None:
            xs = np.linspace(doc["input_x"]["min"], doc["input_x"]["max"], n)
        if ys is None:
            ys = np.linspace(doc["input_y"]["min"], doc["input_y"]["max"], n)
        z = self.surface(xs, ys)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        if ax is None:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(6, 4.5))
            ax = fig.add_subplot(111, projection="3d" if kind == "surface" else None)
        else:
            fig = ax.figure
        if kind == "surface":
            ax.plot_surface(gx, gy, z, cmap="coolwarm", linewidth=0, antialiased=True)
            ax.set_zlabel(doc["output"]["name"] or "u")
        else:
            filled = ax.contourf(gx, gy, z, levels=21, cmap="coolwarm")
            fig.colorbar(filled, ax=ax, label=doc["output"]["name"] or "u")
        ax.set_xlabel(doc["input_x"]["name"] or "x")
        ax.set_ylabel(doc["input_y"]["name"] or "y")
        ax.set_title(title or f"Mamdani control surface ({self.aggregation}, {self.defuzzifier})")
        return fig

    def plot_terms(self, which: str = "x", n: int = 401, ax: Any = None) -> Any:
        """Plots the membership functions of variable ``which`` and returns the figure."""
        doc = self.to_dict()
        key = {"x": "input_x", "y": "input_y", "output": "output"}.get(which)
        if key is None:
            raise ValueError(f"unknown variable {which!r}; valid: x, y, output")
        lo, hi = doc[key]["min"], doc[key]["max"]
        grid = np.linspace(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), n)
        degrees = np.array([[d for _, d in self._native.fuzzify(which, float(v))] for v in grid])
        if ax is None:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(6, 3))
            ax = fig.add_subplot(111)
        else:
            fig = ax.figure
        for k, name in enumerate(self.term_names(which)):
            ax.plot(grid, degrees[:, k], label=name)
        ax.set_xlabel(doc[key]["name"] or which)
        ax.set_ylabel("degree")
        ax.legend(ncol=len(self.term_names(which)), fontsize=7)
        return fig

    def __getstate__(self) -> dict[str, Any]:
        return {"json": self.to_json()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._native = _native.MamdaniEngine.from_json(state["json"])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MamdaniEngine) and self._native == other._native

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return repr(self._native)
