"""The integration's status codes (`remus_jax.Status`, codes 0-4), from diffrax's results
or from final states alone, the same for every integration method."""

from __future__ import annotations

import diffrax
import jax.numpy as jnp

from .._status import Status

__all__ = ["SUCCESS", "MAX_STEPS", "NON_FINITE", "SOLVER_FAILED", "LEFT_BOUNDS", "INTEGRATION_CODES", "from_diffrax",
           "final_status"]

#: The integration's codes: the trajectory reached t1; it ran out of steps; its state
#: stopped being finite; the solver failed otherwise (its step size underflowed, or diffrax
#: reported another failure); it left the velocity bound and was stopped there (with
#: "lanes" and "one_system").
SUCCESS, MAX_STEPS, NON_FINITE, SOLVER_FAILED, LEFT_BOUNDS = (
    Status.success, Status.max_steps_reached, Status.non_finite, Status.solver_failed, Status.left_bounds)
#: Every code an integration can end with (a Monte Carlo store's `status` holds these).
INTEGRATION_CODES = (SUCCESS, MAX_STEPS, NON_FINITE, SOLVER_FAILED, LEFT_BOUNDS)


def from_diffrax(result, finite, start_finite=True):
    """A status code from a diffrax `RESULTS` value, whether the saved states are finite
    and whether the vector field was finite at the start (diffrax fills the saves it did
    not reach with inf, so a run out of steps is reported as such, not as non-finite)."""
    ok = result == diffrax.RESULTS.successful
    steps = result == diffrax.RESULTS.max_steps_reached
    status = jnp.where(steps, MAX_STEPS, jnp.where(~finite, NON_FINITE, jnp.where(ok, SUCCESS, SOLVER_FAILED)))
    return jnp.where(start_finite, status, NON_FINITE).astype(jnp.int32)


def final_status(final, bound):
    """Status codes from final states alone: `non_finite` or `left_bounds` (beyond the
    velocity bound), else `success`."""
    finite = jnp.all(jnp.isfinite(final), axis=-1)
    outside = jnp.any(jnp.abs(final[..., :3]) > bound, axis=-1)
    return jnp.where(finite, jnp.where(outside, LEFT_BOUNDS, SUCCESS), NON_FINITE).astype(jnp.int32)
