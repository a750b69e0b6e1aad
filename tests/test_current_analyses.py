"""Portraits and manoeuvres in a current, and gradients with respect to a current's
numbers (docs/currents.md, "Portraits and manoeuvres in a current").

- A portrait in a current with Eq. 2's terms integrates the full state from the start
  pose and time: its final states are `simulate_final`'s through the same lanes solve,
  bit for bit, and its fates are classified from the final relative state; in a current
  without Eq. 2's terms it is calm water's portrait, bit for bit.
- A turning circle and a zig-zag in a current (one compiled program for both) against
  `rj.simulate` with the same rudder program from the same start; the drift against the
  tide's closed-form displacement, and in the vortex and tide against the current along
  `rj.simulate`'s track integrated in numpy; `current=None` is calm water's test.
- `remus-jax portrait --current-file` through a file written by `current-example`.
- A `Lanes` portrait and `simulate_final` in a gridded field with a time axis step onto
  the time nodes inside the run, the last one included where the run goes on past it
  (a clamping field), and end where a tight `Vmap` solve ends.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import currents as C

VEHICLE = rj.preset("cfd")
THRUST = 30.0
# The package's and the reference's tolerances for the comparisons: the manoeuvre's lanes
# and simulate's diffrax solve each err by about rtol |x| over the run (|x| ~ 10 m here),
# so a comparison holds to about 1e-6 m at rtol 1e-8 and to 1e-8 at 1e-11 (margin x 100).
RTOL, ATOL = 1e-11, 1e-12


def field_current(circulation=3.0):
    """A vortex plus a tide: not uniform, not steady (Eq. 2's terms from both); one pytree
    for every value, so one compiled program serves every test of it."""
    return (C.Vortex(centre=(5.0, 8.0), circulation=circulation, core=4.0)
            + C.TidalCurrent(period=60.0, major=0.2, minor=0.05, phase=0.3, direction=0.4))


START, T0 = (1.0, -2.0, 0.5), 3.0


# ------------------------------------------------------------------------- portraits


def test_portrait_in_a_current_is_the_full_state_solve_classified():
    U0 = float(rj.forward_speed(VEHICLE, THRUST))
    initial = rj.sample_box(8, U0, seed=3)
    current = field_current()
    method = rj.Lanes(rtol=1e-8, atol=1e-10)
    p = rj.phase_portrait(VEHICLE, THRUST, initial, t1=20.0, chunk=8, current=current, start=START, method=method)
    assert p.states == "full" and not p.tails and p.t_settled is None
    assert p.summary()["states"] == "full" and p.summary()["linear_tails_used"] is False
    y6 = np.concatenate([initial, np.tile(START, (8, 1))], axis=1)
    final, status = rj.simulate_final(VEHICLE, THRUST, y6, 20.0, current=current, method=method)
    # the same field through the same lanes solve: bit for bit
    assert np.array_equal(status, p.status) and np.all(status == 0)
    assert np.array_equal(p.final, final[:, :3]) and np.array_equal(p.final_pose, final[:, 3:])
    # classified from the final relative state, as in calm water
    eqs = p.equilibria
    for i in range(8):
        near = [k for k, e in enumerate(eqs) if np.max(np.abs(p.final[i] - e.state)) / U0 < 1e-4]
        assert p.fate[i] == (near[0] if near else -1)
    # refused: linear tails and float32 in such a current, a start of the wrong shape
    float32 = dict(dtype=jnp.float32, method=rj.Lanes(rtol=1e-6, atol=1e-8))
    for kw, field in ((dict(tails=True), "tails"), (float32, "dtype"), (dict(start=(1.0, 2.0)), "start")):
        with pytest.raises(rj.ParameterError) as e:
            rj.phase_portrait(VEHICLE, THRUST, initial, t1=20.0, chunk=8, current=current, **kw)
        assert e.value.field == field


def test_portrait_in_a_current_without_eq2_terms_is_calm_waters_bitwise():
    initial = np.array([[1.2, 0.1, 0.05], [0.8, -0.2, -0.1], [1.5, 0.0, 0.2], [0.3, 0.1, 0.0]] * 2)
    calm = rj.phase_portrait(VEHICLE, THRUST, initial, t1=20.0, chunk=8)
    path = rj.CurrentPath(t0=0.0, dt=5.0, cx=jnp.asarray([0.0, 0.3, 0.1, -0.2, 0.0]),
                          cy=jnp.asarray([0.1, 0.0, 0.4, 0.2, 0.1]))
    for current in (rj.Current.from_degrees(0.5, 120.0), path):
        p = rj.phase_portrait(VEHICLE, THRUST, initial, t1=20.0, chunk=8, current=current)
        assert p.states == "relative" and p.tails and p.final_pose is None
        for name in ("final", "status", "fate", "t_settled"):
            assert np.array_equal(getattr(p, name), getattr(calm, name), equal_nan=True), name


def _timed_grid(times, edge):
    """A 800 m square grid whose velocity varies in time and space, with time nodes `times`."""
    t = np.asarray(times, float)
    axis = np.linspace(-400.0, 400.0, 5)
    tt, nn, ee = np.meshgrid(t, axis, axis, indexing="ij")
    values = np.stack([0.2 + 0.1 * np.sin(tt / 30.0) + 2e-4 * ee, -0.1 + 0.1 * np.cos(tt / 25.0) + 1e-4 * nn], -1)
    return C.GriddedCurrent(north=jnp.asarray(axis), east=jnp.asarray(axis), depth=None, time=jnp.asarray(t),
                            values=jnp.asarray(values), dry=None, edge=edge)


@pytest.mark.parametrize("times, edge, t0", [([0.0, 40.0, 80.0], "clamp", 50.0),  # past the last node
                                              ([0.0, 40.0, 80.0, 200.0], "refuse", 20.0)])  # two inside
def test_lanes_step_across_a_grids_time_nodes_to_the_end_of_the_run(times, edge, t0):
    """The outside tester's clamped tide: a portrait whose run [t0, t0 + 100] held a time
    node of the grid, with no save time after it, stepped zero-length steps there until
    max_steps (every trajectory). Now the portrait ends where `simulate_final` by the same
    `Lanes` ends (bit for bit: both give the nodes inside the run as save times; before,
    `simulate_final` refused `Lanes`) and where a `Vmap` solve at rtol 1e-13 ends: the
    lanes err by about rtol |y| over the run (rtol 1e-10), compared with margin x 100."""
    grid = _timed_grid(times, edge)
    U0 = float(rj.forward_speed(VEHICLE, THRUST))
    initial = rj.sample_box(8, U0, seed=3)
    rtol = 1e-10
    lanes = rj.Lanes(rtol=rtol, atol=1e-12, max_steps=100_000)
    p = rj.phase_portrait(VEHICLE, THRUST, initial, t1=100.0, chunk=8, current=grid, t0=t0, method=lanes)
    assert np.all(p.status == rj.Status.success), p.summary()["status_counts"]
    y6 = np.concatenate([initial, np.zeros((8, 3))], axis=1)
    final, status = rj.simulate_final(VEHICLE, THRUST, y6, t0 + 100.0, t0=t0, current=grid, method=lanes)
    assert np.all(status == 0)
    assert np.array_equal(p.final, final[:, :3]) and np.array_equal(p.final_pose, final[:, 3:])
    tight = rj.Vmap(rtol=1e-13, atol=1e-15, max_steps=100_000)
    ref, ref_status = rj.simulate_final(VEHICLE, THRUST, y6, t0 + 100.0, t0=t0, current=grid, method=tight)
    assert np.all(ref_status == 0)
    err = np.max(np.abs(final - ref), axis=0)  # per component: u, v, r, x, y, psi
    assert np.all(err <= 100 * rtol * np.max(np.abs(ref), axis=0)), err
    # backwards the lanes cannot save: refused at the edge, naming the method and the current
    with pytest.raises(rj.ParameterError) as e:
        rj.simulate_final(VEHICLE, THRUST, y6, t0, t0=t0 + 100.0, current=grid, method=lanes)
    assert e.value.field == "method" and "GriddedCurrent" in e.value.rule and "backwards" in e.value.rule


def test_a_track_that_leaves_a_grid_or_meets_land_has_its_status():
    """A refusing grid 40 m square with a land node at its north-west corner: a track
    north-west meets land, one south-east leaves the grid, one that turns inside stays."""
    axis = jnp.linspace(-20.0, 20.0, 5)
    dry = np.zeros((5, 5), bool)
    dry[4, 0] = True  # north 20 m, east -20 m
    grid = C.GriddedCurrent(north=axis, east=axis, depth=None, time=None, values=jnp.full((5, 5, 2), 0.1),
                            dry=jnp.asarray(dry))
    U0 = float(rj.forward_speed(VEHICLE, THRUST))
    turn = [e for e in rj.find_equilibria(rj.compile_model(VEHICLE, THRUST)) if e.kind == "stable focus"][0]
    initial = np.array([[U0, 0.0, 0.0]] * 2 + [list(turn.state)] + [[U0, 0.0, 0.0]] * 5)
    headings = np.array([-np.pi / 4, 0.75 * np.pi, 0.0] + [0.75 * np.pi] * 5)
    # one start heading per portrait: the first two trajectories in two portraits
    codes = []
    for psi in headings[:3]:
        p = rj.phase_portrait(VEHICLE, THRUST, initial, t1=30.0, chunk=8, current=grid, start=(0.0, 0.0, psi))
        codes.append(p.status)
    assert codes[0][0] == rj.Status.land and codes[1][0] == rj.Status.left_grid
    assert codes[2][2] == rj.Status.success and p.fate[2] >= 0
    assert sum(p.summary()["status_counts"].values()) == len(p.fate)
    assert p.summary()["status_counts"].get("success") == int(np.sum(p.status == 0))
    assert np.all(p.fate[p.status != 0] == -2)
    # the saved paths' report, as codes
    t = np.linspace(0.0, 1.0, 3)
    paths = np.array([[[0.0, 0.0], [15.0, -15.0], [30.0, -30.0]], [[0.0, 0.0], [-10.0, 10.0], [-30.0, 30.0]],
                      [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]])
    report = C.path_report(grid, t, paths)
    assert np.array_equal(np.asarray(report.status), [rj.Status.land, rj.Status.left_grid, rj.Status.success])


def test_simulate_and_simulate_final_report_the_grid_statuses_per_item():
    """The same grid through `rj.simulate` (one batch: land, left the grid, inside) and
    `rj.simulate_final` (the same codes); a grid-free current's program is untouched."""
    axis = jnp.linspace(-20.0, 20.0, 5)
    dry = np.zeros((5, 5), bool)
    dry[4, 0] = True
    grid = C.GriddedCurrent(north=axis, east=axis, depth=None, time=None, values=jnp.full((5, 5, 2), 0.1),
                            dry=jnp.asarray(dry))
    U0 = float(rj.forward_speed(VEHICLE, THRUST))
    turn = [e for e in rj.find_equilibria(rj.compile_model(VEHICLE, THRUST)) if e.kind == "stable focus"][0]
    y0 = np.array([[U0, 0.0, 0.0, 0.0, 0.0, -np.pi / 4], [U0, 0.0, 0.0, 0.0, 0.0, 0.75 * np.pi],
                   [*turn.state, 0.0, 0.0, 0.0]])
    run = rj.simulate(VEHICLE, THRUST, y0, np.linspace(0.0, 30.0, 31), current=grid)
    expect = [rj.Status.land, rj.Status.left_grid, rj.Status.success]
    assert np.array_equal(np.asarray(run.status), expect)
    final, status = rj.simulate_final(VEHICLE, THRUST, y0, 30.0, current=grid)
    assert np.array_equal(status, expect)
    # where it stopped: just short of the land cell's weight / the edge (|x| or |y| near 20 m,
    # or inside the cell next to the dry node), never past the grid
    assert np.all(np.abs(final[:2, 3:5]) <= 20.0 + 1e-9)
    # A clamping grid holds its edge values beyond its edges: leaving it is no failure
    # (the outside tester's `--edge clamp` runs were all `left_grid`); land is still land.
    clamp = C.GriddedCurrent(north=axis, east=axis, depth=None, time=None, values=jnp.full((5, 5, 2), 0.1),
                             dry=jnp.asarray(dry), edge="clamp")
    run = rj.simulate(VEHICLE, THRUST, y0, np.linspace(0.0, 30.0, 31), current=clamp)
    assert np.array_equal(np.asarray(run.status), [rj.Status.land, rj.Status.success, rj.Status.success])
    assert np.max(np.abs(np.asarray(run.ys)[1, -1, 3:5])) > 20.0  # it did go beyond the edge
    report = C.path_report(clamp, run.ts[1], np.asarray(run.ys)[1, :, 3:5])
    assert bool(report.left_grid) and not bool(C.path_report(clamp, run.ts[1], np.asarray(run.ys)[1, :, 3:5],
                                                               refusing_only=True).left_grid)


def test_times_outside_a_grids_time_axis_are_refused_at_the_edge():
    """`simulate` and `simulate_final` through a refusing grid with a time axis [0, 100] s:
    a run that leaves it is a ParameterError naming the times, before any integration."""
    axis = jnp.linspace(-50.0, 50.0, 3)
    grid = C.GriddedCurrent(north=axis, east=axis, depth=None, time=jnp.asarray([0.0, 100.0]),
                            values=jnp.full((2, 3, 3, 2), 0.1), dry=None)
    y0 = np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(rj.ParameterError) as e:
        rj.simulate(VEHICLE, THRUST, y0, np.linspace(90.0, 130.0, 5), current=grid)
    assert e.value.field == "ts" and "time axis" in e.value.rule
    with pytest.raises(rj.ParameterError) as e:
        rj.simulate_final(VEHICLE, THRUST, y0[None], 20.0, t0=-10.0, current=grid)
    assert e.value.field == "t1"


# ------------------------------------------------------------------------- manoeuvres


@pytest.fixture(scope="module")
def manoeuvres():
    """A turning circle and a zig-zag in the vortex and tide, and in the tide alone (the
    vortex's circulation 0): one compiled program (the short program) for all four."""
    method = rj.Lanes(rtol=RTOL, atol=ATOL)
    kw = dict(start=START, t0=T0, method=method, rate_limit=np.inf)
    out = {}
    for name, current in (("field", field_current()), ("tide", field_current(0.0))):
        out[name] = (rj.turning_test(VEHICLE, THRUST, 0.2, current=current, **kw),
                     rj.zigzag_test(VEHICLE, THRUST, current=current, **kw))
    return out


def test_manoeuvres_in_a_gridded_current_report_land_per_item():
    """A turning circle and a zig-zag through a steady gridded field (nodes 20 m apart): a
    batch of two rudder angles from east -37 m heading north, the circles
    about 4.4 m across: the one turning west enters the cells next to the dry node at east
    -60 m (`land`), the other stays clear (`success`); the zig-zag, far from it, succeeds."""
    axis = jnp.linspace(-100.0, 100.0, 11)
    dry = np.zeros((11, 11), bool)
    dry[5, 2] = True  # north 0 m, east -60 m: its cells reach east -40 m
    grid = C.GriddedCurrent(north=axis, east=axis, depth=None, time=None, values=jnp.full((11, 11, 2), 0.05),
                            dry=jnp.asarray(dry))
    turn = rj.turning_test(VEHICLE, THRUST, np.array([-0.2, 0.2]), current=grid, start=(0.0, -37.0, 0.0),
                           rate_limit=np.inf)
    assert sorted(int(c) for c in turn.status) == [rj.Status.success, rj.Status.land]
    zz = rj.zigzag_test(VEHICLE, THRUST, current=grid, start=(0.0, 30.0, 0.0), rate_limit=np.inf)
    assert zz.status == rj.Status.success


def test_turning_circle_in_a_current_against_simulate(manoeuvres):
    turn, _ = manoeuvres["field"]
    assert turn.status == 0 and turn.pieces is None
    U0 = float(rj.forward_speed(VEHICLE, THRUST))
    y0 = np.array([U0, 0.0, 0.0, *START])
    ts = T0 + np.array([0.0, turn.time_90, turn.time_180])
    ys = np.asarray(rj.simulate(VEHICLE, THRUST, y0, ts, current=field_current(), rudder=0.2, rtol=RTOL,
                                atol=ATOL).ys)
    # the heading change from the start's is 90 and 180 deg at those times
    np.testing.assert_allclose(np.abs(ys[1:, 5] - START[2]), [np.pi / 2, np.pi], rtol=0, atol=1e-8)
    c, s = np.cos(START[2]), np.sin(START[2])
    d = ys[:, 3:5] - np.asarray(START[:2])
    along, across = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    np.testing.assert_allclose([turn.advance, turn.transfer, turn.tactical_diameter],
                               [along[1], abs(across[1]), abs(across[2])], rtol=0, atol=1e-7)
    assert "drift" in turn.to_dict()


def test_zigzag_in_a_current_against_simulate(manoeuvres):
    _, zz = manoeuvres["field"]
    assert zz.status == 0
    U0 = float(rj.forward_speed(VEHICLE, THRUST))
    y0 = np.array([U0, 0.0, 0.0, *START])
    t = np.concatenate([[0.0], zz.switch_times[:1]])
    # the first leg at +rudder: at the first switch the heading change is the zig-zag's heading
    ys = np.asarray(rj.simulate(VEHICLE, THRUST, y0, T0 + t, current=field_current(), rudder=float(zz.rudder),
                                rtol=RTOL, atol=ATOL).ys)
    side = np.sign(ys[-1, 5] - START[2])
    np.testing.assert_allclose(side * (ys[-1, 5] - START[2]), zz.heading, rtol=0, atol=1e-8)


def test_drift_is_the_waters_displacement(manoeuvres):
    """In the tide alone (uniform in space) the water's displacement along any path is the
    tide's closed-form displacement over the run."""
    turn, zz = manoeuvres["tide"]
    tide = field_current(0.0).terms[1]
    for drift, t_end in ((turn.drift, turn.time_180), (zz.drift, zz.switch_times[2])):
        want = np.asarray(tide.displacement(T0, T0 + t_end), float)
        np.testing.assert_allclose(drift, want, rtol=0, atol=1e-8)
        assert np.max(np.abs(want)) > 0.1


def test_drift_in_a_non_uniform_field_is_the_waters_displacement_along_the_track(manoeuvres):
    """In the vortex and the tide (not uniform, not steady) the turning circle's drift is
    the current at the vehicle's position integrated along its track: `rj.simulate`'s
    track from the same start saved at 201 times to 180 deg, the current there
    integrated by Simpson's rule in numpy (its error, about dt^4 T / 180 times the fourth
    time derivative of the current met, with dt ~ 0.1 s and the vortex's time scale
    core / U0 ~ 3 s, is below 1e-8 m; the integrations' own errors ~1e-9 m at rtol
    1e-11), and not the start's velocity times the time."""
    from scipy.integrate import simpson

    turn, _ = manoeuvres["field"]
    U0 = float(rj.forward_speed(VEHICLE, THRUST))
    ts = T0 + np.linspace(0.0, float(turn.time_180), 201)
    ys = np.asarray(rj.simulate(VEHICLE, THRUST, np.array([U0, 0.0, 0.0, *START]), ts, current=field_current(),
                                rudder=0.2, rtol=RTOL, atol=ATOL).ys)
    c = np.asarray(jax.vmap(field_current().earth_velocity)(ts, ys[:, 3:5]), float)
    want = simpson(c, x=ts, axis=0)
    np.testing.assert_allclose(turn.drift, want, rtol=0, atol=1e-7)
    start = c[0] * (ts[-1] - ts[0])
    assert np.max(np.abs(want - start)) > 1e-3  # (0.014 m here: 10^5 times the tolerance)


def test_calm_water_is_the_default_and_a_start_needs_a_current():
    with pytest.raises(rj.ParameterError) as e:
        rj.zigzag_test(VEHICLE, THRUST, start=(1.0, 0.0, 0.0))
    assert e.value.field == "start"
    with pytest.raises(rj.ParameterError) as e:
        rj.turning_test(VEHICLE, THRUST, 0.2, t0=5.0)
    assert e.value.field == "t0"


# ------------------------------------------------------------------------- the command line


def test_cli_portrait_through_a_current_file(tmp_path, capsys):
    from remus_jax.cli import main

    path = tmp_path / "vortex.nc"
    assert main(["current-example", "--kind", "vortex", "--out", str(path), "--json"]) == 0
    capsys.readouterr()
    argv = ["portrait", "--n", "8", "--t1", "5", "--current-file", str(path), "--x0", "300", "--psi0", "45",
            "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["states"] == "full" and out["linear_tail"] is False and out["failed"] == 0
    assert out["current_file"]["x0"] == 300.0 and out["current_file"]["psi0_deg"] == 45.0
    assert abs(sum(out["basin_fractions"].values()) - 1.0) < 1e-12
    for bad, flag in ((["--current-file", str(tmp_path / "none.nc")], "--current-file"), (["--x0", "3"], "--x0")):
        assert _exit_code(main, ["portrait", "--n", "8", "--t1", "5", *bad]) == 2
        assert capsys.readouterr().err.strip().startswith(f"remus-jax: error: {flag}:")


def _exit_code(main, argv) -> int:
    """The command's exit status, whether it returns it or exits with it."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code
