"""Level trim of the 6-DOF model (docs/sixdof.md, "Trim"): straight running at constant
depth with W != B, the stern-plane angle, pitch, roll and rudder angle solved (and the
thrust, with the horizontal speed held), by Newton's method on the one vector field
`rates6`; and the largest net buoyancy the stern planes can hold (`max_buoyancy`).

The unknowns are taken from the trim vector (u, v, w, phi, theta, dr, ds, B, T) (`NAMES`):
a `free` tuple of indices says which are solved, the others are given. The residual is
`rates6` at p = q = r = 0 (so the Euler rates vanish): the six accelerations and z_D',
and with the speed held the horizontal ground speed less U.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .. import _aot
from .._errors import ParameterError
from .._results import Record, Result, result_field
from .._status import Status
from .._validate import check_single, concrete
from .._vehicle import DEFAULT_SPEED, Vehicle
from ._field import rates6
from ._model import Model6, compile_model6

__all__ = ["Trim", "trim", "MaxBuoyancy", "max_buoyancy", "trim_model", "map_models", "NAMES"]

#: The trim vector's components: body velocities (m/s), roll and pitch (rad), rudder and
#: stern-plane angles (rad), buoyancy B (N) and thrust T (N).
NAMES = ("u", "v", "w", "phi", "theta", "dr", "ds", "B", "T")
_U, _V, _W, _PHI, _THETA, _DR, _DS, _B, _T = range(9)
#: The unknowns of a trim: (u, v, w, phi, theta, dr, ds), and T with the speed held.
TRIM_FREE = (_U, _V, _W, _PHI, _THETA, _DR, _DS)
#: The unknowns on the trim branch followed in pitch (`max_buoyancy`): theta given, B solved.
BRANCH_FREE = (_U, _V, _W, _PHI, _DR, _DS, _B)

#: Newton's tolerances (on the step, relative and absolute) and the largest residual
#: (m/s^2, rad/s^2, m/s) a converged trim may have.
RTOL = ATOL = 1e-12
RESIDUAL = 1e-9
_MAX_STEPS = 64


def trim_model(model: Model6, full) -> Model6:
    """`model` with the buoyancy and thrust of the trim vector `full` (`NAMES`)."""
    return eqx.tree_at(lambda m: (m.B, m.thrust), model, (full[_B], full[_T]))


def _state(full) -> tuple:
    """The 12 components of the trim's state: (u, v, w), p = q = r = 0, at the origin,
    attitude (phi, theta, 0)."""
    z = 0.0 * full[_U]
    return (full[_U], full[_V], full[_W], z, z, z, z, z, z, full[_PHI], full[_THETA], z)


def _residual(full, model: Model6, speed, hold: bool):
    """The trim equations at the trim vector `full`: `rates6`'s accelerations and z_D'
    (7), and with `hold` the horizontal ground speed less `speed`."""
    d = rates6(trim_model(model, full), 0.0, _state(full), None, full[_DR], full[_DS])
    res = [*d[:6], d[8]]
    if hold:
        res.append(jnp.hypot(d[6], d[7]) - speed)
    return jnp.stack(res)


def _solve(model: Model6, speed, known, z0, free: tuple, hold: bool):
    """Newton's method (optimistix, ImplicitAdjoint: differentiable in `model`, `speed`
    and `known`) for the components `free` of the trim vector, the others from `known`.
    Returns (the full trim vector, converged)."""
    idx = jnp.asarray(free)

    def fn(z, args):
        model, speed, known = args
        return _residual(known.at[idx].set(z), model, speed, hold)

    sol = optx.root_find(fn, optx.Newton(rtol=RTOL, atol=ATOL), z0, (model, speed, known), max_steps=_MAX_STEPS,
                         throw=False)
    full = known.at[idx].set(sol.value)
    res = _residual(full, model, speed, hold)
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.abs(res) < RESIDUAL) & jnp.all(jnp.isfinite(full))
    return full, ok


def _guess(model: Model6, speed, hold: bool):
    """The neutral trim as the start: u = U (the speed held, or the thrust's U0), phi from
    the roll balance K_prop = zg W sin(phi) (S6), every other unknown 0; B and T the model's."""
    # zg W = 0 (the CG at the CB) has no righting moment: start level (0/0 would be NaN).
    den = model.zg * model.W
    s = jnp.where(den != 0, jnp.clip(model.K_prop / jnp.where(den != 0, den, 1.0), -1.0, 1.0), 0.0)
    u = speed if hold else model.U0
    z = 0.0 * u
    return jnp.stack([u, z, z, jnp.arcsin(s), z, z, z, model.B + z, model.thrust + z])


def _free(hold: bool) -> tuple:
    return TRIM_FREE + ((_T,) if hold else ())


def _trim_one(model: Model6, speed, limit, hold: bool):
    """One trim (unbatched model): the trim vector and its status."""
    free = _free(hold)
    full0 = _guess(model, speed, hold)
    full, ok = _solve(model, speed, full0, full0[jnp.asarray(free)], free, hold)
    level = jnp.abs(full[_THETA]) < 0.5 * jnp.pi * (1 - 1e-6)
    status = jnp.where(ok & level, jnp.where(jnp.abs(full[_DS]) <= limit * (1 + 1e-12), Status.success,
                                             Status.planes_saturated), Status.not_converged)
    return full, status.astype(jnp.int32)


def map_models(fn, model: Model6, *args):
    """`fn(model, *args)` of one model, mapped over a batch of models (`jax.vmap` over its
    flattened leading axes; `args` broadcast to the batch shape); a single model: `fn` itself.
    Each output gets the batch's leading axes."""
    shape = jnp.shape(model.U0)
    if shape == ():
        return fn(model, *args)
    n = math.prod(shape)
    flat = jax.tree.map(lambda x: x.reshape((n,) + x.shape[len(shape):]), model)
    flat_args = [jnp.broadcast_to(a, shape).reshape(n) for a in args]
    out = jax.vmap(fn)(flat, *flat_args)
    return jax.tree.map(lambda x: x.reshape(shape + x.shape[1:]), out)


@eqx.filter_jit
def _trim_batch(model: Model6, speed, limit, hold: bool):
    return map_models(lambda m, s, lm: _trim_one(m, s, lm, hold), model, speed, limit)


class Trim(Result):
    """A level trim (docs/sixdof.md, "Trim"): straight running at constant depth, one or a
    batch (leading axes of the vehicles' batch shape).

    **Arguments** (its fields, jax arrays): `state` (..., 12) the trim state (u, v, w, p,
    q, r, x_N, y_E, z_D, phi, theta, psi) with p = q = r = 0, at the origin, psi = 0;
    `stern_plane` ds and `rudder` dr (rad); `pitch` theta and `roll` phi (rad); `thrust`
    T (N); `speed` the horizontal ground speed (m/s); `status` a `remus_jax.Status` code:
    `success`, `planes_saturated` (the trim needs |ds| beyond the planes' maximum
    deflection) or `not_converged` (no trim found: beyond the fold of the trim branch no
    level trim exists whatever the deflection); every number of an item that is not
    `success` is NaN.
    `to_dict()` writes `stern_plane_deg`, `pitch_deg`, `thrust`, `speed`, `roll_deg`,
    `rudder_deg`, `state` and `status`.
    """

    state: Any
    stern_plane: Any = result_field(("stern_plane_deg", "deg"))
    pitch: Any = result_field(("pitch_deg", "deg"))
    thrust: Any = result_field()
    speed: Any = result_field()
    roll: Any = result_field(("roll_deg", "deg"))
    rudder: Any = result_field(("rudder_deg", "deg"))
    status: Any = result_field(status=True)

    _ORDER = ("stern_plane_deg", "pitch_deg", "thrust", "speed", "roll_deg", "rudder_deg", "state", "status")

    @property
    def ok(self):
        """Whether each trim's status is `success`."""
        return self.status == Status.success


def _masked(full, status):
    """The trim vectors `full` where `status` is `success`, NaN elsewhere (a trim that does
    not exist has no numbers: Newton's last iterate is not one)."""
    return jnp.where((status == Status.success)[..., None], full, jnp.nan)


def _result(full, status) -> Trim:
    """The `Trim` of raw trim vectors `full` (..., 9): NaN where `status` is not `success`."""
    full = _masked(full, status)
    speed_of = _horizontal_speed(full)
    state = jnp.stack(_state(tuple(jnp.moveaxis(full, -1, 0))), axis=-1)
    return Trim(state=state, stern_plane=full[..., _DS], pitch=full[..., _THETA], thrust=full[..., _T],
                speed=speed_of, roll=full[..., _PHI], rudder=full[..., _DR], status=status)


def _compile(vehicle, speed, hold_speed, thrust, where):
    """The model of a trim: the fixed thrust (`thrust`, or -Xu|u| U^2) or, with the speed
    held, the speed's thrust as the first guess of T."""
    if not isinstance(hold_speed, (bool, np.bool_)):
        raise ParameterError("hold_speed", "must be True or False", hold_speed)
    if hold_speed and thrust is not None:
        raise ParameterError("thrust", f"{where}: with hold_speed the thrust is solved; give none", thrust)
    if thrust is not None and speed is not None:
        raise ParameterError("thrust, speed", f"{where}: give at most one of the two (neither: U = 1.5 m/s)")
    if not isinstance(vehicle, Vehicle):
        raise ParameterError("vehicle", f"{where} takes a remus_jax.Vehicle", type(vehicle).__name__)
    for name, value in (("speed", speed), ("thrust", thrust)):
        shape = value.shape if isinstance(value, jax.Array) else np.shape(value)
        if value is not None and not isinstance(value, str) and shape != ():
            raise ParameterError(name, f"{where}: must be a single number (one {name} per call; a batch of "
                                 f"vehicles is batched, not the {name})", f"shape {shape}")
    model = compile_model6(vehicle, thrust, speed=None if thrust is not None else
                           (DEFAULT_SPEED if speed is None else speed))
    return model, (model.U0 if speed is None else jnp.asarray(speed, jnp.result_type(float)))


def _horizontal_speed(full):
    """The horizontal ground speed of trim vectors (..., 9), from the kinematics (S10)."""
    u, v, w, phi, theta = (full[..., i] for i in (_U, _V, _W, _PHI, _THETA))
    sp, cp, st, ct = jnp.sin(phi), jnp.cos(phi), jnp.sin(theta), jnp.cos(theta)
    return jnp.hypot(ct * u + st * sp * v + cp * st * w, cp * v - sp * w)


def trim(vehicle: Vehicle, speed=None, *, hold_speed: bool = False, thrust=None) -> Trim:
    """Level straight running at constant depth (docs/sixdof.md, "Trim"): `rates6` = 0 with
    p = q = r = 0 and z_D' = 0, for the unknowns (u, v, w, phi, theta, dr, ds), and the
    thrust T with `hold_speed`. With W != B the planes and pitch hold the net buoyancy;
    the propeller torque rolls the vehicle (phi), and the weight's body-y component
    (W - B) cos(theta) sin(phi) is balanced by a sideslip v and the rudder angle dr.
    Newton's method (optimistix) from the neutral trim; differentiable in the vehicle (the
    implicit function theorem, optimistix's ImplicitAdjoint).

    **Arguments:**

    - `vehicle`: one 6-DOF vehicle or a batch (`preset(name, dof=6)`).
    - `speed`: U (m/s, > 0; default 1.5): the thrust is T = -Xu|u| U^2, or with
      `hold_speed` the horizontal ground speed is U and T is solved.
    - `hold_speed`: hold the horizontal speed (True) or the thrust (False, default).
    - `thrust`: a fixed thrust T (N) instead of -Xu|u| U^2 (not with `speed` or
      `hold_speed`).

    **Returns:** a `Trim` (batch shape of the vehicle). For one vehicle (concrete values) a
    trim that does not exist is a `ParameterError` on `vertical.B` that gives the largest
    net buoyancy the planes hold at that speed (`max_buoyancy`); a batch (or a traced
    vehicle) reports it per item in `status` (`planes_saturated`, `not_converged`).
    """
    model, speed_arg = _compile(vehicle, speed, hold_speed, thrust, "trim")
    # Exported ahead of time where the CLI's cache is on: a warm command traces none of it (remus_jax/_aot.py).
    full, status = _aot.call("trim6", _trim_batch, model, speed_arg, vehicle.planes.max_deflection, bool(hold_speed))
    code = concrete(status)
    if code is not None and code.shape == () and int(code) != Status.success and _is_concrete(vehicle):
        zg_w = np.asarray(vehicle.vertical.zg) * np.asarray(vehicle.vertical.W)
        if zg_w == 0:  # no righting moment: the roll (and, with W = B, the pitch) is neutral
            raise ParameterError("vertical.zg", "must be != 0 for a level trim: with the centre of gravity at "
                                 "the centre of buoyancy nothing rights the roll, so no unique trim exists "
                                 "(give the start state yourself, e.g. sixdof.initial_state)", 0.0)
        raise _no_trim(vehicle, speed, hold_speed, thrust, full, status)
    return _result(full, status)


def _is_concrete(tree) -> bool:
    return all(concrete(x) is not None for x in jax.tree.leaves(tree))


def _no_trim(vehicle, speed, hold_speed, thrust, full, status) -> ParameterError:
    """The refusal of a trim that does not exist (`full`, `status` the raw trim vector of
    one vehicle and its code), with the largest buoyancy the planes hold."""
    v = vehicle.vertical
    excess = float(v.B) - float(v.W)
    U = float(_horizontal_speed(full)) if speed is None and thrust is not None else (DEFAULT_SPEED if speed is None else
                                                                        float(speed))
    at = f"at {U:.6g} m/s" + (f" (thrust {float(thrust):.6g} N)" if thrust is not None else "")
    why = (f"they would need {math.degrees(float(full[_DS])):.3f} deg, beyond their maximum "
           f"{math.degrees(float(vehicle.planes.max_deflection)):.3f} deg"
           if int(status) == Status.planes_saturated else "no trim was found; past the fold of the trim branch "
           "none exists at any deflection")
    try:
        mb = max_buoyancy(vehicle, speed, hold_speed=hold_speed, thrust=thrust)
        held = mb.up if excess > 0 else mb.down
        largest = f"; the largest |B - W| they hold {at} is {held:.6f} N"
    except ParameterError:
        largest = "; the trim branch could not be followed to find the largest buoyancy they hold"
    return ParameterError("vertical.B", f"no level trim {at}: the stern planes cannot hold the net buoyancy "
                          f"B - W = {excess:.6g} N ({why}){largest}")


class MaxBuoyancy(Record):
    """The largest net buoyancy the stern planes hold in level trim (`max_buoyancy`).

    **Arguments** (its fields, floats): `up` the largest B - W > 0 (N) and `down` the
    largest W - B > 0 (N); `pitch_up`, `pitch_down` (rad) and `stern_plane_up`,
    `stern_plane_down` (rad) where they are reached; `limit_up`, `limit_down`: "planes"
    (the planes reach their maximum deflection there) or "fold" (the trim branch turns
    back first: no trim holds more, whatever the planes); `speed` (m/s) the speed asked for.
    """

    up: float
    down: float
    pitch_up: float = result_field(("pitch_up_deg", "deg"))
    pitch_down: float = result_field(("pitch_down_deg", "deg"))
    stern_plane_up: float = result_field(("stern_plane_up_deg", "deg"))
    stern_plane_down: float = result_field(("stern_plane_down_deg", "deg"))
    limit_up: str = "planes"
    limit_down: str = "planes"
    speed: float = 0.0


@eqx.filter_jit
def _branch(model: Model6, speed, theta, z0, hold: bool):
    """The trim with the pitch `theta` given and B solved (`BRANCH_FREE`, + T with `hold`),
    from the trim vector `z0`, and its derivative in theta (the implicit function theorem)."""
    free = BRANCH_FREE + ((_T,) if hold else ())
    idx = jnp.asarray(free)

    def at(th):
        known = z0.at[_THETA].set(th)
        return _solve(model, speed, known, known[idx], free, hold)

    (full, ok), (dfull, _) = jax.jvp(at, (theta,), (jnp.ones_like(theta),))
    return full, ok, dfull


def max_buoyancy(vehicle: Vehicle, speed=None, *, hold_speed: bool = False, thrust=None, step_deg: float = 0.5,
                 theta_max_deg: float = 80.0) -> MaxBuoyancy:
    """The largest net buoyancy |B - W| the stern planes hold in level trim at a speed
    (`trim`'s conditions), with |ds| within the planes' maximum deflection, on the trim
    branch through the neutral trim (B = W).

    The branch is followed in pitch: theta given and (u, v, w, phi, dr, ds, B) (+ T)
    solved, theta stepped from 0 by `step_deg` each way. On it |B - W| grows with |theta|
    and so does |ds|; the answer is |B - W| where |ds| first reaches the maximum
    deflection (bisection in theta), or at the branch's fold in B if that comes first
    (dB/dtheta = 0, by bisection on the derivative from the implicit function theorem).

    **Arguments:** `vehicle` a single 6-DOF vehicle (its B is not used); `speed`,
    `hold_speed`, `thrust` as `trim`; `step_deg` the pitch step (deg); `theta_max_deg` how
    far in pitch the branch is followed.

    **Returns:** a `MaxBuoyancy`. A branch that cannot be followed is a `ParameterError`.
    """
    check_single(vehicle, "max_buoyancy")
    model, speed_arg = _compile(vehicle, speed, hold_speed, thrust, "max_buoyancy")
    hold = bool(hold_speed)
    model = eqx.tree_at(lambda m: m.B, model, model.W)
    limit = float(vehicle.planes.max_deflection)
    W = float(model.W)
    f64 = jnp.result_type(float)

    def solve(theta, z0):
        full, ok, d = _branch(model, speed_arg, jnp.asarray(theta, f64), z0, hold)
        return np.asarray(full), bool(ok), np.asarray(d)

    def bisect(g, a, b, z0):
        """The root of g(theta, trim vector) between a and b (g(a) < 0 <= g(b)), to 1e-13 rad."""
        for _ in range(200):
            if abs(b - a) <= 1e-13:
                break
            m = 0.5 * (a + b)
            full, ok, d = solve(m, z0)
            if not ok:
                raise ParameterError("vehicle", "max_buoyancy: the trim branch could not be refined")
            if g(full, d) < 0:
                a = m
            else:
                b = m
        return solve(b, z0)[0], b

    z0 = _guess(model, speed_arg, hold)
    out = {}
    h = math.radians(step_deg)
    for sign in (-1.0, 1.0):
        start, ok, d0 = solve(0.0, z0)
        if not ok:
            raise ParameterError("vehicle", f"max_buoyancy: no neutral trim at {float(speed_arg):.6g} m/s")
        pts = [(0.0, start, d0)]
        while True:
            th = pts[-1][0] + sign * h
            full, ok, d = solve(th, jnp.asarray(pts[-1][1]))
            if not ok or abs(th) > math.radians(theta_max_deg):
                raise ParameterError("vehicle", f"max_buoyancy: the trim branch at {float(speed_arg):.6g} m/s "
                                     f"cannot be followed past theta = {math.degrees(pts[-1][0]):.2f} deg")
            grows = (full[_B] - W) * d[_B] * sign > 0  # |B - W| still growing along the step
            if abs(full[_DS]) >= limit:
                s_ds = math.copysign(1.0, full[_DS])
                g = lambda f, d: s_ds * f[_DS] - limit  # noqa: E731  (< 0 before the limit)
                a, b = (pts[-1][0], th) if sign > 0 else (th, pts[-1][0])
                g_sorted = g if sign > 0 else (lambda f, d: -g(f, d))
                at, theta_at = bisect(g_sorted, a, b, jnp.asarray(pts[-1][1]))
                kind = "planes"
                break
            if not grows:
                # the fold lies between the previous point and this one: d|B - W|/dtheta = 0
                s_b = math.copysign(1.0, full[_B] - W)
                g = lambda f, d: -s_b * d[_B] * sign  # noqa: E731  (< 0 while |B - W| grows)
                a, b = (pts[-1][0], th) if sign > 0 else (th, pts[-1][0])
                g_sorted = g if sign > 0 else (lambda f, d: -g(f, d))
                at, theta_at = bisect(g_sorted, a, b, jnp.asarray(pts[-1][1]))
                kind = "fold"
                break
            pts.append((th, full, d))
        key = "up" if at[_B] > W else "down"
        out.update({key: abs(float(at[_B]) - W), "pitch_" + key: theta_at, "stern_plane_" + key: float(at[_DS]),
                    "limit_" + key: kind})
    if "up" not in out or "down" not in out:
        raise ParameterError("vehicle", "max_buoyancy: both pitch directions hold a buoyancy of the same sign")
    return MaxBuoyancy(speed=float(speed_arg), **out)
