"""Manoeuvres by simulation (ship practice, used here by analogy): the turning circle, the
zig-zag, the direct and reverse spiral and the pull-out; the first-order Nomoto model of
the yaw response; the IMO MSC.137(76) manoeuvring standards as a pass/fail table.

The physics is the one vector field (`remus_jax._fields`, Eq. 11 with the rudder term of
docs/theory.md, "Rudder deflection") in calm water; what this module adds is the rudder:

- **The actuator.** The rudder is an ideal rate-limited actuator: it moves towards its
  command at the rate limit `rudder_rate` (rad/s, `inf`: instantaneously) and holds it
  once reached. Under a command that is constant between instants, its angle is
  piecewise linear in time, `RudderRamp(t0, angle, rate)` on each piece, so every piece
  of a manoeuvre is a smooth problem and the integrator steps exactly onto every kink.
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

A later autopilot reuses the same pieces: a sampled autopilot gives a command per
sample, which the actuator follows as a `RudderRamp` per piece (see
docs/manoeuvres.md); the reverse spiral's yaw-rate controller here is such a
closed loop in continuous time (a PI law whose integral is one extra state).

Currents are left out (the standard tests are defined in calm water); rudder drag in
surge is neglected (docs/theory.md). Sign convention: with the rudders at the stern
(xfin < 0) a positive rudder angle turns the vehicle to port (r < 0).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._current import CalmWater
from ._equilibria import _scaled_rates
from ._errors import ParameterError
from ._fields import eq11_components, heading_kinematics, rates, vector_field
from ._integrate._lanes import lanes_final
from ._integrate._methods import Lanes, check_method
from ._integrate._status import LEFT_BOUNDS, MAX_STEPS, NON_FINITE, SOLVER_FAILED, SUCCESS
from ._misc import batch_shape, check_count, check_float64_leaves, number_array, pad_to_multiple, require_float64
from ._model import Model, compile_model
from ._sharding import check_devices, device_map, gather, put
from ._stability import hurwitz_stable as _hurwitz_stable
from ._stability import jacobian
from ._vehicle import Vehicle, check_vehicle

__all__ = [
    "MANOEUVRE_STATUS_NAMES",
    "RudderRamp",
    "TurningTest",
    "TurningTests",
    "turning_test",
    "turning_tests",
    "ZigZagTest",
    "ZigZagTests",
    "zigzag_test",
    "zigzag_tests",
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

NOT_REACHED, NOT_SETTLED = 5, 6
# A hold for a steady state ends once the relative state changes by less than
# SETTLE_RATE settle_tol U0 per L/U0: it is then within SETTLE_RATE / lambda settle_tol U0
# of the equilibrium, lambda the slowest decay rate in U0/L (at x0 of a straight-line-stable
# design, its stability margin). It counts as settled if it is within SETTLE_REACH
# settle_tol U0 of the polished equilibrium: decay rates down to 0.01 U0/L (margins of
# 0.05, `optimise_rudder`'s, settle). A smaller SETTLE_RATE would hold longer for every
# item and, at rtol 1e-8, come near the integrator's own noise in the rates.
SETTLE_RATE = 0.1
SETTLE_REACH = 10.0

#: Per-item status of a manoeuvre: the integration's codes (`remus_jax.STATUS_NAMES`)
#: and two of the manoeuvre's own: 5 a condition of the program (a heading, a yaw
#: check) was not met within `max_time` of the previous one; 6 a steady state was not
#: reached within the hold time (or the state reached is not a stable equilibrium).
MANOEUVRE_STATUS_NAMES = {
    SUCCESS: "success",
    MAX_STEPS: "max_steps_reached",
    NON_FINITE: "non_finite",
    SOLVER_FAILED: "solver_failed",
    LEFT_BOUNDS: "left_bounds",
    NOT_REACHED: "not_reached",
    NOT_SETTLED: "not_settled",
}

# The kinds of target of a program. SETTLE: a hold in which only the relative state is
# integrated (the position and heading are left where they were), for steady states: a
# third of the work of a step of the full state, which also computes the kinematics.
ABS_HEADING, HEADING, YAW_EXTREMUM, HOLD, SETTLE = 0, 1, 2, 3, 4


# ======================================================================================
# The actuator and the program runner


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


def _piece_field(t, y, a):
    """The lanes integrator's per-lane vector field of a piece (local time from 0), with
    the piece's rudder, linear in time: Eq. 11 (`eq11_components`) on the relative state
    (3 states), and with Eq. 16 (`heading_kinematics`) on (u, v, r, x, y, psi, cos psi,
    sin psi) (8 states): the heading's cosine and sine carried as states, c' = -r s,
    s' = r c, so that no step evaluates a cosine or sine (they were most of its work).
    Each lane's model rides in its arguments `a` (with the lanes, which the integrator
    gathers when it compacts them)."""
    m = a["model"]
    d = eq11_components(y[0], y[1], y[2], m.coefficients, m.thrust, a["angle"] + a["rate"] * t)
    if len(y) == 3:
        return d
    c, s = y[6], y[7]
    return d + heading_kinematics(y[0], y[1], y[2], c, s, CalmWater(), t) + (-y[2] * s, y[2] * c)


def _settled(t, y, a):
    """Negative once the relative state has stopped changing: |(u', v', r' L)| L/U0^2
    below `settle_rate`, the rudder at rest (elementwise; the lane's model rides in its
    arguments)."""
    m = a["model"]
    d = eq11_components(y[0], y[1], y[2], m.coefficients, m.thrust, a["angle"] + a["rate"] * t)
    scale = m.length / m.U0**2
    g = (d[0] ** 2 + d[1] ** 2 + (d[2] * m.length) ** 2) * scale**2 - a["settle_rate"] ** 2
    return jnp.where(a["rate"] == 0, g, 1.0)


def _with_heading_vector(y):
    """(n, 6) states with cos psi and sin psi appended: the lanes' 8 states."""
    return jnp.concatenate([y, jnp.cos(y[:, 5:6]), jnp.sin(y[:, 5:6])], axis=1)


def _condition(t, y, a):
    """The value whose sign change ends the current target (elementwise over lanes)."""
    kind, level = a["kind"], a["level"]
    return jnp.where(kind == ABS_HEADING, jnp.abs(y[5]) - level,
                     jnp.where(kind == HEADING, y[5] - level,
                               jnp.where(kind == YAW_EXTREMUM, y[2], jnp.ones_like(level))))  # holds: none


class Run(NamedTuple):
    """What `run_program` returns (per lane): the status, the time, state and rudder
    angle at the end of each target (`at_t` (n, J), `at_y` (n, J, 6), `at_rudder`), and
    every piece (`piece_t` (n, S + 1) its start and end times, `piece_y` (n, S + 1, 6),
    `piece_rudder` (n, S + 1) the state and angle at its start, `piece_rate` (n, S))."""

    status: Any
    at_t: Any
    at_y: Any
    at_rudder: Any
    piece_t: Any
    piece_y: Any
    piece_rudder: Any
    piece_rate: Any


def n_pieces(n_targets: int, n_commands: int, ramps: bool) -> int:
    """How many pieces (lanes calls) a program needs at most: one per target, plus one per
    ramp end (the first command and each new one) with a finite rudder rate."""
    return n_targets + (n_commands + 1 if ramps else 0)


def run_program(model: Model, y0, command0, rudder_rate, kinds, levels, commands, max_time, bound, rtol, atol,
                max_steps, n_iter: int, settle_rate=0.0, uses=(True, True)) -> Run:
    """Run a rudder program for a batch of lanes (traceable).

    **Arguments:** `model` with leaves of shape (n,) (one model per lane); `y0` (n, 6)
    initial states; `command0` (n,) the first rudder command (the rudder starts at 0 and
    moves to it at `rudder_rate` (n,), rad/s, `inf` for a step); `kinds` (J,) the kind
    of each target (`ABS_HEADING`: |psi| reaches `level`; `HEADING`: psi crosses
    `level`; `YAW_EXTREMUM`: r crosses 0; `HOLD`: `level` seconds pass; `SETTLE`: the
    relative state alone integrated, the position and heading left as they were, for
    `level` seconds or until it has stopped changing, |(u', v', r' L)| L/U0^2 <
    `settle_rate`, whichever comes first); `levels`,
    `commands` (n, J): the level of each target and the command given when it is met
    (NaN: none); `max_time` the seconds each condition may take; `bound` the velocity
    bound; `rtol`, `atol`, `max_steps` the lanes integrator's; `n_iter` (static) the
    number of pieces (`n_pieces`); `settle_rate` (see `SETTLE`); `uses` (static): whether
    the program has targets other than `SETTLE`, and `SETTLE` targets (the lanes loop of
    each is compiled only where used). `n` must be a multiple of 8 (the lanes' padding).

    **Returns:** a `Run`.
    """
    n, J = levels.shape
    dtype = y0.dtype
    lanes = jnp.arange(n)
    kinds = jnp.asarray(kinds, jnp.int32)
    instant = jnp.isinf(rudder_rate)
    start = jnp.where(instant, command0, jnp.zeros_like(command0))
    nan = jnp.nan
    carry = dict(
        t=jnp.zeros(n, dtype), y=_with_heading_vector(y0), angle=start, command=command0, j=jnp.zeros(n, jnp.int32),
        t_active=jnp.zeros(n, dtype), status=jnp.zeros(n, jnp.int32),
        at_t=jnp.full((n, J), nan, dtype), at_y=jnp.full((n, J, 6), nan, dtype), at_rudder=jnp.full((n, J), nan, dtype),
        piece_t=jnp.full((n, n_iter + 1), nan, dtype).at[:, 0].set(0.0),
        piece_y=jnp.full((n, n_iter + 1, 6), nan, dtype).at[:, 0].set(y0),
        piece_rudder=jnp.full((n, n_iter + 1), nan, dtype).at[:, 0].set(start),
        piece_rate=jnp.zeros((n, n_iter), dtype),
    )

    def piece(i, c):
        done = (c["j"] >= J) | (c["status"] != SUCCESS)
        jj = jnp.minimum(c["j"], J - 1)
        kind, level, new_command = kinds[jj], levels[lanes, jj], commands[lanes, jj]
        ramping = (c["angle"] != c["command"]) & ~done
        rate = jnp.where(ramping, jnp.sign(c["command"] - c["angle"]) * rudder_rate, 0.0)
        ramp_left = jnp.where(ramping, jnp.abs(c["command"] - c["angle"]) / rudder_rate, jnp.inf)
        timed = (kind == HOLD) | (kind == SETTLE)
        hold_left = jnp.where(timed, level - (c["t"] - c["t_active"]), jnp.inf)
        budget_left = jnp.where(timed, jnp.inf, max_time - (c["t"] - c["t_active"]))
        length = jnp.where(done, 0.0, jnp.minimum(jnp.minimum(ramp_left, hold_left), budget_left))
        args = dict(kind=jnp.where(done, HOLD, kind), level=level, angle=c["angle"], rate=rate, model=model)
        rest = dict(args, settle_rate=jnp.broadcast_to(settle_rate, (n,)))
        # A state already at rest needs no settling (its event could not change sign).
        at_rest = (kind == SETTLE) & ~done & (_settled(0.0, tuple(c["y"][:, k] for k in range(3)), rest) <= 0)
        length = jnp.where(at_rest, 0.0, length)
        hold_left = jnp.where(at_rest, 0.0, hold_left)
        # Two lanes calls, each idle (length 0) for the lanes of the other: the full state
        # with the events, and the relative state alone while settling (each only where
        # the program has targets for it: `uses`, static).
        settle = (kind == SETTLE) & ~done
        y8, status, t_hit = c["y"], jnp.zeros(n, jnp.int32), jnp.full(n, jnp.nan, dtype)
        if uses[0]:
            y8, status, _, _, t_hit = lanes_final(model, c["y"], 0.0, jnp.where(settle, 0.0, length), CalmWater(),
                                                  None, bound, rtol, atol, max_steps, lane_args=args, event=_condition,
                                                  field=_piece_field)
        if uses[1]:
            y3, status3, _, _, t_rest = lanes_final(model, c["y"][:, :3], 0.0, jnp.where(settle, length, 0.0),
                                                    CalmWater(), None, bound, rtol, atol, max_steps, lane_args=rest,
                                                    event=_settled, field=_piece_field)
            y8 = jnp.where(settle[:, None], jnp.concatenate([y3, c["y"][:, 3:]], axis=1), y8)
            status = jnp.where(settle, status3, status)
            t_hit = jnp.where(settle, t_rest, t_hit)
        y1 = y8[:, :6]
        hit = jnp.isfinite(t_hit) & ~done
        dt = jnp.where(hit, t_hit, length)
        t = c["t"] + dt
        ramp_end = ~hit & ~done & (length == ramp_left)
        angle = jnp.where(ramp_end, c["command"], c["angle"] + rate * dt)
        met = ~done & (status == SUCCESS) & (hit | (~hit & (length == hold_left)))
        out_of_time = ~done & (status == SUCCESS) & ~hit & (length == budget_left) & ~(length == ramp_left)
        at = (lanes, jnp.where(met, jj, J))  # index J: dropped
        at_t = c["at_t"].at[at].set(t, mode="drop")
        at_y = c["at_y"].at[at].set(y1, mode="drop")
        at_rudder = c["at_rudder"].at[at].set(angle, mode="drop")
        give = met & ~jnp.isnan(new_command)
        command = jnp.where(give, new_command, c["command"])
        angle = jnp.where(give & instant, new_command, angle)
        status_new = jnp.where(done, c["status"], jnp.where(status != SUCCESS, status,
                                                            jnp.where(out_of_time, NOT_REACHED, SUCCESS)))
        return dict(
            t=t, y=y8, angle=angle, command=command, j=c["j"] + met, t_active=jnp.where(met, t, c["t_active"]),
            status=status_new.astype(jnp.int32), at_t=at_t, at_y=at_y, at_rudder=at_rudder,
            piece_t=c["piece_t"].at[:, i + 1].set(jnp.where(done, nan, t)),
            piece_y=c["piece_y"].at[:, i + 1].set(jnp.where(done[:, None], nan, y1)),
            piece_rudder=c["piece_rudder"].at[:, i + 1].set(jnp.where(done, nan, angle)),
            piece_rate=c["piece_rate"].at[:, i].set(rate),
        )

    c = jax.lax.fori_loop(0, n_iter, piece, carry)
    status = jnp.where((c["status"] == SUCCESS) & (c["j"] < J), NOT_REACHED, c["status"]).astype(jnp.int32)
    return Run(status, c["at_t"], c["at_y"], c["at_rudder"], c["piece_t"], c["piece_y"], c["piece_rudder"],
               c["piece_rate"])


def steady_state(model: Model, nu, rudder, settle_tol, rtol=1e-12, atol=1e-12, max_steps=50):
    """The equilibrium at rudder angle `rudder` that the held state `nu` has settled to
    (one lane; vmapped by the callers): Newton's method from `nu` (in nu/U0, as
    `remus_jax.find_equilibria`). **Returns:** `(equilibrium (3,), settled)`, settled
    when Newton converged, `nu` is within `SETTLE_REACH` settle_tol U0 of it and it is stable."""
    sol = optx.root_find(_scaled_rates, optx.Newton(rtol=rtol, atol=atol), nu / model.U0, args=(model, rudder),
                         max_steps=max_steps, throw=False)
    eq = sol.value * model.U0
    stable = _hurwitz_stable(jacobian(model, nu=eq, rudder=rudder))
    close = jnp.max(jnp.abs(nu - eq)) <= SETTLE_REACH * settle_tol * model.U0
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(eq)) & stable & close
    return eq, ok


# The short programs (zig-zag, pull-out) are padded to _SHORT targets with holds of
# length 0, which are met at once, and compile both lanes loops, so that the zig-zag and
# the pull-out share one compiled program (an idle loop costs nothing at run time).
_SHORT = 5
_SHORT_PIECES = n_pieces(_SHORT, _SHORT, True)


@eqx.filter_jit
def _program(model, command0, rudder_rate, kinds, levels, commands, max_time, bound, rtol, atol, max_steps, n_iter,
             settle_rate, uses):
    return run_program(model, _start_states(model), command0, rudder_rate, kinds, levels, commands, max_time, bound,
                       rtol, atol, max_steps, n_iter, settle_rate, uses)


@eqx.filter_jit
def _polish(model, at_y, at_rudder, settle_tol):
    # Every target's state (n, J) polished to the equilibrium at its rudder angle. A target
    # not reached (NaN) starts from x0 at zero rudder, converged at once: Newton's loop,
    # vmapped, would otherwise run all its steps for every lane.
    missing = jnp.isnan(at_rudder) | jnp.any(jnp.isnan(at_y[..., :3]), axis=-1)
    x0 = jnp.stack([model.U0, jnp.zeros_like(model.U0), jnp.zeros_like(model.U0)], axis=-1)[:, None, :]
    nu = jnp.where(missing[..., None], x0, at_y[..., :3])
    one = jax.vmap(steady_state, in_axes=(None, 0, 0, None))
    eq, ok = jax.vmap(one, in_axes=(0, 0, 0, None))(model, nu, jnp.where(missing, 0.0, at_rudder), settle_tol)
    return jnp.where(missing[..., None], jnp.nan, eq), ok & ~missing


def _short_program(setup, model, command0, rates, kinds, levels, commands, max_time, settle_rate=0.0):
    """Run a program of at most _SHORT targets (padded with zero holds) on the lanes."""
    n, J = levels.shape
    dtype = levels.dtype
    pad = _SHORT - J
    kinds = jnp.asarray(tuple(kinds) + (HOLD,) * pad, jnp.int32)
    levels = jnp.concatenate([levels, jnp.zeros((n, pad), dtype)], axis=1)
    commands = jnp.concatenate([commands, jnp.full((n, pad), jnp.nan, dtype)], axis=1)
    meth = setup.method
    return _program(model, command0, rates, kinds, levels, commands, jnp.asarray(max_time, dtype), _bound(setup),
                    meth.rtol, meth.atol, meth.max_steps, _SHORT_PIECES, jnp.asarray(settle_rate, dtype), (True, True))


# ======================================================================================
# Validation at the edge


@dataclasses.dataclass(frozen=True)
class _Setup:
    model: Model  # leaves (n_designs,)
    n_designs: int
    batched: bool
    max_deflection: np.ndarray  # (n_designs,)
    rate: np.ndarray  # (n_designs,)
    length: np.ndarray
    U0: np.ndarray
    Q: np.ndarray
    method: Lanes


def _setup(vehicle, thrust, rudder_rate, method, where: str) -> _Setup:
    require_float64("remus_jax")
    if not isinstance(vehicle, Vehicle):
        raise ParameterError("vehicle", f"{where} takes a remus_jax.Vehicle", type(vehicle).__name__)
    check_float64_leaves(vehicle, "vehicle")
    shape = batch_shape(vehicle)
    if len(shape) > 1:
        raise ParameterError("vehicle", "must be one vehicle or a batch with one leading axis", shape)
    batched = len(shape) == 1
    n = shape[0] if batched else 1
    thrust = np.asarray(thrust, dtype=float)
    if thrust.ndim > 1 or (thrust.ndim == 1 and thrust.shape != (n,)):
        raise ParameterError("thrust", f"must be a number or one per vehicle ({n})", thrust.shape)
    dtype = jnp.result_type(float)
    model = compile_model(vehicle, jnp.broadcast_to(jnp.asarray(thrust, dtype), shape))
    model = jax.tree.map(lambda a: jnp.broadcast_to(a, (n,)), model)
    rate = np.broadcast_to(np.asarray(vehicle.rudder.rate_limit, float), (n,))
    if rudder_rate is not None:
        number_array("rudder_rate", rudder_rate)  # a number: not text or a bool
        try:
            r = float(rudder_rate)
        except (TypeError, ValueError):
            raise ParameterError("rudder_rate", "must be a number (rad/s) or None", type(rudder_rate).__name__) \
                from None
        if not r > 0:  # NaN too
            raise ParameterError("rudder_rate", "must be > 0 (rad/s; inf: the rudder steps instantaneously)", r)
        rate = np.full((n,), r)
    if method is None:
        method = Lanes()
    if not isinstance(method, Lanes):
        raise ParameterError("method", "manoeuvres locate their events on the lanes integrator: give "
                             "remus_jax.Lanes(rtol, atol, max_steps)", type(method).__name__)
    check_method(method)  # tolerances, max_steps, compaction a bool
    if not method.compaction:
        raise ParameterError("method.compaction", "manoeuvres always compact their lanes (each ends at its own "
                             "event); leave it True", method.compaction)
    return _Setup(model=model, n_designs=n, batched=batched,
                  max_deflection=np.broadcast_to(np.asarray(vehicle.rudder.max_deflection, float), (n,)),
                  rate=rate, length=np.broadcast_to(np.asarray(vehicle.hull.length, float), (n,)),
                  U0=np.asarray(model.U0), Q=np.asarray(model.coefficients.Q), method=method)


def _check_angles(field, angles, setup: _Setup, *, allow_zero=False, what="rudder angle"):
    """Rudder angles (rad): finite, within every design's maximum deflection, nonzero
    unless `allow_zero`. Returns a 1-D numpy array."""
    number_array(field, angles)  # numbers: not text, bools or float32
    try:
        a = np.asarray(angles, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(field, f"must be a {what} in rad, or an array of them") from None
    scalar = a.ndim == 0
    a = np.atleast_1d(a)
    if a.ndim != 1 or a.size < 1:
        raise ParameterError(field, f"must be a {what} in rad or a 1-D array of them", a.shape)
    if not np.all(np.isfinite(a)):
        raise ParameterError(field, "must be finite (rad)", a.tolist() if not scalar else float(a[0]))
    limit = float(np.min(setup.max_deflection))
    bad = np.abs(a) > limit * (1 + 1e-12)
    if np.any(bad):
        raise ParameterError(field, f"must be within the maximum deflection +-{math.degrees(limit):g} deg "
                             f"(rudder.max_deflection = {limit:g} rad)", float(a[np.argmax(bad)]))
    if not allow_zero and np.any(a == 0):
        raise ParameterError(field, f"must be nonzero (a {what} of 0 gives no manoeuvre)", 0.0)
    return a


def _positive_time(field, value, default):
    if value is None:
        return default
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(field, "must be a number of seconds > 0", type(value).__name__) from None
    if not (np.isfinite(x) and x > 0):
        raise ParameterError(field, "must be > 0 (s) and finite", x)
    return x


def _positive(field, value, rule="must be > 0 and finite"):
    x = float(value)
    if not (np.isfinite(x) and x > 0):
        raise ParameterError(field, rule, x)
    return x


def _times(setup: _Setup, settle_time, max_time, settle_field="settle_time", settle_default=400.0):
    # Time scales with L/U0 (Eq. 11 is homogeneous of degree 2 in the speeds). A hold for
    # a steady state ends once settled, so a long default costs only where none is reached:
    # 400 L/U0 lets a steady state of decay rate down to about 0.03 U0/L settle.
    scale = float(np.max(setup.length / setup.U0))
    return (_positive_time(settle_field, settle_time, settle_default * scale),
            _positive_time("max_time", max_time, 400.0 * scale))


def _lanes_of(setup: _Setup, n_per_design: int):
    """(model with one leaf per lane, design index per lane, lane count padded to 8)."""
    idx = np.repeat(np.arange(setup.n_designs), n_per_design)
    n = idx.size
    padded = pad_to_multiple(idx, 8)
    model = jax.tree.map(lambda a: a[jnp.asarray(padded)], setup.model)
    return model, idx, n, padded


def _start_states(model: Model):
    z = jnp.zeros_like(model.U0)
    return jnp.stack([model.U0, z, z, z, z, z], axis=-1)


def _bound(setup: _Setup):
    return jnp.asarray(100.0 * float(np.max(setup.U0)), jnp.result_type(float))


@dataclasses.dataclass(frozen=True)
class Pieces:
    """The pieces of a batch of manoeuvres (for `manoeuvre_history`): `model` (leaves
    (n_designs,)), `design` (n_lanes,) each lane's design, and per lane the start and
    end times `t` (n_lanes, S + 1), start states `y`, start angles `rudder` and rates
    `rate` (n_lanes, S) of its pieces (NaN after its last)."""

    model: Model
    design: np.ndarray
    t: np.ndarray
    y: np.ndarray
    rudder: np.ndarray
    rate: np.ndarray

    @classmethod
    def of(cls, setup, idx, run: Run, n: int) -> "Pieces":
        a = [np.asarray(x)[:n] for x in (run.piece_t, run.piece_y, run.piece_rudder, run.piece_rate)]
        return cls(setup.model, idx, *a)

    def lane(self, i: int) -> "Pieces":
        """The pieces of lane `i` alone (a batch of one)."""
        sl = slice(i, i + 1)
        return Pieces(jax.tree.map(lambda a: a[self.design[i]:self.design[i] + 1], self.model), np.zeros(1, int),
                      self.t[sl], self.y[sl], self.rudder[sl], self.rate[sl])


# ======================================================================================
# Turning circle


@dataclasses.dataclass(frozen=True)
class TurningTest:
    """A turning circle from straight running at x0 with a rudder step or ramp (ship
    practice; docs/manoeuvres.md, "Turning circle"), as `turning_test` returns it: plain
    Python floats and strings.

    Distances in m (and, as the `_L` properties, in body lengths L): `advance` the
    distance along the original heading and `transfer` the distance across it when the
    heading has changed by 90 deg; `tactical_diameter` the distance across the original
    heading at 180 deg of heading change; `steady_diameter` 2 R of the steady turn (Eq.
    17). `drift_angle` atan2(v, u) of the steady turn (rad, positive to starboard);
    `speed_loss` 1 - sqrt(u^2 + v^2)/U0 of the steady turn (a fraction); `steady_r` its
    yaw rate (rad/s); `time_90`, `time_180` the times the heading change reaches 90 and
    180 deg (s, from the start of the rudder's motion). `rudder` (rad) and `rudder_rate`
    (rad/s, `inf`: a step) as run; `length` L (m) and `speed` U0 (m/s); `direction`
    "port" or "starboard", the side of the steady turn; `status` a
    `MANOEUVRE_STATUS_NAMES` name: the steady-turn numbers are NaN unless it is
    "success", a heading-change number NaN where that heading change was not reached.
    `pieces` the run's pieces up to 180 deg, for `manoeuvre_history`. `to_dict()` gives
    the fields (without `pieces`), the `_L` numbers and the angles in degrees.
    """

    rudder: float
    rudder_rate: float
    advance: float
    transfer: float
    tactical_diameter: float
    steady_diameter: float
    drift_angle: float
    speed_loss: float
    steady_r: float
    time_90: float
    time_180: float
    direction: str
    length: float
    speed: float
    status: str
    pieces: Any = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def advance_L(self):
        return self.advance / self.length

    @property
    def transfer_L(self):
        return self.transfer / self.length

    @property
    def tactical_diameter_L(self):
        return self.tactical_diameter / self.length

    @property
    def steady_diameter_L(self):
        return self.steady_diameter / self.length

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "pieces"}
        for k in ("advance", "transfer", "tactical_diameter", "steady_diameter"):
            d[f"{k}_L"] = getattr(self, f"{k}_L")
        d["rudder_deg"] = math.degrees(self.rudder)
        d["drift_angle_deg"] = math.degrees(self.drift_angle)
        return d


@dataclasses.dataclass(frozen=True)
class TurningTests:
    """A batch of turning circles (`turning_tests`): numpy arrays of shape (n_designs,
    n_rudders) (or (n_rudders,) for one vehicle), fields and units as in `TurningTest`
    (NaN where that item's status says they were not reached), with integer `status`
    codes (`MANOEUVRE_STATUS_NAMES`) and without `direction` (the sign of `steady_r`
    says it); `rudders` (n_rudders,) rad. `ok` is `status == 0` ("success") per item;
    `item(design, rudder)` (or `item(rudder)` for one vehicle) one item as a
    `TurningTest`, with its pieces for `manoeuvre_history`."""

    rudders: np.ndarray
    rudder_rate: np.ndarray
    advance: np.ndarray
    transfer: np.ndarray
    tactical_diameter: np.ndarray
    steady_diameter: np.ndarray
    drift_angle: np.ndarray
    speed_loss: np.ndarray
    steady_r: np.ndarray
    time_90: np.ndarray
    time_180: np.ndarray
    length: np.ndarray
    speed: np.ndarray
    status: np.ndarray
    pieces: Any = dataclasses.field(default=None, repr=False)

    @property
    def ok(self):
        return self.status == SUCCESS

    def item(self, *index) -> TurningTest:
        """One turning circle of the batch as a `TurningTest` (index: design, rudder)."""
        lane = _lane(self.status.shape, index)
        g = lambda a: float(np.asarray(a)[index])  # noqa: E731
        r = g(self.steady_r)
        return TurningTest(
            rudder=float(np.asarray(self.rudders)[index[-1]]), rudder_rate=g(self.rudder_rate),
            advance=g(self.advance), transfer=g(self.transfer), tactical_diameter=g(self.tactical_diameter),
            steady_diameter=g(self.steady_diameter), drift_angle=g(self.drift_angle), speed_loss=g(self.speed_loss),
            steady_r=r, time_90=g(self.time_90), time_180=g(self.time_180),
            direction="starboard" if r > 0 else "port", length=g(self.length), speed=g(self.speed),
            status=MANOEUVRE_STATUS_NAMES[int(np.asarray(self.status)[index])],
            pieces=None if self.pieces is None else self.pieces.lane(lane),
        )


def _lane(shape, index) -> int:
    """The lane of item `index` of a batch of `shape` (design, rudder), checked: one
    integer per axis, within it."""
    names = "(design, rudder)" if len(shape) == 2 else "(rudder,)"
    if len(index) != len(shape) or not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool)
                                           for i in index):
        raise ParameterError("index", f"item takes one integer per axis of the batch: {names}", index)
    if not all(-k <= i < k for i, k in zip(index, shape)):
        raise ParameterError("index", f"must be within the batch's shape {shape} {names}", index)
    return int(np.ravel_multi_index(tuple(int(i) % k for i, k in zip(index, shape)), shape))


def _program_chunk(consts, item, *, kinds, n_iter, rtol, atol, max_steps):
    """`run_program` on one chunk of lanes, from straight running at x0: `consts` =
    (max_time, bound, settle_rate), `item` = (model, command0, rates, levels, commands),
    one lane each; `kinds` (a tuple) and `n_iter` as for `run_program`."""
    max_time, bound, settle_rate = consts
    model, command0, rates, levels, commands = item
    uses = (any(k != SETTLE for k in kinds), SETTLE in kinds)
    return run_program(model, _start_states(model), command0, rates, jnp.asarray(kinds, jnp.int32), levels, commands,
                       max_time, bound, rtol, atol, max_steps, n_iter, settle_rate, uses)


@functools.lru_cache(maxsize=None)
def _chunk_solver(kinds: tuple, n_iter: int, rtol: float, atol: float, max_steps: int):
    return functools.partial(_program_chunk, kinds=kinds, n_iter=n_iter, rtol=rtol, atol=atol, max_steps=max_steps)


def _chunked_program(setup: _Setup, model, command0, rates, kinds, levels, commands, max_time, n_iter: int,
                     chunk: int, devices: tuple, settle_rate=0.0) -> Run:
    """A program for a batch of lanes larger than one chunk, in one compiled call: chunks
    of `chunk` lanes split across `devices`, each device running its chunks one after
    another (`remus_jax._sharding.device_map`). A rate-limited rudder's ramp is a piece
    of its own (an idle piece costs nothing), so steps and ramps share one program. Each
    chunk's arithmetic does not depend on the others, so the results are those of one
    loop over all lanes; a loop of 1,024 lanes runs each lane's step faster than one over
    a whole large batch (docs/performance.md, "Manoeuvres"). **Returns:** the `Run`
    (numpy) of the lanes given (padded to whole chunks and back)."""
    n = command0.shape[0]
    k = len(devices)
    per = -(-n // (chunk * k)) * chunk * k  # whole chunks, a multiple of the device count
    lanes = jax.tree.map(lambda a: pad_to_multiple(a, per), (model, command0, rates, levels, commands))
    items = jax.tree.map(lambda a: a.reshape((per // chunk, chunk) + a.shape[1:]), lanes)
    dtype = command0.dtype
    consts = (jnp.asarray(max_time, dtype), _bound(setup), jnp.asarray(settle_rate, dtype))
    meth = setup.method
    solve, mesh = device_map(_chunk_solver(tuple(int(x) for x in kinds), int(n_iter), float(meth.rtol),
                                           float(meth.atol), int(meth.max_steps)), devices)
    run = gather(solve(put(consts, mesh, split=False), put(items, mesh, split=True)))
    return jax.tree.map(lambda a: a.reshape((per,) + a.shape[2:])[:n], run)


def _check_chunking(chunk, devices):
    rule = "must be a positive multiple of 8"
    n = check_count("chunk", chunk, 8, rule)
    if n % 8:
        raise ParameterError("chunk", rule, chunk)
    return n, check_devices(devices)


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


def turning_tests(vehicle: Vehicle, thrust, rudders, *, rudder_rate=None, settle_time=None, max_time=None,
                  settle_tol: float = 1e-6, method: Lanes | None = None, chunk: int = 1024,
                  devices=None) -> TurningTests:
    """Turning circles for a batch of designs and rudder angles: one compiled call
    integrates them all (split across devices), a second polishes the steady turns.

    Each item starts from straight running at x0 = (U0, 0, 0), heading 0 at the origin,
    with the rudder at 0, which then moves to its angle (a step, or at the rate limit);
    the heading change is followed to 90 and 180 deg (each located on the integrator's
    dense output). The steady turn is the relative state settled from there (integrated
    on its own: the relative dynamics do not depend on position), polished by Newton's
    method to the equilibrium at that angle.

    **Arguments:**

    - `vehicle`: one `Vehicle` or a batch (leaves with one leading axis, `stack_vehicles`).
    - `thrust`: T (N), one number or one per design.
    - `rudders`: rudder angles (rad), nonzero, within every design's maximum deflection
      (`rudder.max_deflection`); positive turns to port for stern rudders.
    - `rudder_rate`: the rudder's rate limit (rad/s, > 0; `inf` a step); default each
      design's `rudder.rate_limit`.
    - `settle_time`: the longest time from 180 deg of heading change to the steady turn
      (s; default 400 L/U0; the hold ends once the turn has settled).
    - `max_time`: the time allowed for each of 90 and 180 deg (s; default 400 L/U0).
    - `settle_tol`: the hold ends once the relative state changes by less than 0.1
      `settle_tol` U0 per L/U0; it must then be within 10 `settle_tol` U0 of the steady turn.
    - `method`: a `remus_jax.Lanes` (its rtol, atol and max_steps per piece).
    - `chunk`: lanes advanced together (a multiple of 8); a larger batch is run in
      chunks, inside the same compiled call, split across `devices` (default: all
      devices; on a CPU one unless `jax_num_cpu_devices` is set), each device running
      its chunks one after another; a batch of one chunk runs on JAX's default device.
      The results do not depend on the chunk or the device count (to rounding; the
      tests compare to 1e-12).

    **Returns:** a `TurningTests` (arrays (n_designs, n_rudders), or (n_rudders,) for one
    vehicle), with a status per item instead of raising.
    """
    setup = _setup(vehicle, thrust, rudder_rate, method, "turning_tests")
    rudders = _check_angles("rudders", rudders, setup)
    settle_time, max_time = _times(setup, settle_time, max_time)
    settle_tol = _positive("settle_tol", settle_tol)
    chunk, devices = _check_chunking(chunk, devices)
    m = rudders.size
    idx = np.repeat(np.arange(setup.n_designs), m)
    n = idx.size
    chunk = min(int(chunk), -(-n // 8) * 8)
    padded = pad_to_multiple(idx, chunk)
    model = jax.tree.map(lambda a: a[jnp.asarray(padded)], setup.model)
    dtype = jnp.result_type(float)
    dr = jnp.asarray(pad_to_multiple(np.tile(rudders, setup.n_designs), chunk), dtype)
    rates = jnp.asarray(setup.rate[padded], dtype)
    if padded.size == chunk:
        # One chunk: 90 and 180 deg, then the steady turn settled from there, as a short
        # program (the zig-zag's and the pull-out's compiled program serves it too).
        nan = jnp.full(chunk, jnp.nan, dtype)
        levels = jnp.stack([jnp.full(chunk, jnp.pi / 2, dtype), jnp.full(chunk, jnp.pi, dtype),
                            jnp.full(chunk, settle_time, dtype)], axis=-1)
        run = _short_program(setup, model, dr, rates, (ABS_HEADING, ABS_HEADING, SETTLE), levels,
                             jnp.stack([nan, nan, nan], axis=-1), max_time, SETTLE_RATE * settle_tol)
        eq, settled = _polish(model, run.at_y, run.at_rudder, settle_tol)  # every target: the pull-out's shape
        eq, settled, status = np.asarray(eq)[:n, 2], np.asarray(settled)[:n, 2], np.asarray(run.status)[:n]
        status = np.where((status == SUCCESS) & ~settled, NOT_SETTLED, status)
        run = _until_180(run)
    else:
        levels = jnp.stack([jnp.full(dr.shape, jnp.pi / 2, dtype), jnp.full(dr.shape, jnp.pi, dtype),
                            jnp.full(dr.shape, settle_time, dtype)], axis=-1)
        run = _chunked_program(setup, model, dr, rates, (ABS_HEADING, ABS_HEADING, SETTLE), levels,
                               jnp.full(levels.shape, jnp.nan, dtype), max_time, n_pieces(3, 0, True), chunk, devices,
                               SETTLE_RATE * settle_tol)
        # The steady turn: the settled state (the third target) polished by Newton's method.
        eq, settled = _polish(model, run.at_y[:, 2:3], run.at_rudder[:, 2:3], settle_tol)
        eq, settled, status = np.asarray(eq)[:n, 0], np.asarray(settled)[:n, 0], run.status[:n]
        status = np.where((status == SUCCESS) & ~settled, NOT_SETTLED, status)
        run = _until_180(run)
    at_y = np.asarray(run.at_y)[:n]
    speed = np.hypot(eq[:, 0], eq[:, 1])
    ok = status == SUCCESS
    U0 = setup.U0[idx]
    shape = (setup.n_designs, m) if setup.batched else (m,)
    r = lambda a: np.asarray(a, float).reshape(shape)  # noqa: E731
    steady = lambda a: r(np.where(ok, a, np.nan))  # noqa: E731
    reached = np.asarray(run.at_t)[:n]
    return TurningTests(
        rudders=rudders, rudder_rate=r(setup.rate[idx]),
        advance=r(at_y[:, 0, 3]), transfer=r(np.abs(at_y[:, 0, 4])), tactical_diameter=r(np.abs(at_y[:, 1, 4])),
        steady_diameter=steady(2 * speed / np.abs(eq[:, 2])), drift_angle=steady(np.arctan2(eq[:, 1], eq[:, 0])),
        speed_loss=steady(1 - speed / U0), steady_r=steady(eq[:, 2]), time_90=r(reached[:, 0]),
        time_180=r(reached[:, 1]), length=r(setup.length[idx]), speed=r(U0), status=r(status).astype(int),
        pieces=Pieces.of(setup, idx, run, n),
    )


def turning_test(vehicle: Vehicle, thrust, rudder=None, *, rudder_rate=None, settle_time=None, max_time=None,
                 settle_tol: float = 1e-6, method: Lanes | None = None) -> TurningTest:
    """The turning circle of one vehicle at one rudder angle: `turning_tests` for one
    item (docs/manoeuvres.md, "Turning circle").

    **Arguments:**

    - `vehicle`: one `Vehicle` (not a batch: use `turning_tests`).
    - `thrust`: T (N), a number (`remus_jax.thrust_for_speed` for a speed).
    - `rudder`: the rudder angle (rad), one nonzero number within the maximum deflection;
      default `vehicle.rudder.max_deflection`. Positive turns to port for stern rudders.
    - `rudder_rate`, `settle_time`, `max_time`, `settle_tol`, `method`: as for
      `turning_tests` (defaults: the vehicle's `rudder.rate_limit`, 400 L/U0, 400 L/U0,
      1e-6 and `remus_jax.Lanes()`).

    **Returns:** a `TurningTest`: a status instead of an exception where the turn is not
    completed or not settled.

    **Raises:** `remus_jax.ParameterError` naming the field (`vehicle`, `thrust`,
    `rudder`, `rudder_rate`, ...).
    """
    _single(vehicle, "turning_test")
    if rudder is None:
        rudder = float(vehicle.rudder.max_deflection)
    _scalar("rudder", rudder)
    _check_angles("rudder", rudder, _setup(vehicle, thrust, rudder_rate, method, "turning_test"))
    return turning_tests(vehicle, thrust, [rudder], rudder_rate=rudder_rate, settle_time=settle_time,
                         max_time=max_time, settle_tol=settle_tol, method=method).item(0)


def _single(vehicle, where):
    if isinstance(vehicle, Vehicle) and batch_shape(vehicle) != ():
        raise ParameterError("vehicle", f"{where} takes a single vehicle, not a batch (use the batched function)")


def _scalar(field, value):
    if np.ndim(value) != 0:
        raise ParameterError(field, "must be one angle (rad), a number", np.shape(value))


# ======================================================================================
# Zig-zag


@dataclasses.dataclass(frozen=True)
class ZigZagTest:
    """A zig-zag test (ship practice: a `rudder`/`heading` test, 10/10 by default;
    docs/manoeuvres.md, "Zig-zag"), as `zigzag_test` returns it: plain Python numbers.

    From straight running the rudder is put to `rudder` (rad; positive: to port for
    stern rudders); each time the heading change reaches `heading` (rad) on the side the
    rudder turns the vehicle to, the rudder is reversed. `first_overshoot`,
    `second_overshoot` (rad): how far the heading goes beyond `heading` after the first
    and second reversal (at its extremum, r = 0); `period` (s): from the first reversal
    to the third (one full cycle); `switch_times` (s) the three reversals;
    `extremum_times` (s) the two extrema; `time_to_first_switch` (s). `rudder_rate`
    (rad/s, `inf`: a step) as run; `length` L (m), `speed` U0 (m/s); `status` a
    `MANOEUVRE_STATUS_NAMES` name (the numbers are NaN unless it is "success").
    `pieces` holds the run's pieces (`manoeuvre_history`, `fit_nomoto`). `name` is
    "rudder/heading" in degrees ("10/10"); `to_dict()` the numbers with the angles in
    degrees.
    """

    rudder: float
    heading: float
    rudder_rate: float
    first_overshoot: float
    second_overshoot: float
    period: float
    time_to_first_switch: float
    switch_times: tuple
    extremum_times: tuple
    length: float
    speed: float
    status: str
    pieces: Any = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def name(self) -> str:
        return f"{math.degrees(self.rudder):g}/{math.degrees(self.heading):g}"

    def to_dict(self) -> dict:
        return {
            "rudder_deg": math.degrees(self.rudder), "heading_deg": math.degrees(self.heading),
            "rudder_rate": self.rudder_rate, "rudder_rate_deg_per_s": math.degrees(self.rudder_rate),
            "first_overshoot_deg": math.degrees(self.first_overshoot),
            "second_overshoot_deg": math.degrees(self.second_overshoot),
            "period_s": self.period, "time_to_first_switch_s": self.time_to_first_switch,
            "switch_times_s": list(self.switch_times), "extremum_times_s": list(self.extremum_times),
            "length": self.length, "speed": self.speed, "status": self.status,
        }


@dataclasses.dataclass(frozen=True)
class ZigZagTests:
    """A batch of zig-zag tests (`zigzag_tests`): numpy arrays of shape (n_designs,
    n_angles) (or (n_angles,) for one vehicle) of `first_overshoot`, `second_overshoot`
    (rad), `period`, `time_to_first_switch` (s), `rudder_rate` (rad/s), `length` L (m),
    `speed` U0 (m/s) and the integer `status` (`MANOEUVRE_STATUS_NAMES`), with
    `switch_times` (..., 3) and `extremum_times` (..., 2) (s); the overshoots, the
    period and the times of an item are NaN unless its status is 0 ("success", `ok`).
    `rudders`, `headings`
    (n_angles,) rad, as run. Fields as in `ZigZagTest`."""

    rudders: np.ndarray
    headings: np.ndarray
    rudder_rate: np.ndarray
    first_overshoot: np.ndarray
    second_overshoot: np.ndarray
    period: np.ndarray
    time_to_first_switch: np.ndarray
    switch_times: np.ndarray
    extremum_times: np.ndarray
    length: np.ndarray
    speed: np.ndarray
    status: np.ndarray
    pieces: Any = dataclasses.field(default=None, repr=False)

    @property
    def ok(self):
        return self.status == SUCCESS

    def item(self, *index) -> ZigZagTest:
        """One zig-zag test of the batch as a `ZigZagTest` (index: design, rudder)."""
        lane = _lane(self.status.shape, index)
        g = lambda a: float(np.asarray(a)[index])  # noqa: E731
        times = lambda a: tuple(float(x) for x in np.asarray(a)[index])  # noqa: E731
        return ZigZagTest(
            rudder=float(np.asarray(self.rudders)[index[-1]]), heading=float(np.asarray(self.headings)[index[-1]]),
            rudder_rate=g(self.rudder_rate), first_overshoot=g(self.first_overshoot),
            second_overshoot=g(self.second_overshoot), period=g(self.period),
            time_to_first_switch=g(self.time_to_first_switch), switch_times=times(self.switch_times),
            extremum_times=times(self.extremum_times), length=g(self.length), speed=g(self.speed),
            status=MANOEUVRE_STATUS_NAMES[int(np.asarray(self.status)[index])],
            pieces=None if self.pieces is None else self.pieces.lane(lane),
        )


def zigzag_tests(vehicle: Vehicle, thrust, rudders, headings=None, *, rudder_rate=None, max_time=None,
                 method: Lanes | None = None, chunk: int = 1024, devices=None) -> ZigZagTests:
    """Zig-zag tests for a batch of designs and (rudder, heading) pairs, in one compiled call.

    **Arguments:**

    - `vehicle`, `thrust`: as for `turning_tests`.
    - `rudders`: rudder angles (rad), nonzero, within the maximum deflection.
    - `headings`: the heading changes at which the rudder is reversed (rad, > 0, below
      90 deg), one per rudder angle; default equal to |rudders| (10/10, 20/20, ...).
    - `rudder_rate`: the rate limit (rad/s, > 0); default each design's `rudder.rate_limit`.
    - `max_time`: the time allowed for each reversal and each extremum (s; default 400 L/U0).
    - `method`: a `remus_jax.Lanes`.
    - `chunk`, `devices`: as for `turning_tests` (a batch larger than one chunk runs in
      chunks split across the devices; the same numbers).

    **Returns:** a `ZigZagTests`, with a status per item ("not_reached" where the vehicle
    never reaches the heading or never checks its yaw).
    """
    setup = _setup(vehicle, thrust, rudder_rate, method, "zigzag_tests")
    rudders = _check_angles("rudders", rudders, setup, what="zig-zag rudder angle")
    if headings is None:
        headings = np.abs(rudders)
    try:
        headings = np.broadcast_to(np.asarray(headings, float), rudders.shape)
    except ValueError:
        raise ParameterError("headings", "must be one heading per rudder angle", np.shape(headings)) from None
    if not np.all(np.isfinite(headings)) or not np.all((headings > 0) & (headings < np.pi / 2)):
        raise ParameterError("headings", "must be in (0, 90 deg) (rad)", headings.tolist())
    if np.any(setup.Q == 0):
        raise ParameterError("vehicle", "the rudder exerts no yaw moment (Q = 0: no rudder area, or no arm)")
    _, max_time = _times(setup, None, max_time)
    chunk, devices = _check_chunking(chunk, devices)
    m = rudders.size
    model, idx, n, padded = _lanes_of(setup, m)
    dtype = jnp.result_type(float)
    tile = lambda a: jnp.asarray(pad_to_multiple(np.tile(a, setup.n_designs), 8), dtype)  # noqa: E731
    dr, hd = tile(rudders), tile(headings)
    # The side the first rudder turns the vehicle to: the sign of its yaw acceleration Q dr.
    sides = jnp.asarray(np.sign(setup.Q[padded] * np.asarray(dr)), dtype)
    rates = jnp.asarray(setup.rate[padded], dtype)
    nan, zero = jnp.full_like(dr, jnp.nan), jnp.zeros_like(dr)
    # Rudder to +rudder; at +-heading (the side the rudder turns the vehicle to, then the
    # other) the rudder is reversed; between reversals the heading's extremum (r = 0).
    levels = jnp.stack([sides * hd, zero, -sides * hd, zero, sides * hd], axis=-1)
    commands = jnp.stack([-dr, nan, dr, nan, -dr], axis=-1)
    kinds = (HEADING, YAW_EXTREMUM, HEADING, YAW_EXTREMUM, HEADING)
    if padded.size <= chunk:  # the short program, compiled once for the zig-zag and the pull-out
        run = _short_program(setup, model, dr, rates, kinds, levels, commands, max_time)
    else:
        run = _chunked_program(setup, model, dr, rates, kinds, levels, commands, max_time, _SHORT_PIECES, chunk,
                               devices)
    at_t, at_y = np.asarray(run.at_t)[:n], np.asarray(run.at_y)[:n]
    side, hdn = np.asarray(sides)[:n], np.asarray(hd)[:n]
    status = np.asarray(run.status)[:n]
    ok = status == SUCCESS
    shape = (setup.n_designs, m) if setup.batched else (m,)
    r = lambda a: np.where(ok.reshape(-1, *([1] * (np.ndim(a) - 1))), a, np.nan).reshape(  # noqa: E731
        shape + np.shape(a)[1:])
    return ZigZagTests(
        rudders=rudders, headings=np.asarray(headings), rudder_rate=setup.rate[idx].reshape(shape),
        first_overshoot=r(side * at_y[:, 1, 5] - hdn), second_overshoot=r(-side * at_y[:, 3, 5] - hdn),
        period=r(at_t[:, 4] - at_t[:, 0]), time_to_first_switch=r(at_t[:, 0]),
        switch_times=r(at_t[:, [0, 2, 4]]), extremum_times=r(at_t[:, [1, 3]]),
        length=setup.length[idx].reshape(shape), speed=setup.U0[idx].reshape(shape),
        status=status.reshape(shape).astype(int), pieces=Pieces.of(setup, idx, run, n),
    )


def zigzag_test(vehicle: Vehicle, thrust, rudder=math.radians(10.0), heading=None, *, rudder_rate=None,
                max_time=None, method: Lanes | None = None) -> ZigZagTest:
    """One zig-zag test of one vehicle: `zigzag_tests` for one item (docs/manoeuvres.md,
    "Zig-zag").

    **Arguments:**

    - `vehicle`: one `Vehicle` (not a batch: use `zigzag_tests`).
    - `thrust`: T (N), a number.
    - `rudder`: the rudder angle (rad), one nonzero number within the maximum deflection;
      default 10 deg.
    - `heading`: the heading change at which the rudder is reversed (rad, in (0, 90 deg));
      default |`rudder`|, so 10/10 by default.
    - `rudder_rate`, `max_time`, `method`: as for `zigzag_tests` (defaults: the vehicle's
      `rudder.rate_limit`, 400 L/U0 per reversal and per extremum, `remus_jax.Lanes()`).

    **Returns:** a `ZigZagTest` (its `pieces` feed `manoeuvre_history` and
    `fit_nomoto`); status "not_reached" where the vehicle never reaches the heading or
    never checks its yaw, instead of an exception.

    **Raises:** `remus_jax.ParameterError` naming the field (`vehicle`, `thrust`,
    `rudder`, `heading`, ...).
    """
    _single(vehicle, "zigzag_test")
    _scalar("rudder", rudder)
    if heading is not None:
        _scalar("heading", heading)
    try:
        z = zigzag_tests(vehicle, thrust, [rudder], None if heading is None else [heading], rudder_rate=rudder_rate,
                         max_time=max_time, method=method)
    except ParameterError as e:  # this function's own names for the batch's fields
        single = {"rudders": "rudder", "headings": "heading"}.get(e.field)
        if single is None:
            raise
        raise ParameterError(single, e.rule, None if e.value is None else np.ravel(e.value)[0].item()) from None
    return z.item(0)


# The most pieces a history has: a short program's, and one more past its end (t1).
_HISTORY_PIECES = _SHORT_PIECES + 1


@eqx.filter_jit
def _pieces_history(model, piece_t, piece_y, piece_rudder, piece_rate, n_per_piece, rtol, atol, nodes=None):
    # Each piece again, on its own, from its recorded start: a smooth problem (the rudder
    # linear in time), saved at n_per_piece evenly spaced times, or with `nodes` (fractions
    # of the piece in (0, 1)) at those.
    def one(t0, t1, y0, angle, rate):
        ok = jnp.isfinite(t0) & jnp.isfinite(t1) & (t1 > t0)
        t0 = jnp.where(ok, t0, 0.0)  # a piece that is not there: a short dummy, dropped
        t1s = jnp.where(ok, t1, 1.0)
        if nodes is None:
            ts = jnp.linspace(t0, t1s, n_per_piece)
        else:
            ts = jnp.minimum(t0 + (t1s - t0) * nodes, t1s)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), diffrax.Tsit5(), t0, t1s, None, y0,
            args=(model, CalmWater(), RudderRamp(t0, angle, rate)), saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol), max_steps=100_000, throw=False)
        return jnp.where(ok, ts, jnp.nan), jnp.where(ok, sol.ys.T, jnp.nan).T, jnp.where(ok, angle + rate * (ts - t0),
                                                                                       jnp.nan)

    return jax.vmap(one)(piece_t[:-1], piece_t[1:], jnp.nan_to_num(piece_y[:-1]), jnp.nan_to_num(piece_rudder[:-1]),
                         piece_rate)


def manoeuvre_history(test, n_per_piece: int = 200, *, t1=None, rtol: float = 1e-10, atol: float = 1e-12):
    """The time history of a turning circle or zig-zag test: each piece of the run
    integrated again from its recorded start (diffrax Tsit5, the rudder linear in time
    on a piece, a `RudderRamp`) and saved at `n_per_piece` evenly spaced times.

    **Arguments:**

    - `test`: a `TurningTest` or `ZigZagTest` with its pieces (`turning_test`,
      `zigzag_test`, `TurningTests.item`). A turning circle's run is recorded up to 180
      deg of heading change.
    - `n_per_piece`: samples per piece (>= 2; default 200).
    - `t1`: the end time (s, > 0); default the end of the run. Beyond it the history
      goes on with the rudder held at its last angle.
    - `rtol`, `atol`: the tolerances of the re-integration (defaults 1e-10, 1e-12).

    **Returns:** `(t, states, rudder)`, numpy arrays in time order: `t` (m,) s,
    `states` (m, 6) (u, v, r, x, y, psi) in m/s, m/s, rad/s, m, m, rad, `rudder` (m,)
    rad. A time where the rudder steps appears twice, before and after.

    **Raises:** `remus_jax.ParameterError` naming the field (`test`, `n_per_piece`, `t1`).
    """
    if not isinstance(test, (TurningTest, ZigZagTest)) or test.pieces is None:
        raise ParameterError("test", "must be a TurningTest or ZigZagTest from remus_jax.turning_test or "
                             "remus_jax.zigzag_test", type(test).__name__)
    if int(n_per_piece) < 2:
        raise ParameterError("n_per_piece", "must be >= 2", n_per_piece)
    model, pt, py, pr, prate = _padded_pieces(test, t1)
    dtype = jnp.result_type(float)
    ts, ys, drs = _pieces_history(model, jnp.asarray(pt, dtype), jnp.asarray(py, dtype), jnp.asarray(pr, dtype),
                                  jnp.asarray(prate, dtype), int(n_per_piece), float(rtol), float(atol))
    ts, ys, drs = (np.asarray(a).reshape(-1, *np.shape(a)[2:]) for a in (ts, ys, drs))
    keep = np.isfinite(ts)
    return ts[keep], ys[keep], drs[keep]


def _padded_pieces(test, t1=None):
    """(model, piece times, start states, start angles, rates) of a test's run, extended
    to `t1` (the rudder held) and padded to `_HISTORY_PIECES` pieces."""
    p = test.pieces
    pt, py, pr, prate = p.t[0].copy(), p.y[0].copy(), p.rudder[0].copy(), p.rate[0].copy()
    if t1 is not None:
        t1 = _positive_time("t1", t1, None)
        end = int(np.max(np.nonzero(np.isfinite(pt))[0]))
        if t1 > pt[end]:  # beyond the run: one more piece from its end, the rudder held where it was
            if end == pt.size - 1:
                pt, py, pr = (np.concatenate([a, np.full_like(a[:1], np.nan)]) for a in (pt, py, pr))
                prate = np.append(prate, 0.0)
            pt[end + 1], prate[end] = t1, 0.0
        pt = np.where(pt > t1, t1, pt)
    # Every history padded to the same number of pieces: one compiled function for all.
    extra = _HISTORY_PIECES + 1 - pt.size
    pt, py, pr = (np.concatenate([a, np.full((extra,) + a.shape[1:], np.nan)]) for a in (pt, py, pr))
    prate = np.concatenate([prate, np.zeros(extra)])
    return jax.tree.map(lambda a: a[0], p.model), pt, py, pr, prate


# ======================================================================================
# Pull-out and spirals


@dataclasses.dataclass(frozen=True)
class PullOutTest:
    """A pull-out test (`pullout_test`; docs/manoeuvres.md, "Spiral tests and
    pull-out"): a steady turn at `rudder` (rad), then the rudder back to 0 (at
    `rudder_rate`, rad/s; `inf`: a step) and held. `turn_r` the yaw rate of the steady
    turn (rad/s); `residual_r` the yaw rate the vehicle settles to with the rudder at 0:
    0 for a straight-line-stable vehicle, otherwise that of the turning equilibrium at
    zero rudder (the same side as the turn); `residual_state` that equilibrium (u, v, r)
    (m/s, m/s, rad/s; components below 1e-13 U0 set to 0); `status` a
    `MANOEUVRE_STATUS_NAMES` name ("not_settled" where either hold did not reach a
    stable equilibrium). `straight` says whether it succeeded with no residual yaw rate
    (|r| <= 1e-9 rad/s)."""

    rudder: float
    rudder_rate: float
    turn_r: float
    residual_r: float
    residual_state: tuple
    status: str

    @property
    def straight(self) -> bool:
        """Whether the vehicle ends running straight (no residual yaw rate)."""
        return self.status == "success" and abs(self.residual_r) <= 1e-9

    def to_dict(self) -> dict:
        return {"rudder_deg": math.degrees(self.rudder), "rudder_rate": self.rudder_rate, "turn_r": self.turn_r,
                "residual_r": self.residual_r, "residual_state": list(self.residual_state),
                "straight": self.straight, "status": self.status}


def pullout_test(vehicle: Vehicle, thrust, rudder=None, *, rudder_rate=None, settle_time=None,
                 settle_tol: float = 1e-6, method: Lanes | None = None) -> PullOutTest:
    """A pull-out test of one vehicle: from x0 the rudder goes to `rudder` and is held
    until the turn has settled, then goes back to 0 (a step, or at the rate limit) and is
    held again; both held states are polished by Newton's method to their equilibria
    (docs/manoeuvres.md, "Spiral tests and pull-out").

    **Arguments:**

    - `vehicle`: one `Vehicle`; `thrust`: T (N), a number.
    - `rudder`: the rudder angle of the turn (rad), one nonzero number within the maximum
      deflection; default `vehicle.rudder.max_deflection`.
    - `rudder_rate`: the rate limit (rad/s, > 0; `inf` a step); default the vehicle's
      `rudder.rate_limit`.
    - `settle_time`: the longest each hold lasts (s; default 400 L/U0; a hold ends once
      settled).
    - `settle_tol`, `method`: as for `turning_tests` (defaults 1e-6, `remus_jax.Lanes()`).

    **Returns:** a `PullOutTest`, with a status instead of an exception.

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    _single(vehicle, "pullout_test")
    setup = _setup(vehicle, thrust, rudder_rate, method, "pullout_test")
    if rudder is None:
        rudder = float(setup.max_deflection[0])
    _scalar("rudder", rudder)
    rudder = float(_check_angles("rudder", rudder, setup)[0])
    settle_time, _ = _times(setup, settle_time, None)
    settle_tol = _positive("settle_tol", settle_tol)
    model, _, _, padded = _lanes_of(setup, 1)
    dtype = jnp.result_type(float)
    n = padded.size
    levels = jnp.full((n, 2), settle_time, dtype)
    commands = jnp.stack([jnp.zeros(n, dtype), jnp.full(n, jnp.nan, dtype)], axis=-1)
    rates = jnp.asarray(setup.rate[padded], dtype)
    run = _short_program(setup, model, jnp.full(n, rudder, dtype), rates, (SETTLE, SETTLE), levels, commands,
                         jnp.inf, SETTLE_RATE * settle_tol)
    eq, settled = _polish(model, run.at_y, run.at_rudder, settle_tol)
    status = int(np.asarray(run.status)[0])
    eq, settled = np.asarray(eq)[0, :2], np.asarray(settled)[0, :2]
    if status == SUCCESS and not np.all(settled):
        status = NOT_SETTLED
    residual = np.where(np.abs(eq[1]) < 1e-13 * setup.U0[0], 0.0, eq[1])
    return PullOutTest(rudder=rudder, rudder_rate=float(setup.rate[0]), turn_r=float(eq[0, 2]),
                       residual_r=float(residual[2]), residual_state=tuple(float(x) for x in residual),
                       status=MANOEUVRE_STATUS_NAMES[status])


@dataclasses.dataclass(frozen=True)
class SpiralTest:
    """A spiral test (`spiral_test`, `reverse_spiral_test`; docs/manoeuvres.md, "Spiral
    tests and pull-out"): numpy arrays, one entry per step, in the order run.

    Direct (`spiral_test`): `rudder` (rad) the angle of each step and `r` (rad/s) the
    steady yaw rate the vehicle settled to; reverse (`reverse_spiral_test`): `r` the
    commanded yaw rate and `rudder` the mean (steady) rudder angle that holds it. `u`,
    `v` (m/s) of the steady state; `settled` whether the step reached a steady state
    (direct: within the hold time, a stable equilibrium; reverse: the controller held
    the yaw rate within the rudder's deflection); where a step did not settle its `u`,
    `v` and the value read off (direct: `r`; reverse: `rudder`) are NaN; `kind`
    "direct" or "reverse"."""

    kind: str
    rudder: np.ndarray
    r: np.ndarray
    u: np.ndarray
    v: np.ndarray
    settled: np.ndarray

    def to_dict(self) -> dict:
        return {"kind": self.kind,
                "points": [{"rudder_deg": math.degrees(float(a)), "r": float(b), "settled": bool(s)}
                           for a, b, s in zip(self.rudder, self.r, self.settled)]}


def default_spiral_rudders(max_deflection: float, n: int = 12) -> np.ndarray:
    """The direct spiral's rudder sequence: from +max down to -max and back up, in
    steps that are finer near 0 (where the hysteresis loop of an unstable vehicle sits)."""
    half = max_deflection * np.sin(np.linspace(0, np.pi / 2, n + 1)) ** 2
    down = np.concatenate([half[::-1], -half[1:]])
    return np.concatenate([down, down[::-1][1:]])


def spiral_test(vehicle: Vehicle, thrust, rudders=None, *, rudder_rate=None, hold_time=None,
                settle_tol: float = 1e-6, method: Lanes | None = None) -> SpiralTest:
    """The direct (Dieudonne) spiral test of one vehicle: from x0 the rudder is put to
    each angle of `rudders` in turn and held until the turn is steady; the steady yaw
    rate at each step is the held state polished by Newton's method to its equilibrium.
    Each step starts from where the last one ended, so for a vehicle without
    straight-line stability the steps trace the hysteresis loop of the steady-turn curve
    (docs/manoeuvres.md, "Spiral tests and pull-out"; the curve itself: `spiral_curve`).

    **Arguments:**

    - `vehicle`: one `Vehicle`; `thrust`: T (N), a number.
    - `rudders`: the rudder angles (rad), a 1-D sequence within the maximum deflection (0
      allowed), in the order run; default 49 angles from the maximum deflection down to
      minus it and back, finer near 0 (where the loop of an unstable vehicle sits).
    - `rudder_rate`: the rate limit (rad/s, > 0; `inf` a step); default the vehicle's
      `rudder.rate_limit`.
    - `hold_time`: the longest each step is held (s; default 400 L/U0; a step ends once
      settled).
    - `settle_tol`, `method`: as for `turning_tests` (defaults 1e-6, `remus_jax.Lanes()`).

    **Returns:** a `SpiralTest` of kind "direct" (a step that did not settle: `settled`
    False, its numbers NaN).

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    _single(vehicle, "spiral_test")
    setup = _setup(vehicle, thrust, rudder_rate, method, "spiral_test")
    if rudders is None:
        rudders = default_spiral_rudders(float(setup.max_deflection[0]))
    rudders = _check_angles("rudders", rudders, setup, allow_zero=True)
    hold, _ = _times(setup, hold_time, None, "hold_time")
    settle_tol = _positive("settle_tol", settle_tol)
    model, _, _, padded = _lanes_of(setup, 1)
    dtype = jnp.result_type(float)
    n, J = padded.size, rudders.size
    levels = jnp.full((n, J), hold, dtype)
    commands = jnp.broadcast_to(jnp.asarray(np.append(rudders[1:], np.nan), dtype), (n, J))
    rates = jnp.asarray(setup.rate[padded], dtype)
    meth = setup.method
    run = _program(model, jnp.full(n, rudders[0], dtype), rates, jnp.full(J, SETTLE, jnp.int32), levels, commands,
                   jnp.asarray(jnp.inf, dtype), _bound(setup), meth.rtol, meth.atol, meth.max_steps,
                   n_pieces(J, J - 1, bool(np.isfinite(setup.rate[0]))), jnp.asarray(SETTLE_RATE * settle_tol, dtype),
                   (False, True))
    eq, settled = _polish(model, run.at_y, run.at_rudder, settle_tol)
    eq = np.asarray(eq)[0]
    ok = np.asarray(settled)[0] & (np.asarray(run.status)[0] == SUCCESS)
    return SpiralTest(kind="direct", rudder=rudders, r=np.where(ok, eq[:, 2], np.nan), u=np.where(ok, eq[:, 0], np.nan),
                      v=np.where(ok, eq[:, 1], np.nan), settled=ok)


@eqx.filter_jit
def _reverse_run(model, targets, kp, ki, limit, rate, gain, hold, rtol, atol):
    # A PI yaw-rate controller, command = clip(kp (r - r_c) + ki z), z' = r - r_c, and the
    # rudder following it (rate-limited: dr' = clip(gain (command - dr), +-rate); a step:
    # dr = command): the relative state, the integral and the rudder as one system.
    instant = jnp.isinf(rate)

    def field(t, y, args):
        r_c = args
        command = jnp.clip(kp * (y[2] - r_c) + ki * y[3], -limit, limit)
        dr = jnp.where(instant, command, y[4])
        follow = jnp.where(instant, 0.0, jnp.clip(gain * (command - y[4]), -rate, rate))
        return jnp.concatenate([rates(model, y[:3], t, None, dr), jnp.stack([y[2] - r_c, follow])])

    def one(r_c):
        z = jnp.zeros_like(model.U0)
        y0 = jnp.stack([model.U0, z, z, z, z])
        sol = diffrax.diffeqsolve(diffrax.ODETerm(field), diffrax.Tsit5(), 0.0, hold, None, y0, args=r_c,
                                  saveat=diffrax.SaveAt(t1=True), stepsize_controller=diffrax.PIDController(
                                      rtol=rtol, atol=atol), max_steps=200_000, throw=False)
        y = sol.ys[-1]
        command = kp * (y[2] - r_c) + ki * y[3]
        dr = jnp.where(instant, command, y[4])
        held = (sol.result == diffrax.RESULTS.successful) & (jnp.abs(command) < limit) & (
            jnp.abs(dr - command) <= 1e-6 * limit) & (jnp.abs(y[2] - r_c) <= 1e-6 * (jnp.abs(r_c) + model.U0 / model.length))

        # Polish: (u, v, dr) with the yaw rate fixed at r_c, from the held state.
        def residual(x, _):
            return rates(model, jnp.stack([x[0], x[1], r_c]), rudder=x[2]) / model.U0**2

        p = optx.root_find(residual, optx.Newton(rtol=1e-12, atol=1e-12), jnp.stack([y[0], y[1], dr]),
                           max_steps=50, throw=False)
        x = p.value
        ok = held & (p.result == optx.RESULTS.successful) & (jnp.abs(x[2] - dr) <= 1e-4 * limit)
        return x, ok

    return jax.vmap(one)(targets)


def reverse_spiral_test(vehicle: Vehicle, thrust, yaw_rates=None, *, rudder_rate=None, bandwidth=None,
                        hold_time=None) -> SpiralTest:
    """The reverse (Bech) spiral test of one vehicle: a yaw-rate controller holds each
    yaw rate of `yaw_rates` (rad/s; default 25 rates across the steady turns the
    maximum deflection gives), and the steady rudder angle is read off. Unlike the
    direct spiral it traces the steady-turn curve as a single-valued function of r,
    through its unstable middle branch.

    The controller is PI on the yaw rate, command = clip(kp (r - r_c) + ki z, +-max
    deflection), z' = r - r_c, its gains set from the linear Nomoto model at x0 (`nomoto`)
    for a closed loop of natural frequency `bandwidth` w (rad/s; default 2 U0/L) and
    damping 1. The rudder follows the command at its rate limit `rudder_rate` (rad/s;
    default the vehicle's `rudder.rate_limit`; `inf`: at once): dr' = clip(10 w (command -
    dr), +-rudder_rate), the ideal rate-limited actuator of the other manoeuvres with a
    linear zone ten times faster than the loop. At a steady state dr equals the command,
    so the rate limit leaves the steady angles as they are; what it changes is whether
    the loop reaches them: a rudder too slow for the loop (on the unstable branch of a
    vehicle without straight-line stability) leaves it oscillating, and those yaw rates
    are reported not settled. Each run lasts `hold_time`; the held state is polished to
    the steady turn at that yaw rate (Newton on (u, v, rudder)). The runs are integrated
    by diffrax Tsit5 at rtol 1e-10, atol 1e-12, vmapped over the yaw rates
    (docs/manoeuvres.md, "Spiral tests and pull-out").

    **Arguments:**

    - `vehicle`: one `Vehicle`; `thrust`: T (N), a number.
    - `yaw_rates`: the commanded yaw rates (rad/s), a finite 1-D sequence; default 25
      evenly spaced over +-0.95 |r| of the steady turn at the maximum deflection
      (`turning_test`).
    - `rudder_rate`: the rate limit (rad/s, > 0; `inf`: the rudder follows the command at
      once); default the vehicle's `rudder.rate_limit`.
    - `bandwidth`: the closed loop's natural frequency w (rad/s, > 0); default 2 U0/L.
    - `hold_time`: how long each yaw rate is held (s, > 0); default 100 L/U0.

    **Returns:** a `SpiralTest` of kind "reverse" (`r` the yaw rates as given; a yaw
    rate not held: `settled` False, its numbers NaN).

    **Raises:** `remus_jax.ParameterError` naming the field, or `vehicle` when its
    Nomoto model at x0 has no finite time constant.
    """
    _single(vehicle, "reverse_spiral_test")
    setup = _setup(vehicle, thrust, rudder_rate, None, "reverse_spiral_test")
    hold, _ = _times(setup, hold_time, None, "hold_time", 100.0)
    U0, L = float(setup.U0[0]), float(setup.length[0])
    nm = nomoto(vehicle, thrust)
    limit = float(setup.max_deflection[0])
    if yaw_rates is None:
        r_max = abs(turning_test(vehicle, thrust, limit).steady_r)
        yaw_rates = np.linspace(-0.95 * r_max, 0.95 * r_max, 25)
    try:
        yaw_rates = np.atleast_1d(np.asarray(yaw_rates, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError("yaw_rates", "must be yaw rates in rad/s") from None
    if yaw_rates.ndim != 1 or not np.all(np.isfinite(yaw_rates)):
        raise ParameterError("yaw_rates", "must be a finite 1-D array (rad/s)", yaw_rates.shape)
    w = 2 * U0 / L if bandwidth is None else _positive("bandwidth", bandwidth)
    if not np.isfinite(nm.T) or nm.K == 0:
        raise ParameterError("vehicle", "its Nomoto model at x0 has no finite time constant; give a vehicle whose "
                             "rudder turns it")
    # Closed loop T e'' + (1 - K kp) e' - K ki e = 0 with natural frequency w, damping 1.
    kp = (1 - 2 * w * nm.T) / nm.K
    ki = -w**2 * nm.T / nm.K
    dtype = jnp.result_type(float)
    arrays = (jnp.asarray(a, dtype) for a in (kp, ki, limit, setup.rate[0], 10 * w, hold))  # traced: compiled once
    x, ok = _reverse_run(jax.tree.map(lambda a: a[0], setup.model), jnp.asarray(yaw_rates, dtype), *arrays, 1e-10,
                         1e-12)
    x, ok = np.asarray(x), np.asarray(ok)
    return SpiralTest(kind="reverse", rudder=np.where(ok, x[:, 2], np.nan), r=yaw_rates,
                      u=np.where(ok, x[:, 0], np.nan), v=np.where(ok, x[:, 1], np.nan), settled=ok)


# ======================================================================================
# Nomoto


@dataclasses.dataclass(frozen=True)
class NomotoModel:
    """The first-order Nomoto model of the yaw response, T r' + r = K dr (docs/manoeuvres.md,
    "The Nomoto model"), as `nomoto` and `fit_nomoto` return it.

    `source` says where it comes from ("linearisation", or "zig-zag 10/10 fit", say);
    `K` (1/s: steady yaw rate per rad of rudder) and `T` (s; negative for a vehicle
    without straight-line stability). From the linearisation (`nomoto`) also the
    second-order model's `T1`, `T2` (complex for a complex pair of sway-yaw
    eigenvalues; T1 T2 = 1/det, T1 + T2 = -trace/det) and `T3` (its zero), with
    T = T1 + T2 - T3; from a fit (`fit_nomoto`) the `rms_residual` of r' (rad/s^2), the
    `r_squared` (the fraction of the variance of r' the model explains: near 1 where the
    first-order model describes the response) and the number of samples. Sign
    convention of the package: positive dr turns to port, so
    K < 0 for a stable vehicle with stern rudders (and K > 0 on the unstable branch
    through x0 of an unstable one). The fields a source does not give are None;
    `to_dict()` gives those it does (a complex time constant as [real, imag]). A pytree
    (`source` and `samples` static), so `jax.jit` and `jax.vmap` of `nomoto` return one.
    """

    K: float
    T: float
    source: str
    T1: complex | None = None
    T2: complex | None = None
    T3: float | None = None
    rms_residual: float | None = None
    r_squared: float | None = None
    samples: int | None = None

    def to_dict(self) -> dict:
        c = lambda z: None if z is None else (z.real if z.imag == 0 else [z.real, z.imag])  # noqa: E731
        d = {"K": self.K, "T": self.T, "source": self.source}
        if self.source == "linearisation":
            d.update(T1=c(self.T1), T2=c(self.T2), T3=self.T3)
        else:
            d.update(rms_residual=self.rms_residual, r_squared=self.r_squared, samples=self.samples)
        return d


jax.tree_util.register_dataclass(NomotoModel, data_fields=["K", "T", "T1", "T2", "T3", "rms_residual", "r_squared"],
                                 meta_fields=["source", "samples"])


def _nomoto_terms(model: Model):
    """(K, T, T1, T2, T3, det A, a21 b1 - a11 b2) of the linearisation at x0, in jnp
    (differentiable; see `nomoto`)."""
    c, U0 = model.coefficients, model.U0
    a11, a12, a21, a22 = U0 * c.G, U0 * c.H, U0 * c.I, U0 * c.J
    b1, b2 = U0**2 * c.P, U0**2 * c.Q
    tr, det = a11 + a22, a11 * a22 - a12 * a21
    num0 = a21 * b1 - a11 * b2
    K, T3 = num0 / det, b2 / num0
    # The eigenvalues of A without cancellation: the larger in modulus, big, then det/big;
    # T_i = -1/lambda_i (T1 the faster).
    s = jnp.sqrt(tr**2 - 4 * det + 0j)
    big = (tr + jnp.where(tr >= 0, 1.0, -1.0) * s) / 2
    return K, -tr / det - T3, -1 / big, -big / det, T3, det, num0


def nomoto(vehicle: Vehicle, thrust) -> NomotoModel:
    """The Nomoto model from the linearisation at x0 (Eq. 14 with the rudder input).

    Linearised at x0 = (U0, 0, 0), sway and yaw obey [v', r'] = A [v, r] + b dr with
    A = U0 [[G, H], [I, J]] (Eq. 14) and b = U0^2 [P, Q] (docs/theory.md, "Rudder
    deflection"), so r/dr = (b2 s + a21 b1 - a11 b2)/(s^2 - tr(A) s + det(A)) =
    K (1 + T3 s)/((1 + T1 s)(1 + T2 s)): K = (a21 b1 - a11 b2)/det A, T1 T2 = 1/det A,
    T1 + T2 = -tr A/det A, T3 = b2/(a21 b1 - a11 b2). Reduced to first order as in ship
    practice (Nomoto 1957): T = T1 + T2 - T3 (docs/manoeuvres.md, "The Nomoto model").

    Differentiable with respect to the vehicle's fields and the thrust (`jax.grad`,
    `jax.jit`, `jax.vmap` over vehicles; `NomotoModel` is a pytree): K and T are rational
    functions of the reduced coefficients and U0 = sqrt(-T/Xu|u|). Inside a traced
    function the fields are jax arrays and the singularity check below is skipped (K, T
    are then inf or NaN where it would raise).

    **Arguments:**

    - `vehicle`: one `Vehicle`.
    - `thrust`: T (N, > 0), a number.

    **Returns:** a `NomotoModel` of source "linearisation", with `T1`, `T2` (complex) and
    `T3`.

    **Raises:** `remus_jax.ParameterError` naming `vehicle` where det A = 0 or the rudder
    has no steady effect.
    """
    check_vehicle(vehicle, "nomoto")
    _single(vehicle, "nomoto")
    if np.ndim(thrust) != 0:
        raise ParameterError("thrust", "must be a number (N)", np.shape(thrust))
    K, T, T1, T2, T3, det, num0 = _nomoto_terms(compile_model(vehicle, thrust))
    if any(isinstance(x, jax.core.Tracer) for x in (K, T, T1, T2, T3)):
        return NomotoModel(K=K, T=T, source="linearisation", T1=T1, T2=T2, T3=T3)
    if float(det) == 0 or float(num0) == 0:
        raise ParameterError("vehicle", "the linearisation at x0 is singular (det A = 0) or the rudder has no "
                             "steady effect: no Nomoto model")
    return NomotoModel(K=float(K), T=float(T), source="linearisation", T1=complex(T1), T2=complex(T2),
                       T3=float(T3))


def fit_nomoto(test: ZigZagTest, n_per_piece: int = 200) -> NomotoModel:
    """The Nomoto model fitted to a simulated zig-zag by integral least squares: K and T
    minimise the integral over the whole run, from t = 0 (the rudder's first command, at
    x0) to the third reversal (the end of the zig-zag), of (r' - (K dr - r)/T)^2 dt,
    every instant weighted equally (r' from the vector field). Written r' = a dr + b r,
    the problem is linear in (a, b) = (K/T, -1/T), with the same residuals, so it is
    solved exactly. The integral is taken piece by piece (each piece of the run, between
    two events, the rudder linear in time on it): `n_per_piece`-point Gauss-Legendre
    quadrature on each, the piece integrated again from its recorded start (as
    `manoeuvre_history` does), so the fit does not depend on how the run is sampled
    (docs/manoeuvres.md, "The Nomoto model").

    **Arguments:**

    - `test`: a completed `ZigZagTest` (status "success") from `zigzag_test`.
    - `n_per_piece`: quadrature nodes per piece (>= 2; default 200, where K and T have
      converged to 1e-9 relative: the integrand is C^1 on a piece, v|v| and r|r| having a
      jump in their second derivative where v or r changes sign, so the error falls as
      n^-3).

    **Returns:** a `NomotoModel` of source "zig-zag rudder/heading fit" ("zig-zag 10/10
    fit"), with its `rms_residual` (rad/s^2, the root mean square over time of the
    residual of r'), `r_squared` (1 - the residual's integral over that of the variance
    of r', time-weighted) and number of `samples` (nodes).

    **Raises:** `remus_jax.ParameterError` naming `test` where it is not a zig-zag from
    `zigzag_test` or did not complete, `n_per_piece` where it is below 2.
    """
    if not isinstance(test, ZigZagTest) or test.pieces is None:
        raise ParameterError("test", "must be a ZigZagTest from remus_jax.zigzag_test")
    if test.status != "success":
        raise ParameterError("test", "the zig-zag did not complete", test.status)
    t, y, dr, w = _quadrature_samples(test, n_per_piece)
    model = jax.tree.map(lambda a: a[0], test.pieces.model)
    dtype = jnp.result_type(float)
    r_dot = np.asarray(_yaw_acceleration(model, jnp.asarray(y, dtype), jnp.asarray(dr, dtype)))
    K, T, rms = fit_first_order(dr, y[:, 2], r_dot, w)
    mean = np.sum(w * r_dot) / np.sum(w)
    return NomotoModel(K=K, T=T, source=f"zig-zag {test.name} fit", rms_residual=rms,
                       r_squared=float(1 - rms**2 * np.sum(w) / np.sum(w * (r_dot - mean) ** 2)), samples=int(t.size))


def _quadrature_samples(test, n_per_piece: int):
    """`(t, states, rudder, weights)` at the `n_per_piece` Gauss-Legendre nodes of each
    piece of a test's run, with the quadrature weights (s): sum(weights f) is the integral
    of f over the run, to the quadrature's accuracy."""
    if int(n_per_piece) < 2:
        raise ParameterError("n_per_piece", "must be >= 2", n_per_piece)
    x, wx = np.polynomial.legendre.leggauss(int(n_per_piece))
    model, pt, py, pr, prate = _padded_pieces(test)
    dtype = jnp.result_type(float)
    ts, ys, drs = _pieces_history(model, jnp.asarray(pt, dtype), jnp.asarray(py, dtype), jnp.asarray(pr, dtype),
                                  jnp.asarray(prate, dtype), int(n_per_piece), 1e-10, 1e-12,
                                  nodes=jnp.asarray((x + 1) / 2, dtype))
    w = np.diff(pt)[:, None] * (wx / 2)
    ts, ys, drs, w = (np.asarray(a).reshape(-1, *np.shape(a)[2:]) for a in (ts, ys, drs, w))
    keep = np.isfinite(ts)
    return ts[keep], ys[keep], drs[keep], w[keep]


@eqx.filter_jit
def _yaw_acceleration(model, y, dr):
    return jax.vmap(lambda yy, d: rates(model, yy, rudder=d)[2])(y, dr)


def fit_first_order(dr, r, r_dot, weights=None):
    """Weighted least squares of r' = (K dr - r)/T over samples, minimising
    sum(weights residual^2) (equal weights by default): `(K, T, rms residual of r')`, the
    rms weighted the same way. Linear in (a, b) = (K/T, -1/T) with the same residuals,
    so solved exactly."""
    dr, r, r_dot = (np.asarray(a, float) for a in (dr, r, r_dot))
    w = np.ones_like(r_dot) if weights is None else np.asarray(weights, float)
    sw = np.sqrt(w)
    X = jnp.stack([jnp.asarray(sw * dr), jnp.asarray(sw * r)], axis=-1)
    (a, b), *_ = jnp.linalg.lstsq(X, jnp.asarray(sw * r_dot))
    a, b = float(a), float(b)
    res = r_dot - (a * dr + b * r)
    return -a / b, -1 / b, float(np.sqrt(np.sum(w * res**2) / np.sum(w)))


# ======================================================================================
# IMO MSC.137(76)


@dataclasses.dataclass(frozen=True)
class Criterion:
    """One line of the manoeuvring standards (`imo_criteria`): `name`, the `value` and
    its `limit` (in `unit`: "L" body lengths or "deg"), whether it `passed` (value <=
    limit; None, with `value` None: not computed, with the reason in `note`); `note`
    says what the line was computed from. `to_dict()` gives the fields."""

    name: str
    value: float | None
    limit: float
    unit: str
    passed: bool | None
    note: str = ""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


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
    """
    L, U = turning.length, turning.speed
    out = []

    def line(name, value, limit, unit, ok_status, note=""):
        if value is None or not ok_status or not np.isfinite(value):
            out.append(Criterion(name, None, limit, unit, None, note or "not computed"))
        else:
            out.append(Criterion(name, float(value), limit, unit, bool(value <= limit), note))

    tc_ok = turning.status == "success"
    line("advance", turning.advance_L, 4.5, "L", tc_ok, f"turning circle at {math.degrees(turning.rudder):g} deg")
    line("tactical diameter", turning.tactical_diameter_L, 5.0, "L", tc_ok,
         f"turning circle at {math.degrees(turning.rudder):g} deg")
    first, second = overshoot_limits(L / U)
    z_ok = zigzag10 is not None and zigzag10.status == "success"
    ten = z_ok and all(abs(abs(math.degrees(a)) - 10.0) < 1e-9 for a in (zigzag10.rudder, zigzag10.heading))
    reach = distance_travelled(zigzag10, zigzag10.time_to_first_switch) / L if ten else None
    line("initial turning (10 deg rudder)", reach, 2.5, "L", ten,
         "distance travelled until the heading has changed by 10 deg" if ten else
         "not computed (needs a completed 10/10 zig-zag)")
    f1 = None if zigzag10 is None else math.degrees(zigzag10.first_overshoot)
    f2 = None if zigzag10 is None else math.degrees(zigzag10.second_overshoot)
    line("10/10 zig-zag first overshoot", f1, first, "deg", z_ok, f"L/U = {L / U:.3g} s")
    line("10/10 zig-zag second overshoot", f2, second, "deg", z_ok, f"L/U = {L / U:.3g} s")
    z2 = zigzag20 is not None and zigzag20.status == "success"
    line("20/20 zig-zag first overshoot", None if zigzag20 is None else math.degrees(zigzag20.first_overshoot),
         25.0, "deg", z2, "" if zigzag20 is not None else "not computed (20 deg exceeds the maximum deflection)")
    line("stopping (track reach)", None, 15.0, "L", False,
         "not modelled: constant thrust, no propeller dynamics (no crash stop)")
    return out
