"""One status enumeration for every per-item outcome in remus_jax.

Integration, manoeuvres, steady turns, the continuation and the design each report, per
item of a batch, an integer code from `Status` (stored as int32 in arrays, so it travels
through `jit`, `vmap` and the Monte Carlo store). A code is read back with `Status(code)`;
its `.name` is the one spelling used in JSON and reports, `Status.message(code)` says what
it means. In diffrax's style (`diffrax.RESULTS`): one table, every module's outcomes in it,
each with its message; the codes 0-4 are the integration's, unchanged since version 0.1,
because stored Monte Carlo runs hold them. docs/usage.md, "Status codes" lists them (a
test checks that table against this module).
"""

from __future__ import annotations

import enum

import numpy as np

__all__ = ["Status", "status_names", "status_counts"]


class Status(enum.IntEnum):
    """What became of one item (a trajectory, a manoeuvre, a steady turn, a branch, a
    design). `success` (0) is the only code whose numbers mean what they say; the others
    name why not. The continuation's endings (`p_bound`, `max_points`, `closed`) are
    normal ends of a march; `x_bound` a stop at the state box; its failures are
    `step_too_small`, `start_failed` and `max_steps_reached`.

    **Arguments:** `Status(code)` the member of an integer code (a Python int or an array's
    element); `Status.message(code)` what it means; `.name` its one spelling (in JSON).
    """

    # integration (every method; codes fixed: stored runs hold them)
    success = 0
    max_steps_reached = 1
    non_finite = 2
    solver_failed = 3
    left_bounds = 4
    # manoeuvres
    not_reached = 5
    not_settled = 6
    # steady turns and Newton solves
    not_converged = 7
    not_with_rudder = 8
    unstable = 9
    # continuation
    p_bound = 10
    max_points = 11
    x_bound = 12
    step_too_small = 13
    start_failed = 14
    closed = 15
    # the 6-DOF model (docs/sixdof.md, "The Euler singularity")
    euler_singular = 16
    # the 6-DOF trim (docs/sixdof.md, "Trim")
    planes_saturated = 17
    # the designs (docs/sixdof.md, "Stern-plane design")
    infeasible = 18
    # gridded currents (docs/currents.md, "Times, edges and land")
    left_grid = 19
    land = 20

    @classmethod
    def message(cls, code) -> str:
        """What code `code` means, in a sentence."""
        return _MESSAGES[cls(int(code))]


_MESSAGES = {
    Status.success: "finished as asked",
    Status.max_steps_reached: "the integrator (or the march) ran out of steps",
    Status.non_finite: "the state stopped being finite",
    Status.solver_failed: "the solver failed (step size underflow or another diffrax failure)",
    Status.left_bounds: "the trajectory left the velocity bound and was stopped there",
    Status.not_reached: "a condition of the manoeuvre was not met within its maximum time",
    Status.not_settled: "no stable steady state was reached within the hold time",
    Status.not_converged: "Newton's method did not converge (or found no steady forward speed)",
    Status.not_with_rudder: "no steady turn at this rudder angle (it turns the other way or not at all)",
    Status.unstable: "the steady state found is not stable",
    Status.p_bound: "the branch reached a bound of the parameter (its last point lies on it)",
    Status.max_points: "the buffer of points is full",
    Status.x_bound: "the next point left the state box (it is not stored)",
    Status.step_too_small: "the corrector failed (or the tangent turned too far) at the smallest step",
    Status.start_failed: "no equilibrium (or no tangent) at the start",
    Status.closed: "the branch came back to its first point (a closed branch)",
    Status.euler_singular: "the pitch came within 0.1 deg of +-90 deg, where the Euler angles are singular "
                           "(stopped there)",
    Status.planes_saturated: "the trim needs a stern-plane angle beyond the planes' maximum deflection",
    Status.infeasible: "no design within the bounds meets the constraints (the largest margin reachable is below "
                       "the one asked)",
    Status.left_grid: "the track left the area (or the time span) of the gridded current",
    Status.land: "the track met a cell of the gridded current that has no value (land)",
}
assert set(_MESSAGES) == set(Status)


def status_names(codes) -> list[str]:
    """The names of an array (or sequence) of codes, in order."""
    return [Status(int(c)).name for c in np.asarray(codes).reshape(-1)]


def status_counts(codes) -> dict[str, int]:
    """How many items ended with each code, by name, in code order (absent codes omitted)."""
    values, counts = np.unique(np.asarray(codes).reshape(-1), return_counts=True)
    return {Status(int(v)).name: int(c) for v, c in zip(values, counts)}
