"""Currents that vary in time and space (docs/currents.md): tidal harmonics, a linear
shear, a vortex, their sums, and gridded fields interpolated multilinearly.

Every one is an `AbstractCurrent` (remus_jax/_current.py): `earth_velocity(t, position)` with
the earth-frame position (x_N, y_E[, z_D]) on the last axis, its `gradient` and
`time_derivative`; pure JAX, so `jit`, `vmap` and `grad` apply (over positions, times and
the currents' own numbers). The vector field takes them with Eq. 2's terms
(docs/theory.md, "Non-uniform and unsteady current (Eq. 2, Eq. 3)"; docs/currents.md,
"What the vector field takes today").
"""

from __future__ import annotations

from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._current import AbstractCurrent, Current, _require_uniform, as_position, stack_horizontal
from ._errors import ParameterError
from ._validate import check_fields, concrete, float_array, float_field, number_array, require_float64

__all__ = ["TIDAL_PERIODS", "TidalCurrent", "ShearCurrent", "Vortex", "SumCurrent", "GriddedCurrent", "local_metres"]

#: Periods (s) of the principal tidal constituents (Doodson's astronomical arguments:
#: M2 12.4206012 h, S2 12 h, N2 12.65834751 h, K1 23.93447213 h, O1 25.81934171 h).
TIDAL_PERIODS = {
    "M2": 12.4206012 * 3600.0,
    "S2": 12.0 * 3600.0,
    "N2": 12.65834751 * 3600.0,
    "K1": 23.93447213 * 3600.0,
    "O1": 25.81934171 * 3600.0,
}


def _unit(angle):
    return jnp.cos(angle), jnp.sin(angle)


class TidalCurrent(AbstractCurrent):
    """A spatially uniform tidal current: a sum of harmonic constituents, each a tidal
    ellipse, plus a steady mean current (docs/currents.md, "Tidal current").

    c(t) = mean + sum_k [ a_k cos(w_k t - g_k) e(theta_k) + b_k sin(w_k t - g_k) e(theta_k - pi/2) ],
    w_k = 2 pi / T_k, e(angle) = (cos angle, sin angle) in (north, east).

    **Arguments:** one value per constituent (arrays of one length): `period` T (s, > 0;
    `TIDAL_PERIODS` by name through `TidalCurrent.from_constituents`), `major` a (m/s,
    >= 0), `minor` b (m/s, |b| <= a; b > 0 turns the velocity counterclockwise seen from
    above, as in tidal analysis), `phase` g (rad, the phase lag after t = 0), `direction`
    theta (rad, the major axis's direction, measured like the heading from north towards
    east); `mean` a steady uniform `Current` (default none).
    """

    period: Any = float_field("tide.period", "must be > 0 (s)", lambda v: v > 0)
    major: Any = float_field("tide.major", "must be >= 0 (m/s)", lambda v: v >= 0)
    minor: Any = float_field("tide.minor", "must be finite (m/s)", default=0.0)
    phase: Any = float_field("tide.phase", "must be finite (rad)", default=0.0)
    direction: Any = float_field("tide.direction", "must be finite (rad)", default=0.0)
    mean: Current = eqx.field(default_factory=lambda: Current(speed=0.0, direction=0.0))

    uniform: ClassVar[bool] = True
    steady: ClassVar[bool] = False

    def __check_init__(self):
        require_float64("a TidalCurrent")
        check_fields(self)
        shapes = {f: jnp.shape(getattr(self, f)) for f in ("period", "major", "minor", "phase", "direction")}
        try:
            jnp.broadcast_shapes(*shapes.values())
        except ValueError:
            raise ParameterError("tide", "period, major, minor, phase and direction must have one value per "
                                 "constituent (arrays of one shape)", shapes) from None
        minor, major = number_array("tide.minor", self.minor), number_array("tide.major", self.major)
        if minor is not None and major is not None and not np.all(np.abs(minor) <= major):
            raise ParameterError("tide.minor", "must satisfy |minor| <= major (m/s)", minor.tolist())
        if not isinstance(self.mean, Current):
            raise ParameterError("tide.mean", "must be a steady uniform remus_jax.Current", type(self.mean).__name__)

    @classmethod
    def from_constituents(cls, constituents: dict, mean: Current | None = None) -> "TidalCurrent":
        """A tide from constituents by name (`TIDAL_PERIODS`: M2, S2, N2, K1, O1) or by
        period (s, a number as the key).

        **Arguments:** `constituents` {name or period: {"major": a, "minor": b,
        "phase": g, "direction": theta}} (minor, phase and direction default to 0);
        `mean` a steady `Current` or None.

        **Returns:** a `TidalCurrent`."""
        require_float64("a TidalCurrent")
        if not isinstance(constituents, dict) or not constituents:
            raise ParameterError("constituents", "must be a non-empty dict {name or period: {major, minor, phase, "
                                 "direction}}", type(constituents).__name__)
        cols = {"period": [], "major": [], "minor": [], "phase": [], "direction": []}
        for key, spec in constituents.items():
            if isinstance(key, str):
                if key not in TIDAL_PERIODS:
                    raise ParameterError("constituents", f"unknown constituent {key!r}: one of "
                                         f"{', '.join(TIDAL_PERIODS)}, or a period (s)", key)
                cols["period"].append(TIDAL_PERIODS[key])
            else:
                cols["period"].append(key)
            unknown = set(spec) - {"major", "minor", "phase", "direction"}
            if unknown or "major" not in spec:
                raise ParameterError(f"constituents[{key!r}]", "takes major (required), minor, phase, direction",
                                     sorted(spec))
            for f in ("major", "minor", "phase", "direction"):
                cols[f].append(float_array(spec.get(f, 0.0), f"constituents[{key!r}].{f}"))
        kw = {f: jnp.stack([jnp.asarray(v, dtype=jnp.result_type(float)) for v in vals]) for f, vals in cols.items()}
        return cls(**kw, **({} if mean is None else {"mean": mean}))

    def _phase(self, t):
        return 2.0 * jnp.pi / self.period * jnp.asarray(t)[..., None] - self.phase

    def earth_velocity(self, t, position):
        position = as_position(position)
        arg = self._phase(t)
        a, b = self.major * jnp.cos(arg), self.minor * jnp.sin(arg)
        ct, st = _unit(self.direction)
        # e(theta - pi/2) = (sin theta, -cos theta)
        cn = jnp.sum(a * ct + b * st, axis=-1)
        ce = jnp.sum(a * st - b * ct, axis=-1)
        mn, me = self.mean.velocity_at(t)
        return stack_horizontal(cn + mn, ce + me, position)

    def time_derivative(self, t, position):
        """Exact: the derivative of each harmonic."""
        position = as_position(position)
        arg = self._phase(t)
        w = 2.0 * jnp.pi / self.period
        a, b = -self.major * w * jnp.sin(arg), self.minor * w * jnp.cos(arg)
        ct, st = _unit(self.direction)
        return stack_horizontal(jnp.sum(a * ct + b * st, axis=-1), jnp.sum(a * st - b * ct, axis=-1), position)

    def displacement(self, t_a, t_b):
        """Exact: the integral of each harmonic and of the mean."""
        def prim(t):
            arg = self._phase(t)
            w = 2.0 * jnp.pi / self.period
            a, b = self.major * jnp.sin(arg) / w, -self.minor * jnp.cos(arg) / w
            ct, st = _unit(self.direction)
            return jnp.sum(a * ct + b * st, axis=-1), jnp.sum(a * st - b * ct, axis=-1)

        (na, ea), (nb, eb) = prim(t_a), prim(t_b)
        mx, my = self.mean.displacement(t_a, t_b)
        return nb - na + mx, eb - ea + my


class ShearCurrent(AbstractCurrent):
    """A steady current of one direction whose speed varies linearly across the flow and
    with depth (docs/currents.md, "Linear shear").

    c(x) = (speed + shear * n + vertical_shear * (z_D - z0)) e(direction),
    n = -(x_N - x0) sin(direction) + (y_E - y0) cos(direction),

    the coordinate across the flow (positive to the right of the flow looking along it).
    A 2-D position has z_D = z0.

    **Arguments:** `speed` (m/s) at the reference point; `direction` (rad, towards which
    the water flows, measured like the heading); `shear` the horizontal rate (1/s);
    `vertical_shear` the rate with depth (1/s, positive: faster deeper); `origin`
    (x0, y0, z0) the reference point (m, default 0).
    """

    speed: Any = float_field("shear.speed", "must be finite")
    direction: Any = float_field("shear.direction", "must be finite")
    shear: Any = float_field("shear.shear", "must be finite (1/s)", default=0.0)
    vertical_shear: Any = float_field("shear.vertical_shear", "must be finite (1/s)", default=0.0)
    origin: Any = float_field("shear.origin", "must be finite (m)", default=(0.0, 0.0, 0.0))

    uniform: ClassVar[bool] = False
    steady: ClassVar[bool] = True

    def __check_init__(self):
        require_float64("a ShearCurrent")
        check_fields(self)
        if jnp.shape(self.origin)[-1:] != (3,):
            raise ParameterError("shear.origin", "must be (x0, y0, z0) (m)", tuple(jnp.shape(self.origin)))

    def _across(self):
        c, s = _unit(self.direction)
        return jnp.stack([-s, c])  # the unit vector across the flow, (north, east)

    def earth_velocity(self, t, position):
        position = as_position(position)
        c, s = _unit(self.direction)
        d = position[..., :2] - self.origin[:2]
        n = d @ self._across()
        speed = self.speed + self.shear * n
        if position.shape[-1] == 3:
            speed = speed + self.vertical_shear * (position[..., 2] - self.origin[2])
        shape = jnp.broadcast_shapes(jnp.shape(t), speed.shape)
        return stack_horizontal(jnp.broadcast_to(speed * c, shape), jnp.broadcast_to(speed * s, shape), position)

    def gradient(self, t, position):
        """Exact: G = e(direction) (shear e_across + vertical_shear e_down)^T."""
        position = as_position(position)
        c, s = _unit(self.direction)
        k = position.shape[-1]
        e = jnp.stack([c, s] + ([jnp.zeros(())] if k == 3 else []))
        across = jnp.concatenate([self.shear * self._across()] + ([self.vertical_shear[None]] if k == 3 else []))
        g = e[:, None] * across[None, :]
        return jnp.broadcast_to(g, jnp.broadcast_shapes(jnp.shape(t), position.shape[:-1]) + (k, k))


class Vortex(AbstractCurrent):
    """A steady columnar vortex (docs/currents.md, "Vortex"): Lamb-Oseen or Rankine.

    Tangential speed at distance r from the centre:
    Lamb-Oseen v(r) = circulation / (2 pi r) (1 - exp(-r^2 / core^2));
    Rankine v(r) = circulation r / (2 pi core^2) inside the core, circulation / (2 pi r)
    outside. Circulation > 0 turns the way a positive yaw rate does (from north towards
    east: clockwise seen from above). Depth does not enter (a 3-D position's down
    component is zero).

    **Arguments:** `centre` (x_N, y_E) (m); `circulation` Gamma (m^2/s); `core` the core
    radius (m, > 0); `kind` "lamb-oseen" (default) or "rankine".
    """

    centre: Any = float_field("vortex.centre", "must be finite (m)")
    circulation: Any = float_field("vortex.circulation", "must be finite (m^2/s)")
    core: Any = float_field("vortex.core", "must be > 0 (m)", lambda v: v > 0)
    kind: str = eqx.field(static=True, default="lamb-oseen")

    uniform: ClassVar[bool] = False
    steady: ClassVar[bool] = True

    def __check_init__(self):
        require_float64("a Vortex")
        check_fields(self)
        if jnp.shape(self.centre)[-1:] != (2,):
            raise ParameterError("vortex.centre", "must be (x_N, y_E) (m)", tuple(jnp.shape(self.centre)))
        if self.kind not in ("lamb-oseen", "rankine"):
            raise ParameterError("vortex.kind", 'must be "lamb-oseen" or "rankine"', self.kind)

    def angular_speed(self, r2):
        """v(r) / r (1/s) at squared distance `r2` (m^2): finite and smooth at the centre."""
        q = r2 / self.core**2
        k = self.circulation / (2.0 * jnp.pi * self.core**2)
        if self.kind == "rankine":
            return k * jnp.where(q <= 1.0, 1.0, 1.0 / jnp.where(q <= 1.0, 1.0, q))
        small = q < 1e-6
        qs = jnp.where(small, 1.0, q)  # the double where keeps the gradient finite at the centre
        return k * jnp.where(small, 1.0 - q / 2.0 + q**2 / 6.0, -jnp.expm1(-qs) / qs)

    def earth_velocity(self, t, position):
        position = as_position(position)
        d = position[..., :2] - self.centre
        om = self.angular_speed(jnp.sum(d**2, axis=-1))
        om = jnp.broadcast_to(om, jnp.broadcast_shapes(jnp.shape(t), om.shape))
        # rotation from north towards east: (dx, dy) -> (-dy, dx)
        return stack_horizontal(-om * d[..., 1], om * d[..., 0], position)


class SumCurrent(AbstractCurrent):
    """The sum of currents (also `a + b`): velocities, gradients and time derivatives add
    (docs/currents.md, "Sums").

    **Arguments:** `terms` a tuple of `AbstractCurrent`.
    """

    terms: tuple

    def __check_init__(self):
        if not isinstance(self.terms, tuple) or not self.terms or \
                not all(isinstance(c, AbstractCurrent) for c in self.terms):
            raise ParameterError("terms", "must be a non-empty tuple of currents",
                                 type(self.terms).__name__)

    @property
    def uniform(self):
        return all(c.uniform for c in self.terms)

    @property
    def steady(self):
        return all(c.steady for c in self.terms)

    @property
    def eq2_terms(self):
        """Whether any term's Eq. 2 terms enter the dynamics (`AbstractCurrent.eq2_terms`)."""
        return any(c.eq2_terms for c in self.terms)

    def __add__(self, other):
        if not isinstance(other, AbstractCurrent):
            return NotImplemented
        return SumCurrent(self.terms + (other.terms if isinstance(other, SumCurrent) else (other,)))

    def earth_velocity(self, t, position):
        return sum(c.earth_velocity(t, position) for c in self.terms)

    def gradient(self, t, position):
        return sum(c.gradient(t, position) for c in self.terms)

    def time_derivative(self, t, position):
        return sum(c.time_derivative(t, position) for c in self.terms)

    def displacement(self, t_a, t_b):
        _require_uniform(self, "displacement")
        parts = [c.displacement(t_a, t_b) for c in self.terms]
        return sum(p[0] for p in parts), sum(p[1] for p in parts)

    def step_ts(self):
        ts = [s for s in (c.step_ts() for c in self.terms) if s is not None]
        return jnp.sort(jnp.concatenate([jnp.ravel(s) for s in ts])) if ts else None


# ---------------------------------------------------------------------------------------------- gridded fields

#: WGS84 semi-major axis (m) and first eccentricity squared.
WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


def local_metres(lat, lon, lat0, lon0):
    """The local metric projection of docs/currents.md, "Longitude and latitude": north
    and east distances (m) from (lat0, lon0) (degrees) on the WGS84 ellipsoid's radii of
    curvature at lat0, x_N = M (lat - lat0), y_E = N cos(lat0) (lon - lon0).

    **Arguments:** `lat`, `lon` (degrees, arrays); `lat0`, `lon0` the origin (degrees).

    **Returns:** `(x_N, y_E)` (m)."""
    p0 = np.deg2rad(lat0)
    w = 1.0 - WGS84_E2 * np.sin(p0) ** 2
    m = WGS84_A * (1.0 - WGS84_E2) / w**1.5  # meridional radius of curvature
    n = WGS84_A / np.sqrt(w)  # prime-vertical radius
    dlon = (np.asarray(lon, float) - lon0 + 180.0) % 360.0 - 180.0
    return m * np.deg2rad(np.asarray(lat, float) - lat0), n * np.cos(p0) * np.deg2rad(dlon)


#: Velocity units read from a variable's `units` attribute and their factor to m/s
#: (knots converted: 1 kn = 1852 m / 3600 s).
VELOCITY_UNITS = {**dict.fromkeys(("m/s", "m s-1", "m s^-1", "m s**-1", "m.s-1", "meter second-1", "meters/second",
                                   "metre/second", "metres/second", "meter/second", "meters second-1",
                                   "metres second-1", "m/sec"), 1.0),
                  **dict.fromkeys(("cm/s", "cm s-1", "cm s^-1", "cm s**-1", "cm.s-1", "centimeter/second",
                                   "centimeters/second"), 0.01),
                  **dict.fromkeys(("knot", "knots", "kt", "kn", "kts"), 1852.0 / 3600.0)}
#: Length units of the x, y and depth coordinates (m).
LENGTH_UNITS = {**dict.fromkeys(("m", "meter", "meters", "metre", "metres"), 1.0),
                **dict.fromkeys(("km", "kilometer", "kilometers", "kilometre", "kilometres"), 1000.0)}
TIME_UNITS = {**dict.fromkeys(("s", "sec", "second", "seconds"), 1.0),
              **dict.fromkeys(("min", "minute", "minutes"), 60.0), **dict.fromkeys(("h", "hour", "hours"), 3600.0)}
#: The names of the dataset's variables and coordinates, first match used.
_EAST = ("u", "eastward_sea_water_velocity")
_NORTH = ("v", "northward_sea_water_velocity")
_UP = ("w", "upward_sea_water_velocity")
_X, _Y = ("x",), ("y",)
_LON, _LAT = ("lon", "longitude"), ("lat", "latitude")
_DEPTH, _Z, _TIME = ("depth",), ("z",), ("time", "t")


class GriddedCurrent(AbstractCurrent):
    """A current interpolated multilinearly on a rectilinear grid in (time, depth, north,
    east), time and depth optional (docs/currents.md, "Gridded fields").

    The velocity at a point is the multilinear interpolation of the nodes' values, so it
    is differentiable in the position, the time and the grid values. A grid axis of one
    node is constant along that axis. `gradient` and `time_derivative` are exact and come
    with the velocity from one lookup of the cell's corners; a uniformly spaced axis finds
    the cell by arithmetic, an uneven one by a binary search (decided at construction).

    **Arguments:** `north`, `east` the node coordinates (m, strictly increasing, 1-D);
    `depth` (m, positive down) and `time` (s) likewise, or None; `values` the velocity at
    the nodes, shape (n_time?, n_depth?, n_north, n_east, n_comp), n_comp = 2 (north,
    east) or 3 (north, east, down: positive down), with no NaN (land is `dry`); `dry` a
    boolean mask of the nodes on land (n_time?, n_depth?, n_north, n_east), or None;
    `edge` "refuse" (a point outside the grid has a NaN velocity, never an extrapolated
    one) or "clamp" (the value at the nearest edge). `origin` (lat0, lon0) of a lon/lat
    grid's projection and `time_origin` (the dataset's time at t = 0) are recorded by
    `from_dataset`. A point whose interpolation weighs a dry node has a NaN velocity.
    `inside` and `wet` say which points are which. `GriddedCurrent.from_dataset` reads an
    xarray Dataset.
    """

    north: Any
    east: Any
    depth: Any
    time: Any
    values: Any
    dry: Any
    edge: str = eqx.field(static=True, default="refuse")
    origin: tuple | None = eqx.field(static=True, default=None)
    time_origin: Any = eqx.field(static=True, default=None)
    #: Per axis (`_axes`): whether its nodes are uniformly spaced (`_uniformly_spaced`),
    #: decided once at construction from the concrete coordinates (False while traced).
    _regular: tuple = eqx.field(static=True, init=False, repr=False)

    uniform: ClassVar[bool] = False

    def __post_init__(self):
        self._regular = tuple(_uniformly_spaced(a) for _, a in self._axes())

    def __check_init__(self):
        require_float64("a GriddedCurrent")
        axes = self._axes()
        for name, a in axes:
            v = number_array(f"grid.{name}", a)
            if jnp.ndim(a) != 1 or jnp.shape(a)[0] < 1:
                raise ParameterError(f"grid.{name}", "must be a 1-D array of coordinates", tuple(jnp.shape(a)))
            where = None if v is None else _order_break(v, decreasing=False)
            if where is not None:
                raise ParameterError(f"grid.{name}", f"must be finite and strictly increasing: {where[0]}", where[1])
        shape = tuple(jnp.shape(a)[0] for _, a in axes)
        vshape = tuple(jnp.shape(self.values))
        if vshape[:-1] != shape or vshape[-1] not in (2, 3):
            raise ParameterError("grid.values", f"must have shape {shape} + (2 or 3,) (the axes "
                                 f"{', '.join(n for n, _ in axes)}, then the components)", vshape)
        vals = number_array("grid.values", self.values)
        if vals is not None and not np.all(np.isfinite(vals)):
            raise ParameterError("grid.values", "must be finite (mark land cells in `dry`, with any value)",
                                 int(np.sum(~np.isfinite(vals))))
        if self.dry is not None and tuple(jnp.shape(self.dry)) != shape:
            raise ParameterError("grid.dry", f"must have shape {shape}", tuple(jnp.shape(self.dry)))
        if self.edge not in ("refuse", "clamp"):
            raise ParameterError("grid.edge", 'must be "refuse" or "clamp"', self.edge)

    @property
    def steady(self):
        return self.time is None

    def step_ts(self):
        """The time nodes: the interpolated velocity has kinks there (None without time)."""
        return self.time

    def _axes(self):
        return [(n, a) for n, a in (("time", self.time), ("depth", self.depth), ("north", self.north),
                                    ("east", self.east)) if a is not None]

    def _query(self, t, position):
        """The coordinates of the point along each grid axis (one array each, broadcast)."""
        position = as_position(position)
        z = position[..., 2] if position.shape[-1] == 3 else jnp.zeros(position.shape[:-1], position.dtype)
        coords = {"time": jnp.asarray(t, dtype=position.dtype), "depth": z,
                  "north": position[..., 0], "east": position[..., 1]}
        q = [coords[n] for n, _ in self._axes()]
        shape = jnp.broadcast_shapes(*(jnp.shape(c) for c in q))
        return position, [jnp.broadcast_to(c, shape) for c in q]

    def _stencil(self, q):
        """Per axis: the lower node's index (int32), the weight of the upper node (clipped
        to [0, 1]), the derivative of that weight along the axis (1 / the cell's length
        within the axis's range, 0 beyond it, where the clamped field is constant), and
        whether the point is within the range. An axis of one node has no weight (None).

        A uniformly spaced axis (`_regular`, decided at construction) finds its cell by
        arithmetic, an irregular one by a binary search; both give the cell above a node
        (the last cell at the last node)."""
        out = []
        for (_, a), x, regular in zip(self._axes(), q, self._regular):
            n = a.shape[0]
            if n == 1:  # constant along this axis, everywhere
                out.append((jnp.zeros(x.shape, jnp.int32), None, None, jnp.ones(x.shape, bool)))
                continue
            inside = (x >= a[0]) & (x <= a[-1])
            if regular:
                slope = (n - 1) / (a[-1] - a[0])  # 1 / the spacing
                s = (x - a[0]) * slope
                lower = jnp.minimum(jnp.floor(jnp.where(s > 0.0, s, 0.0)), n - 2.0)  # NaN: cell 0
                raw, i = s - lower, lower.astype(jnp.int32)
            else:
                i = jnp.clip(jnp.searchsorted(a, x, side="right") - 1, 0, n - 2).astype(jnp.int32)
                lo, hi = a[i], a[i + 1]
                slope = 1.0 / (hi - lo)
                raw = (x - lo) * slope
            out.append((i, jnp.clip(raw, 0.0, 1.0), jnp.where(inside, slope, 0.0), inside))
        return out

    def _corners(self, grid, stencil):
        """The grid's nodes around each point in one gather: (m, 2 or 1 per axis, ...rest),
        m the points' count (flattened), rest the grid's trailing axes (the components)."""
        lower = [jnp.ravel(i) for i, _, _, _ in stencil]
        sizes = tuple(1 if w is None else 2 for _, w, _, _ in stencil) + grid.shape[len(stencil):]
        tail = (jnp.zeros((), jnp.int32),) * (grid.ndim - len(stencil))
        return jax.vmap(lambda *i: jax.lax.dynamic_slice(grid, i + tail, sizes))(*lower)

    def _evaluate(self, t, position):
        """The interpolated velocity, its derivative along each axis (analytic: the
        multilinear interpolant's derivative is the interpolation of its cells' edge
        differences over their lengths) and whether the point has no velocity (outside a
        refusing grid, or weighing a dry node), from one stencil and one gather.

        **Returns:** `(position, packed, at)`: `packed` (..., 1 + n_d, n_comp) the value then
        the derivatives along the axes of two or more nodes, NaN where the point has no
        velocity, `at` {axis name: its row in `packed`}. (One array: the vector field's
        consumers read it rather than each computing the interpolation again.)"""
        position, q = self._query(t, position)
        stencil = self._stencil(q)
        shape = q[0].shape
        value, derivs = self._corners(self.values, stencil), {}
        for (name, _), (_, w, slope, _) in zip(self._axes(), stencil):
            derivs = {k: d[:, 0] if w is None else _lerp(d, w) for k, d in derivs.items()}
            if w is None:
                value = value[:, 0]
                continue
            derivs[name] = (value[:, 1] - value[:, 0]) * _per_point(slope, value.ndim - 1)
            value = _lerp(value, w)
        bad = jnp.zeros(shape, bool)
        if self.edge == "refuse":
            bad = ~jnp.all(jnp.stack([s[3] for s in stencil]), axis=0)
        if self.dry is not None:
            bad = bad | self._dry(stencil)
        packed = jnp.stack([value] + list(derivs.values()), axis=1)
        packed = jnp.where(_per_point(bad, packed.ndim), jnp.nan, packed)
        return position, packed.reshape(shape + packed.shape[1:]), {k: 1 + i for i, k in enumerate(derivs)}

    def _dry(self, stencil):
        """Whether the interpolation weighs a dry node: a corner counts where its weight is
        not zero (the lower node where w < 1, the upper where w > 0)."""
        d = self._corners(jnp.asarray(self.dry, bool), stencil)
        for _, w, _, _ in stencil:
            if w is None:
                d = d[:, 0]
                continue
            w = _per_point(w, d.ndim - 1)
            d = (d[:, 0] & (w < 1.0)) | (d[:, 1] & (w > 0.0))
        return d.reshape(stencil[0][0].shape)

    def inside(self, t, position):
        """Whether the point lies within the grid along every axis (time included).

        **Arguments:** `t` (s), `position` (..., 2 or 3) (m).

        **Returns:** a boolean array of the broadcast leading shape."""
        _, q = self._query(t, position)
        return jnp.all(jnp.stack([s[3] for s in self._stencil(q)]), axis=0)

    def wet(self, t, position):
        """Whether the point's interpolation weighs no dry (land) node (edge rule applied).

        **Arguments:** `t` (s), `position` (..., 2 or 3) (m).

        **Returns:** a boolean array of the broadcast leading shape."""
        _, q = self._query(t, position)
        if self.dry is None:
            return jnp.ones(q[0].shape, bool)
        return ~self._dry(self._stencil(q))

    def earth_velocity(self, t, position):
        position, packed, _ = self._evaluate(t, position)
        return _components(packed[..., 0, :], position.shape[-1])

    def gradient(self, t, position):
        """Exact for the multilinear interpolant (`_evaluate`): G_ij = d c_i / d x_j, the
        columns along north, east (and down for a 3-D position); on a node, the cell above's
        (the last cell's at the last node); zero along an axis beyond a clamping grid's
        edge; NaN where the velocity is.

        **Arguments:** `t` a time (s); `position` (..., k), k = 2 or 3.

        **Returns:** an array (..., k, k)."""
        position, packed, at = self._evaluate(t, position)
        return _gradient(packed, at, position.shape[-1])

    def time_derivative(self, t, position):
        """Exact for the multilinear interpolant: the partial time derivative, on a time
        node the later interval's; zero for a steady grid and beyond a clamping grid's last
        time; NaN where the velocity is.

        **Arguments:** `t` a time (s); `position` (..., k).

        **Returns:** an array (..., k)."""
        if self.steady:
            return super().time_derivative(t, position)
        position, packed, at = self._evaluate(t, position)
        return _components(_row(packed, at, "time"), position.shape[-1])

    def velocity_and_derivatives(self, t, position):
        """`earth_velocity`, `time_derivative` (None for a steady grid) and `gradient` from
        one `_evaluate`: one stencil and one gather for the three (the vector field's Eq. 2
        terms take them together; three calls were three gathers in a compiled loop:
        docs/performance.md, "Monte Carlo in a gridded current (`benchmarks/montecarlo_current.py`)")."""
        position, packed, at = self._evaluate(t, position)
        k = position.shape[-1]
        return (_components(packed[..., 0, :], k), None if self.steady else _components(_row(packed, at, "time"), k),
                _gradient(packed, at, k))

    @classmethod
    def from_dataset(cls, ds, *, origin=None, time_origin=None, edge: str = "refuse") -> "GriddedCurrent":
        """A gridded current from an xarray Dataset (docs/currents.md, "Reading a dataset").

        The velocity variables are read by CF name: `u` or standard_name
        eastward_sea_water_velocity, `v` (northward), optional `w` (upward, so the down
        component is -w); their `units` must be m/s, cm/s or knots (converted). The
        coordinates: `x` (east) and `y` (north) in m or km, or `lon`/`longitude` and
        `lat`/`latitude` in degrees, projected by `local_metres` about `origin`;
        optional `depth` (positive down, unless its attribute positive="up") or `z`
        (positive up, unless positive="down"), in m or km; optional `time`, datetime64
        or numeric in s, min or h, as seconds after `time_origin`. Decreasing coordinates
        are reversed; non-monotonic ones refused. NaN values are land: those nodes are
        `dry` (their count is `dry.sum()`).

        **Arguments:** `ds` an xarray Dataset; `origin` (lat0, lon0) (degrees) for a
        lon/lat grid (default: the grid's centre); `time_origin` the time t = 0 (a
        datetime64 for a datetime axis, a number in the axis's units else; default its
        first time); `edge` "refuse" or "clamp".

        **Returns:** a `GriddedCurrent`."""
        require_float64("a GriddedCurrent")

        def find(names, where):
            for name in names:
                if name in where:
                    return name
            for name in where:
                if where[name].attrs.get("standard_name") in names:
                    return name
            return None

        east_name, north_name = find(_EAST, ds.data_vars), find(_NORTH, ds.data_vars)
        if east_name is None or north_name is None:
            raise ParameterError("dataset", "must have the velocity variables u (eastward) and v (northward), by name "
                                 "or CF standard_name", sorted(map(str, ds.data_vars)))
        up_name = find(_UP, ds.data_vars)
        names = [n for n in (east_name, north_name, up_name) if n is not None]
        dims = ds[east_name].dims
        for n in names:
            if ds[n].dims != dims:
                raise ParameterError(n, f"must have the dimensions of {east_name} {dims}", ds[n].dims)

        def dim(options):
            found = [d for d in dims if d in options]
            return found[0] if found else None

        xd, yd, lond, latd = dim(_X), dim(_Y), dim(_LON), dim(_LAT)
        zd, depthd, td = dim(_Z), dim(_DEPTH), dim(_TIME)
        horizontal = (yd, xd) if xd and yd else (latd, lond) if lond and latd else None
        if horizontal is None:
            raise ParameterError(east_name, "must be on the dimensions (x, y) or (lon, lat)", dims)
        vertical = depthd or zd
        order = [d for d in (td, vertical) if d] + list(horizontal)
        if set(order) != set(dims):
            raise ParameterError(east_name, f"has dimensions other than time, depth/z and (x, y) or (lon, lat): "
                                 f"{sorted(set(dims) - set(order))}", dims)

        def coord(d):
            if d not in ds.coords:
                raise ParameterError(d, "the dimension needs a coordinate variable", d)
            return ds[d]

        def factor(d, table, what):
            units = coord(d).attrs.get("units")
            if units is None:
                return 1.0
            if units not in table:
                raise ParameterError(d, f"unknown units {units!r} for {what}: one of {', '.join(sorted(table))}", units)
            return table[units]

        axes, flips = {}, []
        if horizontal == (yd, xd):
            axes["north"] = np.asarray(coord(yd).values, float) * factor(yd, LENGTH_UNITS, "a length")
            axes["east"] = np.asarray(coord(xd).values, float) * factor(xd, LENGTH_UNITS, "a length")
        else:
            lat, lon = np.asarray(coord(latd).values, float), np.asarray(coord(lond).values, float)
            _monotonic(latd, lat)
            _monotonic(lond, lon)
            if origin is None:
                origin = (float(0.5 * (lat.min() + lat.max())), float(0.5 * (lon.min() + lon.max())))
            lat0, lon0 = (float(v) for v in origin)
            if not (np.isfinite(lat0) and np.isfinite(lon0) and abs(lat0) < 90.0):
                raise ParameterError("origin", "must be (lat0, lon0) in degrees, |lat0| < 90", origin)
            axes["north"], _ = local_metres(lat, lon0, lat0, lon0)
            _, axes["east"] = local_metres(lat0, lon, lat0, lon0)
            origin = (lat0, lon0)
        if vertical is not None:
            zc = coord(vertical)
            down = zc.attrs.get("positive", "down" if vertical == depthd else "up") == "down"
            axes["depth"] = np.asarray(zc.values, float) * factor(vertical, LENGTH_UNITS, "a length") * \
                (1.0 if down else -1.0)
        if td is not None:
            tv = coord(td).values
            if np.issubdtype(tv.dtype, np.datetime64):
                ref = tv[0] if time_origin is None else np.datetime64(time_origin)
                axes["time"] = (tv - ref) / np.timedelta64(1, "s")
                time_origin = str(ref)
            else:
                tv = np.asarray(tv, float) * factor(td, TIME_UNITS, "a time")
                ref = tv[0] if time_origin is None else float(time_origin) * factor(td, TIME_UNITS, "a time")
                axes["time"] = tv - ref
                time_origin = float(ref)
        comps = []
        for n, sign in ((north_name, 1.0), (east_name, 1.0), (up_name, -1.0)):
            if n is None:
                continue
            units = ds[n].attrs.get("units")
            if units is None:
                raise ParameterError(n, "has no 'units' attribute, so its velocity units are unknown: give m/s, "
                                     "cm/s or knots (converted)", units)
            if units not in VELOCITY_UNITS:
                raise ParameterError(n, f"unknown velocity units {units!r}: m/s, cm/s or knots (converted)", units)
            comps.append(np.asarray(ds[n].transpose(*order).values, float) * VELOCITY_UNITS[units] * sign)
        values = np.stack(comps, axis=-1)
        key = {td: "time", vertical: "depth", horizontal[0]: "north", horizontal[1]: "east"}
        for ax, d in enumerate(order):
            a = axes[key[d]]
            if a.size > 1 and np.all(np.diff(a) < 0):
                axes[key[d]] = a[::-1]
                flips.append(ax)
            else:
                _monotonic(d, a)
        values = np.flip(values, axis=tuple(flips)) if flips else values
        wet_nodes = np.all(np.isfinite(values), axis=-1)
        dry = None if wet_nodes.all() else ~wet_nodes
        values = np.where(np.isfinite(values), values, 0.0)
        as_jnp = lambda a: None if a is None else jnp.asarray(a, dtype=jnp.result_type(float))  # noqa: E731
        return cls(north=as_jnp(axes["north"]), east=as_jnp(axes["east"]), depth=as_jnp(axes.get("depth")),
                   time=as_jnp(axes.get("time")), values=as_jnp(values),
                   dry=None if dry is None else jnp.asarray(dry), edge=edge,
                   origin=None if origin is None else tuple(origin), time_origin=time_origin)


def _uniformly_spaced(a) -> bool:
    """Whether the concrete 1-D coordinates `a` are uniformly spaced, a_k = a_0 + k h with
    h = (a_last - a_0) / (n - 1), to within their own rounding (4 ulps of the largest), so
    that the cell found by arithmetic is the binary search's up to rounding; False while
    traced. (A lon/lat grid's projected axes are off by more, and are searched.)"""
    v = concrete(a)
    if v is None or v.ndim != 1 or v.size < 2 or v.dtype.kind not in "fiu" or not np.all(np.isfinite(v)):
        return False
    v = v.astype(float)
    h = (v[-1] - v[0]) / (v.size - 1)
    err = np.max(np.abs(v - (v[0] + h * np.arange(v.size))))
    return bool(h > 0 and err <= 4 * np.finfo(float).eps * np.max(np.abs(v)))


def _lerp(block, w):
    """Linear interpolation along axis 1 of `block` (m, 2, ...) at the weights `w` (m
    values, any shape): (1 - w) block[:, 0] + w block[:, 1], exact on the nodes."""
    w = _per_point(w, block.ndim - 1)
    return (1.0 - w) * block[:, 0] + w * block[:, 1]


def _row(packed, at, axis):
    """The derivative along `axis` from `GriddedCurrent._evaluate`'s `packed` (zero, or NaN
    where the velocity is, along an axis of one node or none)."""
    if axis in at:
        return packed[..., at[axis], :]
    return 0.0 * packed[..., 0, :]


def _gradient(packed, at, k):
    """G_ij = d c_i / d x_j (..., k, k) from `GriddedCurrent._evaluate`'s `packed`: the
    columns along north, east (and down for k = 3)."""
    return jnp.stack([_components(_row(packed, at, a), k) for a in ("north", "east", "depth")[:k]], axis=-1)


def _per_point(a, ndim):
    """`a` (one value per point, any shape) flattened to (m,) and given trailing axes to `ndim`."""
    return jnp.ravel(a).reshape((-1,) + (1,) * (ndim - 1))


def _components(c, k):
    """Velocity components (..., 2 or 3) as k of them: a zero down component added, or dropped."""
    if c.shape[-1] < k:
        c = jnp.concatenate([c, jnp.zeros(c.shape[:-1] + (1,), c.dtype)], axis=-1)
    return c[..., :k]


def _monotonic(name, a):
    """A ParameterError naming `name` unless the coordinates `a` are finite and strictly
    monotonic (`_order_break` says where they are not)."""
    where = _order_break(a, decreasing=True)
    if where is not None:
        raise ParameterError(name, f"coordinates must be finite and strictly monotonic: {where[0]}", where[1])


def _order_break(a, *, decreasing: bool):
    """Where the 1-D coordinates `a` stop being finite and strictly increasing (or, with
    `decreasing`, strictly monotonic in the direction of their first step): None if they
    do not, else (a phrase naming the index, the value there and the one before it, the
    coordinates around it, from two before to one after, as {"index": i, "values": [...]})."""
    a = np.asarray(a, float).ravel()
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        i = int(bad[0])
        return f"coordinate {i} is {float(a[i])!r}", {"index": i, "values": a[max(i - 2, 0):i + 2].tolist()}
    d = np.diff(a)
    sign = -1.0 if decreasing and d.size and d[0] < 0 else 1.0
    breaks = np.flatnonzero(~(sign * d > 0))
    if not breaks.size:
        return None
    i = int(breaks[0]) + 1
    order = "decreasing" if sign < 0 else "increasing"
    return (f"the order breaks at index {i}: {float(a[i])!r} after {float(a[i - 1])!r} (the coordinates before "
            f"were {order})",
            {"index": i, "values": a[max(i - 2, 0):i + 2].tolist()})
