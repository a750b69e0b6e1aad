"""Monte Carlo under control: the closed-loop statistics against numpy on the saved
trajectories, the closed loop against an independent scipy one (tests/reference.py),
steady and Gauss-Markov currents, the store's resume, bad input."""

import json
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import remus_jax as rj
from remus_jax._montecarlo._closed_loop import closed_loop_series, closed_loop_statistics
from remus_jax._montecarlo._store import MonteCarloStore

from helpers import run_cli
from helpers import strict_json

import reference as ref

U0 = 1.5
# A rudder that saturates and is rate limited, so every statistic is exercised.
LIMIT, RATE = math.radians(5.0), math.radians(20.0)
LOS = rj.LineOfSight(ki=0.4)
# One compiled run serves every test below and the command line's (groups of 16, 301 save
# times, 151 profile times, 16 kept tracks: what `remus-jax montecarlo --autopilot` runs).
N = 16
KW = dict(horizon=60.0, n_times=301, n_profile=151, group=N, chunk=N, keep_tracks=N, controller=LOS)
STATS = ("cross_track_rms", "heading_error_rms", "heading_error_max", "rudder_rms", "rudder_total_variation",
         "saturation_fraction", "cross_track")


@pytest.fixture(scope="module")
def vehicle():
    v = rj.preset("cfd")
    return eqx.tree_at(lambda v: (v.rudder.max_deflection, v.rudder.rate_limit), v, (jnp.asarray(LIMIT),
                                                                                     jnp.asarray(RATE)))


@pytest.fixture(scope="module")
def thrust(vehicle):
    return float(rj.thrust_for_speed(vehicle, U0))


@pytest.fixture(scope="module")
def steady(vehicle, thrust):
    return rj.run_montecarlo(vehicle, thrust, N, seed=3, **KW)


def numpy_statistics(ts, cross, heading_error, rudder, command, limit):
    """The closed-loop statistics written again in numpy (docs/montecarlo.md)."""
    T = ts[-1] - ts[0]
    rms = lambda a: np.sqrt(np.trapezoid(a**2, ts, axis=-1) / T)  # noqa: E731
    return {"cross_track_rms": rms(cross), "heading_error_rms": rms(heading_error),
            "heading_error_max": np.max(np.abs(heading_error), axis=-1), "rudder_rms": rms(rudder),
            "rudder_total_variation": np.sum(np.abs(np.diff(rudder, axis=-1)), axis=-1),
            "saturation_fraction": np.trapezoid((np.abs(command) >= limit).astype(float), ts, axis=-1) / T,
            "cross_track": np.max(np.abs(cross), axis=-1)}


def sample_inputs(seed, n, ts, variation=None):
    # variation: the GaussMarkov's (tau, speed sigma, direction sigma), or None.
    return rj.sample_inputs(seed, 0, n, speed=rj.Rayleigh(0.5), direction=rj.Uniform(0, 360), U0=U0,
                            variation=None if variation is None else rj.GaussMarkov(*variation), ts=ts)


def initial_states(x):
    y0 = np.zeros((len(x["current_speed"]), 6))
    y0[:, 0] = U0
    y0[:, 1:3], y0[:, 5] = x["disturbance"][:, :2], x["disturbance"][:, 2]
    return y0


def scipy_closed_loop(y0, ts, current, thrust, *, kp=2.0, ki=0.2, kd=1.5, ta=0.1, tt=1.0, lookahead=6.0, sigma=0.4,
                      limit=LIMIT, rate=RATE, nodes=()):
    """The closed loop under integral LOS along the x axis, written again from
    docs/control.md on the reference model (Eq. 10 with the rudder, Eq. 16), `current(t)`
    the earth-frame current velocity, the rudder within +-`limit` (rad) and its rate
    within `rate` (rad/s); `nodes` the times where `current(t)` kinks (a current path's
    nodes), where the integration stops and starts again. **Returns:** the 9 states at
    `ts` (benchmarks/montecarlo_control.py uses it too)."""
    p = ref.totals("cfd")

    def f(t, s):
        u, v, r, x, y, psi, d, integ, z = s
        w = y + sigma * z
        psi_d = -math.atan(w / lookahead)
        e = math.atan2(math.sin(psi - psi_d), math.cos(psi - psi_d))
        c = kp * e + kd * r + integ
        c_sat = min(max(c, -limit), limit)
        cx, cy = current(t)
        return [*ref.fin_rates((u, v, r), p, thrust, d), u * math.cos(psi) - v * math.sin(psi) + cx,
                u * math.sin(psi) + v * math.cos(psi) + cy, r, min(max((c_sat - d) / ta, -rate), rate),
                ki * e + (c_sat - c) / tt, lookahead * y / (lookahead**2 + w**2)]

    # max_step: the saturation and rate limit's kinks. From node to node the current is
    # smooth: each piece is integrated on its own, from where the last one ended.
    ts = np.asarray(ts, dtype=float)
    edges = np.unique(np.concatenate([[0.0, ts[-1]], [t for t in nodes if 0.0 < t < ts[-1]]]))
    state, at = list(y0) + [0.0, 0.0, 0.0], {}
    for a, b in zip(edges[:-1], edges[1:]):
        t_eval = np.union1d(ts[(ts >= a) & (ts <= b)], [b])
        sol = solve_ivp(f, (a, b), state, t_eval=t_eval, method="DOP853", rtol=1e-11, atol=1e-12, max_step=0.5)
        assert sol.success
        at.update(zip(t_eval.tolist(), sol.y.T))
        state = sol.y[:, -1]
    return np.stack([at[t] for t in ts.tolist()])


def scipy_statistics(s, ts, sigma=0.4, lookahead=6.0, kp=2.0, kd=1.5):
    psi_d = -np.arctan((s[:, 4] + sigma * s[:, 8]) / lookahead)
    e = np.arctan2(np.sin(s[:, 5] - psi_d), np.cos(s[:, 5] - psi_d))
    c = np.clip(kp * e + kd * s[:, 2] + s[:, 7], -LIMIT, LIMIT)
    return numpy_statistics(ts, s[:, 4], e, s[:, 6], c, LIMIT)


# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scipy_runs(thrust, steady):
    """Samples 0 and 5 of `steady` (5 saturates its rudder) by the independent scipy closed loop."""
    x = sample_inputs(3, N, steady.ts)
    out = {}
    for i in (0, 5):
        cs, cd = x["current_speed"][i], x["current_direction"][i]
        out[i] = scipy_closed_loop(initial_states(x)[i], steady.ts, lambda t: (cs * math.cos(cd), cs * math.sin(cd)),
                                   thrust)
    return out


def test_closed_loop_statistics_are_numpys_on_saved_trajectories(steady, scipy_runs):
    # The run's reductions (closed_loop_series inside the compiled run, closed_loop_statistics
    # on the host) of saved closed-loop trajectories, against numpy's written again.
    ts = steady.ts
    saved = np.stack(list(scipy_runs.values()))
    series = {k: np.asarray(v) for k, v in closed_loop_series(jnp.asarray(saved), LOS, LIMIT).items()}
    got = closed_loop_statistics(ts, series)
    for j, s in enumerate(scipy_runs.values()):
        want = scipy_statistics(s, ts)
        for name in STATS[:-1]:
            np.testing.assert_allclose(got[name][j], want[name], rtol=1e-12, atol=1e-15, err_msg=name)
    # Every statistic is exercised: a sample saturates the rudder, none stays saturated.
    assert np.any(steady.saturation_fraction > 0) and np.all(steady.saturation_fraction < 0.5)
    assert got["saturation_fraction"][1] > 0
    assert np.all(np.abs(steady.profile_rudder) <= LIMIT * (1 + 1e-12))


def test_the_summary_reports_the_closed_loop_statistics_next_to_todays(steady):
    r, s = steady, steady.summary()
    for key in ("samples", "failed", "mean_final_position", "distance_from_start", "water_distance", "final_x",
                "line_deviation", "cross_track", "corridor_fraction"):
        assert key in s  # today's keys stay
    assert s["controller"]["type"] == "LineOfSight" and s["controller"]["ki"] == 0.4
    assert s["controller"]["autopilot"]["kp"] == 2.0
    d = np.degrees(r.rudder_rms)
    half = 1.96 * np.std(d, ddof=1) / math.sqrt(N)
    assert s["rudder_rms_deg"]["mean"] == pytest.approx(np.mean(d), rel=1e-12)
    assert s["rudder_rms_deg"]["ci95"] == pytest.approx([np.mean(d) - half, np.mean(d) + half], rel=1e-12)
    assert s["rudder_total_variation_deg"]["quantiles"]["0.5"] == pytest.approx(
        np.median(np.degrees(r.rudder_total_variation)), rel=1e-12)
    assert s["cross_track_max"]["max"] == pytest.approx(np.max(r.cross_track), rel=1e-15)
    assert s["cross_track_max"]["mean"] == s["cross_track"]["mean"]
    assert s["saturation_time_fraction"]["mean"] == pytest.approx(np.mean(r.saturation_fraction), rel=1e-12)
    assert s["corridor_fraction"]["mean"] == np.mean(r.cross_track <= 10.0)
    p = r.rudder_profile()
    np.testing.assert_allclose(p["max"], np.max(np.degrees(np.abs(r.profile_rudder)), axis=0), rtol=1e-15)
    df = r.to_dataframe()
    np.testing.assert_array_equal(df["rudder_rms"].to_numpy(), r.rudder_rms)
    assert df.attrs["units"]["rudder_rms"] == "rad"


def test_the_closed_loop_matches_an_independent_scipy_one_in_steady_currents(steady, scipy_runs):
    r = steady
    for i, s in scipy_runs.items():
        # rtol 1e-8 against DOP853 at 1e-11, across the kinks of saturation and rate limit
        # (the rudder of sample 5 within 3e-7 rad as it comes off the limit, at 1-2 s).
        np.testing.assert_allclose(r.tracks[i], s[:, 3:5], rtol=0, atol=1e-6)
        np.testing.assert_allclose(r.profile_rudder[i], s[::2, 6], rtol=0, atol=1e-6)
        want = scipy_statistics(s, r.ts)
        for name in STATS:
            np.testing.assert_allclose(getattr(r, name)[i], want[name], rtol=1e-6, atol=1e-7, err_msg=name)


def test_a_resumed_store_holds_bitwise_the_fresh_run(vehicle, thrust, tmp_path, monkeypatch):
    import zarr

    fresh = rj.run_montecarlo(vehicle, thrust, 2 * N, seed=7, store=tmp_path / "fresh", **KW)
    real = MonteCarloStore._write_arrays

    def flaky(self, a, b, results, tracks):
        if a == N:  # the second chunk fails part-way
            self.root["rudder_rms"][a:b] = results["rudder_rms"]
            raise OSError("disk full")
        real(self, a, b, results, tracks)

    monkeypatch.setattr(MonteCarloStore, "_write_arrays", flaky)
    with pytest.raises(rj.StoreError, match="writing chunk 1 failed"):
        rj.run_montecarlo(vehicle, thrust, 2 * N, seed=7, store=tmp_path / "run", **KW)
    monkeypatch.setattr(MonteCarloStore, "_write_arrays", real)
    again = rj.run_montecarlo(vehicle, thrust, 2 * N, seed=7, store=tmp_path / "run", **KW)
    assert again.resumed_chunks == 1
    loaded = rj.load_montecarlo(tmp_path / "run")
    assert loaded.controller == fresh.controller
    for r in (again, loaded):
        for name in STATS + ("final_x", "status", "profile_rudder", "profile_xy", "tracks"):
            np.testing.assert_array_equal(getattr(r, name), getattr(fresh, name), err_msg=name)  # bitwise
    # The resumed store is the uninterrupted one: every array, the checksums included.
    a, b = zarr.open_group(str(tmp_path / "fresh"), mode="r"), zarr.open_group(str(tmp_path / "run"), mode="r")
    assert sorted(a.array_keys()) == sorted(b.array_keys()) and "rudder_rms" in a
    for name in a.array_keys():
        np.testing.assert_array_equal(np.asarray(a[name][...]), np.asarray(b[name][...]), err_msg=name)
    # Other gains are another run: refused, never mixed into this store.
    with pytest.raises(rj.StoreError, match="another configuration.*controller"):
        rj.run_montecarlo(vehicle, thrust, 2 * N, seed=7, store=tmp_path / "run",
                          **dict(KW, controller=rj.LineOfSight(ki=0.3)))


def test_a_store_under_control_is_extended_to_bitwise_a_fresh_run(vehicle, thrust, tmp_path):
    # N samples, then 2N into the same store: the first N kept, the rest computed as a
    # fresh run of 2N computes them (the groups sorted by cross current within each chunk).
    small = rj.run_montecarlo(vehicle, thrust, N, seed=7, store=tmp_path / "run", **KW)
    grown = rj.run_montecarlo(vehicle, thrust, 2 * N, seed=7, store=tmp_path / "run", **KW)
    fresh = rj.run_montecarlo(vehicle, thrust, 2 * N, seed=7, **KW)
    assert grown.resumed_chunks == 1 and grown.config["extended_from"][0]["samples"] == N
    for name in STATS + ("final_x", "status", "profile_rudder", "profile_xy", "tracks"):
        np.testing.assert_array_equal(getattr(grown, name), getattr(fresh, name), err_msg=name)  # bitwise
        np.testing.assert_array_equal(getattr(grown, name)[:N], getattr(small, name), err_msg=name)
    with pytest.raises(rj.StoreError, match=r"another configuration \(differs in: controller.ki\)"):
        rj.run_montecarlo(vehicle, thrust, 3 * N, seed=7, store=tmp_path / "run",
                          **dict(KW, controller=rj.LineOfSight(ki=0.3)))


_TWO_DEVICES = r"""
import json, math, sys
import jax
jax.config.update("jax_num_cpu_devices", 2)
jax.config.update("jax_enable_x64", True)
import equinox as eqx, jax.numpy as jnp, numpy as np
import remus_jax as rj
v = rj.preset("cfd")
v = eqx.tree_at(lambda v: (v.rudder.max_deflection, v.rudder.rate_limit), v,
                (jnp.asarray(math.radians(5.0)), jnp.asarray(math.radians(20.0))))
kw = json.loads(sys.argv[1])
if "variation" in kw:
    kw["variation"] = rj.GaussMarkov(*kw["variation"])
kw.update(controller=rj.LineOfSight(ki=0.4), group=4, keep_tracks=4)
one = rj.run_montecarlo(v, float(rj.thrust_for_speed(v, 1.5)), 16, devices=jax.devices()[:1], **kw)
two = rj.run_montecarlo(v, float(rj.thrust_for_speed(v, 1.5)), 16, devices=jax.devices(), **kw)
same = [f for f in ("final_x", "cross_track", "cross_track_rms", "heading_error_rms", "heading_error_max", "rudder_rms",
                    "rudder_total_variation", "saturation_fraction", "profile_rudder", "tracks", "status")
        if np.array_equal(getattr(one, f), getattr(two, f))]
print(json.dumps({"same": same, "devices": len(jax.devices()), "ts": one.ts.tolist(), "status": one.status.tolist(),
                  "tracks": one.tracks.tolist(), **{k: getattr(one, k).tolist() for k in
                  ("cross_track_rms", "rudder_rms", "rudder_total_variation", "heading_error_max")}}))
"""


def test_a_gauss_markov_current_on_two_devices_is_followed_as_scipy_integrates_it():
    # A fresh process with two CPU devices (fixed when JAX starts): the sorted groups are
    # dealt out over the devices, two to each (docs/montecarlo.md: one group a device is
    # compiled differently), and every result is bitwise the one device's. The lanes step
    # onto the current path's nodes (the save times), where its interpolation kinks, and
    # follow it as scipy does.
    import subprocess
    import sys

    variation = (20.0, 0.2, 30.0)  # the GaussMarkov (its fields through JSON)
    kw = dict(KW, controller=None, seed=4, variation=variation)
    p = subprocess.run([sys.executable, "-c", _TWO_DEVICES, json.dumps({k: v for k, v in kw.items() if v is not None})],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    r = strict_json(p.stdout.strip().splitlines()[-1])
    assert r["devices"] == 2 and len(r["same"]) == 11, r["same"]
    assert r["status"] == [0] * N
    ts = np.asarray(r["ts"])
    x = sample_inputs(4, N, ts, variation)
    thrust = float(rj.thrust_for_speed(rj.preset("cfd"), U0))
    for i in (1, 3):
        def current(t, i=i):
            return np.interp(t, ts, x["path_cx"][i]), np.interp(t, ts, x["path_cy"][i])

        s = scipy_closed_loop(initial_states(x)[i], ts, current, thrust, nodes=ts)
        np.testing.assert_allclose(np.asarray(r["tracks"][i]), s[:, 3:5], rtol=0, atol=1e-6)
        want = scipy_statistics(s, ts)
        for name in ("cross_track_rms", "rudder_rms", "rudder_total_variation", "heading_error_max"):
            np.testing.assert_allclose(r[name][i], want[name], rtol=1e-6, atol=1e-7, err_msg=name)


def test_a_run_under_control_by_one_system_agrees_with_the_lanes(vehicle, thrust, steady):
    # Any method integrates the closed loop (AbstractBatchMethod.solve): each group as one
    # system with one step agrees with every sample's own step to the tolerance.
    r = rj.run_montecarlo(vehicle, thrust, N, seed=3, method=rj.OneSystem(rtol=1e-8, atol=1e-10), **KW)
    assert np.all(np.asarray(r.status) == 0)
    np.testing.assert_allclose(r.tracks, steady.tracks, rtol=0, atol=1e-5)
    for name in STATS:
        np.testing.assert_allclose(getattr(r, name), getattr(steady, name), rtol=1e-5, atol=1e-6, err_msg=name)


@pytest.mark.parametrize("kwargs, field", [
    (dict(controller="los"), "controller"),
    (dict(controller=rj.HeadingAutopilot(heading=0.3)), "controller.heading"),
    (dict(controller=rj.LineOfSight(course=0.5)), "controller"),
    (dict(controller=rj.HeadingAutopilot(kp=jnp.array([1.0, 2.0]))), "controller"),
    (dict(controller=LOS, tails=True), "tails"),
])
def test_bad_control_input_is_refused_by_name(kwargs, field):
    with pytest.raises(rj.ParameterError) as e:
        rj.run_montecarlo(rj.preset("cfd"), 7.0, 4, horizon=10.0, **kwargs)
    assert e.value.field == field


# ---------------------------------------------------------------------------------------
# The command line


def test_the_cli_defaults_keep_the_nominal_vehicle_on_its_track_in_the_default_currents(capsys, tmp_path):
    # The default currents (Rayleigh 0.5 m/s, every direction), disturbance and horizon
    # (300 s); `--autopilot los` with the documented defaults (integral LOS, sigma 0.4 m/s,
    # lookahead 6 m; PID kp 2, ki 0.2 /s, kd 1.5 s); two designs on the same samples. (The
    # run's compiled program is the tests' above: 16 samples, 301 save times.)
    rc, out, err = run_cli(capsys, "montecarlo", "--autopilot", "los", "--samples", "16", "--arm-scale", "2.2",
                           "--out", str(tmp_path), "--json")
    assert rc == 0, err
    d = strict_json(out)
    assert d["autopilot"] == "los" and set(d["designs"]) == {"nominal", "area x1, arm x2.2"}
    nominal = d["designs"]["nominal"]
    assert nominal["failed"] == 0 and nominal["corridor_fraction"]["mean"] == 1.0
    # How far from the edge: the worst of the 16 samples stays more than 4 m inside the
    # 10 m corridor (docs/montecarlo.md gives the margin over 10^5 samples).
    assert nominal["cross_track_max"]["max"] < d["corridor"] - 4.0
    assert nominal["controller"] == {"type": "LineOfSight", "lookahead": 6.0, "ki": 0.4, "x0": 0.0, "y0": 0.0,
                                     "course": 0.0, "autopilot": {"type": "HeadingAutopilot", "kp": 2.0, "ki": 0.2,
                                                                  "kd": 1.5, "kv": 0.0, "heading": 0.0,
                                                                  "actuator_time": 0.1, "tracking_time": 1.0}}
    for key in ("cross_track_rms", "cross_track_max", "rudder_rms_deg", "rudder_total_variation_deg",
                "saturation_time_fraction", "heading_error_rms_deg", "heading_error_max_deg",
                "final_x", "distance_from_start", "water_distance", "corridor_fraction"):
        assert key in nominal and key in d  # next to today's keys; the last design's at the top level too
    # The same samples: the same currents, so the same drift off the water.
    stable = d["designs"]["area x1, arm x2.2"]
    assert stable["rudder_rms_deg"]["mean"] < nominal["rudder_rms_deg"]["mean"]
    for name in ("tracks.png", "histograms.png", "deviation.png", "control.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 500
    assert strict_json((tmp_path / "summary.json").read_text()) == d
    again = rj.load_montecarlo(tmp_path / "nominal.zarr")
    assert again.controller == nominal["controller"] and again.profile_rudder.shape == (16, 151)


@pytest.mark.parametrize("argv, needle", [
    (["--autopilot", "pid"], "--autopilot: invalid choice"),
    (["--autopilot", "los", "--kp", "nan"], "--kp: must be finite"),
    (["--autopilot", "los", "--kp", "-1"], "--kp: must be >= 0"),
    (["--autopilot", "los", "--lookahead", "0"], "--lookahead: must be > 0"),
    (["--autopilot", "los", "--los-ki", "-0.1"], "--los-ki: must be >= 0"),
    (["--kd", "1.0"], "--kd: sets a gain of the autopilot: give --autopilot"),
    (["--autopilot", "heading", "--lookahead", "5"], "--lookahead: applies to --autopilot los only"),
])
def test_bad_control_options_exit_2_with_one_line_naming_the_flag(capsys, argv, needle):
    rc, out, err = run_cli(capsys, "montecarlo", "--samples", "4", *argv)
    assert rc == 2 and needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_the_control_figure_of_a_design_with_no_successful_sample_says_so(steady):
    """A design whose every sample failed (e.g. all on land in a gridded field) gets panels
    that say so, not a traceback (outside tester of issue 24, finding 1: `--out` lost the
    whole run's JSON); the other design's statistics are drawn as before."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from remus_jax import plotting
    from remus_jax.plotting.control import NO_SUCCESS

    failed = eqx.tree_at(lambda r: r.status, steady, np.full_like(np.asarray(steady.status), 20))
    fig = plotting.plot_closed_loop_profiles({"nominal": steady, "all on land": failed})
    try:
        axes = np.asarray(fig.axes[:4]).reshape(2, 2)
        message = NO_SUCCESS.format(n=N)
        for ax in axes[:, 1]:
            assert [t.get_text() for t in ax.texts] == [message]
            assert not ax.collections  # no band
        for ax in axes[:, 0]:
            assert not ax.texts and len(ax.collections) == 1  # the 5-95 % band
            assert len([ln for ln in ax.lines if ln.get_linestyle() == "-" and ln.get_linewidth() == 2]) == 1
    finally:
        plt.close(fig)


def test_tracks_are_coloured_by_direction_only_where_a_uniform_current_was_drawn(steady):
    """In a field alone (the uniform current fixed:0) the drawn directions belong to no
    current: the tracks are one colour with no colour bar (outside tester of issue 24,
    finding 6); with currents drawn, by direction with the colour bar, as before."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba

    from remus_jax import plotting
    from remus_jax.plotting._common import TRACK_COLOUR

    still = eqx.tree_at(lambda r: r.current_speed, steady, np.zeros_like(np.asarray(steady.current_speed)))
    assert np.any(np.asarray(steady.current_speed) != 0)
    for draw in (plotting.plot_closed_loop_tracks, plotting.plot_track_fans):
        fig = draw({"nominal": steady})
        try:
            assert len(fig.axes) == 2 and fig.axes[1].get_ylabel().startswith("current flows towards")
            colours = {to_rgba(ln.get_color()) for ln in fig.axes[0].lines[:N]}
            assert len(colours) > 1
        finally:
            plt.close(fig)
        fig = draw({"in a field": still})
        try:
            assert len(fig.axes) == 1  # no colour bar
            tracks = [ln for ln in fig.axes[0].lines if len(ln.get_xdata()) > 2]
            assert len(tracks) == N and {to_rgba(ln.get_color()) for ln in tracks} == {to_rgba(TRACK_COLOUR)}
        finally:
            plt.close(fig)
