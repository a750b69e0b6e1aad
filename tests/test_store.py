"""The Monte Carlo store: read back with xarray, pandas and `load_montecarlo`; a damaged
chunk (deleted, corrupted, altered) is detected by its checksums, recomputed and
reported, giving bitwise the numbers of a fresh run; an old store is refused."""

import json
import shutil

import numpy as np
import pytest

import remus_jax as rj
from remus_jax._montecarlo._statistics import FIELD_INFO, FIELDS

T = 3.91 * 1.5**2
# The settings of tests/test_montecarlo.py's store tests (one compilation for all): 8
# samples in 2 chunks of 4.
KW = dict(horizon=30.0, n_times=31, seed=5, group=4, chunk=4, keep_tracks=2)
N = 8


@pytest.fixture(scope="module")
def fresh(cfd):
    return rj.run_montecarlo(cfd, T, N, **KW)


@pytest.fixture()
def stored(cfd, tmp_path):
    path = tmp_path / "run.zarr"
    return path, rj.run_montecarlo(cfd, T, N, store=path, **KW)


def assert_same_run(a, b):
    for name in FIELDS + ("tracks",):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)  # bitwise


def test_a_stored_run_equals_a_fresh_one_and_loads_back(fresh, stored):
    path, r = stored
    assert_same_run(r, fresh)
    loaded = rj.load_montecarlo(path)
    assert_same_run(loaded, fresh)
    assert loaded.config == r.config and loaded.resumed_chunks == 2 and loaded.recomputed_chunks == ()
    np.testing.assert_array_equal(loaded.ts, r.ts)
    np.testing.assert_array_equal(loaded.profile_ts, r.profile_ts)
    assert loaded.summary() == r.summary()


def test_xarray_opens_the_store_with_dimensions_units_and_the_configuration(fresh, stored):
    import xarray as xr
    path, r = stored
    ds = xr.open_zarr(path)
    for name, (dims, units, long_name) in FIELD_INFO.items():
        assert ds[name].dims == dims and ds[name].attrs["units"] == units and ds[name].attrs["long_name"] == long_name
        np.testing.assert_array_equal(ds[name].values, getattr(fresh, name))
    assert ds["current_direction"].attrs["units"] == "rad" and ds["heading_change"].attrs["units"] == "rad"
    np.testing.assert_array_equal(ds["tracks"].values, fresh.tracks)
    np.testing.assert_array_equal(ds["time"].values, fresh.ts)
    assert ds["time"].attrs["units"] == "s"
    # (The stored configuration is Python's JSON: an infinite rudder rate is written Infinity.)
    assert ds.attrs["format"] == rj.tables.STORE_FORMAT and json.loads(ds.attrs["config"]) == r.config
    config = json.loads(ds.attrs["config"])
    assert config["seed"] == 5 and config["vehicle"]["hull"]["Yvv"] == float(rj.preset("cfd").hull.Yvv)


def test_the_store_opened_by_xarray_writes_to_netcdf_and_reads_back_the_same(fresh, stored, tmp_path):
    import xarray as xr
    path, r = stored
    nc = tmp_path / "run.nc"
    xr.open_zarr(path).to_netcdf(nc)  # every attribute a string or a number (netCDF has no nested ones)
    with xr.open_dataset(nc) as ds:
        assert json.loads(ds.attrs["config"]) == r.config
        for name in FIELDS:
            np.testing.assert_array_equal(ds[name].values, getattr(fresh, name), err_msg=name)
    for engine in ("h5netcdf", "scipy"):  # netCDF-4 and -3: attributes only strings and numbers
        out = tmp_path / f"result_{engine}.nc"
        fresh.to_xarray().to_netcdf(out, engine=engine)
        with xr.open_dataset(out, engine=engine) as ds:
            np.testing.assert_array_equal(ds["final_x"].values, fresh.final_x)
            assert all(isinstance(v, (str, int, float, np.integer, np.floating)) for v in ds.attrs.values())


def test_an_altered_configuration_attribute_is_refused(cfd, stored):
    import zarr
    path, r = stored
    root = zarr.open_group(str(path), mode="r+")
    root.attrs["config"] = root.attrs["config"].replace('"horizon":30.0', '"horizon":60.0')
    for call in (lambda: rj.load_montecarlo(path), lambda: rj.run_montecarlo(cfd, T, N, store=path, **KW)):
        with pytest.raises(rj.StoreError, match="config attribute does not match config_sha256"):
            call()


def test_a_store_of_format_2_is_still_read_but_not_resumed(cfd, fresh, stored):
    import zarr
    path, r = stored
    root = zarr.open_group(str(path), mode="r+")  # format /2: the same arrays, the configuration nested
    root.attrs.update({"format": "remus_jax.montecarlo-store/2", "config": r.config})
    del root.attrs["config_sha256"]
    loaded = rj.load_montecarlo(path)
    assert_same_run(loaded, fresh)
    assert loaded.config == r.config
    with pytest.raises(rj.StoreError, match=r"older format \(remus_jax.montecarlo-store/2.*refusing to resume.*"
                                            r"load_montecarlo still reads it"):
        rj.run_montecarlo(cfd, T, N, store=path, **KW)


def test_to_xarray_and_to_dataframe_label_every_sample(fresh):
    import xarray as xr
    import pandas as pd
    ds = fresh.to_xarray()
    assert isinstance(ds, xr.Dataset)
    assert dict(ds.sizes) == {"sample": N, "time": 31, "profile_time": 31, "tracked_sample": 2,
                              "disturbance_component": 3, "position_component": 2}
    assert list(ds["disturbance_component"].values) == ["v_r", "r", "psi"]
    np.testing.assert_array_equal(ds["final_y"].values, fresh.final_y)
    np.testing.assert_array_equal(ds["profile_xy"].sel(position_component="y").values, fresh.profile_xy[:, :, 1])
    np.testing.assert_array_equal(ds["disturbance"].sel(disturbance_component="psi").values, fresh.disturbance[:, 2])
    np.testing.assert_allclose(ds["distance_from_start"].values, np.hypot(fresh.final_x, fresh.final_y), rtol=0)
    assert ds["water_x"].attrs["units"] == "m" and ds["time"].attrs["units"] == "s"
    assert ds.attrs["seed"] == 5 and ds.attrs["vehicle.hull.Yvv"] == fresh.config["vehicle"]["hull"]["Yvv"]
    assert ds.attrs["corridor"] == 10.0 and ds.attrs["horizon"] == 30.0
    df = fresh.to_dataframe()
    assert isinstance(df, pd.DataFrame) and len(df) == N and df.index.name == "sample"
    np.testing.assert_array_equal(df["final_x"].to_numpy(), fresh.final_x)
    np.testing.assert_array_equal(df["status"].to_numpy(), fresh.status)
    np.testing.assert_array_equal(df["disturbance_v_r"].to_numpy(), fresh.disturbance[:, 0])
    np.testing.assert_array_equal(df["in_corridor"].to_numpy(), fresh.cross_track <= 10.0)
    np.testing.assert_allclose(df["water_distance"].to_numpy(), np.hypot(fresh.water_x, fresh.water_y), rtol=0)
    assert df.attrs["units"]["current_direction"] == "rad" and df.attrs["config"]["seed"] == 5


def _chunk_file(path, name, j):
    f = path / name / "c" / str(j)  # Zarr v3's default chunk keys: c/j for (n,), c/j/0/0 for (n, P, 2)
    while f.is_dir():
        f = f / "0"
    return f


def _delete(path, name, j):
    _chunk_file(path, name, j).unlink()


def _corrupt(path, name, j):
    _chunk_file(path, name, j).write_bytes(np.random.default_rng(j).bytes(100))


def _alter(path, name, j):
    import zarr

    arr = zarr.open_group(str(path), mode="r+")[name]
    arr[4 * j] = arr[4 * j] + 1.0  # a valid chunk with one value changed


@pytest.mark.parametrize(
    "damage, name, chunk, problem",
    [(_delete, "final_x", 1, "final_x missing"), (_corrupt, "final_y", 0, "final_y unreadable"),
     (_alter, "water_x", 1, "water_x altered"), (_delete, "profile_xy", 0, "profile_xy missing")],
)
def test_a_damaged_chunk_is_refused_by_load_and_recomputed_by_a_rerun(cfd, fresh, stored, damage, name, chunk,
                                                                     problem):
    path, _ = stored
    damage(path, name, chunk)
    with pytest.raises(rj.StoreError, match=rf"chunk {chunk} \({problem}.*cannot recompute.*rerun the same command"):
        rj.load_montecarlo(path)
    with pytest.warns(UserWarning, match=rf"damaged, computed again: chunk {chunk} \({problem}"):
        again = rj.run_montecarlo(cfd, T, N, store=path, **KW)
    assert again.recomputed_chunks == (chunk,) and again.resumed_chunks == 1
    assert_same_run(again, fresh)
    s = again.summary()
    assert s == fresh.summary() and s["failed"] == 0 and np.all(np.isfinite(s["mean_final_position"]))
    healed = rj.load_montecarlo(path)  # the store is whole again
    assert_same_run(healed, fresh)


def test_a_removed_array_is_recreated_and_every_chunk_recomputed(cfd, fresh, stored):
    path, _ = stored
    shutil.rmtree(path / "water_y")
    with pytest.raises(rj.StoreError, match="water_y missing"):
        rj.load_montecarlo(path)
    with pytest.warns(UserWarning, match="2 finished chunk"):
        again = rj.run_montecarlo(cfd, T, N, store=path, **KW)
    assert again.recomputed_chunks == (0, 1) and again.resumed_chunks == 0
    assert_same_run(again, fresh)


def test_an_unfinished_chunk_is_named_by_load(stored):
    import zarr

    path, _ = stored
    zarr.open_group(str(path), mode="r+")["done"][1] = False
    with pytest.raises(rj.StoreError, match=r"1 of 2 chunk\(s\).*chunk 1 \(not finished\)"):
        rj.load_montecarlo(path)


def test_a_store_of_the_old_format_is_refused_not_misread(cfd, stored):
    import zarr

    path, _ = stored
    zarr.open_group(str(path), mode="r+").attrs["format"] = "remus_jax.montecarlo-store/1"
    for call in (lambda: rj.run_montecarlo(cfd, T, N, store=path, **KW), lambda: rj.load_montecarlo(path)):
        with pytest.raises(rj.StoreError, match=r"older format \(remus_jax.montecarlo-store/1.*refusing"):
            call()


def test_load_refuses_what_is_not_a_store(tmp_path):
    with pytest.raises(rj.StoreError, match="no Monte Carlo store here"):
        rj.load_montecarlo(tmp_path / "nothing")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("mine")
    with pytest.raises(rj.StoreError, match="not a remus_jax Monte Carlo store"):
        rj.load_montecarlo(tmp_path / "notes")


def test_unreadable_done_flags_leave_the_checksums_to_decide(cfd, fresh, stored):
    # The flags of every chunk share a file: corrupted, it loses no chunk whose data match
    # their checksums (before, every chunk was recomputed as damaged).
    import warnings

    path, _ = stored
    _chunk_file(path, "done", 0).write_bytes(b"not a zarr chunk")
    assert_same_run(rj.load_montecarlo(path), fresh)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing damaged, nothing recomputed
        again = rj.run_montecarlo(cfd, T, N, store=path, **KW)
    assert again.resumed_chunks == 2 and again.recomputed_chunks == ()
    assert_same_run(again, fresh)
    import zarr

    assert zarr.open_group(str(path), mode="r")["done"][...].tolist() == [True, True]  # written again


def test_xarray_and_pandas_are_installed_with_the_package():
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    names = {d.split(">")[0].split("=")[0].split("[")[0].strip() for d in project["dependencies"]}
    assert {"xarray", "pandas"} <= names
    assert {"xarray", "pandas"} <= {d.split(">")[0] for d in project["optional-dependencies"]["labelled"]}  # kept


@pytest.mark.parametrize("module, method", [("xarray", "to_xarray"), ("pandas", "to_dataframe")])
def test_a_missing_xarray_or_pandas_says_what_to_install(fresh, monkeypatch, module, method):
    import sys

    monkeypatch.setitem(sys.modules, module, None)  # `import xarray` now fails as if it were not installed
    with pytest.raises(ImportError, match=rf'{method}\(\) needs {module}.*pip install "remus_jax\[labelled\]" '
                                          rf"\(or pip install {module}\)"):
        getattr(fresh, method)()


def test_import_remus_jax_imports_neither_xarray_nor_pandas():
    import subprocess
    import sys

    code = "import sys, remus_jax; print(sorted(m for m in ('xarray', 'pandas') if m in sys.modules))"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stderr


def test_memory_and_disk_are_checked_before_a_store_is_read_or_filled(cfd, stored, monkeypatch, tmp_path):
    import collections

    from remus_jax import _misc
    from remus_jax._montecarlo import _runner

    path, _ = stored
    monkeypatch.setattr(_misc, "available_memory", lambda: 1000)  # bytes: not one chunk's results
    with pytest.raises(rj.StoreError, match=r"holds 8 samples, whose results need about 4.7 KiB of memory, more "
                                            r"than the 1000 bytes available here"):
        rj.load_montecarlo(path)
    monkeypatch.undo()
    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(_runner.shutil, "disk_usage", lambda p: usage(10**6, 10**6 - 100, 100))
    with pytest.warns(UserWarning, match=r"may need up to 4.7 KiB of disk \(uncompressed\), more than the 100 bytes"):
        rj.run_montecarlo(cfd, T, N, store=tmp_path / "other.zarr", **KW)


def test_a_refused_store_names_its_path_and_each_differing_setting_old_and_new(cfd, stored):
    path, _ = stored
    with pytest.raises(rj.StoreError) as e:
        rj.run_montecarlo(cfd, T, N, store=path, speed=rj.Uniform(0.1, 0.3), **dict(KW, seed=6))
    text = str(e.value)
    assert e.value.path == str(path) and text.startswith(f"{path}: ")
    assert "(differs in: current_speed_dist, seed)" in text, text
    # Each setting with its stored value and the one asked for (the configuration's own texts).
    assert "seed: stored 5, asked 6" in text, text
    assert "current_speed_dist: stored \"rayleigh:0.5\", asked \"uniform:0.1,0.3\"" in text, text
    with pytest.raises(rj.StoreError, match=r"group: stored 4, asked 8; chunk: stored 4, asked 8\]"):
        rj.run_montecarlo(cfd, T, N, store=path, **dict(KW, group=8, chunk=8))
