"""The turning circle from straight running (ship practice; docs/manoeuvres.md, "Turning
circle"): one vehicle or a batch, one rudder angle or several, in one compiled call."""


from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._integrate._methods import Lanes
from .._integrate._status import SUCCESS
from .._misc import pad_to_multiple
from .._results import _map, _plain, result_field
from .._vehicle import Vehicle
from ._history import ManoeuvreResult, Pieces
from ._program import (ABS_HEADING, NOT_SETTLED, SETTLE, SETTLE_RATE, Run, _chunked_program,
                       _polish, _short_program, n_pieces)
from ._setup import _check_chunking, _from_start, _turn_setup, _with_current

__all__ = ["TurningTest", "turning_test"]


def _in_lengths(field: str) -> property:
    """A distance field in body lengths L, as a property."""
    return property(lambda self: getattr(self, field) / self.length,
                    doc=f"`{field}` in body lengths L (`{field} / length`).")


class TurningTest(ManoeuvreResult):
    """Turning circles from straight running at x0 with a rudder step or ramp (ship
    practice; docs/manoeuvres.md, "Turning circle"), as `turning_test` returns them: one
    item, or a batch of shape (n_designs, n_rudders) (or (n_rudders,), or (n_designs,),
    by what was given), every field an array of that shape (numpy; for one item numpy
    scalars). `result[i]` is item (or sub-batch) `i` of every field, pieces included.

    Distances in m (and, as the `_L` properties, in body lengths L): `advance` the
    distance along the original heading and `transfer` the distance across it when the
    heading has changed by 90 deg; `tactical_diameter` the distance across the original
    heading at 180 deg of heading change; `steady_diameter` 2 R of the steady turn (Eq.
    17). `drift_angle` atan2(v, u) of the steady turn (rad, positive to starboard);
    `speed_loss` 1 - sqrt(u^2 + v^2)/U0 of the steady turn (a fraction); `steady_r` its
    yaw rate (rad/s); `time_90`, `time_180` the times the heading change reaches 90 and
    180 deg (s, from the start of the rudder's motion). `rudder` (rad) and `rate_limit`
    (rad/s, `inf`: a step) as run; `length` L (m) and `speed` U0 (m/s); `status` a
    `remus_jax.Status` code (`status_name` its name, `ok` whether it is 0,
    "success"): the steady-turn numbers are NaN unless it is "success", a heading-change
    number NaN where that heading change was not reached. `direction` "port" or
    "starboard", the side of the steady turn (the sign of `steady_r`). `pieces` the
    run's pieces up to 180 deg, for `manoeuvre_history` (None in a current). `drift`
    (..., 2) in a current (None in calm water): the water's displacement (north, east)
    (m) along the path from the start to 180 deg, so the track over the water is the
    ground track less the drift. `to_dict()` gives the fields
    (without `pieces`; the status as its name; `rate_limit` under its JSON key
    `rudder_rate`), the angles also in degrees (`rudder_deg`, `drift_angle_deg`), the
    direction and the `_L` numbers.
    """

    rudder: Any = result_field("rudder", ("rudder_deg", "deg"))
    rate_limit: Any = result_field("rudder_rate")
    advance: Any
    transfer: Any
    tactical_diameter: Any
    steady_diameter: Any
    drift_angle: Any = result_field("drift_angle", ("drift_angle_deg", "deg"))
    speed_loss: Any
    steady_r: Any
    time_90: Any
    time_180: Any
    length: Any
    speed: Any
    status: Any = result_field(status=True)
    pieces: Any = result_field(None, default=None, repr=False)
    drift: Any = result_field(optional=True, default=None)

    _DERIVED = ("direction", "advance_L", "transfer_L", "tactical_diameter_L", "steady_diameter_L")

    @property
    def direction(self):
        """"port" or "starboard" (a nested list for a batch): the side of the steady turn."""
        return _map(lambda r: "starboard" if r > 0 else "port", _plain(self.steady_r))

    advance_L = _in_lengths("advance")
    transfer_L = _in_lengths("transfer")
    tactical_diameter_L = _in_lengths("tactical_diameter")
    steady_diameter_L = _in_lengths("steady_diameter")


def _until_180(run: Run) -> Run:
    """The run's pieces up to 180 deg of heading change (its second target): the settling
    after it integrates the relative state alone, positions frozen, so a history
    (`manoeuvre_history`) goes on from 180 deg with the full state instead."""
    end = np.asarray(run.at_t)[:, 1:2]
    t = np.asarray(run.piece_t)
    keep = t <= end  # the boundaries up to 180 deg (not NaN)
    return run._replace(piece_t=np.where(keep, t, np.nan), piece_y=np.where(keep[..., None], run.piece_y, np.nan),
                        piece_rudder=np.where(keep, run.piece_rudder, np.nan),
                        piece_rate=np.where(keep[:, 1:], run.piece_rate, 0.0))


def turning_test(vehicle: Vehicle, thrust, rudder=None, *, rate_limit=None, settle_time=None, max_time=None,
                 settle_tol: float = 1e-6, method: Lanes | None = None, chunk: int = 1024,
                 devices=None, current=None, start=(0.0, 0.0, 0.0), t0: float = 0.0) -> TurningTest:
    """Turning circles of one vehicle or a batch of designs, at one rudder angle or
    several: one compiled call integrates them all (split across devices), a second
    polishes the steady turns (docs/manoeuvres.md, "Turning circle").

    Each item starts from straight running at x0 = (U0, 0, 0), heading 0 at the origin,
    with the rudder at 0, which then moves to its angle (a step, or at the rate limit);
    the heading change is followed to 90 and 180 deg (each located on the integrator's
    dense output). The steady turn is the relative state settled from there (integrated
    on its own: the relative dynamics do not depend on position), polished by Newton's
    method to the equilibrium at that angle.

    **Arguments:**

    - `vehicle`: one `Vehicle` or a batch (leaves with one leading axis, `stack_vehicles`).
    - `thrust`: T (N), one number or one per design (`remus_jax.thrust_for_speed` for a speed).
    - `rudder`: the rudder angle (rad), one number or a 1-D array of them, nonzero, within
      every design's maximum deflection (`rudder.max_deflection`); positive turns to port
      for stern rudders. Default: the maximum deflection (the smallest of a batch's).
    - `rate_limit`: the rudder's rate limit (rad/s, > 0; `inf` a step); default each
      design's `rudder.rate_limit`.
    - `settle_time`: the longest time from 180 deg of heading change to the steady turn
      (s; default 400 L/U0; the hold ends once the turn has settled).
    - `max_time`: the time allowed for each of 90 and 180 deg (s; default 400 L/U0).
    - `settle_tol`: the hold ends once the relative state changes by less than 0.1
      `settle_tol` U0 per L/U0; it must then be within 10 `settle_tol` U0 of the steady
      turn (default 1e-6).
    - `method`: a `remus_jax.Lanes` (its rtol, atol and max_steps per piece; default
      `remus_jax.Lanes()`).
    - `chunk`: lanes advanced together (a multiple of 8); a larger batch is run in
      chunks, inside the same compiled call, split across `devices` (default: all
      devices; on a CPU one unless `jax_num_cpu_devices` is set), each device running
      its chunks one after another; a batch of one chunk runs on JAX's default device.
      The results do not depend on the chunk or the device count (to rounding; the
      tests compare to 1e-12).
    - `current`: a current (`remus_jax.Current`, `remus_jax.currents`; default None, calm
      water, the results as they always were), the same for every item; each item then
      starts at `start` = (x0, y0, psi0) (m, m, rad; default the origin, heading north)
      at time `t0` (s, the current's time), the heading change measured from psi0. The
      track is the ground track (with Eq. 2's terms where the current has them):
      `advance`, `transfer` and `tactical_diameter` are its distances along and across
      the start's heading, and `drift` the water's displacement along the path to 180
      deg. The steady turn is the relative dynamics' without the current's Eq. 2 terms,
      exact in a steady uniform current (docs/currents.md, "Portraits and manoeuvres in
      a current"); `pieces` is None (no history in a current). An item that stops at a
      refusing grid's edge or on land has the status `left_grid` (19) or `land` (20).

    **Returns:** a `TurningTest` of shape (n_designs, n_rudders): the vehicle's batch
    axis (none for one vehicle), then the rudder's (none for one angle); a status per
    item instead of an exception where the turn is not completed or not settled.

    **Raises:** `remus_jax.ParameterError` naming the field (`vehicle`, `thrust`,
    `rudder`, `rate_limit`, ...).
    """
    setup, rudder, rudders, settle_time, max_time, settle_tol = _turn_setup(
        vehicle, thrust, rudder, rate_limit, method, "turning_test", settle_time, max_time, settle_tol)
    setup = _with_current(setup, current, start, t0)
    chunk, devices = _check_chunking(chunk, devices)
    m = rudders.size
    idx = np.repeat(np.arange(setup.n_designs), m)
    n = idx.size
    chunk = min(int(chunk), -(-n // 8) * 8)
    padded = pad_to_multiple(idx, chunk)
    # The lanes assembled in numpy (concrete: no XLA program per operation).
    model = jax.tree.map(lambda a: a[padded], setup.model)
    dr = pad_to_multiple(np.tile(rudders, setup.n_designs), chunk)
    rates = setup.rate[padded]
    levels = np.stack([np.full(dr.shape, np.pi / 2), np.full(dr.shape, np.pi), np.full(dr.shape, settle_time)],
                      axis=-1)
    no_commands = np.full(levels.shape, np.nan)
    if padded.size == chunk:
        # One chunk: 90 and 180 deg, then the steady turn settled from there, as a short
        # program (the zig-zag's and the pull-out's compiled program serves it too).
        run = _short_program(setup, model, dr, rates, (ABS_HEADING, ABS_HEADING, SETTLE), levels, no_commands,
                             max_time, SETTLE_RATE * settle_tol)
        eq, settled = _polish(model, run.at_y, run.at_rudder, settle_tol)  # every target: the pull-out's shape
        eq, settled, status = np.asarray(eq)[:n, 2], np.asarray(settled)[:n, 2], np.asarray(run.status)[:n]
    else:
        dtype = jnp.result_type(float)
        run = _chunked_program(setup, model, jnp.asarray(dr, dtype), jnp.asarray(rates, dtype), (ABS_HEADING,
                               ABS_HEADING, SETTLE), jnp.asarray(levels, dtype), jnp.asarray(no_commands, dtype),
                               max_time, n_pieces(3, 0, True), chunk, devices, SETTLE_RATE * settle_tol)
        # The steady turn: the settled state (the third target) polished by Newton's method.
        eq, settled = _polish(model, run.at_y[:, 2:3], run.at_rudder[:, 2:3], settle_tol)
        eq, settled, status = np.asarray(eq)[:n, 0], np.asarray(settled)[:n, 0], run.status[:n]
    status = np.where((status == SUCCESS) & ~settled, NOT_SETTLED, status)
    run = _until_180(run)
    at_y = np.asarray(run.at_y)[:n]
    speed = np.hypot(eq[:, 0], eq[:, 1])
    ok = status == SUCCESS
    U0 = setup.U0[idx]
    shape = ((setup.n_designs,) if setup.batched else ()) + np.shape(rudder)
    r = lambda a: np.asarray(a, float).reshape(shape)[()]  # noqa: E731
    steady = lambda a: r(np.where(ok, a, np.nan))  # noqa: E731
    reached = np.asarray(run.at_t)[:n]
    if setup.current is None:
        along, across, drift, pieces = at_y[..., 3], at_y[..., 4], None, Pieces.of(setup, idx, run, n, shape)
    else:  # the ground track in the start's frame, and the water's displacement to 180 deg
        along, across, _ = _from_start(setup, at_y)
        drift, pieces = np.asarray(at_y[:, 1, 6:8], float).reshape(shape + (2,))[()], None
    return TurningTest(
        rudder=r(np.tile(rudders, setup.n_designs)), rate_limit=r(setup.rate[idx]),
        advance=r(along[:, 0]), transfer=r(np.abs(across[:, 0])), tactical_diameter=r(np.abs(across[:, 1])),
        steady_diameter=steady(2 * speed / np.abs(eq[:, 2])), drift_angle=steady(np.arctan2(eq[:, 1], eq[:, 0])),
        speed_loss=steady(1 - speed / U0), steady_r=steady(eq[:, 2]), time_90=r(reached[:, 0]),
        time_180=r(reached[:, 1]), length=r(setup.length[idx]), speed=r(U0),
        status=np.asarray(status).astype(int).reshape(shape)[()], pieces=pieces, drift=drift,
    )
