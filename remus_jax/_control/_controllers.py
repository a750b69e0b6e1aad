"""Controllers as pytrees, and the closed-loop vector field (docs/control.md).

A controller turns the vehicle's state into the rudder command; the rudder itself is an
actuator state. The closed loop's state, for one trajectory, is the vehicle's full state,
three controller states and four running costs (`N_CLOSED_LOOP` = 13 components):

    (u_r, v_r, r, x, y, psi,  delta, integral, los_integral,  J_e, J_psi, J_delta, J_tv)

- `delta` (rad): the rudder angle, the actuator's state, moved by the package's one
  actuator model (`remus_jax._actuator.Actuator.rate`): it follows the saturated command
  as a first-order lag of time constant `actuator_time` whose rate is held within the
  rudder's `rate_limit`: delta' = clip((sat(c) - delta) / T_a, -rate_limit, rate_limit),
  sat the clip at +-`max_deflection` (`remus_jax.Rudder`). Far from its command it moves
  at the rate limit, as the manoeuvres' ideal actuator does (the limit T_a -> 0, whose
  exact pieces are `remus_jax.RudderRamp`); near it the lag keeps the vector field
  Lipschitz.
- `integral` (rad of rudder): the heading PID's integral term, with anti-windup by
  back-calculation (Astrom & Hagglund): integral' = ki e + (sat(c) - c) / T_t. While
  the command is within the maximum deflection the second term is zero (so the linear
  analysis at straight running is exact); beyond it, it bleeds the integral towards the
  value that just saturates, at the tracking time constant T_t (`tracking_time`).
- `los_integral` (s): the integral state of integral line of sight (zero and unchanged
  under a plain heading autopilot).
- the running costs, integrated with the trajectory (exact to the tolerance, with no
  dense saves, and differentiable): J_e' = e_cross^2 (m^2), J_psi' = e^2 (rad^2),
  J_delta' = delta^2 (rad^2) and J_tv' = |delta'| (rad: the rudder's total variation).
  Nothing feeds back from them.

The heading law: c = kp e + kd r + kv v_r + integral, e = wrap(psi - psi_d) the heading
error in (-pi, pi]. With the rudders at the stern (xfin < 0) a positive rudder angle
turns the vehicle to port (r < 0, docs/theory.md), so the gains of a stabilising
autopilot are positive: a heading to starboard of the set heading (e > 0) asks for
positive rudder. The derivative action is yaw-rate feedback (kd r, no derivative of a
changing set heading).

The vehicle's physics is the one vector field, `remus_jax._fields.rates_components`,
with the rudder angle `delta` as its deflection: this module never restates it.
"""


import abc
import math
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._actuator import Actuator
from .._errors import ParameterError
from .._fields import rates_components
from .._misc import module_repr
from .._validate import check, concrete, float_array, float_field, require_float64, show

__all__ = [
    "AbstractController",
    "HeadingAutopilot",
    "LineOfSight",
    "N_CLOSED_LOOP",
    "RUDDER",
    "INTEGRAL",
    "LOS_INTEGRAL",
    "COST_CROSS_TRACK",
    "COST_HEADING",
    "COST_RUDDER",
    "COST_VARIATION",
    "closed_loop_components",
]

#: The closed loop's state: the vehicle's 6, the rudder angle, the heading integral and
#: the line-of-sight integral.
N_CLOSED_LOOP = 13
RUDDER, INTEGRAL, LOS_INTEGRAL = 6, 7, 8
#: The running costs' components: integrals of the cross-track error squared, the heading
#: error squared, the rudder angle squared and the rudder's rate in size.
COST_CROSS_TRACK, COST_HEADING, COST_RUDDER, COST_VARIATION = 9, 10, 11, 12

# Defaults that keep the nominal CFD vehicle (straight-line unstable, a sway-yaw
# eigenvalue of +1.70 /s at 1.5 m/s) on its heading: closed-loop eigenvalues about
# -3.8 +- 3.3j, -2.0 +- 1.9j and -0.10 /s (docs/control.md, "Defaults";
# tests/test_docstring_claims.py).
DEFAULT_KP, DEFAULT_KI, DEFAULT_KD = 2.0, 0.2, 1.5
DEFAULT_ACTUATOR_TIME, DEFAULT_TRACKING_TIME = 0.1, 1.0
DEFAULT_LOOKAHEAD = 6.0


def wrap_angle(a):
    """An angle wrapped into (-pi, pi] (smooth away from +-pi)."""
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


class AbstractController(eqx.Module):
    """What a closed loop needs of a controller: the heading autopilot that drives the
    rudder (`pilot`), the guidance that sets its heading (`guidance`), its intended track
    and its state layout (`n_states`, `initial_state`, `linear_states`), so that callers
    ask the controller instead of its type.

    Final subclasses: `HeadingAutopilot` (a set heading), `LineOfSight` (path following).
    """

    #: The closed loop's number of components (module docstring: the vehicle's 6, the
    #: rudder, the heading integral, the LOS integral and the 4 running costs).
    n_states: ClassVar[int] = N_CLOSED_LOOP
    #: The names of the tunable gains (`gains`, `with_gains`).
    gain_names: ClassVar[tuple[str, ...]] = ()
    #: The field that sets the intended track, for error messages.
    track_field: ClassVar[str] = "controller"

    def initial_state(self, y0):
        """The closed loop's initial state(s) (..., `n_states`) from the vehicle's (..., 6):
        the rudder, the integrals and the running costs at 0."""
        zeros = jnp.zeros(jnp.shape(y0)[:-1] + (self.n_states - 6,), jnp.result_type(y0))
        return jnp.concatenate([y0, zeros], axis=-1)

    @abc.abstractmethod
    def intended_track(self):
        """`(x0, y0, course)`: a point (m) and the direction (rad) of the track the
        controller holds the vehicle to (a heading autopilot's: through the origin, or
        the trajectory's start, along its set heading)."""

    @abc.abstractmethod
    def linear_states(self, plain: bool) -> tuple[int, ...]:
        """The components the closed loop linearised at straight running keeps (the
        position as along-track s (3) and cross-track e (4); remus_jax._control._linear):
        those that feed back; `plain` (a plain line of sight) drops the LOS integral."""

    def is_plain(self) -> bool | None:
        """Whether the LOS integral never feeds back (concretely; None when traced)."""
        return True

    @abc.abstractmethod
    def tracking_error(self, heading_error, cross_track):
        """What the controller holds at zero, of a closed loop's heading error and
        cross-track error (the co-design's tracking cost)."""

    def gains(self) -> dict:
        """The tunable gains by name (`gain_names`)."""
        return {name: self._gain(name) for name in self.gain_names}

    @abc.abstractmethod
    def with_gains(self, gains: dict) -> "AbstractController":
        """This controller with the gains of `gains` (names from `gain_names`; missing
        names kept; any value may carry a batch axis)."""

    def _gain(self, name):
        return getattr(self.pilot, name)

    @property
    @abc.abstractmethod
    def pilot(self) -> "HeadingAutopilot":
        """The heading autopilot that drives the rudder."""

    @abc.abstractmethod
    def guidance(self, x, y, los_integral, start_x=0.0, start_y=0.0):
        """`(psi_d, cross_track, los_integral')` at the earth-frame position (x, y)
        (elementwise). `start_x`, `start_y` the trajectory's start, the track of a
        heading autopilot."""


def _default_autopilot(where: str) -> "HeadingAutopilot":
    # The default autopilot of `where`: float64 checked first, so the error names `where`.
    require_float64(where)
    return HeadingAutopilot()


class HeadingAutopilot(AbstractController):
    """A heading autopilot: PID on the heading with yaw-rate feedback, the rudder
    saturated at its maximum deflection and rate limit, anti-windup by back-calculation
    (module docstring; docs/control.md).

    Rudder command c = kp e + kd r + kv v_r + integral, integral' = ki e + (sat(c) - c)/T_t,
    e = wrap(psi - heading).

    **Arguments:**

    - `kp` (rad of rudder per rad of heading error), `ki` (1/s), `kd` (s: rudder per
      yaw rate), `kv` (s/m: rudder per sway velocity; default 0, a plain PID; LQR and pole
      placement may use it, `remus_jax.tune_heading_lqr`): the gains, finite (positive
      for a stabilising autopilot with the rudders at the stern, module docstring).
    - `heading` (rad): the set heading psi_d (a `LineOfSight` replaces it by its own).
    - `actuator_time` T_a (s, > 0): the rudder actuator's time constant, its first-order
      lag (`remus_jax._actuator.Actuator`; default 0.1 s).
    - `tracking_time` T_t (s, > 0): the back-calculation's time constant (default 1 s).

    Defaults (kp 2, ki 0.2 /s, kd 1.5 s) keep the nominal CFD vehicle, which is
    straight-line unstable, on its heading (docs/control.md, "Defaults"). Any field may
    carry a leading batch axis (gains per trajectory).
    """

    kp: Any = float_field("autopilot.kp", default=DEFAULT_KP)
    ki: Any = float_field("autopilot.ki", default=DEFAULT_KI)
    kd: Any = float_field("autopilot.kd", default=DEFAULT_KD)
    kv: Any = float_field("autopilot.kv", default=0.0)
    heading: Any = float_field("autopilot.heading", default=0.0)
    actuator_time: Any = float_field("autopilot.actuator_time", default=DEFAULT_ACTUATOR_TIME)
    tracking_time: Any = float_field("autopilot.tracking_time", default=DEFAULT_TRACKING_TIME)

    def __check_init__(self):
        require_float64("a HeadingAutopilot")
        for name in ("kv", "heading"):
            check(f"autopilot.{name}", getattr(self, name), "", None)
        for name in ("kp", "ki", "kd"):  # as the CLI's --kp, --ki, --kd
            check(f"autopilot.{name}", getattr(self, name), "must be >= 0 (with the rudders aft, a negative gain "
                  "turns the vehicle away from its heading)", lambda v: v >= 0)
        check("autopilot.actuator_time", self.actuator_time, "must be > 0 (s)", lambda v: v > 0)
        check("autopilot.tracking_time", self.tracking_time, "must be > 0 (s)", lambda v: v > 0)

    def __repr__(self):
        return module_repr(self)

    @property
    def pilot(self) -> "HeadingAutopilot":
        return self

    def guidance(self, x, y, los_integral, start_x=0.0, start_y=0.0):
        # The intended track: the line through the start along the set heading.
        e = -(x - start_x) * jnp.sin(self.heading) + (y - start_y) * jnp.cos(self.heading)
        return self.heading + jnp.zeros_like(x), e, jnp.zeros_like(los_integral)

    def command(self, heading_error, v, r, integral):
        """The unsaturated rudder command c (rad)."""
        return self.kp * heading_error + self.kd * r + self.kv * v + integral

    def integral_rate(self, heading_error, command, saturated):
        """The integral's rate (rad/s of rudder): ki e + (sat(c) - c) / T_t, the back-calculation
        anti-windup (module docstring), of the heading error, the command and its saturated value."""
        return self.ki * heading_error + (saturated - command) / self.tracking_time

    gain_names: ClassVar[tuple[str, ...]] = ("kp", "ki", "kd")
    track_field: ClassVar[str] = "controller.heading"

    def intended_track(self):
        zero = jnp.zeros_like(self.heading)
        return zero, zero, self.heading

    def linear_states(self, plain: bool) -> tuple[int, ...]:
        # The cross-track position does not feed back under a set heading; nor does the
        # LOS integral.
        return (1, 2, 5, RUDDER, INTEGRAL)

    def tracking_error(self, heading_error, cross_track):
        return heading_error

    def with_gains(self, gains: dict) -> "HeadingAutopilot":
        out = self
        for name in self.gain_names:
            if name in gains:
                out = eqx.tree_at(lambda p, name=name: getattr(p, name), out, float_array(gains[name]))
        return out


class LineOfSight(AbstractController):
    """Line-of-sight path following along a straight line, with a `HeadingAutopilot`
    holding the heading it asks for.

    The path passes through (`x0`, `y0`) (m) in the direction `course` (rad). The
    cross-track error e = -(x - x0) sin(course) + (y - y0) cos(course) is positive to
    starboard of the path. Plain LOS (`ki` = 0) steers to the point `lookahead` Delta
    ahead on the path: psi_d = course - atan(e / Delta). In a cross current it keeps a
    steady offset (docs/control.md). Integral LOS (`ki` = sigma > 0, m/s; Borhaug,
    Pavlov & Pettersen 2008) removes it: psi_d = course - atan((e + sigma z) / Delta),
    z' = Delta e / (Delta^2 + (e + sigma z)^2), an integral that slows far from the path
    (its own anti-windup). With perfect heading control the linearised cross-track loop
    is e'' + (U/Delta) e' + (U sigma/Delta^2) e = 0, damped critically at sigma = U/4.

    **Arguments:** `lookahead` Delta (m, > 0; default 6 m, about 4.5 hull lengths),
    `ki` sigma (m/s, >= 0; default 0: plain LOS), `x0`, `y0`, `course` the path,
    `autopilot` the heading autopilot (its `heading` is not used). Build from two
    waypoints with `LineOfSight.from_waypoints`.
    """

    lookahead: Any = float_field("los.lookahead", default=DEFAULT_LOOKAHEAD)
    ki: Any = float_field("los.ki", default=0.0)
    x0: Any = float_field("los.x0", default=0.0)
    y0: Any = float_field("los.y0", default=0.0)
    course: Any = float_field("los.course", default=0.0)
    autopilot: HeadingAutopilot = eqx.field(default_factory=lambda: _default_autopilot("a LineOfSight"))

    def __check_init__(self):
        require_float64("a LineOfSight")
        check("los.lookahead", self.lookahead, "must be > 0 (m)", lambda v: v > 0)
        check("los.ki", self.ki, "must be >= 0 (m/s; 0: plain line of sight)", lambda v: v >= 0)
        for name in ("x0", "y0", "course"):
            check(f"los.{name}", getattr(self, name), "", None)
        if not isinstance(self.autopilot, HeadingAutopilot):
            raise ParameterError("los.autopilot", "must be a remus_jax.HeadingAutopilot",
                                 type(self.autopilot).__name__)

    def __repr__(self):
        return module_repr(self)

    @classmethod
    def from_waypoints(cls, start, end, lookahead=DEFAULT_LOOKAHEAD, ki=0.0, autopilot=None) -> "LineOfSight":
        """The line through the waypoints `start` = (x, y) and `end` (m), followed from
        `start` towards `end`."""
        try:
            p0 = np.asarray(start, dtype=float)
            p1 = np.asarray(end, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("start, end", "must be waypoints (x, y) in m") from None
        if p0.shape != (2,) or p1.shape != (2,) or not (np.all(np.isfinite(p0)) and np.all(np.isfinite(p1))):
            raise ParameterError("start, end", "must be finite waypoints (x, y) in m", (show(p0), show(p1)))
        if np.allclose(p0, p1, rtol=0, atol=0):
            raise ParameterError("end", "must differ from start (a path needs a direction)", show(p1))
        course = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
        return cls(lookahead=lookahead, ki=ki, x0=p0[0], y0=p0[1], course=course,
                   autopilot=HeadingAutopilot() if autopilot is None else autopilot)

    @property
    def pilot(self) -> HeadingAutopilot:
        return self.autopilot

    def cross_track(self, x, y):
        """The cross-track error e (m, positive to starboard of the path)."""
        return -(x - self.x0) * jnp.sin(self.course) + (y - self.y0) * jnp.cos(self.course)

    def along_track(self, x, y):
        """The distance along the path from (x0, y0) (m)."""
        return (x - self.x0) * jnp.cos(self.course) + (y - self.y0) * jnp.sin(self.course)

    gain_names: ClassVar[tuple[str, ...]] = HeadingAutopilot.gain_names + ("lookahead", "los_ki")
    _OWN: ClassVar[dict] = {"lookahead": "lookahead", "los_ki": "ki"}

    def intended_track(self):
        return self.x0, self.y0, self.course

    def linear_states(self, plain: bool) -> tuple[int, ...]:
        keep = (1, 2, 4, 5, RUDDER, INTEGRAL, LOS_INTEGRAL)
        return keep[:-1] if plain else keep

    def is_plain(self) -> bool | None:
        v = concrete(self.ki)
        return None if v is None else bool(np.all(v == 0))

    def tracking_error(self, heading_error, cross_track):
        return cross_track

    def _gain(self, name):
        return getattr(self, self._OWN[name]) if name in self._OWN else getattr(self.autopilot, name)

    def with_gains(self, gains: dict) -> "LineOfSight":
        out = eqx.tree_at(lambda c: c.autopilot, self, self.autopilot.with_gains(gains))
        for name, field in self._OWN.items():
            if name in gains:
                out = eqx.tree_at(lambda c, field=field: getattr(c, field), out, float_array(gains[name]))
        return out

    def guidance(self, x, y, los_integral, start_x=0.0, start_y=0.0):
        e = self.cross_track(x, y)
        delta = self.lookahead
        w = e + self.ki * los_integral
        psi_d = self.course - jnp.arctan(w / delta)
        # z' = Delta e / (Delta^2 + w^2); with ki = 0 it never feeds back, and is held at 0.
        dz = jnp.where(self.ki != 0, delta * e / (delta**2 + w**2), 0.0)
        return psi_d, e, dz


def closed_loop_components(model, controller: AbstractController, t, y: tuple, current, max_deflection,
                           rate_limit, start_x=0.0, start_y=0.0, command=None) -> tuple:
    """The time derivative of the closed loop's 13 components `y` (a tuple of scalars or
    of (n,) arrays, elementwise): the vehicle by `rates_components` (Eq. 11 with the
    rudder angle `y[6]` as the deflection, Eq. 16 with the current), then the actuator,
    the heading integral, the LOS integral and the running costs (module docstring).
    `command` (rad), when given, replaces the controller's rudder command: the loop
    broken there (the linear analysis' open loop)."""
    u, v, r, x, yy, psi, delta, integral, z = y[:9]
    vehicle = rates_components(model, t, (u, v, r, x, yy, psi), current, delta)
    psi_d, e_cross, dz = controller.guidance(x, yy, z, start_x, start_y)
    pilot = controller.pilot
    e = wrap_angle(psi - psi_d)
    c = pilot.command(e, v, r, integral) if command is None else command
    actuator = Actuator(max_deflection, rate_limit, pilot.actuator_time)
    c_sat = actuator.saturate(c)
    d_delta = actuator.rate(c, delta)
    d_integral = pilot.integral_rate(e, c, c_sat)
    costs = (e_cross**2, e**2, delta**2, jnp.abs(d_delta))
    return tuple(vehicle) + (d_delta, d_integral, dz) + costs


def controller_outputs(controller: AbstractController, y, max_deflection, start_x=0.0, start_y=0.0):
    """(heading error, cross-track error, saturated command) of closed-loop states `y`
    (..., 13), elementwise."""
    psi_d, e_cross, _ = controller.guidance(y[..., 3], y[..., 4], y[..., LOS_INTEGRAL], start_x, start_y)
    e = wrap_angle(y[..., 5] - psi_d)
    c = controller.pilot.command(e, y[..., 1], y[..., 2], y[..., INTEGRAL])
    return e, e_cross, Actuator(max_deflection).saturate(c)


def rudder_command(controller: AbstractController, y):
    """The unsaturated rudder command c (rad) of one closed-loop state `y` (13,)."""
    psi_d, _, _ = controller.guidance(y[3], y[4], y[LOS_INTEGRAL])
    e = wrap_angle(y[5] - psi_d)
    return controller.pilot.command(e, y[1], y[2], y[INTEGRAL])


def controller_batch_shape(controller: AbstractController) -> tuple:
    """The common leading shape of a controller's leaves: () or (n,)."""
    shapes = {np.shape(x) for x in jax.tree.leaves(controller)}
    shapes.discard(())
    if len(shapes) > 1:
        raise ParameterError("controller", "its fields disagree on the batch shape", sorted(shapes))
    shape = shapes.pop() if shapes else ()
    if len(shape) > 1:
        raise ParameterError("controller", "a batch of controllers has one leading axis", shape)
    return shape

