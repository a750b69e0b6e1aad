"""Depth control of the 6-DOF model (docs/sixdof.md, "Depth control"): a depth autopilot
(`DepthAutopilot`: a cascade of PI on depth and PD on pitch through the stern planes, with
the heading autopilot `remus_jax.HeadingAutopilot` on the rudder), 3-D line-of-sight path
following (`LineOfSight3D`), the closed loop integrated for a batch
(`simulate_closed_loop6`), the depth step (`depth_step`), the path following between two
waypoints (`follow_path`) and depth keeping in random 3-D currents (`montecarlo6`).

The closed loop's state, for one trajectory, has `N_CLOSED_LOOP6` = 19 components:

    (u, v, w, p, q, r, x_N, y_E, z_D, phi, theta, psi,  dr, I_psi, z_los, ds, I_z,  J_z, J_e)

the vehicle's 12 (velocities relative to the water), the rudder angle dr (the rudder
actuator's state), the heading integral I_psi (rad of rudder) and the horizontal
line-of-sight integral z_los (s) of `remus_jax._control`, the stern-plane angle ds (the
planes' actuator state), the pitch-command integral I_z (rad of pitch) and two running
costs: J_z' = e_z^2 (the depth or vertical-track error squared, m^2) and J_e' = e^2 (the
cross-track error squared, m^2). Both fin pairs move by the package's one actuator model
(`remus_jax._actuator.Actuator`), the vehicle by the one 6-DOF vector field
(`SixDofField`, `rates6`); this module never restates either.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._actuator import Actuator
from .._control._controllers import HeadingAutopilot, LineOfSight, controller_batch_shape, wrap_angle
from .._current import CalmWater, Current, Current3D
from .._errors import ParameterError
from .._integrate._methods import AbstractBatchMethod, Lanes, check_method
from .._misc import module_repr, pad_to_multiple, pad_tree_to_multiple
from .._results import result_field
from .._status import Status
from .._validate import (
    as_states,
    batch_shape,
    check,
    check_float64_leaves,
    check_scalar,
    float_array,
    float_field,
    number_array,
    require_float64,
    show,
)
from .._vehicle import Vehicle
from ._field import COS_LIMIT, N_STATES, SixDofField
from ._manoeuvre import _Outcome
from ._model import compile_model6
from ._trim import Trim, trim

__all__ = [
    "N_CLOSED_LOOP6",
    "AbstractController6",
    "DepthAutopilot",
    "DepthHold",
    "LineOfSight3D",
    "ClosedLoop6",
    "simulate_closed_loop6",
    "DepthStep",
    "depth_step",
    "PathFollowing",
    "follow_path",
    "MonteCarlo6",
    "montecarlo6",
    "closed_loop6_components",
]

#: The closed loop's number of components (module docstring).
N_CLOSED_LOOP6 = 19
RUDDER6, HEADING_INTEGRAL6, LOS_INTEGRAL6, PLANES6, DEPTH_INTEGRAL6, COST_DEPTH6, COST_CROSS6 = range(12, 19)
#: The components the closed loop feeds back at straight running under a depth autopilot:
#: all but the horizontal position, the LOS integral and the costs (the linear analysis).
FEEDBACK6 = (0, 1, 2, 3, 4, 5, 8, 9, 10, 11, RUDDER6, HEADING_INTEGRAL6, PLANES6, DEPTH_INTEGRAL6)
_Z, _THETA, _PHI, _PSI = 8, 10, 9, 11

# Defaults (docs/sixdof.md, "Depth control"): for the cfd vehicle at its 1.5 m/s trim the
# inner pitch loop (the pitch command held, the planes' lag included) has poles -6.38, -2.41,
# -1.38 +- 2.58j and -0.36 /s; the outer loop is critically damped at ki = U kz^2 / 4; every
# eigenvalue of the whole closed loop has a negative real part there, the slowest -0.105 /s
# (tests/test_sixdof_control.py).
DEFAULT_KZ, DEFAULT_KI_Z = 0.5, 0.09
DEFAULT_K_THETA, DEFAULT_K_Q = 2.0, 1.0
DEFAULT_THETA_MAX = math.radians(15.0)
DEFAULT_PLANE_TIME, DEFAULT_PITCH_TRACKING_TIME = 0.1, 1.0


class DepthAutopilot(eqx.Module):
    """A depth autopilot (docs/sixdof.md, "Depth control"): a cascade through the stern
    planes, with a `remus_jax.HeadingAutopilot` on the rudder.

    - Outer loop, PI on the depth error e_z = z_D - `depth` (m, positive: too deep):
      raw = theta_ref + kz e_z + I_z, the pitch command theta_c = clip(raw, -theta_max,
      theta_max), I_z' = ki e_z + (theta_c - raw) / T_t (anti-windup by back-calculation
      on the pitch limit). theta_ref is 0 at a set depth (a path's pitch angle under
      `LineOfSight3D`). A positive pitch (nose up) makes the vehicle rise, so the gains
      are positive.
    - Inner loop, PD on pitch: the stern-plane command c_s = ds_0 + k_theta (theta -
      theta_c) + k_q q, ds_0 the trim's stern-plane angle as feed-forward (a positive
      deflection gives a nose-down moment: docs/sixdof.md, "Frames, state and signs").
    - The planes follow c_s through the one actuator model (`remus_jax._actuator.Actuator`:
      saturated at the planes' `max_deflection`, their `rate_limit`, the lag
      `actuator_time`), as the rudder follows the heading autopilot's command.

    **Arguments:** `depth` z_d (m, the set depth, positive down); `kz` (rad of pitch per
    m), `ki` (rad per m s), `k_theta` (rad of plane per rad of pitch), `k_q` (s): the
    gains, >= 0; `theta_max` (rad, in (0, pi/2)) the pitch command's limit;
    `stern_plane_trim` ds_0 (rad) the feed-forward (`from_trim` sets it);
    `actuator_time` (s, > 0) the planes' lag; `tracking_time` (s, > 0) the
    back-calculation's time constant; `heading` the `HeadingAutopilot` (its set heading
    and gains) on the rudder. Any field may carry a leading batch axis.

    **Returns:** (building it) the autopilot, a pytree.
    """

    depth: Any = float_field("depth_autopilot.depth", default=0.0)
    kz: Any = float_field("depth_autopilot.kz", default=DEFAULT_KZ)
    ki: Any = float_field("depth_autopilot.ki", default=DEFAULT_KI_Z)
    k_theta: Any = float_field("depth_autopilot.k_theta", default=DEFAULT_K_THETA)
    k_q: Any = float_field("depth_autopilot.k_q", default=DEFAULT_K_Q)
    theta_max: Any = float_field("depth_autopilot.theta_max", default=DEFAULT_THETA_MAX)
    stern_plane_trim: Any = float_field("depth_autopilot.stern_plane_trim", default=0.0)
    actuator_time: Any = float_field("depth_autopilot.actuator_time", default=DEFAULT_PLANE_TIME)
    tracking_time: Any = float_field("depth_autopilot.tracking_time", default=DEFAULT_PITCH_TRACKING_TIME)
    heading: HeadingAutopilot = eqx.field(default_factory=lambda: _heading_default("a DepthAutopilot"))

    def __check_init__(self):
        require_float64("a DepthAutopilot")
        for name in ("depth", "stern_plane_trim"):
            check(f"depth_autopilot.{name}", getattr(self, name), "", None)
        for name in ("kz", "ki", "k_theta", "k_q"):
            check(f"depth_autopilot.{name}", getattr(self, name), "must be >= 0 (a positive pitch raises the "
                  "vehicle and a positive stern plane pitches it down: a negative gain drives it away)",
                  lambda v: v >= 0)
        check("depth_autopilot.theta_max", self.theta_max, "must be in (0, pi/2) rad",
              lambda v: (v > 0) & (v < math.pi / 2))
        check("depth_autopilot.actuator_time", self.actuator_time, "must be > 0 (s)", lambda v: v > 0)
        check("depth_autopilot.tracking_time", self.tracking_time, "must be > 0 (s)", lambda v: v > 0)
        if not isinstance(self.heading, HeadingAutopilot):
            raise ParameterError("depth_autopilot.heading", "must be a remus_jax.HeadingAutopilot",
                                 type(self.heading).__name__)

    def __repr__(self):
        return module_repr(self)

    @classmethod
    def from_trim(cls, trim_: Trim, **fields) -> "DepthAutopilot":
        """The autopilot with the stern-plane feed-forward of the trim `trim_` (one
        `remus_jax.sixdof.Trim`, or a batch: one feed-forward per item) and the other
        fields as given (`fields`)."""
        ds = np.asarray(trim_.stern_plane, dtype=float)
        if ds.ndim == 0:
            return cls(stern_plane_trim=float(ds), **fields)
        # an item without a trim (NaN) keeps 0: its run reports the trim's status instead
        return cls(stern_plane_trim=float_array(np.where(np.isfinite(ds), ds, 0.0)), **fields)

    def pitch_command(self, depth_error, integral, theta_ref=0.0):
        """`(raw, theta_c)`: the outer loop's unlimited pitch command and its value clipped
        at +-`theta_max` (rad)."""
        raw = theta_ref + self.kz * depth_error + integral
        return raw, jnp.clip(raw, -self.theta_max, self.theta_max)

    def integral_rate(self, depth_error, raw, theta_c):
        """I_z' = ki e_z + (theta_c - raw) / T_t (rad/s)."""
        return self.ki * depth_error + (theta_c - raw) / self.tracking_time

    def plane_command(self, theta, q, theta_c):
        """The inner loop's stern-plane command c_s (rad), before the actuator's saturation."""
        return self.stern_plane_trim + self.k_theta * (theta - theta_c) + self.k_q * q


def _heading_default(where):
    require_float64(where)
    return HeadingAutopilot()


def _depth_default(where):
    require_float64(where)
    return DepthAutopilot()


class AbstractController6(eqx.Module):
    """What the 6-DOF closed loop needs of a controller: the heading autopilot on the rudder
    (`rudder_pilot`), the depth autopilot on the stern planes (`plane_pilot`) and the
    guidance (`guidance6`). Final subclasses: `DepthHold` (a set depth and heading) and
    `LineOfSight3D` (a straight 3-D path)."""

    @property
    @abc.abstractmethod
    def rudder_pilot(self) -> HeadingAutopilot:
        """The heading autopilot that drives the rudder."""

    @property
    def plane_pilot(self) -> DepthAutopilot:
        """The depth autopilot that drives the stern planes (its field `autopilot`: its
        vertical law and gains)."""
        return self.autopilot

    @abc.abstractmethod
    def guidance6(self, x, y, z, los_integral, start_x=0.0, start_y=0.0):
        """`(psi_d, cross_track, los_integral', depth_error, theta_ref)` at the earth-frame
        position (x, y, z) (elementwise)."""


class DepthHold(AbstractController6):
    """A set depth and heading: the `DepthAutopilot` `autopilot` with its own heading
    autopilot (docs/sixdof.md, "Depth control"); the cross-track error is measured from the
    line through the start along the set heading."""

    autopilot: DepthAutopilot

    @property
    def rudder_pilot(self) -> HeadingAutopilot:
        return self.autopilot.heading

    def guidance6(self, x, y, z, los_integral, start_x=0.0, start_y=0.0):
        psi_d, e, dz = self.autopilot.heading.guidance(x, y, los_integral, start_x, start_y)
        return psi_d, e, dz, z - self.autopilot.depth, jnp.zeros_like(z)


class LineOfSight3D(AbstractController6):
    """Line-of-sight following of a straight 3-D path (docs/sixdof.md, "Depth control").

    Horizontally, the path's projection is followed by `horizontal`, a
    `remus_jax.LineOfSight` (the cross-track error e, positive to starboard; its heading
    autopilot on the rudder). Vertically, the vertical-track error e_v = (z_D - z_p(s))
    cos(gamma) (m, positive below the path), z_p(s) = `z0` - s tan(gamma) the path's depth at
    the along-track distance s of the projection, gamma (`gamma`, rad, positive climbing)
    the path's flight-path angle, is the depth autopilot's error and gamma its pitch
    reference: theta_c = clip(gamma + kz e_v + I_z, +-theta_max), so near the path the pitch
    steers to the point 1/kz ahead of it (a line of sight of lookahead 1/kz, limited by
    theta_max far from it) and the integral takes up the angle of attack a net buoyancy
    needs. Build from two waypoints with `from_waypoints`.

    **Arguments:** `horizontal` the `LineOfSight`; `z0` (m) the path's depth at its start;
    `gamma` (rad, in (-pi/2, pi/2)); `autopilot` the `DepthAutopilot` (its gains; its
    `depth` and heading autopilot are not used).
    """

    horizontal: LineOfSight
    z0: Any = float_field("los3.z0", default=0.0)
    gamma: Any = float_field("los3.gamma", default=0.0)
    autopilot: DepthAutopilot = eqx.field(default_factory=lambda: _depth_default("a LineOfSight3D"))

    def __check_init__(self):
        require_float64("a LineOfSight3D")
        if not isinstance(self.horizontal, LineOfSight):
            raise ParameterError("los3.horizontal", "must be a remus_jax.LineOfSight",
                                 type(self.horizontal).__name__)
        if not isinstance(self.autopilot, DepthAutopilot):
            raise ParameterError("los3.autopilot", "must be a remus_jax.sixdof.DepthAutopilot",
                                 type(self.autopilot).__name__)
        check("los3.z0", self.z0, "", None)
        check("los3.gamma", self.gamma, "must be in (-pi/2, pi/2) rad", lambda v: np.abs(v) < math.pi / 2)

    def __repr__(self):
        return module_repr(self)

    @classmethod
    def from_waypoints(cls, start, end, *, lookahead=6.0, ki=0.0, heading=None,
                       autopilot: DepthAutopilot | None = None) -> "LineOfSight3D":
        """The path from the waypoint `start` = (x_N, y_E, z_D) to `end` (m), its horizontal
        part a `LineOfSight` of `lookahead` (m) and integral gain `ki` (m/s) with the heading
        autopilot `heading` (default `HeadingAutopilot()`), its vertical part steered by
        `autopilot` (default `DepthAutopilot()`; set its `stern_plane_trim`)."""
        p0, p1 = (_waypoint(w, name) for w, name in ((start, "start"), (end, "end")))
        horizontal = LineOfSight.from_waypoints(p0[:2], p1[:2], lookahead=lookahead, ki=ki, autopilot=heading)
        gamma = math.atan2(-(p1[2] - p0[2]), math.hypot(p1[0] - p0[0], p1[1] - p0[1]))
        return cls(horizontal=horizontal, z0=p0[2], gamma=gamma,
                   autopilot=DepthAutopilot() if autopilot is None else autopilot)

    @property
    def rudder_pilot(self) -> HeadingAutopilot:
        return self.horizontal.autopilot

    def vertical_track(self, x, y, z):
        """The vertical-track error e_v (m, positive below the path)."""
        s = self.horizontal.along_track(x, y)
        return (z - (self.z0 - s * jnp.tan(self.gamma))) * jnp.cos(self.gamma)

    def guidance6(self, x, y, z, los_integral, start_x=0.0, start_y=0.0):
        psi_d, e, dz = self.horizontal.guidance(x, y, los_integral)
        return psi_d, e, dz, self.vertical_track(x, y, z), self.gamma + jnp.zeros_like(z)


def _waypoint(w, name):
    a = number_array(name, w)
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(name, "must be a finite waypoint (x_N, y_E, z_D) in m",
                             None if a is None else show(a))
    return a


def closed_loop6_components(model, controller: AbstractController6, t, y: tuple, current, rudder: Actuator,
                            planes: Actuator, start_x=0.0, start_y=0.0) -> tuple:
    """The time derivative of the closed loop's 19 components `y` (module docstring; a
    tuple of scalars or of (n,) arrays, elementwise): the vehicle by `SixDofField` with the
    fin angles the actuators' states, the actuators by `Actuator.rate`, the integrals by
    the autopilots' laws, the costs. `rudder`, `planes` carry the fins' limits (their
    `time_constant` is replaced by the autopilots' lags). Near the Euler singularity the
    whole state stops, as `SixDofField` stops the vehicle."""
    dr, i_psi, z_los, ds, i_z = y[RUDDER6:COST_DEPTH6]
    psi_d, e_cross, d_los, e_z, theta_ref = controller.guidance6(y[6], y[7], y[_Z], z_los, start_x, start_y)
    hp = controller.rudder_pilot
    e = wrap_angle(y[_PSI] - psi_d)
    c = hp.command(e, y[1], y[5], i_psi)
    ra = Actuator(rudder.max_deflection, rudder.rate_limit, hp.actuator_time)
    dp = controller.plane_pilot
    raw, theta_c = dp.pitch_command(e_z, i_z, theta_ref)
    cs = dp.plane_command(y[_THETA], y[4], theta_c)
    pa = Actuator(planes.max_deflection, planes.rate_limit, dp.actuator_time)
    vehicle = SixDofField(model, current, dr, ds)(t, tuple(y[:N_STATES]))
    loop = (ra.rate(c, dr), hp.integral_rate(e, c, ra.saturate(c)), d_los, pa.rate(cs, ds),
            dp.integral_rate(e_z, raw, theta_c), e_z**2, e_cross**2)
    stopped = jnp.cos(y[_THETA]) < COS_LIMIT
    return tuple(vehicle) + tuple(jnp.where(stopped, 0.0, d) for d in loop)


def _field(t, y, a):
    return closed_loop6_components(a["model"], a["controller"], t, y, a["current"], a["rudder"], a["planes"],
                                   a["start"][..., 0], a["start"][..., 1])


def controller_outputs6(controller: AbstractController6, y, start_x=0.0, start_y=0.0):
    """`(depth error, cross-track error, pitch command)` of closed-loop states `y`
    (..., 19), elementwise."""
    _, e_cross, _, e_z, theta_ref = controller.guidance6(y[..., 6], y[..., 7], y[..., _Z], y[..., LOS_INTEGRAL6],
                                                         start_x, start_y)
    _, theta_c = controller.plane_pilot.pitch_command(e_z, y[..., DEPTH_INTEGRAL6], theta_ref)
    return e_z, e_cross, theta_c


@eqx.filter_jit
def _solve(method: AbstractBatchMethod, model, controller, current, rudder, planes, y0, start, grid, bound):
    args = {"model": model, "controller": controller, "current": current, "rudder": rudder, "planes": planes,
            "start": start}
    sol = method.solve(_field, y0, 0.0, grid[-1], args, ts=grid, components=tuple(range(N_CLOSED_LOOP6)),
                       bound=bound)
    singular = (sol.status == Status.success) & (jnp.cos(sol.final[:, _THETA]) < COS_LIMIT)
    status = jnp.where(singular, Status.euler_singular, sol.status).astype(jnp.int32)
    outputs = jax.vmap(jax.vmap(controller_outputs6, in_axes=(None, 0, None, None)))(
        controller, sol.saved, start[:, 0], start[:, 1])
    return sol.saved, sol.final, status, outputs


class ClosedLoop6(_Outcome):
    """What `simulate_closed_loop6` returns (numpy arrays; leading axis n, none for one
    trajectory; m save times).

    **Arguments** (its fields): `ts` (..., m) the save times (s); `states` (..., m, 12) the
    vehicle's states; `rudder`, `planes` (..., m) the fin angles (rad, the actuators'
    states); `pitch_command` (..., m) theta_c (rad); `depth_error` (..., m) e_z (m: the
    depth less the set depth, or the vertical-track error of a `LineOfSight3D`);
    `cross_track` (..., m) (m, positive to starboard); `depth_error_sq`, `cross_track_sq`
    (...) their squares integrated over [0, t1] (m^2 s, with the trajectory: exact to the
    tolerance); `final` (..., 19) the closed loop's state at t1
    (`remus_jax._sixdof._control` order); `status` a `remus_jax.Status` code per
    trajectory (`euler_singular` where the pitch came within 0.1 deg of +-90 deg).
    `to_dict()` writes every field.
    """

    ts: Any
    states: Any
    rudder: Any = result_field(("rudder_deg", "deg"))
    planes: Any = result_field(("planes_deg", "deg"))
    pitch_command: Any = result_field(("pitch_command_deg", "deg"))
    depth_error: Any
    cross_track: Any
    depth_error_sq: Any
    cross_track_sq: Any
    final: Any
    status: Any = result_field(status=True)


def _as_controller(controller, where):
    if isinstance(controller, DepthAutopilot):
        return DepthHold(controller)
    if not isinstance(controller, AbstractController6):
        raise ParameterError("controller", f"{where}: must be a remus_jax.sixdof.DepthAutopilot or LineOfSight3D",
                             type(controller).__name__)
    return controller


def _current_batch(current):
    """The current (None, `Current`, `Current3D`, `CalmWater`) and its batch size (None: one)."""
    if current is None:
        return CalmWater(), None
    if not isinstance(current, (CalmWater, Current, Current3D)):
        raise ParameterError("current", "must be None, a steady remus_jax.Current or a remus_jax.sixdof.Current3D "
                             "(one, or a batch with one leading axis)", type(current).__name__)
    check_float64_leaves(current, "current")
    shapes = {np.shape(x) for x in jax.tree.leaves(current)} - {()}
    if len(shapes) > 1 or any(len(s) != 1 for s in shapes):
        raise ParameterError("current", "a batch of currents has one leading axis, the same on every field",
                             sorted(shapes))
    return current, (shapes.pop()[0] if shapes else None)


def _merge(n, k, field):
    if k is None or k == n:
        return n
    if n is None:
        return k
    raise ParameterError(field, f"its batch of {k} does not match the batch of {n} of the other inputs", k)


def _grid(t1, ts):
    t1 = check_scalar("t1", t1, "must be > 0 (s)", lambda v: v > 0)
    ts = np.linspace(0.0, t1, 201) if ts is None else np.asarray(as_states(ts, "ts", None, batch=False), float)
    if ts.ndim != 1 or not (np.all(np.diff(ts) > 0) and ts[0] >= 0 and ts[-1] <= t1):
        raise ParameterError("ts", f"must be strictly increasing, within [0, t1] = [0, {t1:g}] s", ts.shape)
    grid = np.unique(np.concatenate([[0.0], ts, [t1]]))
    return t1, ts, grid, np.searchsorted(grid, ts)


def simulate_closed_loop6(vehicle: Vehicle, controller, t1, y0=None, *, thrust=None, speed=None, current=None,
                          ts=None, method: AbstractBatchMethod | str | None = None, bound=None) -> ClosedLoop6:
    """One or a batch of 6-DOF closed-loop trajectories (docs/sixdof.md, "Depth control")
    from 0 to `t1`: the vehicle under a `DepthAutopilot` (a set depth and heading) or a
    `LineOfSight3D`, both fin pairs through the actuator model.

    Each trajectory starts at `y0` (default the level trim at the speed, `trim`: at the
    origin, psi = 0) with the actuators and integrals at the trim's values: the rudder at
    the trim's angle dr, the heading integral dr - kv v (the rudder command at zero
    heading error and yaw rate, v the trim's sway velocity), the planes at the trim's ds
    and the pitch integral the trim's pitch (the pitch command at zero depth error): at
    the set depth and heading, the trim is the closed loop's equilibrium.

    **Arguments:**

    - `vehicle`: one 6-DOF vehicle or a batch with one leading axis n (one per trajectory,
      `remus_jax.stack_vehicles`), each from its own trim; its rudders' and planes'
      `max_deflection` and `rate_limit` bound the fins; `thrust`, `speed` as `trim` (at
      most one). A vehicle of a batch without a trim gets the trim's status
      (`planes_saturated`, `not_converged`) instead of a run.
    - `controller`: a `DepthAutopilot` or `LineOfSight3D`; any field may carry a leading
      batch axis n (one per trajectory).
    - `t1` (s, > 0); `ts` the save times (default 201 from 0 to t1), within [0, t1].
    - `y0`: None (the trim), a (12,) state or (n, 12) states.
    - `current`: None (calm water), a `remus_jax.Current` or a `Current3D`, one or a batch
      (every field with the leading axis n).
    - `method`: `remus_jax.Lanes()` (default), `Vmap()`, `OneSystem()` or a name.
    - `bound`: a trajectory whose u, v or w leaves it stops (status `left_bounds`; default
      100 U0).

    **Returns:** a `ClosedLoop6` (numpy; one trajectory when nothing has a batch axis), a
    status per trajectory.
    """
    if not isinstance(vehicle, Vehicle):
        raise ParameterError("vehicle", "simulate_closed_loop6 takes a remus_jax.Vehicle", type(vehicle).__name__)
    controller = _as_controller(controller, "simulate_closed_loop6")
    current, nc = _current_batch(current)
    method = check_method(Lanes() if method is None else method)
    t1, ts, grid, keep = _grid(t1, ts)
    shape_v = batch_shape(vehicle)
    if len(shape_v) > 1:
        raise ParameterError("vehicle", "must be one vehicle or a batch with one leading axis", shape_v)
    tr = trim(vehicle, speed, thrust=thrust)  # a batch: a status per vehicle (one vehicle: refused if none)
    model = compile_model6(vehicle, thrust, speed=speed)
    if y0 is not None:
        y0 = as_states(y0, "y0", (N_STATES,))
    shape_c = controller_batch_shape(controller)
    n = None
    n = _merge(n, shape_v[0] if shape_v else None, "vehicle")
    n = _merge(n, None if y0 is None or y0.ndim == 1 else y0.shape[0], "y0")
    n = _merge(n, shape_c[0] if shape_c else None, "controller")
    n = _merge(n, nc, "current")
    single = n is None
    n = 1 if n is None else n
    # every vehicle's numbers one per trajectory (numpy: no XLA program per operation)
    lane = lambda a: np.broadcast_to(np.asarray(a), (n,) + np.shape(a)[len(shape_v):])  # noqa: E731
    start = lane(tr.state) if y0 is None else np.broadcast_to(y0, (n, N_STATES))
    dr0 = lane(tr.rudder)
    i_psi0 = dr0 - np.broadcast_to(np.asarray(controller.rudder_pilot.kv), (n,)) * lane(tr.state)[:, 1]
    zero = np.zeros(n)
    loop0 = np.stack([dr0, i_psi0, zero, lane(tr.stern_plane), lane(tr.pitch), zero, zero], axis=1)
    y_full = np.concatenate([start, loop0], axis=1)
    b = 100.0 * float(np.max(model.U0)) if bound is None else check_scalar("bound", bound, "must be > 0",
                                                                         lambda v: v > 0)
    k = method.batch_multiple
    dtype = jnp.result_type(float)

    def per(tree):  # every leaf one per trajectory, padded
        return pad_tree_to_multiple(jax.tree.map(lambda a: jnp.broadcast_to(jnp.asarray(a, dtype), (n,)), tree), k)

    model_n = pad_tree_to_multiple(jax.tree.map(lambda a: jnp.asarray(lane(a)), model), k)
    rudder = Actuator(vehicle.rudder.max_deflection, vehicle.rudder.rate_limit)
    planes = Actuator(vehicle.planes.max_deflection, vehicle.planes.rate_limit)
    saved, final, status, (e_z, e_cross, theta_c) = _solve(
        method, model_n, per(controller), per(current), per(rudder), per(planes),
        jnp.asarray(pad_to_multiple(y_full, k), dtype), jnp.asarray(pad_to_multiple(start[:, 6:8], k), dtype),
        jnp.asarray(grid, dtype), jnp.asarray(b, dtype))
    saved = np.asarray(saved)[:n][:, keep]
    e_z, e_cross, theta_c = (np.asarray(a)[:n][:, keep] for a in (e_z, e_cross, theta_c))
    final = np.asarray(final)[:n]
    trimmed = lane(tr.status)
    status = np.where(trimmed != Status.success, trimmed, np.asarray(status)[:n])  # no trim: its status
    out = ClosedLoop6(ts=np.broadcast_to(ts, (n, ts.size)).copy(), states=saved[..., :N_STATES],
                      rudder=saved[..., RUDDER6], planes=saved[..., PLANES6], pitch_command=theta_c,
                      depth_error=e_z, cross_track=e_cross, depth_error_sq=final[:, COST_DEPTH6],
                      cross_track_sq=final[:, COST_CROSS6], final=final, status=status.astype(int))
    return out[0] if single else out


class DepthStep(_Outcome):
    """A closed-loop depth step (`depth_step`; docs/sixdof.md, "Depth control"): one step
    or a batch (numpy; the shape of `step`).

    **Arguments** (its fields): `step` (m) the commanded depth change (positive: deeper);
    `rise_time` (s) from 10 % to 90 % of the step (linearly interpolated between save
    times); `overshoot` (m, >= 0) how far the depth goes beyond the set depth; `settling_time`
    (s) the time after which the depth stays within `band` |step| of the set depth (NaN
    where it does not by the end); `max_pitch` (rad) the largest |theta - theta_0| reached,
    its sign kept; `max_stern_plane` (rad) the largest |ds|, its sign kept; `steady_error`
    (m) the depth less the set depth at the end; `band` the settling band (a fraction of
    |step|); `status` a `remus_jax.Status` code. `to_dict()` writes `step`, `rise_time`,
    `overshoot`, `settling_time`, `max_pitch_deg`, `max_stern_plane_deg`, `steady_error`,
    `band`, `status`.
    """

    step: Any
    rise_time: Any
    overshoot: Any
    settling_time: Any
    max_pitch: Any = result_field(("max_pitch_deg", "deg"))
    max_stern_plane: Any = result_field(("max_stern_plane_deg", "deg"))
    steady_error: Any
    band: Any
    status: Any = result_field(status=True)


def _crossing(ts, x, level):
    """The first time the increasing-in-the-mean signal `x` (m,) reaches `level`, linearly
    interpolated between save times (NaN where it never does)."""
    above = np.nonzero(x >= level)[0]
    if above.size == 0:
        return math.nan
    k = above[0]
    if k == 0:
        return float(ts[0])
    return float(ts[k - 1] + (level - x[k - 1]) * (ts[k] - ts[k - 1]) / (x[k] - x[k - 1]))


def _signed_max(a):
    return a[np.argmax(np.abs(a))]


def depth_step(vehicle: Vehicle, step=5.0, *, duration=60.0, autopilot: DepthAutopilot | None = None, thrust=None,
               speed=None, band=0.02, ts=None, method: AbstractBatchMethod | str | None = None) -> DepthStep:
    """A closed-loop depth step at constant heading (docs/sixdof.md, "Depth control"): from
    the level trim (`trim`: depth 0, psi = 0, with the propeller torque's roll offset) the
    set depth of the `DepthAutopilot` changes by `step` at t = 0, the set heading stays 0;
    the response is integrated to `duration` by `simulate_closed_loop6`.

    **Arguments:** `vehicle` one 6-DOF vehicle; `step` (m, nonzero; a number or a 1-D array,
    positive deeper); `duration` (s, > 0; default 60); `autopilot` a `DepthAutopilot`
    (default the defaults with the trim's stern-plane feed-forward, `DepthAutopilot.from_trim`;
    its `depth` is replaced by `step`); `thrust`, `speed` as `trim`; `band` the settling band
    (a fraction of |step|, in (0, 1); default 2 %); `ts` the save times (default every 0.05
    s); `method` as `simulate_closed_loop6`.

    **Returns:** a `DepthStep` of the shape of `step`.
    """
    a = number_array("step", step)
    if a is None or a.ndim > 1 or a.size < 1 or not np.all(np.isfinite(a) & (a != 0)):
        raise ParameterError("step", "must be a nonzero depth change (m), a number or a 1-D array",
                             None if a is None else show(a))
    duration = check_scalar("duration", duration, "must be > 0 (s)", lambda v: v > 0)
    band = check_scalar("band", band, "must be in (0, 1) (a fraction of |step|)", lambda v: 0 < v < 1)
    if autopilot is None:
        autopilot = DepthAutopilot.from_trim(trim(vehicle, speed, thrust=thrust))
    elif not isinstance(autopilot, DepthAutopilot):
        raise ParameterError("autopilot", "must be a remus_jax.sixdof.DepthAutopilot", type(autopilot).__name__)
    steps = np.atleast_1d(a)
    ts = np.linspace(0.0, duration, int(round(duration / 0.05)) + 1) if ts is None else ts
    pilot = eqx.tree_at(lambda p: p.depth, autopilot, float_array(steps))
    # (the set depths carry a batch axis, so the run has one too, a single step included)
    sim = simulate_closed_loop6(vehicle, pilot, duration, thrust=thrust, speed=speed, ts=ts, method=method)
    out = {k: np.full(steps.size, np.nan) for k in ("rise_time", "overshoot", "settling_time", "max_pitch",
                                                     "max_stern_plane", "steady_error")}
    for i, s in enumerate(steps):
        t = sim.ts[i]
        z = sim.states[i, :, _Z] - sim.states[i, 0, _Z]
        x = z * np.sign(s)  # the progress towards the set depth, increasing
        size = abs(s)
        out["rise_time"][i] = _crossing(t, x, 0.9 * size) - _crossing(t, x, 0.1 * size)
        out["overshoot"][i] = max(0.0, float(np.max(x)) - size)
        outside = np.nonzero(np.abs(x - size) > band * size)[0]
        out["settling_time"][i] = (t[0] if outside.size == 0 else
                                   (t[outside[-1] + 1] if outside[-1] + 1 < t.size else math.nan))
        out["max_pitch"][i] = _signed_max(sim.states[i, :, _THETA] - sim.states[i, 0, _THETA])
        out["max_stern_plane"][i] = _signed_max(sim.planes[i])
        out["steady_error"][i] = z[-1] - s
    status = np.asarray(sim.status).reshape(-1)
    shape = np.shape(a)
    r = lambda v: np.where(status == Status.success, v, np.nan).reshape(shape)[()]  # noqa: E731
    return DepthStep(step=a.reshape(shape)[()], band=np.full(shape, band)[()],
                     status=status.astype(int).reshape(shape)[()], **{k: r(v) for k, v in out.items()})


class PathFollowing(_Outcome):
    """3-D path following between two waypoints (`follow_path`; docs/sixdof.md, "Depth
    control"): one run or a batch (numpy; leading axis n, one per current).

    **Arguments** (its fields): `ts` (..., m) the save times (s); `along_track` (..., m) the
    distance along the path's horizontal projection from the start waypoint (m);
    `cross_track` (..., m) the horizontal cross-track error (m, positive to starboard);
    `vertical_track` (..., m) the vertical-track error (m, positive below the path);
    `final_cross_track`, `final_vertical_track` (...) their values at the end;
    `cross_track_rms`, `vertical_track_rms` (...) their root mean squares over the run
    (m, from the integrated squares); `status` a `remus_jax.Status` code. `to_dict()`
    writes every field.
    """

    ts: Any
    along_track: Any
    cross_track: Any
    vertical_track: Any
    final_cross_track: Any
    final_vertical_track: Any
    cross_track_rms: Any
    vertical_track_rms: Any
    status: Any = result_field(status=True)


def follow_path(vehicle: Vehicle, start, end, *, duration=None, lookahead=6.0, ki=0.0,
                heading: HeadingAutopilot | None = None, autopilot: DepthAutopilot | None = None, current=None,
                y0=None, thrust=None, speed=None, ts=None,
                method: AbstractBatchMethod | str | None = None) -> PathFollowing:
    """Follow the straight 3-D path from the waypoint `start` to `end` (docs/sixdof.md,
    "Depth control") with a `LineOfSight3D`, from the level trim at the origin (psi = 0,
    depth 0) or `y0`, and report the cross-track and vertical-track errors.

    **Arguments:** `vehicle` one 6-DOF vehicle; `start`, `end` the waypoints (x_N, y_E, z_D)
    (m; their horizontal positions must differ); `duration` (s, > 0; default the time to
    run the path's length at the speed U0); `lookahead` (m), `ki` (m/s) and `heading` the
    horizontal line of sight's (`remus_jax.LineOfSight`); `autopilot` the vertical
    `DepthAutopilot` (default `DepthAutopilot.from_trim` of the trim); `current` None, a
    `Current` or a `Current3D`, one or a batch; `y0` a (12,) start or (n, 12); `thrust`,
    `speed`, `ts`, `method` as `simulate_closed_loop6`.

    **Returns:** a `PathFollowing` (a batch where `current` or `y0` has one).
    """
    if autopilot is None:
        autopilot = DepthAutopilot.from_trim(trim(vehicle, speed, thrust=thrust))
    los = LineOfSight3D.from_waypoints(start, end, lookahead=lookahead, ki=ki, heading=heading, autopilot=autopilot)
    if duration is None:
        model = compile_model6(vehicle, thrust, speed=speed)
        p0, p1 = np.asarray(start, float), np.asarray(end, float)
        duration = float(np.linalg.norm(p1 - p0) / float(model.U0))
    duration = check_scalar("duration", duration, "must be > 0 (s)", lambda v: v > 0)
    sim = simulate_closed_loop6(vehicle, los, duration, y0, thrust=thrust, speed=speed, current=current, ts=ts,
                                method=method)
    pos = sim.states
    return PathFollowing(
        ts=sim.ts, along_track=np.asarray(los.horizontal.along_track(pos[..., 6], pos[..., 7])),
        cross_track=sim.cross_track, vertical_track=sim.depth_error, final_cross_track=sim.cross_track[..., -1],
        final_vertical_track=sim.depth_error[..., -1], cross_track_rms=np.sqrt(sim.cross_track_sq / duration),
        vertical_track_rms=np.sqrt(sim.depth_error_sq / duration), status=sim.status)


class MonteCarlo6(_Outcome):
    """A closed-loop Monte Carlo run in 3-D currents (`montecarlo6`; docs/sixdof.md,
    "Depth control"): n runs (numpy; leading axis n).

    **Arguments** (its fields): `current_speed` (m/s), `current_direction` (rad, towards,
    as psi) and `current_vertical` (rad, positive downward) of each run's `Current3D`;
    `depth_error_rms` (m) the root mean square of the depth error over the run (from its
    integrated square); `depth_error_max` (m) the largest |e_z| at the save times after
    `settle` s; `final_depth_error` (m) e_z at the end; `cross_track_rms` (m) the root mean
    square cross-track error from the line through the start along the set heading;
    `final_pitch` (rad) the pitch at the end (what the vertical current and W - B ask for);
    `status` a `remus_jax.Status` code per run; `tracks` the `ClosedLoop6` of the first
    `keep_tracks` runs (their saved histories; None when none were kept). `to_dict()`
    writes every field but `tracks`; `summary()` the statistics of the runs that succeeded;
    an item `mc[i]` holds no tracks.
    """

    current_speed: Any
    current_direction: Any = result_field(("current_direction_deg", "deg"))
    current_vertical: Any = result_field(("current_vertical_deg", "deg"))
    depth_error_rms: Any
    depth_error_max: Any
    final_depth_error: Any
    cross_track_rms: Any
    final_pitch: Any = result_field(("final_pitch_deg", "deg"))
    status: Any = result_field(status=True)
    tracks: ClosedLoop6 | None = result_field(None, default=None)

    def __getitem__(self, index):
        # (the kept tracks are of the first runs only: not indexed with the runs)
        return super(MonteCarlo6, dataclasses.replace(self, tracks=None)).__getitem__(index)

    def summary(self) -> dict:
        """Per statistic of the successful runs (`depth_error_rms`, `depth_error_max`,
        `final_depth_error`, `cross_track_rms`): its mean, standard deviation (ddof 0),
        95th percentile and maximum (of |value| for the final error), and the counts `n`,
        `n_success`."""
        ok = np.asarray(self.status) == Status.success
        out = {"n": int(ok.size), "n_success": int(ok.sum())}
        for name in ("depth_error_rms", "depth_error_max", "final_depth_error", "cross_track_rms"):
            x = np.asarray(getattr(self, name))[ok]
            a = np.abs(x) if name == "final_depth_error" else x
            out[name] = ({"mean": float(np.mean(x)), "std": float(np.std(x)), "p95": float(np.percentile(a, 95)),
                          "max": float(np.max(a))} if x.size else None)
        return out


def montecarlo6(vehicle: Vehicle, n: int = 64, *, current_speed=0.2, current_direction=None, current_vertical=None,
                seed: int = 0, depth=0.0, duration=60.0, settle=30.0,
                autopilot: DepthAutopilot | LineOfSight3D | None = None, thrust=None, speed=None, ts=None,
                keep_tracks: int = 0, method: AbstractBatchMethod | str | None = None) -> MonteCarlo6:
    """Closed-loop depth keeping in random 3-D currents (docs/sixdof.md, "Depth control"):
    n runs from the level trim under a `DepthAutopilot` (set depth `depth`, heading 0), each
    in a steady `Current3D` drawn from the distributions, in one batch of
    `simulate_closed_loop6`; W != B as the vehicle has it.

    **Arguments:** `vehicle` one 6-DOF vehicle, or a batch of n (one per run, each from
    its own trim, with its own feed-forward in the default autopilot; a run whose
    vehicle has no trim gets the trim's status); `n` (>= 1) the number of runs;
    `current_speed` (m/s; default 0.2), `current_direction` (degrees towards; default
    `Uniform(0, 360)`) and `current_vertical` (degrees below the horizontal, within +-90;
    default `Uniform(-10, 10)`) the current's `remus_jax.Distribution`s or fixed numbers;
    `seed` (an integer) the draws' seed; `depth` (m) the set depth; `duration` (s, > 0);
    `settle` (s, >= 0) the time after which `depth_error_max` is taken; `autopilot` a
    `DepthAutopilot` (default `DepthAutopilot.from_trim`; its depth is replaced by `depth`)
    or a `LineOfSight3D`, whose path is followed: the depth error is then its
    vertical-track error and the cross-track error its path's (`depth` is the path's: leave
    it at 0); `thrust`,
    `speed` the vehicle's (as `trim`); `ts`, `method` as `simulate_closed_loop6`;
    `keep_tracks` (0 <= K <= n, default 0) how many runs, the first, keep their histories
    (`MonteCarlo6.tracks`, a `ClosedLoop6` at the save times).

    **Returns:** a `MonteCarlo6` of n runs.
    """
    from .._montecarlo._sampling import Uniform, as_distribution
    from .._validate import check_count

    n = check_count("n", n)
    shape_v = batch_shape(vehicle) if isinstance(vehicle, Vehicle) else ()
    if len(shape_v) > 1 or (shape_v and shape_v[0] != n):
        raise ParameterError("vehicle", f"must be one vehicle or a batch of one per run (n = {n})", shape_v)
    keep_tracks = check_count("keep_tracks", keep_tracks, 0, "must be between 0 and n")
    if keep_tracks > n:
        raise ParameterError("keep_tracks", "must be between 0 and n", keep_tracks)
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ParameterError("seed", "must be an integer", seed)
    speed_d = as_distribution(current_speed, "speed")
    direction = as_distribution(Uniform(0.0, 360.0) if current_direction is None else current_direction, "direction")
    vertical = as_distribution(Uniform(-10.0, 10.0) if current_vertical is None else current_vertical, "direction")
    duration = check_scalar("duration", duration, "must be > 0 (s)", lambda v: v > 0)
    settle = check_scalar("settle", settle, "must be >= 0 (s) and below the duration",
                          lambda v: 0 <= v < duration)
    depth = check_scalar("depth", depth, "must be a finite set depth (m)")
    keys = jax.random.split(jax.random.PRNGKey(int(seed)), 3)
    cs = np.asarray(speed_d.sample(keys[0], n))
    cd = np.deg2rad(np.asarray(direction.sample(keys[1], n)))
    ca = np.deg2rad(np.asarray(vertical.sample(keys[2], n)))
    if not np.all(np.abs(ca) <= math.pi / 2):
        raise ParameterError("current_vertical", "must draw angles within +-90 degrees", vertical.to_text())
    if autopilot is None:
        autopilot = DepthAutopilot.from_trim(trim(vehicle, speed, thrust=thrust))
    elif isinstance(autopilot, LineOfSight3D):
        if depth != 0.0:
            raise ParameterError("depth", "is the path's with a LineOfSight3D autopilot: leave it at 0", depth)
    elif not isinstance(autopilot, DepthAutopilot):
        raise ParameterError("autopilot", "must be a remus_jax.sixdof.DepthAutopilot or LineOfSight3D",
                             type(autopilot).__name__)
    pilot = (autopilot if isinstance(autopilot, LineOfSight3D) else
             eqx.tree_at(lambda p: p.depth, autopilot, float_array(np.full(n, depth))))
    sim = simulate_closed_loop6(vehicle, pilot, duration, thrust=thrust, speed=speed,
                                current=Current3D(speed=cs, direction=cd, vertical_angle=ca), ts=ts, method=method)
    late = sim.ts[0] >= settle
    return MonteCarlo6(current_speed=cs, current_direction=cd, current_vertical=ca,
                       depth_error_rms=np.sqrt(sim.depth_error_sq / duration),
                       depth_error_max=np.max(np.abs(sim.depth_error[:, late]), axis=1),
                       final_depth_error=sim.depth_error[:, -1], cross_track_rms=np.sqrt(sim.cross_track_sq / duration),
                       final_pitch=sim.states[:, -1, _THETA], status=np.asarray(sim.status),
                       tracks=jax.tree.map(lambda a: a[:keep_tracks], sim) if keep_tracks else None)
