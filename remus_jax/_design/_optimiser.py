"""A generic constrained optimiser over a few bounded variables, in pure JAX: an
augmented Lagrangian whose subproblems are solved by `optax.lbfgs`, the bounds enforced
by the smooth change of variables `x = lo + (hi - lo) sigmoid(z)`. Used by the rudder
design where its KKT Newton path cannot verify a design (`remus_jax._design._rudder`).
The design solvers are values: `KKTNewton(...)` and `AugmentedLagrangian(...)`.
"""


import functools
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
import optax.tree_utils as otu

from .._errors import ParameterError
from .._validate import check_count

__all__ = ["augmented_lagrangian", "AugmentedLagrangian", "KKTNewton", "general_solver"]


def _lbfgs_minimise(fun, z0, max_iter, tol):
    # The standard optax L-BFGS loop (zoom line search) under lax.while_loop. Under vmap the
    # line search runs as long as its slowest batch item; capping it at 6 steps (default 20)
    # halved the time of a batch of 10^4 designs with identical designs (benchmarks/design.py).
    opt = optax.lbfgs(
        memory_size=4,
        linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=6, initial_guess_strategy="one"),
    )
    value_and_grad = optax.value_and_grad_from_state(fun)

    def step(carry):
        z, state = carry
        value, grad = value_and_grad(z, state=state)
        updates, state = opt.update(grad, state, z, value=value, grad=grad, value_fn=fun)
        return optax.apply_updates(z, updates), state

    def cont(carry):
        _, state = carry
        count = otu.tree_get(state, "count")
        grad = otu.tree_get(state, "grad")
        return (count == 0) | ((count < max_iter) & (otu.tree_norm(grad) >= tol))

    z, state = jax.lax.while_loop(cont, step, (z0, opt.init(z0)))
    return z, otu.tree_get(state, "count").astype(jnp.int32)


def augmented_lagrangian(f, cons, lo, hi, free, x_start, *, max_outer, max_inner, feas_tol, xtol):
    """min f(x) s.t. cons(x) >= 0, lo <= x <= hi, x[~free] fixed at x_start."""
    span = hi - lo

    def x_of(z):
        return jnp.where(free, lo + span * jax.nn.sigmoid(z), x_start)

    p0 = jnp.clip((x_start - lo) / span, 1e-3, 1 - 1e-3)
    z0 = jnp.log(p0) - jnp.log1p(-p0)
    n_con = cons(x_of(z0)).shape[0]

    def violation(x):
        return jnp.max(jnp.maximum(0.0, -cons(x)))

    def body(carry):
        z, mu, rho, k, viol, _, inner, path, x_prev = carry

        def lagrangian(zz):
            x = x_of(zz)
            g = cons(x)
            return f(x) + jnp.sum(jnp.maximum(0.0, mu - rho * g) ** 2 - mu**2) / (2 * rho)

        z_new, n_inner = _lbfgs_minimise(lagrangian, z, max_inner, 1e-12)
        # L-BFGS never ends above its start unless a line search ran away (seen with the
        # turning constraint once the penalty is large): keep the start then.
        value_new, value = lagrangian(z_new), lagrangian(z)
        kept = jnp.isfinite(value_new) & (value_new <= value + 1e-8 * (1 + jnp.abs(value)))
        z = jnp.where(kept, z_new, z)
        x = x_of(z)
        g = cons(x)
        mu = jnp.maximum(0.0, mu - rho * g)
        new_viol = violation(x)
        rho = jnp.where(new_viol > 0.25 * viol, jnp.minimum(rho * 10.0, 1e12), rho)
        done = kept & (new_viol <= feas_tol) & (jnp.max(jnp.abs(x - x_prev)) <= xtol)
        path = path.at[k + 1].set(x)
        return z, mu, rho, k + 1, new_viol, done, inner + n_inner, path, x

    def cond(carry):
        k, done = carry[3], carry[5]
        return (k < max_outer) & ~done

    x0 = x_of(z0)
    path = jnp.broadcast_to(x0, (max_outer + 1,) + x0.shape)
    zero = jnp.asarray(0, dtype=jnp.int32)
    init = (z0, jnp.zeros(n_con), jnp.asarray(10.0), zero, violation(x0), jnp.asarray(False), zero, path, x0)
    z, mu, rho, k, viol, done, inner, path, _ = jax.lax.while_loop(cond, body, init)
    # Rows past the last iteration repeat the final design.
    rows = jnp.arange(max_outer + 1)[:, None]
    path = jnp.where(rows <= k, path, x_of(z))
    return x_of(z), k, done, inner, path




class AugmentedLagrangian(eqx.Module):
    """The general design solver, as a value: an augmented Lagrangian whose subproblems are
    solved by `optax.lbfgs`, the bounds enforced by the smooth change of variables
    `factor = lo + (hi - lo) sigmoid(z)` (`remus_jax._design._rudder`, module docstring).

    **Arguments:** `max_outer` the most outer iterations (a whole number >= 1, default 40;
    also the rows of a design's `path`), `max_inner` the most L-BFGS iterations per
    subproblem (>= 1, default 200).
    """

    max_outer: int = eqx.field(default=40, converter=functools.partial(check_count, "max_outer"))
    max_inner: int = eqx.field(default=200, converter=functools.partial(check_count, "max_inner"))
    #: The code of a design this solver gave (`DesignResult.method`, `DESIGN_METHODS`).
    code: ClassVar[int] = 1


class KKTNewton(eqx.Module):
    """The default design solver, as a value: Newton (`optimistix.Newton`) on each KKT
    system of the few candidate active sets, each candidate verified (module docstring of
    `remus_jax._design._rudder`); where none verifies, `fallback` solves the problem.

    **Arguments:** `fallback` an `AugmentedLagrangian(...)` (default `AugmentedLagrangian()`);
    its `max_outer` also sets the rows of a design's `path`.
    """

    fallback: AugmentedLagrangian = eqx.field(default_factory=AugmentedLagrangian)
    code: ClassVar[int] = 0

    def __check_init__(self):
        if not isinstance(self.fallback, AugmentedLagrangian):
            raise ParameterError("solver.fallback", "must be a remus_jax.AugmentedLagrangian(...)",
                                 type(self.fallback).__name__)


def general_solver(solver) -> AugmentedLagrangian:
    """The augmented Lagrangian of a design solver (itself, or a `KKTNewton`'s fallback);
    anything else is a ParameterError naming `solver`."""
    if isinstance(solver, AugmentedLagrangian):
        return solver
    if isinstance(solver, KKTNewton):
        return solver.fallback
    raise ParameterError("solver", "must be remus_jax.KKTNewton(...) or remus_jax.AugmentedLagrangian(...)",
                         type(solver).__name__)
