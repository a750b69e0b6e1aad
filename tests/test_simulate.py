"""Integration: an independent scipy cross-check, per-trajectory status, the current's invariance."""

import math

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
from hypothesis import given
from hypothesis import strategies as st

import remus_jax as rj
from reference import full_rates as ref_full_rates
from reference import totals

TS = np.linspace(0.0, 30.0, 7)


def test_trajectory_matches_scipy_with_independent_eq10(any_preset):
    name, v = any_preset
    p, T = totals(name), float(rj.thrust_for_speed(v, 1.5))
    y0 = np.array([1.4, 0.05, -0.02, 0.0, 0.0, 0.3])
    uc, beta = 0.4, 1.1
    traj = rj.simulate(v, T, y0, TS, current=rj.Current(speed=uc, direction=beta))
    ref = scipy.integrate.solve_ivp(
        lambda t, y: ref_full_rates(y, p, T, uc, beta), (TS[0], TS[-1]), y0, t_eval=TS,
        method="DOP853", rtol=1e-12, atol=1e-12,
    )
    assert int(traj.status) == 0
    np.testing.assert_allclose(np.asarray(traj.ys), ref.y.T, rtol=1e-6, atol=1e-6)


def test_uncontrolled_vehicle_settles_into_a_turning_circle(cfd):
    T = float(rj.thrust_for_speed(cfd, 1.5))
    traj = rj.simulate(cfd, T, [1.5, 0.01, 0.0], [0.0, 200.0])
    turns = [e for e in rj.find_equilibria(cfd, T) if e.stable]
    final = np.asarray(traj.ys[-1])
    assert min(np.max(np.abs(final - e.state)) for e in turns) < 1e-7


def test_batch_reports_per_trajectory_status_and_never_a_silent_nan(cfd):
    # A large reverse surge makes the stiff-free but fast dynamics need many steps: with a
    # tiny step budget those trajectories stop with status 1 while the others succeed.
    y0 = np.array([[1.5, 0.0, 0.0], [1.4, 0.1, 0.1], [50.0, 40.0, 30.0]])
    traj = rj.simulate(cfd, 8.8, y0, [0.0, 50.0], max_steps=60)
    status = np.asarray(traj.status)
    assert status.shape == (3,)
    assert status[0] == 0
    assert status[2] != 0
    assert rj.Status(int(status[2])) in (rj.Status.max_steps_reached, rj.Status.non_finite)
    # A successful trajectory's states are all finite.
    assert np.all(np.isfinite(np.asarray(traj.ys[0])))


angle = st.floats(-math.pi, math.pi)


@given(theta=angle, psi0=angle, beta=angle, uc=st.floats(0.0, 1.0))
def test_rotating_current_and_heading_together_rotates_the_track(cfd, theta, psi0, beta, uc):
    y0a = np.array([1.3, 0.1, -0.05, 0.0, 0.0, psi0])
    y0b = y0a.copy()
    y0b[5] += theta
    # The step controller sees x, y and psi too, so the two runs take different steps:
    # they agree to the integration tolerance, set tight here.
    tol = dict(rtol=1e-11, atol=1e-12)
    a = np.asarray(rj.simulate(cfd, 8.8, y0a, TS[:3], current=rj.Current(speed=uc, direction=beta), **tol).ys)
    b = np.asarray(rj.simulate(cfd, 8.8, y0b, TS[:3], current=rj.Current(speed=uc, direction=beta + theta), **tol).ys)
    np.testing.assert_allclose(b[:, :3], a[:, :3], rtol=1e-9, atol=1e-9)
    c, s = math.cos(theta), math.sin(theta)
    np.testing.assert_allclose(b[:, 3], c * a[:, 3] - s * a[:, 4], atol=1e-8)
    np.testing.assert_allclose(b[:, 4], s * a[:, 3] + c * a[:, 4], atol=1e-8)
    np.testing.assert_allclose(b[:, 5] - a[:, 5], theta, atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(y0=[np.nan, 0, 0]), "y0"),
        (dict(y0=[1.0, 0.0]), "y0"),
        (dict(ts=[0.0]), "ts"),
        (dict(ts=[0.0, 1.0, 0.5]), "ts"),
        (dict(ts=[0.0, np.inf]), "ts"),
        (dict(thrust=-1.0), "thrust"),
    ],
)
def test_bad_simulation_input_is_refused_before_tracing(cfd, kwargs, field):
    args = dict(vehicle=cfd, thrust=8.8, y0=[1.5, 0.0, 0.0], ts=[0.0, 1.0])
    args.update(kwargs)
    with pytest.raises(rj.ParameterError, match=field):
        rj.simulate(**args)


def test_the_chosen_solver_is_the_one_that_integrates(cfd):
    # At a loose tolerance Tsit5 and Heun (second order; cheap to compile) end measurably
    # apart, and the package's Heun run is exactly diffrax's own Heun solve of the same
    # equations.
    y0, ts = np.array([1.4, 0.1, 0.05]), np.array([0.0, 5.0])
    a = np.asarray(rj.simulate(cfd, 8.8, y0, ts, rtol=1e-4, atol=1e-6).ys[-1])
    b = np.asarray(rj.simulate(cfd, 8.8, y0, ts, solver=diffrax.Heun(), rtol=1e-4, atol=1e-6).ys[-1])
    model = rj.compile_model(cfd, 8.8)
    sol = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, y, _: rj.rates(model, y)), diffrax.Heun(), 0.0, 5.0, None,
                              jnp.asarray(y0), stepsize_controller=diffrax.PIDController(rtol=1e-4, atol=1e-6))
    np.testing.assert_allclose(b, np.asarray(sol.ys[-1]), rtol=1e-14, atol=1e-14)
    assert np.max(np.abs(a - b)) > 1e-7


@pytest.mark.parametrize("method", [rj.Lanes(), rj.OneSystem()])
def test_batched_final_states_match_vmap_and_scipy(cfd, method):
    rng = np.random.default_rng(5)
    y0 = rng.uniform([0.3, -0.7, -0.7], [2.2, 0.7, 0.7], size=(40, 3))
    one, s1 = rj.simulate_final(cfd, 8.8, y0, 30.0, method=method)
    vm, s2 = rj.simulate_final(cfd, 8.8, y0, 30.0, method=rj.Vmap())
    assert np.all(s1 == 0) and np.all(s2 == 0)
    np.testing.assert_allclose(one, vm, atol=1e-7)
    p = totals("cfd")
    from reference import eq10_rates

    for i in (0, 17, 39):
        ref = scipy.integrate.solve_ivp(lambda t, y: eq10_rates(y, p, 8.8), (0, 30), y0[i], method="DOP853", rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one[i], ref.y[:, -1], atol=1e-7)


@pytest.mark.parametrize("method", [rj.Lanes(), rj.OneSystem()])
def test_a_trajectory_that_blows_up_is_stopped_without_stopping_the_others(cfd, method):
    # Backwards in time the surge drag blows up u in finite time (about 3.6 s from u = 2.2).
    y0 = np.array([[1.5, 0.0, 0.0], [2.2, 0.0, 0.0], [1.5, 0.0, 0.0]])
    T = 3.91 * 1.5**2
    final, status = rj.simulate_final(cfd, T, y0, -6.0, method=method)
    assert list(status) == [0, 4, 0]
    np.testing.assert_allclose(final[[0, 2]], [[1.5, 0, 0]] * 2, atol=1e-12)


@pytest.mark.parametrize("method", [rj.Lanes(max_steps=60), rj.OneSystem(max_steps=60)])
def test_too_many_steps_is_reported_per_trajectory(cfd, method):
    # OneSystem fails as a whole and falls back to the vmapped solver; Lanes counts each
    # trajectory's own steps.
    y0 = np.array([[1.5, 0.0, 0.0], [50.0, 40.0, 30.0]])
    final, status = rj.simulate_final(cfd, 8.8, y0, 50.0, method=method)
    assert status[0] == 0 and status[1] == 1
    assert np.all(np.isfinite(final[0]))


def test_lanes_with_a_current_match_vmap_and_do_not_depend_on_the_batch(cfd):
    rng = np.random.default_rng(8)
    y0 = np.zeros((12, 6))
    y0[:, :3] = rng.uniform([1.0, -0.3, -0.3], [1.8, 0.3, 0.3], size=(12, 3))
    y0[:, 5] = rng.uniform(-1, 1, 12)
    cur = rj.Current.from_degrees(0.4, 70.0)
    lanes, s1 = rj.simulate_final(cfd, 8.8, y0, 40.0, current=cur)
    vm, s2 = rj.simulate_final(cfd, 8.8, y0, 40.0, current=cur, method=rj.Vmap())
    assert np.all(s1 == 0) and np.all(s2 == 0)
    np.testing.assert_allclose(lanes, vm, atol=1e-6)
    # Each trajectory has its own steps: alone it ends where it ends in the batch.
    alone, _ = rj.simulate_final(cfd, 8.8, y0[3:4], 40.0, current=cur)
    np.testing.assert_allclose(alone[0], lanes[3], rtol=1e-12, atol=1e-12)
    with pytest.raises(TypeError):  # Lanes is Tsit5 only: it has no solver to choose
        rj.Lanes(solver=diffrax.Dopri5())


def test_simulate_final_refuses_bad_input(cfd):
    with pytest.raises(rj.ParameterError, match="method"):
        rj.simulate_final(cfd, 8.8, np.ones((2, 3)), 1.0, method="euler")
    with pytest.raises(rj.ParameterError, match="t1"):
        rj.simulate_final(cfd, 8.8, np.ones((2, 3)), 0.0)
    with pytest.raises(rj.ParameterError, match="y0"):
        rj.simulate_final(cfd, 8.8, np.full((2, 3), np.nan), 1.0)


def test_a_reduced_quantity_is_saved_instead_of_the_state(cfd):
    y0 = np.array([[1.3, 0.1, 0.0, 0.0, 0.0, 0.0], [1.0, -0.2, 0.3, 5.0, 1.0, 1.0]])
    ts = np.linspace(0.0, 20.0, 5)
    cur = rj.Current(speed=0.3, direction=1.0)
    full = rj.simulate(cfd, 8.8, y0, ts, current=cur)
    red = rj.simulate(cfd, 8.8, y0, ts, current=cur, save_fn=lambda t, y: {"xy": y[3:5], "speed": jnp.hypot(y[0], y[1])})
    assert red.ys["xy"].shape == (2, 5, 2) and red.ys["speed"].shape == (2, 5)
    np.testing.assert_allclose(np.asarray(red.ys["xy"]), np.asarray(full.ys[..., 3:5]), atol=1e-12)
    np.testing.assert_allclose(np.asarray(red.ys["speed"]), np.hypot(full.ys[..., 0], full.ys[..., 1]), atol=1e-12)
    np.testing.assert_array_equal(np.asarray(red.status), 0)


def test_a_batch_of_vehicles_is_refused_by_the_integrators(cfd, prestero):
    batch = rj.stack_vehicles([cfd, prestero])
    with pytest.raises(rj.ParameterError, match="single vehicle"):
        rj.simulate(batch, 8.8, [1.5, 0.0, 0.0], [0.0, 1.0])
    with pytest.raises(rj.ParameterError, match="single vehicle"):
        rj.simulate_final(batch, 8.8, np.ones((2, 3)), 1.0)
    with pytest.raises(rj.ParameterError, match="single vehicle"):
        rj.run_montecarlo(batch, 8.8, 4, horizon=1.0)
