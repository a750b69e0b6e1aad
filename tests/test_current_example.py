"""`remus-jax current-example` and gridded fields in files (remus_jax/_flows_io.py;
docs/currents.md, "Example fields"): the command in-process, the round trip through
NetCDF and Zarr back to the analytic current (to rounding at the nodes, within the
multilinear interpolation bound between them), and each bad input of a file."""

import math
import subprocess
import sys
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

import remus_jax as rj
from helpers import assert_one_line_error, run_cli, strict_json
from remus_jax import _flows_io as fio
from remus_jax import currents as C
from remus_jax.cli import current_example

RNG = np.random.default_rng(24)
#: At a node the interpolation weighs that node alone (weight exactly 1): the value read
#: back is the value written, and the analytic current evaluated again in another batch
#: shape differs from it by rounding only.
NODE_RTOL, NODE_ATOL = 1e-13, 1e-16
#: Between nodes: the interpolation error bound (below), sampled over each cell, with a
#: margin for the sampling of the second derivatives' maximum.
BOUND_MARGIN = 1.5
#: `path_report` compiled (one program per kind of current and shape).
REPORT = jax.jit(fio.path_report)


def multilinear_bound(hessians, h):
    """The error bound of multilinear interpolation on a cell of sides h_i: sum_i h_i^2 / 8
    max |d^2 f / dx_i^2| (the tensor product of 1-D linear interpolations, each of norm 1),
    per component, from `hessians` (m, k, d, d) sampled over the cell."""
    diag = np.abs(np.diagonal(np.asarray(hessians), axis1=-2, axis2=-1)).max(axis=0)  # (k, d)
    return diag @ (np.asarray(h) ** 2 / 8.0)


def test_the_command_knows_the_library_kinds_and_its_help_imports_no_jax():
    assert current_example.KINDS == fio.EXAMPLE_KINDS
    root = Path(__file__).resolve().parents[1]
    code = ("import sys, types\n"
            f"pkg = types.ModuleType('remus_jax'); pkg.__path__ = [{str(root / 'remus_jax')!r}]\n"
            "sys.modules['remus_jax'] = pkg\n"
            "from remus_jax.cli import main\n"
            "try:\n    main(['current-example', '--help'])\nexcept SystemExit as e:\n    assert e.code == 0\n"
            "print('HEAVY', sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'numpy', 'xarray')))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "HEAVY []" in p.stdout and "--kind KIND" in p.stdout


def test_the_lamb_oseen_peak_is_the_profile_maximum():
    rho = np.linspace(0.5, 2.0, 200001)
    f = -np.expm1(-rho**2) / rho
    assert fio.LAMB_OSEEN_PEAK == pytest.approx(f.max(), rel=1e-10)
    assert fio.LAMB_OSEEN_PEAK_RADIUS == pytest.approx(rho[f.argmax()], abs=2e-5)
    v = fio.example_current("vortex", speed=0.3, core=400.0)
    r = np.linspace(1.0, 2000.0, 20001)
    speed = np.hypot(*np.asarray(fio.evaluate(v, 0.0, np.stack([np.zeros_like(r), r], -1))).T)
    assert speed.max() == pytest.approx(0.3, rel=1e-8)


def test_vortex_round_trip_through_netcdf(capsys, tmp_path):
    f = tmp_path / "vortex.nc"
    rc, out, err = run_cli(capsys, "current-example", "--kind", "vortex", "--nodes", "41", "--extent", "2000",
                           "--out", str(f), "--json")
    assert rc == 0, err
    d = strict_json(out)
    assert d["file"] == str(f) and d["format"] == "netcdf" and d["bytes"] == f.stat().st_size
    assert d["dims"] == {"y": 41, "x": 41} and d["variables"] == ["u", "v"] and d["coordinates"] == "x/y"
    assert d["current"]["core"] == 400.0 and d["current"]["speed"] == 0.3 and d["origin"] is None
    with xr.open_dataset(f) as ds:
        assert ds["u"].attrs["standard_name"] == "eastward_sea_water_velocity" and ds["u"].attrs["units"] == "m s-1"
        assert ds["x"].attrs["units"] == "m" and ds.attrs["Conventions"].startswith("CF")
        g = C.GriddedCurrent.from_dataset(ds)
    analytic = fio.example_current("vortex")
    ns, es = np.asarray(g.north), np.asarray(g.east)
    np.testing.assert_array_equal(ns, np.linspace(-1000, 1000, 41))
    nodes = np.stack(np.meshgrid(ns, es, indexing="ij"), -1).reshape(-1, 2)
    np.testing.assert_allclose(fio.evaluate(g, 0.0, nodes), fio.evaluate(analytic, 0.0, nodes),
                               rtol=NODE_RTOL, atol=NODE_ATOL)
    # Between the nodes: within the bilinear bound of each point's cell, from the analytic
    # field's second derivatives (AD) sampled on 7 x 7 points of the cell.
    q = RNG.uniform(-1000, 1000, size=(40, 2))
    i = np.clip(np.searchsorted(ns, q[:, 0]) - 1, 0, 39)
    j = np.clip(np.searchsorted(es, q[:, 1]) - 1, 0, 39)
    s = np.linspace(0, 1, 7)
    cell = np.stack(np.meshgrid(s, s, indexing="ij"), -1).reshape(-1, 2)  # (49, 2)
    samples = np.stack([ns[i], es[j]], -1)[:, None] + cell[None] * np.array([ns[1] - ns[0], es[1] - es[0]])
    hessian = jax.jit(jax.vmap(jax.hessian(lambda x: analytic.earth_velocity(0.0, x))))
    hess = hessian(jnp.asarray(samples.reshape(-1, 2)))
    hess = np.asarray(hess).reshape(40, 49, 2, 2, 2)
    bound = np.stack([multilinear_bound(hh, [ns[1] - ns[0], es[1] - es[0]]) for hh in hess])  # (40, 2)
    error = np.abs(np.asarray(fio.evaluate(g, 0.0, q)) - np.asarray(fio.evaluate(analytic, 0.0, q)))
    assert np.all(error <= BOUND_MARGIN * bound + 1e-15), (error / bound).max()
    assert error.max() > 1e-2 * bound.max()  # the interpolation is not accidentally exact here


def test_a_netcdf4_file_reads_as_the_netcdf3_one(capsys, tmp_path):
    """Ocean models publish NetCDF4 (HDF5): the example vortex written again as NetCDF4 (the
    h5netcdf engine, a dependency) opens as the same field, node for node."""
    f3, f4 = tmp_path / "vortex3.nc", tmp_path / "vortex4.nc"
    assert run_cli(capsys, "current-example", "--kind", "vortex", "--nodes", "11", "--out", str(f3))[0] == 0
    with xr.open_dataset(f3) as ds:
        ds.load().to_netcdf(f4, engine="h5netcdf")
    assert f4.read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"  # an HDF5 file, not NetCDF3
    g3, g4 = fio.open_current(f3), fio.open_current(f4)
    for a, b in zip(jax.tree.leaves(g3), jax.tree.leaves(g4)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_tide_round_trip_with_its_time_axis(capsys, tmp_path):
    f = tmp_path / "tide.nc"
    rc, out, err = run_cli(capsys, "current-example", "--kind", "tidal", "--nodes", "3", "--duration", "2",
                           "--time-step", "25", "--direction", "30", "--out", str(f))
    assert rc == 0, err
    assert out.startswith(f"wrote {f} (NetCDF3, ") and "an M2 tide" in out and "6 times" in out
    with xr.open_dataset(f) as ds:
        assert np.issubdtype(ds["time"].dtype, np.datetime64)  # CF "seconds since": decoded
        g = C.GriddedCurrent.from_dataset(ds)
    np.testing.assert_allclose(g.time, np.linspace(0, 7200, 6), rtol=0, atol=1e-9)  # 24 min apart: <= 25 min
    analytic = fio.example_current("tidal", direction=math.radians(30))
    p = np.array([[500.0, -300.0]])
    for t in np.asarray(g.time):
        np.testing.assert_allclose(fio.evaluate(g, t, p), fio.evaluate(analytic, t, p), rtol=NODE_RTOL,
                                   atol=NODE_ATOL)
    # Between time nodes: linear interpolation's bound dt^2 / 8 max |c_tt| over the interval.
    ts = RNG.uniform(0, 7200, 30)
    k = np.clip(np.searchsorted(np.asarray(g.time), ts) - 1, 0, 4)
    dt = float(g.time[1] - g.time[0])
    ctt = jax.jit(jax.vmap(jax.jacfwd(lambda t: analytic.time_derivative(t, jnp.zeros(2)))))
    grid_t = np.asarray(g.time)[k][:, None] + np.linspace(0, dt, 9)[None]
    curv = np.abs(np.asarray(ctt(jnp.asarray(grid_t.reshape(-1))))).reshape(30, 9, 2).max(axis=1)
    ts = jnp.asarray(ts)
    error = np.abs(np.asarray(fio.evaluate(g, ts, p[0])) - np.asarray(fio.evaluate(analytic, ts, p[0])))
    assert np.all(error <= BOUND_MARGIN * dt**2 / 8 * curv + 1e-15)
    assert error.max() > 1e-2 * (dt**2 / 8 * curv).max()


def test_shear_is_held_exactly_and_lonlat_zarr_reads_back(capsys, tmp_path):
    # A linear field is reproduced exactly by multilinear interpolation, nodes or not.
    ds = fio.example_dataset("shear", nodes=5, extent=1000.0, direction=0.4)
    g = C.GriddedCurrent.from_dataset(ds)
    q = RNG.uniform(-500, 500, size=(20, 2))
    exact = fio.example_current("shear", direction=0.4)
    np.testing.assert_allclose(fio.evaluate(g, 0.0, q), fio.evaluate(exact, 0.0, q), rtol=1e-12, atol=1e-15)
    # lon/lat in a Zarr store, read back about its centre (the default origin)
    f = tmp_path / "vortex.zarr"
    rc, out, err = run_cli(capsys, "current-example", "--kind", "vortex", "--nodes", "9", "--extent", "2000",
                           "--lonlat", "--out", str(f), "--json")
    assert rc == 0, err
    d = strict_json(out)
    assert d["format"] == "zarr" and d["coordinates"] == "lon/lat" and d["dims"] == {"lat": 9, "lon": 9}
    assert tuple(d["origin"]) == current_example.DEFAULT_ORIGIN
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # consolidated: a plain open_zarr reads it without a warning
        z = xr.open_zarr(f)
    with z:
        assert z["lon"].attrs["units"] == "degrees_east" and z["lat"].attrs["units"] == "degrees_north"
        g = C.GriddedCurrent.from_dataset(z)
    np.testing.assert_array_equal(fio.open_current(f).values, g.values)
    np.testing.assert_allclose(g.origin, current_example.DEFAULT_ORIGIN, rtol=1e-14)
    np.testing.assert_allclose(g.north, np.linspace(-1000, 1000, 9), rtol=0, atol=1e-6)
    np.testing.assert_allclose(g.east, np.linspace(-1000, 1000, 9), rtol=0, atol=1e-6)
    nodes = np.stack(np.meshgrid(np.asarray(g.north), np.asarray(g.east), indexing="ij"), -1).reshape(-1, 2)
    np.testing.assert_allclose(fio.evaluate(g, 0.0, nodes), fio.evaluate(fio.example_current("vortex"), 0.0, nodes),
                               rtol=1e-9, atol=1e-12)  # the origin read back differs from the written one by rounding
    # --force replaces a Zarr store, never another folder
    rc, _, err = run_cli(capsys, "current-example", "--kind", "vortex", "--nodes", "3", "--out", str(f))
    assert_one_line_error(rc, err, "--force")
    assert run_cli(capsys, "current-example", "--kind", "vortex", "--nodes", "3", "--out", str(f), "--force")[0] == 0
    with xr.open_zarr(f) as z:
        assert z.sizes["x"] == 3
    other = tmp_path / "notes.zarr"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    rc, _, err = run_cli(capsys, "current-example", "--kind", "vortex", "--out", str(other), "--force")
    assert_one_line_error(rc, err, "is not a Zarr store")
    assert (other / "keep.txt").read_text() == "mine"


@pytest.mark.parametrize("argv, needle", [
    (["--kind", "vortex", "--out", "f.txt"], "--out: must end in .nc"),
    (["--kind", "swirl", "--out", "f.nc"], "--kind: must be one of tidal, vortex, shear"),
    (["--kind", "vortex", "--nodes", "1", "--out", "f.nc"], "--nodes: must be >= 2"),
    (["--kind", "vortex", "--duration", "3", "--out", "f.nc"], "--duration: is for --kind tidal only"),
    (["--kind", "tidal", "--core", "100", "--out", "f.nc"], "--core: is for --kind vortex only"),
    (["--kind", "vortex", "--origin", "40,10", "--out", "f.nc"], "--origin: needs --lonlat"),
    (["--kind", "vortex", "--lonlat", "--origin", "95,10", "--out", "f.nc"], "--origin: must be (lat0, lon0)"),
    (["--kind", "vortex", "--out", "no_such_folder/f.nc"], "does not exist"),
])
def test_the_command_refuses_bad_options_in_one_line(capsys, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "current-example", *argv)
    assert_one_line_error(rc, err, needle)
    assert not (tmp_path / "f.nc").exists()


@pytest.fixture(scope="module")
def small():
    """A small vortex field in memory: 9 x 9 nodes over 2 km."""
    return fio.example_dataset("vortex", nodes=9, extent=2000.0)


def test_bad_files_name_the_file_the_variable_or_the_coordinate(small, tmp_path):
    with pytest.raises(rj.ParameterError, match="no such file") as err:
        fio.open_current(tmp_path / "missing.nc")
    assert err.value.field == "current_file"
    (tmp_path / "text.nc").write_text("not a NetCDF file")
    with pytest.raises(rj.ParameterError, match="cannot be read as NetCDF") as err:
        fio.open_current(tmp_path / "text.nc")
    assert err.value.field == "current_file"

    def written(ds, name):
        path = tmp_path / name
        ds.to_netcdf(path, engine="scipy")
        return path

    with pytest.raises(rj.ParameterError, match="u \\(eastward\\) and v") as err:
        fio.open_current(written(small.drop_vars("v"), "no_v.nc"))
    assert err.value.field == "dataset" and err.value.value == ["u"]
    ds = small.copy()
    ds["u"] = ds["u"].assign_attrs(units="furlongs/fortnight")
    with pytest.raises(rj.ParameterError, match="unknown velocity units") as err:
        fio.open_current(written(ds, "furlongs.nc"))
    assert err.value.field == "u"
    # cm/s is converted (x 0.01): the same field
    ds = small.copy()
    ds["u"], ds["v"] = (100 * ds[n] for n in ("u", "v"))
    for n in ("u", "v"):
        ds[n].attrs["units"] = "cm s-1"
    cms, ref = fio.open_current(written(ds, "cms.nc")), fio.open_current(written(small, "ref.nc"))
    np.testing.assert_allclose(cms.values, ref.values, rtol=1e-15)
    x = small["x"].values.copy()
    x[[3, 4]] = x[[4, 3]]
    with pytest.raises(rj.ParameterError, match="strictly monotonic") as err:
        fio.open_current(written(small.assign_coords(x=("x", x, small["x"].attrs)), "swapped.nc"))
    assert err.value.field == "x"


def test_times_outside_the_file_are_refused_at_the_edge(tmp_path):
    ds = fio.example_dataset("tidal", nodes=2, duration=3600.0, time_step=900.0)
    path = tmp_path / "tide.nc"
    ds.to_netcdf(path, engine="scipy")
    g = fio.open_current(path)
    fio.check_time_span(g, 0.0, 3600.0)  # the whole axis: taken
    fio.check_time_span(g + C.Vortex(centre=(0.0, 0.0), circulation=1.0, core=1.0), 100.0, 200.0)
    with pytest.raises(rj.ParameterError, match="outside the field's time axis \\[0, 3600\\] s after") as err:
        fio.check_time_span(g, 600.0, 4000.0, field="current_time_offset")
    assert err.value.field == "current_time_offset" and err.value.value == (600.0, 4000.0)
    # the advice moves the run into [0, 3600] s (outside tester of issue 24, finding 4: it
    # said "start later" for a run past the last time)
    assert "start at 200 s or earlier" in str(err.value)
    for (a, b), advice in (((-100.0, 100.0), "start at 0 s or later"), ((0.0, 5000.0), "run at most 3600 s"),
                           ((-10.0, 3600.0), "run at most 3600 s")):
        with pytest.raises(rj.ParameterError, match=advice):
            fio.check_time_span(g, a, b)
    with pytest.raises(rj.ParameterError, match="a span") as err:
        fio.check_time_span(g, 10.0, 5.0)
    fio.check_time_span(fio.open_current(path, edge="clamp"), -100.0, 1e5)  # clamp: the end times' velocity
    fio.check_time_span(fio.example_current("vortex"), -1e9, 1e9)  # an analytic current: any time
    # inside a jitted batch the rule is the NaN velocity (refuse) and the report's flag
    v = np.asarray(fio.evaluate(g, jnp.array([1800.0, 4000.0]), jnp.zeros(2)))
    assert np.all(np.isfinite(v[0])) and np.all(np.isnan(v[1]))
    r = REPORT(g, jnp.array([0.0, 1800.0, 4000.0]), jnp.zeros((3, 2)))
    assert r.outside.tolist() == [False, False, True] and int(r.first_outside) == 2


def test_land_cells_and_leaving_the_grid_are_reported_per_path(small, tmp_path):
    ds = small.copy(deep=True)
    # land: the nodes north >= 500 m, east >= 500 m (the grid's north-east corner)
    ds["u"][{"y": slice(6, None), "x": slice(6, None)}] = np.nan
    ds["v"][{"y": slice(6, None), "x": slice(6, None)}] = np.nan
    path = tmp_path / "land.nc"
    ds.to_netcdf(path, engine="scipy")
    g = fio.open_current(path)
    assert int(np.sum(np.asarray(g.dry))) == 9
    ts = jnp.linspace(0.0, 100.0, 5)
    line = np.linspace(0.0, 1.0, 5)[:, None]
    paths = np.stack([
        line * [[900.0, 0.0]],  # north along the centre line: wet throughout
        line * [[900.0, 900.0]],  # to the north-east: into the land cells (from index 2: 450 m, in a dry cell)
        np.array([[0.0, 0.0]]) + line * [[0.0, -1400.0]],  # west: out of the grid (from 1050 m, index 3)
        np.concatenate([line[:2] * [[-400.0, 0.0]], np.full((3, 2), np.nan)]),  # a path that stopped
    ])
    report = REPORT(g, ts, jnp.asarray(paths))
    assert report.met_land.tolist() == [False, True, False, False]
    assert report.left_grid.tolist() == [False, False, True, False]
    assert report.first_dry.tolist() == [5, 2, 5, 5] and report.first_outside.tolist() == [5, 5, 3, 5]
    assert report.dry.shape == report.outside.shape == (4, 5)
    d = report[1].to_dict()
    assert d == {"left_grid": False, "met_land": True, "first_outside": 5, "first_dry": 2}
    vel = np.asarray(fio.evaluate(g, 0.0, jnp.asarray(paths[1])))
    assert np.all(np.isfinite(vel[:2])) and np.all(np.isnan(vel[2:]))  # the velocity there is NaN
    # an analytic current has no grid: nothing to report; a sum reports its grid's
    assert not bool(jnp.any(REPORT(fio.example_current("vortex"), ts, jnp.asarray(paths)).left_grid))
    summed = REPORT(g + fio.example_current("tidal"), ts, jnp.asarray(paths))
    assert summed.met_land.tolist() == report.met_land.tolist()
    with pytest.raises(rj.ParameterError) as err:
        fio.path_report(g, ts, jnp.zeros(2))
    assert err.value.field == "positions"
