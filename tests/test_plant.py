"""Plant functions: mass matrix, dynamics consistency, simulator shapes, energy, and agreement with
the environment's own integration."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import small_actions
from spherical_gym import SphericalActuatorEnv, plant


def _random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    q = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-1.3, 1.3, n), rng.uniform(-6, 6, n)])
    qd = rng.uniform(-10, 10, (n, 3))
    return q, qd


@pytest.mark.parametrize("inertia", [None, (3e-3, 5e-3, 2e-3)])
def test_mass_matrix_symmetric_positive_definite(rng, inertia):
    q, _ = _random_states(rng, 500)
    h = plant.mass_matrix(q, inertia)
    assert h.shape == (500, 3, 3)
    np.testing.assert_array_equal(h, np.transpose(h, (0, 2, 1)))
    assert (np.linalg.eigvalsh(h) > 0).all()
    e = plant.body_rate_matrix(q)
    j = np.diag(inertia or plant.DEFAULT_INERTIA)
    np.testing.assert_allclose(h, np.transpose(e, (0, 2, 1)) @ j @ e, atol=1e-15)
    np.testing.assert_array_equal(plant.mass_matrix(q[0], inertia), h[0])


def test_symmetric_rotor_closed_form():
    ia, ic = 4e-3, 2.5e-3
    for beta in (-1.0, 0.0, 0.4):
        s, c = np.sin(beta), np.cos(beta)
        q = [0.3, beta, -0.7]
        np.testing.assert_allclose(
            plant.mass_matrix(q),
            [[ia * c * c + ic * s * s, 0, ic * s], [0, ia, 0], [ic * s, 0, ic]],
            atol=1e-15,
        )
        np.testing.assert_allclose(
            plant.coriolis_matrix(q),
            [[2 * (ic - ia) * s * c, 0, ic * c], [0, -ic * c, 0], [ic * c, 0, 0]],
            atol=1e-15,
        )
        np.testing.assert_allclose(
            plant.centrifugal_matrix(q), [[0, 0, 0], [(ia - ic) * s * c, 0, 0], [0, 0, 0]], atol=1e-15
        )


def test_forward_dynamics_consistent_with_h(rng):
    q, qd = _random_states(rng, 200)
    tau = rng.uniform(-2, 2, (200, 3))
    inertia = (3.5e-3, 4.5e-3, 2.2e-3)
    qdd = plant.forward_dynamics(q, qd, tau, inertia)
    h = plant.mass_matrix(q, inertia)
    vt = plant.velocity_term(q, qd, inertia)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", h, qdd) + vt, tau, rtol=1e-9, atol=1e-12)
    vb = np.column_stack([qd[:, 0] * qd[:, 1], qd[:, 0] * qd[:, 2], qd[:, 1] * qd[:, 2]])
    vc = qd**2
    b, c = plant.coriolis_matrix(q, inertia), plant.centrifugal_matrix(q, inertia)
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", b, vb) + np.einsum("nij,nj->ni", c, vc), vt, atol=1e-12
    )
    # Euler-Lagrange: the velocity term equals dH/dt·qd − ∂T/∂q (finite differences)
    eps = 1e-6
    for k in range(20):
        hdot = (
            plant.mass_matrix(q[k] + eps * qd[k], inertia) - plant.mass_matrix(q[k] - eps * qd[k], inertia)
        ) / (2 * eps)
        grad = np.array(
            [
                (
                    plant.kinetic_energy(q[k] + eps * np.eye(3)[i], qd[k], inertia)
                    - plant.kinetic_energy(q[k] - eps * np.eye(3)[i], qd[k], inertia)
                )
                / (2 * eps)
                for i in range(3)
            ]
        )
        np.testing.assert_allclose(hdot @ qd[k] - grad, vt[k], rtol=1e-5, atol=1e-7)


def test_simulate_shapes_and_energy_conservation():
    q0, qd0 = np.array([0.2, -0.3, 0.1]), np.array([0.4, -0.3, 2.0])
    torques = np.zeros((5000, 3))
    q, qd = plant.simulate(q0, qd0, torques, 1e-3, friction=False, unbalance=False)
    assert q.shape == (5001, 3) and qd.shape == (5001, 3)
    np.testing.assert_array_equal(q[0], q0)
    energy = plant.kinetic_energy(q, qd)
    assert energy.shape == (5001,)
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-8
    # with friction the energy decays
    q_f, qd_f = plant.simulate(q0, qd0, torques, 1e-3)
    e_f = plant.kinetic_energy(q_f, qd_f)
    assert e_f[-1] < 0.5 * e_f[0] and (np.diff(e_f) <= 1e-15).all()


def test_simulate_unbalance_conserves_total_energy():
    params = dict(make_params(), viscous_nms_per_rad=[0.0] * 3, coulomb_nm=[0.0] * 3, unbalance_nm=0.02)
    q0, qd0 = np.array([0.05, 0.02, 0.0]), np.array([0.0, 0.0, 1.0])
    q, qd = plant.simulate(q0, qd0, np.zeros((2000, 3)), 1e-3, substeps=2, params=params)
    total = plant.kinetic_energy(q, qd) + plant.unbalance_potential(q, 0.02)
    assert np.max(np.abs(total - total[0])) < 1e-9 * abs(total[0])


def make_params() -> dict:
    return {
        "inertia": {"ixx": 4e-3, "iyy": 4e-3, "izz": 2.5e-3},
        "viscous_nms_per_rad": [2e-3] * 3,
        "coulomb_nm": [0.02] * 3,
        "coulomb_velocity_rad_s": 0.02,
        "torque_gain": [1.0] * 3,
        "actuator_lag_s": 0.0,
        "torque_limit_nm": [1.5] * 3,
        "unbalance_nm": 0.0,
    }


def test_saturation_switch():
    torques = np.full((10, 3), 3.0)
    _, qd_sat = plant.simulate(np.zeros(3), np.zeros(3), torques, 1e-3, friction=False)
    _, qd_free = plant.simulate(np.zeros(3), np.zeros(3), torques, 1e-3, friction=False, saturation=False)
    _, qd_lim = plant.simulate(np.zeros(3), np.zeros(3), np.full((10, 3), 1.5), 1e-3, friction=False)
    np.testing.assert_array_equal(qd_sat, qd_lim)
    assert (np.abs(qd_free[-1]) > np.abs(qd_sat[-1])).all()


def test_simulate_reproduces_environment_states():
    """The open-loop simulator with an episode's true plant replays the environment's own states."""
    env = SphericalActuatorEnv(scenario="uncertain", horizon=300, substeps=2)
    env.reset(seed=8)
    params = env.true_params()["plant"]
    s0 = env.true_state()
    qs, torques = [s0["q"]], []
    for k in range(300):
        env.step(small_actions(k)[0] * 2)
        s = env.true_state()
        qs.append(s["q"])
        torques.append(s["tau"])
    q, _ = plant.simulate(s0["q"], s0["qd"], np.array(torques), env.dt, substeps=2, params=params)
    np.testing.assert_allclose(q, np.array(qs), rtol=0, atol=1e-12)


def test_numpy_plant_follows_the_stiffness_bounded_substeps_at_large_beta():
    """The NumPy reference and env-core agree where physics v2 adds substeps (stress corner,
    |β| up to 68°, lag), and both bring the unforced rotor to rest."""
    from spherical_gym import numpy_plant

    params = {
        **numpy_plant.NOMINAL_PARAMS,
        "inertia": {"ixx": 2.4e-3, "iyy": 2.4e-3, "izz": 1.5e-3},
        "viscous_nms_per_rad": [6e-3] * 3,
        "coulomb_nm": [0.06] * 3,
        "actuator_lag_s": 1e-3,
    }
    betas = np.radians([0.0, 30.0, 45.0, 60.0, 68.0])
    q0 = np.column_stack([np.full(5, 0.1), betas, np.zeros(5)])
    qd0 = np.tile([0.4, -0.2, 0.4], (5, 1))
    arrays = numpy_plant.PlantArrays.from_params(params)
    counts = numpy_plant.substeps_for(q0, arrays, 1e-3)
    assert counts.tolist() == sorted(counts.tolist()) and counts[0] >= 2 and counts[-1] >= 10
    torques = np.zeros((3000, 5, 3))
    torques[:100] = 0.05  # a short push through the lag, then free decay
    reference = numpy_plant.NumpyPlant(5, params)
    reference.reset(q0, qd0)
    q_np, qd_np = reference.simulate(torques)
    for i in range(5):
        q_rs, qd_rs = plant.simulate(q0[i], qd0[i], torques[:, i], 1e-3, params=params)
        assert np.max(np.abs(q_rs - q_np[:, i])) < 1e-9
        assert np.max(np.abs(qd_rs - qd_np[:, i])) < 1e-6
        assert np.max(np.abs(qd_rs[-1])) < 1e-6, f"β₀ = {np.degrees(betas[i]):.0f}°: not at rest"
