"""Fin stall (`Rudder.stall_angle`): nothing changes without it, and with it the fin's
lift saturates, as the independent numpy model (hull share plus a clipped fin force,
tests/reference.py) says."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax._model import FinStall
from reference import RUDDER, fin_rates, totals

U0 = 1.5


def with_stall(vehicle, angle):
    return eqx.tree_at(lambda v: v.rudder.stall_angle, vehicle, rj.Rudder(**RUDDER, stall_angle=angle).stall_angle)


@pytest.fixture(scope="module")
def sample():
    """Random forward states and rudder angles, many beyond a 10-degree stall."""
    rng = np.random.default_rng(12)
    n = 400
    y = np.column_stack([rng.uniform(0.3, 2.0, n), rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n)])
    return y, rng.uniform(-0.3, 0.3, n)


def rates_of(model, y, dr):
    """The vector field at each (state, rudder angle), evaluated eagerly (op by op)."""
    return np.asarray(jax.vmap(lambda s, d: rj.rates(model, s, rudder=d))(jnp.asarray(y), jnp.asarray(dr)))


def test_without_stall_the_model_keeps_the_linear_fin_vector_field():
    v = rj.preset("cfd")
    assert np.isinf(float(v.rudder.stall_angle))
    assert rj.compile_model(v, speed=U0).stall is None  # the same operations as the linear fin model
    assert rj.compile_model(with_stall(v, 0.2), speed=U0).stall is not None
    # A batch in which one vehicle stalls keeps the stall for all.
    assert rj.compile_model(rj.stack_vehicles([v, with_stall(v, 0.2)]), speed=U0).stall is not None


def test_an_infinite_or_unreached_stall_angle_changes_nothing_bit_for_bit(sample):
    y, dr = sample
    v = rj.preset("cfd")
    base = rj.compile_model(v, speed=U0)
    ref = rates_of(base, y, dr)
    alpha = dr - (y[:, 1] + RUDDER["arm"] * y[:, 2]) / y[:, 0]
    for angle in (np.inf, 2 * np.max(np.abs(alpha))):  # beyond every angle of attack in the sample
        forced = eqx.tree_at(lambda m: m.stall, base, FinStall(arm=v.rudder.arm, angle=jnp.asarray(angle)),
                             is_leaf=lambda x: x is None)
        got = rates_of(forced, y, dr)
        assert np.array_equal(got.view(np.int64), ref.view(np.int64))
    # No rudder input: the fin still sees the angle of attack of the motion.
    forced = eqx.tree_at(lambda m: m.stall, base, FinStall(arm=v.rudder.arm, angle=jnp.asarray(np.inf)),
                         is_leaf=lambda x: x is None)
    a = np.asarray(jax.vmap(lambda s: rj.rates(base, s))(jnp.asarray(y)))
    b = np.asarray(jax.vmap(lambda s: rj.rates(forced, s))(jnp.asarray(y)))
    assert np.array_equal(a.view(np.int64), b.view(np.int64))


@pytest.mark.parametrize("stall_deg", [10.0, 25.0])
def test_a_stalled_fin_matches_the_independent_clipped_fin_force(sample, stall_deg):
    y, dr = sample
    s = np.deg2rad(stall_deg)
    v = with_stall(rj.preset("cfd"), s)
    model = rj.compile_model(v, speed=U0)
    T = float(model.thrust)
    got = rates_of(model, y, dr)
    ref = np.array([fin_rates(yy, totals("cfd"), T, d, stall_angle=s) for yy, d in zip(y, dr)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)
    alpha = dr - (y[:, 1] + RUDDER["arm"] * y[:, 2]) / y[:, 0]
    stalled = np.abs(alpha) > s
    assert 0.1 < stalled.mean() < 0.9  # the sample has both
    linear = rates_of(rj.compile_model(rj.preset("cfd"), speed=U0), y, dr)
    assert np.all(np.any(got[stalled] != linear[stalled], axis=1))
    np.testing.assert_array_equal(got[~stalled], linear[~stalled])


def test_beyond_the_stall_more_rudder_gives_no_more_force():
    s = np.deg2rad(12.0)
    model = rj.compile_model(with_stall(rj.preset("cfd"), s), speed=U0)
    nu = jnp.asarray([1.4, 0.05, 0.1])  # alpha = dr - (v + xfin r)/u = dr + 0.0099
    rates = [np.asarray(rj.rates(model, nu, rudder=np.deg2rad(d))) for d in (13.0, 20.0, 40.0)]
    np.testing.assert_allclose(rates[1], rates[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(rates[2], rates[0], rtol=0, atol=1e-15)
    below = np.asarray(rj.rates(model, nu, rudder=np.deg2rad(5.0)))
    assert np.all(np.abs(below[1:] - rates[0][1:]) > 1e-3)  # below the stall, the rudder still acts
    # The saturated lift is rho cLa Sfin u^2 s at the fin: the independent model's.
    T = float(model.thrust)
    np.testing.assert_allclose(rates[0], fin_rates(np.asarray(nu), totals("cfd"), T, 0.5, stall_angle=s), atol=1e-14)


def test_stall_leaves_the_jacobian_at_x0_unchanged():
    v = rj.preset("cfd")
    stalled = with_stall(v, np.deg2rad(8.0))
    T = float(rj.thrust_for_speed(v, U0))
    np.testing.assert_allclose(rj.jacobian(stalled, T), rj.jacobian(v, T), rtol=1e-15, atol=0)


def test_equilibria_of_a_stalling_vehicle_are_roots_of_the_independent_model():
    s = np.deg2rad(15.0)
    v = with_stall(rj.preset("cfd"), s)
    T = float(rj.thrust_for_speed(v, U0))
    eqs = [e for e in rj.find_equilibria(v, T, rudder=np.deg2rad(10.0)) if e.u > 0]
    assert eqs
    for e in eqs:
        assert np.max(np.abs(fin_rates(e.state, totals("cfd"), T, np.deg2rad(10.0), stall_angle=s))) < 1e-12


def test_the_spiral_curve_of_a_stalling_vehicle():
    # Stalled at 15 deg, the fins of the paper's turns (angle of attack about 24 deg) give
    # no more lift, whatever the rudder angle within +-13.6 deg: both stable turns persist
    # at every rudder angle, and the loop spans the whole range.
    s = np.deg2rad(15.0)
    v = with_stall(rj.preset("cfd"), s)
    T = float(rj.thrust_for_speed(v, U0))
    c = rj.spiral_curve(v, T)
    assert c.ok and not c.folds
    md = float(v.rudder.max_deflection)
    assert c.bistable() == [(-md, md)] and c.loop_width_deg == pytest.approx(2 * 13.6, abs=1e-12)
    worst = max(np.max(np.abs(fin_rates(x, totals("cfd"), T, dr, stall_angle=s))) for x, dr in zip(c.state, c.rudder))
    assert worst < 1e-10 * U0**2
    # Where the saddles' fin begins to stall the curve has a corner, not a fold.
    corners = [b for m in c.marches for b in m.branch_points if b.kind == "corner"]
    assert len(corners) == 2
    for b in corners:
        x = b.x * U0
        assert abs(abs(b.p - (x[1] + RUDDER["arm"] * x[2]) / x[0]) - s) < 1e-7
