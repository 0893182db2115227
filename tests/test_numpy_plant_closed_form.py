"""The closed-form NumPy plant (``numpy_plant.ClosedFormPlant``): the benchmark's yardstick must be
the same plant as env-core's, and as the general NumPy plant, to rounding."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from spherical_gym import numpy_plant, plant
from spherical_gym.numpy_plant import (
    NOMINAL_PARAMS,
    PLANT_VARIANTS,
    ClosedFormPlant,
    NumpyPlant,
    PlantArrays,
    check_against_rust,
    compare_variants,
)

#: The asymmetric rotor of the bench's check: every term of B, C and H⁻¹ is non-zero.
ASYMMETRIC: dict[str, Any] = {
    **NOMINAL_PARAMS,
    "inertia": {"ixx": 3e-3, "iyy": 5e-3, "izz": 2e-3},
    "torque_gain": [0.9, 1.1, 1.0],
    "actuator_lag_s": 2e-3,
    "unbalance_nm": 0.002,
}

#: The stress corner of tests/test_plant.py: more substeps the larger |β| (physics v2).
STIFF: dict[str, Any] = {
    **NOMINAL_PARAMS,
    "inertia": {"ixx": 2.4e-3, "iyy": 2.4e-3, "izz": 1.5e-3},
    "viscous_nms_per_rad": [6e-3] * 3,
    "coulomb_nm": [0.06] * 3,
    "actuator_lag_s": 1e-3,
}


def test_closed_form_plant_agrees_with_rust_plant() -> None:
    check = check_against_rust(steps=1000, n=3, seed=4, variant="closed_form")
    assert check["variant"] == "closed_form"
    assert check["passed"], check
    assert check["max_abs_diff_q_rad"] < 1e-12
    assert check["max_abs_diff_qd_rad_s"] < 1e-10
    assert check["saturated_fraction"] > 0


def test_closed_form_plant_asymmetric_rotor_lag_unbalance_agrees_with_rust_plant() -> None:
    check = check_against_rust(steps=500, n=2, seed=5, params=ASYMMETRIC, substeps=3, variant="closed_form")
    assert check["passed"], check
    assert check["max_abs_diff_q_rad"] < 1e-12
    assert check["max_abs_diff_qd_rad_s"] < 1e-10


@pytest.mark.parametrize(
    ("params", "substeps"), [(None, 1), (ASYMMETRIC, 2), (STIFF, 1)], ids=["nominal", "asymmetric", "stiff"]
)
def test_the_two_numpy_variants_agree(params: dict[str, Any] | None, substeps: int) -> None:
    check = compare_variants(steps=600, n=5, seed=2, params=params, substeps=substeps)
    assert check["passed"], check
    assert check["max_abs_diff_q_rad"] < 1e-12
    assert check["max_abs_diff_qd_rad_s"] < 1e-10


def test_closed_form_plant_follows_the_stiffness_bounded_substeps() -> None:
    # Plants with different substep counts in one batch: the ones that are done are held.
    betas = np.radians([0.0, 30.0, 45.0, 60.0, 68.0])
    q0 = np.column_stack([np.full(5, 0.1), betas, np.zeros(5)])
    qd0 = np.tile([0.4, -0.2, 0.4], (5, 1))
    fast = ClosedFormPlant(5, STIFF)
    fast.reset(q0, qd0)
    counts = fast.substeps_for()
    np.testing.assert_array_equal(counts, numpy_plant.substeps_for(q0, PlantArrays.from_params(STIFF), 1e-3))
    assert len(set(counts.tolist())) >= 3 and counts[-1] >= 10
    torques = np.zeros((1500, 5, 3))
    torques[:100] = 0.05
    q_np, qd_np = fast.simulate(torques)
    for i in range(5):
        q_rs, qd_rs = plant.simulate(q0[i], qd0[i], torques[:, i], 1e-3, params=STIFF)
        assert np.max(np.abs(q_rs - q_np[:, i])) < 1e-9
        assert np.max(np.abs(qd_rs - qd_np[:, i])) < 1e-6


def test_closed_form_substep_counts_match_the_general_ones(rng: np.random.Generator) -> None:
    q = np.column_stack([rng.uniform(-3, 3, 400), rng.uniform(-1.45, 1.45, 400), rng.uniform(-3, 3, 400)])
    for params in (None, ASYMMETRIC, STIFF):
        fast = ClosedFormPlant(400, params, substeps=2)
        fast.reset(q)
        general = numpy_plant.substeps_for(q, PlantArrays.from_params(params), 1e-3, 2)
        np.testing.assert_array_equal(fast.substeps_for(), general)
        assert general.max() > 2  # the large-β states need more than the minimum


def test_closed_form_plant_per_plant_parameters_match_rust_per_plant() -> None:
    # Three plants with their own rotor, friction, gains, limits, lag (one without) and
    # unbalance (one without), stepped in one batch; each must follow env-core with its own.
    per_plant = [
        {**ASYMMETRIC, "torque_limit_nm": [0.5, 0.6, 0.7]},
        {**STIFF, "unbalance_nm": 0.0},
        {
            **NOMINAL_PARAMS,
            "inertia": {"ixx": 5e-3, "iyy": 3.5e-3, "izz": 3e-3},
            "viscous_nms_per_rad": [1e-3, 3e-3, 2e-3],
            "coulomb_nm": [0.01, 0.03, 0.02],
            "coulomb_velocity_rad_s": 0.05,
            "actuator_lag_s": 0.0,
            "unbalance_nm": 0.004,
        },
    ]
    stacked: dict[str, Any] = {
        key: np.array([p[key] for p in per_plant]) for key in NOMINAL_PARAMS if key != "inertia"
    }
    stacked["inertia"] = {
        axis: np.array([p["inertia"][axis] for p in per_plant]) for axis in ("ixx", "iyy", "izz")
    }
    rng = np.random.default_rng(9)
    torques = rng.uniform(-0.3, 0.3, (400, 3, 3))
    torques[::37] = 2.0  # beyond every limit
    q0 = rng.uniform(-0.4, 0.4, (3, 3))
    qd0 = rng.uniform(-1.0, 1.0, (3, 3))
    runs = []
    for cls in (ClosedFormPlant, NumpyPlant):
        p = cls(3, stacked)
        p.reset(q0, qd0)
        runs.append(p.simulate(torques))
    (q_cf, qd_cf), (q_g, _) = runs
    assert np.max(np.abs(q_cf - q_g)) < 1e-12
    for i, params in enumerate(per_plant):
        q_rs, qd_rs = plant.simulate(q0[i], qd0[i], torques[:, i], 1e-3, params=params)
        assert np.max(np.abs(q_rs - q_cf[:, i])) < 1e-12, i
        assert np.max(np.abs(qd_rs - qd_cf[:, i])) < 1e-10, i


def test_closed_form_plant_state_views_and_switches() -> None:
    p = ClosedFormPlant(4)
    p.reset([0.1, 0.2, 0.3], [1.0, -1.0, 0.5])
    assert p.q.shape == p.qd.shape == p.actuator_torque.shape == (4, 3)
    p.step(np.full((4, 3), 0.2))
    moved = p.q.copy()
    p.q[1] = 0.0  # writes through the view, as the bench's reset of one plant does
    p.qd[1] = 0.0
    assert np.all(p.q[1] == 0.0) and np.all(p.q[0] == moved[0])
    np.testing.assert_allclose(p.actuator_torque, 0.2, rtol=0, atol=0)  # gain 1, no lag
    # Saturation off and on: a command beyond τ_max accelerates more without it.
    sat, unsat = ClosedFormPlant(1), ClosedFormPlant(1, saturation=False)
    for x in (sat, unsat):
        x.step(np.full((1, 3), 3.0))
    assert unsat.qd[0, 0] > sat.qd[0, 0] > 0
    np.testing.assert_array_equal(sat.actuator_torque, 1.5)


def test_closed_form_plant_disturbance_matches_general() -> None:
    rng = np.random.default_rng(3)
    torques = rng.uniform(-0.1, 0.1, (200, 6, 3))
    dist = rng.uniform(-0.05, 0.05, (200, 6, 3))
    q0 = rng.uniform(-0.3, 0.3, (6, 3))
    out = []
    for cls in (ClosedFormPlant, NumpyPlant):
        p = cls(6, ASYMMETRIC)
        p.reset(q0)
        out.append(p.simulate(torques, dist)[0])
    assert np.max(np.abs(out[0] - out[1])) < 1e-12
    undisturbed = ClosedFormPlant(6, ASYMMETRIC)
    undisturbed.reset(q0)
    assert np.max(np.abs(undisturbed.simulate(torques)[0] - out[0])) > 1e-6  # the disturbance acts


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": 0}, "`n` must be an integer >= 1"),
        ({"n": 2.5}, "`n` must be an integer >= 1"),
        ({"n": 2, "dt": 0.0}, r"`dt` must be a finite number > 0"),
        ({"n": 2, "dt": float("nan")}, r"`dt` must be a finite number > 0"),
        ({"n": 2, "substeps": 0}, r"`substeps` must be an integer in \[1, 10000\]"),
        (
            {"n": 2, "params": {**NOMINAL_PARAMS, "torque_limit_nm": np.ones((3, 3))}},
            r"`torque_limit_nm` must have shape \(3,\) or \(2, 3\)",
        ),
        (
            {"n": 2, "params": {**NOMINAL_PARAMS, "actuator_lag_s": np.zeros(3)}},
            r"`actuator_lag_s` must be a scalar or have shape \(2,\)",
        ),
    ],
)
def test_closed_form_plant_rejects_bad_setup(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ClosedFormPlant(**kwargs)


def test_closed_form_plant_rejects_bad_inputs() -> None:
    p = ClosedFormPlant(3)
    with pytest.raises(ValueError, match=r"`tau_cmd` must have shape \(3, 3\)"):
        p.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"`disturbance` must have shape \(3, 3\)"):
        p.step(np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"`q` must broadcast to \(3, 3\)"):
        p.reset(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="`qd` must be finite"):
        p.reset(None, [np.inf, 0.0, 0.0])
    with pytest.raises(ValueError, match="`variant` must be one of"):
        check_against_rust(steps=2, n=1, variant="fast")
    assert set(PLANT_VARIANTS) == {"general", "closed_form"}
