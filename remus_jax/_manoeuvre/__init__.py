"""Manoeuvres by simulation (ship practice, used here by analogy): the turning circle, the
zig-zag, the direct and reverse spiral and the pull-out; the first-order Nomoto model of
the yaw response; the IMO MSC.137(76) manoeuvring standards as a pass/fail table.

The physics is the one vector field (`remus_jax._fields`, Eq. 11 with the rudder term of
docs/theory.md, "Rudder deflection") in calm water; what this module adds is the rudder:

- **The actuator.** The rudder is the package's one actuator model
  (`remus_jax._actuator.Actuator`) in its ideal limit, no lag: it moves towards its
  command at the rate limit `rate_limit` (rad/s, `inf`: instantaneously) and holds it
  once reached. Under a command that is constant between instants, its angle is
  piecewise linear in time, `RudderRamp(t0, angle, rate)` on each piece
  (`Actuator.ramp`), so every piece of a manoeuvre is a smooth problem and the
  integrator steps exactly onto every kink.
- **The program.** A manoeuvre is a short program, the same for every item of a batch:
  a list of targets, each ending when a condition is met (the heading change |psi|
  reaching a level, the heading psi crossing a level, the yaw rate r crossing zero, or a
  hold time elapsed, or the relative state settled) and then optionally giving the
  rudder a new command. The zig-zag's
  switching memory is this program's position. `run_program` runs it for a batch of
  trajectories on the lanes integrator (each trajectory with its own step), one piece
  per iteration of a `fori_loop`, and locates each condition on the step's dense output
  by root finding (`remus_jax._integrate._lanes.locate_event`), not at a save point.
- **Steady states** (the steady turn of a turning circle, each step of a spiral, the end
  of a pull-out) are the relative state (integrated alone: it does not depend on the
  position) held until it stops changing, or for at most a hold time, then polished by
  Newton's method to the equilibrium at that rudder angle (as
  `remus_jax.find_equilibria` does); the item's status is "not_settled" unless the held
  state is within 10 `settle_tol` U0 of that equilibrium and the equilibrium is stable.

No autopilot runs through these pieces, but every one moves the same actuator: the
closed loops of `remus_jax._control` carry the rudder as a state of their own, moved by
`Actuator.rate` with the autopilot's time constant (its limit T -> 0 is the ramp), and
the reverse spiral's yaw-rate controller here is a closed loop in continuous time too (a
PI law whose integral is one extra state, the rudder another, moved by `Actuator.rate`),
not a program of `RudderRamp` pieces.

Currents are left out (the standard tests are defined in calm water); rudder drag in
surge is neglected (docs/theory.md). Sign convention: with the rudders at the stern
(xfin < 0) a positive rudder angle turns the vehicle to port (r < 0).

One module per concept (the actuator, `RudderRamp`, is the package's:
`remus_jax._actuator`): `_program` (the program runner and
the steady states), `_setup` (validation at the edge), `_history` (the pieces and
`manoeuvre_history`), `_turning_circle`, `_zigzag`, `_pullout` (the pull-out and the
spirals), `_nomoto`, `_imo`. `turning_test` and `zigzag_test` take one item or a batch
and return one result Module (`remus_jax._results.Result`: `result[i]`, `to_dict()`).
"""

from ._history import manoeuvre_history
from ._imo import Criterion, imo_criteria
from ._imo import distance_travelled, overshoot_limits  # noqa: F401 - for the tests
from ._nomoto import NomotoModel, fit_nomoto, nomoto
from ._nomoto import _quadrature_samples, fit_first_order  # noqa: F401 - for the tests
from ._pullout import PullOutTest, SpiralTest, pullout_test, reverse_spiral_test, spiral_test
from ._turning_circle import TurningTest, turning_test
from ._zigzag import ZigZagTest, zigzag_test

__all__ = [
    "TurningTest",
    "turning_test",
    "ZigZagTest",
    "zigzag_test",
    "manoeuvre_history",
    "PullOutTest",
    "pullout_test",
    "SpiralTest",
    "spiral_test",
    "reverse_spiral_test",
    "NomotoModel",
    "nomoto",
    "fit_nomoto",
    "Criterion",
    "imo_criteria",
]
