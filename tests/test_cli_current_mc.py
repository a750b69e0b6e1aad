"""A Monte Carlo run in a gridded field, as a new user makes one (`remus-jax current-example`
then `remus-jax montecarlo --current-file`; docs/currents.md, "Monte Carlo and the closed
loop in a current"):

- the JSON's `current_field` identifies the file (its bytes' SHA-256), the edge rule,
  the time offset and the variation; each sample's draws are in the result, its
  `to_xarray()` (with units) and its store, whose checksums cover them;
- `water_x`, `water_y` remove the water's displacement along each sample's own track:
  against a numpy bilinear interpolation of the file's u, v at the saved track's
  positions, integrated by the trapezoid rule;
- `--edge refuse|clamp` on `montecarlo` and `portrait`: the errors name the flag;
- a `LogNormal` scale of a field is described without the speed's unit.

One compiled program serves both runs (the same shapes: 8 samples, 20 s).
"""

import hashlib

import numpy as np
import pytest
import xarray as xr

import remus_jax as rj
from helpers import assert_one_line_error, run_cli, strict_json
from remus_jax import currents

RUN = ("--samples", "8", "--group", "8", "--chunk", "8", "--horizon", "20")
# The library's and numpy's bilinear interpolation and trapezoid sums of the same numbers
# differ by rounding (~1e-16 m/s of 0.3 m/s, summed over 301 terms): 1e-9 m is margin.
WATER_TOL = 1e-9


@pytest.fixture(scope="module")
def vortex(tmp_path_factory):
    path = tmp_path_factory.mktemp("field") / "vortex.nc"
    from remus_jax.cli import main

    assert main(["current-example", "--kind", "vortex", "--out", str(path)]) == 0
    return path


def _numpy_water(path, tracks, ts):
    """The water's displacement (north, east) along each track: the file's u (east) and
    v (north) interpolated bilinearly in numpy at the saved positions, integrated by the
    trapezoid rule over the save times."""
    with xr.open_dataset(path) as ds:
        north, east, u, v = (ds[k].values for k in ("y", "x", "u", "v"))
    n, e = tracks[..., 0], tracks[..., 1]
    i = np.clip(np.searchsorted(north, n) - 1, 0, len(north) - 2)
    j = np.clip(np.searchsorted(east, e) - 1, 0, len(east) - 2)
    fy, fx = (n - north[i]) / (north[i + 1] - north[i]), (e - east[j]) / (east[j + 1] - east[j])

    def at(a):
        return (a[i, j] * (1 - fy) * (1 - fx) + a[i + 1, j] * fy * (1 - fx) + a[i, j + 1] * (1 - fy) * fx
                + a[i + 1, j + 1] * fy * fx)

    return np.trapezoid(at(v), ts, axis=1), np.trapezoid(at(u), ts, axis=1)


def test_cli_montecarlo_identifies_its_field_and_keeps_the_draws(capsys, tmp_path, vortex, cfd):
    out = tmp_path / "mc"
    rc, text, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(vortex), "--edge", "clamp",
                            "--out", str(out), "--json")
    assert rc == 0, err
    d = strict_json(text)
    f = d["current_field"]
    assert f["sha256"] == hashlib.sha256(vortex.read_bytes()).hexdigest()
    assert (f["path"], f["format"], f["variables"], f["kind"], f["edge"], f["time_offset"]) == (
        str(vortex), "netcdf", ["u", "v"], "vortex", "clamp", 0.0)
    assert f["field_variation"]["scale"] == "fixed:1.0" and f["dims"] == {"y": 101, "x": 101}
    assert d["current_file"] == str(vortex) and d["current_time_offset"] == 0.0  # the keys of before, kept
    r = rj.load_montecarlo(out / "nominal.zarr")
    np.testing.assert_array_equal(r.field_time_offset, np.zeros(8))
    np.testing.assert_array_equal(r.field_scale, np.ones(8))
    ds = r.to_xarray()
    for name, unit in (("field_time_offset", "s"), ("field_shift_north", "m"), ("field_shift_east", "m"),
                       ("field_scale", "1")):
        assert ds[name].attrs["units"] == unit and ds[name].dims == ("sample",)
    # the water's displacement along each track, as numpy computes it from the file
    wn, we = _numpy_water(vortex, r.tracks, r.ts)
    np.testing.assert_allclose(r.water_x, r.final_x - wn, rtol=0, atol=WATER_TOL)
    np.testing.assert_allclose(r.water_y, r.final_y - we, rtol=0, atol=WATER_TOL)
    # the draws are checked on read-back as every stored array is
    import zarr

    arr = zarr.open_group(str(out / "nominal.zarr"), mode="r+")["field_scale"]
    arr[0] = 2.0
    with pytest.raises(rj.StoreError, match="field_scale altered"):
        rj.load_montecarlo(out / "nominal.zarr")


def test_water_is_removed_along_the_track_in_a_moved_and_scaled_field(vortex, cfd, cfd_thrust, monkeypatch):
    """The vortex moved 400-500 m west of the start (its fastest ring) and scaled per
    sample: each sample's draws are kept, and its water displacement is the moved and
    scaled field's along its own track, not the start's velocity times the horizon.

    The run's compiled program holds no host callback (an `eqx.error_if` would be one):
    JAX never writes such a program to its persistent cache, so a warm command would
    compile it again."""
    from remus_jax._montecarlo import _runner

    programs, device_map = [], _runner.device_map

    def spy(fn, devices):
        jitted, mesh = device_map(fn, devices)

        def call(consts, batch):
            programs.append(jitted.lower(consts, batch).as_text())
            return jitted(consts, batch)

        return call, mesh

    monkeypatch.setattr(_runner, "device_map", spy)
    field = currents.open_current(vortex, edge="clamp")
    variation = {"shift_east": rj.Uniform(-500.0, -400.0), "scale": rj.LogNormal(1.0, 0.2)}
    r = rj.run_montecarlo(cfd, cfd_thrust, 8, speed=0.0, horizon=20.0, group=8, chunk=8, keep_tracks=8,
                          current_field=field, field_variation=variation)
    assert len(programs) == 1 and "custom_call" in programs[0] and "callback" not in programs[0]
    assert np.all(r.status == 0) and np.all(np.abs(r.field_shift_east + 450.0) <= 50.0)
    assert np.all(r.field_shift_north == 0.0) and len(set(r.field_scale)) == 8
    moved = r.tracks - np.stack([r.field_shift_north, r.field_shift_east], axis=-1)[:, None, :]
    wn, we = _numpy_water(vortex, moved, r.ts)
    wn, we = r.field_scale * wn, r.field_scale * we
    np.testing.assert_allclose(r.water_x, r.final_x - wn, rtol=0, atol=WATER_TOL)
    np.testing.assert_allclose(r.water_y, r.final_y - we, rtol=0, atol=WATER_TOL)
    # the water moved about 0.3 m/s x 20 s, and not as the start's velocity would have it
    assert np.all(np.hypot(wn, we) > 3.0)
    start = np.array([_numpy_water(vortex, m[:1].repeat(2, 0)[None], np.array([0.0, 20.0])) for m in moved])
    assert np.max(np.abs(start[:, :, 0] * r.field_scale[:, None] - np.stack([wn, we], axis=-1))) > 1e-3


def test_edge_flags_and_their_errors(capsys, tmp_path):
    tide = tmp_path / "tide.nc"
    assert run_cli(capsys, "current-example", "--kind", "tidal", "--out", str(tide))[0] == 0
    for command in (("montecarlo", *RUN), ("portrait", "--n", "8", "--t1", "20")):
        rc, _, err = run_cli(capsys, *command, "--current-file", str(tide), "--current-time-offset", "44990")
        assert_one_line_error(rc, err, "--current-time-offset")
        assert "--edge clamp" in err and 'edge="clamp"' not in err
        rc, _, err = run_cli(capsys, *command, "--edge", "clamp")
        assert_one_line_error(rc, err, "--edge")
    rc, _, err = run_cli(capsys, "montecarlo", "--dof", "6", "--autopilot", "heading", "--edge", "clamp")
    assert_one_line_error(rc, err, "--edge")  # a 3-DOF option
    with pytest.raises(rj.ParameterError, match='edge="clamp"'):  # the library names its argument
        currents.check_time_span(currents.open_current(tide), 44990.0, 45010.0)


def test_a_lognormal_scale_is_described_without_a_speeds_unit():
    from remus_jax._montecarlo._sampling import as_distribution

    d = as_distribution(rj.LogNormal(1.0, 0.1), "scale")
    assert d.to_text() == "lognormal:1.0,0.1"
    with pytest.raises(rj.ParameterError) as e:
        rj.LogNormal(0.0, 0.1)
    assert "no unit for a scale" in str(e.value)
    assert "m/s, > 0" not in rj.LogNormal.__doc__ and "without unit for a scale" in rj.LogNormal.__doc__


def test_a_run_whose_samples_all_failed_has_empty_profiles_not_an_error():
    """The outside tester's `montecarlo --out` crashed (np.quantile of no sample) where every
    sample left the grid or met land: the profiles are NaN (null in JSON), the figure draws
    nothing for them."""
    from types import SimpleNamespace

    from remus_jax import plotting
    from remus_jax._montecarlo._statistics import MonteCarloResult
    from remus_jax.cli import _common

    class Failed(SimpleNamespace):
        deviation_profile = MonteCarloResult.deviation_profile
        rudder_profile = MonteCarloResult.rudder_profile

    ts = np.linspace(0.0, 20.0, 5)
    failed = Failed(status=np.full(3, int(rj.Status.left_grid)), profile_xy=np.zeros((3, 5, 2)), profile_ts=ts,
                    profile_rudder=np.zeros((3, 5)), corridor=5.0)
    for p in (failed.deviation_profile(), failed.rudder_profile()):
        assert p["t"] == ts.tolist() and np.all(np.isnan(p["mean"]))
        assert all(np.all(np.isnan(v)) for v in p["quantiles"].values())
    assert strict_json(_common.json_text(failed.deviation_profile()))["mean"] == [None] * 5
    ok = Failed(**{**vars(failed), "status": np.array([0, 19, 19])})
    np.testing.assert_array_equal(ok.deviation_profile()["mean"], 0.0)  # the one that succeeded
    plotting.plot_deviation_profile({"a": failed, "b": ok}).clf()


def test_a_start_outside_the_grid_or_on_land_is_refused_before_compiling(capsys, tmp_path):
    """Every Monte Carlo sample starts at the origin (the portrait at --x0, --y0): a grid in
    projected metres that does not hold it, or a land cell there, is a one-line error
    naming the flag before anything compiles (the outside tester waited 20-30 s for every
    sample to fail)."""
    x = np.linspace(1000.0, 2000.0, 3)
    u = np.full((3, 3), 0.1)
    far = tmp_path / "far.nc"
    xr.Dataset({"u": (("y", "x"), u, {"units": "m/s"}), "v": (("y", "x"), u, {"units": "m/s"})},
               coords={"x": ("x", x, {"units": "m"}), "y": ("y", x, {"units": "m"})}).to_netcdf(far)
    rc, _, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(far))
    assert_one_line_error(rc, err, "--current-file")
    assert "outside the field's grid" in err and "north 1000 to 2000 m" in err
    rc, _, err = run_cli(capsys, "portrait", "--n", "8", "--t1", "20", "--current-file", str(far), "--x0", "10")
    assert_one_line_error(rc, err, "--x0, --y0")
    wet = np.full((3, 3), 0.1)
    wet[1, 1] = np.nan  # land at the origin
    land = tmp_path / "land.nc"
    x0 = np.linspace(-100.0, 100.0, 3)
    xr.Dataset({"u": (("y", "x"), wet, {"units": "m/s"}), "v": (("y", "x"), wet, {"units": "m/s"})},
               coords={"x": ("x", x0, {"units": "m"}), "y": ("y", x0, {"units": "m"})}).to_netcdf(land)
    rc, _, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(land), "--edge", "clamp")
    assert_one_line_error(rc, err, "--current-file")
    assert "on land" in err


def _moved_file(src, dst, north: float, east: float):
    """The file at `src` written again with its grid (and so its field's centre) moved by
    (north, east) m: the same values, at coordinates plus the move."""
    with xr.open_dataset(src) as ds:
        ds = ds.load()
    ds = ds.assign_coords(y=ds["y"].copy(data=ds["y"].values + north), x=ds["x"].copy(data=ds["x"].values + east))
    ds.to_netcdf(dst)
    return dst


def test_cli_shift_flags_equal_a_field_written_with_its_centre_moved(capsys, tmp_path, vortex):
    # --current-shift-north/-east fixed: every sample in the vortex moved 300 m north and
    # 200 m west, against the same run in the file written with its grid moved so.
    moved = _moved_file(vortex, tmp_path / "moved.nc", 300.0, -200.0)
    rc, text, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(vortex), "--current-shift-north",
                            "fixed:300", "--current-shift-east", "fixed:-200", "--json", "--out", str(tmp_path / "a"))
    assert rc == 0, err
    shifted = rj.load_montecarlo(tmp_path / "a" / "nominal.zarr")
    rc, text2, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(moved), "--json", "--out",
                             str(tmp_path / "b"))
    assert rc == 0, err
    written = rj.load_montecarlo(tmp_path / "b" / "nominal.zarr")
    np.testing.assert_array_equal(shifted.field_shift_north, np.full(8, 300.0))
    np.testing.assert_array_equal(shifted.field_shift_east, np.full(8, -200.0))
    np.testing.assert_array_equal(written.field_shift_north, np.zeros(8))
    assert np.all(shifted.status == 0) and np.all(written.status == 0)
    # The same field at the same points, up to the rounding of p - shift against the grid's
    # coordinates + shift (~1e-13 m): far inside the integrator's own tolerance, which
    # bounds the difference (the step sizes may differ by rounding too).
    rtol, atol = shifted.config["rtol"], shifted.config["atol"]
    for name in ("final_x", "final_y", "water_x", "water_y", "cross_track", "line_deviation"):
        a, b = getattr(shifted, name), getattr(written, name)
        np.testing.assert_allclose(a, b, rtol=rtol, atol=atol * max(1.0, float(np.max(np.abs(b)))), err_msg=name)
    # and the vortex moved indeed changes the run (the test would see a shift ignored)
    rc, text3, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(vortex), "--json")
    plain = strict_json(text3)["designs"]["nominal"]
    assert abs(plain["mean_final_position"][1] - strict_json(text)["designs"]["nominal"]["mean_final_position"][1]) > 0.1
    f = strict_json(text)["current_field"]
    assert f["field_variation"]["shift_north"] == "fixed:300.0" and f["field_variation"]["shift_east"] == "fixed:-200.0"
    assert f["field_variation"]["scale"] == "fixed:1.0" and f["kind"] == "vortex"
    assert f["sha256"] == hashlib.sha256(vortex.read_bytes()).hexdigest()


def test_cli_field_variation_flags_need_a_current_file_and_their_kinds(capsys, vortex):
    for flag, value in (("--current-shift-north", "uniform:-10,10"), ("--current-shift-east", "fixed:5"),
                        ("--current-scale", "lognormal:1,0.1")):
        rc, _, err = run_cli(capsys, "montecarlo", *RUN, flag, value)
        assert_one_line_error(rc, err, f"{flag}: needs --current-file")
        rc, _, err = run_cli(capsys, "montecarlo", "--dof", "6", "--autopilot", "heading", flag, value)
        assert_one_line_error(rc, err, flag)  # a 3-DOF option
    for flag, value, rule in (("--current-shift-north", "rayleigh:3", "unknown kind 'rayleigh'"),
                              ("--current-shift-east", "uniform:5,1", "needs A <= B (m)"),
                              ("--current-scale", "vonmises:0,1", "unknown kind 'vonmises'"),
                              ("--current-scale", "lognormal:0,1", "needs MEDIAN > 0"),
                              ("--current-scale", "fixed:x", "parameters must be numbers")):
        rc, _, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(vortex), flag, value)
        assert_one_line_error(rc, err, f"{flag}: {rule}")


def test_cli_field_variation_draws_round_trip_through_the_store(capsys, tmp_path, vortex):
    from remus_jax._montecarlo._sampling import sample_field

    out = tmp_path / "mc"
    flags = ("--current-shift-north", "uniform:-100,100", "--current-shift-east", "uniform:-50,0",
             "--current-scale", "lognormal:1,0.1", "--current-time-offset", "30", "--seed", "3")
    rc, text, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(vortex), *flags, "--edge", "clamp",
                            "--out", str(out), "--json")
    assert rc == 0, err
    want = {"time_offset": 30.0, "shift_north": rj.Uniform(-100.0, 100.0), "shift_east": rj.Uniform(-50.0, 0.0),
            "scale": rj.LogNormal(1.0, 0.1)}
    drawn = sample_field(3, 0, 8, want)  # the library's draws for (seed, sample index)
    r = rj.load_montecarlo(out / "nominal.zarr")
    texts = {"time_offset": "fixed:30.0", "shift_north": "uniform:-100.0,100.0", "shift_east": "uniform:-50.0,0.0",
             "scale": "lognormal:1.0,0.1"}
    assert r.config["field_variation"] == texts == strict_json(text)["current_field"]["field_variation"]
    ds = r.to_xarray()
    for name, expect in (("field_time_offset", drawn["field_time_offset"]), ("field_shift_north",
                         drawn["field_shift"][:, 0]), ("field_shift_east", drawn["field_shift"][:, 1]),
                         ("field_scale", drawn["field_scale"])):
        np.testing.assert_array_equal(getattr(r, name), expect, err_msg=name)
        np.testing.assert_array_equal(ds[name].values, expect, err_msg=name)
        assert ds[name].dims == ("sample",)
    assert len(set(r.field_shift_north)) == 8 and np.all((-100 <= r.field_shift_north) & (r.field_shift_north <= 100))
    assert np.all((-50 <= r.field_shift_east) & (r.field_shift_east <= 0)) and len(set(r.field_scale)) == 8
    # Another variation into the same folder: refused, naming the setting and both values.
    rc, _, err = run_cli(capsys, "montecarlo", *RUN, "--current-file", str(vortex), *flags[:4], *flags[6:], "--edge",
                         "clamp", "--current-scale", "fixed:1", "--out", str(out))
    assert_one_line_error(rc, err, "field_variation.scale: stored \"lognormal:1.0,0.1\", asked \"fixed:1.0\"")
    assert str(out / "nominal.zarr") in err


def _numpy_fates(final, equilibria, U0, tol):
    """The fates by the stated rule, in numpy: the equilibrium within `tol` (max norm, per
    unit U0) of the final relative state, else -1."""
    d = np.stack([np.max(np.abs(final - np.asarray(e)), axis=1) / U0 for e in equilibria], axis=1)
    return np.where(d.min(axis=1) < tol, d.argmin(axis=1), -1), d


def test_cli_portrait_in_a_vortex_classifies_by_the_stated_tolerance(capsys, tmp_path, vortex):
    # 448 m from the vortex's centre the turns' relative states lie off calm water's by
    # more than the library's 1e-4 (the outside tester's "none" for every state); the
    # field's default --tol 1e-2 classifies each, as numpy does from the written states.
    import csv

    common = ("portrait", "--current-file", str(vortex), "--n", "16", "--y0", "448", "--trajectories", "0")
    rc, text, err = run_cli(capsys, *common, "--out", str(tmp_path / "a"), "--json")
    assert rc == 0, err
    d = strict_json(text)
    rows = list(csv.DictReader(open(tmp_path / "a" / "states.csv")))
    final = np.array([[float(r[k]) for k in ("u_final", "v_final", "r_final")] for r in rows])
    fate = np.array([int(r["fate"]) for r in rows])
    eqs = [(e["u"], e["v"], e["r"]) for e in d["equilibria"]]
    labels = [e["label"] for e in d["equilibria"]]
    U0 = d["U0"]
    assert d["tol"] == 1e-2 and d["basin_fractions"]["none"] == 0.0 and d["failed"] == 0
    want, dist = _numpy_fates(final, eqs, U0, 1e-2)
    np.testing.assert_array_equal(fate, want)
    for i, label in enumerate(labels):
        mine = dist[fate == i, i]
        got = d["offset_from_equilibria"][label]  # (the same numbers; the division's rounding)
        assert got is None if not len(mine) else got == pytest.approx(float(mine.max()), rel=1e-12, abs=0)
    # the turns are off their calm-water states by more than 1e-4 here, not by rounding
    assert all(v is None or 1e-4 < v < 1e-2 for v in d["offset_from_equilibria"].values())
    assert np.all(_numpy_fates(final, eqs, U0, 1e-4)[0] != want)  # calm water's tol: "none"
    # --tol governs: at 3e-4 some states are classified and some are not, as numpy says
    rc, text, err = run_cli(capsys, *common, "--tol", "3e-4", "--json")
    assert rc == 0, err
    d3 = strict_json(text)
    want3, _ = _numpy_fates(final, eqs, U0, 3e-4)
    assert d3["tol"] == 3e-4 and 0 < np.sum(want3 == -1) < 16, want3
    assert d3["basin_fractions"]["none"] == np.mean(want3 == -1)
    for i, label in enumerate(labels):
        assert d3["basin_fractions"][label] == np.mean(want3 == i)


def test_cli_portrait_tol_is_checked(capsys, vortex):
    for value, rule in (("0", "must be > 0"), ("-1", "must be > 0"), ("nan", "must be finite"),
                        ("0.2", "below half the smallest distance between the equilibria, 0.1674")):
        rc, _, err = run_cli(capsys, "portrait", "--n", "8", "--t1", "20", "--tol", value)
        assert rc == 2 and "--tol" in err and rule in err and err.count("\n") == 1, err
