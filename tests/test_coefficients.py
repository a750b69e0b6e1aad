"""Eq. 11 with the coefficients of Eq. 12 is Eq. 10 solved for the accelerations."""

import jax
import numpy as np
import pytest

import remus_jax as rj
from helpers import vehicle_from_params
from reference import eq10_rates, random_params, totals

_rates = jax.jit(rj.relative_rates)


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
    got = np.asarray(jax.vmap(rj.relative_rates, in_axes=(0, None, None))(nus, v, 8.8))
    want = np.stack([eq10_rates(nu, p, 8.8) for nu in nus])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)


def test_coefficient_B_is_minus_one_over_A_and_det_is_1_minus_EF(cfd):
    c = rj.reduced_coefficients(cfd)
    assert float(c.B) == pytest.approx(-1 / float(c.A), rel=1e-15)
    # With xg = 0 the coupling is through a26 alone.
    assert float(c.E) == pytest.approx(-1.93 / (30.5 + 35.5), rel=1e-14)
    assert float(c.F) == pytest.approx(-1.93 / (3.45 + 4.88), rel=1e-14)


def test_coefficients_of_a_batch_of_vehicles_are_elementwise(cfd, prestero):
    batch = rj.stack_vehicles([cfd, prestero])
    cb = rj.reduced_coefficients(batch)
    for i, v in enumerate((cfd, prestero)):
        c = rj.reduced_coefficients(v)
        for leaf_b, leaf in zip(jax.tree.leaves(cb), jax.tree.leaves(c)):
            assert float(leaf_b[i]) == pytest.approx(float(leaf), rel=1e-15)
