"""The design of largest margin within the bounds: what an infeasible design problem
returns (no design in the bounds has the required margin; with a turning constraint that
no design in the bounds meets, the design of smallest diameter instead, below).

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
limit), and two more polishing systems hold the diameter at its limit: the smooth margin
stationary along `s = 0` (s the diameter's slack) and the ridge where it meets `s = 0`,
both solved jointly with the steady-turn equations (as the KKT Newton solver's); a
polished point must turn within the diameter to 1e-9 of it. Where no grid point turns within the
diameter, the design of smallest diameter (the largest slack) is returned, from the grid
and Nelder-Mead alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optimistix as optx

from .._model import _reduced_coefficients
from .._stability import per_length_trace_det, vehicle_margin
from .._turning import diameter_of_ratios, turn_ratios, turn_rows
from .._vehicle import scaled_rudder

__all__ = ["max_margin_factors"]

_N_GRID = 41  # points per free factor; the refinement starts within one spacing of the maximum
_PENALTY = 1e3  # margin per body length of excess diameter (see the module docstring)


def _margin(vehicle, x, robust):
    m = vehicle_margin(scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1]))
    return jnp.min(m) if robust else m


def _slack(vehicle, x, robust, turn):
    """The smallest `max_diameter - diameter` (body lengths) over the batch; -inf where a
    steady turn was not solved."""
    return jnp.min(turn.slack(scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1]), robust))


def _judge(vehicle, robust, turn, within):
    """`judge(x) -> (score, slack)`: the score maximised, the margin, or with a turning
    constraint the margin less the penalty on the excess diameter where some design turns
    `within` it, else the slack; and the diameter's slack (0 without a turning constraint)."""
    if turn is None or not turn.constrained:
        return lambda x: (_margin(vehicle, x, robust), jnp.zeros((), x.dtype))

    def judge(x):
        s = _slack(vehicle, x, robust, turn)
        return jnp.where(within, _margin(vehicle, x, robust) - _PENALTY * jnp.maximum(0.0, -s), s), s

    return judge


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
    judge = _judge(vehicle, robust, turn, within)
    score = lambda x: judge(x)[0]  # noqa: E731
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
    scores = jax.vmap(score)  # one evaluation site per comparison (each holds a nested solve when turning)
    # Nelder-Mead never returns worse than its start; keep the grid point if rounding says otherwise.
    pair = scores(jnp.stack([x, x_grid]))
    x = jnp.where(pair[0] >= pair[1], x, x_grid)
    # A factor within the simplex's tolerance of a bound goes onto it if that is no worse.
    for bound in (lo, hi):
        near = jnp.asarray(free) & (jnp.abs(x - bound) <= 1e-6 * (hi - lo))
        snapped = jnp.where(near, bound, x)
        pair = scores(jnp.stack([snapped, x]))
        x = jnp.where(pair[0] >= pair[1], snapped, x)
    return _polish(vehicle, x, lo, hi, jnp.asarray(free), robust, turn if turning else None, within, judge), \
        sol.stats["num_steps"], x_grid


def _trace_det(vehicle, x):
    v = scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
    return per_length_trace_det(_reduced_coefficients(v), v.hull.length)


def _polish(batch, x0, lo, hi, free, robust, turn, within, judge):
    """Newton on the optimality conditions of the piece of the margin at `x0` (module
    docstring); for a robust design, of the vehicle whose margin is the smallest there,
    and of the crossing of the two smallest margins; with a `turn`, also with the
    diameter held at its limit. A candidate is kept where it is in the box, no worse by
    `judge`'s score and (with a turn, where some design turns `within` the diameter) turns
    within the diameter to 1e-9 of it."""
    if robust:
        order = jnp.argsort(vehicle_margin(scaled_rudder(batch, area_scale=x0[0], arm_scale=x0[1])))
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
    xs = [jnp.where(off_bounds, x, x0) for x, _ in candidates]  # the held factors exactly
    if turn is not None:
        limit = _at_the_diameter_limit(batch, vehicle, x0, lo, hi, off_bounds, robust, turn, disc, delta, newton)
        candidates += limit
        xs += [jnp.where(free, x, x0) for x, _ in limit]  # these hold their factors themselves
    xs = jnp.stack([x0] + xs)
    oks = jnp.stack([jnp.asarray(True)] + [result == optx.RESULTS.successful for _, result in candidates])

    values, slacks = jax.vmap(judge)(xs)  # one evaluation site for every candidate
    best, best_score = xs[0], values[0]
    for i in range(1, xs.shape[0]):
        x = xs[i]
        good = oks[i] & jnp.all(jnp.isfinite(x)) & jnp.all((x >= lo) & (x <= hi)) & (values[i] >= best_score)
        if turn is not None:
            good = good & (~within | (slacks[i] >= -1e-9 * turn.max_diameter))
        best, best_score = jnp.where(good, x, best), jnp.where(good, values[i], best_score)
    return best


def _at_the_diameter_limit(batch, vehicle, x0, lo, hi, off_bounds, robust, turn, disc, delta, newton):
    """The polishing systems with the diameter at its limit, in the full space of the
    factors x and the steady turn's ratios y = (beta, rho) (as the KKT Newton solver's,
    `remus_jax._design._rudder`), for the vehicle of least slack at `x0`: the smooth margin
    of `vehicle` stationary along {F(x, y) = 0, s(y) = 0} (unknowns x, y, mu, lambda); the
    ridge where it meets the limit (unknowns x, y); and one factor held (at either bound,
    or where it is) with the other where the limit is (unknowns x, y: a maximum along the
    limit that lies on a bound). s = max_diameter - diameter(y)."""
    if robust:
        worst = jnp.argmax(turn.diameters(scaled_rudder(batch, area_scale=x0[0], arm_scale=x0[1]), True)[0])
        turner = jax.tree.map(lambda a: a[worst], batch)
        rudder = jnp.broadcast_to(turn.rudder, jnp.shape(batch.hull.m))[worst]
    else:
        turner, rudder = batch, turn.rudder

    def rows(x, y):
        return turn_rows(scaled_rudder(turner, area_scale=x[0], arm_scale=x[1]), y, rudder, turn.stall)

    def s(y):
        return turn.max_diameter - diameter_of_ratios(y)

    y0 = turn_ratios(scaled_rudder(turner, area_scale=x0[0], arm_scale=x0[1]), rudder, turn.stall)
    dtype = x0.dtype

    def lagrangian(x, y, mu, lam):
        return _margin(vehicle, x, False) + mu * s(y) + lam @ rows(x, y)

    def along(z, _):
        x, y, mu, lam = z[:2], z[2:4], z[4], z[5:]
        gx, gy = jax.grad(lagrangian, argnums=(0, 1))(x, y, mu, lam)
        return jnp.concatenate([jnp.where(off_bounds, gx, x - x0), gy, rows(x, y), s(y)[None]])

    def ridge_at_limit(z, _):
        x, y = z[:2], z[2:]
        return jnp.concatenate([(disc(x) + delta)[None], rows(x, y), s(y)[None]])

    d = optx.root_find(along, newton, jnp.concatenate([x0, y0, jnp.zeros(3, dtype=dtype)]), max_steps=30,
                       throw=False)
    e = optx.root_find(ridge_at_limit, newton, jnp.concatenate([x0, y0]), max_steps=30, throw=False)
    # The ridge with the limit is a point only with both factors off their bounds.
    e_result = optx.RESULTS.where(jnp.all(off_bounds), e.result, optx.RESULTS.nonlinear_divergence)
    out = [(d.value[:2], d.result), (e.value[:2], e_result)]
    # Factor i held at `held`: one Newton solve vmapped over the six choices (one compiled loop).
    index = jnp.asarray([0, 0, 0, 1, 1, 1])
    held = jnp.stack([lo[0], hi[0], x0[0], lo[1], hi[1], x0[1]])

    def on_limit(z, args):
        i, h = args
        x, y = z[:2], z[2:]
        return jnp.concatenate([(jnp.take(x, i) - h)[None], rows(x, y), s(y)[None]])

    def hold(i, h):
        sol = optx.root_find(on_limit, newton, jnp.concatenate([x0.at[i].set(h), y0]), args=(i, h), max_steps=30,
                             throw=False)
        return sol.value[:2], sol.result == optx.RESULTS.successful

    xs, oks = jax.vmap(hold)(index, held)
    success = optx.RESULTS.successful
    out += [(xs[j], optx.RESULTS.where(oks[j], success, optx.RESULTS.nonlinear_divergence)) for j in range(6)]
    return out
