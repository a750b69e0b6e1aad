"""Integration of the 6-DOF model (`simulate6`): one or a batch of trajectories through
the integration methods' one interface (`AbstractBatchMethod.solve`), each with its
status (docs/sixdof.md, "Using it")."""

from __future__ import annotations

import functools
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot
from .._current import as_current3
from .._errors import ParameterError
from .._integrate._methods import AbstractBatchMethod, Lanes, check_method
from .._integrate._simulate import _check_rudder_input
from .._manoeuvre._setup import _check_chunking
from .._misc import pad_to_multiple
from .._sharding import device_map, gather, put
from .._results import Result, result_field
from .._status import Status
from .._validate import as_states, check_scalar
from .._vehicle import Vehicle
from ._field import COS_LIMIT, N_STATES, SixDofField
from ._model import Model6, compile_model6

__all__ = ["Simulation6", "initial_state", "simulate6"]


class Simulation6(Result):
    """The result of `simulate6` (jax arrays; leading axis n for a batch, none for one
    trajectory).

    **Arguments** (its fields): `final` (..., 12) each trajectory's state at `t1` (where
    it stopped, for a status other than success); `status` (...) a `remus_jax.Status`
    code: 0-4 as for every integration, `euler_singular` (16) where the pitch came within
    0.1 deg of +-90 deg (the state is then the one where it stopped); `ts` (..., m) the save
    times and `ys` (..., m, 12) the states there, or None (no save times asked for).
    """

    final: Any
    status: Any = result_field(status=True)
    ts: Any = result_field(optional=True, default=None)
    ys: Any = result_field(optional=True, default=None)

    @property
    def ok(self):
        """Whether each trajectory's status is `success`."""
        return self.status == Status.success


def initial_state(model: Model6) -> np.ndarray:
    """`simulate6`'s default start (docs/sixdof.md, "Using it"): running straight at the
    model's U0, u = U0 and every other component 0 (a (12,) numpy array; a single model).
    Not an equilibrium where K_prop != 0 (the straight-running equilibrium of a neutral
    vehicle has a roll offset, asin(K_prop / (zg W))) or W != B: it starts a transient.

    **Arguments:** `model` a single `Model6`.

    **Returns:** the (12,) state.
    """
    y = np.zeros(N_STATES)
    y[0] = float(model.U0)
    return y


def _solve_lanes(method: AbstractBatchMethod, field: SixDofField, y0, t0: float, t1, bound, ts):
    """The batch `y0` (n, 12) under `field` from `t0` to `t1`: `(final, status, saved)`,
    `euler_singular` where the pitch came within 0.1 deg of +-90 deg."""
    sol = method.solve(field, y0, t0, t1, None, ts=ts, components=None if ts is None else tuple(range(N_STATES)),
                       bound=bound)
    singular = (sol.status == Status.success) & (jnp.cos(sol.final[:, 10]) < COS_LIMIT)
    status = jnp.where(singular, Status.euler_singular, sol.status).astype(jnp.int32)
    return sol.final, status, sol.saved


_solve6 = eqx.filter_jit(_solve_lanes)


def _solve_chunk(consts, item, *, method, static, t0):
    """One chunk of lanes (`item`, (chunk, 12)) of `_solve_lanes`, the field's arrays in
    `consts` with (t1, bound, ts) and the rest of it in `static`."""
    arrays, t1, bound, ts = consts
    return _solve_lanes(method, eqx.combine(arrays, static), item, t0, t1, bound, ts)


@functools.lru_cache(maxsize=None)
def _chunk_solver(method: AbstractBatchMethod, static, t0: float):
    return functools.partial(_solve_chunk, method=method, static=static, t0=t0)


def _chunked(method, field, y0, t0: float, t1, bound, ts, chunk: int, devices: tuple):
    """`_solve_lanes` of a batch larger than one chunk in one compiled call: chunks of
    `chunk` lanes split across `devices`, each device running its chunks one after
    another (`remus_jax._sharding.device_map`, as the 3-DOF manoeuvre batches). Each
    lane's arithmetic does not depend on the others, so the numbers are those of one
    loop over all lanes (to rounding). **Returns:** numpy `(final, status, saved)`."""
    n = y0.shape[0]
    per = -(-n // (chunk * len(devices))) * chunk * len(devices)  # whole chunks, a multiple of the device count
    items = pad_to_multiple(y0, per).reshape(per // chunk, chunk, N_STATES)
    arrays, static = eqx.partition(field, eqx.is_array)
    solve, mesh = device_map(_chunk_solver(method, static, float(t0)), devices)
    final, status, saved = gather(solve(put((arrays, t1, bound, ts), mesh, split=False), put(items, mesh, split=True)))
    final, status = final.reshape(per, N_STATES)[:n], status.reshape(per)[:n]
    return final, status, None if saved is None else saved.reshape((per,) + saved.shape[2:])[:n]


def simulate6(vehicle: Vehicle, t1, y0=None, *, thrust=None, speed=None, rudder=None, planes=None, current=None,
              ts=None, method: AbstractBatchMethod | str | None = None, t0: float = 0.0,
              bound: float | None = None, chunk: int = 1024, devices=None) -> Simulation6:
    """Integrate one or a batch of 6-DOF trajectories (docs/sixdof.md) from `t0` to `t1`.

    **Arguments:**

    - `vehicle`: one 6-DOF vehicle (`preset(name, dof=6)`); `thrust` T (N) or `speed` U0
      (m/s), at most one (neither: U0 = 1.5 m/s, T = -Xu|u| U0^2), as `compile_model6`.
    - `t1` (s): the end, after `t0` (default 0).
    - `y0`: (12,) one state or (n, 12) a batch, (u, v, w, p, q, r, x_N, y_E, z_D, phi,
      theta, psi) with the velocities relative to the water; default straight running at
      U0 (`initial_state`).
    - `rudder`, `planes`: the rudder and stern-plane angles (rad): None (0), a number
      within the fin pair's `max_deflection`, or a function `(t, y) -> angle` of one
      trajectory's time and (12,) state (which must keep within it itself).
    - `current`: None (calm water), a horizontal `remus_jax.Current` or a `Current3D`;
      only the kinematics feel it (S12).
    - `ts`: save times (m,), increasing within [t0, t1], or None (the final states only).
    - `method`: `remus_jax.Lanes()` (default), `OneSystem()` or `Vmap()` (or its name),
      with its tolerances.
    - `bound`: a trajectory whose u, v or w leaves it in size stops (status
      `left_bounds`; default 100 U0).
    - `chunk`, `devices`: as for `remus_jax.turning_test`: a batch of more than `chunk`
      (a multiple of 8; default 1024) trajectories runs in chunks of `chunk`, inside one
      compiled call, split across `devices` (default: all of JAX's; on a CPU one unless
      `jax_num_cpu_devices` is set), each device running its chunks one after another;
      a batch of one chunk runs on JAX's default device. The numbers do not depend on
      the chunk or the device count (to rounding).

    **Returns:** a `Simulation6` (numpy arrays; one trajectory for a (12,) `y0`).
    """
    model = compile_model6(vehicle, thrust, speed=speed)
    if np.ndim(model.U0) != 0:
        raise ParameterError("vehicle", "simulate6 takes a single vehicle, not a batch")
    t0 = check_scalar("t0", t0, "must be a finite number (s)")
    t1 = check_scalar("t1", t1, "must be a finite number (s) after t0", lambda v: v > t0)
    single = y0 is None or np.ndim(y0) == 1
    y0 = initial_state(model) if y0 is None else as_states(y0, "y0", (N_STATES,))
    y0 = np.atleast_2d(y0)
    if y0.ndim != 2 or y0.shape[0] < 1:
        raise ParameterError("y0", f"must have shape ({N_STATES},) or (n, {N_STATES}) with n >= 1", y0.shape)
    if ts is not None:
        ts = np.asarray(as_states(ts, "ts", None, batch=False), dtype=float)
        if not (np.all(np.diff(ts) > 0) and ts[0] >= t0 and ts[-1] <= t1):
            raise ParameterError("ts", "must be strictly increasing, within [t0, t1]", (float(ts[0]), float(ts[-1])))
    method = check_method(Lanes() if method is None else method)
    chunk, devices = _check_chunking(chunk, devices)
    b = 100.0 * float(model.U0) if bound is None else check_scalar("bound", bound, "must be > 0", lambda v: v > 0)
    field = SixDofField(model, as_current3(current), _check_rudder_input(rudder, vehicle),
                        _check_rudder_input(planes, vehicle, "planes", "planes"))
    dtype = jnp.result_type(float)
    args = (jnp.asarray(t1, dtype), jnp.asarray(b, dtype), None if ts is None else jnp.asarray(ts, dtype))
    n = y0.shape[0]
    if n <= chunk:
        # Exported ahead of time where the CLI's cache is on (remus_jax/_aot.py); a field
        # holding a Python function (a callable rudder) has no stable key and is traced as usual.
        final, status, saved = _aot.call("solve6", _solve6, method, field, jnp.asarray(y0, dtype), t0, *args,
                                         out=jax.tree.structure((0, 0, None if ts is None else 0)), quick=False)
    else:
        final, status, saved = _chunked(method, field, np.asarray(y0, dtype), t0, *args, chunk, devices)
    out = Simulation6(final=np.asarray(final), status=np.asarray(status),
                      ts=None if ts is None else np.broadcast_to(ts, (n, ts.size)).copy(),
                      ys=None if saved is None else np.asarray(saved))
    return out[0] if single else out
