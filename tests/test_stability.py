"""Equilibria, Jacobians and the paper's verdicts (Eq. 13-17)."""

import math

import jax
import numpy as np
import pytest
import scipy.optimize

import remus_jax as rj
from remus_jax._equilibria import classify, default_starts
from remus_jax._stability import jacobian_x0, sway_yaw_eigenvalues
from reference import eq10_rates, scaled_totals, totals


def _central(p, T, x, h):
    cols = []
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        cols.append((eq10_rates(x + e, p, T) - eq10_rates(x - e, p, T)) / (2 * h))
    return np.stack(cols, axis=1)


def _fd_jacobian(p, T, x, h=1e-5):
    # Central differences of x|x| at x = 0 err by O(h), not O(h^2): Richardson
    # extrapolation 2 D(h/2) - D(h) removes that term.
    return 2 * _central(p, T, x, h / 2) - _central(p, T, x, h)


def test_U0_and_thrust_are_inverse_eq13(any_preset):
    _, v = any_preset
    T = rj.thrust_for_speed(v, 1.5)
    assert float(T) == pytest.approx(-float(v.Xuu) * 1.5**2, rel=1e-15)
    assert float(rj.forward_speed(v, T)) == pytest.approx(1.5, rel=1e-15)
    np.testing.assert_allclose(np.asarray(rj.rates(rj.compile_model(v, T), rj.straight_equilibrium(v, T))), 0, atol=1e-15)


def test_closed_form_jacobian_eq14_agrees_with_jacfwd_to_1e10(any_preset):
    _, v = any_preset
    for U0 in (0.5, 1.5, 2.5):
        T = rj.thrust_for_speed(v, U0)
        np.testing.assert_allclose(np.asarray(jacobian_x0(v, T)), np.asarray(rj.jacobian(v, T)), atol=1e-10, rtol=0)


def test_jacobian_matches_finite_differences_of_independent_eq10(any_preset):
    name, v = any_preset
    T = 8.8
    x0 = np.asarray(rj.straight_equilibrium(v, T))
    np.testing.assert_allclose(np.asarray(rj.jacobian(v, T)), _fd_jacobian(totals(name), T, x0), rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("name", ["cfd", "prestero"])
def test_x0_is_a_saddle_with_two_mirror_stable_turning_equilibria(name):
    v = rj.preset(name)
    T = rj.thrust_for_speed(v, 1.5)
    eqs = rj.find_equilibria(v, T)
    x0 = [e for e in eqs if e.r == 0 and e.v == 0]
    assert len(x0) == 1 and x0[0].kind == "saddle" and not x0[0].stable
    assert x0[0].u == pytest.approx(1.5, rel=1e-14)
    turns = [e for e in eqs if e.turning_circle is not None]
    assert len(turns) == 2 and all(e.stable for e in turns)
    port, starboard = turns
    assert port.turning_circle.direction == "port" and starboard.turning_circle.direction == "starboard"
    # Mirror pair (us, +-vs, -+rs).
    assert starboard.u == pytest.approx(port.u, rel=1e-12)
    assert starboard.v == pytest.approx(-port.v, rel=1e-12)
    assert starboard.r == pytest.approx(-port.r, rel=1e-12)
    assert len(eqs) == 3
    assert not rj.stability_criteria(v).stable


def test_equilibria_match_scipy_fsolve_of_independent_eq10(any_preset):
    name, v = any_preset
    p, T = totals(name), 8.8
    for e in rj.find_equilibria(v, T):
        root = scipy.optimize.fsolve(lambda x: eq10_rates(x, p, T), e.state + 1e-3, xtol=1e-13)
        np.testing.assert_allclose(root, e.state, atol=1e-9)
        ev = np.sort_complex(np.linalg.eigvals(_fd_jacobian(p, T, e.state)))
        np.testing.assert_allclose(np.sort_complex(np.array(e.eigenvalues)), ev, atol=1e-7)


def test_equilibria_scale_with_U0_and_the_verdict_does_not_depend_on_thrust(cfd):
    a = rj.find_equilibria(cfd, rj.thrust_for_speed(cfd, 1.5))
    b = rj.find_equilibria(cfd, rj.thrust_for_speed(cfd, 0.75))
    assert [e.kind for e in a] == [e.kind for e in b]
    for ea, eb in zip(a, b):
        np.testing.assert_allclose(eb.state, ea.state / 2, rtol=1e-10, atol=1e-14)
        # Same path: the radius does not depend on speed, the period doubles.
        if ea.turning_circle:
            assert eb.turning_circle.radius == pytest.approx(ea.turning_circle.radius, rel=1e-10)
            assert eb.turning_circle.period == pytest.approx(2 * ea.turning_circle.period, rel=1e-10)


def test_turning_circle_eq17(cfd):
    e = [e for e in rj.find_equilibria(cfd, 8.7975) if e.turning_circle][0]
    tc = e.turning_circle
    assert tc.radius == pytest.approx(math.hypot(e.u, e.v) / abs(e.r), rel=1e-15)
    assert tc.period == pytest.approx(2 * math.pi / abs(e.r), rel=1e-15)
    assert tc.drift_angle == pytest.approx(math.atan2(e.v, e.u), rel=1e-15)
    assert rj.turning_circle([1.5, 0.0, 0.0]) is None


def test_criteria_eq15_agree_with_the_eigenvalues(rng):
    # Eq. 15 holds exactly when both sway-yaw eigenvalues have negative real parts.
    for area, arm in rng.uniform([0.2, 0.2], [4.0, 3.5], size=(40, 2)):
        v = rj.scale_rudder(rj.preset("cfd"), area_scale=area, arm_scale=arm)
        T = rj.thrust_for_speed(v, 1.5)
        ev = np.linalg.eigvals(np.asarray(jacobian_x0(v, T)))
        assert bool(rj.stability_criteria(v).stable) == bool(np.all(ev.real < 0))
        sy = np.sort_complex(np.asarray(sway_yaw_eigenvalues(v, T)))
        np.testing.assert_allclose(sy, np.sort_complex(np.linalg.eigvals(np.asarray(jacobian_x0(v, T))[1:, 1:])), atol=1e-12)


def test_criteria_match_the_independent_jacobian(any_preset):
    name, v = any_preset
    J = _fd_jacobian(totals(name), 8.8, np.asarray(rj.straight_equilibrium(v, 8.8)))[1:, 1:] / float(rj.forward_speed(v, 8.8))
    c = rj.stability_criteria(v)
    assert float(c.G_plus_J) == pytest.approx(np.trace(J), rel=1e-8)
    assert float(c.GJ_minus_HI) == pytest.approx(np.linalg.det(J), rel=1e-8)


def test_a_larger_rudder_arm_gives_straight_line_stability(cfd):
    # Paper: an arm scale of about 2 (about 1.94 with docs/theory.md's numbers) stabilises x0.
    assert not rj.stability_criteria(rj.scale_rudder(cfd, arm_scale=1.9)).stable
    stable = rj.scale_rudder(cfd, arm_scale=2.1)
    assert rj.stability_criteria(stable).stable
    p = scaled_totals("cfd", 1.0, 2.1)
    eqs = rj.find_equilibria(stable, 8.8)
    assert len(eqs) == 1 and eqs[0].stable and eqs[0].turning_circle is None
    root = scipy.optimize.fsolve(lambda x: eq10_rates(x, p, 8.8), [1.4, 0.1, 0.1], xtol=1e-13)
    np.testing.assert_allclose(root, eqs[0].state, atol=1e-9)


def test_classify():
    assert classify([-1, -2, -3]) == ("stable node", True)
    assert classify([-1 + 1j, -1 - 1j, -3]) == ("stable focus", True)
    assert classify([1, -2, -3]) == ("saddle", False)
    assert classify([1 + 1j, 1 - 1j, -3]) == ("saddle-focus", False)
    assert classify([1, 2, 3]) == ("unstable node", False)
    assert classify([0, -2, -3]) == ("non-hyperbolic", False)


def test_stability_is_jittable_vmappable_and_differentiable(cfd, prestero):
    batch = rj.stack_vehicles([cfd, prestero])
    crit = jax.jit(jax.vmap(rj.stability_criteria))(batch)
    assert float(crit.GJ_minus_HI[1]) == pytest.approx(float(rj.stability_criteria(prestero).GJ_minus_HI), rel=1e-14)
    ev = jax.vmap(sway_yaw_eigenvalues, in_axes=(0, None))(batch, 8.8)
    assert ev.shape == (2, 2)
    g = jax.grad(lambda k: rj.stability_criteria(rj.scale_rudder(cfd, arm_scale=k)).GJ_minus_HI)(1.0)
    h = 1e-6
    fd = (float(rj.stability_criteria(rj.scale_rudder(cfd, arm_scale=1 + h)).GJ_minus_HI)
          - float(rj.stability_criteria(rj.scale_rudder(cfd, arm_scale=1 - h)).GJ_minus_HI)) / (2 * h)
    assert float(g) == pytest.approx(fd, rel=1e-7)
    jac = jax.jit(jax.vmap(rj.jacobian, in_axes=(0, None)))(batch, 8.8)
    np.testing.assert_allclose(np.asarray(jac[0]), np.asarray(jacobian_x0(cfd, 8.8)), atol=1e-12)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_non_positive_or_non_finite_thrust_and_speed_are_refused(cfd, bad):
    with pytest.raises(rj.ParameterError, match="thrust"):
        rj.forward_speed(cfd, bad)
    with pytest.raises(rj.ParameterError, match="speed"):
        rj.thrust_for_speed(cfd, bad)
    with pytest.raises(rj.ParameterError, match="thrust"):
        rj.find_equilibria(cfd, bad)


def test_find_equilibria_refuses_bad_starts_and_batches(cfd, prestero):
    with pytest.raises(rj.ParameterError, match="starts"):
        rj.find_equilibria(cfd, 8.8, starts=np.zeros((4, 2)))
    with pytest.raises(rj.ParameterError, match="starts"):
        rj.find_equilibria(cfd, 8.8, starts=np.full((4, 3), np.nan))
    grid = rj.stack_vehicles([rj.stack_vehicles([cfd, prestero])] * 2)  # two leading axes
    with pytest.raises(rj.ParameterError, match="one vehicle or a batch"):
        rj.find_equilibria(grid, 8.8)
    with pytest.raises(rj.ParameterError, match="carries its thrust"):
        rj.find_equilibria(rj.compile_model(cfd, 8.8), 8.8)
    with pytest.raises(rj.ParameterError, match="Vehicle"):
        rj.jacobian("cfd", 8.8)


def test_find_equilibria_of_a_batch_is_each_vehicle_alone(cfd, prestero):
    # One vmapped call for the batch (a thrust per vehicle); each list as the vehicle alone
    # gives, to Newton's tolerance (1e-12, relative to U0).
    starts = default_starts(3)
    T = np.array([8.8, 5.0])
    both = rj.find_equilibria(rj.stack_vehicles([cfd, prestero]), T, starts=starts)
    assert len(both) == 2
    for v, t, eqs in zip((cfd, prestero), T, both):
        alone = rj.find_equilibria(v, float(t), starts=starts)
        assert [e.kind for e in eqs] == [e.kind for e in alone] and len(alone) >= 1
        U0 = float(rj.forward_speed(v, float(t)))
        np.testing.assert_allclose([e.state for e in eqs], [e.state for e in alone], rtol=0, atol=1e-10 * U0)


def test_a_compiled_model_gives_what_its_vehicle_gives(cfd):
    # The vehicle-or-model functions dispatch once at the edge: the same program after it.
    m = rj.compile_model(cfd, 8.8)
    nu = np.array([1.4, 0.05, -0.1])
    for f, args in ((rj.straight_equilibrium, ()), (jacobian_x0, ()), (sway_yaw_eigenvalues, ()),
                    (rj.jacobian, (None,)), (rj.jacobian, (nu,))):
        np.testing.assert_array_equal(np.asarray(f(m, None, *args)), np.asarray(f(cfd, 8.8, *args)))
    np.testing.assert_array_equal(np.asarray(rj.jacobian(m, nu=nu, rudder=0.1)),
                                  np.asarray(rj.jacobian(cfd, 8.8, nu, rudder=0.1)))
    assert ([e.to_dict() for e in rj.find_equilibria(m, starts=default_starts(3))]
            == [e.to_dict() for e in rj.find_equilibria(cfd, 8.8, starts=default_starts(3))])
