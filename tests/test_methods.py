"""The integration methods integrate any vector field through their one entry point,
`AbstractBatchMethod.solve`, and every caller of a method goes through it.

A damped oscillator per trajectory, x'' + 2 zeta omega x' + omega^2 x = 0 (its own omega
and zeta in `args`), integrated by every method and checked against its closed form; an
event (the first zero of x) located by `Lanes` against the closed-form root; the
model's field (`rj.ModelField`) under a callable rudder, `rudder(t, y)` of one
trajectory with every method; and the portraits, the Monte Carlo runner, the manoeuvres
and `simulate_final` calling `solve` of the method they are given.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj

T = 3.91 * 1.5**2
RTOL, ATOL = 1e-10, 1e-12
# Each accepted step meets rtol, atol on its local error; over the few hundred steps of
# these runs the global error of a linear, stable field stays within a few hundred
# local errors (of size rtol |y| + atol, |y| <= 1 here): 1e3 rtol leaves that margin.
GLOBAL = 1e3 * RTOL

METHODS = [rj.Lanes(rtol=RTOL, atol=ATOL), rj.OneSystem(rtol=RTOL, atol=ATOL), rj.Vmap(rtol=RTOL, atol=ATOL)]


def oscillator(t, y, a):
    x, v = y
    return v, -2.0 * a["zeta"] * a["omega"] * v - a["omega"] ** 2 * x


def closed_form(t, x0, v0, omega, zeta):
    """x(t), v(t) of the underdamped oscillator (numpy, independent of the field above)."""
    wd = omega * np.sqrt(1.0 - zeta**2)
    A, B = x0, (v0 + zeta * omega * x0) / wd
    decay = np.exp(-zeta * omega * t)
    x = decay * (A * np.cos(wd * t) + B * np.sin(wd * t))
    v = decay * ((B * wd - zeta * omega * A) * np.cos(wd * t) - (A * wd + zeta * omega * B) * np.sin(wd * t))
    return x, v


def _batch(n=6):
    rng = np.random.default_rng(3)
    args = {"omega": rng.uniform(0.5, 2.0, n), "zeta": rng.uniform(0.05, 0.5, n)}
    y0 = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)])
    return y0, args


@pytest.mark.parametrize("method", METHODS, ids=lambda m: type(m).__name__)
def test_every_method_integrates_a_custom_field_with_saves(method):
    y0, args = _batch()
    ts = np.linspace(0.0, 10.0, 11)
    run = jax.jit(lambda y, a: method.solve(oscillator, y, 0.0, 10.0, a, ts=jnp.asarray(ts), components=(0, 1)))
    sol = run(jnp.asarray(y0), jax.tree.map(jnp.asarray, args))
    assert sol.saved.shape == (6, 11, 2) and sol.t_event is None and sol.t_settled is None
    assert np.all(np.asarray(sol.status) == 0)
    x, v = closed_form(ts[None, :], y0[:, :1], y0[:, 1:], args["omega"][:, None], args["zeta"][:, None])
    np.testing.assert_allclose(np.asarray(sol.saved), np.stack([x, v], axis=-1), rtol=0, atol=GLOBAL)
    np.testing.assert_allclose(np.asarray(sol.final), np.stack([x[:, -1], v[:, -1]], axis=-1), rtol=0, atol=GLOBAL)
    # Backwards in time, to the start from the state at t = 10.
    back = jax.jit(lambda y, a: method.solve(oscillator, y, 10.0, 0.0, a))(sol.final, jax.tree.map(jnp.asarray, args))
    assert np.all(np.asarray(back.status) == 0)
    np.testing.assert_allclose(np.asarray(back.final), y0, rtol=0, atol=10 * GLOBAL)  # the decay grows backwards


def test_lanes_stops_each_trajectory_at_its_event_or_its_own_end():
    assert rj.Lanes.supports_events and rj.Lanes.supports_own_t1
    n = 6
    _, args = _batch(n)
    y0 = np.column_stack([np.ones(n), np.zeros(n)])
    wd = args["omega"] * np.sqrt(1 - args["zeta"] ** 2)
    # x = e^(-zeta omega t) (cos wd t + B sin wd t), B = zeta omega / wd: first zero at
    # wd t = pi/2 + atan(B).
    root = (math.pi / 2 + np.arctan(args["zeta"] * args["omega"] / wd)) / wd
    t1 = np.where(np.arange(n) == 2, 0.5 * root, 10.0 * root)  # lane 2 ends before its event
    method = rj.Lanes(rtol=RTOL, atol=ATOL)
    sol = jax.jit(lambda y, t, a: method.solve(oscillator, y, 0.0, t, a, event=lambda t, y, a: y[0]))(
        jnp.asarray(y0), jnp.asarray(t1), jax.tree.map(jnp.asarray, args))
    t_event, final = np.asarray(sol.t_event), np.asarray(sol.final)
    assert np.all(np.asarray(sol.status) == 0)
    hit = np.arange(n) != 2
    assert np.isnan(t_event[2]) and np.all(np.isfinite(t_event[hit]))
    np.testing.assert_allclose(t_event[hit], root[hit], rtol=GLOBAL)
    np.testing.assert_allclose(final[hit, 0], 0.0, atol=GLOBAL)
    x, v = closed_form(t1[2], 1.0, 0.0, args["omega"][2], args["zeta"][2])
    np.testing.assert_allclose(final[2], [x, v], atol=GLOBAL)


@pytest.mark.parametrize("method", METHODS[1:], ids=lambda m: type(m).__name__)
def test_methods_without_events_or_tails_refuse_them(method):
    assert not method.supports_events and not method.supports_own_t1 and not method.supports_tails
    y0, args = _batch()
    with pytest.raises(ValueError, match="does not locate events"):
        method.solve(oscillator, jnp.asarray(y0), 0.0, 1.0, args, event=lambda t, y, a: y[0])


def test_a_rudder_is_rudder_t_y_of_one_trajectory_with_every_method(cfd):
    # The state y of `rudder(t, y)` is one trajectory's (k,) state with every method (the
    # lanes map it over their lanes, the one-system solve over its batch).
    rng = np.random.default_rng(7)
    y0 = np.column_stack([rng.uniform(1.2, 1.8, 5), rng.uniform(-0.2, 0.2, (5, 2)), np.zeros((5, 3))])
    rudder = lambda t, y: 0.1 - 0.5 * y[2] + 0.0 * t  # noqa: E731
    finals = [rj.simulate_final(cfd, T, y0, 20.0, rudder=rudder, method=m)[0] for m in METHODS]
    # Three methods at rtol 1e-10: the same trajectories, to the tolerance of the worst.
    for f in finals[1:]:
        np.testing.assert_allclose(f, finals[0], rtol=0, atol=1e-7)
    plain = rj.simulate_final(cfd, T, y0, 20.0, method=METHODS[0])[0]
    assert np.max(np.abs(finals[0] - plain)) > 1e-2  # the rudder acted


def test_model_field_is_the_models_rates(cfd):
    model = rj.compile_model(cfd, T)
    cur = rj.Current.from_degrees(0.3, 40.0)
    y = jnp.asarray([1.4, 0.1, -0.05, 2.0, -1.0, 0.3])
    field = rj.ModelField(model, cur, 0.05)
    got = jnp.stack(field(1.0, tuple(y)))
    np.testing.assert_array_equal(np.asarray(got), np.asarray(rj.rates(model, y, 1.0, cur, 0.05)))


_CALLS = []


class CountingLanes(rj.Lanes):
    """Lanes that records the kind of field of every `solve` (at trace time)."""

    def solve(self, field, *a, **kw):
        _CALLS.append(type(field).__name__)
        return super().solve(field, *a, **kw)


def test_the_callers_integrate_through_solve(cfd):
    method = CountingLanes(rtol=1e-6, atol=1e-8)
    _CALLS.clear()
    rj.simulate_final(cfd, T, [[1.5, 0.1, 0.0]], 5.0, method=method)
    assert _CALLS == ["ModelField"]
    _CALLS.clear()
    rj.phase_portrait(cfd, T, rj.sample_box(8, 1.5, seed=1), t1=5.0, method=method)
    assert _CALLS == ["ModelField"]
    _CALLS.clear()
    rj.run_montecarlo(cfd, T, 8, horizon=5.0, n_times=6, n_profile=3, group=8, chunk=8, method=method)
    assert _CALLS == ["ModelField"]
    _CALLS.clear()
    rj.pullout_test(cfd, T, 0.2, method=method)
    assert _CALLS == ["function", "function"]  # the program's two solves (full state, settling)


def test_lanes_take_numpy_save_times_and_arguments_as_the_other_methods_do():
    # numpy ts and args (the lanes index them with traced lane indices inside their loop).
    def decay(t, y, k):
        return (-k * y[0], -2.0 * k * y[1])

    y0, k, ts = np.ones((4, 2)), np.full(4, 0.5), np.array([1.0, 2.0])
    for method in (rj.Lanes(rtol=1e-10, atol=1e-12), rj.Vmap(rtol=1e-10, atol=1e-12)):
        sol = method.solve(decay, y0, 0.0, 2.0, k, ts=ts, components=(0,))
        np.testing.assert_allclose(np.asarray(sol.saved)[:, :, 0], np.exp(-0.5 * ts)[None].repeat(4, 0), rtol=1e-8)
