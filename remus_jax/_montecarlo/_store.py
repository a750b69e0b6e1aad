"""Chunked, resumable storage of Monte Carlo results in a Zarr store.

**Why Zarr** (rather than NetCDF through xarray): a Zarr array is a folder with one file
per chunk, so a chunk of samples is written on its own, as soon as it is finished, with
no file-wide header to rewrite and no library lock; a run killed part-way leaves every
finished chunk intact on disk. NetCDF/HDF5 keeps one file whose metadata a crash can
corrupt, and appends need the whole file open for writing. Zarr is also what xarray
opens directly (`xarray.open_zarr`) for users who want labelled arrays.

Layout of a store (a Zarr group):

- attributes `format` ("remus_jax.montecarlo-store/1"), `config` (the run's full
  configuration: vehicle, thrust, distributions, seed, horizon, tolerances, chunking),
  `package_version`;
- one array per per-sample result (`final_x`, `final_y`, `heading_change`,
  `line_deviation`, `cross_track`, `status`, `current_speed`, `current_direction`,
  `disturbance` (n, 3), `profile_xy` (n, P, 2)), chunked like the run;
- `tracks` (K, n_times, 2), the kept tracks;
- `done` (one flag per chunk), set only after every array of that chunk is written.

A chunk whose flag is not set (never written, or written part-way) is computed again
on resume. A folder that holds anything else, or a store of another configuration, is
refused, never overwritten.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._errors import StoreError

__all__ = ["MonteCarloStore", "STORE_FORMAT"]

STORE_FORMAT = "remus_jax.montecarlo-store/1"


def _layout(n, n_profile, n_times, keep):
    return {
        "final_x": ((n,), "float64"), "final_y": ((n,), "float64"), "heading_change": ((n,), "float64"),
        "line_deviation": ((n,), "float64"), "cross_track": ((n,), "float64"), "status": ((n,), "int32"),
        "current_speed": ((n,), "float64"), "current_direction": ((n,), "float64"),
        "disturbance": ((n, 3), "float64"), "profile_xy": ((n, n_profile, 2), "float64"),
    }


def _differences(a: dict, b: dict, prefix="") -> list[str]:
    keys = sorted(set(a) | set(b))
    out = []
    for k in keys:
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
            out += _differences(a[k], b[k], f"{prefix}{k}.")
        elif a.get(k) != b.get(k):
            out.append(f"{prefix}{k}")
    return out


class MonteCarloStore:
    """A Zarr store of one Monte Carlo run; see the module docstring."""

    def __init__(self, root, path: Path, n_chunks: int):
        self.root = root
        self.path = path
        self.n_chunks = n_chunks
        self._done = np.asarray(root["done"][:], dtype=bool)

    @classmethod
    def open(cls, path, config: dict, *, n: int, chunk: int, n_chunks: int, n_profile: int, n_times: int,
             keep: int) -> "MonteCarloStore":
        """Open the store at `path` for a run of `config`: resume it when it holds the same
        configuration, create it when `path` is missing or empty, refuse anything else."""
        import zarr

        from .. import __version__

        path = Path(path)
        config = json.loads(json.dumps(config))
        if path.exists() and not path.is_dir():
            raise StoreError(path, "is a file, not a folder for a Monte Carlo store")
        if path.exists() and any(path.iterdir()):
            try:
                root = zarr.open_group(str(path), mode="r+")
                fmt = root.attrs.get("format")
            except Exception:
                fmt = None
            if fmt != STORE_FORMAT:
                raise StoreError(path, "holds files that are not a remus_jax Monte Carlo store; "
                                       "refusing to overwrite them (choose another folder)")
            stored = root.attrs.get("config")
            if stored != config:
                diff = ", ".join(_differences(stored or {}, config)) or "format"
                raise StoreError(path, f"holds a Monte Carlo run of another configuration (differs in: {diff}); "
                                       "refusing to overwrite it (choose another folder or remove it)")
        else:
            try:
                path.mkdir(parents=True, exist_ok=True)
                root = zarr.open_group(str(path), mode="w-")
                root.attrs.update({"format": STORE_FORMAT, "config": config, "package_version": __version__})
            except OSError as e:
                raise StoreError(path, f"cannot write here ({e.strerror or e})") from None
        try:
            for name, (shape, dtype) in _layout(n, n_profile, n_times, keep).items():
                if name not in root:
                    root.create_array(name, shape=shape, chunks=(chunk,) + shape[1:], dtype=dtype,
                                      fill_value=-1 if dtype == "int32" else np.nan)
            if "tracks" not in root:
                root.create_array("tracks", shape=(keep, n_times, 2), chunks=(max(keep, 1), n_times, 2),
                                  dtype="float64", fill_value=np.nan)
            if "done" not in root:
                root.create_array("done", shape=(n_chunks,), chunks=(1,), dtype="bool", fill_value=False)
        except OSError as e:
            raise StoreError(path, f"cannot write here ({e.strerror or e})") from None
        return cls(root, path, n_chunks)

    def is_done(self, j: int) -> bool:
        """Whether chunk `j` was written completely."""
        return bool(self._done[j])

    def _write_arrays(self, a: int, b: int, results: dict, tracks) -> None:
        for name, value in results.items():
            self.root[name][a:b] = value
        if tracks is not None:
            self.root["tracks"][...] = tracks

    def write(self, j: int, a: int, b: int, results: dict, tracks=None) -> None:
        """Write chunk `j` (samples a..b-1), then mark it done. A failure leaves it not done."""
        try:
            self._write_arrays(a, b, results, tracks)
            self.root["done"][j] = True
        except Exception as e:  # any failure of the store: the chunk stays not done
            raise StoreError(self.path, f"writing chunk {j} failed ({type(e).__name__}: {e}); the finished "
                                        "chunks are kept and a rerun of the same command redoes this one") from e
        self._done[j] = True

    def read(self):
        """Every per-sample array (numpy) and the kept tracks."""
        out = {name: np.asarray(self.root[name][...]) for name in _layout(0, 0, 0, 0)}
        tracks = np.asarray(self.root["tracks"][...])
        return out, tracks
