"""The closed loop, Monte Carlo and the co-design in any current (docs/currents.md, "Monte
Carlo and the closed loop in a current"): batches of currents, the per-sample field
parameters, the grid statuses and `remus-jax montecarlo --current-file`."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from helpers import assert_one_line_error, run_cli, strict_json
from remus_jax import currents
from remus_jax._control._simulate import _solve_jit
from remus_jax._montecarlo._sampling import sample_field

# Short runs, few save times: the compiled programs are shared between the tests.
T1, TS = 30.0, np.linspace(0.0, 30.0, 7)
VORTEX = dict(circulation=4.0, core=10.0)
# The rtol of the default methods (Lanes, Vmap) is 1e-8 and atol 1e-10; two integrations
# of the same equations by different code paths (or step sequences) agree to about
# rtol * |x| ~ 1e-8 * 60 m: 1e-6 m leaves margin for rounding on another CPU.
POSITION_TOL = 1e-6


def _y0(n, U0=1.5):
    y = np.zeros((n, 6))
    y[:, 0] = U0
    y[:, 5] = np.linspace(-0.2, 0.2, n)
    return y


@pytest.fixture(scope="module")
def thrust(cfd_thrust):
    return cfd_thrust


@pytest.fixture(scope="module")
def shared_vortex_run(cfd, thrust):
    """Two trajectories in one shared vortex, under a line of sight (Lanes)."""
    vortex = currents.Vortex(centre=(25.0, 4.0), **VORTEX)
    return vortex, rj.simulate_closed_loop(cfd, thrust, rj.LineOfSight(), _y0(2), T1, ts=TS, current=vortex)


def test_perturbed_current_is_the_moved_and_scaled_field(rng):
    """time_offset is a tide's phase, shift a vortex's centre, scale its circulation, mean
    a uniform current added: against the analytic currents built so (independent
    formulas), with the gradient and the time derivative."""
    tide = currents.TidalCurrent.from_constituents({"M2": {"major": 0.3, "minor": 0.1, "phase": 0.4}})
    tau = 1234.5
    w = 2.0 * math.pi / currents.TIDAL_PERIODS["M2"]
    shifted = currents.TidalCurrent.from_constituents({"M2": {"major": 0.3, "minor": 0.1, "phase": 0.4 - w * tau}})
    mean = rj.Current(speed=0.2, direction=1.0)
    p = rng.normal(size=(5, 2)) * 30.0
    t = rng.uniform(0, 3600, size=5)
    got = currents.PerturbedCurrent(tide, time_offset=tau, mean=mean)
    want = shifted.earth_velocity(t, p) + mean.velocity
    np.testing.assert_allclose(got.earth_velocity(t, p), want, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got.time_derivative(t, p), shifted.time_derivative(t, p), rtol=1e-10, atol=1e-16)
    vortex = currents.Vortex(centre=(3.0, -2.0), **VORTEX)
    moved = currents.PerturbedCurrent(vortex, shift=(10.0, 5.0), scale=1.5)
    other = currents.Vortex(centre=(13.0, 3.0), circulation=1.5 * VORTEX["circulation"], core=VORTEX["core"])
    np.testing.assert_allclose(moved.earth_velocity(0.0, p), other.earth_velocity(0.0, p), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(moved.gradient(0.0, p), other.gradient(0.0, p), rtol=1e-10, atol=1e-15)
    assert not moved.uniform and moved.steady and moved.eq2_terms


def test_closed_loop_without_gains_is_simulate_in_a_vortex(cfd, thrust):
    """With every gain zero the rudder stays at 0: the closed loop is `rj.simulate` (the
    model's own field, another code path) with the vortex's Eq. 2 terms. (The line of
    sight of `shared_vortex_run` over an idle autopilot: the gains are leaves of the
    controller, so this is that fixture's compiled program, with other numbers.)"""
    vortex = currents.Vortex(centre=(25.0, 4.0), **VORTEX)
    idle = rj.LineOfSight(autopilot=rj.HeadingAutopilot(kp=0.0, ki=0.0, kd=0.0, kv=0.0))
    y0 = _y0(2)
    r = rj.simulate_closed_loop(cfd, thrust, idle, y0, T1, ts=TS, current=vortex)
    assert np.all(np.asarray(r.status) == 0)
    np.testing.assert_array_equal(np.asarray(r.rudder), 0.0)
    for i in range(2):
        ref = rj.simulate(cfd, thrust, y0[i], TS, current=vortex)
        np.testing.assert_allclose(np.asarray(r.states[i]), np.asarray(ref.ys), rtol=0, atol=POSITION_TOL)
    # the vortex turns the track: not the calm water's straight line
    assert np.max(np.abs(np.asarray(r.states[:, :, 5] - y0[:, 5:6]))) > 1e-2


def test_a_batch_of_currents_is_each_trajectory_its_own(cfd, thrust, shared_vortex_run):
    """`currents.stack` of two vortices: each trajectory as in its vortex shared (the shared
    run for the first; the mirrored vortex gives the mirrored track for the second)."""
    vortex, shared = shared_vortex_run
    mirror = currents.Vortex(centre=(25.0, -4.0), circulation=-VORTEX["circulation"], core=VORTEX["core"])
    y0 = _y0(2)
    y0[1, 5] = -y0[0, 5]  # the mirror image of the first start
    both = rj.simulate_closed_loop(cfd, thrust, rj.LineOfSight(), y0, T1, ts=TS,
                                   current=currents.stack([vortex, mirror]))
    assert np.all(np.asarray(both.status) == 0)
    np.testing.assert_allclose(np.asarray(both.states[0]), np.asarray(shared.states[0]), rtol=0, atol=POSITION_TOL)
    # mirrored about the x axis: (u, -v, -r, x, -y, -psi)
    flip = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
    np.testing.assert_allclose(np.asarray(both.states[1]), np.asarray(both.states[0]) * flip, rtol=0,
                               atol=POSITION_TOL)


def test_steady_uniform_currents_take_todays_path_bit_for_bit(cfd, thrust):
    """A `Current` (a batch, leaf by leaf) and calm water go through today's closed-loop
    field unchanged: the same bits as its compiled core called as before any current
    could be given (no current axes), and a stack of the same currents, evaluated one
    trajectory at a time, agrees to rounding."""
    c = rj.Current(speed=np.array([0.3, 0.5]), direction=np.array([1.0, -2.0]))
    ctrl = rj.LineOfSight()
    y0 = _y0(2)
    r = rj.simulate_closed_loop(cfd, thrust, ctrl, y0, T1, ts=TS, current=c)
    model = rj.compile_model(cfd, thrust)
    per = lambda tree, n=8: jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), tree)  # noqa: E731
    pad = lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], 6, axis=0)])  # noqa: E731
    cur = rj.Current(speed=pad(c.speed), direction=pad(c.direction))
    start = pad(jnp.asarray(y0)[:, 3:5])
    saved, final, status = _solve_jit(rj.Lanes(), per(model), per(ctrl), ctrl.initial_state(pad(jnp.asarray(y0))),
                                             jnp.asarray(TS), cur, per(jnp.asarray(cfd.rudder.max_deflection)),
                                             per(jnp.asarray(cfd.rudder.rate_limit)), start, 100.0 * model.U0)
    np.testing.assert_array_equal(np.asarray(r.final), np.asarray(final[:2]))
    stacked = rj.simulate_closed_loop(cfd, thrust, ctrl, y0, T1, ts=TS,
                                      current=currents.stack([rj.Current(speed=0.3, direction=1.0),
                                                              rj.Current(speed=0.5, direction=-2.0)]))
    np.testing.assert_allclose(np.asarray(stacked.states), np.asarray(r.states), rtol=0, atol=POSITION_TOL)


def test_batches_of_currents_are_checked_at_the_edge(cfd, thrust):
    vortex = currents.Vortex(centre=(25.0, 4.0), **VORTEX)
    tide = currents.TidalCurrent.from_constituents({"M2": {"major": 0.3}})
    with pytest.raises(rj.ParameterError, match="currents\\[1\\]"):
        currents.stack([vortex, tide])
    with pytest.raises(rj.ParameterError, match="currents"):
        currents.stack([])
    three = currents.stack([vortex, vortex, vortex])
    with pytest.raises(rj.ParameterError) as e:
        rj.simulate_closed_loop(cfd, thrust, rj.LineOfSight(), _y0(2), T1, ts=TS, current=three)
    assert e.value.field == "current"
    # a vortex of two centres not given as a batch: the error says how to give one
    two = currents.Vortex(centre=np.array([[25.0, 4.0], [25.0, -4.0]]), circulation=4.0, core=10.0)
    with pytest.raises(rj.ParameterError, match="stack") as e:
        rj.simulate_closed_loop(cfd, thrust, rj.LineOfSight(), _y0(2), T1, ts=TS, current=two)
    assert e.value.field == "current"
    with pytest.raises(rj.ParameterError, match="perturbed.shift"):
        currents.PerturbedCurrent(vortex, shift=(1.0, 2.0, 3.0))


def _strip_field(dry_row=None):
    """A uniform 0.2 m/s eastward water on a 600 m x 300 m grid, 20 m cells, land at one
    row of nodes east of the track."""
    north, east = np.linspace(-300.0, 300.0, 31), np.linspace(-100.0, 200.0, 16)
    values = np.zeros((31, 16, 2))
    values[..., 1] = 0.2
    dry = None
    if dry_row is not None:
        dry = np.zeros((31, 16), bool)
        dry[dry_row, 7:] = True  # east >= 40 m
    return currents.GriddedCurrent(north=north, east=east, depth=None, time=None, values=values, dry=dry)


def test_montecarlo_in_a_field_reports_left_grid_and_land_per_sample(cfd, thrust):
    """Samples in a gridded field moved north by their own shifts: a sample's status is
    what its track in the same water, uniform and without the grid (another run), says
    of that sample's moved grid (`path_report`): left_grid when the track leaves the grid,
    land when it meets the row of land first, success else; the statistics of the
    successful samples only, and no NaN among them."""
    field = _strip_field(dry_row=25)  # land at north 200 m (plus the shift)
    variation = {"shift_north": rj.Uniform(-160.0, 60.0)}
    kw = dict(speed=0.0, horizon=120.0, n_times=61, n_profile=5, controller=rj.HeadingAutopilot(), group=8, chunk=8,
              disturbance="none")
    r = rj.run_montecarlo(cfd, thrust, 8, current_field=field, field_variation=variation, **kw)
    ref = rj.run_montecarlo(cfd, thrust, 8, **{**kw, "speed": 0.2, "direction": 90.0}, keep_tracks=8)
    shift = sample_field(0, 0, 8, variation)["field_shift"]
    ts = np.linspace(0.0, 120.0, 61)
    want = []
    for i in range(8):
        moved = currents.PerturbedCurrent(field, shift=shift[i])
        rep = currents.path_report(moved, ts, ref.tracks[i])
        land = bool(rep.met_land) and int(rep.first_dry) <= int(rep.first_outside)
        want.append(int(rj.Status.land) if land else int(rj.Status.left_grid) if bool(rep.left_grid) else 0)
    assert list(np.asarray(r.status)) == want
    assert {0, int(rj.Status.land), int(rj.Status.left_grid)} <= set(want)  # every case met
    ok = np.asarray(r.status) == 0
    np.testing.assert_allclose(r.final_x[ok], ref.final_x[ok], rtol=0, atol=POSITION_TOL * 10)
    s = r.summary()
    assert s["status_counts"]["land"] == want.count(20) and s["status_counts"]["left_grid"] == want.count(19)
    assert np.isfinite(s["cross_track_rms"]["mean"])


def test_codesign_cost_over_a_field_and_its_gradient_wrt_a_vortex_circulation(cfd, thrust):
    """The co-design's expected cost over a vortex shared by two samples (two initial
    headings), and d/dGamma of it by AD (reverse mode through `Vmap`, each sample's share
    its own) against central differences."""
    method = rj.Vmap(rtol=1e-10, atol=1e-12)
    d = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, -0.1]])

    def cost(gamma):  # 10 s from 10 m before the vortex: its strongest part
        vortex = currents.Vortex(centre=(10.0, 4.0), circulation=gamma, core=10.0)
        return rj.closed_loop_cost({}, cfd, thrust, rj.LineOfSight(), vortex, t1=10.0, ts=np.array([0.0, 5.0, 10.0]),
                                   disturbances=d, method=method)

    c = cost(4.0)
    assert np.isfinite(float(c.cost)) and int(c.failed) == 0 and np.shape(c.sample_tracking) == (2,)
    g = float(jax.grad(lambda gamma: cost(gamma).cost)(4.0))
    # central differences: truncation ~ h^2 |f'''| / 6 and noise ~ rtol |f| / h, far below 1e-5 |f'|
    h = 1e-3
    fd = (float(cost(4.0 + h).cost) - float(cost(4.0 - h).cost)) / (2 * h)
    assert g != 0.0
    np.testing.assert_allclose(g, fd, rtol=1e-5)


def test_cli_montecarlo_current_file(capsys, tmp_path):
    """`montecarlo --current-file` through a freshly written example tide: JSON of the
    run with the file and the offset, the statuses counted; bad files and a run outside
    the file's times are one-line errors naming the option."""
    tide = tmp_path / "tide.nc"
    rc, _, _ = run_cli(capsys, "current-example", "--kind", "tidal", "--out", str(tide))
    assert rc == 0
    rc, out, err = run_cli(capsys, "montecarlo", "--samples", "8", "--group", "8", "--chunk", "8", "--horizon", "20",
                           "--current-file", str(tide), "--current-time-offset", "600", "--json")
    assert rc == 0, err
    d = strict_json(out)
    assert d["current_file"] == str(tide) and d["current_time_offset"] == 600.0
    assert d["current_speed_dist"] == "fixed:0" and d["status_counts"] == {"success": 8}
    # the text says why samples failed (here two made to have met land)
    from remus_jax.cli.montecarlo import format_design

    assert "(0 failed)" in format_design("nominal", d)
    d.update(failed=2, status_counts={"success": 6, "land": 2})
    assert "(2 failed: land 2)" in format_design("nominal", d)
    # no drawn current directions (fixed:0 in a field): nothing cancels in the mean position;
    # drawn directions cancel only where the mean position is visibly nearer than the mean
    # distance (outside tester of issue 24, finding 7: 107.09 m both, "directions cancel")
    dist = d["distance_from_start"]["mean"]
    spread = dict(d, mean_final_position=[0.2 * dist, 0.1 * dist])
    assert "directions cancel" in format_design("nominal", spread) and "directions cancel" not in format_design(
        "nominal", spread, random_directions=False)
    aligned = dict(d, mean_final_position=[dist, 0.0])
    assert "directions cancel" not in format_design("nominal", aligned)
    rc, _, err = run_cli(capsys, "montecarlo", "--samples", "8", "--current-file", str(tmp_path / "none.nc"))
    assert_one_line_error(rc, err, "--current-file")
    rc, _, err = run_cli(capsys, "montecarlo", "--samples", "8", "--current-file", str(tide),
                         "--current-time-offset", "44990")
    assert_one_line_error(rc, err, "--current-time-offset")
    rc, _, err = run_cli(capsys, "montecarlo", "--samples", "8", "--current-time-offset", "10")
    assert_one_line_error(rc, err, "--current-time-offset")


def test_a_perturbed_grid_without_time_or_depth_axis_is_one_current_per_trajectory(cfd, thrust):
    # A grid without time and depth axes holds None there: its batched leaves (the
    # perturbation's scale, one per trajectory) are told from the shared ones all the same;
    # scaling the field by k is the field whose values are k times (stacked).
    axis = jnp.linspace(-200.0, 200.0, 5)
    values = jnp.stack([jnp.full((5, 5), 0.1), jnp.linspace(-0.1, 0.1, 25).reshape(5, 5)], axis=-1)
    grid = lambda vals: currents.GriddedCurrent(north=axis, east=axis, depth=None, time=None,  # noqa: E731
                                                values=vals, dry=None)
    k = np.array([0.5, 1.0, 2.0])
    ts = np.linspace(0.0, 10.0, 3)
    y0 = np.array([[1.5, 0.0, 0.0, 0.0, 0.0, 0.0]] * 3)
    scaled = rj.simulate_closed_loop(cfd, thrust, rj.LineOfSight(), y0, 10.0, ts=ts,
                                     current=currents.PerturbedCurrent(grid(values), scale=k))
    stacked = rj.simulate_closed_loop(cfd, thrust, rj.LineOfSight(), y0, 10.0, ts=ts,
                                      current=currents.stack([grid(values * ki) for ki in k]))
    assert np.all(np.asarray(scaled.status) == 0)
    np.testing.assert_allclose(np.asarray(scaled.states), np.asarray(stacked.states), rtol=0, atol=POSITION_TOL)
    assert not np.allclose(np.asarray(scaled.states)[0, -1, 3:5], np.asarray(scaled.states)[2, -1, 3:5])


def test_simulate_closed_loop_reports_land_and_left_grid_per_trajectory(cfd, thrust):
    """`simulate_closed_loop` in a refusing grid (the outside tester's runs said
    `solver_failed`): a trajectory held northwards (heading 0) east of the track meets a row
    of land at north 100 m, one west of it leaves the grid at north 150 m; each gets its
    own status (`currents.grid_status`, as the Monte Carlo's samples)."""
    north, east = np.linspace(-50.0, 150.0, 21), np.linspace(-30.0, 30.0, 7)
    dry = np.zeros((21, 7), bool)
    dry[15, 4:] = True  # north 100 m, east >= 10 m
    field = currents.GriddedCurrent(north=north, east=east, depth=None, time=None, values=np.zeros((21, 7, 2)),
                                    dry=dry)
    y0 = np.array([[1.5, 0.0, 0.0, 0.0, 15.0, 0.0], [1.5, 0.0, 0.0, 0.0, -15.0, 0.0]])
    out = rj.simulate_closed_loop(cfd, thrust, rj.HeadingAutopilot(), y0, 120.0, current=field)
    assert list(np.asarray(out.status)) == [int(rj.Status.land), int(rj.Status.left_grid)]
