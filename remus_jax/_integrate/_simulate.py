"""Integration of the model with diffrax: trajectories (`simulate`) and final states of a
batch (`simulate_final`), each with a per-trajectory status instead of raising, so one
failing trajectory never aborts a batch.
"""

from __future__ import annotations

from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._current import Current, CurrentPath, as_current
from .._errors import ParameterError
from .._fields import edge_status, vector_field
from .._flows_io import _grids, check_time_span
from .._validate import as_states, check, check_count, check_deflection, check_single, check_tolerances
from .._model import Model, compile_checked
from .._vehicle import Vehicle
from ._field import ModelField
from ._methods import AbstractBatchMethod, Lanes, check_method, kinks_as_save_times, step_controller
from ._status import from_diffrax
from ._tails import LinearTails

__all__ = ["Trajectory", "simulate", "simulate_final", "integrate_trajectories"]


class Trajectory(eqx.Module):
    """The result of `simulate` (jax arrays): times `ts` (n_t,), states `ys`
    (..., n_t, n_state) (or the structure of `save_fn`'s result) and an integer `status`
    (...) per trajectory (see `remus_jax.Status`; in a gridded current also `left_grid`
    and `land`, docs/currents.md, "Portraits and manoeuvres in a current")."""

    ts: Any
    ys: Any
    status: Any

    @property
    def ok(self):
        return self.status == 0


@eqx.filter_jit
def integrate_trajectories(model: Model, y0, ts, current, rudder, solver, rtol, atol, max_steps, save_fn):
    """`simulate`'s compiled core: a vmapped `diffrax.diffeqsolve` over the leading axes of
    `y0`, saving at `ts` (optionally the reduction `save_fn(t, y)`)."""
    controller = step_controller(rtol, atol, current)
    fn = None if save_fn is None else (lambda t, y, a: save_fn(t, y))
    # A gridded current (6 states): the state where the integration stopped is saved too
    # (diffrax's t1 save holds it), for the grids' edge rule (`edge_status`); other
    # currents compile the program they always did.
    edges = bool(_grids(current)) and y0.shape[-1] == 6
    saveat = (diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, **({} if fn is None else {"fn": fn})),
                                         diffrax.SubSaveAt(t1=True)]) if edges
              else diffrax.SaveAt(ts=ts) if fn is None else diffrax.SaveAt(ts=ts, fn=fn))

    def one(y):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), solver, t0=ts[0], t1=ts[-1], dt0=None, y0=y,
            args=(model, current, rudder), saveat=saveat,
            stepsize_controller=controller, max_steps=max_steps, throw=False,
        )
        ys = sol.ys[0] if edges else sol.ys
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in jax.tree.leaves(ys)]))
        start = jnp.all(jnp.isfinite(vector_field(ts[0], y, (model, current, rudder))))
        status = from_diffrax(sol.result, finite, start)
        if edges:
            stop = sol.ys[1][-1]
            status = edge_status(current, ts[-1], tuple(stop[..., None, i] for i in range(6)), status[None])[0]
        return ys, status

    flat = y0.reshape(-1, y0.shape[-1])
    ys, status = jax.vmap(one)(flat)
    lead = y0.shape[:-1]
    return jax.tree.map(lambda a: a.reshape(lead + a.shape[1:]), ys), status.reshape(lead)


def _check_rudder_input(rudder, vehicle, field: str = "rudder", fin: str = "rudder"):
    """A fin angle input (the rudders', or with `fin="planes"` the stern planes'): None, a
    deflection (rad) within the fin's maximum deflection, or a function `(t, y) -> angle`."""
    if rudder is None or callable(rudder):
        return rudder
    if isinstance(rudder, (str, bytes)) or np.ndim(rudder) != 0:
        raise ParameterError(field, f"must be None, a deflection in rad, or a function {field}(t, y)",
                             type(rudder).__name__)
    x = check(field, rudder, "must be finite (rad)", None)  # traced: checked when the program runs
    return jnp.asarray(check_deflection(x, vehicle, field, fin), dtype=jnp.result_type(float))


def simulate(
    vehicle: Vehicle,
    thrust,
    y0,
    ts,
    *,
    current=None,
    rudder=None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 100_000,
    solver=None,
    save_fn=None,
) -> Trajectory:
    """Integrate the relative dynamics (3 states) or the full system (6 states).

    **Arguments:**

    - `vehicle`, `thrust` (N, > 0): the model.
    - `y0`: initial state(s), shape (..., 3) = (u_r, v_r, r) or (..., 6) =
      (u_r, v_r, r, x, y, psi); leading axes form a batch.
    - `ts`: strictly monotonic save times (s), at least two; the integration runs from
      `ts[0]` to `ts[-1]` (backwards in time when they decrease).
    - `current`: a `Current` or `CurrentPath` (only the 6-state kinematics feel it).
    - `rudder`: the rudder deflection (rad): None (zero), a number, or `rudder(t, y)`.
    - `rtol`, `atol`, `max_steps`, `solver`: adaptive step control (default
      `diffrax.Tsit5()` at rtol 1e-8, atol 1e-10).
    - `save_fn(t, y)`: save this reduction of the state instead of the state (any
      pytree of arrays; for example the earth-frame position `y[..., 3:5]`), so memory
      holds only what is needed. `ys` then has its structure.

    **Returns:** a `Trajectory` of jax arrays.
    """
    check_single(vehicle, "simulate")
    if np.ndim(thrust) != 0:
        raise ParameterError("thrust", "simulate takes one thrust (a number); for one per trajectory use "
                             "jax.vmap over simulate's arguments, or simulate_final", np.shape(thrust))
    model = compile_checked(vehicle, thrust)
    y0 = as_states(y0, "y0")
    check("ts", ts, "must be finite", None)  # numbers, not text or bools
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size < 2 or not np.all(np.isfinite(ts)):
        raise ParameterError("ts", "must be finite, with at least two times")
    if not (np.all(np.diff(ts) > 0) or np.all(np.diff(ts) < 0)):
        raise ParameterError("ts", "must be strictly increasing (or strictly decreasing, to integrate backwards)")
    check_tolerances(rtol, atol)
    max_steps = check_count("max_steps", max_steps)
    current = as_current(current)
    batched = (np.ndim(current.speed) != 0 or np.ndim(current.direction) != 0) if isinstance(current, Current) else \
        (np.ndim(current.cx) != 1 or np.ndim(current.cy) != 1) if isinstance(current, CurrentPath) else False
    if batched:
        raise ParameterError("current", "simulate takes one current for every trajectory, not a batch of currents "
                             "(run_montecarlo and simulate_final take one per trajectory)")
    check_time_span(current, float(np.min(ts)), float(np.max(ts)), field="ts")  # a gridded field's time axis
    dtype = jnp.result_type(float)
    ys, status = integrate_trajectories(model, jnp.asarray(y0, dtype=dtype), jnp.asarray(ts, dtype=dtype), current,
                                        _check_rudder_input(rudder, vehicle), diffrax.Tsit5() if solver is None else solver,
                                        float(rtol), float(atol), int(max_steps), save_fn)
    return Trajectory(ts=jnp.asarray(ts, dtype=dtype), ys=ys, status=status)


@eqx.filter_jit
def _final_states(method: AbstractBatchMethod, field: ModelField, y0, t0: float, t1: float, bound, tails,
                  kinks=None):
    """`simulate_final`'s compiled core: `method.solve` of the model's field (`t0`, `t1`
    static), stepping onto the current's `kinks` as save times where given
    (`kinks_as_save_times`, as the portraits do)."""
    saves = {} if kinks is None else dict(ts=kinks, components=(0,))
    sol = method.solve(field, y0, t0, t1, None, bound=bound, tails=tails, **saves)
    return sol.final, sol.status


def simulate_final(
    vehicle: Vehicle,
    thrust,
    y0,
    t1: float,
    *,
    t0: float = 0.0,
    current=None,
    rudder=None,
    method: AbstractBatchMethod | str | None = None,
    bound: float | None = None,
    tails: LinearTails | None = None,
):
    """The final states of a batch of trajectories, `y0` (n, 3) or (n, 6), from `t0` to `t1`.

    **Arguments:**

    - `vehicle`, `thrust`: the model; `current`, `rudder` as for `simulate`.
    - `method`: how the batch is integrated, a value: `remus_jax.Lanes(rtol, atol)`
      (default: each trajectory with its own adaptive Tsit5 step, step for step
      diffrax's, all advanced together), `remus_jax.OneSystem(...)` (the batch as one
      diffrax system with one max-norm step) or `remus_jax.Vmap(...)` (a vmapped
      `diffrax.diffeqsolve`, any solver). The tolerances are the method's (default
      rtol 1e-8, atol 1e-10).
    - `bound`: trajectories whose velocities leave it (m/s, rad/s; default 100 U0) are
      stopped with status 4.
    - `tails` (a `LinearTails` from `linear_tails`; `Lanes`, 3 relative states, forward
      in time): a trajectory that enters the ball `tails.ball(t1 - t)` around one of its
      stable equilibria is finished there in closed form, y* + V exp(Lambda (t1 - t))
      V^-1 (y - y*), within 1 % of the tolerance of the exact flow (docs/portraits.md).

    **Returns:** `(final, status)` as numpy arrays: (n, n_state) states at `t1` and (n,)
    status codes (`remus_jax.Status`; in a gridded current also `left_grid` and `land`,
    where a trajectory stopped at the grid's edge or on land).
    """
    check_single(vehicle, "simulate_final")
    model = compile_checked(vehicle, thrust)
    y0 = as_states(y0, "y0", batch=True)
    check("t0", t0, "must be finite (s)", None)
    check("t1", t1, "must be finite (s)", None)
    try:
        t0, t1 = float(t0), float(t1)
    except (TypeError, ValueError):
        raise ParameterError("t1", "t0 and t1 must be numbers (s)", (t0, t1)) from None
    if not (np.isfinite(t0) and np.isfinite(t1)) or t1 == t0:
        raise ParameterError("t1", "must be finite and differ from t0", (t0, t1))
    current = as_current(current)
    check_time_span(current, min(t0, t1), max(t0, t1), field="t1")  # a gridded field's time axis
    method = check_method(Lanes() if method is None else method, tails=tails is not None)
    # A time-varying current's nodes inside the run, for a method that does not step onto
    # them (Lanes): save times, which it steps onto (where the current enters the dynamics).
    enters = y0.shape[1] == 6 or current.eq2_terms
    kinks = kinks_as_save_times(method, current, t0, t1) if enters else None
    if tails is not None:
        if not isinstance(tails, LinearTails):
            raise ParameterError("tails", "must be a LinearTails (remus_jax.linear_tails) or None", type(tails).__name__)
        if y0.shape[1] != 3 or t1 < t0:
            raise ParameterError("tails", "apply to 3 relative states and forward time only")
    dtype = jnp.result_type(float)
    b = 100.0 * float(model.U0) if bound is None else float(bound)
    if not (np.isfinite(b) and b > 0):
        raise ParameterError("bound", "must be > 0", bound)
    field = ModelField(model, current, _check_rudder_input(rudder, vehicle))
    final, status = _final_states(method, field, jnp.asarray(y0, dtype=dtype), t0, t1, jnp.asarray(b, dtype=dtype),
                                  None if tails is None else tails.astuple(dtype),
                                  None if kinks is None else jnp.asarray(kinks, dtype=dtype))
    if y0.shape[1] == 6 and _grids(current):  # the grids' edge rule on where each stopped (docs/currents.md)
        status = edge_status(current, t1, tuple(final[:, i] for i in range(6)), status)
    return np.asarray(final), np.asarray(status)
