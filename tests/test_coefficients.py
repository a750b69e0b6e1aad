"""Eq. 11 with the coefficients of Eq. 12 is Eq. 10 solved for the accelerations."""

import jax
import numpy as np
import pytest

import remus_jax as rj
from helpers import vehicle_from_params
from reference import eq10_rates, random_params, totals

_rates = jax.jit(lambda nu, v, T, rudder=None: rj.rates(rj.compile_model(v, T), nu, rudder=rudder))


@pytest.mark.parametrize("name", ["cfd", "prestero"])
def test_eq11_equals_eq10_solved_with_its_mass_matrix(name, rng):
    for _ in range(20):
        p = random_params(rng, name)
        v = vehicle_from_params(p)
        T = rng.uniform(1.0, 20.0)
        nu = rng.uniform([-2.0, -1.5, -2.0], [2.5, 1.5, 2.0])
        np.testing.assert_allclose(np.asarray(_rates(nu, v, T)), eq10_rates(nu, p, T), rtol=1e-12, atol=1e-13)


def test_presets_at_random_states(any_preset, rng):
    name, v = any_preset
    p = totals(name)
    nus = rng.uniform(-2, 2, size=(50, 3))
    got = np.asarray(jax.vmap(_rates, in_axes=(0, None, None))(nus, v, 8.8))
    want = np.stack([eq10_rates(nu, p, 8.8) for nu in nus])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)


def test_1_minus_EF_is_the_scaled_determinant_of_the_sway_yaw_mass_matrix(any_preset):
    # Eq. 12 divides by 1 - E F: the determinant of Eq. 10's sway-yaw mass matrix
    # [[m + a22, m xg + a26], [m xg + a26, Izz + a66]] over the product of its diagonal.
    name, v = any_preset
    p = totals(name)
    mxg = p["m"] * p["xg"] + p["a26"]
    mass = np.array([[p["m"] + p["a22"], mxg], [mxg, p["Izz"] + p["a66"]]])
    c = rj.reduced_coefficients(v)
    det = np.linalg.det(mass) / (mass[0, 0] * mass[1, 1])
    assert 1.0 - float(c.E) * float(c.F) == pytest.approx(det, rel=1e-14)
    assert float(c.B) == pytest.approx(-(p["m"] + p["a11"]) / (p["m"] + p["a22"]), rel=1e-15)


def test_rudder_input_coefficients_P_Q_solve_eq10_with_the_fin_force(any_preset, rng):
    # The rudder deflection adds Yuudr u|u| dr and Nuudr u|u| dr to Eq. 10 (docs/theory.md);
    # solved with the 3x3 mass matrix in numpy, the accelerations it adds are P u|u| dr and
    # Q u|u| dr, with Q < 0 for the stern rudders (a positive dr turns to port).
    name, v = any_preset
    p = totals(name)
    rho, cla, area, arm = (float(getattr(v.rudder, k)) for k in ("rho", "cl_alpha", "area", "arm"))
    mxg = p["m"] * p["xg"] + p["a26"]
    mass = np.array([[p["m"] + p["a11"], 0, 0], [0, p["m"] + p["a22"], mxg], [0, mxg, p["Izz"] + p["a66"]]])
    for u, dr in rng.uniform([-2, -0.3], [2, 0.3], size=(5, 2)):
        force = rho * cla * area * u * abs(u) * dr * np.array([0.0, 1.0, arm])
        want = np.linalg.solve(mass, force)
        nu = np.array([u, 0.1, -0.05])
        got = np.asarray(_rates(nu, v, 8.8, rudder=dr) - _rates(nu, v, 8.8))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert float(rj.reduced_coefficients(v).Q) < 0


def test_coefficients_of_a_batch_of_vehicles_are_elementwise(cfd, prestero):
    batch = rj.stack_vehicles([cfd, prestero])
    cb = rj.reduced_coefficients(batch)
    for i, v in enumerate((cfd, prestero)):
        c = rj.reduced_coefficients(v)
        for leaf_b, leaf in zip(jax.tree.leaves(cb), jax.tree.leaves(c)):
            assert float(leaf_b[i]) == pytest.approx(float(leaf), rel=1e-15)
