"""6-DOF depth control (remus_jax.sixdof.DepthAutopilot, simulate_closed_loop6, depth_step,
LineOfSight3D, follow_path; docs/sixdof.md, "Depth control"): the closed loop's
linearisation at the trim, a depth step against an independent calculation (the same
cascade written in numpy around tests/sixdof_reference.py's vector field, integrated by
scipy's solve_ivp), the integral action with W != B, the symmetry of a neutral vehicle,
3-D line of sight in calm water and in a 3-D current, and the rules."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import remus_jax as rj
from remus_jax import sixdof as s6
from remus_jax._actuator import Actuator
from remus_jax._current import CalmWater
from remus_jax._sixdof import _control as C

import sixdof_reference as ref

# Lanes at rtol 1e-10, atol 1e-12 against DOP853 at rtol 1e-10, atol 1e-12 over 60 s of a
# stable closed loop: each global error is of order 1e-10 times the depth (5 m) times a
# modest growth, the pitch and plane saturations' kinks resolved by both step
# controllers; compare at 1e-6 (m, rad), a margin of about 1000.
METHOD = rj.Lanes(rtol=1e-10, atol=1e-12)
TOL = 1e-6
DURATION = 60.0
TS = np.linspace(0.0, DURATION, 1201)  # depth_step's default save times
# Gains given explicitly, so that the numpy law below is written from these numbers alone.
GAINS = dict(kz=0.5, ki=0.09, k_theta=2.0, k_q=1.0, theta_max=math.radians(15.0), actuator_time=0.1,
             tracking_time=1.0)
HEADING = dict(kp=2.0, ki=0.2, kd=1.5, actuator_time=0.1, tracking_time=1.0)


@pytest.fixture(scope="module")
def v6():
    return rj.preset("cfd", dof=6)


@pytest.fixture(scope="module")
def trim6(v6):
    return s6.trim(v6)


def pilot(tr, **kw):
    return s6.DepthAutopilot.from_trim(tr, **{**GAINS, **kw}, heading=rj.HeadingAutopilot(**HEADING))


def reference_loop(p, depth, t1, t_eval, gains=GAINS, current=(0.0, 0.0, 0.0)):
    """The cascade of docs/sixdof.md ("Depth control") in numpy: the 12 states of
    `ref.rhs`, then the rudder, the heading integral, the planes and the pitch integral,
    from the reference trim with the actuators and integrals at the trim's values."""
    tr = ref.trim(p)
    g, h = gains, HEADING
    lim = ref.DS_MAX

    def f(t, x):
        dr, i_psi, ds, i_z = x[12:]
        e = math.atan2(math.sin(x[11]), math.cos(x[11]))
        c = h["kp"] * e + h["kd"] * x[5] + i_psi
        c_sat = min(max(c, -lim), lim)
        ez = x[8] - depth
        raw = g["kz"] * ez + i_z
        th_c = min(max(raw, -g["theta_max"]), g["theta_max"])
        cs = tr["ds"] + g["k_theta"] * (x[10] - th_c) + g["k_q"] * x[4]
        cs_sat = min(max(cs, -lim), lim)
        loop = [(c_sat - dr) / h["actuator_time"], h["ki"] * e + (c_sat - c) / h["tracking_time"],
                (cs_sat - ds) / g["actuator_time"], g["ki"] * ez + (th_c - raw) / g["tracking_time"]]
        return np.concatenate([ref.rhs(t, x[:12], p, dr, ds, current), loop])

    x0 = np.concatenate([tr["x"], [tr["dr"], tr["dr"], tr["ds"], tr["theta"]]])
    sol = scipy.integrate.solve_ivp(f, (0.0, t1), x0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval)
    assert sol.status == 0
    return sol.y


@pytest.fixture(scope="module")
def step_run(v6, trim6):
    """A 5 m depth step: the closed loop's trajectory and depth_step's report (one compiled program)."""
    sim = s6.simulate_closed_loop6(v6, pilot(trim6, depth=5.0), DURATION, ts=TS, method=METHOD)
    report = s6.depth_step(v6, [5.0, -5.0], duration=DURATION, autopilot=pilot(trim6), method=METHOD)
    return sim, report


def test_the_trim_is_a_stable_equilibrium_of_the_closed_loop(v6, trim6):
    # At the set depth and heading the trim (with the actuators and integrals at the trim's
    # values) is an equilibrium; every eigenvalue of the closed loop's Jacobian (by AD of
    # the closed-loop field) on the states that feed back has a negative real part.
    model = s6.compile_model6(v6)
    ctl = s6.DepthHold(s6.DepthAutopilot.from_trim(trim6))
    y = np.concatenate([np.asarray(trim6.state), [float(trim6.rudder), float(trim6.rudder), 0.0,
                                                  float(trim6.stern_plane), float(trim6.pitch), 0.0, 0.0]])
    rudder = Actuator(v6.rudder.max_deflection, v6.rudder.rate_limit)
    planes = Actuator(v6.planes.max_deflection, v6.planes.rate_limit)

    def f(y):
        return jnp.stack(C.closed_loop6_components(model, ctl, 0.0, tuple(y), CalmWater(), rudder, planes))

    idx = np.asarray(C.FEEDBACK6)
    rates = np.asarray(f(jnp.asarray(y)))
    assert np.max(np.abs(rates[idx])) < 1e-9  # the trim's residual
    J = np.asarray(jax.jacfwd(f)(jnp.asarray(y)))[np.ix_(idx, idx)]
    ev = np.linalg.eigvals(J)
    assert np.all(ev.real < -0.05), ev
    # The numbers of docs/sixdof.md ("Depth control"): the slowest mode, the roll mode, the
    # open loop's unstable heave-pitch pair.
    assert round(float(ev.real.max()), 3) == -0.105
    roll = ev[np.argmax(np.abs(ev.imag))]
    assert (round(float(roll.real), 3), round(abs(float(roll.imag)), 3)) == (-0.149, 4.905)
    J6 = np.asarray(s6.jacobian6(v6, trim6.state, float(trim6.rudder), float(trim6.stern_plane)))
    hp = np.linalg.eigvals(J6[np.ix_([0, 2, 4, 10], [0, 2, 4, 10])])
    assert np.round(np.sort(hp[hp.imag > 0]).real, 2).tolist() == [0.32]
    # The inner loop alone (the pitch command held: kz = ki = 0) on (u, w, q, theta, ds).
    inner = s6.DepthHold(eqx.tree_at(lambda a: (a.kz, a.ki), ctl.autopilot, (0.0, 0.0)))
    g = lambda y: jnp.stack(C.closed_loop6_components(model, inner, 0.0, tuple(y), CalmWater(), rudder,  # noqa: E731
                                                      planes))
    k = np.asarray([0, 2, 4, 10, C.PLANES6])
    ev_inner = np.linalg.eigvals(np.asarray(jax.jacfwd(g)(jnp.asarray(y)))[np.ix_(k, k)])
    assert np.all(ev_inner.real < 0), ev_inner
    assert np.round(np.sort_complex(ev_inner), 2).tolist() == [-6.38, -2.41, -1.38 - 2.58j, -1.38 + 2.58j, -0.36]


def test_depth_step_against_the_reference(step_run, trim6):
    sim, steps = step_run
    report = steps[0]
    p = ref.params("cfd")
    assert abs(float(trim6.stern_plane) - ref.trim(p)["ds"]) < 1e-9
    x = reference_loop(p, 5.0, DURATION, TS)
    assert sim.status == rj.Status.success
    got = np.column_stack([sim.states[:, [0, 2, 4, 8, 9, 10, 11]], sim.rudder, sim.planes])
    want = x[[0, 2, 4, 8, 9, 10, 11, 12, 14]].T
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    # The report, from the reference trajectory at the same save times.
    assert report.ok and report.step == 5.0
    assert abs(report.steady_error - (x[8, -1] - x[8, 0] - 5.0)) < TOL
    k = np.argmax(np.abs(x[14]))
    assert abs(report.max_stern_plane - x[14, k]) < TOL
    k = np.argmax(np.abs(x[10] - x[10, 0]))
    assert abs(report.max_pitch - (x[10, k] - x[10, 0])) < TOL
    z = x[8] - x[8, 0]

    def first(level):  # the first save time past `level`, back-interpolated linearly
        k = int(np.argmax(z >= level))
        return TS[k - 1] + (TS[k] - TS[k - 1]) * (level - z[k - 1]) / (z[k] - z[k - 1])

    assert z.min() < 0  # the planes' lift first lifts the vehicle (non-minimum phase)
    t10, t90 = first(0.5), first(4.5)
    assert abs(report.rise_time - (t90 - t10)) < 1e-4
    assert report.overshoot == pytest.approx(max(0.0, z.max() - 5.0), abs=TOL)
    outside = np.nonzero(np.abs(z - 5.0) > 0.02 * 5.0)[0]
    assert report.settling_time == pytest.approx(TS[outside[-1] + 1], abs=1e-12)
    # The pitch command never leaves its limit, the planes never leave theirs.
    assert np.all(np.abs(sim.pitch_command) <= GAINS["theta_max"] + 1e-15)
    assert np.all(np.abs(sim.planes) <= float(rj.preset("cfd", dof=6).planes.max_deflection) + 1e-12)
    d = report.to_dict()
    assert d["status"] == "success" and set(d) >= {"rise_time", "overshoot", "settling_time", "max_pitch_deg",
                                                   "max_stern_plane_deg", "steady_error"}
    # The numbers of docs/sixdof.md ("Depth control").
    table = [[round(x, 2) for x in (r["rise_time"], r["overshoot"], r["settling_time"], r["max_pitch_deg"],
                                    r["max_stern_plane_deg"])] for r in (steps[0].to_dict(), steps[1].to_dict())]
    assert table == [[16.25, 0.0, 24.55, -13.2, 11.37], [11.07, 0.0, 20.05, 19.07, -13.6]]


def test_the_integral_removes_the_steady_depth_error(v6, trim6, step_run):
    # The default preset has W != B: level running needs the trim's pitch (about -2.7 deg),
    # which at the set depth only the pitch integral can supply.
    sim, steps = step_run
    assert abs(float(trim6.pitch)) > math.radians(1.0)
    assert np.all(np.abs(steps.steady_error) < 1e-4)
    assert sim.final[C.DEPTH_INTEGRAL6] == pytest.approx(float(sim.states[-1, 10]), abs=1e-4)
    # Without it (ki = 0) the depth settles where kz e_z + I_z equals the trim's pitch, I_z
    # frozen where the pitch command left its limit: a steady error of (theta_trim - I_z) / kz.
    sim0 = s6.simulate_closed_loop6(v6, pilot(trim6, depth=5.0, ki=0.0), DURATION, ts=TS, method=METHOD)
    e = sim0.depth_error[-1]
    assert abs(e) > 0.01
    assert e == pytest.approx((float(trim6.pitch) - sim0.final[C.DEPTH_INTEGRAL6]) / GAINS["kz"], abs=1e-3)


def test_a_neutral_vehicle_without_propeller_torque_keeps_its_heading_and_roll(v6):
    # B = W and K_prop = 0: the vertical plane is invariant; a depth step never rolls or turns.
    v = eqx.tree_at(lambda x: (x.vertical.B, x.vertical.K_prop), v6, (v6.vertical.W, 0.0))
    tr = s6.trim(v)
    sim = s6.simulate_closed_loop6(v, pilot(tr, depth=5.0), DURATION, ts=TS, method=METHOD)
    assert sim.ok
    assert np.max(np.abs(sim.states[:, [1, 3, 5, 7, 9, 11]])) < 1e-12
    assert np.max(np.abs(sim.rudder)) < 1e-12
    assert abs(sim.depth_error[-1]) < 1e-3


def test_a_batch_in_3d_currents_has_per_item_results(v6, trim6):
    # A batch of currents with a vertical component: each item as its own run; W != B.
    cur = s6.Current3D(speed=np.array([0.0, 0.2, 0.3]), direction=np.array([0.0, 1.0, -2.0]),
                       vertical_angle=np.array([0.0, 0.3, -0.2]))
    ap = pilot(trim6, depth=np.array([5.0, 5.0, -3.0]))
    ts = np.linspace(0.0, DURATION, 1201)
    batch = s6.simulate_closed_loop6(v6, ap, DURATION, ts=ts, current=cur, method=METHOD)
    assert batch.shape == (3,) and np.all(batch.ok)
    one = s6.simulate_closed_loop6(v6, pilot(trim6, depth=-3.0), DURATION, ts=ts, method=METHOD,
                                   current=s6.Current3D(speed=0.3, direction=-2.0, vertical_angle=-0.2))
    np.testing.assert_allclose(batch[2].states, one.states, rtol=0, atol=1e-9)
    # The depth loop rejects a steady vertical current: the integral takes up the sinking.
    assert np.all(np.abs(batch.depth_error[:, -1]) < 0.01)
    # The vertical current is a depth rate the vehicle must cancel: z' = 0 at the end
    # needs a steady pitch other than the trim's.
    assert abs(batch.states[1, -1, 10] - batch.states[0, -1, 10]) > 1e-3


def test_a_batch_of_vehicles_is_the_loop_over_them_with_per_item_status(v6, trim6):
    # Three vehicles (the default, neutral, larger stern planes), each from its own trim
    # with its own feed-forward, and a fourth whose planes cannot hold its buoyancy (no
    # trim: its status, not a run). Each item is the vehicle alone (the same program: one
    # lane each, independent of the others) to the rounding of the trims (1e-9).
    vehicles = [v6, rj.preset("cfd", dof=6, neutral=True),
                eqx.tree_at(lambda x: x.planes.area, v6, 1.3 * v6.planes.area),
                eqx.tree_at(lambda x: x.vertical.B, v6, v6.vertical.B + 300.0)]
    batch = rj.stack_vehicles(vehicles)
    trims = s6.trim(batch)
    assert list(np.asarray(trims.ok)) == [True, True, True, False]
    sim = s6.simulate_closed_loop6(batch, pilot(trims, depth=5.0), DURATION, ts=TS, method=METHOD)
    assert sim.shape == (4,)
    assert list(sim.status[:3]) == [rj.Status.success] * 3 and sim.status[3] == int(trims.status[3])
    for i, v in enumerate(vehicles[:3]):
        one = s6.simulate_closed_loop6(v, pilot(s6.trim(v), depth=5.0), DURATION, ts=TS, method=METHOD)
        np.testing.assert_allclose(sim.states[i], one.states, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sim.planes[i], one.planes, rtol=0, atol=1e-9)
        assert sim.depth_error_sq[i] == pytest.approx(one.depth_error_sq, rel=1e-9)
    # the vehicles differ: their pitches at the end are their trims' (5 m deeper)
    assert np.ptp(sim.states[:3, -1, 10]) > 1e-3
    # montecarlo6 takes the batch as one vehicle per run (a fixed current here): its runs
    # are the closed loop's items
    mc = s6.montecarlo6(batch, 4, current_speed=0.0, current_direction=0.0, current_vertical=0.0, depth=5.0,
                        autopilot=pilot(trims), duration=DURATION, ts=TS, method=METHOD)
    assert list(mc.status) == list(sim.status)
    np.testing.assert_allclose(mc.final_depth_error[:3], sim.depth_error[:3, -1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(mc.final_pitch[:3], sim.states[:3, -1, 10], rtol=0, atol=1e-9)
    with pytest.raises(rj.ParameterError, match="vehicle"):
        s6.montecarlo6(batch, 3, duration=DURATION, method=METHOD)


def test_vertical_track_error_is_the_distance_to_the_path_in_its_vertical_plane():
    los = s6.LineOfSight3D.from_waypoints((1.0, 2.0, 3.0), (41.0, 32.0, -7.0))
    p0, p1 = np.array([1.0, 2.0, 3.0]), np.array([41.0, 32.0, -7.0])
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    for s, dz in ((10.0, 1.5), (30.0, -2.0)):
        q = p0 + s * d + np.array([0.0, 0.0, dz])  # a point of the vertical plane through the path
        dist = np.linalg.norm(np.cross(q - p0, d))
        got = float(los.vertical_track(q[0], q[1], q[2]))
        assert got == pytest.approx(math.copysign(dist, dz), abs=1e-12)
        assert float(los.horizontal.cross_track(q[0], q[1])) == pytest.approx(0.0, abs=1e-12)


def test_follow_path_converges_in_calm_water_and_in_a_3d_current(v6):
    cur = s6.Current3D(speed=np.array([0.0, 0.3]), direction=np.array([0.0, 1.2]),
                       vertical_angle=np.array([0.0, 0.2]))
    run = s6.follow_path(v6, (0.0, 10.0, 2.0), (150.0, 30.0, 20.0), current=cur, duration=120.0, ki=0.3,
                         method=METHOD)
    assert run.shape == (2,) and np.all(run.ok)
    assert np.all(np.abs(run.cross_track[:, 0]) > 9.0)  # it starts 10 m off the path
    assert np.all(np.abs(run.final_cross_track) < 0.05)
    assert np.all(np.abs(run.final_vertical_track) < 0.01)
    assert np.all(run.along_track[:, -1] > 100.0)


def test_rules():
    with pytest.raises(rj.ParameterError, match="depth_autopilot.kz"):
        s6.DepthAutopilot(kz=-1.0)
    with pytest.raises(rj.ParameterError, match="depth_autopilot.theta_max"):
        s6.DepthAutopilot(theta_max=2.0)
    with pytest.raises(rj.ParameterError, match="depth_autopilot.heading"):
        s6.DepthAutopilot(heading=1.0)
    with pytest.raises(rj.ParameterError, match="end"):
        s6.LineOfSight3D.from_waypoints((0.0, 0.0, 0.0), (0.0, 0.0, 5.0))
    with pytest.raises(rj.ParameterError, match="start"):
        s6.LineOfSight3D.from_waypoints((0.0, 0.0), (1.0, 0.0, 5.0))
    v = rj.preset("cfd", dof=6)
    with pytest.raises(rj.ParameterError, match="step"):
        s6.depth_step(v, 0.0)
    with pytest.raises(rj.ParameterError, match="controller"):
        s6.simulate_closed_loop6(v, rj.HeadingAutopilot(), 1.0)
    with pytest.raises(rj.ParameterError, match="current"):
        s6.simulate_closed_loop6(v, s6.DepthAutopilot(depth=np.zeros(2)), 1.0,
                                 current=s6.Current3D(speed=np.zeros(3), direction=np.zeros(3)))


def test_montecarlo_in_3d_currents(v6, trim6):
    # Random currents with a vertical component, W != B: every run keeps its depth, each is
    # the single run in its current, and the summary is the runs' statistics.
    mc = s6.montecarlo6(v6, 8, current_speed=rj.Rayleigh(0.3), seed=3, duration=DURATION, ts=TS, method=METHOD)
    assert mc.shape == (8,) and np.all(mc.ok)
    assert np.all(np.abs(mc.current_vertical) <= math.radians(10.0)) and np.ptp(mc.current_vertical) > 0
    i = int(np.argmax(np.abs(mc.current_vertical)))
    cur = s6.Current3D(speed=mc.current_speed[i], direction=mc.current_direction[i],
                       vertical_angle=mc.current_vertical[i])
    one = s6.simulate_closed_loop6(v6, s6.DepthAutopilot.from_trim(trim6), DURATION, current=cur, ts=TS,
                                   method=METHOD)
    assert mc.final_depth_error[i] == pytest.approx(one.depth_error[-1], abs=1e-9)
    assert mc.depth_error_rms[i] == pytest.approx(math.sqrt(one.depth_error_sq / DURATION), rel=1e-9)
    late = TS >= 30.0
    assert mc.depth_error_max[i] == pytest.approx(np.max(np.abs(one.depth_error[late])), abs=1e-12)
    # A downward current needs the nose up to hold the depth (z' = 0): the pitch grows with it.
    k = np.argsort(mc.current_speed * np.sin(mc.current_vertical))
    assert np.all(np.diff(mc.final_pitch[k]) > 0)
    assert np.all(np.abs(mc.final_depth_error) < 1e-3)
    s = mc.summary()
    assert s["n"] == s["n_success"] == 8
    assert s["depth_error_rms"]["mean"] == pytest.approx(np.mean(mc.depth_error_rms), rel=1e-12)
    assert s["depth_error_rms"]["std"] == pytest.approx(np.std(mc.depth_error_rms), rel=1e-12)
    assert s["final_depth_error"]["max"] == pytest.approx(np.max(np.abs(mc.final_depth_error)), rel=1e-12)
    assert mc.to_dict()["status"] == ["success"] * 8
    with pytest.raises(rj.ParameterError, match="current_vertical"):
        s6.montecarlo6(v6, 2, current_vertical=95.0)


def test_every_method_integrates_the_closed_loop(v6, trim6):
    # The closed loop is a field like any other: Vmap and OneSystem agree with the lanes
    # (all at rtol 1e-10 over 3 s: to 1e-8).
    ap = pilot(trim6, depth=np.array([1.0, 2.0]))
    ts = np.linspace(0.0, 3.0, 4)
    want = s6.simulate_closed_loop6(v6, ap, 3.0, ts=ts, method=METHOD)
    for method in (rj.Vmap(rtol=1e-10, atol=1e-12), rj.OneSystem(rtol=1e-10, atol=1e-12)):
        got = s6.simulate_closed_loop6(v6, ap, 3.0, ts=ts, method=method)
        assert np.all(got.ok)
        np.testing.assert_allclose(got.states, want.states, rtol=0, atol=1e-8)
