"""The fit's own Levenberg-Marquardt (remus_jax/_identify/_fit.py, `_levenberg_marquardt`:
the steps of optimistix's `LevenbergMarquardt`, run for many fits in one loop) against
optimistix's on one small problem, and the normal equations it assembles block by block
against the dense Jacobian's (docs/identification.md, "Method")."""

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
import pytest

import remus_jax as rj
from remus_jax._identify import _fit
import identify_reference as ir

FOUR = ("Yuv", "Nuv", "Yur", "Nur")
TOL = 1e-6


@pytest.fixture(scope="module")
def small(cfd):
    """A 12 s zig-zag in three 4 s segments, the four coefficients, a current and a heading bias."""
    run = ir.noisy(ir.zigzag(ir.true_params(), duration=12.0), seed=5)
    setup, data, _ = _fit.prepare(cfd, run, FOUR, current=True, heading_bias=True, noise=None, segment=4.0,
                                  speed=None, thrust=None, rtol=1e-8, atol=1e-10, max_steps=100_000, step=_fit.STEP)
    return setup, data


def test_the_block_normal_equations_are_the_dense_ones(small):
    setup, data = small
    n, K = _fit.n_identified(setup), data.s0.shape[0]
    z = jnp.asarray(0.05 * np.random.default_rng(1).standard_normal(n + 6 * K))
    blocks, local, _, _ = eqx.filter_jit(_fit._jacobian_blocks)(z, setup, data)
    P = _fit._columns(n, K, 6, z.dtype)
    hess, grad = _fit._normal_equations(blocks, local, P)
    # the dense residuals and Jacobian as `residuals_and_jacobian` assembles them (its own
    # check against jax.jacfwd is in tests/test_identify.py)
    r, jac = np.asarray(_fit._dense(data, blocks)), np.asarray(_fit._dense(data, jnp.einsum("kra,kaj->krj", local, P)))
    scale = float(np.max(np.abs(jac)))
    np.testing.assert_allclose(hess, jac.T @ jac, rtol=0, atol=1e-12 * scale**2 * jac.shape[0])
    np.testing.assert_allclose(grad, jac.T @ r, rtol=0, atol=1e-12 * scale * float(np.max(np.abs(r))) * r.size)
    assert jac.shape[0] == _fit._n_rows(data)


def test_the_lanes_levenberg_marquardt_is_optimistix(small):
    """The same problem, start and tolerance solved by optimistix's LevenbergMarquardt
    (its own linearisation of `residuals`) and by the fit's: the same optimum. Both stop
    where a step is below `tol` (scaled parameters), so they differ by a few steps of that
    size: 10 `tol` (1 + |z|) is the margin."""
    setup, data = small
    z0 = jnp.zeros(_fit.n_identified(setup) + 6 * data.s0.shape[0])
    solver = optx.LevenbergMarquardt(rtol=TOL, atol=TOL, linear_solver=lx.Normal(lx.Cholesky()))
    ref = eqx.filter_jit(lambda z: optx.least_squares(lambda y, _: _fit.residuals(y, (setup, data)), solver, z,
                                                      max_steps=100, throw=False))(z0)
    assert ref.result == optx.RESULTS.successful
    out = eqx.filter_jit(_fit._fit_one)(setup, data, 100, TOL, z0)
    assert int(out["status"]) == rj.Status.success
    z = np.asarray(out["z"])
    np.testing.assert_array_less(np.abs(z - np.asarray(ref.value)), 10 * TOL * (1 + np.abs(z)))
    # the iterations: each takes optimistix's step (its count includes its first evaluation)
    assert abs(int(out["iterations"]) + 1 - int(ref.stats["num_steps"])) <= 2, (out["iterations"], ref.stats)


@pytest.mark.parametrize("padded", [False, True], ids=["one", "padded"])
def test_the_solvers_normal_equations_are_the_dense_jacobians(small, padded):
    """`_normal_blocks` (the solver's J^T J and J^T r, each segment's block formed from its
    pieces, the closed-form tangents of the current and x, y, psi among them) against the
    products of the dense Jacobian of `jax.jacfwd` of `residuals` (every parameter's
    tangent through the direct integration): equal to rounding, also for a batch's padded
    problem (a segment and samples more)."""
    setup, data = small
    assert _fit._closed_form(setup)
    n, K = _fit.n_identified(setup), data.s0.shape[0]
    if padded:
        data = _fit._padded(data, K + 1, data.ts.shape[1] + 3, True)
        K += 1
    z = jnp.asarray(0.05 * np.random.default_rng(2).standard_normal(n + 6 * K))
    _, hess, grad, _, _ = eqx.filter_jit(_fit._normal_blocks)(z, setup, data)
    r = np.asarray(eqx.filter_jit(_fit.residuals)(z, (setup, data)))
    jac = np.asarray(eqx.filter_jit(jax.jacfwd(_fit.residuals))(z, (setup, data)))
    scale = float(np.max(np.abs(jac)))
    np.testing.assert_allclose(hess, jac.T @ jac, rtol=0, atol=1e-12 * scale**2 * jac.shape[0])
    np.testing.assert_allclose(grad, jac.T @ r, rtol=0, atol=1e-12 * scale * float(np.max(np.abs(r))) * r.size)
