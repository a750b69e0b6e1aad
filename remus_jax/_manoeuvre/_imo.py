"""The IMO MSC.137(76) manoeuvring standards, used by analogy for an AUV: a pass/fail table
(docs/manoeuvres.md, "IMO MSC.137(76), by analogy")."""


import math
from typing import ClassVar

import numpy as np

from .._errors import ParameterError
from .._results import Result
from ._history import check_single_test, manoeuvre_history
from ._turning_circle import TurningTest
from ._zigzag import ZigZagTest

__all__ = ["Criterion", "imo_criteria", "overshoot_limits", "distance_travelled"]


class Criterion(Result):
    """One line of the manoeuvring standards (`imo_criteria`), an equinox Module: `name`,
    the `value` and its `limit` (in `unit`: "L" body lengths or "deg"), whether it
    `passed` (value <= limit; None, with `value` None: not computed, with the reason in
    `note`); `note` says what the line was computed from. `to_dict()` gives the fields
    (`remus_jax._results.Result`)."""

    _SHAPE_FIELD: ClassVar[str] = "limit"

    name: str
    value: float | None
    limit: float
    unit: str
    passed: bool | None
    note: str = ""


def overshoot_limits(length_over_speed: float) -> tuple[float, float]:
    """IMO MSC.137(76) 5.3.3 limits (deg) on the first and second overshoot of the
    10/10 zig-zag for L/U (s): 10 and 25 below 10 s, 20 and 40 from 30 s, and
    5 + L/U/2 and 17.5 + 0.75 L/U in between."""
    lu = float(length_over_speed)
    if lu < 10:
        return 10.0, 25.0
    if lu >= 30:
        return 20.0, 40.0
    return 5.0 + 0.5 * lu, 17.5 + 0.75 * lu


def distance_travelled(test, t1: float, n_per_piece: int = 201) -> float:
    """The distance (m) a manoeuvre's vehicle has travelled along its track from t = 0 to
    `t1` (s): the integral of its speed sqrt(u^2 + v^2) (calm water: through the water and
    over ground alike) over its history (`manoeuvre_history`), by Simpson's rule on each
    piece, where the motion is smooth (`n_per_piece` odd)."""
    n = int(n_per_piece) | 1
    t, y, _ = manoeuvre_history(test, n, t1=t1)
    t, speed = t.reshape(-1, n), np.hypot(y[:, 0], y[:, 1]).reshape(-1, n)
    h = (t[:, -1] - t[:, 0]) / (n - 1)
    w = np.ones(n)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return float(np.sum(h / 3 * (speed @ w)))


def imo_criteria(turning: TurningTest, zigzag10: ZigZagTest | None = None,
                 zigzag20: ZigZagTest | None = None) -> list[Criterion]:
    """The IMO MSC.137(76) manoeuvring standards for ships, used by analogy for an AUV:

    - turning ability: advance <= 4.5 L and tactical diameter <= 5 L (`turning`, the
      turning circle at the maximum deflection);
    - initial turning ability: with 10 deg of rudder, no more than 2.5 L travelled
      (along the track, `distance_travelled`) by the time the heading has changed by 10
      deg: the first leg of the 10/10 zig-zag, up to its first reversal (`zigzag10`);
    - yaw checking and course keeping: the 10/10 zig-zag's first and second overshoot
      within the limits for L/U (`overshoot_limits`) and the 20/20's first overshoot
      <= 25 deg (`zigzag20`; pass None when 20 deg exceeds the maximum deflection);
    - stopping ability (track reach of a full astern stop <= 15 L): not modelled. The
      thrust T is a constant of the model, with no propeller dynamics and no reversed
      propeller, so a crash stop cannot be simulated; its line is always "not computed".

    See docs/manoeuvres.md, "IMO MSC.137(76), by analogy".

    **Arguments:**

    - `turning`: a `TurningTest` (`turning_test`; at the maximum deflection, its
      default). Its lines are not computed unless its status is "success".
    - `zigzag10`: the 10/10 zig-zag, a `ZigZagTest` (`zigzag_test`'s default), or None:
      its three lines not computed. The initial-turning line needs exactly 10/10 (and the
      test's pieces); the overshoot lines take the zig-zag given.
    - `zigzag20`: the 20/20 zig-zag, or None (default): its line not computed.

    **Returns:** a list of seven `Criterion`, in the order above (advance, tactical
    diameter, initial turning, the 10/10 first and second overshoots, the 20/20 first
    overshoot, stopping); `passed` None where not computed, with the reason in `note`.

    **Raises:** `remus_jax.ParameterError` naming `turning`, `zigzag10` or `zigzag20`
    where it is not one item of its kind (a batch: index it, `result[i]`).
    """
    for field, test, kind in (("turning", turning, TurningTest), ("zigzag10", zigzag10, ZigZagTest),
                              ("zigzag20", zigzag20, ZigZagTest)):
        if test is not None or field == "turning":
            if not isinstance(test, kind):
                raise ParameterError(field, f"must be a {kind.__name__}", type(test).__name__)
            check_single_test(test, field, f"a {kind.__name__}")
    L, U = turning.length, turning.speed
    out = []

    def line(name, value, limit, unit, ok_status, note=""):
        if value is None or not ok_status or not np.isfinite(value):
            out.append(Criterion(name, None, limit, unit, None, note or "not computed"))
        else:
            out.append(Criterion(name, float(value), limit, unit, bool(value <= limit), note))

    tc_ok = bool(turning.ok)
    line("advance", turning.advance_L, 4.5, "L", tc_ok, f"turning circle at {math.degrees(turning.rudder):g} deg")
    line("tactical diameter", turning.tactical_diameter_L, 5.0, "L", tc_ok,
         f"turning circle at {math.degrees(turning.rudder):g} deg")
    first, second = overshoot_limits(L / U)
    z_ok = zigzag10 is not None and bool(zigzag10.ok)
    ten = z_ok and all(abs(abs(math.degrees(a)) - 10.0) < 1e-9 for a in (zigzag10.rudder, zigzag10.heading))
    reach = distance_travelled(zigzag10, zigzag10.time_to_first_switch) / L if ten else None
    line("initial turning (10 deg rudder)", reach, 2.5, "L", ten,
         "distance travelled until the heading has changed by 10 deg" if ten else
         "not computed (needs a completed 10/10 zig-zag)")
    f1 = None if zigzag10 is None else math.degrees(zigzag10.first_overshoot)
    f2 = None if zigzag10 is None else math.degrees(zigzag10.second_overshoot)
    line("10/10 zig-zag first overshoot", f1, first, "deg", z_ok, f"L/U = {L / U:.3g} s")
    line("10/10 zig-zag second overshoot", f2, second, "deg", z_ok, f"L/U = {L / U:.3g} s")
    z2 = zigzag20 is not None and bool(zigzag20.ok)
    line("20/20 zig-zag first overshoot", None if zigzag20 is None else math.degrees(zigzag20.first_overshoot),
         25.0, "deg", z2, "" if zigzag20 is not None else "not computed (20 deg exceeds the maximum deflection)")
    line("stopping (track reach)", None, 15.0, "L", False,
         "not modelled: constant thrust, no propeller dynamics (no crash stop)")
    return out
