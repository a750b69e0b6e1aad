"""The per-trajectory status codes shared by every integration method."""

from __future__ import annotations

import diffrax
import jax.numpy as jnp

__all__ = ["STATUS_NAMES", "SUCCESS", "MAX_STEPS", "NON_FINITE", "SOLVER_FAILED", "LEFT_BOUNDS"]

SUCCESS, MAX_STEPS, NON_FINITE, SOLVER_FAILED, LEFT_BOUNDS = 0, 1, 2, 3, 4

#: Per-trajectory status codes, the same for every method: 0 the trajectory reached t1;
#: 1 it ran out of steps; 2 its state stopped being finite; 3 the solver failed otherwise
#: (its step size underflowed, or diffrax reported another failure); 4 it left the
#: velocity bound and was stopped there (with "lanes" and "one_system").
STATUS_NAMES = {
    SUCCESS: "success",
    MAX_STEPS: "max_steps_reached",
    NON_FINITE: "non_finite",
    SOLVER_FAILED: "solver_failed",
    LEFT_BOUNDS: "left_bounds",
}


def from_diffrax(result, finite, start_finite=True):
    """A status code from a diffrax `RESULTS` value, whether the saved states are finite
    and whether the vector field was finite at the start (diffrax fills the saves it did
    not reach with inf, so a run out of steps is reported as such, not as non-finite)."""
    ok = result == diffrax.RESULTS.successful
    steps = result == diffrax.RESULTS.max_steps_reached
    status = jnp.where(steps, MAX_STEPS, jnp.where(~finite, NON_FINITE, jnp.where(ok, SUCCESS, SOLVER_FAILED)))
    return jnp.where(start_finite, status, NON_FINITE).astype(jnp.int32)


def final_status(final, bound):
    """Status codes from final states alone: 2 non-finite, 4 beyond the velocity bound."""
    finite = jnp.all(jnp.isfinite(final), axis=-1)
    outside = jnp.any(jnp.abs(final[..., :3]) > bound, axis=-1)
    return jnp.where(finite, jnp.where(outside, LEFT_BOUNDS, SUCCESS), NON_FINITE).astype(jnp.int32)
