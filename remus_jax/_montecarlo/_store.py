"""Chunked, resumable, verified storage of Monte Carlo results in a Zarr store.

**Why Zarr** (rather than NetCDF through xarray): a Zarr array is a folder with one file
per chunk, so a chunk of samples is written on its own, as soon as it is finished, with
no file-wide header to rewrite and no library lock; a run killed part-way leaves every
finished chunk intact on disk. NetCDF/HDF5 keeps one file whose metadata a crash can
corrupt, and appends need the whole file open for writing. `xarray.open_zarr` opens the
store directly (every array names its dimensions and has `units` and `long_name`).

Layout of a store (a Zarr v3 group, metadata consolidated):

- attributes `format` (`STORE_FORMAT`), `title`, `package_version`, `config` (the run's
  full configuration: vehicle, thrust, distributions, seed, horizon, tolerances, chunking,
  as JSON text: every attribute is a string or a number, so that
  `xarray.open_zarr(store).to_netcdf(path)` works; `json.loads(ds.attrs["config"])`
  gives it back) and `config_sha256` (the SHA-256 of that text, checked on every open);
- one array per per-sample result (`remus_jax._montecarlo._statistics.FIELD_INFO`:
  `final_x`, `final_y`, `water_x`, `water_y`, `heading_change`, `line_deviation`,
  `cross_track`, `status`, `current_speed`, `current_direction`, `disturbance` (n, 3),
  `profile_xy` (n, P, 2)), chunked like the run, dimension `sample`; a run under control
  adds the closed-loop arrays (`CONTROL_FIELD_INFO`), named by its configuration's
  `controller`;
- `tracks` (K, n_times, 2), the kept tracks (part of chunk 0); the coordinates `time`
  and `profile_time` (s);
- `checksum` (chunks, arrays, 32): per finished chunk, the SHA-256 of its slice of each
  array (`checksum.attrs["arrays"]`, the names separated by spaces, gives the order), its
  bytes as int8 (netCDF-3 has no unsigned type, nor lists of strings as attributes);
- `done` (one flag per chunk), set only after every array of the chunk and its
  checksums are written; stored in blocks of `DONE_BLOCK` flags (one file for up to
  65,536 chunks, written atomically by zarr's local store), so that opening a store reads
  one or two files whatever its size (stores written before kept one file per flag: they
  are read in one call). Should the flags be unreadable, each chunk's checksums decide:
  a chunk whose data match them is finished, one without checksums is not.

**Extending a store.** A run of the same configuration with more samples extends the
store (`MonteCarloStore.open`): the arrays grow, the configuration's `samples` (and, for
a store smaller than one group or chunk, `group` and `chunk`, its arrays then rewritten
in the new chunking) is updated, and `extended_from` lists the sample counts (with their
`group` and `chunk`) the store held before, so that every sample is always computed in the
groups it was first computed in. The stored samples are kept bitwise; a chunk the old
run left partly filled keeps its samples and gets the new ones after them.

A chunk whose flag is not set (never written, or written part-way) is computed again on
resume. A chunk flagged done whose data are missing, unreadable or do not match its
checksums is *damaged*: a run recomputes it (and says so: a warning and
`MonteCarloResult.recomputed_chunks`); `load_montecarlo` refuses the store, naming the
chunks. A folder that holds anything else, a store of an older format or of another
configuration is refused, never overwritten. A store of format /2 (the same arrays, its
configuration a nested attribute that netCDF cannot hold) is still read by
`load_montecarlo`; a run refuses to resume into it.
"""


import hashlib
import json
import os
import warnings
from pathlib import Path

import numpy as np

from .._errors import ParameterError, StoreError
from .._version import __version__
from ._statistics import COORD_INFO, FIELD_INFO, FIELDS, TRACKS_INFO, MonteCarloResult, result_from_arrays, save_grid
from ._statistics import CONTROL_FIELD_INFO, FIELD_DRAW_INFO, fields_of

__all__ = ["MonteCarloStore", "STORE_FORMAT", "load_montecarlo", "run_layout", "sample_bytes", "stored_config",
           "segments", "format_bytes"]

#: The format of a Monte Carlo store; a store of another format is refused, not misread.
#: (/1 had no checksums, no water-relative positions and no dimension names; /2 held its
#: configuration as a nested attribute, which netCDF cannot hold.)
STORE_FORMAT = "remus_jax.montecarlo-store/3"
_FORMAT_FAMILY = "remus_jax.montecarlo-store/"
#: Formats `load_montecarlo` still reads (a run writes `STORE_FORMAT` only).
_READABLE = (STORE_FORMAT, "remus_jax.montecarlo-store/2")
#: The arrays each chunk's checksums cover, in order (`tracks` belongs to chunk 0).
CHECKED = FIELDS + ("tracks",)
_DTYPES = {"status": "int32"}
#: The `done` flags of this many chunks share one file (a store of 10^9 samples in chunks
#: of 8,192 has 122,071 chunks: two files).
DONE_BLOCK = 65536
#: The configuration's entries an extended store changes: the sample count, the layout
#: that follows from it (`run_layout`) and the record of the counts before.
_GROWN = ("samples", "group", "chunk", "extended_from")


def run_layout(group: int, chunk: int, n: int) -> tuple[int, int]:
    """The group and chunk sizes a run of `n` samples uses for the `group` and `chunk` it is
    given: groups no larger than the run, chunks no larger than its whole groups."""
    G = min(int(group), int(n))
    return G, min(int(chunk), -(-int(n) // G) * G)


def segments(config: dict) -> list[tuple[int, int, int]]:
    """`(start, stop, group)` of each range of samples computed by one run of this
    store's history: an extended store's earlier samples keep the groups they were
    computed in (`extended_from`), the rest are in the configuration's `group`."""
    history = config.get("extended_from") or []
    starts = [0] + [int(h["samples"]) for h in history]
    stops = starts[1:] + [int(config["samples"])]
    groups = [int(h["group"]) for h in history] + [int(config["group"])]
    return [(a, b, g) for a, b, g in zip(starts, stops, groups) if a < b]


def sample_bytes(config: dict) -> int:
    """The bytes of one sample's results in a run of `config` (every per-sample array:
    what a `MonteCarloResult` holds, and about what its store holds uncompressed)."""
    out = 0
    for name, (shape, _, dtype, *_) in _layout(_geometry(config)).items():
        if name != "tracks":
            out += int(np.prod(shape[1:], dtype=np.int64)) * np.dtype(dtype).itemsize
    return out


def format_bytes(n: float) -> str:
    """A byte count for a message, in binary units as the package's other memory checks
    (`remus_jax._validate.check_memory`): '555.1 GiB', '3.1 MiB'."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:,.1f} {unit}"
    return f"{int(n)} bytes"


def _checked(config: dict) -> tuple:
    """The arrays the checksums of a store of `config` cover (a run under control has more)."""
    return fields_of(config) + ("tracks",)


def _geometry(config: dict) -> dict:
    """Shapes of a store of this configuration."""
    n, chunk = int(config["samples"]), int(config["chunk"])
    ts, profile_idx = save_grid(config["horizon"], config["n_times"], config["n_profile"])
    return {"n": n, "chunk": chunk, "n_chunks": -(-n // chunk), "ts": ts, "profile_ts": ts[profile_idx],
            "keep": int(config["keep_tracks"]), "checked": _checked(config)}


def _layout(g: dict) -> dict:
    """name: (shape, chunks, dtype, dims, units, long_name) of every checked array."""
    n, chunk, P, nt = g["n"], g["chunk"], len(g["profile_ts"]), len(g["ts"])
    sizes = {"sample": n, "disturbance_component": 3, "position_component": 2, "profile_time": P, "time": nt,
             "tracked_sample": g["keep"]}
    out = {}
    for name, (dims, units, long_name) in {**FIELD_INFO, **CONTROL_FIELD_INFO, **FIELD_DRAW_INFO, "tracks": TRACKS_INFO}.items():
        if name not in g["checked"]:
            continue
        shape = tuple(sizes[d] for d in dims)
        chunks = (max(g["keep"], 1),) + shape[1:] if name == "tracks" else (chunk,) + shape[1:]
        out[name] = (shape, chunks, _DTYPES.get(name, "float64"), dims, units, long_name)
    return out


def _digest(a) -> bytes:
    """SHA-256 of an array's shape and bytes (C order, little-endian)."""
    a = np.ascontiguousarray(a)
    a = a.astype(a.dtype.newbyteorder("<"), copy=False)
    h = hashlib.sha256(repr(a.shape).encode())
    h.update(a.tobytes())
    return h.digest()


def _config_text(config: dict) -> str:
    """The configuration as canonical JSON text (sorted keys: its digest does not depend on
    the order it was built in; floats are written exactly; an unlimited rudder rate or
    stall angle as Python's `Infinity`)."""
    return json.dumps(config, sort_keys=True, separators=(",", ":"))


def _config_attrs(config: dict) -> dict:
    text = _config_text(config)
    return {"config": text, "config_sha256": hashlib.sha256(text.encode()).hexdigest()}


def _read_config(root, path: Path, fmt: str) -> dict:
    """The configuration stored in `root`'s attributes, verified; `StoreError` if it is
    missing, altered or not a configuration of a run."""
    attrs = root.attrs
    if fmt == STORE_FORMAT:
        text, digest = attrs.get("config"), attrs.get("config_sha256")
        if not isinstance(text, str) or not isinstance(digest, str):
            raise StoreError(path, "a damaged Monte Carlo store: its attributes config and config_sha256 (text) are "
                                   "missing; the run's configuration cannot be read back")
        if hashlib.sha256(text.encode()).hexdigest() != digest:
            raise StoreError(path, "a damaged Monte Carlo store: its config attribute does not match config_sha256 "
                                   "(altered); refusing to read results against a configuration that is not theirs")
        try:
            config = json.loads(text)
        except ValueError:
            config = None
    else:  # format /2: the configuration as a nested attribute
        config = attrs.get("config")
    missing = [k for k in _CONFIG_KEYS if not isinstance(config, dict) or k not in config]
    if missing:
        raise StoreError(path, f"a damaged Monte Carlo store: its configuration lacks {', '.join(missing)}")
    return config


#: The configuration's entries a store's layout and `result_from_arrays` need.
_CONFIG_KEYS = ("samples", "chunk", "horizon", "n_times", "n_profile", "keep_tracks", "corridor")


def _differences(a: dict, b: dict, prefix="") -> list[tuple[str, object, object]]:
    """The settings in which configuration `a` (stored) and `b` (asked for) differ, as
    (dotted name, stored value, asked value), nested dicts compared entry by entry; a
    setting one of them lacks is shown as `_ABSENT`."""
    keys = sorted(set(a) | set(b))
    out = []
    for k in keys:
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
            out += _differences(a[k], b[k], f"{prefix}{k}.")
        elif a.get(k) != b.get(k):  # (a setting absent equals one of None, as before)
            out.append((f"{prefix}{k}", a.get(k, _ABSENT), b.get(k, _ABSENT)))
    return out


#: A setting that one of two configurations lacks (`_differences`).
_ABSENT = object()
#: The longest text of one value in a refusal (a longer one is cut, ending in "...").
_VALUE_TEXT = 80


def _value_text(value) -> str:
    """A configuration value as the refusal shows it: JSON-like text, cut at `_VALUE_TEXT`."""
    if value is _ABSENT:
        return "(absent)"
    try:
        text = json.dumps(value, sort_keys=True, default=str)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= _VALUE_TEXT else text[:_VALUE_TEXT - 3] + "..."


def describe_damage(damage: dict) -> str:
    """`{chunk: [problem, ...]}` as one line."""
    return "; ".join(f"chunk {j} ({', '.join(p)})" for j, p in sorted(damage.items()))


def _consolidate(path: Path) -> None:
    import zarr

    with warnings.catch_warnings():  # consolidated metadata is a zarr v3 extension; xarray reads it
        warnings.simplefilter("ignore")
        zarr.consolidate_metadata(str(path))


def _open_existing(path: Path, mode: str):
    """The group at `path` and its format if it is a store this version reads (`mode="r"`)
    or resumes (`"r+"`, this format only); `StoreError` otherwise."""
    import zarr

    try:
        root = zarr.open_group(str(path), mode=mode, use_consolidated=False)
        fmt = root.attrs.get("format")
    except Exception:
        fmt = None
    if isinstance(fmt, str) and fmt.startswith(_FORMAT_FAMILY) and fmt in _READABLE and mode != "r" \
            and fmt != STORE_FORMAT:
        raise StoreError(path, f"is a Monte Carlo store of an older format ({fmt}; runs write {STORE_FORMAT}, "
                               "whose attributes netCDF can hold); refusing to resume into it: load_montecarlo "
                               "still reads it; rerun into another folder (or remove this one)")
    if isinstance(fmt, str) and fmt.startswith(_FORMAT_FAMILY) and fmt not in _READABLE:
        raise StoreError(path, f"is a Monte Carlo store of an older format ({fmt}; this version reads "
                               f"{', '.join(_READABLE)}, with checksums and water-relative positions); "
                               "refusing to misread it: rerun into another folder (or remove this one)")
    if fmt not in _READABLE:
        raise StoreError(path, "holds files that are not a remus_jax Monte Carlo store; "
                               "refusing to overwrite them (choose another folder)")
    return root, fmt


def _reconcile(path: Path, stored: dict, config: dict, requested) -> tuple[dict, bool]:
    """The configuration a run of `config` continues in a store holding `stored`: the
    same run (resumed: the stored configuration, its history included) or the same run
    with more samples (extended: `config` with the history). Anything else is refused,
    naming what differs. `requested` (group, chunk) are the sizes the run was given, of
    which `config`'s are the ones its sample count allows (`run_layout`)."""
    n_s, n = int(stored["samples"]), int(config["samples"])
    diff = _differences({k: v for k, v in stored.items() if k not in _GROWN},
                        {k: v for k, v in config.items() if k not in _GROWN})
    # The layout the request would have given the stored run: a store extended earlier
    # holds the layout of its latest count, which the same request gives too.
    group, chunk = requested if requested is not None else (config["group"], config["chunk"])
    G, C = run_layout(group, chunk, n_s)
    diff += [(k, stored.get(k, _ABSENT), want) for k, want in (("group", G), ("chunk", C))
             if int(stored.get(k, -1)) != want]
    if diff:
        values = "; ".join(f"{k}: stored {_value_text(old)}, asked {_value_text(new)}" for k, old, new in diff)
        raise StoreError(path, f"holds a Monte Carlo run of another configuration (differs in: "
                               f"{', '.join(k for k, _, _ in diff)}) [{values}]; refusing to overwrite it (choose "
                               "another folder or remove it)")
    if n < n_s:
        raise StoreError(path, f"holds a Monte Carlo run of {n_s} samples, more than the {n} asked for: a run extends "
                               f"a store, never shrinks it; ask for {n_s} samples or more (the same configuration), "
                               "read it with load_montecarlo, or choose another folder")
    if n == n_s:
        return stored, False
    history = list(stored.get("extended_from") or [])
    history.append({"samples": n_s, "group": int(stored["group"]), "chunk": int(stored["chunk"])})
    return {**config, "extended_from": history}, True


def _read_flags(root, n_chunks: int) -> np.ndarray | None:
    """Every chunk's `done` flag in one read (None when unreadable); a flag beyond the
    array (a store whose growth was interrupted) is not set."""
    try:
        flags = np.asarray(root["done"][...], dtype=bool).reshape(-1)
    except Exception:  # a codec error or a missing array: the checksums decide (`_read_chunk`)
        return None
    out = np.zeros(n_chunks, dtype=bool)
    out[:min(n_chunks, len(flags))] = flags[:n_chunks]
    return out


def _create_done(root, n_chunks: int, flags=None) -> None:
    root.create_array("done", shape=(n_chunks,), chunks=(min(DONE_BLOCK, max(n_chunks, 1)),), dtype="bool",
                      fill_value=False, dimension_names=("chunk",), overwrite=True,
                      attributes={"long_name": "chunk finished (written and checksummed)"})
    if flags is not None and np.any(flags):
        root["done"][...] = flags


def _create_checksum(root, n_chunks: int, checked: tuple) -> None:
    root.create_array("checksum", shape=(n_chunks, len(checked), 32), chunks=(1, len(checked), 32), dtype="int8",
                      fill_value=0, dimension_names=("chunk", "checked_array", "sha256_byte"), overwrite=True,
                      attributes={"arrays": " ".join(checked), "long_name": "SHA-256 of each array's slice of a "
                                  "chunk (its shape's repr, then its bytes, C order, little-endian)"})


def _create_sample_array(root, name: str, spec) -> None:
    shape, chunks, dtype, dims, units, long_name = spec
    root.create_array(name, shape=shape, chunks=chunks, dtype=dtype, dimension_names=dims,
                      fill_value=-1 if dtype == "int32" else np.nan, overwrite=True,
                      attributes={"units": units, "long_name": long_name})


def stored_config(path) -> dict | None:
    """The configuration of the store at `path` (verified against its checksum), or None
    when there is none readable there. For callers choosing settings to match a store
    (the CLI's kept tracks); `MonteCarloStore.open` decides whether a run may use it."""
    try:
        path = Path(path)
        if not path.is_dir():
            return None
        root, fmt = _open_existing(path, "r")
        return _read_config(root, path, fmt)
    except (StoreError, OSError):
        return None


class MonteCarloStore:
    """A Zarr store of one Monte Carlo run; see the module docstring.

    `kept` maps a chunk that an extension left partly filled to `(stop, data)`: its
    stored samples up to `stop`, verified, which the run keeps and completes."""

    def __init__(self, root, path: Path, config: dict, *, fresh: bool = False):
        self.root = root
        self.path = path
        self.config = config
        self.geometry = _geometry(config)
        self.layout = _layout(self.geometry)
        self.n_chunks = self.geometry["n_chunks"]
        self.kept = {}
        # A new store has no flags to read; an existing one is read in one call (one
        # file per DONE_BLOCK chunks). Unreadable flags: every chunk's checksums decide.
        flags = np.zeros(self.n_chunks, dtype=bool) if fresh else _read_flags(root, self.n_chunks)
        self._flags_unreadable = flags is None
        self._done = np.ones(self.n_chunks, dtype=bool) if flags is None else flags

    @classmethod
    def open(cls, path, config: dict, requested=None) -> "MonteCarloStore":
        """Open the store at `path` for a run of `config`: resume it when it holds the same
        configuration, extend it when it holds the same configuration with fewer samples
        (`requested`: the (group, chunk) the run was given, whose layout for the stored
        count must be the stored one), create it when `path` is missing or empty, refuse
        anything else. Opening reads the configuration and the `done` flags only (one or
        two files), whatever the store's size; `check` verifies the finished chunks."""
        import zarr

        path = Path(path)
        config = json.loads(json.dumps(config))
        if path.exists() and not path.is_dir():
            raise StoreError(path, "is a file, not a folder for a Monte Carlo store")
        fresh, old = not (path.exists() and any(path.iterdir())), None
        if not fresh:
            root, fmt = _open_existing(path, "r+")
            stored = _read_config(root, path, fmt)
            config, extend = _reconcile(path, stored, config, requested)
            if extend:
                old = cls(root, path, stored)
        else:
            try:
                path.mkdir(parents=True, exist_ok=True)
                root = zarr.open_group(str(path), mode="w-")
                root.attrs.update({"format": STORE_FORMAT, "title": "remus_jax Monte Carlo of ocean currents",
                                   **_config_attrs(config), "package_version": __version__})
            except OSError as e:
                raise StoreError(path, f"cannot write here ({e.strerror or e})") from None
        g = _geometry(config)
        CHECKED = g["checked"]  # noqa: N806 - this store's arrays, in place of the module's
        kept = {}
        try:
            created = False
            if old is not None:
                kept = old._extend(config, g)
                created = True
            # An array missing from an existing store (its folder removed) is created again:
            # its fill values then fail every chunk's checksum, so those chunks are recomputed.
            for name, spec in _layout(g).items():
                if name not in root:
                    _create_sample_array(root, name, spec)
                    created = True
            for name in ("time", "profile_time"):
                values = g["ts"] if name == "time" else g["profile_ts"]
                if name not in root:
                    root.create_array(name, shape=values.shape, dtype="float64", dimension_names=(name,),
                                      overwrite=True, attributes={"units": COORD_INFO[name][0],
                                                                  "long_name": COORD_INFO[name][1]})
                    created = True
                root[name][...] = values  # derived from the configuration: rewritten, never trusted
            if "checksum" not in root:
                _create_checksum(root, g["n_chunks"], CHECKED)
                created = True
            if "done" not in root:
                _create_done(root, g["n_chunks"])
                created = True
            if created:
                _consolidate(path)
        except OSError as e:
            raise StoreError(path, f"cannot write here ({e.strerror or e})") from None
        st = cls(root, path, config, fresh=fresh)
        st.kept = kept
        return st

    def _extend(self, config: dict, g: dict) -> dict:
        """Grow this store (of the stored, smaller run) to the run of `config` (geometry
        `g`): the arrays grow, or are rewritten in the new chunking when the layout changes
        (a store of one chunk smaller than a group or chunk of the new run); the flags of
        the finished chunks stay; then the configuration is written. Returns `kept`: the
        chunk the old run left partly filled, `{chunk: (stop, data)}` with its samples, when
        they are intact (else that chunk is computed again)."""
        if self._flags_unreadable:
            self.check()  # the checksums decide which chunks are finished; the flags are written again
        root, n_s, C = self.root, self.geometry["n"], g["chunk"]
        relayout = (self.config["group"], self.config["chunk"]) != (config["group"], config["chunk"])
        kept = {}
        if n_s % C:
            j = n_s // C  # the chunk holding the last stored samples (chunk 0 when relaid out)
            flag = None if self._flags_unreadable else bool(self._done[j])
            data, problems = self._read_chunk(j, flag)
            if not problems:
                kept[j] = (n_s, data)
        flags = np.zeros(g["n_chunks"], dtype=bool)
        if not relayout:
            flags[:self.n_chunks] = self._done
            for j in kept:
                flags[j] = False  # to be completed
        for name, spec in _layout(g).items():
            if name == "tracks" or name not in root:
                continue
            if relayout:
                _create_sample_array(root, name, spec)
            else:
                root[name].resize(spec[0])
        if relayout or "checksum" not in root:
            _create_checksum(root, g["n_chunks"], g["checked"])
        else:
            root["checksum"].resize((g["n_chunks"],) + root["checksum"].shape[1:])
        _create_done(root, g["n_chunks"], flags)  # (in blocks, whatever the old store used)
        root.attrs.update({**_config_attrs(config), "package_version": __version__})
        return kept

    @classmethod
    def open_readonly(cls, path) -> "MonteCarloStore":
        """Open the store at `path` for reading; `StoreError` if it is not one of this format."""
        path = Path(path)
        if not path.is_dir():
            raise StoreError(path, "no Monte Carlo store here (not a folder)")
        root, fmt = _open_existing(path, "r")
        config = _read_config(root, path, fmt)
        CHECKED = _checked(config)  # noqa: N806 - this store's arrays
        missing = [name for name in (*CHECKED, "checksum", "done") if name not in root]
        if missing:
            raise StoreError(path, f"a damaged Monte Carlo store: array(s) {', '.join(missing)} missing; "
                                   "rerun the same command (run_montecarlo with this store) to recompute them")
        return cls(root, path, config)

    def is_done(self, j: int) -> bool:
        """Whether chunk `j` is flagged finished (`check` says whether its data are intact)."""
        return bool(self._done[j])

    @property
    def done_samples(self) -> int:
        """The samples of the chunks flagged finished."""
        C, n = self.geometry["chunk"], self.geometry["n"]
        idx = np.flatnonzero(self._done)
        return int(np.sum(np.minimum((idx + 1) * C, n) - idx * C)) if len(idx) else 0

    def _bounds(self, j: int) -> tuple[int, int]:
        C = self.geometry["chunk"]
        return j * C, min((j + 1) * C, self.geometry["n"])

    def _chunk_file(self, name: str, j: int) -> Path:
        arr = self.root[name]
        return self.path / name / arr.metadata.encode_chunk_key((j,) + (0,) * (arr.ndim - 1))

    def _read_chunk(self, j: int, flag):
        """Chunk `j`'s slice of every checked array and its problems (empty when intact).
        `flag` is its `done` flag, None when the flags were unreadable: then a chunk
        without checksums is not finished and one whose data match them is intact."""
        a, b = self._bounds(j)
        CHECKED = self.geometry["checked"]  # noqa: N806 - this store's arrays, in place of the module's
        problems, data = [], {}
        if flag is False:
            return data, ["not finished"]
        try:
            stored = np.asarray(self.root["checksum"][j])
        except Exception as e:  # a codec error: the bookkeeping of this chunk is damaged
            return data, [f"checksum unreadable ({type(e).__name__})"]
        if flag is None and not np.any(stored):
            return data, ["not finished"]
        for i, name in enumerate(CHECKED):
            if name == "tracks" and j != 0:
                continue
            try:
                data[name] = np.asarray(self.root[name][...] if name == "tracks" else self.root[name][a:b])
            except Exception as e:
                problems.append(f"{name} unreadable ({type(e).__name__}: {e})")
                continue
            if _digest(data[name]) != stored[i].tobytes():
                written = name == "tracks" and self.geometry["keep"] == 0 or self._chunk_file(name, j).exists()
                problems.append(f"{name} {'altered' if written else 'missing'}")
        return data, problems

    def check(self, progress=None) -> dict:
        """The damaged chunks: `{chunk: [problem, ...]}` for every chunk flagged done whose
        data are missing, unreadable or do not match their checksums. With unreadable
        flags, every chunk's checksums decide, and the flags are written again."""
        damage = {}
        todo = range(self.n_chunks) if self._flags_unreadable else np.flatnonzero(self._done)
        for j in todo:
            j = int(j)
            _, problems = self._read_chunk(j, None if self._flags_unreadable else True)
            if problems == ["not finished"]:
                self._done[j] = False
            elif problems:
                damage[j] = problems
        if self._flags_unreadable:
            try:
                # (a damaged chunk keeps its flag, as it would have: the run recomputes it, saying so)
                _create_done(self.root, self.n_chunks, self._done)
                _consolidate(self.path)
            except Exception as e:
                raise StoreError(self.path, f"its done flags were unreadable and cannot be written again "
                                            f"({type(e).__name__}: {e})") from e
            self._flags_unreadable = False
        return damage

    def forget(self, chunks) -> None:
        """Treat these chunks as not finished (they are computed again and rewritten)."""
        for j in chunks:
            self._done[j] = False

    def _write_arrays(self, a: int, b: int, results: dict, tracks) -> None:
        for name, value in results.items():
            self.root[name][a:b] = value
        if tracks is not None:
            self.root["tracks"][...] = tracks

    def write(self, j: int, a: int, b: int, results: dict, tracks=None) -> None:
        """Write chunk `j` (samples a..b-1) and its checksums, then mark it done. A failure
        leaves it not done. For chunk 0, `tracks` are the kept tracks."""
        CHECKED = self.geometry["checked"]  # noqa: N806 - this store's arrays, in place of the module's
        FIELDS = CHECKED[:-1]  # noqa: N806
        cast = {name: np.asarray(results[name], dtype=self.layout[name][2]) for name in FIELDS}
        if j == 0:
            shape = self.layout["tracks"][0]
            tracks = np.asarray(tracks, dtype="float64") if self.geometry["keep"] else np.empty(shape)
        digests = np.zeros((len(CHECKED), 32), dtype=np.int8)
        for i, name in enumerate(CHECKED):
            if name != "tracks":
                digests[i] = np.frombuffer(_digest(cast[name]), dtype=np.int8)
            elif j == 0:
                digests[i] = np.frombuffer(_digest(tracks), dtype=np.int8)
        try:
            self.root["done"][j] = False  # a rewritten (damaged) chunk is unfinished until all of it is written
            self._write_arrays(a, b, cast, tracks if j == 0 and self.geometry["keep"] else None)
            self.root["checksum"][j] = digests
            self.root["done"][j] = True
        except Exception as e:  # any failure of the store: the chunk stays not done
            raise StoreError(self.path, f"writing chunk {j} failed ({type(e).__name__}: {e}); the finished "
                                        "chunks are kept and a rerun of the same command redoes this one") from e
        self._done[j] = True
        self.kept.pop(j, None)

    def read(self):
        """Every chunk, verified: the per-sample arrays (numpy, allocated once and filled
        chunk by chunk; `None` when a chunk is not intact), the kept tracks and the problems
        `{chunk: [problem, ...]}` of every chunk not finished or damaged. The flags are
        read from the store again (in one read), not taken from this object."""
        FIELDS = self.geometry["checked"][:-1]  # noqa: N806 - this store's arrays, in place of the module's
        flags = _read_flags(self.root, self.n_chunks)
        problems, tracks, out = {}, None, None
        for j in range(self.n_chunks):
            data, p = self._read_chunk(j, None if flags is None else bool(flags[j]))
            if p:
                problems[j] = p
                continue
            if problems:
                continue  # (the rest is verified, to name every problem, but not kept)
            if out is None:
                out = {name: np.empty(self.layout[name][0], dtype=data[name].dtype) for name in FIELDS}
            a, b = self._bounds(j)
            for name in FIELDS:
                out[name][a:b] = data[name]
            if j == 0:
                tracks = data["tracks"]
        if problems:
            return None, None, problems
        return out, tracks, {}


def load_montecarlo(path) -> MonteCarloResult:
    """Read a Monte Carlo run back from its store (`run_montecarlo(..., store=path)`, or
    `remus-jax montecarlo --out DIR`: `DIR/nominal.zarr` and so on), verifying every chunk
    against its checksums.

    **Arguments:** `path` the store's folder.

    **Returns:** the run's `MonteCarloResult`, with its `config`; `resumed_chunks` the
    number of chunks (all were read back).

    **Raises:** `StoreError` naming the path when it holds no store of a format this
    version reads (`STORE_FORMAT`, or /2), when its configuration does not match its
    checksum, when its samples would not fit in the memory available, and the
    chunks that are not finished or are damaged (missing, unreadable or altered data):
    loading cannot recompute them (that needs the vehicle and the rest of the run); rerun
    the same command, which verifies the store, recomputes those chunks and keeps the rest.
    """
    from .._misc import available_memory

    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError("path", "must be a store's folder (a str or a pathlib.Path)", type(path).__name__)
    st = MonteCarloStore.open_readonly(path)
    need, free = st.geometry["n"] * sample_bytes(st.config), available_memory()
    if free is not None and need > free:
        raise StoreError(st.path, f"holds {st.geometry['n']:,} samples, whose results need about "
                                  f"{format_bytes(need)} of memory, more than the {format_bytes(free)} available here")
    cat, tracks, problems = st.read()
    if problems:
        raise StoreError(st.path, f"{len(problems)} of {st.n_chunks} chunk(s) cannot be read back: "
                                  f"{describe_damage(problems)}; loading cannot recompute them (that needs the vehicle): "
                                  "rerun the same command (run_montecarlo with the same configuration and this "
                                  "store), which recomputes them and keeps the rest")
    return result_from_arrays(cat, tracks, st.config, resumed_chunks=st.n_chunks)
