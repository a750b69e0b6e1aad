"""The design of largest margin within the bounds: what an infeasible design problem
returns (no design in the bounds has the required margin).

The margin `-max Re(lambda) L / U0` is a continuous, piecewise smooth function of the
rudder scales: it has a kink where the two sway-yaw eigenvalues meet (the ridge where
the real pair turns complex), and its maximum over a box often lies on that ridge or on
a bound. So it is maximised without derivatives: on a grid over the box (the free
factors only), then by Nelder-Mead (`optimistix.NelderMead`) from the best grid point,
the factors clipped to the box (a point outside is penalised by its distance to the box,
so the simplex settles on a bound exactly when the maximum lies there). Nelder-Mead
stops at a relative 1e-8 in the factors (tighter, a smooth maximum is flat below rounding
and it never stops), which at a kink leaves the margin about 1e-8 short; so the result is
polished by Newton (`optimistix.Newton`) on the optimality conditions of the piece it
sits on (of the vehicle of smallest margin, for a robust design), the factors at a bound
held there:

- on the ridge (t^2 = 4 d, a double eigenvalue, margin -t/2): `grad t + mu grad
  (t^2 - 4 d) = 0` in the factors off the bounds, and `t^2 - 4 d = -delta`, just on the
  complex side (delta = 1e-12 t^2): at the ridge itself a rounding error eps in the
  coefficients moves the eigenvalues by sqrt(eps), 1e-8, while there they have real
  part -t/2 to rounding and the margin gives up 1e-11;
- elsewhere (the margin smooth): `grad margin = 0` in the factors off the bounds;
- for a robust design, also where the two smallest margins of the batch cross (m_i =
  m_j): `grad m_i + mu grad (m_i - m_j) = 0` off the bounds, and `m_i = m_j`.

A polished point replaces the Nelder-Mead one only if it lies in the box and its margin,
recomputed from the eigenvalues, is at least as large.

With a turning constraint (`remus_jax._design._turn.TurnConstraint`) the answer is the
design of largest margin among those that turn within the diameter, where the grid holds
any; the maximised score is then the margin less 1e3 times the excess diameter (body
lengths; an exact penalty: far above the margin's rate of change along the diameter's
limit), and two more polishing systems hold the diameter at its limit: `grad margin +
mu grad s = 0, s = 0` (s the diameter's slack) and the ridge with `s = 0`; a polished
point must turn within the diameter to 1e-9 of it. Where no grid point turns within the
diameter, the design of smallest diameter (the largest slack) is returned, from the grid
and Nelder-Mead alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optimistix as optx

from .._model import reduced_coefficients
from .._stability import per_length_trace_det, stability_margin
from .._vehicle import scale_rudder

__all__ = ["max_margin_factors"]

_N_GRID = 41  # points per free factor; the refinement starts within one spacing of the maximum
_PENALTY = 1e3  # margin per body length of excess diameter (see the module docstring)


def _margin(vehicle, x, robust):
    m = stability_margin(scale_rudder(vehicle, area_scale=x[0], arm_scale=x[1]))
    return jnp.min(m) if robust else m


def _slack(vehicle, x, robust, turn):
    """The smallest `max_diameter - diameter` (body lengths) over the batch; -inf where a
    steady turn was not solved."""
    return jnp.min(turn.slack(scale_rudder(vehicle, area_scale=x[0], arm_scale=x[1]), robust))


def _scorer(vehicle, robust, turn, within):
    """The function maximised: the margin; with a turning constraint the margin less the
    penalty on the excess diameter where some design turns `within` it, else the slack."""
    if turn is None or not turn.constrained:
        return lambda x: _margin(vehicle, x, robust)

    def score(x):
        s = _slack(vehicle, x, robust, turn)
        return jnp.where(within, _margin(vehicle, x, robust) - _PENALTY * jnp.maximum(0.0, -s), s)

    return score


def max_margin_factors(vehicle, lo, hi, free: tuple[bool, bool], robust: bool, turn=None, max_steps: int = 2000):
    """The factors (area, arm) of largest margin with `lo <= x <= hi` on the `free` factors
    (static), the others at 1, and with a `turn` that constrains the diameter, among those
    that turn within it (module docstring). Traceable (vmap over problems).

    **Returns:** `(x, steps, x_grid)`: the factors, the Nelder-Mead steps, and the best
    grid point (its start).
    """
    idx = [i for i in range(2) if free[i]]
    axes = [jnp.linspace(lo[i], hi[i], _N_GRID) if free[i] else jnp.ones(1, dtype=lo.dtype) for i in range(2)]
    turning = turn is not None and turn.constrained

    def cell(a, k):
        x = jnp.stack([a, k])
        m = _margin(vehicle, x, robust)
        return jnp.stack([m, _slack(vehicle, x, robust, turn)]) if turning else m[None]

    grid = jax.lax.map(lambda a: jax.vmap(lambda k: cell(a, k))(axes[1]), axes[0])
    # (n_area, n_arm, 1 or 2); row by row, so a robust batch holds one row of the grid at a time
    if turning:
        within = jnp.any(grid[..., 1] >= 0)
        rows = jnp.where(within, jnp.where(grid[..., 1] >= 0, grid[..., 0], -jnp.inf), grid[..., 1])
    else:
        within, rows = jnp.asarray(True), grid[..., 0]
    score = _scorer(vehicle, robust, turn, within)
    best = jnp.unravel_index(jnp.argmax(rows), rows.shape)
    x_grid = jnp.stack([axes[0][best[0]], axes[1][best[1]]])

    def full(y):
        return x_grid.at[jnp.asarray(idx)].set(y)

    def loss(y, _):
        x = full(y)
        inside = jnp.clip(x, lo, hi)
        return -score(inside) + jnp.sum(jnp.abs(x - inside))

    # The initial simplex: steps of about one grid spacing (10 % of a factor near 1).
    solver = optx.NelderMead(rtol=1e-8, atol=1e-8, rdelta=0.1, adelta=1e-2)
    sol = optx.minimise(loss, solver, x_grid[jnp.asarray(idx)], max_steps=max_steps, throw=False)
    x = jnp.clip(full(sol.value), lo, hi)
    # Nelder-Mead never returns worse than its start; keep the grid point if rounding says otherwise.
    x = jnp.where(score(x) >= score(x_grid), x, x_grid)
    # A factor within the simplex's tolerance of a bound goes onto it if that is no worse.
    for bound in (lo, hi):
        near = jnp.asarray(free) & (jnp.abs(x - bound) <= 1e-6 * (hi - lo))
        snapped = jnp.where(near, bound, x)
        x = jnp.where(score(snapped) >= score(x), snapped, x)
    return _polish(vehicle, x, lo, hi, jnp.asarray(free), robust, turn if turning else None, within, score), \
        sol.stats["num_steps"], x_grid


def _trace_det(vehicle, x):
    v = scale_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
    return per_length_trace_det(reduced_coefficients(v), v.hull.length)


def _polish(batch, x0, lo, hi, free, robust, turn, within, score):
    """Newton on the optimality conditions of the piece of the margin at `x0` (module
    docstring); for a robust design, of the vehicle whose margin is the smallest there,
    and of the crossing of the two smallest margins; with a `turn`, also with the
    diameter held at its limit. A candidate is kept where it is in the box, no worse by
    `score` and (with a turn, where some design turns `within` the diameter) turns within
    the diameter to 1e-9 of it."""
    if robust:
        order = jnp.argsort(stability_margin(scale_rudder(batch, area_scale=x0[0], arm_scale=x0[1])))
        vehicle = jax.tree.map(lambda a: a[order[0]], batch)
        other = jax.tree.map(lambda a: a[order[jnp.minimum(1, order.size - 1)]], batch)
    else:
        vehicle = batch
    span = hi - lo
    off_bounds = free & (x0 - lo > 1e-6 * span) & (hi - x0 > 1e-6 * span)
    newton = optx.Newton(rtol=1e-12, atol=1e-12)

    def disc(x):
        t, d = _trace_det(vehicle, x)
        return t**2 - 4 * d

    def trace(x):
        return _trace_det(vehicle, x)[0]

    delta = 1e-12 * trace(x0) ** 2

    def ridge(y, _):
        x, mu = y[:2], y[2]
        stationary = jax.grad(trace)(x) + mu * jax.grad(disc)(x)
        return jnp.concatenate([jnp.where(off_bounds, stationary, x - x0), (disc(x) + delta)[None]])

    def smooth(x, _):
        return jnp.where(off_bounds, jax.grad(lambda z: _margin(vehicle, z, False))(x), x - x0)

    g_t, g_disc = jax.grad(trace)(x0), jax.grad(disc)(x0)
    mask = off_bounds.astype(x0.dtype)
    mu0 = -jnp.dot(g_t * mask, g_disc * mask) / jnp.maximum(jnp.dot(g_disc * mask, g_disc * mask), 1e-300)
    a = optx.root_find(ridge, newton, jnp.concatenate([x0, mu0[None]]), max_steps=30, throw=False)
    b = optx.root_find(smooth, newton, x0, max_steps=30, throw=False)
    candidates = [(a.value[:2], a.result), (b.value, b.result)]
    if robust:
        def gap(x):  # the smallest margin minus the next: zero where the two cross
            return _margin(vehicle, x, False) - _margin(other, x, False)

        def crossing(y, _):
            x, mu = y[:2], y[2]
            stationary = jax.grad(lambda z: _margin(vehicle, z, False))(x) + mu * jax.grad(gap)(x)
            return jnp.concatenate([jnp.where(off_bounds, stationary, x - x0), gap(x)[None]])

        c = optx.root_find(crossing, newton, jnp.concatenate([x0, jnp.zeros(1, dtype=x0.dtype)]), max_steps=30,
                           throw=False)
        candidates.append((c.value[:2], c.result))
    if turn is not None:
        def s(x):  # the diameter's slack over the whole batch (body lengths)
            return _slack(batch, x, robust, turn)

        def along(y, _):  # the smooth margin with the diameter at its limit
            x, mu = y[:2], y[2]
            stationary = jax.grad(lambda z: _margin(vehicle, z, False))(x) + mu * jax.grad(s)(x)
            return jnp.concatenate([jnp.where(off_bounds, stationary, x - x0), s(x)[None]])

        def ridge_at_limit(x, _):  # the ridge where it crosses the diameter's limit
            return jnp.stack([disc(x) + delta, s(x)])

        d = optx.root_find(along, newton, jnp.concatenate([x0, jnp.zeros(1, dtype=x0.dtype)]), max_steps=30,
                           throw=False)
        e = optx.root_find(ridge_at_limit, newton, x0, max_steps=30, throw=False)
        candidates.append((d.value[:2], d.result))
        candidates.append((e.value, optx.RESULTS.where(jnp.all(off_bounds), e.result, optx.RESULTS.nonlinear_divergence)))
    best, best_score = x0, score(x0)
    for x, result in candidates:
        ok = result == optx.RESULTS.successful
        x = jnp.where(off_bounds, x, x0)  # the held factors exactly (Newton leaves them to rounding)
        m = score(x)
        good = ok & jnp.all(jnp.isfinite(x)) & jnp.all((x >= lo) & (x <= hi)) & (m >= best_score)
        if turn is not None:
            good = good & (~within | (s(x) >= -1e-9 * turn.max_diameter))
        best, best_score = jnp.where(good, x, best), jnp.where(good, m, best_score)
    return best
