"""The Mamdani engine from Python: agreement with scikit-fuzzy, vectorized inference, surfaces,
custom systems, errors and plots."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import skfuzzy  # needs scipy (the `test` extra installs it)

from spherical_gym.fuzzy import MamdaniEngine, seven_terms, trapezoid, triangle, variable

BIG = 1e9


def _sk_membership(mf: dict, x: np.ndarray) -> np.ndarray:
    """A membership function of the engine's JSON evaluated with scikit-fuzzy."""
    if mf["type"] == "triangle":
        a, b, c = mf["a"], mf["b"], mf["c"]
        shoulder = mf.get("shoulder")
        if shoulder == "left":
            return skfuzzy.trapmf(x, [-BIG, -BIG, b, c])
        if shoulder == "right":
            return skfuzzy.trapmf(x, [a, b, BIG, BIG])
        return skfuzzy.trimf(x, [a, b, c])
    if mf["type"] == "trapezoid":
        return skfuzzy.trapmf(x, [mf["a"], mf["b"], mf["c"], mf["d"]])
    return skfuzzy.gaussmf(x, mf["mean"], mf["sigma"])


def _sk_infer(doc: dict, universe: np.ndarray, x: float, y: float, aggregation: str = "max_min") -> float:
    """Mamdani inference with scikit-fuzzy's membership functions on the engine's discrete universe,
    min implication, max (or sum) aggregation and the discrete centroid Σ u μ / Σ μ (eq. 49)."""
    xs, ys = np.array([x]), np.array([y])
    mu_x = [_sk_membership(t["mf"], xs)[0] for t in doc["input_x"]["terms"]]
    mu_y = [_sk_membership(t["mf"], ys)[0] for t in doc["input_y"]["terms"]]
    out_names = [t["name"] for t in doc["output"]["terms"]]
    out_mf = [_sk_membership(t["mf"], universe) for t in doc["output"]["terms"]]
    agg = np.zeros_like(universe)
    for i, row in enumerate(doc["rules"]):
        for j, label in enumerate(row):
            k = out_names.index(label) if isinstance(label, str) else label
            clipped = np.fmin(min(mu_x[i], mu_y[j]), out_mf[k])
            agg = np.fmax(agg, clipped) if aggregation == "max_min" else agg + clipped
    total = agg.sum()
    return float((universe * agg).sum() / total) if total > 0 else 0.0


def test_paper_engine_basics():
    engine = MamdaniEngine.paper_default()
    assert engine.and_op == "min" and engine.aggregation == "max_min" and engine.defuzzifier == "centroid"
    np.testing.assert_allclose(engine.universe, np.linspace(-1, 1, 13), atol=1e-15)
    assert engine.infer(0.0, 0.0) == 0.0
    assert engine.infer(-1.0, -1.0) > 0.9  # NB, NB -> PB
    assert engine.infer(0.4, 0.2) == -engine.infer(-0.4, -0.2)  # odd
    assert engine.rules[0][0] == "PB" and engine.rules[3][3] == "Z"
    assert "NB" in engine.describe()
    assert engine.fuzzify("x", -1 / 3) == pytest.approx(
        {"NB": 0, "NM": 0, "NS": 1, "Z": 0, "PS": 0, "PM": 0, "PB": 0}
    )
    fired = engine.fired_rules(0.1, -0.05)
    assert fired and all(w > 0 for *_, w in fired)
    assert engine.aggregated(0.1, -0.05).shape == (13,)


@pytest.mark.parametrize("aggregation", ["max_min", "sum_min"])
def test_agrees_with_scikit_fuzzy(aggregation: str):
    engine = MamdaniEngine.paper_default().with_options(aggregation=aggregation)
    doc, universe = engine.to_dict(), engine.universe
    grid = np.linspace(-1.3, 1.3, 27)
    surface = engine.surface(grid, grid)
    for i, x in enumerate(grid):
        for j, y in enumerate(grid):
            assert surface[i, j] == pytest.approx(_sk_infer(doc, universe, x, y, aggregation), abs=1e-6)


def test_custom_engine_from_membership_functions_agrees_with_scikit_fuzzy():
    error = variable(
        "e",
        -1,
        1,
        {
            "N": triangle(-2, -1, 0, shoulder="left"),
            "Z": triangle(-1, 0, 1),
            "P": triangle(0, 1, 2, shoulder="right"),
        },
    )
    rate = variable(
        "de", -2, 2, {"N": trapezoid(-3, -2, -1, 0), "Z": triangle(-1, 0, 1), "P": trapezoid(0, 1, 2, 3)}
    )
    out = seven_terms("u", -1, 1, output=True)
    rules = [["PB", "PM", "Z"], ["PS", "Z", "NS"], ["Z", "NM", "NB"]]
    engine = MamdaniEngine(error, rate, out, rules, output_points=21)
    assert engine.universe.shape == (21,)
    doc = engine.to_dict()
    rng = np.random.default_rng(0)
    for x, y in rng.uniform(-1.5, 1.5, (200, 2)) * [1, 2]:
        assert engine.infer(x, y) == pytest.approx(_sk_infer(doc, engine.universe, x, y), abs=1e-6)


def test_vectorized_inference_and_surface():
    engine = MamdaniEngine.paper_default()
    xs = np.linspace(-1, 1, 9)
    ys = np.linspace(-0.5, 0.5, 5)
    surface = engine.surface(xs, ys)
    assert surface.shape == (9, 5)
    expected = np.array([[engine.infer(x, y) for y in ys] for x in xs])
    np.testing.assert_array_equal(surface, expected)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    np.testing.assert_array_equal(engine.infer(gx, gy), expected)
    broadcast = engine.infer(xs, 0.25)
    assert broadcast.shape == (9,)
    np.testing.assert_array_equal(broadcast, [engine.infer(x, 0.25) for x in xs])
    assert isinstance(engine.infer(0.1, 0.2), float)


def test_errors_name_the_part():
    bad_x = variable("e", -1, 1, {"N": triangle(0, -1, 1), "P": triangle(0, 1, 2)})
    good = seven_terms("y")
    with pytest.raises(ValueError, match=r"input_x\.terms\[0\]\.mf"):
        MamdaniEngine(bad_x, good, seven_terms("u", output=True), [["Z"] * 7] * 2)
    with pytest.raises(ValueError, match=r"rules\[1\]\[2\]"):
        MamdaniEngine(
            good,
            good,
            seven_terms("u", output=True),
            [["Z"] * 7, ["Z", "Z", "HUGE"] + ["Z"] * 4] + [["Z"] * 7] * 5,
        )
    with pytest.raises(ValueError, match="rules"):
        MamdaniEngine(good, good, seven_terms("u", output=True), [["Z"] * 7] * 3)
    engine = MamdaniEngine.paper_default()
    with pytest.raises(ValueError, match="`x`"):
        engine.infer(float("nan"), 0.0)
    with pytest.raises(ValueError, match="xs"):
        engine.infer(np.array([0.0, np.nan]), 0.0)
    with pytest.raises(ValueError, match="aggregation"):
        engine.with_options(aggregation="mean")
    with pytest.raises(ValueError, match="output_points"):
        engine.with_options(output_points=1)
    with pytest.raises(ValueError, match="shoulder"):
        triangle(0, 1, 2, shoulder="up")


def test_round_trips_and_plots():
    engine = MamdaniEngine.paper_default().with_options(defuzzifier="center_of_area")
    assert MamdaniEngine.from_json(engine.to_json()) == engine
    assert pickle.loads(pickle.dumps(engine)) == engine
    fig = engine.plot_surface(n=15)
    assert fig.axes
    fig2 = engine.plot_surface(n=11, kind="contour")
    assert len(fig2.axes) == 2  # axes + colorbar
    assert engine.plot_terms("output").axes
    with pytest.raises(ValueError, match="surface, contour"):
        engine.plot_surface(kind="bars")
