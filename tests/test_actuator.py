"""The one rudder actuator model (remus_jax/_actuator.py): its rate against an independent
numpy writing of the lag, the rate clip and the saturation; the ideal ramp as the lag's
limit T -> 0; the step (no rate limit); and that the closed loop, the reverse spiral and
the manoeuvres' program move their rudders by it."""

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax._actuator import Actuator, RudderRamp
from remus_jax._control._controllers import RUDDER, HeadingAutopilot, closed_loop_components
from remus_jax._manoeuvre._pullout import _reverse_field
from remus_jax._model import compile_model

MAX = math.radians(13.6)


def assert_ulp(got, want):
    """Equal to rounding: XLA may divide by a broadcast number as a multiplication by its
    reciprocal (the two roundings differ by up to 1 ulp of the quotient, 2.2e-16 of it), so
    a value of the lag is within 2 ulp of numpy's correctly rounded one; exact values (0,
    +-R) are equal."""
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=4.5e-16, atol=0)


def numpy_rate(c, d, T, R, M):
    """delta' written again from docs/manoeuvres.md, "The rudder: an actuator and a
    program": the command saturated at +-M, then the lag (sat(c) - d)/T clipped at +-R; for
    T = 0 its limit, R towards the command (0 at it); T = 0 with R = inf: a step, the state
    unmoved."""
    s = min(max(c, -M), M)
    if T == 0:
        if math.isinf(R):
            return 0.0
        return 0.0 if s == d else math.copysign(R, s - d)
    return min(max((s - d) / T, -R), R)


def cases(seed=0, n=400):
    """Commands and angles within and beyond +-MAX (some at the command and at the
    saturation), time constants (0 among them) and rate limits (inf among them)."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-2.0 * MAX, 2.0 * MAX, n)
    d = rng.uniform(-MAX, MAX, n)
    d[::7] = np.clip(c[::7], -MAX, MAX)  # at the (saturated) command
    T = rng.choice([0.0, 1e-4, 0.05, 0.1, 2.0], n)
    R = rng.choice([math.radians(5.0), math.radians(20.0), 1.0, math.inf], n)
    return c, d, T, R


def test_the_rate_is_the_lag_clipped_at_the_rate_limit_of_the_saturated_command():
    c, d, T, R = cases()
    want = np.array([numpy_rate(*a, MAX) for a in zip(c, d, T, R)])
    assert_ulp(Actuator(MAX, R, T).rate(c, d), want)
    # jit and vmap see the same function.
    one = jax.jit(jax.vmap(lambda c, d, T, R: Actuator(MAX, R, T).rate(c, d)))
    assert_ulp(one(c, d, T, R), want)


def test_saturation_and_the_step_without_a_rate_limit():
    c, d, _, _ = cases(1)
    a = Actuator(MAX, math.inf, 0.0)
    assert bool(a.steps)
    np.testing.assert_array_equal(np.asarray(a.saturate(c)), np.clip(c, -MAX, MAX))
    # A step: the angle is the saturated command, whatever the state; the state stays.
    np.testing.assert_array_equal(np.asarray(a.angle(c, d)), np.clip(c, -MAX, MAX))
    np.testing.assert_array_equal(np.asarray(a.rate(c, d)), 0.0)
    # A lag, or a finite rate, does not step: the angle is the state.
    for other in (Actuator(MAX, math.inf, 0.1), Actuator(MAX, 0.2, 0.0)):
        assert not bool(other.steps)
        np.testing.assert_array_equal(np.asarray(other.angle(c, d)), d)
    # No rate limit with a lag: the pure lag, unclipped.
    assert_ulp(Actuator(MAX, math.inf, 0.1).rate(c, d), (np.clip(c, -MAX, MAX) - d) / 0.1)
    # The ramp of a step takes no time; of a rudder at its command, it holds (no end).
    ramp, duration = a.ramp(0.0, np.array([0.0, 0.1]), np.array([0.2, 0.1]))
    np.testing.assert_array_equal(np.asarray(duration), [0.0, np.inf])
    np.testing.assert_array_equal(np.asarray(ramp.rate), [0.0, 0.0])


def test_the_ideal_ramp_is_the_rate_limit_towards_the_command():
    R = math.radians(10.0)
    a = Actuator(MAX, R, 0.0)
    delta = np.array([0.0, 0.2, 0.1, -0.05])
    command = np.array([0.3, -0.1, 0.1, -1.0])  # the last beyond the maximum deflection
    ramp, duration = a.ramp(2.0, delta, command)
    target = np.clip(command, -MAX, MAX)
    np.testing.assert_array_equal(np.asarray(ramp.rate), [R, -R, 0.0, -R])
    assert_ulp(duration, np.where(target == delta, np.inf, np.abs(target - delta) / R))
    # At its end the ramp is at the command (to rounding: angle + rate |gap|/rate, a few
    # ulp of the angles).
    end = np.asarray(ramp(2.0 + np.where(np.isfinite(duration), duration, 0.0)))
    np.testing.assert_allclose(end, target, rtol=0, atol=2e-16)
    # RudderRamp is angle + rate (t - t0).
    t = np.linspace(2.0, 5.0, 7)
    np.testing.assert_array_equal(np.asarray(RudderRamp(2.0, 0.1, -0.2)(t)), 0.1 + -0.2 * (t - 2.0))


@pytest.mark.parametrize("T", [1e-2, 1e-3, 1e-4])
def test_the_lag_tends_to_the_ramp_as_its_time_constant_goes_to_zero(T):
    # From 0 under a command of 10 deg held, at 10 deg/s: the lag moves at the rate limit
    # until within R T of the command (at t1 = (s - R T)/R), then decays to it as
    # s - R T exp(-(t - t1)/T). The ideal ramp reaches s at s/R; the gap between the two
    # grows to R T/e there and shrinks after: the lag tends to the ramp as T -> 0, its
    # largest distance R T/e. Integrated by diffrax at rtol 1e-10, atol 1e-13.
    R, s = math.radians(10.0), math.radians(10.0)
    lag = Actuator(MAX, R, T)
    ramp, duration = Actuator(MAX, R, 0.0).ramp(0.0, 0.0, s)
    assert float(duration) == pytest.approx(1.0, rel=1e-15)
    ts = np.unique(np.concatenate([np.linspace(0.0, 2.0, 401), [float(duration)]]))
    sol = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, d, _: lag.rate(s, d)), diffrax.Tsit5(), 0.0, 2.0, None,
                              jnp.asarray(0.0), saveat=diffrax.SaveAt(ts=ts),
                              stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-13), max_steps=100_000)
    delta = np.asarray(sol.ys)
    ideal = np.where(ts < float(duration), np.asarray(ramp(ts)), s)
    gap = np.abs(delta - ideal)
    # To the integration's tolerance: rtol 1e-10 of 0.17 rad is 2e-11 a step, and the
    # step across the kink at t1 (where the clip lets go) errs by up to about 1e-10 in
    # the dense output: allowed 1e-9.
    allow = 1e-9
    assert np.max(gap) == pytest.approx(R * T / math.e, rel=0, abs=allow)
    assert ts[np.argmax(gap)] == pytest.approx(float(duration), abs=1e-12)
    # Never beyond the command, and at the rate limit before t1.
    assert np.all(delta <= s + allow)
    before = ts <= (s - R * T) / R
    np.testing.assert_allclose(delta[before], R * ts[before], rtol=0, atol=allow)


def test_the_closed_loop_moves_its_rudder_by_the_actuator(cfd, cfd_thrust):
    model = compile_model(cfd, cfd_thrust)
    c, d, _, _ = cases(2, 64)
    pilot = HeadingAutopilot(actuator_time=0.1)
    rng = np.random.default_rng(3)
    y = tuple(np.full(64, x) for x in (1.5, 0.0, 0.0, 0.0, 0.0, 0.0)) + (d,) + tuple(rng.normal(size=(2, 64))) + \
        tuple(np.zeros((4, 64)))
    for R in (math.radians(10.0), math.inf):
        # The loop broken at the command (`command=`): the rudder's rate is the actuator's.
        out = closed_loop_components(model, pilot, 0.0, y, rj.CalmWater(), MAX, R, command=c)
        want = [numpy_rate(ci, di, 0.1, R, MAX) for ci, di in zip(c, d)]
        assert_ulp(out[RUDDER], want)
        np.testing.assert_array_equal(np.asarray(out[RUDDER]), np.asarray(Actuator(MAX, R, 0.1).rate(c, d)))


@pytest.mark.parametrize("rate", [math.radians(20.0), math.inf])
def test_the_reverse_spirals_loop_moves_its_rudder_by_the_actuator(cfd, cfd_thrust, rate):
    model = compile_model(cfd, cfd_thrust)
    kp, ki, lag, r_c = -1.5, -0.4, 0.0 if math.isinf(rate) else 0.05, 0.1
    field = _reverse_field(model, kp, ki, Actuator(MAX, rate, lag))
    rng = np.random.default_rng(4)
    for _ in range(8):
        y = np.array([1.5, rng.normal(0, 0.05), rng.normal(0, 0.2), rng.normal(0, 0.3), rng.uniform(-MAX, MAX)])
        dy = np.asarray(field(0.0, jnp.asarray(y), r_c))
        command = min(max(kp * (y[2] - r_c) + ki * y[3], -MAX), MAX)
        assert_ulp(dy[4], numpy_rate(command, y[4], lag, rate, MAX))
        assert dy[3] == y[2] - r_c
        # The vehicle sees the state's angle, or the command where the rudder steps.
        dr = command if math.isinf(rate) else y[4]
        np.testing.assert_array_equal(dy[:3], np.asarray(rj.rates(model, y[:3], rudder=dr)))


def test_the_programs_rudder_moves_on_the_actuators_ramps(cfd, cfd_thrust):
    # A turning circle at 10 deg/s: its first piece is the ramp from 0 to the rudder angle,
    # the rate and duration of `Actuator.ramp`; the rudder then holds.
    rate = math.radians(10.0)
    tc = rj.turning_test(cfd, cfd_thrust, 0.2, rate_limit=rate)
    assert tc.status_name == "success" and tc.rate_limit == rate
    ramp, duration = Actuator(rate_limit=rate).ramp(0.0, 0.0, 0.2)
    p = tc.pieces
    assert p.rudder[0] == 0.0 and p.rate[0] == float(ramp.rate)
    assert p.t[1] == float(duration) and p.rudder[1] == 0.2
    np.testing.assert_array_equal(p.rate[1:], 0.0)
    assert tc.to_dict()["rudder_rate"] == rate  # the JSON key stays
