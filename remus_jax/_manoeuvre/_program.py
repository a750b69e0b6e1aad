"""The program runner: a manoeuvre as a short rudder program run for a batch of lanes by
the setup's integration method (`AbstractBatchMethod.solve`, one that locates events and
takes each lane's own end time: `Lanes`), its conditions located on the dense output, and
the steady states polished by Newton's method (the package docstring,
`remus_jax._manoeuvre`)."""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot
from .._actuator import Actuator, RudderRamp
from .._current import CalmWater
from .._equilibria import equilibrium_from
from .._fields import edge_status, eq11_components, heading_kinematics, rates_components, water_velocity
from .._integrate._methods import AbstractBatchMethod
from .._integrate._status import SUCCESS
from .._misc import pad_to_multiple
from .._model import Model
from .._sharding import device_map, gather, put
from .._stability import hurwitz_stable, jacobian
from .._status import Status
from ._setup import _Setup

#: A manoeuvre's own codes (`remus_jax.Status`), next to the integration's: a condition of
#: the program (a heading, a yaw check) was not met within `max_time` of the previous one;
#: a steady state was not reached within the hold time (or the state reached is not a
#: stable equilibrium).
NOT_REACHED, NOT_SETTLED = Status.not_reached, Status.not_settled
# A hold for a steady state ends once the relative state changes by less than
# SETTLE_RATE settle_tol U0 per L/U0: it is then within SETTLE_RATE / lambda settle_tol U0
# of the equilibrium, lambda the slowest decay rate in U0/L (at x0 of a straight-line-stable
# design, its stability margin). It counts as settled if it is within SETTLE_REACH
# settle_tol U0 of the polished equilibrium: decay rates down to 0.01 U0/L (margins of
# 0.05, `optimise_rudder`'s, settle). A smaller SETTLE_RATE would hold longer for every
# item and, at rtol 1e-8, come near the integrator's own noise in the rates.
SETTLE_RATE = 0.1
SETTLE_REACH = 10.0


# The kinds of target of a program. SETTLE: a hold in which only the relative state is
# integrated (the position and heading are left where they were), for steady states: a
# third of the work of a step of the full state, which also computes the kinematics.
ABS_HEADING, HEADING, YAW_EXTREMUM, HOLD, SETTLE = 0, 1, 2, 3, 4



def _piece_field(t, y, a):
    """The per-lane vector field of a piece (local time from 0), with
    the piece's rudder, linear in time: Eq. 11 (`eq11_components`) on the relative state
    (3 states), and with Eq. 16 (`heading_kinematics`) on (u, v, r, x, y, psi, cos psi,
    sin psi) (8 states): the heading's cosine and sine carried as states, c' = -r s,
    s' = r c, so that no step evaluates a cosine or sine (they were most of its work).
    Each lane's model rides in its arguments `a` (one per lane, as `solve` takes them;
    the lanes integrator gathers them when it compacts its lanes)."""
    m = a["model"]
    d = eq11_components(y[0], y[1], y[2], m.coefficients, m.thrust, RudderRamp(0.0, a["angle"], a["rate"])(t))
    if len(y) == 3:
        return d
    c, s = y[6], y[7]
    return d + heading_kinematics(y[0], y[1], y[2], c, s, CalmWater(), t) + (-y[2] * s, y[2] * c)


def _current_piece_field(t, y, a, current):
    """`_piece_field` in a current (`run_program`'s `current`): the one vector field
    (`remus_jax._fields.rates_components`, with Eq. 2's terms where the current has them)
    at the absolute time `a["t_start"] + t` on the full state, the heading's cosine and sine
    carried as in calm water, and the water's earth-frame velocity at the vehicle
    integrated into the drift (the last two of 10 states). The relative state alone (3
    states, a steady state's hold) has calm water's dynamics, exact in a steady uniform
    current (docs/currents.md, "Portraits and manoeuvres in a current")."""
    if len(y) == 3:
        return _piece_field(t, y, a)
    m = a["model"]
    time = a["t_start"] + t
    d = rates_components(m, time, y[:6], current, RudderRamp(0.0, a["angle"], a["rate"])(t))
    c, s = y[6], y[7]
    water = tuple(jnp.broadcast_to(w, jnp.shape(y[3])) for w in water_velocity(current, time, y[3], y[4]))
    return d + (-y[2] * s, y[2] * c) + water


def _current_condition(t, y, a):
    """`_condition` with the heading measured from the start's, `a["psi0"]`."""
    return _condition(t, y[:5] + (y[5] - a["psi0"],), a)


def _settled(t, y, a):
    """Negative once the relative state has stopped changing: |(u', v', r' L)| L/U0^2
    below `settle_rate`, the rudder at rest (elementwise; the lane's model rides in its
    arguments)."""
    m = a["model"]
    d = eq11_components(y[0], y[1], y[2], m.coefficients, m.thrust, RudderRamp(0.0, a["angle"], a["rate"])(t))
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
    """How many pieces (solves) a program needs at most: one per target, plus one per
    ramp end (the first command and each new one) with a finite rudder rate."""
    return n_targets + (n_commands + 1 if ramps else 0)


def run_program(model: Model, y0, command0, rate_limit, kinds, levels, commands, max_time, bound,
                method: AbstractBatchMethod, n_iter: int, settle_rate=0.0, uses=(True, True), current=None,
                t0=0.0) -> Run:
    """Run a rudder program for a batch of lanes (traceable).

    **Arguments:** `model` with leaves of shape (n,) (one model per lane); `y0` (n, 6)
    initial states; `command0` (n,) the first rudder command (the rudder starts at 0 and
    moves to it at `rate_limit` (n,), rad/s, `inf` for a step: the ideal actuator,
    `remus_jax._actuator.Actuator` with no lag, each piece its `RudderRamp`); `kinds`
    (J,) the kind of each target (`ABS_HEADING`: |psi| reaches `level`; `HEADING`: psi crosses
    `level`; `YAW_EXTREMUM`: r crosses 0; `HOLD`: `level` seconds pass; `SETTLE`: the
    relative state alone integrated, the position and heading left as they were, for
    `level` seconds or until it has stopped changing, |(u', v', r' L)| L/U0^2 <
    `settle_rate`, whichever comes first); `levels`,
    `commands` (n, J): the level of each target and the command given when it is met
    (NaN: none); `max_time` the seconds each condition may take; `bound` the velocity
    bound; `method` the integration method (`supports_events` and `supports_own_t1`,
    static); `n_iter` (static) the number of pieces (`n_pieces`); `settle_rate` (see
    `SETTLE`); `uses` (static): whether the program has targets other than `SETTLE`, and
    `SETTLE` targets (the solve of each is compiled only where used). `n` must be a
    multiple of 8 (the lanes' padding). `current` (default None, calm water: the program
    as it always was) a current for every lane, the run starting at time `t0` (s): the
    heading conditions are measured from the start's heading `y0[:, 5]`, and `at_y`
    gains the water's displacement along the path (north, east) since the start, so
    (n, J, 8) (`_current_piece_field`).

    **Returns:** a `Run`.
    """
    n, J = levels.shape
    dtype = y0.dtype
    lanes = jnp.arange(n)
    kinds = jnp.asarray(kinds, jnp.int32)
    actuator = Actuator(rate_limit=rate_limit)  # the ideal one (T = 0): ramps, or steps
    instant = actuator.steps
    start = jnp.where(instant, command0, jnp.zeros_like(command0))
    nan = jnp.nan
    y_start = _with_heading_vector(y0)
    width = 6
    if current is not None:  # the drift: the water's displacement along the path
        y_start = jnp.concatenate([y_start, jnp.zeros((n, 2), dtype)], axis=1)
        width = 8
        field = functools.partial(_current_piece_field, current=current)
        condition = _current_condition
    else:
        field, condition = _piece_field, _condition
    carry = dict(
        t=jnp.zeros(n, dtype), y=y_start, angle=start, command=command0, j=jnp.zeros(n, jnp.int32),
        t_active=jnp.zeros(n, dtype), status=jnp.zeros(n, jnp.int32),
        at_t=jnp.full((n, J), nan, dtype), at_y=jnp.full((n, J, width), nan, dtype), at_rudder=jnp.full((n, J), nan, dtype),
        piece_t=jnp.full((n, n_iter + 1), nan, dtype).at[:, 0].set(0.0),
        piece_y=jnp.full((n, n_iter + 1, 6), nan, dtype).at[:, 0].set(y0),
        piece_rudder=jnp.full((n, n_iter + 1), nan, dtype).at[:, 0].set(start),
        piece_rate=jnp.zeros((n, n_iter), dtype),
    )

    def piece(i, c):
        done = (c["j"] >= J) | (c["status"] != SUCCESS)
        jj = jnp.minimum(c["j"], J - 1)
        kind, level, new_command = kinds[jj], levels[lanes, jj], commands[lanes, jj]
        ramp, ramp_left = actuator.ramp(0.0, c["angle"], c["command"])  # local time from 0
        rate = jnp.where(done, 0.0, ramp.rate)
        ramp_left = jnp.where(done, jnp.inf, ramp_left)
        timed = (kind == HOLD) | (kind == SETTLE)
        hold_left = jnp.where(timed, level - (c["t"] - c["t_active"]), jnp.inf)
        budget_left = jnp.where(timed, jnp.inf, max_time - (c["t"] - c["t_active"]))
        length = jnp.where(done, 0.0, jnp.minimum(jnp.minimum(ramp_left, hold_left), budget_left))
        args = dict(kind=jnp.where(done, HOLD, kind), level=level, angle=c["angle"], rate=rate, model=model)
        if current is not None:
            args.update(t_start=t0 + c["t"], psi0=y0[:, 5])
        rest = dict(args, settle_rate=jnp.broadcast_to(settle_rate, (n,)))
        # A state already at rest needs no settling (its event could not change sign).
        at_rest = (kind == SETTLE) & ~done & (_settled(0.0, tuple(c["y"][:, k] for k in range(3)), rest) <= 0)
        length = jnp.where(at_rest, 0.0, length)
        hold_left = jnp.where(at_rest, 0.0, hold_left)
        # Two solves, each idle (length 0) for the lanes of the other: the full state with
        # the events, and the relative state alone while settling (each only where the
        # program has targets for it: `uses`, static); each lane its own end time.
        settle = (kind == SETTLE) & ~done
        y8, status, t_hit = c["y"], jnp.zeros(n, jnp.int32), jnp.full(n, jnp.nan, dtype)
        if uses[0]:
            sol = method.solve(field, c["y"], 0.0, jnp.where(settle, 0.0, length), args, event=condition,
                               bound=bound)
            y8, status, t_hit = sol.final, sol.status, sol.t_event
            if current is not None:  # stopped at a grid's edge or on land: its own code
                status = edge_status(current, t0 + c["t"] + length, tuple(y8[:, k] for k in range(6)), status)
        if uses[1]:
            sol = method.solve(_piece_field, c["y"][:, :3], 0.0, jnp.where(settle, length, 0.0), rest,
                               event=_settled, bound=bound)
            y8 = jnp.where(settle[:, None], jnp.concatenate([sol.final, c["y"][:, 3:]], axis=1), y8)
            status = jnp.where(settle, sol.status, status)
            t_hit = jnp.where(settle, sol.t_event, t_hit)
        y1 = y8[:, :6]
        kept = y1 if current is None else jnp.concatenate([y1, y8[:, 8:]], axis=1)  # and the drift
        hit = jnp.isfinite(t_hit) & ~done
        dt = jnp.where(hit, t_hit, length)
        t = c["t"] + dt
        ramp_end = ~hit & ~done & (length == ramp_left)
        angle = jnp.where(ramp_end, c["command"], RudderRamp(0.0, c["angle"], rate)(dt))
        met = ~done & (status == SUCCESS) & (hit | (~hit & (length == hold_left)))
        out_of_time = ~done & (status == SUCCESS) & ~hit & (length == budget_left) & ~(length == ramp_left)
        at = (lanes, jnp.where(met, jj, J))  # index J: dropped
        at_t = c["at_t"].at[at].set(t, mode="drop")
        at_y = c["at_y"].at[at].set(kept, mode="drop")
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
    (one lane; vmapped by the callers): Newton's method from `nu`
    (`remus_jax._equilibria.equilibrium_from`, as `remus_jax.find_equilibria`). **Returns:** `(equilibrium (3,), settled)`, settled
    when Newton converged, `nu` is within `SETTLE_REACH` settle_tol U0 of it and it is stable."""
    eq, converged = equilibrium_from(model, nu / model.U0, rudder, rtol, atol, max_steps)
    stable = hurwitz_stable(jacobian(model, nu=eq, rudder=rudder))
    close = jnp.max(jnp.abs(nu - eq)) <= SETTLE_REACH * settle_tol * model.U0
    return eq, converged & stable & close


# The short programs (zig-zag, pull-out) are padded to _SHORT targets with holds of
# length 0, which are met at once, and compile both solves, so that the zig-zag and
# the pull-out share one compiled program (an idle loop costs nothing at run time).
_SHORT = 5
_SHORT_PIECES = n_pieces(_SHORT, _SHORT, True)


def _program(*args) -> Run:
    """`_program_jit(*args)`, exported ahead of time where the cache is on (remus_jax._aot)."""
    return _aot.call("program", _program_jit, *args, out=_RUN)


_RUN = jax.tree.structure(Run(*range(len(Run._fields))))


@eqx.filter_jit
def _program_jit(model, command0, rate_limit, kinds, levels, commands, max_time, bound, method, n_iter, settle_rate,
                 uses, current=None, start=None, t0=0.0):
    y0 = _start_states(model) if start is None else _start_states(model, start)
    return run_program(model, y0, command0, rate_limit, kinds, levels, commands, max_time, bound,
                       method, n_iter, settle_rate, uses, current, t0)


def _polish(model, at_y, at_rudder, settle_tol):
    """Every target's state (n, J) polished to the equilibrium at its rudder angle
    (`steady_state`): `(equilibria (n, J, 3), settled (n, J))`. `settle_tol` is passed as
    an array, traced: one compiled program for every `settle_tol`."""
    return _aot.call("polish", _polish_program, model, at_y, at_rudder, np.asarray(settle_tol, float))


@eqx.filter_jit
def _polish_program(model, at_y, at_rudder, settle_tol):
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
    """Run a program of at most _SHORT targets (padded with zero holds) by the setup's method."""
    # The arguments assembled in numpy (concrete: no XLA program per operation).
    levels, commands = np.asarray(levels, float), np.asarray(commands, float)
    n, J = levels.shape
    pad = _SHORT - J
    kinds = np.asarray(tuple(kinds) + (HOLD,) * pad, np.int32)
    levels = np.concatenate([levels, np.zeros((n, pad))], axis=1)
    commands = np.concatenate([commands, np.full((n, pad), np.nan)], axis=1)
    args = (model, np.asarray(command0, float), np.asarray(rates, float), kinds, levels, commands,
            np.asarray(max_time, float), _bound(setup), setup.method, _SHORT_PIECES, np.asarray(settle_rate, float),
            (True, True))
    if setup.current is None:
        return _program(*args)
    return _program_jit(*args, setup.current, np.asarray(setup.start, float), np.asarray(setup.t0, float))


def _start_states(model: Model, start=None):
    """Straight running at x0 = (U0, 0, 0), at the origin heading north, or at `start`
    (x0, y0, psi0) (m, m, rad): (n, 6)."""
    z = jnp.zeros_like(model.U0)
    if start is None:
        return jnp.stack([model.U0, z, z, z, z, z], axis=-1)
    return jnp.stack([model.U0, z, z, z + start[0], z + start[1], z + start[2]], axis=-1)


def _bound(setup: _Setup):
    return np.asarray(100.0 * float(np.max(setup.U0)))


def _program_chunk(consts, item, *, kinds, n_iter, method):
    """`run_program` on one chunk of lanes, from straight running at x0: `consts` =
    (max_time, bound, settle_rate), `item` = (model, command0, rates, levels, commands),
    one lane each; `kinds` (a tuple) and `n_iter` as for `run_program`."""
    max_time, bound, settle_rate = consts[:3]
    model, command0, rates, levels, commands = item
    uses = (any(k != SETTLE for k in kinds), SETTLE in kinds)
    if len(consts) == 3:
        return run_program(model, _start_states(model), command0, rates, jnp.asarray(kinds, jnp.int32), levels,
                           commands, max_time, bound, method, n_iter, settle_rate, uses)
    current, start, t0 = consts[3:]  # in a current, from a start pose at a time
    return run_program(model, _start_states(model, start), command0, rates, jnp.asarray(kinds, jnp.int32), levels,
                       commands, max_time, bound, method, n_iter, settle_rate, uses, current, t0)


@functools.lru_cache(maxsize=None)
def _chunk_solver(kinds: tuple, n_iter: int, method: AbstractBatchMethod):
    return functools.partial(_program_chunk, kinds=kinds, n_iter=n_iter, method=method)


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
    if setup.current is not None:
        consts = consts + (setup.current, np.asarray(setup.start, float), np.asarray(setup.t0, float))
    solve, mesh = device_map(_chunk_solver(tuple(int(x) for x in kinds), int(n_iter), setup.method), devices)
    run = gather(solve(put(consts, mesh, split=False), put(items, mesh, split=True)))
    return jax.tree.map(lambda a: a.reshape((per,) + a.shape[2:])[:n], run)
