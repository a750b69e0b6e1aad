"""The closed loop linearised at straight running: eigenvalues, margins, pole placement
and LQR, each against an independent numpy/scipy calculation on the reference model
(tests/reference.py: Eq. 10 with its mass matrix, the fin force), written here again."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.signal

import remus_jax as rj
from remus_jax._control import heading_design_model
from helpers import vehicle_from_params

import reference as ref

U0 = 1.5


def plant(p):
    """The sway-yaw rows at x0 and the rudder column from the reference model: (J (2, 2),
    b (2,)). The fin force is linear in dr, so the difference quotient is exact."""
    T = -p["Xuu"] * U0**2
    x0 = (U0, 0.0, 0.0)
    J = ref.fin_jacobian(x0, p, T, 0.0)[1:, 1:]
    b = (ref.fin_rates(x0, p, T, 1e-3) - ref.fin_rates(x0, p, T, 0.0))[1:] / 1e-3
    return J, b


def heading_matrices(p, kp, ki, kd, kv=0.0, ta=0.1):
    """(A_closed, A_open, b, k) of (v, r, psi, delta, integral) under the heading PID,
    written from docs/control.md: delta' = (c - delta)/T_a, integral' = ki psi,
    c = kp psi + kd r + kv v + integral."""
    J, bu = plant(p)
    A = np.zeros((5, 5))
    A[:2, :2] = J
    A[:2, 3] = bu
    A[2, 1] = 1.0
    A[3, 3] = -1.0 / ta
    A[4, 2] = ki
    b = np.array([0, 0, 0, 1.0 / ta, 0])
    k = np.array([kv, kd, kp, 0, 1.0])
    return A + np.outer(b, k), A, b, k


def los_matrices(p, kp, ki, kd, lookahead, sigma, ta=0.1):
    """(v, r, e, psi, delta, integral[, z]) under LOS along x: e' = U0 psi + v, the heading
    error psi + (e + sigma z)/Delta, z' = e/Delta."""
    J, bu = plant(p)
    n = 7 if sigma else 6
    A = np.zeros((n, n))
    A[:2, :2] = J
    A[:2, 4] = bu
    A[2, 0], A[2, 3] = 1.0, U0
    A[3, 1] = 1.0
    A[4, 4] = -1.0 / ta
    err = np.zeros(n)
    err[3], err[2] = 1.0, 1.0 / lookahead
    if sigma:
        err[6] = sigma / lookahead
        A[6, 2] = 1.0 / lookahead
    A[5] += ki * err
    b = np.zeros(n)
    b[4] = 1.0 / ta
    k = kp * err
    k[1] += kd
    k[5] += 1.0
    return A + np.outer(b, k), A, b, k


def sorted_eig(A):
    ev = np.linalg.eigvals(A)
    return ev[np.lexsort((ev.imag, -ev.real))]


def close(a, b, tol):
    a, b = np.asarray(a), np.asarray(b)
    return np.testing.assert_allclose(a[np.lexsort((a.imag, -a.real))], b[np.lexsort((b.imag, -b.real))],
                                      rtol=0, atol=tol)


def test_the_linearisation_is_the_open_loop_closed_by_its_gain(cfd, cfd_thrust):
    lin = rj.closed_loop_linearisation(cfd, cfd_thrust, rj.LineOfSight(ki=0.4))
    np.testing.assert_allclose(np.asarray(lin.A), np.asarray(lin.A_open + jnp.outer(lin.b, lin.k_gain)), atol=1e-14)
    assert lin.states == ("v_r", "r", "e", "psi", "delta", "integral", "los_integral")


@pytest.mark.parametrize("seed", [0, 1])
def test_heading_autopilot_eigenvalues_match_numpy(seed):
    rng = np.random.default_rng(seed)
    p = ref.totals("cfd") if seed == 0 else ref.random_params(rng)
    v = vehicle_from_params(p)
    gains = dict(kp=2.0, ki=0.2, kd=1.5, kv=0.0) if seed == 0 else dict(kp=1.3, ki=0.3, kd=0.9, kv=-0.5)
    ev = rj.closed_loop_eigenvalues(v, rj.thrust_for_speed(v, U0), rj.HeadingAutopilot(**gains))
    close(ev, sorted_eig(heading_matrices(p, **gains)[0]), 1e-10)


def test_los_eigenvalues_match_numpy(cfd, cfd_thrust):
    p = ref.totals("cfd")
    for sigma in (0.0, 0.4):
        los = rj.LineOfSight(ki=sigma, course=0.7, x0=3.0, y0=-2.0)  # any straight path
        close(rj.closed_loop_eigenvalues(cfd, cfd_thrust, los),
              sorted_eig(los_matrices(p, 2.0, 0.2, 1.5, 6.0, sigma)[0]), 1e-10)


def test_the_defaults_stabilise_the_unstable_nominal_vehicle(cfd, cfd_thrust):
    assert not bool(rj.stability_criteria(cfd).stable)
    for c in (rj.HeadingAutopilot(), rj.LineOfSight(), rj.LineOfSight(ki=0.4)):
        assert float(jnp.max(rj.closed_loop_eigenvalues(cfd, cfd_thrust, c).real)) < -0.05


def scipy_margins(A, b, k):
    """Margins of L(s) = -k (sI - A)^-1 b by scipy: the frequency response on a fine grid,
    every crossover bracketed by a sign change and refined by brentq."""
    num, den = scipy.signal.ss2tf(A, b[:, None], -k[None, :], np.zeros((1, 1)))
    L = lambda w: complex(np.polyval(num[0], 1j * w) / np.polyval(den, 1j * w))  # noqa: E731
    w = np.logspace(-4, 3, 20001)
    mag = np.array([abs(L(x)) for x in w]) - 1
    im = np.array([L(x).imag for x in w])
    wc = [scipy.optimize.brentq(lambda x: abs(L(x)) - 1, w[i], w[i + 1], xtol=1e-15)
          for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]]
    wp = [scipy.optimize.brentq(lambda x: L(x).imag, w[i], w[i + 1], xtol=1e-15)
          for i in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]]
    pm = min(180 + math.degrees(np.angle(L(x))) for x in wc)
    pm = (pm + 180) % 360 - 180
    gains = [-1 / L(x).real for x in wp if L(x).real < 0]
    upper = min([g for g in gains if g > 1], default=math.inf)
    lower = max([g for g in gains if g < 1], default=0.0)
    return pm, wc, upper, lower


@pytest.mark.parametrize("which", ["heading", "los"])
def test_margins_match_scipy_and_bound_the_stable_gains(cfd, cfd_thrust, which):
    p = ref.totals("cfd")
    if which == "heading":
        c = rj.HeadingAutopilot(kd=2.5)
        _, A, b, k = heading_matrices(p, 2.0, 0.2, 2.5)
    else:
        c = rj.LineOfSight(ki=0.4)
        _, A, b, k = los_matrices(p, 2.0, 0.2, 1.5, 6.0, 0.4)
    m = rj.heading_loop_margins(cfd, cfd_thrust, c)
    pm, wc, upper, lower = scipy_margins(A, b, k)
    assert bool(m.stable)
    assert float(m.phase_margin) == pytest.approx(pm, abs=1e-7)
    assert min(wc, key=lambda x: abs(x - float(m.gain_crossover))) == pytest.approx(float(m.gain_crossover), rel=1e-9)
    assert float(m.gain_margin) == pytest.approx(upper, rel=1e-8)
    assert float(m.lower_gain_margin) == pytest.approx(lower, rel=1e-8)
    # The straight-line unstable vehicle needs a minimum gain; the gain margins are where
    # the closed loop A + (g - 1) b k^T changes stability. With no delay in the loop, L
    # tends to -180 deg without crossing it: no upper limit.
    assert float(m.lower_gain_margin) > 0 and float(m.gain_margin) == math.inf
    stable = lambda g: np.max(np.linalg.eigvals(A + g * np.outer(b, k)).real) < 0  # noqa: E731
    for g in (float(m.lower_gain_margin), float(m.gain_margin)):
        if np.isfinite(g):
            assert stable(g * (1 + 1e-6)) != stable(g * (1 - 1e-6))


def test_pole_placement_places_the_design_models_poles_as_scipy_does(cfd, cfd_thrust):
    poles = np.array([-1.0, -1.5, -2.0 + 1.0j, -2.0 - 1.0j])
    ap = rj.tune_heading_pole_placement(cfd, cfd_thrust, poles)
    J, bu = plant(ref.totals("cfd"))
    A = np.zeros((4, 4))
    A[:2, :2] = J
    A[2, 1] = A[3, 2] = 1.0
    B = np.array([[bu[0]], [bu[1]], [0.0], [0.0]])
    K = scipy.signal.place_poles(A, B, poles).gain_matrix[0]
    np.testing.assert_allclose([-float(ap.kv), -float(ap.kd), -float(ap.kp), -float(ap.ki)], K, rtol=1e-9)
    A_j, B_j = heading_design_model(cfd, cfd_thrust)
    np.testing.assert_allclose(np.asarray(A_j), A, atol=1e-12)
    np.testing.assert_allclose(np.asarray(B_j), B[:, 0], atol=1e-12)
    # The actuator lag (T_a) moves the poles by O(T_a): all four come back as it vanishes.
    fast = rj.tune_heading_pole_placement(cfd, cfd_thrust, poles, actuator_time=1e-5)
    ev = np.asarray(rj.closed_loop_eigenvalues(cfd, cfd_thrust, fast))
    close(ev[:-1], poles, 1e-3)  # the fifth is the actuator's, near -1/T_a
    assert ev[-1].real < -0.9e5


def test_lqr_gains_equal_scipys_riccati_solution(cfd, cfd_thrust):
    J, bu = plant(ref.totals("cfd"))
    A = np.zeros((4, 4))
    A[:2, :2] = J
    A[2, 1] = A[3, 2] = 1.0
    B = np.array([[bu[0]], [bu[1]], [0.0], [0.0]])
    Q, R = np.diag([0.5, 0.2, 1.0, 0.1]), np.array([[4.0]])
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)[0]
    ap = rj.tune_heading_lqr(cfd, cfd_thrust, sway_weight=0.5, yaw_weight=0.2, heading_weight=1.0,
                             integral_weight=0.1, rudder_weight=4.0)
    np.testing.assert_allclose([-float(ap.kv), -float(ap.kd), -float(ap.kp), -float(ap.ki)], K, rtol=1e-9)
    assert float(jnp.max(rj.closed_loop_eigenvalues(cfd, cfd_thrust, ap).real)) < 0


def test_the_linear_analysis_is_differentiable(cfd, cfd_thrust):
    # d/d(area scale, kd) of the slowest closed-loop decay rate, the phase margin and the
    # LQR gain kp, against central differences.
    def f(x):
        v = rj.scale_rudder(cfd, x[0], 1.0)
        ap = rj.HeadingAutopilot(kp=1.0, ki=0.1, kd=x[1])
        m = rj.heading_loop_margins(v, cfd_thrust, ap)
        lqr = rj.tune_heading_lqr(v, cfd_thrust)
        return jnp.stack([jnp.max(rj.closed_loop_eigenvalues(v, cfd_thrust, ap).real), m.phase_margin, lqr.kp])

    x = jnp.array([1.2, 0.6])
    g = jax.jit(jax.jacrev(f))(x)  # reverse mode, as a co-design's gradient takes it
    fj, h = jax.jit(f), 1e-6
    fd = jnp.stack([(fj(x + h * e) - fj(x - h * e)) / (2 * h) for e in jnp.eye(2)], axis=1)
    np.testing.assert_allclose(np.asarray(g), np.asarray(fd), rtol=1e-6)


def test_the_tuners_refuse_bad_inputs(cfd, cfd_thrust):
    with pytest.raises(rj.ParameterError) as e:
        rj.tune_heading_pole_placement(cfd, cfd_thrust, [-1.0, -2.0, 0.5, -3.0])
    assert e.value.field == "poles"
    with pytest.raises(rj.ParameterError) as e:
        rj.tune_heading_pole_placement(cfd, cfd_thrust, [-1.0, -2.0, -1 + 1j, -1 + 2j])
    assert e.value.field == "poles"
    with pytest.raises(rj.ParameterError) as e:
        rj.tune_heading_lqr(cfd, cfd_thrust, rudder_weight=0.0)
    assert e.value.field == "rudder_weight"
    with pytest.raises(rj.ParameterError) as e:
        rj.closed_loop_eigenvalues(cfd, cfd_thrust, rj.HeadingAutopilot(kp=jnp.ones(3)))
    assert e.value.field == "controller"
