"""Gridded currents and files (docs/currents.md, "Example fields" and "Reading a dataset").

- `example_current` and `example_dataset`: the analytic currents of `remus-jax
  current-example` (a tide, a vortex, a shear) and the CF dataset that samples one on a
  grid, to write as NetCDF or Zarr; `sample_dataset` samples any current.
- `open_current`: a NetCDF file or a Zarr store read as a `GriddedCurrent`, every bad
  input a `ParameterError` naming the file, the variable or the coordinate.
- `check_time_span`: the rule for times outside a file's time axis, at the edge.
- `path_report`: which points of paths leave the grid or meet land (NaN cells), and
  which paths did: pure JAX, for a status per sample inside a jitted batch.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from ._current import AbstractCurrent
from ._current_batch import PerturbedCurrent
from ._errors import ParameterError
from ._flows import WGS84_A, WGS84_E2, GriddedCurrent, ShearCurrent, SumCurrent, TidalCurrent, Vortex, local_metres
from ._results import Result, result_field
from ._validate import check_count, check_memory, check_positive_scalar, check_scalar, require_float64

__all__ = ["EXAMPLE_KINDS", "LAMB_OSEEN_PEAK", "example_current", "example_dataset", "sample_dataset",
           "open_current", "check_time_span", "PathReport", "path_report"]

#: The kinds of `example_current` (and of `remus-jax current-example --kind`).
EXAMPLE_KINDS = ("tidal", "vortex", "shear")

#: The example tide's ellipse: semi-minor over semi-major axis (b / a > 0: the velocity
#: turns counterclockwise seen from above).
TIDAL_MINOR_RATIO = 0.25


def _lamb_oseen_peak():
    """(rho*, f*): the Lamb-Oseen profile v(r) = Gamma / (2 pi r_c) f(r / r_c), f(rho) =
    (1 - exp(-rho^2)) / rho, peaks where exp(x) = 1 + 2 x (x = rho^2; Newton's method
    from x = 1), at f* = 2 sqrt(x) / (1 + 2 x)."""
    x = 1.0
    for _ in range(50):
        x -= (math.exp(x) - 1.0 - 2.0 * x) / (math.exp(x) - 2.0)
    return math.sqrt(x), 2.0 * math.sqrt(x) / (1.0 + 2.0 * x)


#: The radius of the Lamb-Oseen vortex's peak speed over its core radius (about 1.1209),
#: and that peak speed over circulation / (2 pi core) (about 0.6382).
LAMB_OSEEN_PEAK_RADIUS, LAMB_OSEEN_PEAK = _lamb_oseen_peak()


def example_current(kind: str, *, speed: float = 0.3, direction: float = 0.0, shear: float = 1e-4,
                    core: float = 400.0) -> AbstractCurrent:
    """The analytic current of `remus-jax current-example --kind KIND`, centred on the
    origin of the earth frame (docs/currents.md, "Example fields").

    - "tidal": an M2 tide (`TidalCurrent`) of semi-major axis `speed` towards
      `direction`, semi-minor axis `TIDAL_MINOR_RATIO` times it, phase 0.
    - "vortex": a Lamb-Oseen `Vortex` at (0, 0) of core radius `core` whose peak
      tangential speed is `speed` (at `LAMB_OSEEN_PEAK_RADIUS` times the core radius),
      turning clockwise seen from above.
    - "shear": a `ShearCurrent` of speed `speed` at the origin towards `direction`, its
      speed growing by `shear` per metre to the right of the flow.

    **Arguments:** `kind` one of `EXAMPLE_KINDS`; `speed` (m/s, > 0); `direction` (rad,
    the direction the water flows towards, from north towards east); `shear` (1/s,
    finite); `core` (m, > 0).

    **Returns:** a `TidalCurrent`, `Vortex` or `ShearCurrent`."""
    require_float64("an example current")
    if kind not in EXAMPLE_KINDS:
        raise ParameterError("kind", f"must be one of {', '.join(EXAMPLE_KINDS)}", kind)
    speed = check_positive_scalar("speed", speed, "must be > 0 (m/s)")
    direction = check_scalar("direction", direction)
    if kind == "tidal":
        return TidalCurrent.from_constituents({"M2": {"major": speed, "minor": TIDAL_MINOR_RATIO * speed,
                                                      "phase": 0.0, "direction": direction}})
    if kind == "vortex":
        core = check_positive_scalar("core", core, "must be > 0 (m)")
        circulation = 2.0 * math.pi * core * speed / LAMB_OSEEN_PEAK
        return Vortex(centre=(0.0, 0.0), circulation=circulation, core=core)
    shear = check_scalar("shear", shear, "must be a finite number (1/s)")
    return ShearCurrent(speed=speed, direction=direction, shear=shear, origin=(0.0, 0.0, 0.0))


@jax.jit
def evaluate(current, t, position):
    """`current.earth_velocity(t, position)` compiled once per kind of current and shape
    of the arguments (the grids, figures and tests evaluate a current on many points at
    once: one program, not one per operation)."""
    return current.earth_velocity(t, position)


#: The CF attributes of the variables `sample_dataset` writes.
_VELOCITY_ATTRS = {"u": {"standard_name": "eastward_sea_water_velocity", "long_name": "eastward velocity",
                         "units": "m s-1"},
                   "v": {"standard_name": "northward_sea_water_velocity", "long_name": "northward velocity",
                         "units": "m s-1"}}
#: The reference of the time axis's CF units ("seconds since ...").
TIME_REFERENCE = "2000-01-01"


def _degrees_of(north, east, origin):
    """Latitudes and longitudes (degrees) of north and east distances (m) from `origin`
    (lat0, lon0): the inverse of `local_metres` (the same radii of curvature)."""
    lat0, lon0 = origin
    p0 = np.deg2rad(lat0)
    w = 1.0 - WGS84_E2 * np.sin(p0) ** 2
    m, n = WGS84_A * (1.0 - WGS84_E2) / w**1.5, WGS84_A / np.sqrt(w)
    return lat0 + np.rad2deg(np.asarray(north) / m), lon0 + np.rad2deg(np.asarray(east) / (n * np.cos(p0)))


def sample_dataset(current: AbstractCurrent, north, east, *, time=None, origin=None, attrs=None):
    """A current sampled on a rectilinear grid, as an xarray Dataset in CF conventions
    that `GriddedCurrent.from_dataset` reads back (docs/currents.md, "Example fields").

    The variables are `u` (eastward) and `v` (northward) in m s-1, on (time,) y, x: `x`
    (east) and `y` (north) in m, or with `origin` `lon` and `lat` in degrees_east and
    degrees_north (the inverse of `local_metres` about `origin`; the velocity is sampled
    at the nodes' projection back to metres, so a file read with that origin has its
    nodes where they were sampled). The time axis is datetime64 (to the nanosecond), and
    seconds since `TIME_REFERENCE` in a file written from it (its encoding).

    **Arguments:** `current` any current (evaluated at 2-D positions); `north`, `east` the
    nodes (m, 1-D, strictly increasing); `time` the times (s, 1-D, strictly increasing)
    or None (a steady grid, sampled at t = 0); `origin` (lat0, lon0) (degrees) for
    lon/lat coordinates, or None; `attrs` the Dataset's global attributes to add.

    **Returns:** an `xarray.Dataset`."""
    import xarray as xr

    require_float64("sample_dataset")
    if not isinstance(current, AbstractCurrent):
        raise ParameterError("current", "must be a current (remus_jax.currents)", type(current).__name__)
    axes = {}
    for name, a in (("north", north), ("east", east), ("time", time)):
        if a is None:
            continue
        a = np.asarray(a, dtype=float)
        if a.ndim != 1 or a.size < 1 or not np.all(np.isfinite(a)) or not np.all(np.diff(a) > 0):
            raise ParameterError(name, "must be a 1-D array of finite, strictly increasing coordinates",
                                 a.tolist()[:8] if a.ndim else float(a))
        axes[name] = a
    north, east = axes["north"], axes["east"]
    coords, global_attrs = {}, {"Conventions": "CF-1.8"}
    if origin is not None:
        rule = "must be (lat0, lon0) in degrees, |lat0| < 90"
        if isinstance(origin, (str, bytes)) or not hasattr(origin, "__len__") or len(origin) != 2:
            raise ParameterError("origin", rule, origin if isinstance(origin, (str, tuple, list)) else
                                 type(origin).__name__)
        lat0 = check_scalar("origin", origin[0], rule, lambda v: abs(v) < 90)
        lon0 = check_scalar("origin", origin[1], rule)
        lat, lon = _degrees_of(north, east, (lat0, lon0))
        north, _ = local_metres(lat, lon0, lat0, lon0)
        _, east = local_metres(lat0, lon, lat0, lon0)
        coords["lat"] = ("lat", lat, {"standard_name": "latitude", "units": "degrees_north", "axis": "Y"})
        coords["lon"] = ("lon", lon, {"standard_name": "longitude", "units": "degrees_east", "axis": "X"})
        horizontal = ("lat", "lon")
        global_attrs.update(origin_lat=lat0, origin_lon=lon0)
    else:
        coords["y"] = ("y", north, {"standard_name": "projection_y_coordinate", "long_name": "north",
                                    "units": "m", "axis": "Y"})
        coords["x"] = ("x", east, {"standard_name": "projection_x_coordinate", "long_name": "east",
                                   "units": "m", "axis": "X"})
        horizontal = ("y", "x")
    position = jnp.stack(jnp.meshgrid(jnp.asarray(north), jnp.asarray(east), indexing="ij"), axis=-1)
    if time is None:
        c = evaluate(current, 0.0, position)
        dims = horizontal
    else:
        c = evaluate(current, jnp.asarray(axes["time"])[:, None, None], position)
        c = jnp.broadcast_to(c, (axes["time"].size,) + position.shape)
        # datetime64 in memory (what xarray gives for a decoded file), seconds since the
        # reference in the file (the encoding below)
        stamps = np.datetime64(TIME_REFERENCE, "ns") + \
            np.round(axes["time"] * 1e9).astype("timedelta64[ns]")
        coords["time"] = ("time", stamps, {"standard_name": "time", "axis": "T"})
        dims = ("time",) + horizontal
    c = np.asarray(c)
    data = {"u": (dims, c[..., 1], _VELOCITY_ATTRS["u"]), "v": (dims, c[..., 0], _VELOCITY_ATTRS["v"])}
    ds = xr.Dataset(data, coords=coords, attrs={**global_attrs, **(attrs or {})})
    if time is not None:
        ds["time"].encoding.update(units=f"seconds since {TIME_REFERENCE}", calendar="standard", dtype="float64")
    return ds


def example_dataset(kind: str, *, extent: float = 4000.0, nodes: int | None = None, speed: float = 0.3,
                    direction: float = 0.0, shear: float = 1e-4, core: float = 400.0, duration: float | None = None,
                    time_step: float | None = None, origin=None):
    """The example field of `remus-jax current-example` (docs/currents.md, "Example
    fields"): `example_current(kind, ...)` sampled by `sample_dataset` on a square grid
    of side `extent` centred on the origin, `nodes` nodes a side; the tide also on a time
    axis from 0 to `duration` with nodes at most `time_step` apart. The global attributes
    record the kind, its parameters and the current's own numbers.

    **Arguments:** `kind` one of `EXAMPLE_KINDS`; `extent` (m, > 0); `nodes` (>= 2;
    default 101, the tide 11: it is uniform in space); `speed`, `direction` (rad),
    `shear`, `core` as `example_current` takes them; `duration` (s, > 0, default 45000:
    12.5 h, one M2 period and a little) and `time_step` (s, > 0, default 900) for the tide
    only; `origin` (lat0, lon0) (degrees) for lon/lat coordinates, or None for x/y in m.

    **Returns:** an `xarray.Dataset`."""
    current = example_current(kind, speed=speed, direction=direction, shear=shear, core=core)
    extent = check_positive_scalar("extent", extent, "must be > 0 (m)")
    nodes = check_count("nodes", (11 if kind == "tidal" else 101) if nodes is None else nodes, 2)
    if kind != "tidal":
        for name, value in (("duration", duration), ("time_step", time_step)):
            if value is not None:
                raise ParameterError(name, f"is for the tidal kind only (a {kind} is steady: it has no time axis)",
                                     value)
        time = None
    else:
        duration = check_positive_scalar("duration", 45000.0 if duration is None else duration, "must be > 0 (s)")
        time_step = check_positive_scalar("time_step", 900.0 if time_step is None else time_step, "must be > 0 (s)")
        time = np.linspace(0.0, duration, math.ceil(duration / time_step - 1e-9) + 1)
    n_values = nodes * nodes * (1 if time is None else time.size) * 2
    check_memory("nodes", n_values, 8 * 8, "grid values")
    axis = np.linspace(-0.5 * extent, 0.5 * extent, nodes)
    params = {"kind": kind, "speed": speed, "direction_deg": math.degrees(direction), "extent": extent,
              "nodes": nodes}
    params.update({"tidal": {"constituent": "M2", "minor": TIDAL_MINOR_RATIO * speed, "duration": duration,
                             "time_step": time_step},
                   "vortex": {"core": core, "circulation": float(getattr(current, "circulation", 0.0)),
                              "model": "lamb-oseen"},
                   "shear": {"shear": shear}}[kind])
    from ._version import __version__

    attrs = {"title": f"remus_jax example current: {kind}",
             "source": f"remus_jax {__version__}, remus-jax current-example",
             "comment": _describe(kind, params),
             **{f"example_{k}": v for k, v in params.items() if v is not None}}
    return sample_dataset(current, axis, axis, time=time, origin=origin, attrs=attrs)


def _describe(kind, p) -> str:
    """One sentence for the dataset's comment (and the command's output)."""
    towards = f"towards {p['direction_deg']:g} deg from north"
    if kind == "tidal":
        return (f"an M2 tide, semi-major axis {p['speed']:g} m/s {towards}, semi-minor {p['minor']:g} m/s, "
                f"over {p['duration'] / 3600:g} h every {p['time_step'] / 60:g} min at most")
    if kind == "vortex":
        return (f"a Lamb-Oseen vortex at the centre, peak {p['speed']:g} m/s at "
                f"{LAMB_OSEEN_PEAK_RADIUS * p['core']:.0f} m, core radius {p['core']:g} m, circulation "
                f"{p['circulation']:.5g} m^2/s (clockwise seen from above)")
    return f"a linear shear, {p['speed']:g} m/s at the centre {towards}, {p['shear']:g} 1/s across the flow"


# ---------------------------------------------------------------------------------------------- reading files


def open_current(path, *, origin=None, time_origin=None, edge: str = "refuse", field: str = "current_file"):
    """A NetCDF file or a Zarr store read as a `GriddedCurrent` (docs/currents.md,
    "Reading a dataset"): `xarray.open_dataset` (`.zarr`, or a folder:
    `xarray.open_zarr`), then `GriddedCurrent.from_dataset`, the file closed again.

    A missing file, one xarray cannot read and a time axis of cftime objects (a calendar
    other than the standard one) are a `ParameterError` naming `field`, with the path;
    the dataset's own errors name the variable or the coordinate (`from_dataset`: no u
    or v, unknown units, a coordinate that is not strictly monotonic).

    **Arguments:** `path` the file or store; `origin`, `time_origin` and `edge` as
    `GriddedCurrent.from_dataset` takes them; `field` the name the errors give the path
    (default "current_file").

    **Returns:** a `GriddedCurrent`."""
    import xarray as xr

    require_float64("open_current")
    p = Path(path)
    if not p.exists():
        raise ParameterError(field, "no such file or Zarr store", str(p))
    zarr = p.suffix.lower() == ".zarr" or p.is_dir()
    try:
        with warnings.catch_warnings():  # a store without consolidated metadata is read without them, quietly
            warnings.filterwarnings("ignore", message="Failed to open Zarr store with consolidated metadata")
            ds = xr.open_zarr(p) if zarr else xr.open_dataset(p)
    except Exception as e:  # xarray's and its engines' many kinds of error: one line
        raise ParameterError(field, f"cannot be read as {'a Zarr store' if zarr else 'NetCDF'}: "
                             f"{' '.join(str(e).split())[:300]}", str(p)) from None
    with ds:
        for name in ("time", "t"):
            if name in ds.coords and ds[name].dtype == object:
                raise ParameterError(field, f"{name} holds {type(ds[name].values.flat[0]).__name__} values (a "
                                     "calendar numpy cannot hold): give times as datetime64 or numbers (s, min, h)",
                                     str(p))
        return GriddedCurrent.from_dataset(ds, origin=origin, time_origin=time_origin, edge=edge)


def _grid_flags(current, t, positions, shape, finite, refusing_only=False):
    """`(outside, dry)` per point for the grids of `current` (`path_report`): a
    `GriddedCurrent`'s own, a sum's terms' together, and a `PerturbedCurrent`'s base's at
    the moved time and place; with `refusing_only` outside only a refusing grid (a
    clamping grid holds its edge values there: no status, `grid_status`)."""
    outside = jnp.zeros(shape, bool)
    dry = jnp.zeros(shape, bool)
    if isinstance(current, PerturbedCurrent):
        t, positions = current._where(t, positions)
        return _grid_flags(current.base, t, positions, shape, finite, refusing_only)
    if isinstance(current, SumCurrent):
        for c in current.terms:
            o, d = _grid_flags(c, t, positions, shape, finite, refusing_only)
            outside, dry = outside | o, dry | d
    elif isinstance(current, GriddedCurrent):
        inside = current.inside(t, positions)
        outside = finite & ~inside & (not refusing_only or current.edge == "refuse")
        used = inside if current.edge == "refuse" else jnp.ones(shape, bool)
        dry = finite & used & ~current.wet(t, positions)
    return outside, dry


def _grids(current) -> list:
    """The `GriddedCurrent`s of a current: itself, or the terms of a sum."""
    if isinstance(current, GriddedCurrent):
        return [current]
    if isinstance(current, SumCurrent):
        return [g for c in current.terms for g in _grids(c)]
    return []


def check_time_span(current, t_start, t_end, *, field: str = "time", clamp: str = 'edge="clamp"') -> None:
    """The rule for times outside a gridded field's time axis, at the edge (docs/currents.md,
    "Times, edges and land"): a run over [t_start, t_end] in a `GriddedCurrent` (or a sum
    holding one) with a time axis and `edge="refuse"` must lie within that axis, else a
    `ParameterError` naming `field` with both spans; with `edge="clamp"` the velocity
    before the first time is the first time's (after the last, the last's) and any span
    is taken. A steady grid and an analytic current take any time.

    **Arguments:** `current` a current; `t_start`, `t_end` (s, finite, t_start <= t_end,
    in the current's time, seconds after its `time_origin`); `field` the name of the
    times in the errors; `clamp` how the error tells the reader to switch to the
    clamping rule (default `edge="clamp"`, the library's argument; the command line
    names its flag).

    **Returns:** None."""
    a = check_scalar(field, t_start)
    b = check_scalar(field, t_end)
    if b < a:
        raise ParameterError(field, "must be a span (t_start <= t_end)", (a, b))
    for g in _grids(current):
        if g.time is None or g.edge == "clamp":
            continue
        lo, hi = float(g.time[0]), float(g.time[-1])
        if a < lo or b > hi:
            since = "" if g.time_origin is None else f" after {g.time_origin}"
            raise ParameterError(field, f"the run's times [{a:g}, {b:g}] s lie outside the field's time axis "
                                 f"[{lo:g}, {hi:g}] s{since}: {_time_advice(a, b, lo, hi)} (or read the field "
                                 f"with {clamp}, which holds the first and last times' velocity)", (a, b))


def _time_advice(a, b, lo, hi) -> str:
    """What moves a run over [a, b] s into a field's time axis [lo, hi] s: a run longer
    than the axis must be shorter; otherwise it must start within [lo, hi - (b - a)]."""
    if b - a > hi - lo:
        return f"run at most {hi - lo:g} s (the axis's length)"
    if a < lo:
        return f"start at {lo:g} s or later"
    return f"start at {hi - (b - a):g} s or earlier (or run shorter)"


class PathReport(Result):
    """Which points of paths left a gridded field or met land, and which paths did
    (`path_report`; docs/currents.md, "Times, edges and land").

    **Arguments:** (per point, shape (..., n)) `outside` the point lies outside a grid in
    space or time (whatever the edge rule: with "clamp" its velocity is the edge's);
    `dry` its interpolation weighs a land node (where the field is used: inside the
    grid, or anywhere with "clamp"); (per path, shape (...)) `left_grid` and `met_land`
    whether any point did; `first_outside` and `first_dry` the index of the first such
    point (n where none). A point that is not finite (a path that stopped) is neither.
    """

    outside: Any = result_field(None)
    dry: Any = result_field(None)
    left_grid: Any = result_field()
    met_land: Any = result_field()
    first_outside: Any = result_field()
    first_dry: Any = result_field()

    _SHAPE_FIELD: ClassVar[str] = "left_grid"

    @property
    def status(self):
        """Per path, a `remus_jax.Status` code: `land` (20) where it met land first (or at
        the same point), `left_grid` (19) where it left a grid first, `success` (0) else."""
        from ._status import Status

        land = self.met_land & (self.first_dry <= self.first_outside)
        return jnp.where(land, Status.land, jnp.where(self.left_grid, Status.left_grid, Status.success)).astype(
            jnp.int32)


def path_report(current, t, positions, *, refusing_only: bool = False) -> PathReport:
    """Which points of paths leave the grids of `current` or meet land (NaN cells) and
    which paths do (docs/currents.md, "Times, edges and land"): pure JAX, so it runs
    under `jit` and `vmap`, for a status per sample. The grids are the current itself
    (a `GriddedCurrent`) or the gridded terms of a `SumCurrent`; an analytic current has
    none, and its report is all False.

    **Arguments:** `current` a current; `t` the times (s), shape (n,) or broadcast
    against the positions' leading axes; `positions` (..., n, 2 or 3) (m), the earth
    frame's (x_N, y_E[, z_D]).

    - `refusing_only`: count a point as outside only for a grid that refuses there
      (`edge="refuse"`); a clamping grid holds its edge values beyond its edges, which
      `grid_status` does not count as leaving it (default False: every grid's edges).

    **Returns:** a `PathReport`."""
    positions = jnp.asarray(positions)
    if positions.ndim < 2 or positions.shape[-1] not in (2, 3):
        raise ParameterError("positions", "must have shape (..., n, 2 or 3): paths of earth-frame points",
                             tuple(positions.shape))
    t = jnp.asarray(t, positions.dtype)
    shape = jnp.broadcast_shapes(jnp.shape(t), positions.shape[:-1])
    finite = jnp.broadcast_to(jnp.all(jnp.isfinite(positions), axis=-1) & jnp.isfinite(t), shape)
    outside, dry = _grid_flags(current, t, positions, shape, finite, refusing_only)
    n = shape[-1]

    def first(flag):
        return jnp.where(jnp.any(flag, axis=-1), jnp.argmax(flag, axis=-1), n).astype(jnp.int32)

    return PathReport(outside=outside, dry=dry, left_grid=jnp.any(outside, axis=-1), met_land=jnp.any(dry, axis=-1),
                      first_outside=first(outside), first_dry=first(dry))



#: How far beyond a stopped trajectory's last point (m, along its ground velocity) the
#: field is probed: with edge="refuse" the NaN beyond a grid's edge or a land cell stops
#: the integrator's steps at the edge, to rounding.
PROBE = 1e-3


def grid_status(current, ts, positions, final, status):
    """One trajectory's status after a run through `current` (docs/currents.md, "Monte
    Carlo and the closed loop in a current"): `Status.land` (20) if its path met land,
    `Status.left_grid` (19) if it left a refusing grid (whichever came first), else
    `status`; beyond a clamping grid's edges (`edge="clamp"`) the field holds its edge
    values, which is no failure.

    The path is its saved points (`path_report`), and, for a trajectory the integrator
    stopped (`status` 1, 2 or 3: out of steps, not finite, failed), a probe `PROBE` m
    beyond its final position along its ground velocity (the relative velocity turned to
    the earth frame, plus the water's where it is finite), at the last save time it
    reached, and its final position at the next save time: a refusing grid's NaN
    velocity stops the steps right at the edge, in space or in time. Statuses 4 and above are kept. Pure JAX: `jax.vmap` it
    over a batch (its current with it).

    **Arguments:** `current` one trajectory's current; `ts` (m,) the save times (s);
    `positions` (m, 2) the saved positions (m; NaN where not reached); `final` its final
    state (u_r, v_r, r, x, y, psi, ...); `status` its status code.

    **Returns:** the status code (int32)."""
    from ._fields import earth_rates
    from ._status import Status

    reached = jnp.all(jnp.isfinite(positions), axis=-1)
    t_last = jnp.max(jnp.where(reached, ts, ts[0]))
    t_next = jnp.min(jnp.where(ts > t_last, ts, ts[-1]))  # it stopped before this save time
    stopped = (status >= 1) & (status <= 3)
    last, (u, v, psi) = final[3:5], (final[0], final[1], final[5])
    water = current.earth_velocity(t_last, last)
    water = jnp.where(jnp.isfinite(water), water, 0.0)
    ground = jnp.stack(earth_rates(u, v, 0.0, jnp.cos(psi), jnp.sin(psi), (water[0], water[1]))[:2])
    speed = jnp.sqrt(jnp.sum(jnp.where(jnp.isfinite(ground), ground, 0.0)**2))
    probe = last + PROBE * ground / jnp.where(speed > 0, speed, 1.0)
    probe = jnp.where(stopped & (speed > 0), probe, jnp.nan)
    # the probe in space at the last save time reached, and the final position at the next
    # save time (a run that left the time axis between the two)
    late = jnp.where(stopped, last, jnp.nan)
    report = path_report(current, jnp.concatenate([ts, t_last[None], t_next[None]]),
                         jnp.concatenate([positions, probe[None], late[None]]), refusing_only=True)
    land = report.met_land & (report.first_dry <= report.first_outside)
    out = jnp.where(report.left_grid, int(Status.left_grid), status)
    out = jnp.where(land, int(Status.land), out)
    return jnp.where(status <= 3, out, status).astype(jnp.int32)
