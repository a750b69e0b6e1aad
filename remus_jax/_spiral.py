"""Steady turns against the rudder angle (the spiral test) and against the rudder scale
(Fig. 14), by continuation of equilibria: one residual, one routine, no grid of root finds.

The equilibria of the relative dynamics with the rudder deflected by dr (docs/theory.md,
"Rudder deflection") form, for a vehicle at a thrust, curves in (u, v, r, dr). The
*spiral curve* is the one through straight running x0 = (U0, 0, 0) at dr = 0: the steady
yaw rate r against the rudder angle, which the Dieudonne spiral test measures in sea
trials. A straight-line-unstable vehicle's curve folds back: between its two folds three
steady turns coexist (two stable, one saddle), and a spiral test run down and then up in
dr jumps from one stable turn to the other at the folds, tracing a hysteresis loop whose
width in dr is the gap between the folds. A straight-line-stable vehicle's curve is
single-valued.

Both curves here come from `remus_jax.continuation` (docs/continuation.md) on one
residual, Eq. 11 in the non-dimensional state x = nu/U0 divided by U0^2 (as
`find_equilibria` solves it), whose parameter p is the rudder angle dr (rad), the rudder
arm scale or the rudder area scale (docs/theory.md, "The rudder split"): the same compiled
march serves the spiral curve and Fig. 14.
"""


import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._continuation import Branch, PseudoArclength, continuation, switch_branch
from ._equilibria import _scaled_rates, find_equilibria, turning_circle
from ._errors import ParameterError
from ._model import _compile, compile_model
from ._vehicle import Vehicle, scaled_rudder
from ._validate import check_bounds_pair, check_scalar, check_single
from ._results import Record, derived, result_field, stack_dicts
from ._status import Status

__all__ = [
    "SpiralFold",
    "SpiralBranch",
    "SpiralCurve",
    "spiral_curve",
    "DiagramBranch",
    "BifurcationDiagram",
    "bifurcation_diagram",
]

# What the continuation parameter p is (an array in args, so one compiled march serves all).
_RUDDER, _ARM, _AREA = 0, 1, 2
_FACTORS = {"arm": _ARM, "area": _AREA}
# The box of non-dimensional states x = nu/U0 a curve may not leave: forward running
# (u > 0; the fin model and the rudder term are for forward speed), |v|/U0 <= 5 and
# |r| / U0 <= 5 1/m (a turning radius of at least about 0.2 m). Beyond: status "x_bound".
_X_BOUNDS = ((0.0, -5.0, -5.0), (5.0, 5.0, 5.0))


class _Residual(eqx.Module):
    """Eq. 11 at x = nu/U0, over U0^2, with p the rudder angle, arm or area scale: the
    continuation's residual `F(x, p, args)`, `args = (vehicle, thrust, which)`. A value
    with a stable repr (not a closure), so the march it is traced into is one program
    kept ahead of time (remus_jax/_aot.py) as well as in JAX's caches."""

    stall: bool = eqx.field(static=True)

    def __call__(self, x, p, args):
        vehicle, thrust, which = args
        arm = jnp.where(which == _ARM, p, 1.0)
        area = jnp.where(which == _AREA, p, 1.0)
        dr = jnp.where(which == _RUDDER, p, 0.0)
        # The model as compile_model builds it (validated at the edge, here traced).
        model = _compile(scaled_rudder(vehicle, area_scale=area, arm_scale=arm), thrust, self.stall)
        return _scaled_rates(x, (model, dr))


# One residual per kind of fin model, defined once, so each march is compiled once.
_RESIDUALS = {False: _Residual(False), True: _Residual(True)}


def _deg(x):
    return np.rad2deg(x)


# --------------------------------------------------------------------------------------
# Results


def _status_names(codes):
    """`remus_jax.Status` names of march codes, "skipped" for None (nested tuples for a batch)."""
    return tuple(_status_names(c) if isinstance(c, tuple) else "skipped" if c is None else Status(c).name
                 for c in codes)


class SpiralFold(Record):
    """A fold of the spiral curve: a steady turn where dr(r) turns back (a saddle-node).

    `rudder` the rudder angle (rad; `rudder_deg` in degrees); `state` (u, v, r) there
    (m/s, m/s, rad/s); `residual` the max-norm of the scaled residual (Eq. 11 over U0^2,
    1/m) there and `sigma_min` the smallest singular value of its Jacobian (0 at an exact
    fold); `converged` whether the fold locator's Newton solve converged (tolerance
    1e-10, docs/continuation.md). `u`, `v`, `r` are the state's components;
    `to_dict()` the fold with its angle in degrees.
    """

    rudder: float = result_field(("rudder_deg", "deg"))
    state: np.ndarray = result_field(("r", lambda s: s[2]), ("u", lambda s: s[0]), ("v", lambda s: s[1]))
    residual: float = result_field(None)
    sigma_min: float = result_field(None)
    converged: bool

    @property
    def rudder_deg(self) -> float:
        return float(_deg(self.rudder))

    @property
    def u(self) -> float:
        return float(self.state[0])

    @property
    def v(self) -> float:
        return float(self.state[1])

    @property
    def r(self) -> float:
        return float(self.state[2])

    def __repr__(self) -> str:
        return (f"SpiralFold(rudder_deg={self.rudder_deg:.10g}, u={self.u:.10g}, v={self.v:.10g}, "
                f"r={self.r:.10g}, residual={self.residual:.1e}, converged={self.converged})")


class SpiralBranch(eqx.Module):
    """A part of the spiral curve of one stability: `rudder` (m,) rad, `state` (m, 3)
    (u, v, r), `stable` whether its steady turns are stable. A part that ends at a fold
    ends on the located fold point, which the next part starts from."""

    rudder: np.ndarray
    state: np.ndarray
    stable: bool

    @property
    def rudder_deg(self) -> np.ndarray:
        return _deg(self.rudder)

    @property
    def r(self) -> np.ndarray:
        return self.state[:, 2]

    def __len__(self) -> int:
        return int(self.rudder.shape[0])

    def __repr__(self) -> str:
        return (f"SpiralBranch(stable={self.stable}, points={len(self)}, rudder_deg {self.rudder_deg[0]:.6g} -> "
                f"{self.rudder_deg[-1]:.6g}, r {self.r[0]:.6g} -> {self.r[-1]:.6g})")


class SpiralCurve(Record):
    """The spiral curve of a vehicle at a thrust: its steady turns against the rudder angle;
    or the curves of a batch of vehicles (`spiral_curve` of a batch), `curves[i]` the
    curve of vehicle i (`len(curves)` of them; iterating gives each).

    The points: `rudder` (m,) the rudder angle dr (rad; `rudder_deg`), `state` (m, 3) the
    steady (u, v, r) (m/s, m/s, rad/s), `stable` (m,) whether each is stable (every
    eigenvalue of the Jacobian in the left half-plane), `radius` (m,) the turning radius
    of Eq. 17 (m; inf on straight running), `piece` (m,) which connected piece of the
    curve within the rudder bounds each point is on. Piece 0 passes through straight
    running x0 at dr = 0; others (only with bounds narrower than the curve's own range,
    e.g. the stable turns of an unstable vehicle beyond +-3 deg) start at a bound. Each
    piece runs in order along the curve, from its end with the smaller yaw rate.

    `folds` the located folds, by rudder angle (smooth ones: where the fin begins to
    stall, `Rudder.stall_angle`, the curve has corners instead, which the marches record
    as `Branch.branch_points` of kind "corner"); `bistable()` the rudder intervals where
    two stable turns coexist and `loop_width_deg` their width, the width of the spiral
    test's hysteresis loop (the gap between the two folds of a straight-line-unstable
    vehicle; 0 for a single-valued curve; clipped to the bounds); `branches()` the parts
    of one stability.

    `rudder_bounds` (lo, hi) the range continued over (rad); `thrust` (N) and `U0` (m/s)
    the operating point; `marches` the continuation `Branch`es, in the continuation's
    variables (x = nu/U0, p = dr): first the two from x0 towards increasing and
    decreasing dr (None where a bound is 0), then one per further piece; `status` their
    statuses (`remus_jax.Status` codes, as every result holds them; None for a march
    skipped), `status_name` their names ("skipped" for None; what `to_dict` writes).
    `ok` is true
    when every march ended on a rudder bound, so the curve spans the bounds.

    A batch holds the same fields with a leading axis: the points padded to the longest
    curve (`piece` -1 on padding, NaN values), `thrust` and `U0` arrays (B,), and `folds`,
    `marches`, `status` one tuple per curve; `curves[i]` takes item i of every field and
    drops the padding, giving the curve `spiral_curve` gives that vehicle alone. The
    properties and methods of one curve (`ok`, `loop_width_deg`, `bistable()`,
    `branches()`) ask for one: index the batch first; `to_dict()` of a batch stacks the
    curves' dicts key by key (as every batch result does).
    """

    _DERIVED: ClassVar[tuple] = ("loop_width_deg", "ok")
    _ORDER: ClassVar[tuple] = ("folds", "loop_width_deg", "rudder_bounds_deg", "U0", "status", "ok", "curve")

    rudder: np.ndarray = result_field(("curve/rudder_deg", "deg"))
    state: np.ndarray = result_field(("curve/u", lambda s: s[:, 0]), ("curve/v", lambda s: s[:, 1]),
                                     ("curve/r", lambda s: s[:, 2]))
    stable: np.ndarray = result_field("curve/stable")
    radius: np.ndarray = result_field(None)
    piece: np.ndarray = result_field("curve/piece")
    folds: tuple[SpiralFold, ...]
    rudder_bounds: tuple[float, float] = result_field(("rudder_bounds_deg", "deg"))
    thrust: float = result_field(None)
    U0: float
    marches: tuple[Branch | None, ...] = result_field(None)
    status: tuple[int | None, ...] = result_field(("status", lambda codes: _status_names(codes)))

    @property
    def status_name(self) -> tuple:
        """The names of `status` ("skipped" for a march skipped; a tuple per curve for a batch)."""
        return _status_names(self.status)

    @property
    def batched(self) -> bool:
        """Whether this holds the curves of a batch of vehicles (leading axis of the points)."""
        return np.ndim(self.rudder) == 2

    @property
    def shape(self) -> tuple:
        """The batch's shape: () for one curve, (B,) for a batch."""
        return np.shape(self.rudder)[:-1]

    def _one(self, what: str):
        if self.batched:
            raise ParameterError("curve", f"{what} is of one curve: this is a batch of {len(self)}, index it "
                                 "first (curves[i])")

    def __getitem__(self, index) -> "SpiralCurve":
        if not self.batched:
            raise ParameterError("index", "one curve is not a batch: only a batch of curves is indexed")
        n = len(self)
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)) or not -n <= index < n:
            raise ParameterError("index", f"must be a whole number in [-{n}, {n})", index)
        i = int(index) % n
        keep = np.asarray(self.piece[i]) >= 0
        points = jax.tree.map(lambda a: np.asarray(a[i])[keep], (self.rudder, self.state, self.stable, self.radius,
                                                                 self.piece))
        rudder, state, stable, radius, piece = points
        return SpiralCurve(rudder=rudder, state=state, stable=stable, radius=radius, piece=piece, folds=self.folds[i],
                           rudder_bounds=self.rudder_bounds, thrust=float(self.thrust[i]), U0=float(self.U0[i]),
                           marches=self.marches[i], status=self.status[i])

    def __iter__(self):
        if not self.batched:
            raise ParameterError("curve", "one curve is not a batch: only a batch of curves is iterated")
        return (self[i] for i in range(len(self)))

    @property
    def rudder_deg(self) -> np.ndarray:
        return _deg(self.rudder)

    @property
    def u(self) -> np.ndarray:
        return self.state[:, 0]

    @property
    def v(self) -> np.ndarray:
        return self.state[:, 1]

    @property
    def r(self) -> np.ndarray:
        return self.state[:, 2]

    @property
    def ok(self) -> bool:
        self._one("ok")
        return all(s is None or s == Status.p_bound for s in self.status)

    @property
    def loop_width_deg(self) -> float:
        """The width (degrees) of the rudder range within the bounds over which two stable
        steady turns coexist: the spiral test's hysteresis loop, between the two folds of
        an unstable vehicle's curve; 0 for a single-valued curve."""
        self._one("loop_width_deg")
        return float(_deg(_measure(self.bistable())))

    def bistable(self) -> list[tuple[float, float]]:
        """The rudder intervals (rad) where two stable steady turns coexist: the union of the
        overlaps, in rudder angle, of the curve's stable parts (`branches()`)."""
        self._one("bistable()")
        spans = [(float(b.rudder.min()), float(b.rudder.max())) for b in self.branches() if b.stable]
        overlaps = [(max(a[0], b[0]), min(a[1], b[1])) for i, a in enumerate(spans) for b in spans[i + 1:]]
        return _union([o for o in overlaps if o[1] > o[0]])

    def __len__(self) -> int:
        """The number of points of one curve; of curves in a batch."""
        return int(np.shape(self.rudder)[0])

    def branches(self) -> tuple[SpiralBranch, ...]:
        """The curve cut into its pieces and where its stability changes; at a fold both
        parts share the located fold point (stability changing without a fold between two
        points, at a Hopf point, say, leaves a gap between them)."""
        self._one("branches()")
        if len(self) == 0:
            return ()
        y = np.column_stack([self.state / self.U0, self.rudder])  # the continuation's variables
        same_piece = self.piece[1:] == self.piece[:-1]
        fold_at = {}
        for f in self.folds:  # the interval of the curve each fold lies in (it bulges in dr)
            yf = np.append(f.state / self.U0, f.rudder)
            d = np.linalg.norm(y[:-1] - yf, axis=1) + np.linalg.norm(y[1:] - yf, axis=1)
            d = d - np.linalg.norm(y[1:] - y[:-1], axis=1)
            fold_at[int(np.argmin(np.where(same_piece, d, np.inf)))] = f
        parts, start = [], 0
        head: list = []
        for i in range(len(self)):
            last = i == len(self) - 1
            if not last and same_piece[i] and self.stable[i + 1] == self.stable[i]:
                continue
            rud, st = list(self.rudder[start:i + 1]), list(self.state[start:i + 1])
            nxt: list = []
            if not last and same_piece[i] and i in fold_at:
                f = fold_at[i]
                rud.append(f.rudder)
                st.append(f.state)
                nxt = [(f.rudder, f.state)]
            rud = [h[0] for h in head] + rud
            st = [h[1] for h in head] + st
            parts.append(SpiralBranch(rudder=np.array(rud), state=np.array(st), stable=bool(self.stable[i])))
            head, start = nxt, i + 1
        return tuple(parts)

    def to_dict(self, points: bool = False) -> dict:
        """JSON-ready: the folds, the loop width, the bounds (degrees) and the statuses;
        with `points`, also the curve (rudder_deg, u, v, r, stable, piece). For a batch
        each value is the list of the curves' values (`stack_dicts`, as for every batch)."""
        if self.batched:
            return stack_dicts([c.to_dict(points) for c in self])
        out = super().to_dict()
        if not points:
            del out["curve"]
        return out

    def __repr__(self) -> str:
        if self.batched:
            return (f"SpiralCurve(batch of {len(self)} curves, loop_width_deg="
                    f"{[round(c.loop_width_deg, 10) for c in self]}, ok={[c.ok for c in self]})")
        lines = [f"SpiralCurve(points={len(self)}, pieces={len(set(self.piece.tolist()))}, "
                 f"loop_width_deg={self.loop_width_deg:.10g}, status={self.status_name}, U0={self.U0:.6g}"]
        if len(self):
            lines.append(f"  rudder_deg {self.rudder_deg.min():.6g} .. {self.rudder_deg.max():.6g}, "
                         f"r {self.r.min():.6g} .. {self.r.max():.6g} rad/s, stable points {int(self.stable.sum())}")
        lines += [f"  {f!r}" for f in self.folds]
        return "\n".join(lines) + ")"


# --------------------------------------------------------------------------------------
# The spiral curve


def _check_bounds(rudder_bounds, max_deflection: float):
    md = float(max_deflection)
    if rudder_bounds is None:
        return -md, md
    lo, hi = check_bounds_pair("rudder_bounds", rudder_bounds, positive=False, strict=False,
                               what="rudder angles in rad")
    if not (lo < hi and lo <= 0.0 <= hi):
        raise ParameterError("rudder_bounds", "must have lo <= 0 <= hi and lo < hi (the curve is continued from "
                             "straight running at dr = 0)", (lo, hi))
    if lo < -md or hi > md:
        raise ParameterError(
            "rudder_bounds",
            f"must lie within the maximum deflection, +-rudder.max_deflection = +-{md:.10g} rad "
            f"({np.rad2deg(md):.6g} deg)",
            (lo, hi),
        )
    return lo, hi


def _check_steps(ds_max):
    ds_max = check_scalar("ds_max", ds_max, "must be in [1e-6, 1]", lambda v: 1e-6 <= v <= 1.0)
    return dict(ds=min(0.01, ds_max), ds_max=ds_max)  # traced: any value reuses the compiled march


def _model_and_stall(vehicle, thrust):
    model = compile_model(vehicle, thrust)  # validates the vehicle, the thrust and float64
    return model, model.stall is not None


def _batch_size(vehicle) -> int | None:
    """None for one vehicle (every leaf a scalar), B for a batch (every leaf (B,))."""
    if not isinstance(vehicle, Vehicle):
        raise ParameterError("vehicle", "must be a remus_jax.Vehicle (one or a batch)", type(vehicle).__name__)
    leaves = jax.tree.leaves(vehicle)
    if all(np.ndim(x) == 0 for x in leaves):
        return None
    if any(np.ndim(x) != 1 for x in leaves) or len({np.shape(x)[0] for x in leaves}) != 1:
        raise ParameterError("vehicle", "must be one vehicle or a batch: every leaf with the same single leading axis")
    return int(np.shape(leaves[0])[0])


def spiral_curve(
    vehicle: Vehicle,
    thrust,
    *,
    rudder_bounds=None,
    ds_max: float = 0.02,
    max_points: int = 400,
) -> SpiralCurve:
    """The spiral curve of `vehicle` at `thrust` (or of each vehicle of a batch): every
    steady turn connected to straight running, against the rudder angle, with its
    stability and folds, by pseudo-arclength continuation (`remus_jax.continuation`) from
    x0 at dr = 0 in both directions.

    The residual is Eq. 11 with the rudder term (docs/theory.md, "Rudder deflection") in
    x = nu/U0 over U0^2, as for `find_equilibria(vehicle, thrust, rudder=dr)`; the folds
    are located by the continuation's minimally augmented system to 1e-10. A piece of
    the curve can leave the rudder bounds and come back (past a fold): the forward
    equilibria at each bound (`find_equilibria`) that are not on a piece already followed
    start further marches, so every steady turn within the bounds on the curve through
    x0 is found. Steady turns on curves that never pass through x0 within the maximum
    deflection (isolas) are found only where they cross a bound. The first call compiles
    the march once; later calls, for any vehicle, thrust and bounds, reuse it
    (as does `bifurcation_diagram`).

    A batch of vehicles (leaves with one leading axis, e.g. `remus_jax.stack_vehicles`)
    is continued in two vmapped compiled calls (`continuation` of a batch), one per direction,
    each vehicle with its own step control and status, and the equilibria at the bounds
    in one call per bound (`find_equilibria` of the batch); a further piece of a curve, where one
    starts at a bound, is one more (unbatched) march. Item i of the result is the curve
    `spiral_curve` gives vehicle i alone, at the batch's shared rudder bounds.

    **Arguments:**

    - `vehicle`: one `Vehicle` or a batch.
    - `thrust`: T (N), > 0 (`remus_jax.thrust_for_speed` for a speed); for a batch a
      number or one per vehicle.
    - `rudder_bounds`: `(lo, hi)` the rudder angles (rad) to continue over, lo <= 0 <= hi,
      lo < hi, within +-`rudder.max_deflection` (default: +-max_deflection, 13.6 deg for
      REMUS; for a batch the smallest of the batch).
    - `ds_max`: the largest continuation step (in x = nu/U0 and dr together, in
      [1e-6, 1]; default 0.02; the first step is the smaller of it and 0.01); the points
      lie closer where the curve bends.
    - `max_points`: the most points of each march (>= 2; default 400).

    **Returns:** a `SpiralCurve` (for a batch, one holding every curve: `curves[i]`). A
    march that fails or leaves the forward-running box (u > 0, |v|, |r| / U0 <= 5 per
    metre) is a status of the curve (`SpiralCurve.status`, `SpiralCurve.ok`), not an
    exception.

    **Raises:** `remus_jax.ParameterError` naming the field (`vehicle`, `thrust`,
    `rudder_bounds`, `ds_max`, `max_points`, `jax_enable_x64`).
    """
    b = _batch_size(vehicle)
    if b is not None:
        return _spiral_curves(vehicle, b, thrust, rudder_bounds, ds_max, max_points)
    check_single(vehicle, "spiral_curve")
    model, stall = _model_and_stall(vehicle, thrust)
    lo, hi = _check_bounds(rudder_bounds, vehicle.rudder.max_deflection)
    opts = dict(p_bounds=(lo, hi), x_bounds=_X_BOUNDS, solver=PseudoArclength(max_points=max_points, **_check_steps(ds_max)))
    F = _RESIDUALS[stall]
    args = (vehicle, model.thrust, jnp.asarray(_RUDDER))
    halves = [continuation(F, np.array([1.0, 0.0, 0.0]), 0.0, args, direction=d, **opts) if live else None
              for d, live in ((1, hi > 0), (-1, lo < 0))]
    at_bounds = {b: find_equilibria(model, rudder=b) for b in (lo, hi)}
    return _curve(F, args, opts, halves, at_bounds, float(model.thrust), float(model.U0))


def _spiral_curves(vehicles, b, thrust, rudder_bounds, ds_max, max_points) -> SpiralCurve:
    """`spiral_curve` of a batch of `b` vehicles: the marches from x0 vmapped, the curves
    stacked into one `SpiralCurve`."""
    try:
        thrusts = np.broadcast_to(np.asarray(thrust, dtype=float), (b,))
    except (TypeError, ValueError):
        raise ParameterError("thrust", f"must be a number or one per vehicle ({b},)", thrust) from None
    models, stall = _model_and_stall(vehicles, jnp.asarray(thrusts))
    lo, hi = _check_bounds(rudder_bounds, float(np.min(np.asarray(vehicles.rudder.max_deflection))))
    opts = dict(p_bounds=(lo, hi), x_bounds=_X_BOUNDS, solver=PseudoArclength(max_points=max_points, **_check_steps(ds_max)))
    F = _RESIDUALS[stall]
    args = (vehicles, models.thrust, jnp.full(b, _RUDDER))
    x0 = np.tile([1.0, 0.0, 0.0], (b, 1))
    runs = [continuation(F, x0, 0.0, args, direction=d, **opts) if live else [None] * b
            for d, live in ((1, hi > 0), (-1, lo < 0))]
    at_bounds = {bd: find_equilibria(vehicles, models.thrust, rudder=bd) for bd in (lo, hi)}
    T, U0 = np.asarray(models.thrust), np.asarray(models.U0)
    curves = []
    for k in range(b):
        args_k = jax.tree.map(lambda a: a[k], args)
        curves.append(_curve(F, args_k, opts, [runs[0][k], runs[1][k]], {bd: e[k] for bd, e in at_bounds.items()},
                             float(T[k]), float(U0[k])))
    m = max(len(c) for c in curves)

    def pad(c, name, fill):
        a = getattr(c, name)
        return np.concatenate([a, np.full((m - len(a),) + a.shape[1:], fill, dtype=a.dtype)])

    fills = dict(rudder=np.nan, state=np.nan, stable=False, radius=np.nan, piece=-1)
    points = {name: np.stack([pad(c, name, fill) for c in curves]) for name, fill in fills.items()}
    return SpiralCurve(**points, folds=tuple(c.folds for c in curves), rudder_bounds=(lo, hi),
                       thrust=np.array([c.thrust for c in curves]), U0=np.array([c.U0 for c in curves]),
                       marches=tuple(c.marches for c in curves), status=tuple(c.status for c in curves))


def _on(x, p, marches) -> bool:
    """Whether the point (x, p) is a point of one of the marches (to 1e-7)."""
    return any(m is not None and len(m) and np.min(np.max(np.abs(m.x - x), axis=1) + np.abs(m.p - p)) < 1e-7
               for m in marches)


def _curve(F, args, opts, halves, at_bounds, thrust: float, U0: float) -> SpiralCurve:
    """The pieces of the curve: the two halves from x0 joined, then a march from every
    forward equilibrium at a bound that no march has reached, into the bounds."""
    marches = list(halves)
    (lo, hi), box = opts["p_bounds"], np.asarray(_X_BOUNDS)
    for bound, eqs in at_bounds.items():
        for e in eqs:
            x = e.state / U0
            if np.all((x > box[0]) & (x < box[1])) and not _on(x, bound, marches):
                marches.append(continuation(F, x, bound, args, direction=1 if bound == lo else -1, **opts))
    up, down = halves
    pieces = []  # (p, x, stable) of each piece, the halves joined at x0
    if down is not None and len(down):
        skip = 1 if (up is not None and len(up)) else 0  # both start at x0
        join = [(down.p[::-1], down.x[::-1], down.stable[::-1])]
        if up is not None:
            join.append((up.p[skip:], up.x[skip:], up.stable[skip:]))
        pieces.append(tuple(np.concatenate(a) for a in zip(*join)))
    elif up is not None:
        pieces.append((up.p, up.x, up.stable))
    pieces += [(m.p, m.x, m.stable) for m in marches[2:]]
    pieces = [pc if len(pc[0]) < 2 or pc[1][0, 2] <= pc[1][-1, 2] else tuple(a[::-1] for a in pc) for pc in pieces]
    if pieces:
        p, x, stable = (np.concatenate(a) for a in zip(*pieces))
        piece = np.concatenate([np.full(len(pc[0]), k) for k, pc in enumerate(pieces)])
    else:
        p, x, stable, piece = np.zeros(0), np.zeros((0, 3)), np.zeros(0, bool), np.zeros(0, int)
    state = x * U0
    folds = sorted(
        (SpiralFold(rudder=f.p, state=f.x * U0, residual=f.residual, sigma_min=f.sigma_min, converged=f.converged)
         for m in marches if m is not None for f in m.folds),
        key=lambda f: f.rudder,
    )
    status = tuple(None if m is None else m.status for m in marches)
    return SpiralCurve(rudder=p.copy(), state=state, stable=stable.copy(), radius=np.array([_radius(s) for s in state]),
                       piece=piece, folds=tuple(folds), rudder_bounds=(lo, hi), thrust=thrust, U0=U0,
                       marches=tuple(marches), status=status)


def _union(intervals):
    out: list[tuple[float, float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def _measure(intervals) -> float:
    return sum(hi - lo for lo, hi in intervals)


def _radius(state) -> float:
    tc = turning_circle(state)
    return math.inf if tc is None else tc.radius


# --------------------------------------------------------------------------------------
# Fig. 14: equilibria against the rudder arm or area scale


class DiagramBranch(Record):
    """A branch of a `BifurcationDiagram`: `scale` (m,) the rudder scale, `state` (m, 3)
    the equilibria (u, v, r) (m/s, m/s, rad/s), `stable` (m,), `label` "straight" (x0),
    "starboard" (r > 0), "port" (r < 0) or "turn" (both), `status` the continuation's
    status (a `remus_jax.Status` code; `status_name` its name) and `branch` its `Branch`
    (x = nu/U0, p the scale). A branch switched onto
    at a branch point starts at that point (marked not stable: F_x is singular there),
    then follows `branch`, which starts a step `eps` away from it. `to_dict()`: the
    label, the status and the numbers of points and of stable points."""

    _DERIVED: ClassVar[tuple] = (derived("points", len), derived("stable_points", lambda b: int(b.stable.sum())))

    scale: np.ndarray = result_field(None)
    state: np.ndarray = result_field(None)
    stable: np.ndarray = result_field(None)
    label: str
    status: int = result_field(status=True)
    branch: Branch = result_field(None)

    @property
    def status_name(self) -> str:
        return Status(self.status).name

    def __len__(self) -> int:
        return int(self.scale.shape[0])

    def __repr__(self) -> str:
        return (f"DiagramBranch({self.label!r}, points={len(self)}, scale {self.scale.min():.6g} .. "
                f"{self.scale.max():.6g}, stable points {int(self.stable.sum())}, status={self.status_name!r})")


class BifurcationDiagram(Record):
    """Fig. 14: the forward equilibria against the rudder arm or area scale, by
    continuation through the pitchfork.

    `which` "arm" or "area"; `bounds` (lo, hi) the scales continued over; `branches`
    the `DiagramBranch`es: x0's ("straight") first, then the turns switched onto at its
    branch points (and any other forward equilibrium found at the lower bound);
    `critical` the scale of the first branch point on x0's branch (the pitchfork, where
    G J - H I = 0, `remus_jax.critical_scale`), or None; `critical_state` the equilibrium
    there; `U0` the straight-running speed (m/s). `ok` is true when every branch ended
    on a bound of the scale.
    """

    _DERIVED: ClassVar[tuple] = ("ok",)
    _ORDER: ClassVar[tuple] = ("which", "bounds", "critical", "branches", "ok")

    which: str
    bounds: tuple[float, float]
    branches: tuple[DiagramBranch, ...]
    critical: float | None
    critical_state: np.ndarray | None = result_field(None)
    U0: float = result_field(None)

    @property
    def ok(self) -> bool:
        return all(b.status == Status.p_bound for b in self.branches)

    def __repr__(self) -> str:
        crit = "None" if self.critical is None else f"{self.critical:.12g}"
        return "\n".join([f"BifurcationDiagram(which={self.which!r}, critical={crit}, ok={self.ok}"]
                         + [f"  {b!r}" for b in self.branches]) + ")"


def bifurcation_diagram(
    vehicle: Vehicle,
    thrust,
    which: str = "arm",
    bounds=(0.5, 3.0),
    *,
    ds_max: float = 0.02,
    max_points: int = 400,
) -> BifurcationDiagram:
    """Fig. 14 by continuation: the forward equilibria of `vehicle` (rudders fixed at
    dr = 0) against the rudder arm scale (`which="arm"`: xfin scaled) or area scale
    (`"area"`: Sfin scaled), hull share kept (docs/theory.md, "The rudder split").

    x0 = (U0, 0, 0) is an equilibrium at every scale; its branch is continued from the
    lower bound, its branch points located (the pitchfork where the turns meet x0), and
    the turning branches followed from each by `remus_jax.switch_branch`, which needs no
    second derivative: the REMUS pitchfork is not smooth (the |v|v and |r|r kink at
    v = r = 0, docs/continuation.md, "The REMUS pitchfork is not smooth"). Forward
    equilibria at the lower bound not on those branches (turns whose pitchfork lies
    outside the bounds) are found by `find_equilibria` and continued too. The march is the
    one `spiral_curve` uses.

    **Arguments:**

    - `vehicle`: one `Vehicle`; `thrust`: T (N), > 0.
    - `which`: "arm" or "area".
    - `bounds`: `(lo, hi)`, the scales, 0 < lo < hi (finite).
    - `ds_max`, `max_points`: as for `spiral_curve`.

    **Returns:** a `BifurcationDiagram`; a branch that fails or leaves the forward-running
    box is a status (`DiagramBranch.status`), not an exception.

    **Raises:** `remus_jax.ParameterError` naming the field (`vehicle`, `thrust`, `which`,
    `bounds`, ...).
    """
    check_single(vehicle, "bifurcation_diagram")
    if which not in _FACTORS:
        raise ParameterError("which", 'must be "arm" or "area"', which)
    lo, hi = check_bounds_pair("bounds", bounds, what="rudder scales")
    model, stall = _model_and_stall(vehicle, thrust)
    F = _RESIDUALS[stall]
    args = (vehicle, model.thrust, jnp.asarray(_FACTORS[which]))
    U0 = float(model.U0)
    opts = dict(p_bounds=(lo, hi), x_bounds=_X_BOUNDS, solver=PseudoArclength(max_points=max_points, **_check_steps(ds_max)))
    straight = continuation(F, np.array([1.0, 0.0, 0.0]), lo, args, **opts)
    found = [("straight", straight, None)]
    simple = [bp for bp in straight.branch_points if bp.kind == "simple"]
    for bp in simple:
        found += [(None, b, bp) for b in switch_branch(F, bp, args, **opts)]
    # Turns whose pitchfork is outside the bounds: start from the equilibria at lo.
    others = [e for e in find_equilibria(scaled_rudder(vehicle, **{f"{which}_scale": lo}), model.thrust)
              if e.u > 0 and e.turning_circle is not None]
    for e in others:
        x = e.state / U0
        if not any(len(b) and np.min(np.max(np.abs(b.x - x), axis=1) + np.abs(b.p - lo)) < 1e-6 for _, b, _ in found):
            found.append((None, continuation(F, x, lo, args, **opts), None))
    branches = []
    for label, b, bp in found:
        scale, state, stable = b.p, b.x * U0, b.stable
        if bp is not None:  # a switched branch starts eps away: begin it at its branch point (not stable: F_x singular)
            scale, state, stable = np.append(bp.p, scale), np.vstack([bp.x * U0, state]), np.append(False, stable)
        if label is None:
            r = b.x[:, 2]  # the march's own points (the branch point has r = 0 to rounding)
            label = "starboard" if np.all(r >= 0) else "port" if np.all(r <= 0) else "turn"
        branches.append(DiagramBranch(scale=scale.copy(), state=state, stable=stable.copy(), label=label,
                                      status=b.status, branch=b))
    crit = simple[0] if simple else None
    return BifurcationDiagram(
        which=which, bounds=(lo, hi), branches=tuple(branches),
        critical=None if crit is None else float(crit.p),
        critical_state=None if crit is None else crit.x * U0, U0=U0,
    )
