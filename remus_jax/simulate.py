"""Integration of the model with diffrax.

[`simulate`][] integrates one initial state (3 relative states, or 6 with position and
heading) or a batch of them (leading axes) and reports a per-trajectory status instead
of raising, so one failing trajectory never aborts a batch.
"""

from __future__ import annotations

from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError
from .coefficients import reduced_coefficients
from .dynamics import Current, eq11, full_rates_from_coefficients
from .vehicle import Vehicle, _check

__all__ = ["Trajectory", "simulate", "STATUS_NAMES"]

#: Per-trajectory status codes.
STATUS_NAMES = {0: "success", 1: "max_steps_reached", 2: "non_finite", 3: "solver_failed"}


class Trajectory(eqx.Module):
    """The result of [`simulate`][]: times `ts` (n_t,), states `ys` (..., n_t, n_state)
    and an integer `status` (...) per trajectory (see `STATUS_NAMES`)."""

    ts: Any
    ys: Any
    status: Any

    @property
    def ok(self):
        return self.status == 0


def _field(t, y, args):
    coeffs, thrust, current = args
    if y.shape[-1] == 3:
        return eq11(y, coeffs, thrust)
    return full_rates_from_coefficients(y, coeffs, thrust, current)


@eqx.filter_jit
def _integrate(y0, coeffs, thrust, current, ts, rtol, atol, max_steps, solver):
    term = diffrax.ODETerm(_field)
    controller = diffrax.PIDController(rtol=rtol, atol=atol)

    def one(y):
        sol = diffrax.diffeqsolve(
            term,
            solver,
            t0=ts[0],
            t1=ts[-1],
            dt0=None,
            y0=y,
            args=(coeffs, thrust, current),
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=controller,
            max_steps=max_steps,
            throw=False,
        )
        finite = jnp.all(jnp.isfinite(sol.ys))
        status = jnp.where(
            sol.result == diffrax.RESULTS.successful,
            jnp.where(finite, 0, 2),
            jnp.where(sol.result == diffrax.RESULTS.max_steps_reached, 1, jnp.where(finite, 3, 2)),
        )
        return sol.ys, status

    flat = y0.reshape(-1, y0.shape[-1])
    ys, status = jax.vmap(one)(flat)
    return ys.reshape(y0.shape[:-1] + ys.shape[1:]), status.reshape(y0.shape[:-1])


def simulate(
    vehicle: Vehicle,
    thrust,
    y0,
    ts,
    *,
    current: Current | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 100_000,
    solver=None,
) -> Trajectory:
    """Integrate the relative dynamics (3 states) or the full system (6 states).

    **Arguments:**

    - `vehicle`, `thrust` (N, > 0): the model.
    - `y0`: initial state(s), shape (..., 3) = (u_r, v_r, r) or (..., 6) =
      (u_r, v_r, r, x, y, psi); leading axes form a batch.
    - `ts`: strictly monotonic save times (s), at least two; the integration runs from
      `ts[0]` to `ts[-1]` (backwards in time when they decrease).
    - `current`: a steady uniform [`Current`][] (only the 6-state kinematics feel it).
    - `rtol`, `atol`, `max_steps`, `solver`: adaptive step control (default
      `diffrax.Tsit5()` at rtol 1e-8, atol 1e-10).

    **Returns:** a [`Trajectory`][].
    """
    _check("thrust", thrust, "must be > 0", lambda v: v > 0)
    y0 = np.asarray(y0, dtype=float)
    if y0.ndim < 1 or y0.shape[-1] not in (3, 6):
        raise ParameterError("y0", "last axis must have 3 or 6 components", y0.shape)
    if not np.all(np.isfinite(y0)):
        raise ParameterError("y0", "must be finite")
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size < 2 or not np.all(np.isfinite(ts)):
        raise ParameterError("ts", "must be finite, with at least two times")
    if not (np.all(np.diff(ts) > 0) or np.all(np.diff(ts) < 0)):
        raise ParameterError("ts", "must be strictly increasing (or strictly decreasing, to integrate backwards)")
    if not (rtol > 0 and atol > 0):
        raise ParameterError("rtol, atol", "must be > 0", (rtol, atol))
    dtype = jnp.result_type(float)
    ys, status = _integrate(
        jnp.asarray(y0, dtype=dtype),
        reduced_coefficients(vehicle),
        jnp.asarray(thrust, dtype=dtype),
        current,
        jnp.asarray(ts, dtype=dtype),
        rtol,
        atol,
        int(max_steps),
        diffrax.Tsit5() if solver is None else solver,
    )
    return Trajectory(ts=jnp.asarray(ts, dtype=dtype), ys=ys, status=status)
