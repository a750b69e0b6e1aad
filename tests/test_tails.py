"""Linear tails: trajectories finished in closed form near a stable equilibrium.

The bound of `linear_tails` is checked against an independent calculation: the numpy
Eq. 10 of tests/reference.py, its Jacobian by central differences, scipy's expm and a
tight scipy integration.
"""

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import remus_jax as rj
from reference import eq10_rates, scaled_totals, totals
from remus_jax._integrate._tails import TAIL_FRACTION

T = 3.91 * 1.5**2
RTOL, ATOL = 1e-6, 1e-8


def fd_jacobian(f, y, h=1e-6):
    return np.stack([(f(y + h * e) - f(y - h * e)) / (2 * h) for e in np.eye(3)], axis=1)


def flow(p, y0, t):
    sol = scipy.integrate.solve_ivp(lambda _, y: eq10_rates(y, p, T), (0.0, t), y0, method="DOP853",
                                    rtol=1e-13, atol=1e-15)
    return sol.y[:, -1]


@pytest.fixture(scope="module")
def cfd_tails(cfd):
    return rj.linear_tails(cfd, T, rj.find_equilibria(cfd, T), rtol=RTOL, atol=ATOL)


def test_the_turning_foci_are_the_attractors_and_the_saddle_is_not(cfd_tails):
    assert cfd_tails.state.shape == (2, 3) and np.all(cfd_tails.state[:, 2] != 0)  # both turns, not x0
    assert np.all(np.isfinite(cfd_tails.radius)) and np.all(cfd_tails.radius > 0)
    # The mirror turns are mirror images: the same radius.
    assert cfd_tails.radius[0] == pytest.approx(cfd_tails.radius[1], rel=1e-9)
    np.testing.assert_allclose(cfd_tails.state[0] * [1, -1, -1], cfd_tails.state[1], atol=1e-12)


@pytest.mark.parametrize("arm_scale", [1.0, 2.2])
def test_the_linear_tail_is_within_its_bound_of_the_true_flow(cfd, arm_scale):
    # arm x2.2 makes x0 straight-line stable: its attractor sits on the kink of |v| v.
    vehicle = rj.scale_rudder(cfd, arm_scale=arm_scale)
    p = scaled_totals("cfd", arm_scale=arm_scale)
    tails = rj.linear_tails(vehicle, T, rj.find_equilibria(vehicle, T), rtol=RTOL, atol=ATOL)
    if arm_scale > 2:
        assert any(np.allclose(s, [1.5, 0.0, 0.0]) for s in tails.state)
    rng = np.random.default_rng(3)
    for k, ystar in enumerate(tails.state):
        f = lambda y: eq10_rates(y, p, T)  # noqa: E731
        assert np.max(np.abs(f(ystar))) < 1e-12
        J = fd_jacobian(f, ystar)
        budget = TAIL_FRACTION * np.min(ATOL + RTOL * np.abs(ystar))
        # The ball grows with the time left, up to its largest radius.
        assert tails.ball(0.0)[k] == tails.radius0[k] < tails.ball(10.0)[k] < tails.ball(200.0)[k] == tails.radius[k]
        for tau in (0.5, 5.0, 20.0, 60.0):
            rho = tails.ball(tau)[k]
            for _ in range(3):
                d = rng.normal(size=3)
                delta = rho * d / np.linalg.norm(d)
                linear = ystar + scipy.linalg.expm(J * tau) @ delta
                assert np.max(np.abs(flow(p, ystar + delta, tau) - linear)) <= budget


@pytest.fixture(scope="module")
def states():
    return np.random.default_rng(11).uniform([0.3, -0.7, -0.7], [2.2, 0.7, 0.7], size=(24, 3))


def test_tails_are_more_accurate_than_stepping_to_the_horizon(cfd, cfd_tails, states):
    tail, s1 = rj.simulate_final(cfd, T, states, 100.0, method=rj.Lanes(rtol=RTOL, atol=ATOL), tails=cfd_tails)
    plain, s2 = rj.simulate_final(cfd, T, states, 100.0, method=rj.Lanes(rtol=RTOL, atol=ATOL))
    assert np.all(s1 == 0) and np.all(s2 == 0)
    p = totals("cfd")
    ref = np.array([flow(p, y, 100.0) for y in states[:8]])
    # Stepped on, Tsit5 sits at its stability limit (eigenvalue -9 1/s) with an error near
    # the tolerance; the tail lets the state settle where the true flow does.
    assert np.max(np.abs(plain[:8] - ref)) < 5e-6
    assert np.max(np.abs(tail[:8] - ref)) < 1e-9
    np.testing.assert_allclose(tail, plain, atol=5e-6)


def test_portrait_records_when_each_trajectory_settled(cfd, states):
    p = rj.phase_portrait(cfd, T, states, method=rj.Lanes(rtol=RTOL, atol=ATOL), chunk=32)
    q = rj.phase_portrait(cfd, T, states, method=rj.Lanes(rtol=RTOL, atol=ATOL), chunk=32, tails=False)
    np.testing.assert_array_equal(p.fate, q.fate)
    assert np.all(np.isfinite(p.t_settled)) and np.all((p.t_settled > 0) & (p.t_settled < 100.0))
    assert q.t_settled is not None and np.all(np.isnan(q.t_settled))
    s = p.summary()["settling_s"]
    assert s["x0"] is None and s["port turn"]["count"] + s["starboard turn"]["count"] == len(states)
    assert q.summary()["settling_s"]["port turn"] is None
    # Mirror images settle at the same time, into the mirror turn.
    m = rj.phase_portrait(cfd, T, states * [1, -1, -1], method=rj.Lanes(rtol=RTOL, atol=ATOL), chunk=32)
    np.testing.assert_allclose(m.t_settled, p.t_settled, rtol=1e-9)
    np.testing.assert_allclose(m.final, p.final * [1, -1, -1], atol=1e-12)


def test_float32_portrait_with_tails_keeps_the_fates(cfd, states):
    p = rj.phase_portrait(cfd, T, states, method=rj.Lanes(rtol=RTOL, atol=ATOL), chunk=32)
    q = rj.phase_portrait(cfd, T, states, method=rj.Lanes(rtol=RTOL, atol=ATOL), chunk=32, dtype=jnp.float32)
    np.testing.assert_array_equal(p.fate, q.fate)
    assert np.max(np.abs(p.final - q.final)) < 2e-6


def test_tails_are_refused_where_they_do_not_apply(cfd, cfd_tails):
    y3, y6 = np.ones((2, 3)), np.ones((2, 6))
    with pytest.raises(rj.ParameterError, match="tails"):
        rj.simulate_final(cfd, T, y3, 10.0, method=rj.OneSystem(), tails=cfd_tails)
    with pytest.raises(rj.ParameterError, match="tails"):
        rj.simulate_final(cfd, T, y6, 10.0, tails=cfd_tails)
    with pytest.raises(rj.ParameterError, match="tails"):
        rj.simulate_final(cfd, T, y3, -10.0, tails=cfd_tails)
    with pytest.raises(rj.ParameterError, match="tails"):
        rj.simulate_final(cfd, T, y3, 10.0, tails="linear")
    with pytest.raises(rj.ParameterError, match="tails"):
        rj.phase_portrait(cfd, T, y3, method=rj.Vmap(), tails=True)


def test_no_stable_equilibrium_means_no_tails(cfd):
    x0 = [e for e in rj.find_equilibria(cfd, T) if e.kind == "saddle"]
    assert rj.linear_tails(cfd, T, x0, rtol=RTOL, atol=ATOL) is None


def test_settling_figure_needs_settling_times(cfd, states):
    from remus_jax import plotting

    p = rj.phase_portrait(cfd, T, states, method=rj.Lanes(rtol=RTOL, atol=ATOL), chunk=32)
    fig = plotting.plot_settling(p)
    assert len(fig.axes) == 4  # two projections, the colour bar, the histogram
    q = rj.phase_portrait(cfd, T, states, method=rj.Lanes(rtol=RTOL, atol=ATOL), chunk=32, tails=False)
    with pytest.raises(ValueError, match="settling"):
        plotting.plot_settling(q)


@pytest.mark.parametrize("kwargs, field", [
    (dict(rtol=0.0, atol=ATOL), "rtol"), (dict(rtol=RTOL, atol=-1.0), "atol"),
    (dict(rtol=RTOL, atol=ATOL, fraction=0.0), "fraction"), (dict(rtol=RTOL, atol=np.nan), "atol"),
])
def test_linear_tails_refuse_bad_tolerances(cfd, kwargs, field):
    with pytest.raises(rj.ParameterError) as e:
        rj.linear_tails(cfd, T, rj.find_equilibria(cfd, T), **kwargs)
    assert e.value.field == field


def test_linear_tails_refuse_what_is_not_an_equilibrium(cfd):
    with pytest.raises(rj.ParameterError, match="equilibria"):
        rj.linear_tails(cfd, T, [np.array([1.0, 0.2, -0.3])], rtol=RTOL, atol=ATOL)
    with pytest.raises(rj.ParameterError, match="thrust"):
        rj.linear_tails(cfd, -1.0, [], rtol=RTOL, atol=ATOL)
