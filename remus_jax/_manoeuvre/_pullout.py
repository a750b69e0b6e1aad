"""The pull-out and the direct and reverse spiral tests (docs/manoeuvres.md, "Spiral tests
and pull-out")."""


import math
from typing import Any, ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._actuator import Actuator
from .._equilibria import newton_root
from .._errors import ParameterError
from .._fields import rates
from .._integrate._methods import Lanes
from .._integrate._status import SUCCESS
from .._misc import pad_to_multiple
from .._validate import check_positive_scalar
from .._results import Result, result_field
from .._vehicle import Vehicle
from ._history import ManoeuvreResult
from ._nomoto import nomoto
from ._program import (NOT_SETTLED, SETTLE, SETTLE_RATE, _bound, _polish, _program,
                       _short_program, n_pieces)
from ._setup import _check_angles, _lanes_of, _setup, _single, _times, _turn_setup
from ._turning_circle import turning_test

__all__ = ["PullOutTest", "pullout_test", "SpiralTest", "spiral_test", "reverse_spiral_test", "default_spiral_rudders"]


class PullOutTest(ManoeuvreResult):
    """Pull-out tests (`pullout_test`; docs/manoeuvres.md, "Spiral tests and pull-out"), an
    equinox Module: one item, or a batch of shape (n_designs, n_rudders) (or (n_rudders,),
    or (n_designs,), by what was given), every field an array with that leading shape
    (numpy; for one item numpy scalars); `result[i]` is item (or sub-batch) `i`. A steady
    turn at `rudder` (rad), then the rudder back to 0 (at `rate_limit`, rad/s; `inf`: a
    step) and held. `turn_r` the yaw rate of the steady turn (rad/s); `residual_r` the
    yaw rate the vehicle settles to with the rudder at 0: 0 for a straight-line-stable
    vehicle, otherwise that of the turning equilibrium at zero rudder (the same side as
    the turn); `residual_state` (..., 3) that equilibrium (u, v, r) (m/s, m/s, rad/s;
    components below 1e-13 U0 set to 0); `straight` whether it succeeded with no residual
    yaw rate (|r| <= 1e-9 rad/s); `status` a `remus_jax.Status` code (`status_name`
    its name, `ok` whether it is 0, "success"; "not_settled" where either hold did not
    reach a stable equilibrium). `to_dict()` gives the fields (`rudder_deg` in degrees,
    `rate_limit` under its JSON key `rudder_rate`, the status as its name;
    `remus_jax._results.Result`)."""

    rudder: Any = result_field(("rudder_deg", "deg"))
    rate_limit: Any = result_field("rudder_rate")
    turn_r: Any
    residual_r: Any
    residual_state: Any
    straight: Any
    status: Any = result_field(status=True)


def pullout_test(vehicle: Vehicle, thrust, rudder=None, *, rate_limit=None, settle_time=None,
                 settle_tol: float = 1e-6, method: Lanes | None = None) -> PullOutTest:
    """Pull-out tests of one vehicle or a batch of designs, at one rudder angle or several,
    in one compiled call: from x0 the rudder goes to `rudder` and is held
    until the turn has settled, then goes back to 0 (a step, or at the rate limit) and is
    held again; both held states are polished by Newton's method to their equilibria
    (docs/manoeuvres.md, "Spiral tests and pull-out").

    **Arguments:**

    - `vehicle`: one `Vehicle` or a batch (leaves with one leading axis, `stack_vehicles`).
    - `thrust`: T (N), one number or one per design.
    - `rudder`: the rudder angle of the turn (rad), one nonzero number or a 1-D array of
      them, within every design's maximum deflection; default the maximum deflection (the
      smallest of a batch's).
    - `rate_limit`: the rudder's rate limit (rad/s, > 0; `inf` a step); default the
      vehicle's `rudder.rate_limit`.
    - `settle_time`: the longest each hold lasts (s; default 400 L/U0; a hold ends once
      settled).
    - `settle_tol`, `method`: as for `turning_test` (defaults 1e-6, `remus_jax.Lanes()`).

    **Returns:** a `PullOutTest` of shape (n_designs, n_rudders) (the vehicle's batch axis,
    none for one vehicle, then the rudder's, none for one angle), with a status per item
    instead of an exception.

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    setup, rudder, rudders, settle_time, _, settle_tol = _turn_setup(
        vehicle, thrust, rudder, rate_limit, method, "pullout_test", settle_time, None, settle_tol)
    model, idx, n, padded = _lanes_of(setup, rudders.size)
    N = padded.size
    levels = np.full((N, 2), settle_time)
    commands = np.stack([np.zeros(N), np.full(N, np.nan)], axis=-1)
    dr = pad_to_multiple(np.tile(rudders, setup.n_designs), 8)
    run = _short_program(setup, model, dr, setup.rate[padded], (SETTLE, SETTLE), levels, commands, np.inf,
                         SETTLE_RATE * settle_tol)
    eq, settled = _polish(model, run.at_y, run.at_rudder, settle_tol)
    status = np.asarray(run.status)[:n]
    eq, settled = np.asarray(eq)[:n, :2], np.asarray(settled)[:n, :2]
    status = np.where((status == SUCCESS) & ~np.all(settled, axis=1), NOT_SETTLED, status)
    residual = np.where(np.abs(eq[:, 1]) < 1e-13 * setup.U0[idx, None], 0.0, eq[:, 1])
    shape = ((setup.n_designs,) if setup.batched else ()) + np.shape(rudder)
    each = lambda a: np.asarray(a).reshape(shape + np.shape(a)[1:])[()]  # noqa: E731
    return PullOutTest(rudder=each(dr[:n]), rate_limit=each(setup.rate[idx]), turn_r=each(eq[:, 0, 2]),
                       residual_r=each(residual[:, 2]), residual_state=each(residual),
                       straight=each((status == SUCCESS) & (np.abs(residual[:, 2]) <= 1e-9)),
                       status=each(status.astype(int)))


class SpiralTest(Result):
    """Spiral tests (`spiral_test`, `reverse_spiral_test`; docs/manoeuvres.md, "Spiral
    tests and pull-out"), an equinox Module: numpy arrays, one entry per step (the last
    axis), in the order run; a batch of direct spirals (`spiral_test` of a batch of
    vehicles) has the vehicles' axis first (`shape`, `result[i]`).

    Direct (`spiral_test`): `rudder` (rad) the angle of each step and `r` (rad/s) the
    steady yaw rate the vehicle settled to; reverse (`reverse_spiral_test`): `r` the
    commanded yaw rate and `rudder` the mean (steady) rudder angle that holds it. `u`,
    `v` (m/s) of the steady state; `settled` whether the step reached a steady state
    (direct: within the hold time, a stable equilibrium; reverse: the controller held
    the yaw rate within the rudder's deflection); where a step did not settle its `u`,
    `v` and the value read off (direct: `r`; reverse: `rudder`) are NaN; `kind`
    "direct" or "reverse". `to_dict()` gives the `kind` and the `points` (`rudder_deg`,
    `r`, `settled` of each step; `remus_jax._results.Result`)."""

    _DERIVED: ClassVar[tuple] = ("points",)

    kind: str = eqx.field(static=True)
    rudder: Any = result_field(None)
    r: Any = result_field(None)
    u: Any = result_field(None)
    v: Any = result_field(None)
    settled: Any = result_field(None)

    @property
    def shape(self) -> tuple:
        """The batch's shape: that of `r` without its last axis (the steps)."""
        return np.shape(self.r)[:-1]

    @property
    def points(self) -> list:
        """Each step as `{"rudder_deg", "r", "settled"}` (a list per item of a batch)."""
        if self.shape:
            return [self[i].points for i in range(self.shape[0])]
        return [{"rudder_deg": math.degrees(float(a)), "r": float(b), "settled": bool(s)}
                for a, b, s in zip(self.rudder, self.r, self.settled)]


def default_spiral_rudders(max_deflection: float, n: int = 12) -> np.ndarray:
    """The direct spiral's rudder sequence: from +max down to -max and back up, in
    steps that are finer near 0 (where the hysteresis loop of an unstable vehicle sits)."""
    half = max_deflection * np.sin(np.linspace(0, np.pi / 2, n + 1)) ** 2
    down = np.concatenate([half[::-1], -half[1:]])
    return np.concatenate([down, down[::-1][1:]])


def spiral_test(vehicle: Vehicle, thrust, rudders=None, *, rate_limit=None, hold_time=None,
                settle_tol: float = 1e-6, method: Lanes | None = None) -> SpiralTest:
    """The direct (Dieudonne) spiral test of one vehicle or a batch: from x0 the rudder is put to
    each angle of `rudders` in turn and held until the turn is steady; the steady yaw
    rate at each step is the held state polished by Newton's method to its equilibrium.
    Each step starts from where the last one ended, so for a vehicle without
    straight-line stability the steps trace the hysteresis loop of the steady-turn curve
    (docs/manoeuvres.md, "Spiral tests and pull-out"; the curve itself: `spiral_curve`).

    **Arguments:**

    - `vehicle`: one `Vehicle` or a batch (leaves with one leading axis, `stack_vehicles`:
      one lane each, every vehicle through the same steps); `thrust`: T (N), one number or
      one per design.
    - `rudders`: the rudder angles (rad), a 1-D sequence within the maximum deflection (0
      allowed), in the order run; default 49 angles from the maximum deflection down to
      minus it and back, finer near 0 (where the loop of an unstable vehicle sits).
    - `rate_limit`: the rudder's rate limit (rad/s, > 0; `inf` a step); default the
      vehicle's `rudder.rate_limit`.
    - `hold_time`: the longest each step is held (s; default 400 L/U0; a step ends once
      settled).
    - `settle_tol`, `method`: as for `turning_test` (defaults 1e-6, `remus_jax.Lanes()`).

    **Returns:** a `SpiralTest` of kind "direct" (a step that did not settle: `settled`
    False, its numbers NaN); for a batch every array has the vehicles' axis first.

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    setup = _setup(vehicle, thrust, rate_limit, method, "spiral_test")
    if rudders is None:
        rudders = default_spiral_rudders(float(np.min(setup.max_deflection)))
    rudders = _check_angles("rudders", rudders, setup, allow_zero=True)
    hold, _ = _times(setup, hold_time, None, "hold_time")
    settle_tol = check_positive_scalar("settle_tol", settle_tol)
    model, _, n, padded = _lanes_of(setup, 1)  # one lane per vehicle
    N, J = padded.size, rudders.size
    levels = np.full((N, J), hold)
    commands = np.broadcast_to(np.append(rudders[1:], np.nan), (N, J))
    run = _program(model, np.full(N, rudders[0]), setup.rate[padded], np.full(J, SETTLE, np.int32), levels, commands,
                   np.asarray(np.inf), _bound(setup), setup.method,
                   n_pieces(J, J - 1, bool(np.any(np.isfinite(setup.rate)))), np.asarray(SETTLE_RATE * settle_tol),
                   (False, True))
    eq, settled = _polish(model, run.at_y, run.at_rudder, settle_tol)
    eq = np.asarray(eq)[:n]
    ok = np.asarray(settled)[:n] & (np.asarray(run.status)[:n, None] == SUCCESS)
    each = (lambda a: a) if setup.batched else (lambda a: a[0])  # noqa: E731
    steady = lambda k: each(np.where(ok, eq[..., k], np.nan))  # noqa: E731
    return SpiralTest(kind="direct", rudder=each(np.broadcast_to(rudders, (n, J))), r=steady(2), u=steady(0),
                      v=steady(1), settled=each(ok))


def _reverse_field(model, kp, ki, actuator: Actuator):
    """The reverse spiral's closed loop, `field(t, y, r_c)` on y = (u, v, r, z, dr): a PI
    yaw-rate controller, command = sat(kp (r - r_c) + ki z), z' = r - r_c, and the rudder
    following it by the one actuator model (`remus_jax._actuator.Actuator`: a lag with the
    rate clip; one that steps: the rudder is the command, dr unused)."""

    def field(t, y, r_c):
        command = actuator.saturate(kp * (y[2] - r_c) + ki * y[3])
        dr = actuator.angle(command, y[4])
        follow = actuator.rate(command, y[4])
        return jnp.concatenate([rates(model, y[:3], t, None, dr), jnp.stack([y[2] - r_c, follow])])

    return field


@eqx.filter_jit
def _reverse_run(model, targets, kp, ki, limit, rate, lag, hold, rtol, atol):
    # The closed loop (`_reverse_field`, the actuator's time constant `lag`) held at each
    # target yaw rate, then polished to the steady turn at that yaw rate.
    actuator = Actuator(limit, rate, lag)
    field = _reverse_field(model, kp, ki, actuator)

    def one(r_c):
        z = jnp.zeros_like(model.U0)
        y0 = jnp.stack([model.U0, z, z, z, z])
        sol = diffrax.diffeqsolve(diffrax.ODETerm(field), diffrax.Tsit5(), 0.0, hold, None, y0, args=r_c,
                                  saveat=diffrax.SaveAt(t1=True), stepsize_controller=diffrax.PIDController(
                                      rtol=rtol, atol=atol), max_steps=200_000, throw=False)
        y = sol.ys[-1]
        command = kp * (y[2] - r_c) + ki * y[3]
        dr = actuator.angle(command, y[4])  # saturated where it steps: held needs |command| < limit
        held = (sol.result == diffrax.RESULTS.successful) & (jnp.abs(command) < limit) & (
            jnp.abs(dr - command) <= 1e-6 * limit) & (jnp.abs(y[2] - r_c) <= 1e-6 * (jnp.abs(r_c) + model.U0 / model.length))

        # Polish: (u, v, dr) with the yaw rate fixed at r_c, from the held state.
        def residual(x, _):
            return rates(model, jnp.stack([x[0], x[1], r_c]), rudder=x[2]) / model.U0**2

        x, converged = newton_root(residual, jnp.stack([y[0], y[1], dr]), None, 1e-12, 1e-12, 50)
        ok = held & converged & (jnp.abs(x[2] - dr) <= 1e-4 * limit)
        return x, ok

    return jax.vmap(one)(targets)


def reverse_spiral_test(vehicle: Vehicle, thrust, yaw_rates=None, *, rate_limit=None, bandwidth=None,
                        hold_time=None) -> SpiralTest:
    """The reverse (Bech) spiral test of one vehicle: a yaw-rate controller holds each
    yaw rate of `yaw_rates` (rad/s; default 25 rates across the steady turns the
    maximum deflection gives), and the steady rudder angle is read off. Unlike the
    direct spiral it traces the steady-turn curve as a single-valued function of r,
    through its unstable middle branch.

    The controller is PI on the yaw rate, command = clip(kp (r - r_c) + ki z, +-max
    deflection), z' = r - r_c, its gains set from the linear Nomoto model at x0 (`nomoto`)
    for a closed loop of natural frequency `bandwidth` w (rad/s; default 2 U0/L) and
    damping 1. The rudder follows the command by the package's actuator model
    (`remus_jax._actuator.Actuator`) at its rate limit `rate_limit` (rad/s; default the
    vehicle's `rudder.rate_limit`; `inf`: at once, dr = command): dr' = clip((command -
    dr) / T, +-rate_limit) with the time constant T = 1/(10 w): far from the command it
    moves at the rate limit, as the other manoeuvres' ideal actuator does, and its linear
    zone is ten times faster than the loop. At a steady state dr equals the command, so
    the rate limit leaves the steady angles as they are; what it changes is whether the
    loop reaches them: a rudder too slow for the loop (on the unstable branch of a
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
    - `rate_limit`: the rudder's rate limit (rad/s, > 0; `inf`: the rudder follows the
      command at once); default the vehicle's `rudder.rate_limit`.
    - `bandwidth`: the closed loop's natural frequency w (rad/s, > 0); default 2 U0/L.
    - `hold_time`: how long each yaw rate is held (s, > 0); default 100 L/U0.

    **Returns:** a `SpiralTest` of kind "reverse" (`r` the yaw rates as given; a yaw
    rate not held: `settled` False, its numbers NaN).

    **Raises:** `remus_jax.ParameterError` naming the field, or `vehicle` when its
    Nomoto model at x0 has no finite time constant.
    """
    _single(vehicle, "reverse_spiral_test")
    setup = _setup(vehicle, thrust, rate_limit, None, "reverse_spiral_test")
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
    w = 2 * U0 / L if bandwidth is None else check_positive_scalar("bandwidth", bandwidth)
    if not np.isfinite(nm.T) or nm.K == 0:
        raise ParameterError("vehicle", "its Nomoto model at x0 has no finite time constant; give a vehicle whose "
                             "rudder turns it")
    # Closed loop T e'' + (1 - K kp) e' - K ki e = 0 with natural frequency w, damping 1.
    kp = (1 - 2 * w * nm.T) / nm.K
    ki = -w**2 * nm.T / nm.K
    dtype = jnp.result_type(float)
    rate = setup.rate[0]
    lag = 0.0 if np.isinf(rate) else 1 / (10 * w)  # no rate limit: the rudder is the command
    arrays = (jnp.asarray(a, dtype) for a in (kp, ki, limit, rate, lag, hold))  # traced: compiled once
    x, ok = _reverse_run(jax.tree.map(lambda a: a[0], setup.model), jnp.asarray(yaw_rates, dtype), *arrays, 1e-10,
                         1e-12)
    x, ok = np.asarray(x), np.asarray(ok)
    return SpiralTest(kind="reverse", rudder=np.where(ok, x[:, 2], np.nan), r=yaw_rates,
                      u=np.where(ok, x[:, 0], np.nan), v=np.where(ok, x[:, 1], np.nan), settled=ok)
