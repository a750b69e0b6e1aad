"""The actuator: the rudder angle on one piece of a manoeuvre (docs/manoeuvres.md, "The
rudder: an actuator and a program")."""

from __future__ import annotations

from typing import Any

import equinox as eqx

__all__ = ["RudderRamp"]


class RudderRamp(eqx.Module):
    """The rudder angle of an ideal rate-limited actuator on one piece of a manoeuvre,
    linear in time: `angle + rate (t - t0)` (rad). A `rudder(t, y)` for
    `remus_jax.rates` and `remus_jax.simulate` (docs/manoeuvres.md, "The rudder: an
    actuator and a program"); calling it ignores `y`.

    **Arguments:**

    - `t0`: the time the piece starts (s).
    - `angle`: the rudder angle at `t0` (rad; positive turns a vehicle with stern
      rudders to port).
    - `rate`: the rudder's rate on the piece (rad/s): +-`rudder_rate` while the rudder
      moves towards its command, 0 while it holds it.

    Each may be a number or a (numpy or jax) array; arrays with a leading batch axis
    give one piece per item, broadcast against `t`.

    **Returns:** (calling it, `ramp(t, y=None)`) the rudder angle at `t` (rad),
    broadcast over the fields and `t` (a jax array under `jit`).
    """

    t0: Any
    angle: Any
    rate: Any

    def __call__(self, t, y=None):
        return self.angle + self.rate * (t - self.t0)
