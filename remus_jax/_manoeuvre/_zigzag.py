"""The zig-zag test (ship practice; docs/manoeuvres.md, "Zig-zag"): one vehicle or a batch,
one (rudder, heading) pair or several, in one compiled call; the switching memory is the
program's position."""


import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._integrate._methods import Lanes
from .._integrate._status import SUCCESS
from .._misc import pad_to_multiple
from .._validate import check
from .._results import result_field
from .._vehicle import Vehicle
from ._history import ManoeuvreResult, Pieces
from ._program import (_SHORT_PIECES, HEADING, YAW_EXTREMUM, _chunked_program,
                       _short_program)
from ._setup import _check_angles, _check_chunking, _from_start, _lanes_of, _setup, _times, _with_current

__all__ = ["ZigZagTest", "zigzag_test"]


class ZigZagTest(ManoeuvreResult):
    """Zig-zag tests (ship practice: a `rudder`/`heading` test, 10/10 by default;
    docs/manoeuvres.md, "Zig-zag"), as `zigzag_test` returns them: one item, or a batch
    of shape (n_designs, n_angles) (or (n_angles,), or (n_designs,), by what was given),
    every field an array with that leading shape (numpy; for one item numpy scalars).
    `result[i]` is item (or sub-batch) `i` of every field, pieces included.

    From straight running the rudder is put to `rudder` (rad; positive: to port for
    stern rudders); each time the heading change reaches `heading` (rad) on the side the
    rudder turns the vehicle to, the rudder is reversed. `first_overshoot`,
    `second_overshoot` (rad): how far the heading goes beyond `heading` after the first
    and second reversal (at its extremum, r = 0); `period` (s): from the first reversal
    to the third (one full cycle); `switch_times` (..., 3) (s) the three reversals;
    `extremum_times` (..., 2) (s) the two extrema; `time_to_first_switch` (s).
    `rate_limit` (rad/s, `inf`: a step) as run; `length` L (m), `speed` U0 (m/s);
    `status` a `remus_jax.Status` code (`status_name` its name, `ok` whether it is
    0, "success"; the numbers are NaN unless it is). `pieces` holds the run's pieces
    (`manoeuvre_history`, `fit_nomoto`; None in a current); `drift` (..., 2) in a current
    (None in calm water) the water's displacement (north, east) (m) along the path from
    the start to the third reversal. `name` is "rudder/heading" in degrees
    ("10/10"); `to_dict()` the fields (without `pieces`; the status as its name), the
    angles in degrees (`rudder_deg`, `heading_deg`, `first_overshoot_deg`,
    `second_overshoot_deg`; the rate limit under its JSON keys `rudder_rate`, rad/s, and
    `rudder_rate_deg_per_s`), the times in s with `_s` (`period_s`,
    `time_to_first_switch_s`, `switch_times_s`, `extremum_times_s`), then `length`,
    `speed` and `status`.
    """

    rudder: Any = result_field(("rudder_deg", "deg"))
    heading: Any = result_field(("heading_deg", "deg"))
    rate_limit: Any = result_field("rudder_rate", ("rudder_rate_deg_per_s", "deg"))
    first_overshoot: Any = result_field(("first_overshoot_deg", "deg"))
    second_overshoot: Any = result_field(("second_overshoot_deg", "deg"))
    period: Any = result_field("period_s")
    time_to_first_switch: Any = result_field("time_to_first_switch_s")
    switch_times: Any = result_field("switch_times_s")
    extremum_times: Any = result_field("extremum_times_s")
    length: Any
    speed: Any
    status: Any = result_field(status=True)
    pieces: Any = result_field(None, default=None, repr=False)
    drift: Any = result_field(optional=True, default=None)

    @property
    def name(self):
        """"rudder/heading" in degrees ("10/10"; a list for a batch)."""
        def one(a, b):
            return f"{math.degrees(a):g}/{math.degrees(b):g}"

        if np.ndim(self.rudder) == 0:
            return one(float(self.rudder), float(self.heading))
        return np.vectorize(one, otypes=[object])(self.rudder, self.heading).tolist()


def zigzag_test(vehicle: Vehicle, thrust, rudder=math.radians(10.0), heading=None, *, rate_limit=None,
                max_time=None, method: Lanes | None = None, chunk: int = 1024, devices=None, current=None,
                start=(0.0, 0.0, 0.0), t0: float = 0.0) -> ZigZagTest:
    """Zig-zag tests of one vehicle or a batch of designs, at one (rudder, heading) pair or
    several, in one compiled call (docs/manoeuvres.md, "Zig-zag").

    **Arguments:**

    - `vehicle`: one `Vehicle` or a batch (leaves with one leading axis, `stack_vehicles`).
    - `thrust`: T (N), one number or one per design.
    - `rudder`: the rudder angle (rad), one number or a 1-D array of them, nonzero,
      within the maximum deflection; default 10 deg.
    - `heading`: the heading change at which the rudder is reversed (rad, in (0, 90
      deg)), one per rudder angle (or one for all); default |`rudder`|, so 10/10 by
      default (20/20, ... for other angles).
    - `rate_limit`: the rudder's rate limit (rad/s, > 0); default each design's
      `rudder.rate_limit`.
    - `max_time`: the time allowed for each reversal and each extremum (s; default 400 L/U0).
    - `method`: a `remus_jax.Lanes` (default `remus_jax.Lanes()`).
    - `chunk`, `devices`: as for `turning_test` (a batch larger than one chunk runs in
      chunks split across the devices; the same numbers).
    - `current`, `start`, `t0`: a current for every item (default None, calm water, the
      results as they always were), each item starting at `start` = (x0, y0, psi0) (m,
      m, rad) at time `t0` (s), the heading change measured from psi0, as for
      `turning_test`; `drift` is then the water's displacement along the path to the
      third reversal (docs/currents.md, "Portraits and manoeuvres in a current").

    **Returns:** a `ZigZagTest` of shape (n_designs, n_angles): the vehicle's batch axis
    (none for one vehicle), then the rudder's (none for one angle); its `pieces` feed
    `manoeuvre_history` and `fit_nomoto`. A status per item ("not_reached" where the
    vehicle never reaches the heading or never checks its yaw) instead of an exception.

    **Raises:** `remus_jax.ParameterError` naming the field (`vehicle`, `thrust`,
    `rudder`, `heading`, ...).
    """
    setup = _setup(vehicle, thrust, rate_limit, method, "zigzag_test")
    rudders = _check_angles("rudder", rudder, setup, what="zig-zag rudder angle")
    if heading is None:
        headings = np.abs(rudders)
    else:
        check("heading", heading, "must be in (0, 90 deg) (rad)", lambda v: (v > 0) & (v < np.pi / 2))
        try:
            headings = np.broadcast_to(np.asarray(heading, float), rudders.shape)
        except ValueError:
            raise ParameterError("heading", "must be one heading per rudder angle", np.shape(heading)) from None
    if np.any(setup.Q == 0):
        raise ParameterError("vehicle", "the rudder exerts no yaw moment (Q = 0: no rudder area, or no arm)")
    setup = _with_current(setup, current, start, t0)
    _, max_time = _times(setup, None, max_time)
    chunk, devices = _check_chunking(chunk, devices)
    m = rudders.size
    model, idx, n, padded = _lanes_of(setup, m)
    # The lanes assembled in numpy (concrete: no XLA program per operation).
    tile = lambda a: pad_to_multiple(np.tile(np.asarray(a, float), setup.n_designs), 8)  # noqa: E731
    dr, hd = tile(rudders), tile(headings)
    # The side the first rudder turns the vehicle to: the sign of its yaw acceleration Q dr.
    sides = np.sign(setup.Q[padded] * dr)
    rates = setup.rate[padded]
    nan, zero = np.full_like(dr, np.nan), np.zeros_like(dr)
    # Rudder to +rudder; at +-heading (the side the rudder turns the vehicle to, then the
    # other) the rudder is reversed; between reversals the heading's extremum (r = 0).
    levels = np.stack([sides * hd, zero, -sides * hd, zero, sides * hd], axis=-1)
    commands = np.stack([-dr, nan, dr, nan, -dr], axis=-1)
    kinds = (HEADING, YAW_EXTREMUM, HEADING, YAW_EXTREMUM, HEADING)
    if padded.size <= chunk:  # the short program, compiled once for the zig-zag and the pull-out
        run = _short_program(setup, model, dr, rates, kinds, levels, commands, max_time)
    else:
        dtype = jnp.result_type(float)
        run = _chunked_program(setup, model, *(jnp.asarray(a, dtype) for a in (dr, rates)), kinds,
                               *(jnp.asarray(a, dtype) for a in (levels, commands)), max_time, _SHORT_PIECES, chunk,
                               devices)
    at_t, at_y = np.asarray(run.at_t)[:n], np.asarray(run.at_y)[:n]
    side, hdn = np.asarray(sides)[:n], np.asarray(hd)[:n]
    status = np.asarray(run.status)[:n]
    ok = status == SUCCESS
    shape = ((setup.n_designs,) if setup.batched else ()) + np.shape(rudder)
    each = lambda a: np.asarray(a).reshape(shape + np.shape(a)[1:])[()]  # noqa: E731
    r = lambda a: each(np.where(ok.reshape(-1, *([1] * (np.ndim(a) - 1))), a, np.nan))  # noqa: E731
    if setup.current is None:
        psi, drift, pieces = at_y[..., 5], None, Pieces.of(setup, idx, run, n, shape)
    else:  # the heading change from the start's; the water's displacement to the third reversal
        psi, drift, pieces = _from_start(setup, at_y)[2], r(at_y[:, 4, 6:8]), None
    return ZigZagTest(
        rudder=each(np.tile(rudders, setup.n_designs)), heading=each(np.tile(headings, setup.n_designs)),
        rate_limit=each(setup.rate[idx]),
        first_overshoot=r(side * psi[:, 1] - hdn), second_overshoot=r(-side * psi[:, 3] - hdn),
        period=r(at_t[:, 4] - at_t[:, 0]), time_to_first_switch=r(at_t[:, 0]),
        switch_times=r(at_t[:, [0, 2, 4]]), extremum_times=r(at_t[:, [1, 3]]),
        length=each(setup.length[idx]), speed=each(setup.U0[idx]),
        status=each(status.astype(int)), pieces=pieces, drift=drift,
    )
