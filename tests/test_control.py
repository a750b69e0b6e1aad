"""The closed loop: heading autopilot and line of sight on the nominal CFD vehicle, checked
against an independent scipy closed loop on the numpy reference model (tests/reference.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import remus_jax as rj
from remus_jax._control import HeadingAutopilot, LineOfSight, simulate_closed_loop

import reference as ref

U0 = 1.5
# One pair of methods at tight tolerances for every run here (each compiles once).
LANES, VMAP = rj.Lanes(rtol=1e-10, atol=1e-12), rj.Vmap(rtol=1e-10, atol=1e-12)
METHODS = {"lanes": LANES, "vmap": VMAP}
CROSS = rj.Current(speed=0.3, direction=math.pi / 2)  # 0.3 m/s across a path along x


@pytest.fixture(scope="module")
def vehicle():
    return rj.preset("cfd")


@pytest.fixture(scope="module")
def thrust(vehicle):
    return rj.thrust_for_speed(vehicle, U0)


def scipy_closed_loop(y0, t_eval, *, kp, ki, kd, kv=0.0, heading=0.0, ta=0.1, tt=1.0, max_deflection,
                      rate_limit=math.inf, lookahead=None, sigma=0.0, current=(0.0, 0.0)):
    """The closed loop written again from docs/control.md: the reference model's fin forces
    (Eq. 10 with the rudder, solved with its mass matrix), Eq. 16 with the current, a
    first-order rate-limited actuator, PID with back-calculation, (integral) LOS along x,
    and the running costs (the integrals of e_cross^2, e^2, delta^2 and |delta'|)."""
    p = ref.totals("cfd")
    T = -p["Xuu"] * U0**2
    cs, cd = current

    def f(t, s):
        u, v, r, x, y, psi, d, integ, z = s[:9]
        du = ref.fin_rates((u, v, r), p, T, d)
        if lookahead is None:
            psi_d, dz = heading, 0.0
            cross = -(x - y0[3]) * math.sin(heading) + (y - y0[4]) * math.cos(heading)
        else:
            cross = y
            w = y + sigma * z
            psi_d = -math.atan(w / lookahead)
            dz = lookahead * y / (lookahead**2 + w**2) if sigma else 0.0
        e = math.atan2(math.sin(psi - psi_d), math.cos(psi - psi_d))
        c = kp * e + kd * r + kv * v + integ
        cs_ = min(max(c, -max_deflection), max_deflection)
        dd = min(max((cs_ - d) / ta, -rate_limit), rate_limit)
        return [*du, u * math.cos(psi) - v * math.sin(psi) + cs * math.cos(cd),
                u * math.sin(psi) + v * math.cos(psi) + cs * math.sin(cd), r, dd, ki * e + (cs_ - c) / tt, dz,
                cross**2, e**2, d**2, abs(dd)]

    sol = solve_ivp(f, (0.0, t_eval[-1]), list(y0) + [0.0] * 7, t_eval=t_eval, method="DOP853", rtol=1e-11,
                    atol=1e-12)
    assert sol.success
    return sol.y.T


# ---------------------------------------------------------------------------------------
# Construction


def test_controllers_refuse_bad_fields_by_name():
    with pytest.raises(rj.ParameterError) as e:
        HeadingAutopilot(actuator_time=0.0)
    assert e.value.field == "autopilot.actuator_time"
    with pytest.raises(rj.ParameterError) as e:
        HeadingAutopilot(kp=float("nan"))
    assert e.value.field == "autopilot.kp"
    with pytest.raises(rj.ParameterError) as e:
        LineOfSight(lookahead=-1.0)
    assert e.value.field == "los.lookahead"
    with pytest.raises(rj.ParameterError) as e:
        LineOfSight(ki=-0.1)
    assert e.value.field == "los.ki"
    with pytest.raises(rj.ParameterError) as e:
        LineOfSight.from_waypoints((1.0, 2.0), (1.0, 2.0))
    assert e.value.field == "end"
    los = LineOfSight.from_waypoints((0.0, 0.0), (0.0, 10.0))
    assert float(los.course) == pytest.approx(math.pi / 2)


def test_simulate_closed_loop_refuses_bad_inputs(vehicle, thrust):
    ap = HeadingAutopilot()
    with pytest.raises(rj.ParameterError) as e:
        simulate_closed_loop(vehicle, thrust, ap, np.zeros(3), 10.0)
    assert e.value.field == "y0"
    with pytest.raises(rj.ParameterError) as e:
        simulate_closed_loop(vehicle, thrust, ap, np.zeros((2, 6)), 10.0, current=rj.Current(speed=jnp.ones(3) * 0.1,
                                                                                              direction=0.0))
    assert e.value.field == "current"
    with pytest.raises(rj.ParameterError) as e:
        simulate_closed_loop(vehicle, thrust, ap, np.zeros(6), 10.0, ts=[0.0, 11.0])
    assert e.value.field == "ts"
    with pytest.raises(rj.ParameterError) as e:
        simulate_closed_loop(vehicle, thrust, "pid", np.zeros(6), 10.0)
    assert e.value.field == "controller"
    with pytest.raises(rj.ParameterError) as e:
        simulate_closed_loop(vehicle, thrust, ap, np.zeros(6), 10.0, method="rk4")
    assert e.value.field == "method"


# ---------------------------------------------------------------------------------------
# The defaults keep the unstable nominal vehicle on a heading and on a track


def test_the_nominal_vehicle_is_straight_line_unstable(vehicle):
    assert not bool(rj.stability_criteria(vehicle).stable)


@pytest.fixture(scope="module")
def heading_runs(vehicle, thrust):
    # A 20 deg heading change from straight running, and a start with a yaw rate; the
    # rudder rate-limited at 20 deg/s.
    v = eqx_rate(vehicle, math.radians(20.0))
    y0 = np.array([[U0, 0.0, 0.0, 0.0, 0.0, 0.0], [U0, 0.05, 0.1, 0.0, 0.0, -0.3]])
    ap = HeadingAutopilot(heading=math.radians(20.0))
    ts = np.linspace(0.0, 60.0, 41)
    return v, y0, ap, ts, {m: simulate_closed_loop(v, thrust, ap, y0, 60.0, ts=ts, method=method)
                           for m, method in METHODS.items()}


def eqx_rate(vehicle, rate):
    import equinox as eqx

    return eqx.tree_at(lambda v: v.rudder.rate_limit, vehicle, jnp.asarray(rate))


def test_the_heading_autopilot_holds_the_unstable_vehicle_on_its_heading(heading_runs):
    v, y0, ap, ts, runs = heading_runs
    r = runs["lanes"]
    assert np.all(np.asarray(r.status) == 0)
    # The heading error decays (the slowest closed-loop mode is the integral's, ~0.1 /s).
    assert np.all(np.abs(np.asarray(r.heading_error[:, -1])) < 1e-3)
    assert np.all(np.abs(np.asarray(r.states[:, -1, 2])) < 1e-4)  # no residual turn
    limit = float(v.rudder.max_deflection)
    assert np.all(np.abs(np.asarray(r.rudder)) <= limit * (1 + 1e-12))
    # The first trajectory's large heading error saturated the command early on.
    assert np.max(np.abs(np.asarray(r.command[0]))) == limit


def test_lanes_and_vmap_agree(heading_runs):
    _, _, _, _, runs = heading_runs
    a, b = runs["lanes"], runs["vmap"]
    np.testing.assert_allclose(np.asarray(a.states), np.asarray(b.states), rtol=1e-8, atol=1e-7)
    np.testing.assert_allclose(np.asarray(a.rudder), np.asarray(b.rudder), rtol=0, atol=1e-7)


def test_the_heading_autopilot_matches_an_independent_scipy_closed_loop(heading_runs):
    v, y0, ap, ts, runs = heading_runs
    r = runs["lanes"]
    for i in range(2):
        want = scipy_closed_loop(y0[i], ts, kp=2.0, ki=0.2, kd=1.5, heading=math.radians(20.0),
                                 max_deflection=float(v.rudder.max_deflection), rate_limit=math.radians(20.0))
        # Two solutions at rtol 1e-10 (DOP853 at 1e-11) across the kinks of the rate limit
        # and the saturation: 1e-7 in m, m/s, rad.
        np.testing.assert_allclose(np.asarray(r.states[i]), want[:, :6], rtol=1e-8, atol=1e-7)
        np.testing.assert_allclose(np.asarray(r.rudder[i]), want[:, 6], rtol=0, atol=1e-7)
        np.testing.assert_allclose(np.asarray(r.integral[i]), want[:, 7], rtol=0, atol=1e-7)
        got = [r.cross_track_sq[i], r.heading_error_sq[i], r.rudder_sq[i], r.rudder_variation[i]]
        np.testing.assert_allclose(np.asarray(got), want[-1, 9:], rtol=1e-6, atol=1e-9)


def test_the_rudder_moves_at_its_rate_limit_as_the_ideal_actuator_does(vehicle, thrust):
    # A 60 deg heading change saturates the command at once: the rudder ramps at the rate
    # limit, exactly remus_jax.RudderRamp(0, 0, -rate) until within rate * T_a of the
    # maximum deflection, and then never exceeds it.
    rate = math.radians(10.0)
    v = eqx_rate(vehicle, rate)
    ts = np.linspace(0.0, 1.0, 41)  # the ramp reaches within rate * T_a of 13.6 deg at 1.26 s
    r = simulate_closed_loop(v, thrust, HeadingAutopilot(heading=-math.radians(60.0)), np.array([U0, 0, 0, 0, 0, 0.0]),
                             1.0, ts=ts, method=LANES)
    ramp = rj.RudderRamp(t0=0.0, angle=0.0, rate=rate)
    np.testing.assert_allclose(np.asarray(r.rudder[0]), np.asarray(ramp(jnp.asarray(ts))), rtol=0, atol=1e-9)


def test_back_calculation_limits_the_overshoot_of_a_saturated_turn(vehicle, thrust):
    # A 90 deg heading change saturates the rudder for seconds: without anti-windup (a
    # tracking time of 1e6 s) the integral winds up and the heading overshoots more.
    y0 = np.array([U0, 0, 0, 0, 0, 0.0])
    target = math.radians(90.0)
    aps = HeadingAutopilot(ki=jnp.array([0.5, 0.5]), heading=target, tracking_time=jnp.array([1.0, 1e6]))
    r = simulate_closed_loop(vehicle, thrust, aps, y0, 40.0, ts=np.linspace(0, 40.0, 41), method=LANES)
    overshoot = np.max(np.asarray(r.states[:, :, 5]), axis=1) - target
    assert overshoot[0] < 0.5 * overshoot[1]
    assert np.max(np.abs(np.asarray(r.integral[0]))) < np.max(np.abs(np.asarray(r.integral[1])))


@pytest.fixture(scope="module")
def los_runs(vehicle, thrust):
    # Plain and integral LOS in one batch (gains per trajectory), 0.3 m/s across the path,
    # starting 5 m to starboard of it.
    los = LineOfSight(ki=jnp.array([0.0, 0.4]))
    y0 = np.array([U0, 0.0, 0.0, 0.0, 5.0, 0.0])
    ts = np.linspace(0.0, 200.0, 41)
    return los, y0, ts, simulate_closed_loop(vehicle, thrust, los, y0, 200.0, ts=ts, current=CROSS, method=LANES)


def test_plain_los_keeps_the_steady_offset_of_the_crab_angle(los_runs):
    # At steady state the heading that cancels the cross current, asin(Uc/U0), is the line
    # of sight's, atan(e/Delta): e = Delta (Uc/U0) / sqrt(1 - (Uc/U0)^2).
    _, _, _, r = los_runs
    ratio = 0.3 / U0
    assert int(r.status[0]) == 0
    assert float(r.cross_track[0, -1]) == pytest.approx(6.0 * ratio / math.sqrt(1 - ratio**2), rel=1e-6)


def test_integral_los_removes_the_cross_track_error_in_a_steady_current(los_runs):
    _, _, _, r = los_runs
    assert int(r.status[1]) == 0
    assert abs(float(r.cross_track[1, -1])) < 1e-5
    # The vehicle crabs into the current: heading -asin(Uc/U0) relative to the path.
    assert float(r.states[1, -1, 5]) == pytest.approx(-math.asin(0.3 / U0), abs=1e-6)


def test_los_matches_an_independent_scipy_closed_loop(vehicle, los_runs):
    _, y0, ts, r = los_runs
    for i, sigma in enumerate((0.0, 0.4)):
        want = scipy_closed_loop(y0, ts, kp=2.0, ki=0.2, kd=1.5, max_deflection=float(vehicle.rudder.max_deflection),
                                 lookahead=6.0, sigma=sigma, current=(0.3, math.pi / 2))
        np.testing.assert_allclose(np.asarray(r.states[i]), want[:, :6], rtol=1e-8, atol=1e-7)
        np.testing.assert_allclose(np.asarray(r.los_integral[i]), want[:, 8], rtol=1e-8, atol=1e-7)
        got = [r.cross_track_sq[i], r.heading_error_sq[i], r.rudder_sq[i], r.rudder_variation[i]]
        np.testing.assert_allclose(np.asarray(got), want[-1, 9:], rtol=1e-6, atol=1e-9)
    # The RMS cross-track error over 200 s: integral LOS's is the smaller.
    rms = np.asarray(r.cross_track_rms)
    assert rms[1] < rms[0] and rms[0] == pytest.approx(math.sqrt(float(r.cross_track_sq[0]) / 200.0))


def test_lanes_step_onto_a_current_paths_nodes_and_agree_with_vmap_and_one_system(vehicle, thrust):
    # A batch of time-varying currents (one CurrentPath per trajectory, as the Monte Carlo
    # samples them): the lanes take the path's nodes into their grid, as Vmap's and
    # OneSystem's step-size controllers do (OneSystem's one step onto every trajectory's
    # nodes); the three agree to the tolerance.
    rng = np.random.default_rng(3)
    cx = 0.05 * rng.standard_normal((3, 11))
    cy = 0.3 + 0.05 * rng.standard_normal((3, 11))
    path = rj.CurrentPath(t0=0.0, dt=10.0, cx=jnp.asarray(cx), cy=jnp.asarray(cy))
    y0 = np.tile([U0, 0.0, 0.0, 0.0, 2.0, 0.0], (3, 1))
    los = LineOfSight(ki=0.4)
    a = simulate_closed_loop(vehicle, thrust, los, y0, 100.0, ts=[100.0], current=path, method=LANES)
    b = simulate_closed_loop(vehicle, thrust, los, y0, 100.0, ts=[100.0], current=path, method=VMAP)
    c = simulate_closed_loop(vehicle, thrust, los, y0, 100.0, ts=[100.0], current=path,
                             method=rj.OneSystem(rtol=1e-10, atol=1e-12))
    assert all(np.all(np.asarray(r.status) == 0) for r in (a, b, c))
    # (the total variation, whose integrand |delta'| has kinks, agrees to 5e-8)
    np.testing.assert_allclose(np.asarray(a.final), np.asarray(b.final), rtol=1e-7, atol=1e-8)
    # (OneSystem's one step crosses the kinks of every trajectory's |delta'|: the total
    # variation, the last component, to 1e-6)
    np.testing.assert_allclose(np.asarray(c.final[:, :12]), np.asarray(b.final[:, :12]), rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(np.asarray(c.rudder_variation), np.asarray(b.rudder_variation), rtol=1e-6)


def item(tree, i):
    """The i-th item of a batch whose shared leaves are scalars."""
    return jax.tree.map(lambda a: a[i] if jnp.ndim(a) else a, tree)


def test_a_batch_of_vehicles_gains_and_currents_equals_its_single_runs(vehicle, thrust):
    vehicles = rj.stack_vehicles([vehicle, rj.scale_rudder(vehicle, 1.5, 1.2), rj.preset("prestero")])
    los = LineOfSight(ki=jnp.array([0.0, 0.4, 0.3]), autopilot=HeadingAutopilot(kp=jnp.array([2.0, 3.0, 1.5])))
    currents = rj.Current(speed=jnp.array([0.0, 0.2, 0.3]), direction=jnp.array([0.0, 1.0, -2.0]))
    y0 = np.array([U0, 0, 0, 0, 1.0, 0.0])
    ts = np.linspace(0.0, 20.0, 41)
    batch = simulate_closed_loop(vehicles, thrust, los, y0, 20.0, ts=ts, current=currents, method=LANES)
    assert batch.states.shape == (3, 41, 6) and batch.status.shape == (3,)
    for i in range(3):
        one = simulate_closed_loop(item(vehicles, i), thrust, item(los, i), y0, 20.0, ts=ts,
                                   current=item(currents, i), method=LANES)
        np.testing.assert_allclose(np.asarray(batch.states[i]), np.asarray(one.states[0]), rtol=0, atol=1e-12)


def test_each_trajectory_has_its_own_status(vehicle, thrust):
    # A start beyond the velocity bound: the lanes stop it there (status 4), the others
    # run on; Vmap judges the final state (as remus_jax.Vmap does elsewhere).
    y0 = np.array([[U0, 0, 0, 0, 0, 0.0], [3.0, 0, 0, 0, 0, 0.0]])
    ts = np.linspace(0.0, 60.0, 41)
    r = simulate_closed_loop(vehicle, thrust, HeadingAutopilot(), y0, 60.0, ts=ts, bound=2.0, method=LANES)
    assert [rj.Status(int(s)).name for s in r.status] == ["success", "left_bounds"]
    assert float(r.final[1, 0]) > 2.0
    r = simulate_closed_loop(vehicle, thrust, HeadingAutopilot(), y0, 0.05, ts=np.linspace(0.0, 0.05, 41), bound=2.0,
                             method=VMAP)
    assert [rj.Status(int(s)).name for s in r.status] == ["success", "left_bounds"]


def test_the_vmap_path_is_differentiable_in_the_rudder_and_the_gains(vehicle, heading_runs, thrust):
    # A closed-loop cost, the running costs over 60 s, through diffrax's checkpointed
    # adjoint against central differences, for a 5 deg heading change: the command stays
    # below saturation and the rudder has no rate limit (through those kinks the discrete
    # gradient is only as good as the tolerance lets them be stepped over: 2e-4 relative
    # at rtol 1e-10, docs/control.md). Same shapes as heading_runs, so the forward runs
    # reuse its compiled program.
    _, y0, _, ts, _ = heading_runs

    def run(x):
        ap = HeadingAutopilot(kp=2.0, kd=x[1], heading=math.radians(5.0))
        return simulate_closed_loop(rj.scale_rudder(vehicle, x[0], 1.0), thrust, ap, y0[:1].repeat(2, 0), 60.0,
                                    ts=ts, method=VMAP)

    def cost(x):
        r = run(x)
        return jnp.mean(r.heading_error_sq + 0.1 * r.rudder_sq)

    x = jnp.array([1.0, 1.5])
    assert float(jnp.max(jnp.abs(run(x).command))) < float(vehicle.rudder.max_deflection)
    g = jax.grad(cost)(x)
    # Fourth-order central differences, h = 1e-3: truncation ~1e-11, and the step sizes'
    # noise at rtol 1e-10 divided by a step ten times larger than a second-order one needs.
    h = 1e-3
    fd = [(-cost(x + 2 * h * e) + 8 * cost(x + h * e) - 8 * cost(x - h * e) + cost(x - 2 * h * e)) / (12 * h)
          for e in jnp.eye(2)]
    # The tolerance from the method: each cost carries an integration error of order
    # rtol |cost|, and the stencil's weights (1 + 8 + 8 + 1)/(12 h) amplify it; a margin
    # of 10. (The rounding, and so the error actually made, differs between CPUs: 9e-11
    # on one, 1.2e-7 relative on another.)
    noise = 10 * 18 * VMAP.rtol * abs(float(cost(x))) / (12 * h)
    np.testing.assert_allclose(np.asarray(g), np.asarray(fd), rtol=0, atol=noise)
    assert noise < 1e-2 * float(jnp.min(jnp.abs(g)))  # still a test of the gradient
