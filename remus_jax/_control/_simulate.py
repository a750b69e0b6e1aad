"""The closed loop integrated for a batch: `simulate_closed_loop`.

The batch (leading axis n) may vary the initial states, the currents, the vehicles and
the controllers' gains together; what is shared is broadcast (a current's shared leaves,
a gridded field's say, are held once and closed over). Any of the package's
methods integrates it through `AbstractBatchMethod.solve`, the closed loop's vector
field (`closed_loop_field`) given to it like any other (`remus_jax.Lanes`, the default:
every trajectory with its own adaptive Tsit5 step in one structure-of-arrays loop;
`remus_jax.Vmap`: a vmapped `diffrax.diffeqsolve`, any solver, differentiable in reverse
mode through diffrax's checkpointed adjoint; `remus_jax.OneSystem`: the batch as one
system with one step), each with a status per trajectory from the one status table
(`remus_jax.Status`).
"""


from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._current import CalmWater, Current, CurrentPath, as_current
from .._current_batch import CurrentBatch, LaneCurrent, batch_of, item_ndim, split
from .._errors import ParameterError
from .._integrate._methods import AbstractBatchMethod, Lanes, check_method
from .._misc import pad_to_multiple, pad_tree_to_multiple
from .._validate import batch_shape, check_vehicle, concrete, float_array, show
from .._model import compile_checked
from .._vehicle import Vehicle
from ._controllers import (
    COST_CROSS_TRACK,
    COST_HEADING,
    COST_RUDDER,
    COST_VARIATION,
    INTEGRAL,
    LOS_INTEGRAL,
    RUDDER,
    AbstractController,
    closed_loop_components,
    controller_batch_shape,
    controller_outputs,
)

__all__ = ["ClosedLoopResult", "simulate_closed_loop", "closed_loop_solve"]


class ClosedLoopResult(eqx.Module):
    """What `simulate_closed_loop` returns (jax arrays; n trajectories, m save times).

    - `ts` (m,): the save times (s).
    - `states` (n, m, 6): the vehicle's states (u_r, v_r, r, x, y, psi).
    - `rudder` (n, m): the rudder angle delta (rad), the actuator's state.
    - `command` (n, m): the rudder command saturated at the maximum deflection (rad).
    - `integral` (n, m): the heading PID's integral term (rad of rudder).
    - `los_integral` (n, m): the integral LOS state (s; 0 for other controllers).
    - `heading_error` (n, m): wrap(psi - psi_d) (rad), psi_d the autopilot's set heading
      or the line of sight's.
    - `cross_track` (n, m): the cross-track error (m, positive to starboard) from the
      LOS path, or for a heading autopilot from the line through the start along the
      set heading.
    - `cross_track_sq`, `heading_error_sq`, `rudder_sq` (n,): the integrals from 0 to t1
      of the cross-track error squared (m^2 s), the heading error squared and the rudder
      angle squared (rad^2 s), and `rudder_variation` (n,) the rudder's total variation,
      the integral of |delta'| (rad): integrated with the trajectory, so exact to the
      tolerance whatever the save times, and differentiable (`cross_track_rms`,
      `heading_error_rms`, `rudder_rms` divide by `t1`).
    - `t1` (s): the end time.
    - `final` (n, 13): the closed loop's state at t1 (`remus_jax._control` order).
    - `status` (n,): per trajectory, `remus_jax.Status`.
    """

    ts: Any
    states: Any
    rudder: Any
    command: Any
    integral: Any
    los_integral: Any
    heading_error: Any
    cross_track: Any
    cross_track_sq: Any
    heading_error_sq: Any
    rudder_sq: Any
    rudder_variation: Any
    t1: Any
    final: Any
    status: Any

    @property
    def ok(self):
        return self.status == 0

    @property
    def cross_track_rms(self):
        """The root mean square cross-track error over [0, t1] (m), (n,)."""
        return jnp.sqrt(self.cross_track_sq / self.t1)

    @property
    def heading_error_rms(self):
        """The root mean square heading error over [0, t1] (rad), (n,)."""
        return jnp.sqrt(self.heading_error_sq / self.t1)

    @property
    def rudder_rms(self):
        """The root mean square rudder angle over [0, t1] (rad), (n,)."""
        return jnp.sqrt(self.rudder_sq / self.t1)


def closed_loop_field(t, y, a):
    """The closed loop's vector field on components (`closed_loop_components`), its
    arguments `a` a dict of the model, controller, current, rudder limits and start."""
    return closed_loop_components(a["model"], a["controller"], t, y, a["current"], a["limit"], a["rate"],
                                  a["start"][..., 0], a["start"][..., 1])


def _kinks(a):
    return a["current"].step_ts()


def closed_loop_solve(method, model, controller, y0, grid, current, limit, rate, start, bound, current_axes=None):
    """The traceable core of `simulate_closed_loop`: the batch `y0` (n, 13) integrated from
    0 to `grid[-1]` = t1 by `method.solve`, saved at the times `grid` (m,), every leaf of
    `model`, `controller`, `current`, `limit`, `rate` (n,) and `start` (n, 2) one per
    trajectory (`grid` holds a `CurrentPath`'s nodes for a method that does not step onto
    them). With `current_axes` (the `jax.vmap` axes of any current, `batch_of`) only the
    current's leaves marked 0 are one per trajectory; the others are shared, held once,
    and the current is evaluated one trajectory at a time (`LaneCurrent`).

    **Returns:** `(saved (n, m, 13), final (n, 13), status (n,))`. With a method that
    `supports_reverse_mode` (`Vmap`) it is differentiable in every floating leaf of
    `model`, `controller`, `y0` and `current`, through diffrax's
    `RecursiveCheckpointAdjoint`.
    """
    field, kinks = closed_loop_field, _kinks
    if current_axes is not None:
        field, kinks, current = _any_current_field(current, current_axes)
    args = {"model": model, "controller": controller, "current": current, "limit": limit, "rate": rate,
            "start": start}
    # t1 traced (grid[-1]): one compiled program serves every horizon.
    sol = method.solve(field, y0, 0.0, grid[-1], args, ts=grid, components=tuple(range(y0.shape[1])),
                       bound=bound, step_ts=kinks if method.supports_current_path else None)
    return sol.saved, sol.final, sol.status


def _any_current_field(current, axes):
    """The closed loop's field and kinks for any current (`closed_loop_solve` with
    `current_axes`): the batched leaves travel with the trajectories (the method's
    arguments), the shared ones are closed over, held once.
    **Returns:** `(field, kinks, batched)`."""
    batched, shared = split(current, axes)
    if not jax.tree.leaves(batched):
        # one current for every trajectory: evaluated on the batch's arrays as it is
        return (lambda t, y, a: closed_loop_field(t, y, {**a, "current": shared}),
                lambda a: shared.step_ts(), batched)
    rank = item_ndim(current, axes)

    def field(t, y, a):
        return closed_loop_field(t, y, {**a, "current": LaneCurrent(eqx.combine(a["current"], shared), axes, rank)})

    return field, lambda a: eqx.combine(a["current"], shared).step_ts(), batched


_solve_jit = eqx.filter_jit(closed_loop_solve)


def _size(shape, field, n):
    """Merge a leading batch size: shape () or (k,)."""
    if len(shape) == 0:
        return n
    if len(shape) != 1:
        raise ParameterError(field, "a batch has one leading axis", tuple(shape))
    k = int(shape[0])
    if n is not None and k != n and n != 1 and k != 1:
        raise ParameterError(field, f"its batch of {k} does not match the batch of {n} of the other inputs",
                             tuple(shape))
    return k if n is None or n == 1 else n


def _current_shape(current):
    if isinstance(current, Current):
        return tuple(np.shape(current.speed))
    if isinstance(current, CurrentPath):
        return tuple(np.shape(current.cx))[:-1]
    return ()


def _broadcast_tree(tree, n):
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), tree)


def _nodes(current, axes=None):
    """A CurrentPath's nodes (where its velocity has kinks), concrete, or None; for any
    other current (`axes` given) the kinks of a current shared by every trajectory, when
    concrete (a batch's own kinks, or traced ones, are stepped across)."""
    if axes is not None and jax.tree.leaves(split(current, axes)[0]):
        return None
    nodes = current.step_ts()
    if nodes is None:
        return None
    v = concrete(nodes)
    if v is None:
        if axes is not None:
            return None
        raise ParameterError("current", "a traced CurrentPath needs Vmap(), which steps onto its nodes itself")
    return np.asarray(v, dtype=float).reshape(-1)


def closed_loop_current(current, field: str = "current"):
    """The closed loop's `current` argument checked at the edge: None, any current, or a
    batch of currents (`remus_jax.currents.stack`, or a current whose `batch_axes` mark
    leaves one per trajectory; docs/currents.md, "Monte Carlo and the closed loop in a
    current").

    **Returns:** `(current, axes, shape)`: `axes` None for calm water, a `Current` and a
    `CurrentPath` (batched leaf by leaf, as they always were), else the current's `jax.vmap`
    axes (`batch_of`); `shape` () or (n,), the current's batch shape."""
    if not isinstance(current, CurrentBatch):
        current = as_current(current)
        if isinstance(current, (CalmWater, Current, CurrentPath)):
            return current, None, _current_shape(current)
    current, axes, n = batch_of(current, field)
    as_current(current)  # a sum that mixes a plain CurrentPath with Eq. 2 terms is refused
    return current, axes, () if n is None else (n,)


def check_horizon(t1) -> float:
    """The horizon `t1` (s) as a float: a finite number > 0 (the closed loop's and the co-design's)."""
    try:
        t1 = float(t1)
    except (TypeError, ValueError):
        raise ParameterError("t1", "must be a number of seconds > 0", type(t1).__name__) from None
    if not (np.isfinite(t1) and t1 > 0):
        raise ParameterError("t1", "must be > 0 (s) and finite", t1)
    return t1


def _save_grid(t1, ts, nodes=None):
    t1 = check_horizon(t1)
    if ts is None:
        ts = np.linspace(0.0, t1, 201)
    try:
        ts = np.asarray(ts, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("ts", "must be save times in s") from None
    if ts.ndim != 1 or ts.size < 1 or not np.all(np.isfinite(ts)):
        raise ParameterError("ts", "must be a finite 1-D array of save times (s)", ts.shape)
    if np.any(np.diff(ts) <= 0):
        raise ParameterError("ts", "must be strictly increasing")
    if ts[0] < 0 or ts[-1] > t1:
        raise ParameterError("ts", f"must lie within [0, t1] = [0, {t1:g}] s", (float(ts[0]), float(ts[-1])))
    # The integration runs from 0 to t1, saving on the grid; the result keeps `ts`.
    extra = [] if nodes is None else nodes[(nodes > 0) & (nodes < t1)]
    grid = np.unique(np.concatenate([[0.0], ts, extra, [t1]]))
    keep = np.searchsorted(grid, ts)
    return t1, ts, grid, keep


def simulate_closed_loop(
    vehicle: Vehicle,
    thrust,
    controller: AbstractController,
    y0,
    t1,
    *,
    ts=None,
    current=None,
    method: AbstractBatchMethod | str | None = None,
    bound=None,
) -> ClosedLoopResult:
    """A batch of closed-loop trajectories: the vehicle under a heading autopilot or line
    of sight (docs/control.md), from 0 to `t1`.

    **Arguments:**

    - `vehicle`, `thrust` (N, > 0): the model; the vehicle's `rudder.max_deflection` and
      `rudder.rate_limit` bound the rudder.
    - `controller`: a `remus_jax.HeadingAutopilot` or `remus_jax.LineOfSight`.
    - `y0`: initial vehicle state(s) (6,) or (n, 6) = (u_r, v_r, r, x, y, psi); the rudder
      and the controller's integrals start at 0.
    - `t1` (s, > 0): the end time.
    - `ts`: save times (s), increasing, within [0, t1] (default 201 times from 0 to t1).
    - `current`: any current (`remus_jax.Current`, `CurrentPath`, a current of
      `remus_jax.currents`, with its Eq. 2 terms), shared or one per trajectory (leading
      axis n): a `Current` or `CurrentPath` of batched leaves, `remus_jax.currents.stack`
      of n currents, or a `remus_jax.currents.PerturbedCurrent` of per-trajectory offsets
      over one field (docs/currents.md, "Monte Carlo and the closed loop in a current");
      None: calm water. (The lanes step onto a `CurrentPath`'s nodes, and a shared
      field's time nodes: they join the integration's grid.)
    - `method`: `remus_jax.Lanes()` (default), `remus_jax.Vmap()` (diffrax; the one to
      differentiate through) or `remus_jax.OneSystem()`, or their names; the tolerances
      are the method's.
    - `bound`: trajectories whose velocities leave it (m/s, rad/s; default 100 U0) are
      stopped with status 4.

    The batch size n is the common leading size of `y0`, the vehicle (a batch from
    `remus_jax.stack_vehicles`), `thrust`, the controller's fields and the current;
    inputs without a batch axis are shared.

    **Returns:** a `ClosedLoopResult` (jax arrays).

    Traceable: inside `jax.grad` (with `Vmap`) the checks on traced values are skipped,
    so a cost of the result can be differentiated with respect to the vehicle (for
    example `remus_jax.scale_rudder`'s factors), the gains and the initial states.
    """
    check_vehicle(vehicle, "simulate_closed_loop")
    if not isinstance(controller, AbstractController):
        raise ParameterError("controller", "must be a remus_jax.HeadingAutopilot or remus_jax.LineOfSight",
                             type(controller).__name__)
    current, axes, cshape = closed_loop_current(current)
    method = check_method(Lanes() if method is None else method)
    # A method that does not step onto a CurrentPath's nodes steps onto them as onto save
    # times (they join the grid); so onto a shared field's time nodes.
    _, ts, grid, keep = _save_grid(t1, ts, None if method.supports_current_path else _nodes(current, axes))

    y = concrete(y0)
    if y is not None:
        try:
            y = np.asarray(y, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("y0", "must be an array of numbers") from None
        if y.ndim not in (1, 2) or y.shape[-1] != 6:
            raise ParameterError("y0", "must have shape (6,) or (n, 6): (u_r, v_r, r, x, y, psi)", y.shape)
        if not np.all(np.isfinite(y)):
            raise ParameterError("y0", "must be finite")
    y0 = float_array(y0)
    if y0.ndim not in (1, 2) or y0.shape[-1] != 6:
        raise ParameterError("y0", "must have shape (6,) or (n, 6): (u_r, v_r, r, x, y, psi)", tuple(y0.shape))

    n = None
    n = _size(y0.shape[:-1], "y0", n)
    n = _size(batch_shape(vehicle), "vehicle", n)
    n = _size(np.shape(thrust), "thrust", n)
    n = _size(controller_batch_shape(controller), "controller", n)
    n = _size(cshape, "current", n)
    n = 1 if n is None else n
    if cshape and cshape[0] != n:
        raise ParameterError("current", f"a batch of currents must have one per trajectory ({n})", cshape)

    model = compile_checked(vehicle, thrust)
    b = 100.0 * jnp.max(model.U0) if bound is None else float_array(bound)
    bv = concrete(b)
    if bv is not None and not (np.isfinite(bv) and bv > 0):
        raise ParameterError("bound", "must be > 0", show(bv))
    model, controller, current, limit, rate, y0_full, start = _prepare(
        model, controller, vehicle.rudder.max_deflection, vehicle.rudder.rate_limit, current, y0, n,
        method.batch_multiple, bool(cshape), axes)
    saved, final, status = _solve_jit(method, model, controller, y0_full, float_array(grid), current, limit, rate,
                                      start, b, axes)
    status = _grid_statuses(current, axes, float_array(grid), saved, final, status)
    return _finish(controller, limit, y0_full, saved, final, status, float_array(ts), float_array(grid[-1]),
                   jnp.asarray(keep), n)


def _grid_statuses(current, axes, grid, saved, final, status):
    """Each trajectory's status with the gridded fields' edge rule
    (`remus_jax.currents.grid_status` on its saved path, as the Monte Carlo's): `land` or
    `left_grid` where a trajectory that the field's NaN stopped met land or left a refusing
    grid. A current without grids leaves the statuses as they are (no program)."""
    from .._flows import GriddedCurrent

    if not any(isinstance(x, GriddedCurrent) for x in
               jax.tree.leaves(current, is_leaf=lambda x: isinstance(x, GriddedCurrent))):
        return status
    return _grid_statuses_jit(current, axes, grid, saved, final, status)


@eqx.filter_jit
def _grid_statuses_jit(current, axes, grid, saved, final, status):
    from .._flows_io import grid_status

    return jax.vmap(grid_status, in_axes=(axes, None, 0, 0, 0))(current, grid, saved[..., 3:5], final,
                                                               status).astype(status.dtype)


@eqx.filter_jit
def _prepare(model, controller, limit, rate, current, y0, n: int, k: int, batched_current: bool, axes=None):
    """Every input one per trajectory (n), padded to a multiple of `k` (copies of the last
    trajectory, dropped at the end), the method's `batch_multiple`: for the lanes k = 8, so
    that batches of 1 to 8 share a compiled program (they pad so anyway); Vmap is not
    padded (a gradient would pay for the copies). One compiled call instead of dozens of
    eager ones.
    **Returns:** `(model, controller, current, limit, rate, y0 (n_pad, 13), start (n_pad, 2))`."""
    pad = lambda tree: pad_tree_to_multiple(_broadcast_tree(tree, n), k)  # noqa: E731
    model, controller, limit, rate = pad(model), pad(controller), pad(limit), pad(rate)
    m = model.U0.shape[0]
    if axes is not None:  # any current: its batched leaves padded, its shared ones held once
        batched, shared = split(current, axes)
        current = eqx.combine(pad_tree_to_multiple(batched, k), shared)
    elif batched_current:
        current = pad_tree_to_multiple(current, k) if isinstance(current, Current) else _pad_path(current, k)
    # `AbstractBatchMethod.solve` takes every leaf of its arguments one per trajectory
    # (any other current: those of its batched leaves, the rest closed over).
    if isinstance(current, CurrentPath) and axes is None:
        k_nodes = current.cx.shape[-1]
        current = CurrentPath(t0=jnp.broadcast_to(current.t0, (m,)), dt=jnp.broadcast_to(current.dt, (m,)),
                              cx=jnp.broadcast_to(current.cx, (m, k_nodes)),
                              cy=jnp.broadcast_to(current.cy, (m, k_nodes)), eq2=current.eq2)
    elif axes is None:
        current = jax.tree.map(lambda a: jnp.broadcast_to(a, (m,)), current)
    y0 = pad_to_multiple(jnp.broadcast_to(y0, (n, 6)), k)
    y0_full = controller.initial_state(y0)
    return model, controller, current, limit, rate, y0_full, y0[:, 3:5]


@eqx.filter_jit
def _finish(controller, limit, y0, saved, final, status, ts, t1, keep, n: int) -> ClosedLoopResult:
    """The padding dropped, the saves at `ts` kept, the controller's outputs computed."""
    saved = saved[:n][:, keep]
    controller, limit, start = jax.tree.map(lambda a: a[:n], (controller, limit, y0[:, 3:5]))
    e, cross, command = jax.vmap(lambda c, s, lim, st: controller_outputs(c, s, lim, st[0], st[1]))(
        controller, saved, limit, start)
    final = final[:n]
    return ClosedLoopResult(ts=ts, states=saved[..., :6], rudder=saved[..., RUDDER], command=command,
                            integral=saved[..., INTEGRAL], los_integral=saved[..., LOS_INTEGRAL], heading_error=e,
                            cross_track=cross, cross_track_sq=final[:, COST_CROSS_TRACK],
                            heading_error_sq=final[:, COST_HEADING], rudder_sq=final[:, COST_RUDDER],
                            rudder_variation=final[:, COST_VARIATION], t1=t1, final=final, status=status[:n])


def _pad_path(path: CurrentPath, k: int) -> CurrentPath:
    """A CurrentPath of one path per trajectory, padded with its own last path."""
    return eqx.tree_at(lambda p: (p.cx, p.cy), path, (pad_to_multiple(path.cx, k), pad_to_multiple(path.cy, k)))
