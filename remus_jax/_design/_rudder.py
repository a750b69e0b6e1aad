"""Differentiable rudder design: bifurcation sweeps, critical scales, eigenvalue gradients
and the minimal rudder change that gives straight-line stability with a margin.

The design variables are the scales on the nominal rudder area Sfin and arm xfin
(`remus_jax.scale_rudder`); the hull's share of the coefficients is kept.

## The stability measure

The sway-yaw block of the Jacobian at x0 (Eq. 14) is U0 [[G, H], [I, J]]. Made
non-dimensional per body length travelled (lambda L / U0, L the hull length) its
eigenvalues are those of `L [[G, H], [I, J]]`, with trace `t = L (G + J)` and determinant
`d = L^2 (G J - H I)`; they do not depend on the thrust. The *margin* of a design is
minus their largest real part, `-max Re(lambda) L / U0`.

A plain eigenvalue has no derivative where the two eigenvalues meet (the real pair
turning complex), so the optimiser does not constrain the eigenvalues themselves. It uses
the Routh-Hurwitz conditions of the shifted matrix instead: both eigenvalues have real
part < -m exactly when

    c1 = -(t + 2 m) > 0     and     c2 = d + m t + m^2 > 0,

two polynomials in the coefficients, smooth everywhere. The equivalence is exact (not a
smoothing): (lambda + m) are the eigenvalues of the shifted matrix, whose trace is t + 2m
and determinant d + m t + m^2. For m = 0 these are the two criteria of Eq. 15.

## The optimiser

The constrained problem `min f(factors) s.t. c1 >= eps, c2 >= eps, lo <= factors <= hi`
has two variables and two smooth constraints, so its solution is one of a few KKT
points: the nominal design (if it already has the margin), a point where c1 or c2 alone
is active, or one where both are. The default solver (`method="kkt_newton"`) solves each
of these KKT systems, `grad f = mu grad c_j, c_j = 0`, by `optimistix.Newton` from the
projection of the start onto `c_j = 0`, keeps the candidates it can verify (converged,
multipliers >= 0, feasible, inside the bounds, positive curvature of the Lagrangian along
the constraint) and returns the one of least objective. Where no candidate passes (an
optimum on a bound, or no feasible design), the problem is solved again by the general
method: an augmented Lagrangian, each subproblem by `optax.lbfgs`, with the bounds
enforced by the smooth change of variables `factor = lo + (hi - lo) sigmoid(z)`. The
Newton path is much the faster in a batch (docs/performance.md); both agree to 1e-12
(tested). Everything is pure JAX, so one design is a jitted call and a
batch of design problems is a vmapped call. `eps` (1e-10) keeps the returned design strictly inside the feasible set;
the margin of the returned design is always recomputed from its eigenvalues
(`jnp.linalg.eigvals`) and reported, never assumed.

## Infeasible problems

When no design within the bounds has the margin, the problem that is solved instead is
the one of largest margin within the bounds (`remus_jax._design._max_margin`: a grid over
the box, Nelder-Mead, then Newton on the optimality conditions), and its design is
returned with `feasible=False` and `method` "max_margin" (it is solved wherever the
solvers return no design with the margin; should its design have the margin after all,
it is returned as it is, `feasible=True`, `converged=False`).

## Geometry

`max_boom` (m) bounds how far aft of the hull's tail (`Hull.tail`) the rudders may go:
the arm scale's upper bound becomes `min(hi, (tail - max_boom) / arm)`. Each result
reports that bound (`arm_scale_upper`) and where its rudders sit (`aft_of_tail`).
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._errors import ParameterError
from .._misc import check_count, module_repr, pad_to_multiple
from .._sharding import shard_batch, unpad
from .._stability import margin_constraints, stability_margin
from .._vehicle import Vehicle, check_single, check_vehicle, scale_rudder
from ._critical import check_bounds_pair
from ._max_margin import max_margin_factors
from ._optimiser import augmented_lagrangian

__all__ = ["OBJECTIVES", "DESIGN_METHODS", "DesignResult", "optimise_rudder", "optimise_rudder_batch", "robust_rudder"]

#: Measures of rudder change: the objective f of the design problem.
OBJECTIVES = ("relative", "log", "area", "arm", "weighted")

#: Solvers of `optimise_rudder`, by the code in `DesignResult.method`: "kkt_newton" (the
#: default; it falls back to the augmented Lagrangian wherever it cannot verify its
#: design) or "augmented_lagrangian".
DESIGN_METHODS = ("kkt_newton", "augmented_lagrangian")

# What `DesignResult.method` can say: a solver, or "max_margin" (an infeasible problem's
# design of largest margin within the bounds; never a `method=` argument).
_RESULT_METHODS = DESIGN_METHODS + ("max_margin",)

_EPS = 1e-10


class DesignResult(eqx.Module):
    """A rudder design from `optimise_rudder` (arrays; a leading axis for a batch).

    `area_scale`, `arm_scale` (scales on the nominal Sfin, xfin); `area` (m^2), `arm`
    (m); `objective` the value of the measure of change; `margin_achieved` the margin
    of the returned design, recomputed from its eigenvalues; `feasible`
    (`margin_achieved >= margin`); `converged` (the solver met its tolerances, the
    design was verified, and it is feasible); `method` 0 where the KKT Newton solve gave
    the design, 1 where the augmented Lagrangian did (`DESIGN_METHODS[method]`), 2
    ("max_margin") where no design in the bounds has the margin and the design is the one
    of largest margin there (then `feasible` is False and `converged` False);
    `iterations` (Newton steps, outer iterations of the augmented Lagrangian, or
    Nelder-Mead steps) and `inner_iterations` (L-BFGS, total; 0 otherwise); `path` the
    factors along the way (row 0 the start; for Newton row 1 its starting point and then
    the design; for the augmented Lagrangian one row per outer iteration; for
    "max_margin" row 1 the best grid point; rows past `iterations` repeat the last).

    Geometry: `tail` (m) the hull's tail (`Hull.tail`), `aft_of_tail` (m) how far aft of
    it the designed rudders sit (`tail - arm`; > 0: on an extension beyond the hull),
    `arm_scale_upper` the upper bound the arm scale had (the `arm_bounds` upper bound,
    or the geometric bound of `max_boom` where smaller), `max_boom` (m; inf when there
    was no geometric bound). For a robust design the geometry is the first vehicle's.
    """

    area_scale: Any
    arm_scale: Any
    area: Any
    arm: Any
    objective: Any
    margin: Any
    margin_achieved: Any
    feasible: Any
    converged: Any
    iterations: Any
    inner_iterations: Any
    path: Any
    tail: Any
    aft_of_tail: Any
    arm_scale_upper: Any
    max_boom: Any
    method: Any = 1

    def __repr__(self):
        return module_repr(self)

    def to_dict(self) -> dict:
        if np.ndim(self.area_scale) != 0:
            raise ParameterError("result", "to_dict takes a single design, not a batch")
        n = int(self.iterations)
        # A max-margin design's path has three rows: the start, the best grid point, the design.
        rows = 3 if int(self.method) == 2 else n + 1
        return {
            "area_scale": float(self.area_scale),
            "arm_scale": float(self.arm_scale),
            "area": float(self.area),
            "arm": float(self.arm),
            "objective": float(self.objective),
            "margin": float(self.margin),
            "margin_achieved": float(self.margin_achieved),
            "feasible": bool(self.feasible),
            "converged": bool(self.converged),
            "iterations": n,
            "inner_iterations": int(self.inner_iterations),
            "method": _RESULT_METHODS[int(self.method)],
            "path": np.asarray(self.path)[:rows].tolist(),
            "tail": float(self.tail),
            "aft_of_tail": float(self.aft_of_tail),
            "arm_scale_upper": float(self.arm_scale_upper),
            "max_boom": None if math.isinf(float(self.max_boom)) else float(self.max_boom),
        }


def _objective_fn(kind: str, weights):
    w = weights

    def f(x):
        if kind == "log":
            return w[0] * jnp.log(x[0]) ** 2 + w[1] * jnp.log(x[1]) ** 2
        return w[0] * (x[0] - 1.0) ** 2 + w[1] * (x[1] - 1.0) ** 2

    return f


def _design(vehicle, margin, lo, hi, free, weights, kind, robust, max_outer, max_inner, max_boom):
    f = _objective_fn(kind, weights)

    def cons(x):
        v = scale_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
        c = margin_constraints(v, margin) - _EPS
        return c.reshape(-1)  # (2,) or, for a robust design over a batch, (2 n,)

    x_start = jnp.ones(2)
    x, k, done, inner, path = augmented_lagrangian(
        f, cons, lo, hi, free, x_start, max_outer=max_outer, max_inner=max_inner, feas_tol=1e-12, xtol=1e-10
    )
    result, _ = _result(vehicle, x, f, margin, done, k, inner, path, 1, robust, hi, max_boom)
    return result


def _max_margin(vehicle, margin, lo, hi, free_static, weights, kind, robust, max_outer, max_boom):
    """The design of largest margin within the bounds (an infeasible problem's answer)."""
    f = _objective_fn(kind, weights)
    x, steps, x_grid = max_margin_factors(vehicle, lo, hi, free_static, robust)
    rows = jnp.arange(max_outer + 1)[:, None]
    path = jnp.where(rows == 0, jnp.ones(2, dtype=lo.dtype), jnp.where(rows == 1, x_grid, x))
    result, _ = _result(vehicle, x, f, margin, False, jnp.maximum(steps, 1), 0, path, 2, robust, hi, max_boom)
    return result


def _result(vehicle, x, f, margin, verified, iterations, inner, path, method, robust, hi, max_boom):
    """The one construction of a `DesignResult`: the design's margin recomputed from its
    eigenvalues (the smallest over a robust batch), feasibility, convergence and where
    the rudders sit. Returns (result, converged)."""
    designed = scale_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
    achieved = jnp.min(stability_margin(designed)) if robust else stability_margin(designed)
    feasible = achieved >= margin
    rudder = designed.rudder

    def first(a):  # a robust design reports the first vehicle's rudder and geometry
        return jnp.reshape(a, (-1,))[0] if robust else a

    converged = verified & feasible
    return DesignResult(
        area_scale=x[0], arm_scale=x[1], area=first(rudder.area), arm=first(rudder.arm),
        objective=f(x), margin=jnp.asarray(margin, dtype=x.dtype), margin_achieved=achieved, feasible=feasible,
        converged=converged, iterations=jnp.asarray(iterations, jnp.int32),
        inner_iterations=jnp.asarray(inner, jnp.int32), path=path,
        tail=first(designed.hull.tail), aft_of_tail=first(designed.aft_of_tail), arm_scale_upper=hi[1],
        max_boom=jnp.asarray(max_boom, dtype=x.dtype), method=jnp.asarray(method, jnp.int32),
    ), converged


_design_jit = eqx.filter_jit(_design)
_max_margin_jit = eqx.filter_jit(_max_margin)


@eqx.filter_jit
def _design_batch(vehicles, margin, lo, his, free, weights, kind, max_outer, max_inner, max_boom):
    return jax.vmap(
        lambda v, hi: _design(v, margin, lo, hi, free, weights, kind, False, max_outer, max_inner, max_boom)
    )(vehicles, his)


@eqx.filter_jit
def _max_margin_batch(vehicles, margin, lo, his, free_static, weights, kind, max_outer, max_boom):
    return jax.vmap(
        lambda v, hi: _max_margin(v, margin, lo, hi, free_static, weights, kind, False, max_outer, max_boom)
    )(vehicles, his)


def _design_kkt(vehicle, margin, lo, hi, free, weights, kind, max_outer, max_boom):
    """The KKT Newton solve (see the module docstring). Returns (result, verified)."""
    f = _objective_fn(kind, weights)
    x_start = jnp.ones(2, dtype=lo.dtype)
    mask = free.astype(lo.dtype)

    def cons(x):
        return margin_constraints(scale_rudder(vehicle, area_scale=x[0], arm_scale=x[1]), margin) - _EPS

    def one_active(j):
        cj = lambda x: cons(x)[j]  # noqa: E731
        x = x_start
        for _ in range(3):  # Gauss-Newton projection of the start onto c_j = 0 (free components)
            g = jax.grad(cj)(x) * mask
            x = x - cj(x) * g / jnp.maximum(jnp.dot(g, g), 1e-300)
        x_init = x
        g = jax.grad(cj)(x) * mask
        mu0 = jnp.dot(jax.grad(f)(x) * mask, g) / jnp.maximum(jnp.dot(g, g), 1e-300)

        def residual(y, _):
            xx, mu = y[:2], y[2]
            stationarity = jnp.where(free, jax.grad(f)(xx) - mu * jax.grad(cj)(xx), xx - x_start)
            return jnp.concatenate([stationarity, cj(xx)[None]])

        sol = optx.root_find(residual, optx.Newton(rtol=1e-13, atol=1e-13), jnp.concatenate([x_init, mu0[None]]),
                             max_steps=50, throw=False)
        xx, mu = sol.value[:2], sol.value[2]
        # Second-order check: curvature of the Lagrangian along the constraint (both free).
        tangent = jnp.array([-1.0, 1.0]) * jax.grad(cj)(xx)[::-1]
        hess = jax.hessian(f)(xx) - mu * jax.hessian(cj)(xx)
        curved = jnp.where(jnp.all(free), tangent @ hess @ tangent > 0, True)
        ok = (sol.result == optx.RESULTS.successful) & (mu >= 0) & curved
        return xx, ok, sol.stats["num_steps"], x_init

    def both_active(x_init):
        def residual(xx, _):
            return cons(xx)

        # Few steps: the corner (a double eigenvalue at -margin) usually does not exist, and
        # under vmap every problem waits for the slowest. A corner missed here is still
        # found when neither one-active candidate verifies: the augmented Lagrangian runs.
        sol = optx.root_find(residual, optx.Newton(rtol=1e-13, atol=1e-13), x_init, max_steps=10, throw=False)
        xx = sol.value
        jac = jax.jacobian(cons)(xx)  # rows: grad c1, grad c2
        mu = jnp.linalg.solve(jac.T, jax.grad(f)(xx))  # singular: NaN, so not verified
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(mu >= 0) & jnp.all(free)
        return xx, ok, sol.stats["num_steps"], x_init

    a = one_active(0)
    b = one_active(1)
    c = both_active(0.5 * (a[0] + b[0]))
    start_ok = jnp.all(cons(x_start) >= 0)
    xs = jnp.stack([x_start, a[0], b[0], c[0]])
    ok = jnp.stack([start_ok, a[1], b[1], c[1]])
    steps = jnp.stack([0, a[2], b[2], c[2]]).astype(jnp.int32)
    inits = jnp.stack([x_start, a[3], b[3], c[3]])

    def verified(x):
        inside = jnp.all(jnp.where(free, (x >= lo) & (x <= hi), x == x_start))
        return inside & jnp.all(cons(x) >= -1e-12) & jnp.all(jnp.isfinite(x))

    valid = ok & jax.vmap(verified)(xs)
    fs = jnp.where(valid, jax.vmap(f)(xs), jnp.inf)
    i = jnp.argmin(fs)
    x, n = xs[i], steps[i]
    rows = jnp.arange(max_outer + 1)[:, None]
    path = jnp.where(rows == 0, x_start, jnp.where(rows == 1, inits[i], x))
    return _result(vehicle, x, f, margin, valid[i], jnp.maximum(n, 1), 0, path, 0, False, hi, max_boom)


_design_kkt_jit = eqx.filter_jit(_design_kkt)


@eqx.filter_jit
def _design_kkt_batch(vehicles, margin, lo, his, free, weights, kind, max_outer, max_boom):
    return jax.vmap(lambda v, hi: _design_kkt(v, margin, lo, hi, free, weights, kind, max_outer, max_boom))(
        vehicles, his)


def _check_method(method):
    if method not in DESIGN_METHODS:
        raise ParameterError("method", f"must be one of {', '.join(DESIGN_METHODS)}", method)


def _prepare(margin, objective, weights, area_bounds, arm_bounds):
    m = float(margin)
    if not math.isfinite(m):
        raise ParameterError("margin", "must be finite", margin)
    if m < 0:
        raise ParameterError("margin", "must be >= 0 (0 is the stability boundary)", m)
    if objective not in OBJECTIVES:
        raise ParameterError("objective", f"must be one of {', '.join(OBJECTIVES)}", objective)
    alo, ahi = check_bounds_pair("area_bounds", area_bounds)
    klo, khi = check_bounds_pair("arm_bounds", arm_bounds)
    if objective == "weighted":
        if weights is None:
            raise ParameterError("weights", 'required with objective="weighted": (w_area, w_arm)')
        w = np.asarray(weights, dtype=float)
        if w.shape != (2,) or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
            raise ParameterError("weights", "must be two finite numbers >= 0, not both 0", weights)
    elif weights is not None:
        raise ParameterError("weights", 'only with objective="weighted"', weights)
    else:
        w = {"relative": (1.0, 1.0), "log": (1.0, 1.0), "area": (1.0, 0.0), "arm": (0.0, 1.0)}[objective]
        w = np.asarray(w)
    free = np.array([w[0] > 0, w[1] > 0])
    for i, (lo, hi, name) in enumerate(((alo, ahi, "area_bounds"), (klo, khi, "arm_bounds"))):
        if not free[i] and not lo <= 1.0 <= hi:
            raise ParameterError(name, "must contain 1 (the fixed nominal scale)", (lo, hi))
    kind = "log" if objective == "log" else "quadratic"
    dtype = jnp.result_type(float)
    arr = lambda x: jnp.asarray(x, dtype=dtype)  # noqa: E731
    return arr(m), arr([alo, klo]), arr([ahi, khi]), jnp.asarray(free), arr(w), kind


def _arm_upper(vehicles, lo, hi, free, max_boom):
    """The upper bound on the arm scale per vehicle (numpy, the batch's shape): the
    `arm_bounds` upper bound, or where `max_boom` (m) is given the factor that puts the
    rudders `max_boom` aft of the tail, `(tail - max_boom) / arm`, if smaller. Also the
    boom as a number (inf: no geometric bound)."""
    klo, khi = float(lo[1]), float(hi[1])
    arm = np.asarray(vehicles.rudder.arm, dtype=float)
    dtype = jnp.result_type(float)
    if max_boom is None:
        return np.full(arm.shape, khi), jnp.asarray(math.inf, dtype=dtype)
    try:
        boom = float(max_boom)
    except (TypeError, ValueError):
        raise ParameterError("max_boom", "must be a length in m (or None)", max_boom) from None
    if not (math.isfinite(boom) and boom >= 0):
        raise ParameterError("max_boom", "must be finite and >= 0 (m beyond the tail; None for no bound)", max_boom)
    if np.any(arm >= 0):
        raise ParameterError("max_boom", "bounds rudders aft of the centre of buoyancy only (rudder.arm < 0)",
                             arm.tolist())
    tail = np.asarray(vehicles.hull.tail, dtype=float)
    upper = np.minimum(khi, (tail - boom) / arm)
    if np.any(upper <= klo):
        raise ParameterError(
            "max_boom", f"leaves no arm scale above the lower bound {klo:g}: at x{klo:g} the rudders are already "
            f"more than {boom:g} m aft of the tail", boom)
    if not bool(free[1]) and np.any(upper < 1.0):
        raise ParameterError("max_boom", "puts the fixed nominal arm (factor 1) out of bounds", boom)
    return upper, jnp.asarray(boom, dtype=dtype)  # an array: a new boom compiles nothing new


def _with_arm_upper(hi, upper):
    """`hi` (2,) with its arm entry replaced: (2,) for one vehicle, (n, 2) for a batch."""
    upper = jnp.asarray(upper, dtype=hi.dtype)
    return jnp.stack([jnp.broadcast_to(hi[0], upper.shape), upper], axis=-1)


def optimise_rudder(
    vehicle: Vehicle,
    margin: float = 0.0,
    *,
    objective: str = "relative",
    weights=None,
    area_bounds=(0.25, 4.0),
    arm_bounds=(0.25, 4.0),
    max_boom: float | None = None,
    max_outer: int = 40,
    max_inner: int = 200,
    method: str = "kkt_newton",
) -> DesignResult:
    """The minimal rudder change that gives straight-line stability with `margin`.

    **Arguments:**

    - `vehicle`: one vehicle; its rudder is the nominal design (factors 1, 1).
    - `margin` (>= 0): required `-max Re(lambda) L / U0` of the sway-yaw eigenvalues
      (0 is the stability boundary itself).
    - `objective`: the measure of change, of the factors a (area) and k (arm):
      `"relative"` (a - 1)^2 + (k - 1)^2 (default); `"log"` log(a)^2 + log(k)^2;
      `"area"` (a - 1)^2 with k = 1; `"arm"` (k - 1)^2 with a = 1; `"weighted"`
      w_a (a - 1)^2 + w_k (k - 1)^2 with `weights=(w_a, w_k)`.
    - `area_bounds`, `arm_bounds`: (lower, upper) on the factors, 0 < lower < upper.
    - `max_boom` (m, >= 0, or None): how far aft of the hull's tail (`Hull.tail`) the
      rudders may sit (on a boom); the arm scale's upper bound becomes
      `min(upper, (tail - max_boom) / arm)`. None (default): no geometric bound.
    - `method`: `"kkt_newton"` (default: Newton on the KKT systems, with the augmented
      Lagrangian where it cannot verify a design) or `"augmented_lagrangian"`; see the
      module docstring. `max_outer`, `max_inner` bound the augmented Lagrangian.

    **Returns:** a `DesignResult`. When no design within the bounds has the margin, the
    design of largest margin within the bounds, with `feasible=False` and `method`
    "max_margin".
    """
    check_single(vehicle, "optimise_rudder")
    m, lo, hi, free, w, kind = _prepare(margin, objective, weights, area_bounds, arm_bounds)
    max_outer, max_inner = check_count("max_outer", max_outer), check_count("max_inner", max_inner)
    _check_method(method)
    upper, boom = _arm_upper(vehicle, lo, hi, free, max_boom)
    hi = _with_arm_upper(hi, upper)
    free_static = tuple(bool(b) for b in np.asarray(free))
    if method == "kkt_newton":
        result, verified = _design_kkt_jit(vehicle, m, lo, hi, free, w, kind, int(max_outer), boom)
        if bool(verified):
            return result
    result = _design_jit(vehicle, m, lo, hi, free, w, kind, False, int(max_outer), int(max_inner), boom)
    if bool(result.feasible):
        return result
    # No design found with the margin: the design of largest margin in the bounds.
    return _max_margin_jit(vehicle, m, lo, hi, free_static, w, kind, False, int(max_outer), boom)


def _take(tree, idx):
    """Items `idx` of a batch, padded to a power of two (repeating the last) so that few
    batch shapes compile."""
    full = pad_to_multiple(np.asarray(idx), 1 << int(idx.size - 1).bit_length())
    return jax.tree.map(lambda x: jnp.asarray(x)[full], tree)


def _put(result, idx, sub):
    """`result` with items `idx` replaced by the first `len(idx)` items of `sub`."""
    return jax.tree.map(lambda a, b: a.at[idx].set(b[: idx.size]), result, sub)


def optimise_rudder_batch(vehicles: Vehicle, margin: float = 0.0, *, objective="relative", weights=None,
                          area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0), max_boom: float | None = None,
                          max_outer: int = 40, max_inner: int = 200, devices=None,
                          method: str = "kkt_newton") -> DesignResult:
    """`optimise_rudder` for every vehicle of a batch at once (one vmapped, jitted call).

    Each vehicle gets its own design (and its own geometric arm bound with `max_boom`);
    the result's fields have the batch's leading axis. With `method="kkt_newton"`
    (default) the problems whose Newton design cannot be verified are solved again,
    together, by the augmented Lagrangian, and those still without the margin get their
    design of largest margin (`result.method` tells which). With `devices` (a list of JAX
    devices) the batch is split across them (`remus_jax._sharding.shard_batch`; see its
    caution for CPUs); by default it runs on the default device.

    **Arguments:** `vehicles`, a batch (every leaf with one leading axis); the rest as for
    `optimise_rudder`, and `devices`.

    **Returns:** a `DesignResult` whose fields have the batch's leading axis.
    """
    _check_batch(vehicles, "optimise_rudder_batch")
    m, lo, hi, free, w, kind = _prepare(margin, objective, weights, area_bounds, arm_bounds)
    max_outer, max_inner = check_count("max_outer", max_outer), check_count("max_inner", max_inner)
    _check_method(method)
    upper, boom = _arm_upper(vehicles, lo, hi, free, max_boom)
    his = _with_arm_upper(hi, upper)
    free_static = tuple(bool(b) for b in np.asarray(free))
    common = (m, lo)
    (sharded, sh_his), n = shard_batch((vehicles, his), devices)
    if method == "augmented_lagrangian":
        result = unpad(_design_batch(sharded, *common, sh_his, free, w, kind, int(max_outer), int(max_inner), boom), n)
    else:
        result, verified = _design_kkt_batch(sharded, *common, sh_his, free, w, kind, int(max_outer), boom)
        result = unpad(result, n)
        redo = np.flatnonzero(~np.asarray(verified)[:n])
        if redo.size:  # solved again, together, by the augmented Lagrangian
            sub_v, sub_h = _take((vehicles, his), redo)
            again = _design_batch(sub_v, *common, sub_h, free, w, kind, int(max_outer), int(max_inner), boom)
            result = _put(result, redo, again)
    bad = np.flatnonzero(~np.asarray(result.feasible))
    if bad.size:  # no design found with the margin: the design of largest margin in the bounds
        sub_v, sub_h = _take((vehicles, his), bad)
        result = _put(result, bad, _max_margin_batch(sub_v, *common, sub_h, free_static, w, kind, int(max_outer), boom))
    return result


def robust_rudder(vehicles: Vehicle, margin: float = 0.0, *, objective="relative", weights=None,
                  area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0), max_boom: float | None = None,
                  max_outer: int = 40, max_inner: int = 200) -> DesignResult:
    """One rudder change that gives every vehicle of a batch the margin (a robust design).

    The factors apply to each vehicle's own nominal rudder; the constraints of all
    vehicles are imposed together (evaluated vmapped). `margin_achieved` is the smallest
    margin over the batch; `area` and `arm` are those of the first vehicle. With
    `max_boom` the arm bound is the smallest over the batch. When no factors within the
    bounds give every vehicle the margin, the factors of largest smallest margin, with
    `feasible=False` and `method` "max_margin".

    **Arguments:** `vehicles`, a batch (every leaf with one leading axis); the rest as for
    `optimise_rudder`.

    **Returns:** one `DesignResult` (scalar fields) for the whole batch.
    """
    _check_batch(vehicles, "robust_rudder")
    m, lo, hi, free, w, kind = _prepare(margin, objective, weights, area_bounds, arm_bounds)
    max_outer, max_inner = check_count("max_outer", max_outer), check_count("max_inner", max_inner)
    upper, boom = _arm_upper(vehicles, lo, hi, free, max_boom)
    hi = _with_arm_upper(hi, np.min(upper))
    result = _design_jit(vehicles, m, lo, hi, free, w, kind, True, int(max_outer), int(max_inner), boom)
    if bool(result.feasible):
        return result
    free_static = tuple(bool(b) for b in np.asarray(free))
    return _max_margin_jit(vehicles, m, lo, hi, free_static, w, kind, True, int(max_outer), boom)


def _check_batch(vehicles, where):
    check_vehicle(vehicles, where)
    leaves = jax.tree.leaves(vehicles)
    if any(np.ndim(x) != 1 for x in leaves) or len({np.shape(x)[0] for x in leaves}) != 1:
        raise ParameterError("vehicles", "must be a batch: every leaf with the same single leading axis")
