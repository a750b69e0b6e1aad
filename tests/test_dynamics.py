"""The vector fields: an independent cross-check, the model's symmetries, jit/vmap/grad."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import remus_jax as rj
from remus_jax._fields import body_current, relative_velocity
from reference import full_rates as ref_full_rates
from reference import totals

_full = jax.jit(lambda y, v, T, cur: rj.rates(rj.compile_model(v, T), y, 0.0, cur))
_rel = jax.jit(lambda nu, v, T: rj.rates(rj.compile_model(v, T), nu))

speed = st.floats(0.0, 2.0)
angle = st.floats(-math.pi, math.pi)
comp = st.floats(-2.0, 2.0)


def test_rates_of_full_states_match_independent_numpy_with_current(any_preset, rng):
    name, v = any_preset
    p = totals(name)
    for _ in range(20):
        y = rng.uniform([-1, -1, -1, -50, -50, -4], [2, 1, 1, 50, 50, 4])
        uc, beta = rng.uniform(0, 1.5), rng.uniform(-np.pi, np.pi)
        cur = rj.Current(speed=uc, direction=beta)
        np.testing.assert_allclose(
            np.asarray(_full(y, v, 8.0, cur)), ref_full_rates(y, p, 8.0, uc, beta), rtol=1e-12, atol=1e-13
        )


@given(u=comp, v=comp, r=comp)
def test_sway_yaw_mirror_symmetry(cfd, u, v, r):
    # (v, r) -> (-v, -r) maps solutions to solutions: u' is even, v' and r' are odd.
    a = np.asarray(_rel(jnp.array([u, v, r]), cfd, 8.8))
    b = np.asarray(_rel(jnp.array([u, -v, -r]), cfd, 8.8))
    np.testing.assert_allclose(b, [a[0], -a[1], -a[2]], rtol=1e-13, atol=1e-13)


@given(u=comp, v=comp, r=comp, psi=angle, uc=speed, beta=angle)
def test_relative_dynamics_do_not_depend_on_the_current(cfd, u, v, r, psi, uc, beta):
    y = jnp.array([u, v, r, 0.0, 0.0, psi])
    with_current = np.asarray(_full(y, cfd, 8.8, rj.Current(speed=uc, direction=beta)))
    calm = np.asarray(_full(y, cfd, 8.8, rj.Current(speed=0.0, direction=0.0)))
    np.testing.assert_array_equal(with_current[:3], calm[:3])
    np.testing.assert_allclose(with_current[3:5] - calm[3:5], [uc * math.cos(beta), uc * math.sin(beta)], atol=1e-14)


@given(u=comp, v=comp, r=comp, psi=angle)
def test_zero_current_ground_and_relative_velocities_agree(u, v, r, psi):
    nu = jnp.array([u, v, r])
    for cur in (None, rj.Current(speed=0.0, direction=1.0)):
        np.testing.assert_array_equal(np.asarray(rj.ground_velocity(nu, psi, cur)), np.asarray(nu))
        np.testing.assert_array_equal(np.asarray(relative_velocity(nu, psi, cur)), np.asarray(nu))


@given(u=comp, v=comp, r=comp, psi=angle, uc=speed, beta=angle)
def test_ground_and_relative_velocity_are_inverse(u, v, r, psi, uc, beta):
    nu_r = jnp.array([u, v, r])
    cur = rj.Current(speed=uc, direction=beta)
    back = relative_velocity(rj.ground_velocity(nu_r, psi, cur), psi, cur)
    np.testing.assert_allclose(np.asarray(back), np.asarray(nu_r), atol=1e-14)
    # Eq. 8: the body-frame current has the current's speed.
    uc_b, vc_b = body_current(psi, cur)
    assert math.hypot(float(uc_b), float(vc_b)) == pytest.approx(uc, abs=1e-14)


@given(u=comp, v=comp, r=comp, psi=angle, uc=speed, beta=angle, theta=angle)
def test_rotating_heading_and_current_together_rotates_the_track_velocity(cfd, u, v, r, psi, uc, beta, theta):
    a = np.asarray(_full(jnp.array([u, v, r, 0.0, 0.0, psi]), cfd, 8.8, rj.Current(speed=uc, direction=beta)))
    b = np.asarray(_full(jnp.array([u, v, r, 3.0, -2.0, psi + theta]), cfd, 8.8, rj.Current(speed=uc, direction=beta + theta)))
    np.testing.assert_allclose(b[:3], a[:3], rtol=1e-13, atol=1e-13)
    c, s = math.cos(theta), math.sin(theta)
    np.testing.assert_allclose(b[3:5], [c * a[3] - s * a[4], s * a[3] + c * a[4]], atol=1e-12)
    assert b[5] == a[5]


def test_from_degrees_and_velocity():
    cur = rj.Current.from_degrees(0.5, 90.0)
    np.testing.assert_allclose(np.asarray(cur.velocity), [0.0, 0.5], atol=1e-15)
    with pytest.raises(rj.ParameterError, match="current.speed"):
        rj.Current(speed=-0.1, direction=0.0)
    with pytest.raises(rj.ParameterError, match="current.direction"):
        rj.Current(speed=0.1, direction=float("nan"))


def test_vmap_over_states_and_over_vehicles(cfd, prestero):
    states = jnp.array([[1.5, 0.1, -0.2], [1.0, -0.3, 0.4], [0.2, 0.0, 0.0]])
    def rel(nu, v, T):
        return rj.rates(rj.compile_model(v, T), nu)

    per_state = jax.vmap(rel, in_axes=(0, None, None))(states, cfd, 8.8)
    np.testing.assert_allclose(per_state[1], rel(states[1], cfd, 8.8), rtol=1e-15)
    batch = rj.stack_vehicles([cfd, prestero])
    per_vehicle = jax.vmap(rel, in_axes=(None, 0, None))(states[0], batch, 8.8)
    np.testing.assert_allclose(per_vehicle[1], rel(states[0], prestero, 8.8), rtol=1e-15)
    # Batched leading axes also broadcast without vmap.
    np.testing.assert_allclose(rel(states, cfd, 8.8), per_state, rtol=1e-15)


def test_grad_with_respect_to_a_vehicle_field_matches_finite_differences(cfd):
    nu = jnp.array([1.2, 0.2, -0.3])

    def yaw_accel(area):
        return rj.rates(rj.compile_model(rj.with_rudder(cfd, area=area), 8.8), nu)[2]

    g = float(jax.grad(yaw_accel)(0.00665))
    h = 1e-7
    fd = (float(yaw_accel(0.00665 + h)) - float(yaw_accel(0.00665 - h))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-7)
    # A gradient with respect to the whole vehicle pytree.
    gv = jax.grad(lambda v: rj.rates(rj.compile_model(v, 8.8), nu)[1])(cfd)
    # v' depends on Yv|v| through K = (b1 - E g1)/(1 - EF) only, b1 = Yv|v|/(m + a22).
    c = rj.reduced_coefficients(cfd)
    expected = float(nu[1] * abs(nu[1])) / (float(cfd.hull.m + cfd.hull.a22) * float(1 - c.E * c.F))
    assert float(gv.hull.Yvv) == pytest.approx(expected, rel=1e-12)
