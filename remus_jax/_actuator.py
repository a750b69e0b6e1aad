"""The rudder actuator: one model for every rudder the package moves (docs/manoeuvres.md,
"The rudder: an actuator and a program"; docs/control.md, "The closed loop").

The rudder angle delta follows its command c, saturated at the maximum deflection
(sat(c) = clip(c, -max_deflection, max_deflection)), as a first-order lag of time
constant T whose rate is held within the rate limit:

    delta' = clip((sat(c) - delta) / T, -rate_limit, rate_limit)

(`Actuator.rate`, the one writing of that formula). Far from its command the rudder
moves at the rate limit; near it the lag keeps the vector field Lipschitz. Its limit
T -> 0 is the ideal rate-limited actuator, delta' = sign(sat(c) - delta) rate_limit:
it moves towards the command at the rate limit and holds it once there, so under a
command held constant its angle is linear in time on each piece, a `RudderRamp`
(`Actuator.ramp`: the exact solution, which the manoeuvres' program interpreter steps
onto piece by piece). With T = 0 and an infinite rate limit the rudder steps: its angle
is the saturated command itself (`Actuator.angle`), and its state does not move.

Users: the closed loops of `remus_jax._control` (T the autopilot's `actuator_time`),
the reverse spiral's yaw-rate loop (T = 1/(10 w), w its bandwidth; 0 with no rate
limit) and the manoeuvres' program (T = 0: the ramps).
"""


import math
from typing import Any

import equinox as eqx
import jax.numpy as jnp

__all__ = ["Actuator", "RudderRamp"]


class RudderRamp(eqx.Module):
    """The rudder angle of an ideal rate-limited actuator on one piece of a manoeuvre,
    linear in time: `angle + rate (t - t0)` (rad), the exact solution of the actuator's
    T -> 0 limit under a command held constant (`remus_jax._actuator`, `Actuator.ramp`).
    A `rudder(t, y)` for `remus_jax.rates` and `remus_jax.simulate` (docs/manoeuvres.md,
    "The rudder: an actuator and a program"); calling it ignores `y`.

    **Arguments:**

    - `t0`: the time the piece starts (s).
    - `angle`: the rudder angle at `t0` (rad; positive turns a vehicle with stern
      rudders to port).
    - `rate`: the rudder's rate on the piece (rad/s): +-`rate_limit` while the rudder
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


class Actuator(eqx.Module):
    """The rudder actuator (module docstring): saturation at `max_deflection` (rad), a
    first-order lag of time constant `time_constant` T (s, >= 0; 0: the ideal actuator)
    and the rate clip at `rate_limit` (rad/s, > 0; `inf`: none). Fields are numbers or
    arrays (elementwise, broadcast with the angles), traced or not; they are checked at
    the edge by their owners (`remus_jax.Rudder`, `remus_jax.HeadingAutopilot`), not
    here. Every method is elementwise and traceable (jit, vmap, grad)."""

    max_deflection: Any = math.inf
    rate_limit: Any = math.inf
    time_constant: Any = 0.0

    def saturate(self, command):
        """The command clipped at +-`max_deflection` (rad)."""
        return jnp.clip(command, -self.max_deflection, self.max_deflection)

    @property
    def steps(self):
        """Whether the rudder steps (T = 0 and no rate limit): its angle is then the
        saturated command (`angle`) and its state does not move (`rate` 0)."""
        return jnp.isinf(self.rate_limit) & (self.time_constant == 0)

    def angle(self, command, delta):
        """The rudder angle (rad) under `command` with actuator state `delta`: the state,
        or the saturated command where the rudder `steps`."""
        return jnp.where(self.steps, self.saturate(command), delta)

    def rate(self, command, delta):
        """The rudder's rate delta' (rad/s) under `command` (rad) at angle `delta` (rad):
        clip((sat(c) - delta) / T, -rate_limit, rate_limit); for T = 0 its limit,
        sign(sat(c) - delta) rate_limit (0 at the command); 0 where the rudder `steps`."""
        T = self.time_constant
        ideal = T == 0
        gap = self.saturate(command) - delta
        lag = jnp.clip(gap / jnp.where(ideal, 1.0, T), -self.rate_limit, self.rate_limit)
        return jnp.where(self.steps, 0.0, jnp.where(ideal, jnp.sign(gap) * self.rate_limit, lag))

    def ramp(self, t0, delta, command):
        """The ideal actuator's (T -> 0) exact solution from angle `delta` at `t0` under
        `command` held: `(RudderRamp(t0, delta, rate), duration)`, the piece's rate from
        `rate` with T = 0 (+-`rate_limit` towards the saturated command, 0 at it) and the
        time (s) it takes to reach the command (`inf` where the rudder is there already:
        it holds; 0 where it steps)."""
        ideal = Actuator(self.max_deflection, self.rate_limit, 0.0)
        gap = ideal.saturate(command) - delta
        duration = jnp.where(gap == 0, jnp.inf, jnp.abs(gap) / self.rate_limit)
        return RudderRamp(t0, delta, ideal.rate(command, delta)), duration
