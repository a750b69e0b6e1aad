"""Manoeuvres by simulation (turning circle, zig-zag, spirals, pull-out), the Nomoto model
and the IMO table, each against an independent scipy simulation of the same equations.

The reference here is `fin_rates` of tests/reference.py: Eq. 10 (its mass matrix solved
by numpy) on the hull's share of the totals plus the fin force, which for u > 0 is the
totals plus the rudder forces Y = rho cLa Sfin u|u| dr and N = rho cLa Sfin xfin u|u| dr,
integrated by scipy's DOP853 at rtol 1e-12; the rudder is
a state of the scipy system (moving at the rate limit until a terminal event says it has
reached its command), and every switching, heading and extremum is a terminal
`solve_ivp` event, located by scipy on its own dense output.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import scipy.signal

import remus_jax as rj
from reference import RUDDER, fin_jacobian, fin_rates, scaled_totals
from remus_jax._manoeuvre import _quadrature_samples, fit_first_order, overshoot_limits

U0 = 1.5
L = 1.33
MAX = math.radians(13.6)
TIGHT = rj.Lanes(rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------------------
# The independent reference


class Reference:
    """The model of a preset with its rudder scaled, in numpy."""

    def __init__(self, name="cfd", arm_scale=1.0, area_scale=1.0):
        self.p = scaled_totals(name, area_scale=area_scale, arm_scale=arm_scale)
        self.rudder = dict(RUDDER, area=RUDDER["area"] * area_scale, arm=RUDDER["arm"] * arm_scale)
        self.T = -self.p["Xuu"] * U0**2

    def nu_rates(self, nu, dr):
        return fin_rates(nu, self.p, self.T, dr, self.rudder)

    def full(self, y, dr):
        u, v, r, _, _, psi = y
        c, s = math.cos(psi), math.sin(psi)
        return np.concatenate([self.nu_rates(y[:3], dr), [u * c - v * s, u * s + v * c, r]])

    def steady(self, nu, dr):
        x, info, ier, msg = scipy.optimize.fsolve(lambda x: self.nu_rates(x, dr), nu, xtol=1e-13, full_output=True)
        assert np.max(np.abs(info["fvec"])) < 1e-13, msg  # converged to rounding
        return x

    def program(self, command0, rate, targets, max_time=400.0):
        """Run a rudder program: `targets` a list of (kind, level, new command or None),
        kind "abs_heading" (|psi| reaches level), "heading" (psi crosses level),
        "extremum" (r crosses 0) or "hold" (level seconds). Returns the (t, state, rudder)
        at the end of each target."""
        y = np.array([U0, 0, 0, 0, 0, 0, command0 if math.isinf(rate) else 0.0])
        t, c, out = 0.0, command0, []
        for kind, level, new in targets:
            t_start = t
            while True:
                moving = y[6] != c
                speed = math.copysign(rate, c - y[6]) if moving else 0.0

                def f(_, z, speed=speed):
                    return np.append(self.full(z[:6], z[6]), speed)

                events = []
                if kind != "hold":
                    g = {"abs_heading": lambda _, z: abs(z[5]) - level, "heading": lambda _, z: z[5] - level,
                         "extremum": lambda _, z: z[2]}[kind]
                    g.terminal = True
                    events.append(g)
                if moving:
                    ramp = lambda _, z, c=c: z[6] - c  # noqa: E731
                    ramp.terminal = True
                    events.append(ramp)
                t_end = t_start + level if kind == "hold" else t_start + max_time
                sol = scipy.integrate.solve_ivp(f, (t, t_end), y, method="DOP853", rtol=1e-12, atol=1e-12,
                                                events=events)
                assert sol.status >= 0
                hit = [i for i, te in enumerate(sol.t_events) if te.size]
                if moving and len(events) - 1 in hit and not (kind != "hold" and 0 in hit):
                    t, y = sol.t_events[-1][0], sol.y_events[-1][0].copy()
                    y[6] = c  # the rudder has reached its command
                    continue
                if kind == "hold":
                    t, y = sol.t[-1], sol.y[:, -1].copy()
                else:
                    assert 0 in hit, f"{kind} {level} not reached"
                    t, y = sol.t_events[0][0], sol.y_events[0][0].copy()
                break
            out.append((t, y[:6].copy(), y[6]))
            if new is not None:
                c = new
                if math.isinf(rate):
                    y[6] = c
        return out


@pytest.fixture(scope="module")
def ref():
    return Reference()


@pytest.fixture(scope="module")
def stable_ref():
    return Reference(arm_scale=2.2)


@pytest.fixture(scope="module")
def stable(cfd):
    return rj.scale_rudder(cfd, arm_scale=2.2)


@pytest.fixture(scope="module")
def T(cfd):
    return float(rj.thrust_for_speed(cfd, U0))


# --------------------------------------------------------------------------------------
# 1. Turning circle


def scipy_turning(ref, dr, rate=math.inf, settle=100 * L / U0):
    (t90, y90, _), (t180, y180, _), (_, yend, _) = ref.program(
        dr, rate, [("abs_heading", math.pi / 2, None), ("abs_heading", math.pi, None),
                   ("hold", settle, None)])
    eq = ref.steady(yend[:3], dr)
    speed = math.hypot(eq[0], eq[1])
    return dict(advance=y90[3], transfer=abs(y90[4]), tactical_diameter=abs(y180[4]),
                steady_diameter=2 * speed / abs(eq[2]), drift_angle=math.atan2(eq[1], eq[0]),
                speed_loss=1 - speed / U0, steady_r=eq[2], time_90=t90, time_180=t180)


@pytest.fixture(scope="module")
def nominal_turn(cfd, T):
    return rj.turning_test(cfd, T, method=TIGHT)


@pytest.mark.parametrize("rate_deg", [math.inf, 10.0])
def test_turning_circle_equals_an_independent_scipy_simulation(cfd, T, ref, rate_deg, nominal_turn):
    rate = math.radians(rate_deg)
    tc = nominal_turn if math.isinf(rate) else rj.turning_test(cfd, T, MAX, rate_limit=rate, method=TIGHT)
    want = scipy_turning(ref, MAX, rate)
    assert tc.status_name == "success" and tc.direction == "port" and tc.rate_limit == rate
    for key, value in want.items():
        assert getattr(tc, key) == pytest.approx(value, rel=1e-8, abs=1e-9), key


def test_turning_circle_at_default_tolerances_within_1e6_of_scipy(cfd, T, ref):
    tc = rj.turning_test(cfd, T, math.radians(7.0))
    want = scipy_turning(ref, math.radians(7.0))
    for key in ("advance", "transfer", "tactical_diameter", "steady_diameter", "time_180"):
        assert getattr(tc, key) == pytest.approx(want[key], rel=1e-6), key


def test_the_nominal_tactical_diameter_is_about_4_4_m_and_8_m_with_the_arm_doubled(nominal_turn, stable, T):
    # docs/manoeuvres.md, "Turning circle": 4.37 m (3.28 L); with the arm x2.2 8.03 m.
    assert nominal_turn.tactical_diameter == pytest.approx(4.4, abs=0.05)
    assert nominal_turn.tactical_diameter_L == pytest.approx(3.3, abs=0.02)
    wide = rj.turning_test(stable, T)
    assert wide.tactical_diameter == pytest.approx(8.0, abs=0.1)
    assert wide.tactical_diameter > 1.8 * nominal_turn.tactical_diameter


def test_the_steady_turn_is_the_stable_equilibrium_at_that_rudder_angle(cfd, T, nominal_turn):
    (turn,) = [e for e in rj.find_equilibria(cfd, T, rudder=MAX) if e.stable]
    assert nominal_turn.steady_r == pytest.approx(turn.r, rel=1e-12)
    assert nominal_turn.steady_diameter == pytest.approx(2 * turn.turning_circle.radius, rel=1e-12)
    assert nominal_turn.drift_angle == pytest.approx(turn.turning_circle.drift_angle, rel=1e-12)


def test_a_negative_rudder_turns_to_starboard_the_mirror_image(cfd, T, nominal_turn):
    mirror = rj.turning_test(cfd, T, -MAX, method=TIGHT)
    assert mirror.direction == "starboard" and mirror.steady_r > 0
    for key in ("advance", "transfer", "tactical_diameter", "steady_diameter", "time_90", "time_180"):
        assert getattr(mirror, key) == pytest.approx(getattr(nominal_turn, key), rel=1e-9), key


def test_a_batch_of_designs_and_angles_is_one_call_equal_to_single_runs(cfd, T):
    designs = rj.stack_vehicles([cfd, rj.scale_rudder(cfd, arm_scale=1.5)])
    angles = [math.radians(4.0), math.radians(9.0), -MAX]
    batch = rj.turning_test(designs, T, angles)
    assert batch.advance.shape == (2, 3) and batch.shape == (2, 3) and np.all(batch.ok)
    for i, v in enumerate([cfd, rj.scale_rudder(cfd, arm_scale=1.5)]):
        for j, a in enumerate(angles):
            one = rj.turning_test(v, T, a)
            item = batch[i, j]  # every field's item (a tree map), the pieces too
            assert item.shape == () and item.rudder == a and item.direction == one.direction
            for key in ("advance", "transfer", "tactical_diameter", "steady_diameter", "speed_loss"):
                assert getattr(item, key) == pytest.approx(getattr(one, key), rel=1e-10), (i, j, key)
            np.testing.assert_allclose(rj.manoeuvre_history(item)[1], rj.manoeuvre_history(one)[1], rtol=0, atol=1e-9)
    row = batch[1]  # one design's rudders
    assert row.shape == (3,) and row.pieces.t.shape[0] == 3 and row.status_name == ["success"] * 3
    np.testing.assert_array_equal(row.advance, batch.advance[1])
    d = batch.to_dict()  # every field as lists, the status as names, the degrees and the derived values
    assert np.shape(d["advance_L"]) == (2, 3) and d["status"] == [["success"] * 3] * 2
    assert d["rudder_deg"][1] == pytest.approx([4.0, 9.0, -13.6], rel=1e-14)
    assert d["direction"] == [["port", "port", "starboard"]] * 2


def test_a_large_batch_runs_in_chunks_with_the_same_results(cfd, T):
    designs = rj.stack_vehicles([cfd, rj.scale_rudder(cfd, arm_scale=2.0)])
    angles = np.radians([2.0, 6.0, 10.0, -7.0, -13.6])
    chunks = rj.turning_test(designs, T, angles, chunk=8)  # 10 items: two chunks
    assert np.all(chunks.ok)
    for i, v in enumerate([cfd, rj.scale_rudder(cfd, arm_scale=2.0)]):
        for j in (0, 2, 4):
            one = rj.turning_test(v, T, angles[j])
            for key in ("advance", "transfer", "tactical_diameter", "steady_diameter", "time_180"):
                assert getattr(chunks[i, j], key) == pytest.approx(getattr(one, key), rel=1e-12), key


# The batch of test_a_large_batch_runs_in_chunks_with_the_same_results again, in a fresh
# process with two CPU devices: one chunk on each. (The zig-zag batches run the same
# chunked program, `_chunked_program`.)
_TWO_DEVICES = r"""
import sys
import jax
jax.config.update("jax_num_cpu_devices", 2)
jax.config.update("jax_enable_x64", True)
import numpy as np
import remus_jax as rj
assert len(jax.devices()) == 2
cfd = rj.preset("cfd")
designs = rj.stack_vehicles([cfd, rj.scale_rudder(cfd, arm_scale=2.0)])
two = rj.turning_test(designs, float(sys.argv[2]), np.radians([2.0, 6.0, 10.0, -7.0, -13.6]), chunk=8)
np.savez(sys.argv[1], **{k: getattr(two, k) for k in sys.argv[3:]})
"""


def test_a_batch_split_across_two_cpu_devices_gives_the_same_circles(cfd, T, tmp_path):
    import subprocess
    import sys

    keys = ["advance", "transfer", "tactical_diameter", "steady_diameter", "time_180", "status"]
    out = tmp_path / "two.npz"
    p = subprocess.run([sys.executable, "-c", _TWO_DEVICES, str(out), repr(T), *keys], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    two = np.load(out)
    designs = rj.stack_vehicles([cfd, rj.scale_rudder(cfd, arm_scale=2.0)])
    one = rj.turning_test(designs, T, np.radians([2.0, 6.0, 10.0, -7.0, -13.6]), chunk=8)
    assert np.all(one.ok)
    for key in keys:
        # Each chunk is the same program wherever it runs: bitwise in practice.
        np.testing.assert_allclose(two[key], getattr(one, key), rtol=1e-12, atol=0, err_msg=key)


def test_a_turn_too_slow_for_the_time_allowed_is_reported_not_raised(cfd, stable, T):
    tc = rj.turning_test(stable, T, math.radians(0.5), max_time=5.0)
    assert tc.status_name == "not_reached" and math.isnan(tc.tactical_diameter)
    # 3 s after the rudder step the nominal vehicle is still far from its steady turn.
    short = rj.turning_test(cfd, T, settle_time=3.0)
    assert short.status_name == "not_settled" and math.isnan(short.steady_diameter)


def test_lanes_events_are_diffraxs_event_with_a_root_finder(cfd, T):
    # Each lane its own rudder (lane_args), end time and event level; the crossing located
    # on the dense output, as diffrax.Event(..., root_finder=Newton) locates it.
    import diffrax
    import optimistix as optx

    from remus_jax._current import CalmWater
    from remus_jax._fields import rates_components, vector_field
    from remus_jax._integrate._lanes import lanes_final

    model = rj.compile_model(cfd, T)
    n = 8
    dr = jnp.linspace(0.05, 0.2, n)
    level = jnp.linspace(0.3, 2.5, n)
    t1 = jnp.where(jnp.arange(n) == 3, 0.5, 200.0)  # lane 3 ends before its event
    y0 = jnp.tile(jnp.array([U0, 0.0, 0.0, 0.0, 0.0, 0.0]), (n, 1))
    final, status, _, _, t_event = lanes_final(
        lambda t, y, a: rates_components(model, t, y, CalmWater(), a[0]), y0, 0.0, t1, (dr, level),
        jnp.asarray(150.0), 1e-10, 1e-12, 100_000, event=lambda t, y, a: jnp.abs(y[5]) - a[1])
    assert np.all(np.asarray(status) == 0) and np.isnan(t_event[3])
    @jax.jit
    @jax.vmap
    def diffrax_event(d, lv):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), diffrax.Tsit5(), 0.0, 200.0, None, y0[0], args=(model, CalmWater(), d),
            stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-12), max_steps=100_000,
            event=diffrax.Event(lambda t, y, args, **kw: jnp.abs(y[5]) - lv,
                                root_finder=optx.Newton(rtol=1e-13, atol=1e-13)))
        return sol.ts[-1], sol.ys[-1]

    pick = np.array([0, 5, 7])
    ts, ys = diffrax_event(dr[pick], level[pick])
    np.testing.assert_allclose(np.asarray(t_event)[pick], np.asarray(ts), rtol=1e-9)
    np.testing.assert_allclose(np.asarray(final)[pick], np.asarray(ys), rtol=1e-8, atol=1e-10)


# --------------------------------------------------------------------------------------
# 2. Zig-zag


def scipy_zigzag(ref, dr, heading, rate=math.inf, side=-1.0):
    out = ref.program(dr, rate, [("heading", side * heading, -dr), ("extremum", 0.0, None),
                                 ("heading", -side * heading, dr), ("extremum", 0.0, None),
                                 ("heading", side * heading, -dr)])
    (t1, _, _), (_, e1, _), (_, _, _), (_, e2, _), (t3, _, _) = out
    return dict(first_overshoot=side * e1[5] - heading, second_overshoot=-side * e2[5] - heading, period=t3 - t1,
                time_to_first_switch=t1)


@pytest.mark.parametrize("case", ["10/10", "8/10 rate 10", "stable 10/10 rate 5"])
def test_zigzag_equals_an_independent_scipy_simulation(cfd, stable, T, ref, stable_ref, case):
    dr, hd, rate, v, r = {
        "10/10": (10.0, 10.0, math.inf, cfd, ref),
        "8/10 rate 10": (8.0, 10.0, 10.0, cfd, ref),
        "stable 10/10 rate 5": (10.0, 10.0, 5.0, stable, stable_ref),
    }[case]
    dr, hd, rate = math.radians(dr), math.radians(hd), math.radians(rate)
    z = rj.zigzag_test(v, T, dr, hd, rate_limit=rate, method=TIGHT)
    assert z.ok and z.status_name == "success"
    for key, value in scipy_zigzag(r, dr, hd, rate).items():
        assert getattr(z, key) == pytest.approx(value, rel=1e-8, abs=1e-9), key


def test_a_batch_of_zigzags_in_chunks_equals_single_runs(cfd, stable, T):
    angles = np.radians([10.0, -8.0, 6.0, 13.0, -12.0])
    # 10 items in chunks of 8: two chunks (the singles run as one short program each),
    # with a rate-limited rudder.
    z = rj.zigzag_test(rj.stack_vehicles([cfd, stable]), T, angles, chunk=8, rate_limit=math.radians(10.0))
    assert z.first_overshoot.shape == (2, 5) and np.all(z.ok)
    for i, v in enumerate([cfd, stable]):
        for j, a in enumerate(angles):
            one = rj.zigzag_test(v, T, a, rate_limit=math.radians(10.0))
            for key in ("first_overshoot", "second_overshoot", "period", "time_to_first_switch"):
                assert getattr(z, key)[i, j] == pytest.approx(getattr(one, key), rel=1e-10), (i, j, key)
    assert z[1, 4].name == "-12/12" and z.name[0][:2] == ["10/10", "-8/8"]
    t, y, _ = rj.manoeuvre_history(z[1, 4])  # the batch's pieces give the item's history
    t1, y1, _ = rj.manoeuvre_history(rj.zigzag_test(stable, T, angles[4], rate_limit=math.radians(10.0)))
    np.testing.assert_allclose(y, y1, rtol=0, atol=1e-9)


def test_the_unstable_vehicle_overshoots_far_more_than_the_stable_one(cfd, stable, T):
    nominal, wide = rj.zigzag_test(cfd, T), rj.zigzag_test(stable, T)
    assert nominal.first_overshoot > 2 * wide.first_overshoot > 0
    assert nominal.second_overshoot > nominal.first_overshoot  # growing: no straight-line stability


def test_a_rudder_below_the_fold_cannot_check_the_unstable_vehicles_yaw(cfd, T):
    # At 1 deg of reversed rudder the nominal vehicle keeps its turn (the hysteresis loop
    # spans about +-5 deg): the yaw is never checked, and the test says so.
    z = rj.zigzag_test(cfd, T, math.radians(1.0), max_time=30.0)
    assert z.status_name == "not_reached" and math.isnan(z.first_overshoot)


def test_the_zigzag_history_passes_through_its_switching_headings(cfd, T):
    z = rj.zigzag_test(cfd, T, rate_limit=math.radians(10.0))
    t, y, dr = rj.manoeuvre_history(z)
    assert np.all(np.diff(t) >= 0) and np.max(np.abs(dr)) == pytest.approx(math.radians(10.0), rel=1e-12)
    for ts, level in zip(z.switch_times, (-1, 1, -1)):
        k = np.argmin(np.abs(t - ts))
        assert t[k] == pytest.approx(ts, abs=1e-12) and y[k, 5] == pytest.approx(level * z.heading, abs=1e-7)


# --------------------------------------------------------------------------------------
# 3. Spirals and pull-out


def test_the_direct_spiral_traces_the_hysteresis_loop_as_scipy_does(cfd, T, ref):
    deg = [13.6, 8, 3, 0, -3, -8, -13.6, -8, -3, 0, 3, 8, 13.6]
    angles = np.radians(deg)
    hold = 50.0
    s = rj.spiral_test(cfd, T, angles, hold_time=hold)
    out = ref.program(angles[0], math.inf, [("hold", hold, a) for a in angles[1:]] + [("hold", hold, None)])
    want = np.array([ref.steady(y[:3], a)[2] for (_, y, _), a in zip(out, angles)])
    assert s.settled.all()
    np.testing.assert_allclose(s.r, want, rtol=1e-9)
    # Down the port branch through 0 and 3 deg of opposite rudder, the jump at -8 deg, and
    # back up the starboard branch through 0 and 3 deg: the loop.
    assert np.all(s.r[:5] < 0) and np.all(s.r[5:11] > 0) and np.all(s.r[11:] < 0)
    assert s.r[3] == pytest.approx(-s.r[9], rel=1e-9)  # the loop at zero rudder: two turns


def test_the_reverse_spiral_holds_each_yaw_rate_with_the_steady_rudder_angle(cfd, T, ref):
    targets = np.array([-0.33, -0.2, -1e-4, 0.0, 0.1, 0.3])
    s = rj.reverse_spiral_test(cfd, T, targets)
    assert s.settled.all()
    for r, dr, u, v in zip(targets, s.rudder, s.u, s.v):
        # Independent: (u, v, dr) with the yaw rate fixed, from Eq. 10 with the rudder.
        x = scipy.optimize.fsolve(lambda x: ref.nu_rates([x[0], x[1], r], x[2]), [u, v, dr], xtol=1e-14)
        assert np.allclose([u, v, dr], x, rtol=1e-9, atol=1e-12)
    # The unstable middle branch: through the origin with the slope of the linear Nomoto K.
    nm = rj.nomoto(cfd, T)
    assert s.rudder[3] == 0 and s.rudder[2] * nm.K == pytest.approx(-1e-4, rel=1e-3)


def scipy_reverse_loop(ref, nm, r_c, rate, hold=100 * L / U0, limit=MAX):
    """The reverse spiral's loop in scipy: the numpy model, the PI law on the yaw rate (gains
    for natural frequency w = 2 U0/L, damping 1, from the Nomoto K and T) and the rudder
    following its command, dr' = clip(10 w (command - dr), +-rate). Returns the final
    (u, v, r, z, dr) and the command there."""
    w = 2 * U0 / L
    kp, ki = (1 - 2 * w * nm.T) / nm.K, -w**2 * nm.T / nm.K

    def f(_, y):
        command = min(max(kp * (y[2] - r_c) + ki * y[3], -limit), limit)
        return np.concatenate([ref.nu_rates(y[:3], y[4]), [y[2] - r_c, min(max(10 * w * (command - y[4]), -rate), rate)]])

    sol = scipy.integrate.solve_ivp(f, (0.0, hold), [U0, 0, 0, 0, 0], method="DOP853", rtol=1e-10, atol=1e-12)
    y = sol.y[:, -1]
    return y, kp * (y[2] - r_c) + ki * y[3]


def test_a_rate_limited_rudder_keeps_the_reverse_spirals_steady_angles_and_may_lose_the_loop(cfd, T, ref):
    targets = np.array([-0.33, -0.2, -1e-4, 0.0, 0.1, 0.3])
    step = rj.reverse_spiral_test(cfd, T, targets)
    fast = rj.reverse_spiral_test(cfd, T, targets, rate_limit=math.radians(20.0))
    assert step.settled.all() and fast.settled.all()
    np.testing.assert_allclose(fast.rudder, step.rudder, rtol=0, atol=1e-12)  # dr = command at a steady state
    # At 5 deg/s the rudder is too slow for the loop on the unstable branch near the folds:
    # those yaw rates are not held (an oscillation), as scipy's loop shows.
    slow = rj.reverse_spiral_test(cfd, T, targets, rate_limit=math.radians(5.0))
    nm = rj.nomoto(cfd, T)
    held = []
    for r_c in targets:
        y, command = scipy_reverse_loop(ref, nm, r_c, math.radians(5.0))
        held.append(abs(y[2] - r_c) <= 1e-6 * (abs(r_c) + U0 / L) and abs(y[4] - command) <= 1e-6 * MAX)
    assert slow.settled.tolist() == held and not all(held)
    np.testing.assert_allclose(slow.rudder[slow.settled], step.rudder[slow.settled], rtol=0, atol=1e-12)


@pytest.mark.parametrize("arm, side", [(1.0, -1), (2.2, 0)])
def test_pullout_residual_yaw_rate_is_the_zero_rudder_turn_or_zero(cfd, T, arm, side):
    v = rj.scale_rudder(cfd, arm_scale=arm)
    p = rj.pullout_test(v, T)
    assert p.status_name == "success" and p.turn_r < 0
    turns = [e.r for e in rj.find_equilibria(v, T) if e.stable and e.r != 0]
    if side:
        assert p.residual_r == pytest.approx(min(turns), rel=1e-12) and not p.straight
    else:
        assert turns == [] and p.residual_r == 0 and p.straight


def test_a_design_of_margin_005_settles_to_straight_running_in_the_pullout(cfd, T):
    # Its slowest decay at x0 is 0.05 U0/L: when the hold ends on the rate criterion the
    # state is 2 settle_tol U0 from x0, within the reach that counts as settled, in time.
    v = rj.scale_rudder(cfd, area_scale=1.4108, arm_scale=1.4101)
    assert 0.045 < float(rj.stability_margin(v)) < 0.055
    p = rj.pullout_test(v, T)
    assert p.status_name == "success" and p.straight and p.residual_r == 0.0 and p.turn_r < 0


def test_pullout_matches_scipy_with_a_rate_limited_rudder(cfd, T, ref):
    hold = 100 * L / U0
    p = rj.pullout_test(cfd, T, math.radians(8.0), rate_limit=math.radians(5.0))
    out = ref.program(math.radians(8.0), math.radians(5.0), [("hold", hold, 0.0), ("hold", hold, None)])
    assert p.residual_r == pytest.approx(ref.steady(out[1][1][:3], 0.0)[2], rel=1e-10)


def test_the_pullout_takes_a_batch_of_designs_and_rudders_with_each_items_numbers(cfd, T):
    vehicles = [cfd, rj.scale_rudder(cfd, arm_scale=2.2)]  # a residual turn, and straight running
    angles = np.radians([8.0, -13.6])
    batch = rj.pullout_test(rj.stack_vehicles(vehicles), T, angles)  # 4 lanes: the single run's program
    assert isinstance(batch, rj.results.PullOutTest) and batch.shape == (2, 2)
    for i, v in enumerate(vehicles):
        for j, a in enumerate(angles):
            one, item = rj.pullout_test(v, T, a), batch[i, j]
            assert item.shape == () and item.status_name == one.status_name == "success"
            assert bool(item.straight) == bool(one.straight) == (i == 1)
            assert item.turn_r == pytest.approx(one.turn_r, rel=1e-12) and np.sign(one.turn_r) == -np.sign(a)
            np.testing.assert_allclose(item.residual_state, one.residual_state, rtol=1e-12, atol=1e-14)
    d = batch.to_dict()  # the single item's keys, in its order, every value a nested list
    assert list(d) == ["rudder_deg", "rudder_rate", "turn_r", "residual_r", "residual_state", "straight", "status"]
    assert np.shape(d["residual_state"]) == (2, 2, 3) and d["straight"] == [[False, False], [True, True]]
    assert d["rudder_deg"][0] == pytest.approx([8.0, -13.6], rel=1e-14) and d["status"] == [["success"] * 2] * 2


def test_the_direct_spiral_takes_a_batch_of_designs_one_lane_each(cfd, T):
    vehicles = [cfd, rj.scale_rudder(cfd, arm_scale=2.2)]
    angles = np.radians([13.6, 8, 3, 0, -3, -8, -13.6, -8, -3, 0, 3, 8, 13.6])
    batch = rj.spiral_test(rj.stack_vehicles(vehicles), T, angles, hold_time=50.0)
    assert batch.shape == (2,) and batch.r.shape == (2, angles.size)
    for i, v in enumerate(vehicles):
        one = rj.spiral_test(v, T, angles, hold_time=50.0)
        assert one.shape == () and batch[i].settled.tolist() == one.settled.tolist()
        np.testing.assert_allclose(batch[i].r, one.r, rtol=1e-10)
        assert batch.to_dict()["points"][i] == one.to_dict()["points"]
    # The nominal design traces the loop (two turns at zero rudder), the stable one a single curve.
    assert batch.r[0, 3] == pytest.approx(-batch.r[0, 9], rel=1e-9) and abs(batch.r[1, 3]) < 1e-9
    assert list(one.to_dict()) == ["kind", "points"] and one.to_dict()["kind"] == "direct"


# --------------------------------------------------------------------------------------
# 4. Nomoto


def numpy_linearisation(ref):
    """Eq. 10 with the rudder, linearised at x0: (A, b) of [v, r]' = A [v, r] + b dr, A the
    sway-yaw block of the numpy model's Jacobian (written by hand) and b its response to a
    unit rudder angle (the rudder term is linear in dr)."""
    x0 = np.array([U0, 0.0, 0.0])
    A = fin_jacobian(x0, ref.p, ref.T, 0.0, ref.rudder)[1:, 1:]
    b = (fin_rates(x0, ref.p, ref.T, 1.0, ref.rudder) - fin_rates(x0, ref.p, ref.T, 0.0, ref.rudder))[1:]
    return A, b


@pytest.mark.parametrize("which", ["nominal", "stable"])
def test_nomoto_from_the_linearisation_equals_scipy_signal(cfd, stable, T, ref, stable_ref, which):
    v, r = (cfd, ref) if which == "nominal" else (stable, stable_ref)
    A, b = numpy_linearisation(r)
    num, den = scipy.signal.ss2tf(A, b[:, None], np.array([[0.0, 1.0]]), np.zeros((1, 1)))
    num = num[0][-2:]  # b2 s + (a21 b1 - a11 b2)
    K = num[1] / den[2]
    T1, T2 = -1 / np.roots(den)
    T3 = num[0] / num[1]
    nm = rj.nomoto(v, T)
    assert nm.K == pytest.approx(K, rel=1e-10)
    assert nm.T == pytest.approx((T1 + T2 - T3).real, rel=1e-10)
    assert sorted([nm.T1.real, nm.T2.real]) == pytest.approx(sorted([T1.real, T2.real]), rel=1e-10)
    assert (nm.T < 0) == (which == "nominal")  # negative T: no straight-line stability


def test_nomoto_is_differentiable_in_every_field_and_the_thrust_as_central_differences_say(stable, T):
    # K and T are rational in the reduced coefficients and U0 = sqrt(-T/Xu|u|), smooth but
    # curved near the pitchfork (det A -> 0 at arm x1.94; this design is at x2.2), so a
    # central difference D(h) has truncation error c h^2 and rounding about eps |f| / h:
    # h = 1e-5 |x| (1e-5 for a zero field) keeps both near 1e-9 relative. The truncation
    # error is measured, not guessed: D(2h) - D(h) = 3 c h^2, so D(h) is within
    # |D(2h) - D(h)| / 3 of the derivative (twice that, and the rounding, the tolerance).
    from jax import tree_util

    f = jax.jit(lambda v, t: jnp.stack([rj.nomoto(v, t).K, rj.nomoto(v, t).T]))
    grad = jax.jacrev(lambda v, t: jnp.stack([rj.nomoto(v, t).K, rj.nomoto(v, t).T]), argnums=(0, 1))
    gv, gt = grad(stable, T)
    jv, jt = jax.jit(grad)(stable, T)  # the same under jit
    np.testing.assert_allclose(np.asarray(jt), np.asarray(gt), rtol=1e-12)
    for a, b in zip(jax.tree.leaves(jv), jax.tree.leaves(gv)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.asarray(f(stable, T)), [rj.nomoto(stable, T).K, rj.nomoto(stable, T).T],
                               rtol=1e-14)  # XLA may fuse the operations differently: to rounding
    leaves, tree = tree_util.tree_flatten(stable)
    names = [tree_util.keystr(k) for k, _ in tree_util.tree_leaves_with_path(stable)]
    x = np.array([float(a) for a in leaves])
    h = 1e-5 * np.where(x == 0, 1.0, np.abs(x))
    moves = np.array([-2, -1, 1, 2])
    finite = np.isfinite(x)
    # Every field moved by -2h, -h, h, 2h in turn: one vmapped, compiled call.
    steps = np.zeros((x.size, moves.size, x.size))
    for i in np.flatnonzero(finite):
        steps[i, :, i] = moves * h[i]
    batch = tree_util.tree_unflatten(tree, [jnp.asarray(np.where(finite[i], x[i] + steps[:, :, i].ravel(), x[i]))
                                            for i in range(x.size)])
    fs = np.asarray(jax.vmap(f, in_axes=(0, None))(batch, T)).reshape(x.size, moves.size, 2)
    fx = np.asarray(f(stable, T))
    eps = np.finfo(float).eps
    checked = 0
    for i, (name, g) in enumerate(zip(names, jax.tree.leaves(gv))):
        g = np.asarray(g)
        if not finite[i] or name.endswith("max_deflection"):  # rate, stall, deflection: no effect at x0
            assert np.all(g == 0), name
            continue
        d1, d2 = (fs[i, 2] - fs[i, 1]) / (2 * h[i]), (fs[i, 3] - fs[i, 0]) / (4 * h[i])
        tol = abs(d1 - d2) / 3 * 2 + 10 * eps * np.abs(fx) / h[i]
        assert np.all(np.abs(g - d1) <= tol), (name, g, d1, tol)
        scale = h[i] / 1e-5  # |x|, or 1 for a zero field
        assert np.all(tol <= 1e-7 * (np.abs(g) + np.abs(fx) / scale)), (name, tol)  # not vacuous
        checked += bool(np.any(g != 0))
    assert checked >= 10  # the hull's linear coefficients, masses, the rudder's design variables
    d1 = (np.asarray(f(stable, T * (1 + 1e-5))) - np.asarray(f(stable, T * (1 - 1e-5)))) / (2e-5 * T)
    np.testing.assert_allclose(np.asarray(gt), d1, rtol=1e-8)
    # K is U0 (I P - G Q)/(G J - H I) and T carries 1/U0: d log K / d log T = 1/2, d log T / d log T = -1/2.
    np.testing.assert_allclose(np.asarray(gt) * T / fx, [0.5, -0.5], rtol=1e-12)


def test_the_first_order_fit_recovers_an_exact_nomoto_response():
    K, Tn = -2.5, 3.0
    t = np.linspace(0, 20, 400)
    dr = 0.1 * np.sign(np.sin(0.7 * t))
    r = np.sin(0.3 * t) * 0.05
    r_dot = (K * dr - r) / Tn
    got = fit_first_order(dr, r, r_dot)
    assert got[0] == pytest.approx(K, rel=1e-12) and got[1] == pytest.approx(Tn, rel=1e-12) and got[2] < 1e-15


@pytest.fixture(scope="module")
def small_zigzag(stable, T):
    return rj.zigzag_test(stable, T, math.radians(0.2), method=TIGHT)


def test_the_zigzag_fit_is_the_integral_least_squares_whatever_the_sampling(small_zigzag):
    # The fit minimises the time integral of the squared residual of r' over the run, by
    # Gauss-Legendre quadrature on each piece. The integrand is C^1 on a piece (v|v| and
    # r|r| have a jump in their second derivative where v or r changes sign), so the
    # quadrature converges as n^-3: from 200 to 800 nodes a piece K and T move by less than
    # 1e-9 relative (the 10/10 zig-zags; 1e-12 here), near the re-integration's rtol 1e-10.
    z = small_zigzag
    fit, fine = rj.fit_nomoto(z, 200), rj.fit_nomoto(z, 800)
    assert fit.samples == 5 * 200 and fine.samples == 5 * 800  # five pieces: three reversals, two extrema
    assert fine.K == pytest.approx(fit.K, rel=1e-8) and fine.T == pytest.approx(fit.T, rel=1e-8)
    assert fine.r_squared == pytest.approx(fit.r_squared, rel=1e-8)
    # The same integral by the trapezoidal rule on the evenly spaced history of each piece
    # (a step of the rudder is a repeated time, dt = 0: the rule sees the jump): error
    # O(dt^2), 2.4e-5 in T at dt <= 0.0094 s (1e-6 at five times the samples).
    t, y, dr = rj.manoeuvre_history(z, 200)
    dt = np.diff(t)
    w = np.concatenate([[0.0], dt]) / 2 + np.concatenate([dt, [0.0]]) / 2
    model = z.pieces.model  # the run's
    r_dot = np.asarray(jax.vmap(lambda yy, d: rj.rates(model, yy[:3], rudder=d)[2])(jnp.asarray(y), jnp.asarray(dr)))
    K, Tn, _ = fit_first_order(dr, y[:, 2], r_dot, w)
    assert K == pytest.approx(fit.K, rel=1e-4) and Tn == pytest.approx(fit.T, rel=1e-4)
    # The plain mean over those samples, 200 a piece whatever its length, weights the
    # short pieces more: it moves K and T by 10-25 % (what fit_nomoto did before).
    K0, T0, _ = fit_first_order(dr, y[:, 2], r_dot)
    assert abs(K0 / fit.K - 1) > 0.05 and abs(T0 / fit.T - 1) > 0.2


def test_a_small_zigzag_fit_is_the_linearised_models_fit(small_zigzag, stable, T, stable_ref):
    # At 0.2 deg the stable vehicle is linear: fitting its zig-zag gives what fitting the
    # linearised second-order model, driven by the same rudder history, gives (scipy),
    # with the same integral least squares (the fit's own quadrature nodes and weights).
    z = small_zigzag
    fit = rj.fit_nomoto(z)
    A, b = numpy_linearisation(stable_ref)
    t, _, dr, w = _quadrature_samples(z, 200)
    edges = z.pieces.t[np.isfinite(z.pieces.t)]
    xs, x = [], np.zeros(2)
    for t0, t1 in zip(edges[:-1], edges[1:]):
        on = (t > t0) & (t < t1)
        d = dr[on][0]  # the rudder as a step: fixed on each piece
        sol = scipy.integrate.solve_ivp(lambda _, x: A @ x + b * d, (t0, t1), x, t_eval=np.append(t[on], t1),
                                        rtol=1e-12, atol=1e-14, method="DOP853")
        xs.append(sol.y.T[:-1])
        x = sol.y[:, -1]
    xs = np.concatenate(xs)
    r_dot = (xs @ A.T + np.outer(dr, b))[:, 1]
    K, Tn, _ = fit_first_order(dr, xs[:, 1], r_dot, w)
    assert fit.K == pytest.approx(K, rel=0.02) and fit.T == pytest.approx(Tn, rel=0.02)
    # ... and both differ from the low-frequency reduction T1 + T2 - T3 (docs).
    assert abs(fit.T) < 0.5 * rj.nomoto(stable, T).T


# --------------------------------------------------------------------------------------
# 5. IMO MSC.137(76), by analogy


def test_overshoot_limits_follow_msc137_by_length_over_speed():
    assert overshoot_limits(0.89) == (10.0, 25.0)
    assert overshoot_limits(10.0) == (10.0, 25.0)  # 5 + 10/2, 17.5 + 7.5: continuous
    assert overshoot_limits(20.0) == (15.0, 32.5)
    assert overshoot_limits(30.0) == (20.0, 40.0)


def scipy_initial_turning(ref, dr=math.radians(10.0), heading=math.radians(10.0)):
    """The distance travelled along the track until |psi| = heading, with the rudder stepped
    to dr at t = 0: the path length as an eighth state of the scipy system."""
    def f(_, z):
        return np.append(ref.full(z[:6], dr), math.hypot(z[0], z[1]))

    hit = lambda _, z: abs(z[5]) - heading  # noqa: E731
    hit.terminal = True
    sol = scipy.integrate.solve_ivp(f, (0.0, 100.0), [U0, 0, 0, 0, 0, 0, 0], method="DOP853", rtol=1e-12,
                                    atol=1e-12, events=hit)
    return sol.y_events[0][0][6]


@pytest.mark.parametrize("which", ["nominal", "stable"])
def test_initial_turning_is_the_distance_travelled_to_10_deg_as_scipy_integrates_it(cfd, stable, T, ref, stable_ref,
                                                                                    which):
    v, r = (cfd, ref) if which == "nominal" else (stable, stable_ref)
    lines = {c.name: c for c in rj.imo_criteria(rj.turning_test(v, T), rj.zigzag_test(v, T, method=TIGHT))}
    c = lines["initial turning (10 deg rudder)"]
    assert c.unit == "L" and c.limit == 2.5
    assert c.value * L == pytest.approx(scipy_initial_turning(r), rel=1e-8)
    assert c.passed is (c.value <= 2.5)


def test_initial_turning_needs_a_10_10_zigzag_and_stopping_is_never_computed(cfd, T, nominal_turn):
    lines = {c.name: c for c in rj.imo_criteria(nominal_turn, rj.zigzag_test(cfd, T, math.radians(8.0)))}
    assert lines["initial turning (10 deg rudder)"].passed is None
    stop = lines["stopping (track reach)"]
    assert stop.value is None and stop.passed is None and "no propeller dynamics" in stop.note
    assert {c.name: c for c in rj.imo_criteria(nominal_turn)}["stopping (track reach)"].passed is None


def test_criteria_table_for_the_nominal_and_the_stable_vehicle(cfd, stable, T, nominal_turn):
    lines = {c.name: c for c in rj.imo_criteria(nominal_turn, rj.zigzag_test(cfd, T))}
    assert lines["advance"].passed and lines["advance"].value == pytest.approx(nominal_turn.advance / L)
    assert lines["tactical diameter"].passed
    assert lines["10/10 zig-zag first overshoot"].passed is False  # about 21 deg > 10 deg
    assert lines["20/20 zig-zag first overshoot"].passed is None  # 20 deg exceeds 13.6 deg
    wide = {c.name: c for c in rj.imo_criteria(rj.turning_test(stable, T), rj.zigzag_test(stable, T))}
    assert wide["tactical diameter"].passed is False  # about 6 L: the price of stability
    assert wide["10/10 zig-zag first overshoot"].passed


# --------------------------------------------------------------------------------------
# 6. Bad input: one clear error naming the field


@pytest.mark.parametrize("call, field", [
    (lambda v, T: rj.turning_test(v, T, math.radians(14.0)), "rudder"),
    (lambda v, T: rj.turning_test(v, T, 0.0), "rudder"),
    (lambda v, T: rj.turning_test(v, T, rate_limit=0.0), "rate_limit"),
    (lambda v, T: rj.turning_test(v, T, rate_limit=-1.0), "rate_limit"),
    (lambda v, T: rj.turning_test(v, T, rate_limit=float("nan")), "rate_limit"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.3]), "rudder"),
    (lambda v, T: rj.turning_test(v, T, [[0.1, 0.2]]), "rudder"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.2], devices=()), "devices"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.2], devices=["cpu"]), "devices"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.2], chunk=12), "chunk"),
    (lambda v, T: rj.zigzag_test(v, T, [0.1, 0.2], chunk=0), "chunk"),
    (lambda v, T: rj.zigzag_test(v, T, [0.1, 0.2], devices=3), "devices"),
    (lambda v, T: rj.turning_test(v, T, [0.1])[0, 0], "index"),
    (lambda v, T: rj.zigzag_test(v, T, [0.1])[1], "index"),
    (lambda v, T: rj.zigzag_test(v, T, 0.1)[0], "index"),
    (lambda v, T: rj.manoeuvre_history(rj.zigzag_test(v, T, [0.1, 0.2])), "test"),
    (lambda v, T: rj.zigzag_test(v, T, [0.1, 0.2], devices=jax.devices()[0]), "devices"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.2], devices=jax.devices()[:1] * 2), "devices"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.2], chunk="abc"), "chunk"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.2], chunk=8.5), "chunk"),
    (lambda v, T: rj.turning_test(v, T, [0.1, 0.2], chunk=float("nan")), "chunk"),
    (lambda v, T: rj.zigzag_test(v, T, 0.0), "rudder"),
    (lambda v, T: rj.zigzag_test(v, T, [0.1, 0.0]), "rudder"),
    (lambda v, T: rj.zigzag_test(v, T, [0.1, 0.2], [0.1, 0.2, 0.3]), "heading"),
    (lambda v, T: rj.zigzag_test(v, T, math.radians(20.0)), "rudder"),
    (lambda v, T: rj.zigzag_test(v, T, 0.1, 0.0), "heading"),
    (lambda v, T: rj.zigzag_test(v, T, rate_limit=0.0), "rate_limit"),
    (lambda v, T: rj.turning_test(v, T, method=rj.Vmap()), "method"),
    (lambda v, T: rj.turning_test(v, T, method=rj.Lanes(max_steps=0)), "method.max_steps"),
    (lambda v, T: rj.turning_test(rj.stack_vehicles([rj.stack_vehicles([v, v])] * 2), T), "vehicle"),
    (lambda v, T: rj.turning_test(v, T, settle_tol=float("nan")), "settle_tol"),
    (lambda v, T: rj.manoeuvre_history(rj.zigzag_test(v, T), n_per_piece=1.5), "n_per_piece"),
    (lambda v, T: rj.manoeuvre_history(rj.zigzag_test(v, T), t1=-1.0), "t1"),
    (lambda v, T: rj.turning_test(v, -1.0), "thrust"),
    (lambda v, T: rj.pullout_test(v, T, 1.0), "rudder"),
    (lambda v, T: rj.imo_criteria(rj.turning_test(v, T, [0.1, 0.2])), "turning"),
    (lambda v, T: rj.imo_criteria(rj.turning_test(v, T), rj.turning_test(v, T)), "zigzag10"),
    (lambda v, T: rj.spiral_test(v, T, hold_time=0.0), "hold_time"),
])
def test_bad_input_is_a_parameter_error_naming_the_field(cfd, T, call, field):
    with pytest.raises(rj.ParameterError) as e:
        call(cfd, T)
    assert e.value.field == field


def test_the_manoeuvres_own_status_codes_are_status_members():
    from remus_jax._integrate._status import INTEGRATION_CODES
    from remus_jax._manoeuvre._program import NOT_REACHED, NOT_SETTLED

    assert (NOT_REACHED, NOT_SETTLED) == (rj.Status.not_reached, rj.Status.not_settled)
    assert {NOT_REACHED, NOT_SETTLED}.isdisjoint(INTEGRATION_CODES)  # the integration's codes pass through


def test_rudder_ramp_is_a_rudder_for_the_vector_field(cfd, T):
    ramp = rj.RudderRamp(t0=1.0, angle=0.1, rate=-0.2)
    model = rj.compile_model(cfd, T)
    y = jnp.array([1.5, 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(rj.rates(model, y, 2.0, rudder=ramp)),
                               np.asarray(rj.rates(model, y, rudder=-0.1)), rtol=1e-15)


# --------------------------------------------------------------------------------------
# 7. The documentation's examples run as written, and say what they print


def test_the_docs_examples_run_as_written_and_their_numbers_hold(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "manoeuvres.md").read_text()
    text = text.split("\n## Manoeuvres by simulation\n", 1)[1].split("\n## On the command line\n", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 6 and all(b.startswith("import jax\njax.config.update(\"jax_enable_x64\", True)\n")
                                    for b in blocks)
    spaces = []
    for block in blocks:
        ns: dict = {}
        exec(compile(block, "docs/manoeuvres.md", "exec"), ns)  # noqa: S102 - our own documentation
        spaces.append(ns)
    capsys.readouterr()
    turning, grid, zigzag, spirals, nomoto, imo = spaces
    # "4.37 m (3.28 L); with the arm x2.2 it is 8.03 m (6.04 L)"; "from 3.70 m to 4.49 m"
    assert round(turning["turn"].tactical_diameter, 2) == 4.37 and round(turning["turn"].tactical_diameter_L, 2) == 3.28
    assert round(turning["wide"].tactical_diameter, 2) == 8.03 and round(turning["wide"].tactical_diameter_L, 2) == 6.04
    assert round(turning["turn"].advance, 2) == 3.70
    slow = rj.turning_test(turning["nominal"], turning["thrust"], rate_limit=math.radians(10))
    assert round(slow.advance, 2) == 4.49
    assert grid["grid"].tactical_diameter.shape == (4, 3) and grid["grid"].ok.all()
    # "21.4 deg, then 68.5 deg; with a 10 deg/s rudder the first overshoot is 94 deg"; "+-5.4 deg"
    assert round(math.degrees(zigzag["zz"].first_overshoot), 1) == 21.4
    assert round(math.degrees(zigzag["zz"].second_overshoot), 1) == 68.5
    assert round(math.degrees(zigzag["slow"].first_overshoot)) == 94 and zigzag["stuck"].status_name == "not_reached"
    folds = [e for e in rj.find_equilibria(zigzag["nominal"], zigzag["thrust"], rudder=math.radians(5.4)) if e.u > 0]
    assert len(folds) == 3 and len([e for e in rj.find_equilibria(
        zigzag["nominal"], zigzag["thrust"], rudder=math.radians(5.41)) if e.u > 0]) == 1
    r = spirals["direct"].r
    assert np.all(r[:5] < 0) and np.all(r[5:11] > 0) and np.all(r[11:] < 0)
    rev = spirals["reverse"]
    assert rev.settled.all() and rev.rudder[3] == 0 and np.all(np.diff(rev.rudder[2:5]) > 0)
    assert round(spirals["pull"].residual_r, 3) == -0.347 and not spirals["pull"].straight
    # The Nomoto section: "K = -1.9 1/s and T = 0.43 s against the reduction's -6.4 1/s and 4.2 s", "T2 = 4.9 s"
    small = rj.fit_nomoto(rj.zigzag_test(nomoto["stable"], nomoto["thrust"], math.radians(0.2)))
    lin = rj.nomoto(nomoto["stable"], nomoto["thrust"])
    assert (round(small.K, 1), round(small.T, 2), round(lin.K, 1), round(lin.T, 1)) == (-1.9, 0.43, -6.4, 4.2)
    assert round(max(lin.T1.real, lin.T2.real), 1) == 4.9
    # "R^2 0.48, against 0.80 for the arm x2.2 design's 10/10"; "fits K = -1.3 1/s, T = 0.34 s"
    assert round(rj.fit_nomoto(rj.zigzag_test(nomoto["nominal"], nomoto["thrust"])).r_squared, 2) == 0.48
    wide = rj.zigzag_test(nomoto["stable"], nomoto["thrust"])
    wide_fit = rj.fit_nomoto(wide)
    assert round(wide.period, 1) == 4.7 and round(wide_fit.r_squared, 2) == 0.80
    assert (round(wide_fit.K, 1), round(wide_fit.T, 2)) == (-1.3, 0.34)
    # "dK/d(arm scale) at x2.2: +25.15", a central difference of K in the arm scale
    k_of = lambda k: rj.nomoto(rj.scale_rudder(nomoto["nominal"], arm_scale=k), nomoto["thrust"]).K  # noqa: E731
    assert round(float(nomoto["dK"]), 2) == 25.15
    assert float(nomoto["dK"]) == pytest.approx((k_of(2.2 + 1e-5) - k_of(2.2 - 1e-5)) / 2e-5, rel=1e-8)
    # IMO: "advance 2.78 L, tactical diameter 3.28 L ... fails both overshoot limits"
    lines = {c.name: c for c in rj.imo_criteria(rj.turning_test(imo["nominal"], imo["thrust"]),
                                                 rj.zigzag_test(imo["nominal"], imo["thrust"]))}
    assert round(lines["advance"].value, 2) == 2.78 and lines["advance"].passed
    # "initial turning 0.89 L"; "the arm x2.2 design ... the initial turning (1.09 L)"
    assert round(lines["initial turning (10 deg rudder)"].value, 2) == 0.89
    wide = {c.name: c for c in rj.imo_criteria(turning["wide"], rj.zigzag_test(nomoto["stable"], nomoto["thrust"]))}
    assert round(wide["initial turning (10 deg rudder)"].value, 2) == 1.09 and wide["tactical diameter"].passed is False
    assert not lines["10/10 zig-zag first overshoot"].passed and not lines["10/10 zig-zag second overshoot"].passed


@pytest.mark.parametrize("call", [lambda v, T, a: rj.turning_test(v, T, a),
                                  lambda v, T, a: rj.zigzag_test(v, T, [0.1, a]),
                                  lambda v, T, a: rj.pullout_test(v, T, a),
                                  lambda v, T, a: rj.spiral_test(v, T, rudders=[0.0, -a])])
def test_a_rudder_angle_beyond_the_fin_is_refused_by_the_one_rule(cfd, T, call):
    # The manoeuvres' angles are checked by _validate.check_deflection: the same refusal,
    # word for word, as every other entry point that takes an angle.
    from remus_jax._validate import check_deflection

    angle = 1.01 * float(cfd.rudder.max_deflection)
    with pytest.raises(rj.ParameterError) as want:
        check_deflection(angle, cfd, "x")
    with pytest.raises(rj.ParameterError) as e:
        call(cfd, T, angle)
    assert e.value.rule == want.value.rule, (e.value.rule, want.value.rule)
