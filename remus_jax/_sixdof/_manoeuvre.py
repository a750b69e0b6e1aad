"""3-D manoeuvres of the 6-DOF model (docs/sixdof.md, "3-D manoeuvres"), each from the
level trim (`trim`: straight running with the propeller torque's roll offset) unless
told otherwise: the turning circle with its roll and depth change (`turning_circle6`,
heading measured by the Euler angle psi, the 3-DOF definitions of advance, transfer and
tactical diameter: docs/manoeuvres.md, "Turning circle") and the open-loop stern-plane
step (`stern_plane_step`)."""

from __future__ import annotations

import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot
from .._errors import ParameterError
from .._integrate._methods import AbstractBatchMethod, Lanes, check_method
from .._manoeuvre._setup import _check_chunking
from .._misc import pad_to_multiple
from .._sharding import device_map, gather, put
from .._results import Result, result_field
from .._status import Status
from .._validate import as_states, batch_shape, check_count, check_deflection, check_scalar, number_array
from .._vehicle import Vehicle
from ._field import COS_LIMIT, SixDofField
from ._model import compile_model6
from ._simulate import simulate6
from ._trim import trim

__all__ = ["TurningCircle6", "turning_circle6", "SternPlaneStep", "stern_plane_step", "PitchZigzag", "pitch_zigzag",
           "along_across"]

#: Component indices of the 12-state vector used here (x_N, y_E, z_D, phi, theta, psi).
_X, _Y, _Z, _PHI, _THETA, _PSI = 6, 7, 8, 9, 10, 11


def along_across(x, y, x0, y0, psi0):
    """The distances along and across the original heading `psi0` (rad) from (`x0`, `y0`)
    to the earth positions (`x`, `y`) (m): advance and transfer at 90 deg of heading
    change, the tactical diameter (the size across) at 180 deg (docs/manoeuvres.md,
    "Turning circle"; at psi0 = 0 from the origin: x and |y|).

    **Arguments:** positions and the start's position and heading (arrays, broadcast).

    **Returns:** `(along, |across|)`.
    """
    dx, dy = x - x0, y - y0
    return dx * np.cos(psi0) + dy * np.sin(psi0), np.abs(-dx * np.sin(psi0) + dy * np.cos(psi0))


class _LaneField(eqx.Module):
    """`SixDofField` with the model and the fin angles of each lane in `args` (gathered with
    the lanes): `args = (model, rudder, planes, reference, target, ...)`."""

    def __call__(self, t, y, args):
        model, dr, ds = args[:3]
        return SixDofField(model, rudder=dr, planes=ds)(t, y)


def _heading_event(t, y, args):
    """The heading change |psi - psi0| reaching the lane's target (rad)."""
    return jnp.abs(y[_PSI] - args[3]) - args[4]


def _pitch_event(t, y, args):
    """`args[5]` 0: the pitch change theta - theta0 reaching the signed target `args[4]`
    (rad); 1: the pitch rate theta' (S11) passing 0 (an extremum of the pitch)."""
    cross = jnp.sign(args[4]) * (y[_THETA] - args[3]) - jnp.abs(args[4])
    rate = jnp.cos(y[_PHI]) * y[4] - jnp.sin(y[_PHI]) * y[5]
    return jnp.where(args[5] == 0, cross, rate)


_EVENTS = {"heading": _heading_event, "pitch": _pitch_event}


@eqx.filter_jit
def _to_event_program(method: AbstractBatchMethod, y0, t1, args, bound, event: str = "heading"):
    """Each lane from `y0` until its `event` (`"heading"`: `_heading_event`, `"pitch"`:
    `_pitch_event`) or `t1`: the state there, its time and status (`not_reached` where the
    event did not come by `t1`, `euler_singular` where the pitch came within 0.1 deg of
    +-90 deg). The event goes by name, so that the program has a stable key
    (remus_jax/_aot.py)."""
    sol = method.solve(_LaneField(), y0, 0.0, t1, args, event=_EVENTS[event], bound=bound)
    singular = jnp.cos(sol.final[:, _THETA]) < COS_LIMIT
    ok = sol.status == Status.success
    status = jnp.where(ok & singular, Status.euler_singular,
                       jnp.where(ok & jnp.isnan(sol.t_event), Status.not_reached, sol.status))
    return sol.final, sol.t_event, status.astype(jnp.int32)


def _to_event(method: AbstractBatchMethod, y0, t1, args, bound, event: str = "heading"):
    """`_to_event_program`, through its exported program where the CLI's cache is on (a
    warm command traces none of it; remus_jax/_aot.py)."""
    return _aot.call("to_event6", _to_event_program, method, y0, t1, args, bound, event, quick=False)


def _turn_chunk(consts, item, *, method):
    """One chunk of a batch of turning circles (`turning_circle6`): `item` = (y0, t1,
    model, dr, ds, psi0), one lane each, `consts` = the bound; 90 then 180 deg of heading
    change, as the one-chunk path runs them. **Returns:** `(y90, t90, s90, y180, t180,
    s180)`."""
    y0, t1, model, dr, ds, psi0 = item
    half = jnp.full_like(t1, math.pi / 2)
    y90, t90, s90 = _to_event(method, y0, t1, (model, dr, ds, psi0, half), consts)
    return (y90, t90, s90) + _to_event(method, y90, t1, (model, dr, ds, psi0, 2.0 * half), consts)


@functools.lru_cache(maxsize=None)
def _turn_solver(method: AbstractBatchMethod):
    return functools.partial(_turn_chunk, method=method)


class _Outcome(Result):
    """A manoeuvre's result with a `status` field: `ok` whether each item's is `success`."""

    @property
    def ok(self):
        """Whether each item's status is `success`."""
        return self.status == Status.success


class TurningCircle6(_Outcome):
    """6-DOF turning circles (`turning_circle6`; docs/sixdof.md, "3-D manoeuvres"): one
    item or a batch of shape (n_vehicles, n_rudders) (or either alone, by what was given),
    every field an array of that shape (numpy).

    **Arguments** (its fields): `rudder` (rad) the rudder angle stepped to at t = 0;
    `stern_plane` (rad) the stern-plane angle held (the trim's, or as given); `advance` and `transfer`
    (m) the distances along and across the original heading when the heading change
    (the Euler angle psi) reaches 90 deg, `tactical_diameter` (m) the distance across it
    at 180 deg (the 3-DOF definitions, `along_across`); `roll` (rad) the roll at 180 deg
    (the turn's steady heel by then); `depth_change` (m) z_D at 180 deg less at the start
    (positive: deeper); `time_90`, `time_180` (s); `length` L (m); `status` a
    `remus_jax.Status` code (`not_reached` where 180 deg was not reached within the time
    allowed; a 90-deg number is kept where that one was reached, the others are NaN).
    `to_dict()` writes `rudder_deg`, `stern_plane_deg`, `advance`, `transfer`,
    `tactical_diameter`, `roll_deg`, `depth_change`, `time_90`, `time_180`, `length`,
    `status`.
    """

    rudder: Any = result_field(("rudder_deg", "deg"))
    stern_plane: Any = result_field(("stern_plane_deg", "deg"))
    advance: Any
    transfer: Any
    tactical_diameter: Any
    roll: Any = result_field(("roll_deg", "deg"))
    depth_change: Any
    time_90: Any
    time_180: Any
    length: Any
    status: Any = result_field(status=True)


def _check_lanes(method) -> Lanes:
    method = check_method(Lanes() if method is None else method)
    if not (method.supports_events and method.supports_own_t1):
        raise ParameterError("method", "the 6-DOF manoeuvres locate their events on the lanes integrator: give "
                             "remus_jax.Lanes(rtol, atol, max_steps)", type(method).__name__)
    if not getattr(method, "compaction", True):
        raise ParameterError("method.compaction", "manoeuvres always compact their lanes (each ends at its own "
                             "event); leave it True", method.compaction)
    return method


def _rudders(rudder, vehicle) -> np.ndarray:
    """The turning circle's rudder angles (rad): a number or a 1-D array, finite, nonzero,
    within the rudders' maximum deflection."""
    number_array("rudder", rudder)
    a = np.asarray(rudder, dtype=float)
    if a.ndim > 1 or a.size < 1 or not np.all(np.isfinite(a)):
        raise ParameterError("rudder", "must be a finite rudder angle in rad or a 1-D array of them",
                             a.tolist())
    check_deflection(a, vehicle, "rudder", "rudder")
    if np.any(a == 0):
        raise ParameterError("rudder", "must be nonzero (a rudder angle of 0 gives no turn)", 0.0)
    return a


def turning_circle6(vehicle: Vehicle, rudder=None, *, thrust=None, speed=None, start=None, planes=None,
                    method: AbstractBatchMethod | None = None, max_time=None, chunk: int = 1024,
                    devices=None) -> TurningCircle6:
    """6-DOF turning circles of one vehicle or a batch, at one rudder angle or several, in
    one compiled program per heading target (docs/sixdof.md, "3-D manoeuvres").

    Each item starts from the level trim at the speed (`trim`: straight running at
    constant depth with the propeller torque's roll offset, the stern planes and rudders
    at their trim angles), at the origin with psi = 0, or from `start`; at t = 0 the
    rudder steps to its angle, the stern planes stay at the trim's (or at `planes`). The
    heading change |psi - psi0| (the Euler angle, continuous, not wrapped) is followed to
    90 and then 180 deg, each located on the integrator's dense output (an event of
    `remus_jax.Lanes`).

    **Arguments:**

    - `vehicle`: one 6-DOF vehicle (`preset(name, dof=6)`) or a batch with one leading axis.
    - `rudder`: the rudder angle (rad), a number or a 1-D array, nonzero, within the
      rudders' maximum deflection (positive turns to port). Default: the maximum
      deflection (the smallest of a batch's).
    - `thrust`, `speed`: as `trim` (at most one; neither: U = 1.5 m/s, T = -Xu|u| U^2).
    - `start`: None (the trim) or a (12,) state (velocities relative to the water) to start
      every item from.
    - `planes`: the stern-plane angle held (rad, within the planes' maximum deflection);
      default the trim's. With both `start` and `planes` given no trim is computed.
    - `method`: a `remus_jax.Lanes` (its tolerances and step budget; default `Lanes()`).
    - `max_time`: the time allowed for each of 90 and 180 deg (s; default 400 L/U0).
    - `chunk`, `devices`: as for `remus_jax.turning_test`: a batch of more than `chunk`
      items (a multiple of 8; default 1024) runs in chunks of `chunk` lanes, in one
      compiled call, split across `devices` (default: all of JAX's), each device running
      its chunks one after another; one chunk runs on JAX's default device. The numbers
      do not depend on the chunk or the device count (to rounding).

    **Returns:** a `TurningCircle6` of shape (n_vehicles, n_rudders) (the vehicle's batch
    axis, none for one vehicle; the rudder's, none for one angle), a status per item. A
    trim that does not exist is `trim`'s `ParameterError` for one vehicle, and the item's
    status (`planes_saturated`, `not_converged`) in a batch.
    """
    if not isinstance(vehicle, Vehicle):
        raise ParameterError("vehicle", "turning_circle6 takes a remus_jax.Vehicle", type(vehicle).__name__)
    method = _check_lanes(method)
    chunk, devices = _check_chunking(chunk, devices)
    shape_v = batch_shape(vehicle)
    if len(shape_v) > 1:
        raise ParameterError("vehicle", "must be one vehicle or a batch with one leading axis", shape_v)
    model = compile_model6(vehicle, thrust, speed=speed)
    rudder = float(np.min(np.asarray(vehicle.rudder.max_deflection))) if rudder is None else rudder
    rudders = _rudders(rudder, vehicle)
    if planes is not None:
        planes = check_deflection(check_scalar("planes", planes, "must be a finite stern-plane angle (rad)"),
                                  vehicle, "planes", "planes")
    nv = shape_v[0] if shape_v else 1
    nr = rudders.size
    idx = np.repeat(np.arange(nv), nr)
    n = idx.size
    per = lambda a: np.broadcast_to(np.asarray(a), (nv,) + np.shape(a)[len(shape_v):])[idx]  # noqa: E731
    lanes_model = jax.tree.map(per, model)
    if start is None or planes is None:
        tr = trim(vehicle, speed, thrust=thrust)
        y0, ds, trim_status = per(tr.state), per(tr.stern_plane), per(tr.status)
    else:  # nothing taken from the trim
        trim_status = np.full(n, Status.success)
    if start is not None:
        y0 = np.broadcast_to(as_states(start, "start", (12,)), (n, 12)).copy()
    if planes is not None:
        ds = np.full(n, planes)
    dr = np.tile(rudders, nv)
    U0 = per(model.U0)
    length = per(model.length)
    t1 = (400.0 * length / U0) if max_time is None else np.full(n, check_scalar(
        "max_time", max_time, "must be > 0 (s)", lambda v: v > 0))
    bound = 100.0 * float(np.max(U0))
    psi0 = y0[:, _PSI]
    dtype = jnp.result_type(float)
    f = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    if n <= chunk:
        # The lanes padded to the method's multiple (nearby batch sizes share one program).
        pad = lambda a: f(pad_to_multiple(np.asarray(a), method.batch_multiple))  # noqa: E731
        args = (jax.tree.map(pad, lanes_model), pad(dr), pad(ds), pad(psi0), pad(np.full(n, math.pi / 2)))
        y90, t90, s90 = (np.asarray(a)[:n] for a in _to_event(method, pad(y0), pad(t1), args, f(bound)))
        args = args[:4] + (pad(np.full(n, math.pi)),)
        y180, t180, s180 = (np.asarray(a)[:n] for a in _to_event(method, pad(y90), pad(t1), args, f(bound)))
    else:  # whole chunks, a multiple of the device count, split across the devices
        per = -(-n // (chunk * len(devices))) * chunk * len(devices)
        lanes = jax.tree.map(lambda a: np.asarray(pad_to_multiple(np.asarray(a, float), per)).reshape(
            (per // chunk, chunk) + np.shape(a)[1:]), (y0, t1, lanes_model, dr, ds, psi0))
        solve, mesh = device_map(_turn_solver(method), devices)
        out = gather(solve(put(f(bound), mesh, split=False), put(lanes, mesh, split=True)))
        y90, t90, s90, y180, t180, s180 = (a.reshape((per,) + a.shape[2:])[:n] for a in out)
    status = np.where(trim_status != Status.success, trim_status, np.where(s90 != Status.success, s90, s180))
    ok90 = (trim_status == Status.success) & (s90 == Status.success)
    ok = status == Status.success
    advance, transfer = along_across(y90[:, _X], y90[:, _Y], y0[:, _X], y0[:, _Y], psi0)
    _, tactical = along_across(y180[:, _X], y180[:, _Y], y0[:, _X], y0[:, _Y], psi0)
    shape = shape_v + np.shape(rudder)
    r = lambda a, good=ok: np.where(good, a, np.nan).reshape(shape)[()]  # noqa: E731
    return TurningCircle6(
        rudder=dr.reshape(shape)[()], stern_plane=ds.reshape(shape)[()], advance=r(advance, ok90),
        transfer=r(transfer, ok90), tactical_diameter=r(tactical), roll=r(y180[:, _PHI]),
        depth_change=r(y180[:, _Z] - y0[:, _Z]), time_90=r(t90, ok90), time_180=r(t90 + t180),
        length=length.reshape(shape)[()], status=status.astype(int).reshape(shape)[()])


def _check_about_trim(ds0, changes, vehicle, what):
    """Refuse stern-plane angles `ds0 + changes` (rad) beyond the planes' maximum
    deflection, saying that the trim's angle `ds0` is part of them (a ParameterError
    naming `angle`); `check_deflection` is the rule."""
    worst = float(changes[np.argmax(np.abs(ds0 + changes))])
    try:
        check_deflection(ds0 + changes, vehicle, "angle", "planes")
    except ParameterError as e:
        raise ParameterError("angle", f"the trim's stern-plane angle {math.degrees(ds0):+.4g} deg plus the {what} "
                             f"{math.degrees(worst):+.4g} deg is {math.degrees(ds0 + worst):+.4g} deg: {e.rule}",
                             float(f"{math.degrees(worst):.6g}")) from None


class SternPlaneStep(_Outcome):
    """An open-loop stern-plane step from the trim (`stern_plane_step`; docs/sixdof.md,
    "3-D manoeuvres"), one vehicle.

    **Arguments** (its fields, numpy): `stern_plane` (rad) the stern-plane angle during
    the step (the trim's plus the step); `ts` (m,) the save times (s); `pitch`, `roll`
    (m,) theta and phi there (rad) and `depth` (m,) z_D there (m, positive down), held
    where the run stopped; `max_pitch` (rad) the largest |theta| at the save times (its
    sign kept); `status` a `remus_jax.Status` code (`euler_singular` where the pitch came
    within 0.1 deg of +-90 deg). `to_dict()` writes `stern_plane_deg`, `ts`, `pitch_deg`,
    `depth`, `roll_deg`, `max_pitch_deg`, `status`.
    """

    stern_plane: Any = result_field(("stern_plane_deg", "deg"))
    ts: Any
    pitch: Any = result_field(("pitch_deg", "deg"))
    depth: Any
    roll: Any = result_field(("roll_deg", "deg"))
    max_pitch: Any = result_field(("max_pitch_deg", "deg"))
    status: Any = result_field(status=True)


def stern_plane_step(vehicle: Vehicle, angle=math.radians(-5.0), duration=10.0, *, thrust=None, speed=None,
                     ts=None, method: AbstractBatchMethod | str | None = None) -> SternPlaneStep:
    """The open-loop stern-plane step (docs/sixdof.md, "3-D manoeuvres"): from the level
    trim (`trim`) the stern planes step by `angle` at t = 0 (to the trim's angle plus
    `angle`), the rudders stay at the trim's; the pitch, depth and roll are reported up to
    `duration`. The model is open-loop unstable in pitch at cruise speed: a -5 deg step
    (nose up) pitches the vehicle up by tens of degrees within seconds; past theta near
    +-90 deg the run stops (`euler_singular`, docs/sixdof.md, "The Euler singularity").

    **Arguments:** `vehicle` one 6-DOF vehicle; `angle` the step (rad, nonzero; default
    -5 deg; the planes' angle must stay within their maximum deflection); `duration` (s,
    > 0, default 10); `thrust`, `speed` as `trim`; `ts` the save times (default 101 from
    0 to `duration`); `method` as `simulate6`.

    **Returns:** a `SternPlaneStep`.
    """
    angle = check_scalar("angle", angle, "must be a nonzero stern-plane step (rad)", lambda v: v != 0)
    duration = check_scalar("duration", duration, "must be > 0 (s)", lambda v: v > 0)
    tr = trim(vehicle, speed, thrust=thrust)
    if tr.shape != ():
        raise ParameterError("vehicle", "stern_plane_step takes a single vehicle, not a batch")
    ds = float(tr.stern_plane) + angle
    _check_about_trim(float(tr.stern_plane), np.asarray([angle]), vehicle, "step")
    ts = np.linspace(0.0, duration, 101) if ts is None else ts
    sim = simulate6(vehicle, duration, np.asarray(tr.state), thrust=thrust, speed=speed, rudder=float(tr.rudder),
                    planes=ds, ts=ts, method=method)
    ys = np.asarray(sim.ys)
    pitch = ys[:, _THETA]
    k = int(np.nanargmax(np.abs(pitch)))
    return SternPlaneStep(stern_plane=np.float64(ds), ts=np.asarray(sim.ts), pitch=pitch, depth=ys[:, _Z],
                          roll=ys[:, _PHI], max_pitch=np.float64(pitch[k]), status=int(sim.status))


class PitchZigzag(_Outcome):
    """Pitch zig-zags (`pitch_zigzag`; docs/sixdof.md, "3-D manoeuvres"), one or a batch
    of angles (numpy; shape of `angle`).

    **Arguments** (its fields): `angle` (rad) the stern-plane change and the pitch change
    at which it is reversed; `stern_plane` (rad) the trim's stern-plane angle, about
    which the planes switch; `first_overshoot`, `second_overshoot` (rad) how far the pitch
    change goes beyond +angle after the first reversal and beyond -angle after the second;
    `period` (s) the time from the first reversal to the third; `time_first` (s) the time
    of the first reversal; `status` a `remus_jax.Status` code (`not_reached` where a
    reversal or an extremum did not come within the time allowed; the numbers then NaN).
    With `pitch_zigzag(..., history=m)` also the time history, (..., 5 m) each, in time
    order, m samples evenly spaced over each of the five stages (a switching time appears
    twice, at the end of one stage and the start of the next): `ts` (s), `pitch` theta
    (rad), `planes` the stern-plane angle (rad) and `depth` z_D (m, positive down), NaN
    where the run stopped (else None). `to_dict()` writes `angle_deg`,
    `stern_plane_deg`, `first_overshoot_deg`, `second_overshoot_deg`, `period`,
    `time_first`, `status`, and with a history `ts`, `pitch_deg`, `planes_deg`, `depth`.
    """

    angle: Any = result_field(("angle_deg", "deg"))
    stern_plane: Any = result_field(("stern_plane_deg", "deg"))
    first_overshoot: Any = result_field(("first_overshoot_deg", "deg"))
    second_overshoot: Any = result_field(("second_overshoot_deg", "deg"))
    period: Any
    time_first: Any
    status: Any = result_field(status=True)
    ts: Any = result_field(optional=True, default=None)
    pitch: Any = result_field(("pitch_deg", "deg"), optional=True, default=None)
    planes: Any = result_field(("planes_deg", "deg"), optional=True, default=None)
    depth: Any = result_field(optional=True, default=None)


class _StageField(eqx.Module):
    """`SixDofField` on one stage of a manoeuvre in its own time tau = (t - t_a) / span in
    [0, 1] (the field autonomous, the fins held): `args = (model, rudder, planes, t_a,
    span)` of each lane, so that stages of different lengths share the save fractions."""

    def __call__(self, tau, y, args):
        model, dr, ds, t_a, span = args
        return tuple(span * d for d in SixDofField(model, rudder=dr, planes=ds)(t_a + tau * span, y))


@eqx.filter_jit
def _stage_history(method: AbstractBatchMethod, y0, args, fractions, bound):
    """Each lane's stage (`_StageField`) from `y0`, saved at `fractions` (m,) of it."""
    sol = method.solve(_StageField(), y0, 0.0, 1.0, args, ts=fractions, components=tuple(range(12)), bound=bound)
    return sol.saved, sol.status


def pitch_zigzag(vehicle: Vehicle, angle=math.radians(5.0), *, thrust=None, speed=None,
                 method: AbstractBatchMethod | None = None, max_time=None, history: int = 0) -> PitchZigzag:
    """The pitch zig-zag (docs/sixdof.md, "3-D manoeuvres"), the 3-DOF zig-zag's rule on
    the pitch: from the level trim (`trim`) the stern planes step to the trim's angle less
    `angle` (nose up); when the pitch change theta - theta0 reaches +`angle` they switch to
    the trim's plus `angle`, when it reaches -`angle` back, and so on, the rudders at the
    trim's. Each reversal and each extremum of the pitch (theta' = 0) is an event on the
    lanes integrator's dense output.

    **Arguments:** `vehicle` one 6-DOF vehicle; `angle` (rad, > 0; a number or a 1-D
    array) the planes' change and the pitch change of the reversals (the planes must stay
    within their maximum deflection); `thrust`, `speed` as `trim`; `method` a
    `remus_jax.Lanes` (default `Lanes()`); `max_time` the time allowed for each stage (s;
    default 400 L/U0); `history` (an integer, 0 or >= 2; default 0, none) the samples of
    the time history on each stage: each stage integrated again from its recorded start
    with the planes held, by the same method, in one batch (`PitchZigzag.ts`, `pitch`,
    `planes`, `depth`).

    **Returns:** a `PitchZigzag` of the shape of `angle`.
    """
    method = _check_lanes(method)
    history = check_count("history", history, 0, "must be 0 (no history) or the samples a stage, >= 2")
    if history == 1:
        raise ParameterError("history", "must be 0 (no history) or the samples a stage, >= 2", history)
    number_array("angle", angle)
    a = np.atleast_1d(np.asarray(angle, dtype=float))
    if a.ndim != 1 or not np.all(np.isfinite(a) & (a > 0)):
        raise ParameterError("angle", "must be > 0 (rad), a number or a 1-D array", np.asarray(angle).tolist())
    model = compile_model6(vehicle, thrust, speed=speed)
    tr = trim(vehicle, speed, thrust=thrust)
    if tr.shape != ():
        raise ParameterError("vehicle", "pitch_zigzag takes a single vehicle, not a batch")
    ds0 = float(tr.stern_plane)
    _check_about_trim(ds0, np.concatenate([-a, a]), vehicle, "zig-zag angle")
    n = a.size
    y = np.broadcast_to(np.asarray(tr.state), (n, 12)).copy()
    theta0 = y[:, _THETA].copy()
    length, U0 = float(model.length), float(model.U0)
    t1 = np.full(n, 400.0 * length / U0 if max_time is None else check_scalar(
        "max_time", max_time, "must be > 0 (s)", lambda v: v > 0))
    dtype = jnp.result_type(float)
    pad = lambda x: jnp.asarray(pad_to_multiple(np.asarray(x), method.batch_multiple), dtype)  # noqa: E731
    lanes_model = jax.tree.map(lambda x: pad(np.broadcast_to(np.asarray(x), (n,) + np.shape(x))), model)
    dr = pad(np.full(n, float(tr.rudder)))
    # The stages: (planes' change, the event's signed target, 0 a reversal / 1 an extremum).
    stages = ((-1.0, 1.0, 0), (1.0, 1.0, 1), (1.0, -1.0, 0), (-1.0, -1.0, 1), (-1.0, 1.0, 0))
    status = np.full(n, Status.success)
    t = np.zeros(n)
    out, starts = [], []
    bound = jnp.asarray(100.0 * U0, dtype)
    for change, target, mode in stages:
        args = (lanes_model, dr, pad(ds0 + change * a), pad(theta0), pad(target * a), pad(np.full(n, mode)))
        starts.append((y, t, ds0 + change * a))
        y_, te, st = (np.asarray(x)[:n] for x in _to_event(method, pad(y), pad(t1), args, bound, "pitch"))
        status = np.where(status == Status.success, st, status)
        y, t = y_, t + te
        out.append((y[:, _THETA] - theta0, t.copy()))
    ok = status == Status.success
    shape = np.shape(angle)
    r = lambda x: np.where(ok, x, np.nan).reshape(shape)[()]  # noqa: E731
    extra = {} if not history else _zigzag_history(method, model, float(tr.rudder), starts, out, ok, history, bound,
                                                   shape)
    return PitchZigzag(angle=a.reshape(shape)[()], stern_plane=np.float64(ds0), first_overshoot=r(out[1][0] - a),
                       second_overshoot=r(-out[3][0] - a), period=r(out[4][1] - out[0][1]),
                       time_first=r(out[0][1]), status=status.astype(int).reshape(shape)[()], **extra)


def _zigzag_history(method, model, dr, starts, out, ok, m: int, bound, shape) -> dict:
    """The pitch zig-zag's time history (`pitch_zigzag(..., history=m)`): the five stages
    of every item (their starts `starts`, their ends the times of `out`) integrated again
    in one batch of lanes, each in its own time (`_StageField`), saved at m evenly spaced
    fractions; NaN where the run did not succeed."""
    n = ok.size
    stages = len(starts)
    y0 = np.concatenate([y for y, _, _ in starts])  # stage-major: lane k * n + i
    t_a = np.concatenate([t for _, t, _ in starts])
    t_b = np.concatenate([t_end for _, t_end in out])
    span = t_b - t_a
    ds = np.concatenate([d for _, _, d in starts])
    good = np.tile(ok, stages) & np.isfinite(span) & (span > 0)
    span = np.where(good, span, 1.0)  # a stage that is not there: a short dummy, dropped
    y0 = np.where(good[:, None], y0, np.nan_to_num(y0))
    dtype = jnp.result_type(float)
    pad = lambda x: jnp.asarray(pad_to_multiple(np.asarray(x, float), method.batch_multiple), dtype)  # noqa: E731
    lanes_model = jax.tree.map(lambda x: pad(np.broadcast_to(np.asarray(x), (stages * n,) + np.shape(x))), model)
    fractions = np.append(np.arange(m - 1) / (m - 1), 1.0)  # evenly spaced, the end exactly 1
    saved, status = _stage_history(method, pad(y0), (lanes_model, pad(np.full(stages * n, dr)), pad(ds), pad(t_a),
                                                     pad(span)), jnp.asarray(fractions, dtype), bound)
    good = good & (np.asarray(status)[:stages * n] == Status.success)
    ys = np.where(good[:, None, None], np.asarray(saved)[:stages * n], np.nan)
    # the save times as `jnp.linspace` spaces them (each stage's ends exactly its switching times)
    ts = np.where(good[:, None], t_a[:, None] * (1.0 - fractions) + t_b[:, None] * fractions, np.nan)
    planes = np.where(good[:, None], np.broadcast_to(ds[:, None], ts.shape), np.nan)
    # (stages, n, m) -> (n, stages m): each item's stages in time order
    each = lambda x: np.moveaxis(x.reshape((stages, n) + x.shape[1:]), 0, 1).reshape(  # noqa: E731
        (n, stages * m) + x.shape[2:]).reshape(shape + (stages * m,) + x.shape[2:])
    return dict(ts=each(ts), pitch=each(ys[..., _THETA]), planes=each(planes), depth=each(ys[..., _Z]))
