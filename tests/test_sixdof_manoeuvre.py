"""The 6-DOF manoeuvres (remus_jax.sixdof.turning_circle6, stern_plane_step; docs/sixdof.md,
"3-D manoeuvres") against the independent numpy/scipy calculation (tests/sixdof_reference.py:
its trim, its vector field integrated by solve_ivp with terminal events on psi), the planar
vehicle's turning circle against the 3-DOF one, per-item status in a batch, and the rules."""

import math

import equinox as eqx
import jax
import numpy as np
import pytest
import scipy.integrate

import remus_jax as rj
from remus_jax import sixdof as s6

import sixdof_reference as ref

# Lanes at rtol 1e-10, atol 1e-12 (events located on its dense output) against DOP853 at
# 1e-12 over about 8 s of an open-loop-unstable turn: the global error is of order 1e-9 m
# (rtol times a growth of order 10 over the run); compare at 1e-6 (margin 1000).
METHOD = rj.Lanes(rtol=1e-10, atol=1e-12)
TOL = 1e-6


@pytest.fixture(scope="module")
def v6():
    return rj.preset("cfd", dof=6)


def planar(v):
    """zg = 0, K_prop = 0, W = B: the horizontal plane is invariant (docs/sixdof.md)."""
    return eqx.tree_at(lambda x: (x.vertical.zg, x.vertical.K_prop, x.vertical.B), v, (0.0, 0.0, v.vertical.W))


def reference_turn(p, dr):
    """The reference trim, then the rudder stepped to `dr`: the states at 90 and 180 deg of
    heading change (solve_ivp's terminal events on psi) and their times."""
    tr = ref.trim(p)
    x = tr["x"]
    out = []
    t = 0.0
    for target in (math.pi / 2, math.pi):
        ev = lambda t, y, *a, target=target: abs(y[11]) - target  # noqa: E731
        ev.terminal = True
        sol = scipy.integrate.solve_ivp(ref.rhs, (0.0, 200.0), x, method="DOP853", rtol=1e-12, atol=1e-12,
                                        events=ev, args=(p, dr, tr["ds"]))
        assert sol.status == 1
        x = sol.y_events[0][0]
        t += sol.t_events[0][0]
        out.append((x, t))
    return tr, out


def test_turning_circle_against_the_reference_with_events_on_psi(v6):
    p = ref.params("cfd")
    rudders = np.radians([13.6, -5.0])
    tc = s6.turning_circle6(v6, rudders, method=METHOD)
    assert tc.shape == (2,) and np.all(tc.ok)
    for i, dr in enumerate(rudders):
        tr, ((x90, t90), (x180, t180)) = reference_turn(p, dr)
        assert abs(tc.stern_plane[i] - tr["ds"]) < 1e-9
        got = [tc.advance[i], tc.transfer[i], tc.tactical_diameter[i], tc.roll[i], tc.depth_change[i],
               tc.time_90[i], tc.time_180[i]]
        want = [x90[6], abs(x90[7]), abs(x180[7]), x180[9], x180[8], t90, t180]
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    d = tc[0].to_dict()
    for key in ("advance", "transfer", "tactical_diameter", "roll_deg", "depth_change"):
        assert key in d
    assert d["status"] == "success" and d["rudder_deg"] == pytest.approx(13.6, abs=1e-12)
    # The numbers of docs/sixdof.md ("3-D manoeuvres"), cfd at 13.6 deg from the trim.
    assert [round(d[k], 3) for k in ("advance", "transfer", "tactical_diameter", "roll_deg", "depth_change")] == \
        [3.622, 1.601, 4.217, -6.973, 0.011]


def test_the_planar_vehicle_turns_as_the_3dof_turning_circle(v6):
    # zg = 0, K_prop = 0, W = B: straight running at u = U0 with every angle 0 is an
    # equilibrium, and the 6-DOF turn from it is the 3-DOF one (the integrators'
    # tolerances: 1e-6 m).
    v = planar(v6)
    tc = s6.turning_circle6(v, start=s6.initial_state(s6.compile_model6(v)), planes=0.0, method=METHOD)
    v3 = rj.preset("cfd")
    tt = rj.turning_test(v3, rj.thrust_for_speed(v3, 1.5), method=METHOD)
    assert tc.ok and tt.ok
    np.testing.assert_allclose([tc.advance, tc.transfer, tc.tactical_diameter, tc.time_90, tc.time_180],
                               [tt.advance, tt.transfer, tt.tactical_diameter, tt.time_90, tt.time_180],
                               rtol=0, atol=TOL)
    assert tc.roll == 0.0 and tc.depth_change == 0.0


def test_a_batch_of_vehicles_and_rudders_with_per_item_status(v6):
    # Two vehicles (the second with larger rudders) by two angles; 0.5 deg of rudder cannot
    # turn 90 deg in 5 s: not_reached, its numbers NaN, the others as computed alone.
    big = eqx.tree_at(lambda x: x.rudder.area, v6, 2.0 * v6.rudder.area)
    batch = rj.stack_vehicles([v6, big])
    rudders = np.radians([13.6, 0.5])
    tc = s6.turning_circle6(batch, rudders, method=METHOD, max_time=5.0)
    assert tc.shape == (2, 2)
    assert [[rj.Status(s).name for s in row] for row in tc.status] == [["success", "not_reached"]] * 2
    assert np.all(np.isnan(tc.advance[:, 1])) and np.all(np.isnan(tc.tactical_diameter[:, 1]))
    alone = s6.turning_circle6(big, rudders[0], method=METHOD, max_time=5.0)
    np.testing.assert_allclose([tc.advance[1, 0], tc.tactical_diameter[1, 0], tc.roll[1, 0]],
                               [alone.advance, alone.tactical_diameter, alone.roll], rtol=0, atol=1e-12)
    # Larger rudders stabilise the (open-loop unstable) vehicle: a wider turn, as in 3-DOF.
    assert tc.tactical_diameter[1, 0] > tc.tactical_diameter[0, 0]


def test_a_batch_in_chunks_across_the_devices_is_the_batch_in_one(v6):
    # Nine rudder angles in chunks of 8 lanes (one compiled call, split across the devices)
    # against the same items in one loop of 8 lanes and one of 1 (the one-chunk path):
    # each lane's arithmetic is its own, so the numbers agree to rounding.
    rudders = np.radians([-13.6, -12.0, -10.0, -8.0, -6.0, 6.0, 8.0, 10.0, 13.6])
    chunked = s6.turning_circle6(v6, rudders, method=METHOD, chunk=8, devices=jax.devices())
    alone = [s6.turning_circle6(v6, rudders[:8], method=METHOD), s6.turning_circle6(v6, rudders[8:], method=METHOD)]
    assert chunked.shape == (9,) and np.all(chunked.ok)
    for key in ("advance", "transfer", "tactical_diameter", "roll", "depth_change", "time_90", "time_180"):
        want = np.concatenate([np.atleast_1d(getattr(a, key)) for a in alone])
        np.testing.assert_allclose(getattr(chunked, key), want, rtol=1e-12, atol=1e-12, err_msg=key)
    with pytest.raises(rj.ParameterError, match="chunk"):
        s6.turning_circle6(v6, rudders, method=METHOD, chunk=12)


def test_stern_plane_step_against_the_reference(v6):
    p = ref.params("cfd")
    step = s6.stern_plane_step(v6, method=METHOD)
    assert step.ok
    tr = ref.trim(p)
    assert step.stern_plane == pytest.approx(tr["ds"] + math.radians(-5.0), abs=1e-9)
    sol = scipy.integrate.solve_ivp(ref.rhs, (0.0, 10.0), tr["x"], method="DOP853", rtol=1e-12, atol=1e-12,
                                    t_eval=step.ts, args=(p, tr["dr"], tr["ds"] + math.radians(-5.0)))
    np.testing.assert_allclose(step.pitch, sol.y[10], rtol=0, atol=TOL)
    np.testing.assert_allclose(step.depth, sol.y[8], rtol=0, atol=TOL)
    np.testing.assert_allclose(step.roll, sol.y[9], rtol=0, atol=TOL)
    assert step.max_pitch == pytest.approx(np.max(sol.y[10]), abs=TOL)
    d = step.to_dict()
    assert round(d["max_pitch_deg"], 2) == 57.11 and len(d["pitch_deg"]) == 101
    # Neutral buoyancy: about 40 deg of pitch in 5 s (docs/sixdof.md, "The Euler singularity").
    neutral = s6.stern_plane_step(rj.preset("cfd", dof=6, neutral=True), method=METHOD)
    assert 38.0 < math.degrees(neutral.pitch[50]) < 44.0


def test_the_cli_programs_are_exported_and_read_back_bit_for_bit(v6, tmp_path, monkeypatch):
    # `remus-jax manoeuvre --dof 6` runs the trim, the event-located turn and the stern-plane
    # step through remus_jax/_aot.py: a warm run reads them back instead of tracing them, and
    # the two integrations are exported with XLA's defaults (quick=False): the bits of the
    # program traced as usual.
    from remus_jax import _aot
    from remus_jax._sixdof import _manoeuvre, _simulate, _trim

    def answers():
        tc = s6.turning_circle6(v6, [math.radians(13.6)], method=METHOD)
        step = s6.stern_plane_step(v6, method=METHOD)
        return np.asarray(tc.tactical_diameter), np.asarray(tc.time_180), np.asarray(step.pitch), \
            np.asarray(step.stern_plane)

    _aot.disable()
    plain = answers()
    _aot.enable(tmp_path)
    try:
        first = answers()
        assert {p.name.split("-")[0] for p in (tmp_path / "aot").iterdir()} == {"to_event6", "trim6", "solve6"}
        _aot._loaded.clear()  # a later process
        monkeypatch.setattr(_aot, "_export", lambda *a: pytest.fail("exported again"))
        for module, name in ((_manoeuvre, "_to_event_program"), (_trim, "_trim_batch"), (_simulate, "_solve6")):
            monkeypatch.setattr(module, name, lambda *a, **k: pytest.fail("traced"))
        again = answers()
    finally:
        _aot.disable()
    for a, b in zip(again, first):
        np.testing.assert_array_equal(a, b)
    # the trim is compiled with CPU_COMPILER_OPTIONS (its bits may differ in the last place
    # on another CPU), and everything after starts from it: to rounding against the plain run
    for a, b in zip(first, plain):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-13)


def test_rules(v6):
    with pytest.raises(rj.ParameterError, match="rudder"):
        s6.turning_circle6(v6, 0.0)
    with pytest.raises(rj.ParameterError, match="rudder"):
        s6.turning_circle6(v6, 1.0)
    with pytest.raises(rj.ParameterError, match="method"):
        s6.turning_circle6(v6, method=rj.Vmap())
    with pytest.raises(rj.ParameterError, match="vehicle"):
        s6.turning_circle6(rj.preset("cfd"))
    with pytest.raises(rj.ParameterError, match="angle"):
        s6.stern_plane_step(v6, math.radians(-20.0))
    with pytest.raises(rj.ParameterError, match="duration"):
        s6.stern_plane_step(v6, duration=0.0)


def test_pitch_zigzag_against_the_reference(v6):
    # The reference: the same five stages (reversals at +-a of pitch change, the extrema
    # where the reference's own theta' passes 0), each a terminal event of solve_ivp.
    # With its history (each stage integrated again from its start): the pitch, depth and
    # planes at the history's times are the reference's dense output there.
    p = ref.params("cfd")
    a = math.radians(5.0)
    m = 21
    z = s6.pitch_zigzag(v6, a, method=METHOD, history=m)
    assert z.ok
    tr = ref.trim(p)
    x, theta0, t = tr["x"], tr["x"][10], 0.0
    marks = []
    for k, (change, target, mode) in enumerate(((-1, 1, 0), (1, 1, 1), (1, -1, 0), (-1, -1, 1), (-1, 1, 0))):
        ds = tr["ds"] + change * a
        if mode == 0:
            ev = lambda t, y, *args, s=target: s * (y[10] - theta0) - a  # noqa: E731
        else:
            ev = lambda t, y, *args, ds=ds: ref.rhs(t, y, p, tr["dr"], ds)[10]  # noqa: E731
        ev.terminal = True
        sol = scipy.integrate.solve_ivp(ref.rhs, (0.0, 100.0), x, method="DOP853", rtol=1e-12, atol=1e-12,
                                        events=ev, args=(p, tr["dr"], ds), dense_output=True)
        assert sol.status == 1
        stage = slice(k * m, (k + 1) * m)
        want = sol.sol(np.clip(z.ts[stage] - t, 0.0, sol.t_events[0][0]))
        np.testing.assert_allclose(z.pitch[stage], want[10], rtol=0, atol=TOL)
        np.testing.assert_allclose(z.depth[stage], want[8], rtol=0, atol=TOL)
        assert np.all(z.planes[stage] == z.stern_plane + change * a)
        x = sol.y_events[0][0]
        t += sol.t_events[0][0]
        marks.append((x[10] - theta0, t))
    np.testing.assert_allclose([z.first_overshoot, z.second_overshoot, z.period, z.time_first],
                               [marks[1][0] - a, -marks[3][0] - a, marks[4][1] - marks[0][1], marks[0][1]],
                               rtol=0, atol=TOL)
    assert z.ts.shape == (5 * m,) and z.ts[0] == 0.0 and np.all(np.diff(z.ts) >= 0)
    assert z.ts[-1] == pytest.approx(z.time_first + z.period, abs=1e-12)
    d = z.to_dict()
    assert [round(d[k], 3) for k in ("first_overshoot_deg", "second_overshoot_deg", "period")] == [1.905, 2.709, 4.860]
    assert d["pitch_deg"][-1] == pytest.approx(math.degrees(z.pitch[-1]), abs=1e-12)
    with pytest.raises(rj.ParameterError, match="angle"):
        s6.pitch_zigzag(v6, 0.0)
    with pytest.raises(rj.ParameterError, match="history"):
        s6.pitch_zigzag(v6, a, history=1)
