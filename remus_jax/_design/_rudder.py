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
is active, or one where both are. The default solver (`solver=KKTNewton()`) solves each
of these KKT systems, `grad f = mu grad c_j, c_j = 0`, by `optimistix.Newton` from the
projection of the start onto `c_j = 0`, keeps the candidates it can verify (converged,
multipliers >= 0, feasible, inside the bounds, positive curvature of the Lagrangian along
the constraint) and returns the one of least objective. Where no candidate passes (an
optimum on a bound, or no feasible design), the problem is solved again by the general
method (`KKTNewton.fallback`, or `solver=AugmentedLagrangian(...)` alone): an augmented
Lagrangian, each subproblem by `optax.lbfgs`, with the bounds enforced by the smooth
change of variables `factor = lo + (hi - lo) sigmoid(z)`. The Newton path is much the
faster in a batch (docs/performance.md); the two agree to 1e-10 in the factors (the
augmented Lagrangian's step tolerance `xtol`), and to 1e-8 with a turning constraint,
whose nested solve the augmented Lagrangian differentiates (tested:
tests/test_design.py, tests/test_design_turning.py). Everything is pure JAX, so one design is a jitted call and a
batch of design problems is a vmapped call. `eps` (1e-10) keeps the returned design strictly inside the feasible set;
the margin of the returned design is always recomputed from its eigenvalues
(`jnp.linalg.eigvals`) and reported, never assumed.

## The turning constraint

With `max_turning_diameter=D` the design must also turn within D body lengths in the
steady turn at `turning_rudder` (default full rudder; `remus_jax._turning`): a third
constraint `c3 = D - diameter - eps >= 0`. The KKT Newton solver adds the KKT points where
c3 is active, alone or with c1 or c2, solved in the full space of the factors and the
steady turn's ratios (v/u, r L/u): the steady-turn equations join each KKT system, so no
solve is nested in a Newton step (`_turning_candidates`). Every candidate is verified
with the nested steady-turn solve (its branch, stability and diameter, and that it is the
turn the joint solve found). The augmented Lagrangian takes c3 through the nested solve,
differentiated by the implicit function theorem (optimistix's implicit adjoint). A
problem of one vehicle runs as a batch of 8 (`_MIN_BATCH`): one problem and small batches
share their compiled programs.

## Infeasible problems

When no design within the bounds has the margin (with a turning constraint: and turns
within the diameter), the problem that is solved instead is the one of largest margin
within the bounds, among the designs that turn within the diameter where any does
(`remus_jax._design._max_margin`: a grid over the box, Nelder-Mead, then Newton on the
optimality conditions), and its design is
returned with `feasible=False` and `method` "max_margin"; where no design in the bounds
turns within the diameter, the design returned is the one of smallest diameter there, not
of largest margin (its `violated_constraints` then name the diameter). It is solved
wherever the solvers return no design with the margin; should its design have the margin
after all, it is returned as it is, `feasible=True`, `converged=False`.

## Geometry

`max_boom` (m) bounds how far aft of the hull's tail (`Hull.tail`) the rudders may go:
the arm scale's upper bound becomes `min(hi, (tail - max_boom) / arm)`. Each result
reports that bound (`arm_scale_upper`) and where its rudders sit (`aft_of_tail`), with
or without the turning constraint (for a robust design, the first vehicle's).
"""


import dataclasses
import functools
import math
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .. import _aot
from .._errors import ParameterError
from .._misc import pad_to_multiple
from .._results import Result, fields_dict, finite_or_none
from .._sharding import shard_batch
from .._stability import vehicle_margin, vehicle_margin_constraints
from .._status import Status
from .._turning import diameter_of_ratios, has_stall, turn_ratios, turn_rows
from .._vehicle import Vehicle, scaled_rudder
from .._validate import batch_length, check, check_bounds_pair, check_vehicle
from ._max_margin import max_margin_factors
from ._objective import OBJECTIVES, AbstractObjective, Relative, check_objective, program_form
from ._optimiser import AugmentedLagrangian, KKTNewton, augmented_lagrangian, general_solver
from ._turn import TurnConstraint

__all__ = ["OBJECTIVES", "DESIGN_METHODS", "DESIGN_CONSTRAINTS", "DesignResult", "optimise_rudder", "KKTNewton",
           "AugmentedLagrangian"]

#: The names of the solvers' codes in `DesignResult.method` (`KKTNewton.code` 0: "kkt_newton",
#: the default, which falls back to the augmented Lagrangian wherever it cannot verify
#: its design; `AugmentedLagrangian.code` 1: "augmented_lagrangian").
DESIGN_METHODS = ("kkt_newton", "augmented_lagrangian")

#: The constraints of a design problem, in the order of `DesignResult.active`: the
#: margin, the steady turning diameter, and the bounds on the factors ("arm_upper" is
#: `arm_scale_upper`, the geometric bound of `max_boom` where that is smaller).
DESIGN_CONSTRAINTS = ("margin", "turning_diameter", "area_lower", "area_upper", "arm_lower", "arm_upper")

# What `DesignResult.method` can say: a solver, or "max_margin" (an infeasible problem's
# design of largest margin within the bounds, or with a turning constraint that no design
# meets, of smallest diameter; never a solver).
_RESULT_METHODS = DESIGN_METHODS + ("max_margin",)

_EPS = 1e-10
# A constraint is active where the design meets it within these (the solvers keep it
# 1e-10 inside); the diameter's and the bounds' relative to their size.
_ACTIVE_MARGIN, _ACTIVE_DIAMETER, _ACTIVE_BOUND = 1e-7, 1e-7, 1e-8


class DesignResult(Result):
    """A rudder design from `optimise_rudder` (arrays; a leading axis for a batch of
    problems, whose item i is `result[i]`).

    `area_scale`, `arm_scale` (scales on the nominal Sfin, xfin); `area` (m^2), `arm`
    (m); `objective` the value of the measure of change; `margin_achieved` the margin
    of the returned design, recomputed from its eigenvalues; `feasible`
    (`margin_achieved >= margin`, and with a turning constraint the recomputed steady
    turning diameter solved and at most `max_turning_diameter`); `converged` (the solver
    met its tolerances, the design was verified, and it is feasible); `method` 0 where
    the KKT Newton solve gave the design, 1 where the augmented Lagrangian did
    (`DESIGN_METHODS[method]`), 2 ("max_margin") where no design in the bounds meets the
    constraints and the design is the one of largest margin there (among those that turn
    within the diameter, where there are any; where none does, the one of smallest
    diameter, whatever its margin), with `feasible` and `converged` False; `iterations` (Newton steps, outer iterations of the augmented Lagrangian, or
    Nelder-Mead steps) and `inner_iterations` (L-BFGS, total; 0 otherwise); `path` the
    factors along the way (row 0 the start; for Newton row 1 its starting point and then
    the design; for the augmented Lagrangian one row per outer iteration; for
    "max_margin" row 1 the best grid point; rows past `iterations` repeat the last).

    Turning: `turning_diameter` the steady turning diameter of the returned design at
    `turning_rudder` (rad; `remus_jax.steady_turning_diameter`), in body lengths,
    recomputed (for a robust design the largest over the batch), whether or not it was
    constrained; `turning_status` its `remus_jax.Status` code (the worst over a
    robust batch; the diameter means nothing unless 0); `max_turning_diameter` (body
    lengths; inf when the diameter was not constrained). `active` (..., 6) which of
    `DESIGN_CONSTRAINTS` the design meets with equality (to 1e-7; bounds to 1e-8 of the
    span).

    Geometry: `tail` (m) the hull's tail (`Hull.tail`), `aft_of_tail` (m) how far aft of
    it the designed rudders sit (`tail - arm`; > 0: on an extension beyond the hull),
    `arm_scale_upper` the upper bound the arm scale had (the `arm_bounds` upper bound,
    or the geometric bound of `max_boom` where smaller), `max_boom` (m; inf when there
    was no geometric bound). For a robust design the geometry is the first vehicle's.
    """

    _SHAPE_FIELD: ClassVar[str] = "area_scale"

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
    method: Any
    path: Any
    tail: Any
    aft_of_tail: Any
    arm_scale_upper: Any
    max_boom: Any
    turning_diameter: Any
    turning_status: Any
    turning_rudder: Any
    max_turning_diameter: Any
    active: Any

    def _item_dict(self) -> dict:
        """`to_dict` of one design (a batch's are stacked: `Result.to_dict`): the fields,
        codes as their names, the rudder angle in degrees, a diameter that was not solved
        and an absent bound as null, the path's rows that were used, the active
        constraints by name and the violated ones."""
        n = int(self.iterations)
        # A max-margin design's path has three rows: the start, the best grid point, the design.
        rows = 3 if int(self.method) == 2 else n + 1
        turned = int(self.turning_status) == 0
        dmax = float(self.max_turning_diameter)
        diameter = float(self.turning_diameter)
        violated = [] if float(self.margin_achieved) >= float(self.margin) else ["margin"]
        if math.isfinite(dmax) and not (turned and diameter <= dmax * (1 + _ACTIVE_DIAMETER)):
            violated.append("turning_diameter")
        finite = lambda name: lambda v: {name: finite_or_none(v)}  # noqa: E731
        return fields_dict(self, {
            "method": lambda v: {"method": _RESULT_METHODS[int(v)]},
            "path": lambda v: {"path": np.asarray(v)[:rows].tolist()},
            "max_boom": finite("max_boom"),
            "turning_diameter": lambda v: {"turning_diameter": diameter if turned else None},
            "turning_status": lambda v: {"turning_status": Status(int(v)).name},
            "turning_rudder": lambda v: {"turning_rudder_deg": math.degrees(float(v))},
            "max_turning_diameter": finite("max_turning_diameter"),
            "active": lambda v: {"active_constraints": [c for c, a in zip(DESIGN_CONSTRAINTS, np.asarray(v)) if a]},
        }, {"violated_constraints": violated})


def _constraints(vehicle, margin, turn: TurnConstraint, robust: bool):
    """cons(x) >= 0: the shifted Routh-Hurwitz pair (c1, c2) of each vehicle, then with a
    turning constraint `max_diameter - diameter` of each (its Newton solve differentiated
    by the implicit function theorem), each less `_EPS`."""

    def cons(x):
        v = scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
        c = (vehicle_margin_constraints(v, margin) - _EPS).reshape(-1)  # (2,) or, robust over n vehicles, (2 n,)
        if turn.constrained:
            c = jnp.concatenate([c, jnp.reshape(turn.max_diameter - turn.values(v, robust), (-1,)) - _EPS])
        return c

    return cons


def _turns(vehicle, turn: TurnConstraint, robust: bool):
    """Whether every steady turn of the design `x` was solved (always where unconstrained)."""

    def ok(x):
        if not turn.constrained:
            return jnp.asarray(True)
        v = scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
        return turn.worst(v, robust)[1] == 0

    return ok


def _design(vehicle, margin, lo, hi, free, f, robust, max_outer, max_inner, max_boom, turn):
    cons = _constraints(vehicle, margin, turn, robust)
    x_start = jnp.ones(2)
    x, k, done, inner, path = augmented_lagrangian(
        f, cons, lo, hi, free, x_start, max_outer=max_outer, max_inner=max_inner, feas_tol=1e-12, xtol=1e-10
    )
    verified = done & _turns(vehicle, turn, robust)(x)
    result, _ = _result(vehicle, x, f, margin, verified, k, inner, path, 1, robust, lo, hi, free, max_boom, turn)
    return result


def _max_margin(vehicle, margin, lo, hi, free_static, f, robust, max_outer, max_boom, turn):
    """The design of largest margin within the bounds, among those that turn within the
    diameter where there are any, else the one of smallest diameter (an infeasible
    problem's answer)."""
    x, steps, x_grid = max_margin_factors(vehicle, lo, hi, free_static, robust, turn)
    rows = jnp.arange(max_outer + 1)[:, None]
    path = jnp.where(rows == 0, jnp.ones(2, dtype=lo.dtype), jnp.where(rows == 1, x_grid, x))
    free = jnp.asarray(free_static)
    result, _ = _result(vehicle, x, f, margin, False, jnp.maximum(steps, 1), 0, path, 2, robust, lo, hi, free,
                        max_boom, turn)
    return result


def _result(vehicle, x, f, margin, verified, iterations, inner, path, method, robust, lo, hi, free, max_boom,
            turn):
    """The one construction of a `DesignResult`: the design's margin recomputed from its
    eigenvalues (the smallest over a robust batch) and its steady turning diameter (the
    largest), feasibility, convergence, the active constraints and where the rudders sit.
    Returns (result, converged)."""
    designed = scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
    achieved = jnp.min(vehicle_margin(designed)) if robust else vehicle_margin(designed)
    diameter, status = turn.worst(designed, robust)
    feasible = achieved >= margin
    if turn.constrained:
        feasible = feasible & (status == 0) & (diameter <= turn.max_diameter)
    rudder = designed.rudder

    def first(a):  # a robust design reports the first vehicle's rudder and geometry
        return jnp.reshape(a, (-1,))[0] if robust else a

    span = hi - lo
    on_bound = lambda b: free & (jnp.abs(x - b) <= _ACTIVE_BOUND * span)  # noqa: E731
    at_lo, at_hi = on_bound(lo), on_bound(hi)
    active = jnp.stack([
        jnp.abs(achieved - margin) <= _ACTIVE_MARGIN,
        turn.constrained & (status == 0) & (jnp.abs(diameter - turn.max_diameter) <= _ACTIVE_DIAMETER * turn.max_diameter),
        at_lo[0], at_hi[0], at_lo[1], at_hi[1],
    ])
    converged = verified & feasible
    dtype = x.dtype
    return DesignResult(
        area_scale=x[0], arm_scale=x[1], area=first(rudder.area), arm=first(rudder.arm),
        objective=f(x), margin=jnp.asarray(margin, dtype=dtype), margin_achieved=achieved, feasible=feasible,
        converged=converged, iterations=jnp.asarray(iterations, jnp.int32),
        inner_iterations=jnp.asarray(inner, jnp.int32), path=path,
        tail=first(designed.hull.tail), aft_of_tail=first(designed.aft_of_tail), arm_scale_upper=hi[1],
        max_boom=jnp.asarray(max_boom, dtype=dtype), turning_diameter=diameter, turning_status=status,
        turning_rudder=first(jnp.broadcast_to(turn.rudder, jnp.shape(designed.hull.m))),
        max_turning_diameter=jnp.asarray(turn.max_diameter, dtype=dtype), active=active,
        method=jnp.asarray(method, jnp.int32),
    ), converged


_design_jit = eqx.filter_jit(_design)
_max_margin_jit = eqx.filter_jit(_max_margin)


@eqx.filter_jit
def _design_batch(vehicles, margins, lo, his, free, f, max_outer, max_inner, max_boom, turns):
    return jax.vmap(
        lambda v, m, hi, t: _design(v, m, lo, hi, free, f, False, max_outer, max_inner, max_boom, t)
    )(vehicles, margins, his, turns)


@eqx.filter_jit
def _max_margin_batch(vehicles, margins, lo, his, free_static, f, max_outer, max_boom, turns):
    return jax.vmap(
        lambda v, m, hi, t: _max_margin(v, m, lo, hi, free_static, f, False, max_outer, max_boom, t)
    )(vehicles, margins, his, turns)


# Newton steps for a corner where two constraints are active. The margin's own corner (a
# double eigenvalue at -margin) usually does not exist, and under vmap every problem
# waits for the slowest: few steps; a corner missed is still found by the augmented
# Lagrangian, which runs where no candidate verifies. A corner with the turning diameter
# is the usual answer of a turning-constrained problem: more steps.
_CORNER_STEPS = {False: 10, True: 15}


def _design_kkt(vehicle, margin, lo, hi, free, f, max_outer, max_boom, turn):
    """The KKT Newton solve (see the module docstring); `f` the objective (`program_form`).
    Returns (result, verified)."""
    x_start = jnp.ones(2, dtype=lo.dtype)
    mask = free.astype(lo.dtype)
    newton = optx.Newton(rtol=1e-13, atol=1e-13)

    def margin_c(x):
        return vehicle_margin_constraints(scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1]), margin) - _EPS

    def one_active(j):
        cj = lambda x: margin_c(x)[j]  # noqa: E731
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

        sol = optx.root_find(residual, newton, jnp.concatenate([x_init, mu0[None]]), max_steps=50, throw=False)
        xx, mu = sol.value[:2], sol.value[2]
        # Second-order check: curvature of the Lagrangian along the constraint (both free).
        tangent = jnp.array([-1.0, 1.0]) * jax.grad(cj)(xx)[::-1]
        hess = jax.hessian(f)(xx) - mu * jax.hessian(cj)(xx)
        curved = jnp.where(jnp.all(free), tangent @ hess @ tangent > 0, True)
        ok = (sol.result == optx.RESULTS.successful) & (mu >= 0) & curved
        return xx, ok, sol.stats["num_steps"], x_init

    def both_active(x_init):
        sol = optx.root_find(lambda xx, _: margin_c(xx), newton, x_init, max_steps=_CORNER_STEPS[False], throw=False)
        xx = sol.value
        jac = jax.jacobian(margin_c)(xx)  # rows: grad c1, grad c2
        mu = jnp.linalg.solve(jac.T, jax.grad(f)(xx))  # singular: NaN, so not verified
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(mu >= 0) & jnp.all(free)
        return xx, ok, sol.stats["num_steps"], x_init

    # Each margin constraint's own solve: vmapped over the two, XLA rounds some of them differently (1e-16).
    ones = [one_active(0), one_active(1)]
    candidates = ones + [both_active(0.5 * (ones[0][0] + ones[1][0]))]
    turning = ()  # the full-space candidates' steady turns (beta, rho), checked against the nested solve
    if turn.constrained:
        turning = _turning_candidates(vehicle, f, margin_c, free, x_start, [o[0] for o in ones], newton, turn)
        candidates += [c[:4] for c in turning]
    xs = jnp.stack([x_start] + [c[0] for c in candidates])
    ok = jnp.stack([jnp.all(margin_c(x_start) >= 0)] + [c[1] for c in candidates])
    steps = jnp.stack([0] + [c[2] for c in candidates]).astype(jnp.int32)
    inits = jnp.stack([x_start] + [c[3] for c in candidates])
    n_plain = xs.shape[0] - len(turning)
    nan = jnp.full((n_plain, 2), jnp.nan, dtype=lo.dtype)
    ys = jnp.concatenate([nan] + [c[4][None] for c in turning]) if turning else nan
    checked = _checked_constraints(vehicle, margin, turn)

    def verified(x, y):
        inside = jnp.all(jnp.where(free, (x >= lo) & (x <= hi), x == x_start))
        c, d, status = checked(x)  # d, status: None without a turning constraint
        ok = inside & jnp.all(c >= -1e-12) & jnp.all(jnp.isfinite(x))
        if turn.constrained:
            # The nested solve's turn is the one the full-space Newton solved for (where it did).
            same = jnp.isnan(y[0]) | (jnp.abs(diameter_of_ratios(y) - d) <= 1e-8 * (1 + d))
            ok = ok & (status == 0) & same
        return ok

    valid = ok & jax.vmap(verified)(xs, ys)
    fs = jnp.where(valid, jax.vmap(f)(xs), jnp.inf)
    i = jnp.argmin(fs)
    x, n = xs[i], steps[i]
    rows = jnp.arange(max_outer + 1)[:, None]
    path = jnp.where(rows == 0, x_start, jnp.where(rows == 1, inits[i], x))
    return _result(vehicle, x, f, margin, valid[i], jnp.maximum(n, 1), 0, path, 0, False, lo, hi, free, max_boom,
                   turn)


def _checked_constraints(vehicle, margin, turn: TurnConstraint):
    """(cons(x), diameter, status) of one vehicle, the diameter by the nested solve with
    its checks of branch and stability: what a candidate is verified with (without a turning
    constraint the diameter is not solved here, and is None with its status)."""

    def fn(x):
        v = scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1])
        c = vehicle_margin_constraints(v, margin) - _EPS
        if not turn.constrained:
            return c, None, None
        d, status = turn.diameters(v, False)
        return jnp.concatenate([c, (turn.max_diameter - d - _EPS)[None]]), d, status

    return fn


def _turning_candidates(vehicle, f, margin_c, free, x_start, margin_optima, newton, turn: TurnConstraint):
    """The KKT points where the turning diameter is active, solved in the full space of the
    factors x and the steady turn's ratios y = (beta, rho) (`remus_jax._turning`): the
    steady-turn equations F(x, y) = 0 join the KKT system, so no solve is nested in a
    Newton step (the implicit function theorem is in the Jacobian of the joint system).

    - the diameter alone: `grad f + lambda F_x = 0`, `-mu grad c3 + F_y^T lambda = 0`,
      `F = 0`, `c3 = 0` (7 unknowns x, y, mu, lambda), with the curvature of the
      Lagrangian along the one-dimensional tangent of {F = 0, c3 = 0};
    - the diameter with c1 or c2: `c_i = 0`, `F = 0`, `c3 = 0` (4 unknowns x, y) from that
      margin constraint's own KKT point and its steady turn, the multipliers from `grad f = mu_i grad c_i +
      mu_3 grad c3`, grad c3 = -F_x^T F_y^-T d c3/dy the total derivative.

    c3 = max_diameter - diameter(y) - eps. **Returns:** a list of (x, ok, steps, x_init, y).
    """
    def rows(x, y):
        return turn_rows(scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1]), y, turn.rudder, turn.stall)

    def c3(y):
        return turn.max_diameter - diameter_of_ratios(y) - _EPS

    y_start = turn_ratios(vehicle, turn.rudder, turn.stall)  # the nominal vehicle's turn: x = (1, 1)
    dtype = x_start.dtype

    def alone():
        def lagrangian(x, y, mu, lam):
            return f(x) - mu * c3(y) + lam @ rows(x, y)

        def residual(z, _):
            x, y, mu, lam = z[:2], z[2:4], z[4], z[5:]
            gx, gy = jax.grad(lagrangian, argnums=(0, 1))(x, y, mu, lam)
            return jnp.concatenate([jnp.where(free, gx, x - x_start), gy, rows(x, y), c3(y)[None]])

        z0 = jnp.concatenate([x_start, y_start, jnp.zeros(3, dtype=dtype)])
        sol = optx.root_find(residual, newton, z0, max_steps=50, throw=False)
        x, y, mu, lam = sol.value[:2], sol.value[2:4], sol.value[4], sol.value[5:]
        # The constraints' Jacobian in (x, y), 3 x 4: its null vector is the tangent.
        Fx, Fy = jax.jacobian(rows, argnums=(0, 1))(x, y)
        jc = jnp.concatenate([jnp.concatenate([Fx, Fy], axis=1),
                              jnp.concatenate([jnp.zeros(2, dtype=dtype), jax.grad(c3)(y)])[None]])
        tangent = jnp.linalg.svd(jc)[2][-1]
        hess = jax.hessian(lambda w: lagrangian(w[:2], w[2:], mu, lam))(jnp.concatenate([x, y]))
        curved = jnp.where(jnp.all(free), tangent @ hess @ tangent > 0, True)
        ok = (sol.result == optx.RESULTS.successful) & (mu >= 0) & curved
        return x, ok, sol.stats["num_steps"], x_start, y

    def with_margin(i, x_init):  # i traced: both margin constraints in one vmapped (compiled) solve
        def residual(z, _):
            x, y = z[:2], z[2:]
            return jnp.concatenate([jnp.take(margin_c(x), i)[None], rows(x, y), c3(y)[None]])

        # The start's own steady turn: from the nominal one, Newton can leave for a spurious
        # root (negative factors) when the corner is near the start.
        y_init = turn_ratios(scaled_rudder(vehicle, area_scale=x_init[0], arm_scale=x_init[1]), turn.rudder, turn.stall)
        sol = optx.root_find(residual, newton, jnp.concatenate([x_init, y_init]), max_steps=_CORNER_STEPS[True],
                             throw=False)
        x, y = sol.value[:2], sol.value[2:]
        Fx, Fy = jax.jacobian(rows, argnums=(0, 1))(x, y)
        grad_c3 = -Fx.T @ jnp.linalg.solve(Fy.T, jax.grad(c3)(y))
        jac = jnp.stack([jax.grad(lambda xx: jnp.take(margin_c(xx), i))(x), grad_c3])
        mu = jnp.linalg.solve(jac.T, jax.grad(f)(x))  # singular: NaN, so not verified
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(mu >= 0) & jnp.all(free)
        return x, ok, sol.stats["num_steps"], x_init, y

    pair = jax.vmap(with_margin)(jnp.arange(2), jnp.stack(margin_optima))
    return [alone()] + [tuple(a[j] for a in pair) for j in range(2)]


@eqx.filter_jit
def _design_kkt_batch(vehicles, margins, lo, his, free, f, max_outer, max_boom, turns):
    # The whole padded batch: slicing it here would change the fusion of the designs (and their last bits).
    result, verified = jax.vmap(
        lambda v, m, hi, t: _design_kkt(v, m, lo, hi, free, f, max_outer, max_boom, t))(
        vehicles, margins, his, turns)
    return result, verified


#: What `_design_kkt_batch` returns, (DesignResult, verified), as a tree structure: its
#: exported program (remus_jax._aot) returns the leaves.
_KKT_OUT = jax.tree.structure((DesignResult(**{f.name: 0 for f in dataclasses.fields(DesignResult)}), 0))


def _check_margin(margin):
    """The margin(s): finite and >= 0; a float, or for a batch an array (numpy)."""
    check("margin", margin, "must be >= 0 (0 is the stability boundary)", lambda v: v >= 0)
    return np.asarray(margin, dtype=float)


def _prepare(margin, objective, area_bounds, arm_bounds):
    """The checked problem (numpy): margins, lower and upper bounds on the factors, which
    factors are free (weight > 0), and the objective in its `program_form`."""
    m = _check_margin(margin)
    objective = check_objective(objective)
    alo, ahi = check_bounds_pair("area_bounds", area_bounds)
    klo, khi = check_bounds_pair("arm_bounds", arm_bounds)
    w = objective.weights
    free = np.array([w[0] > 0, w[1] > 0])
    for i, (lo, hi, name) in enumerate(((alo, ahi, "area_bounds"), (klo, khi, "arm_bounds"))):
        if not free[i] and not lo <= 1.0 <= hi:
            raise ParameterError(name, "must contain 1 (the fixed nominal scale)", (lo, hi))
    dtype = jnp.result_type(float)
    arr = lambda x: np.asarray(x, dtype=dtype)  # noqa: E731  (numpy: concrete, so no eager program each)
    return arr(m), arr([alo, klo]), arr([ahi, khi]), free, program_form(objective)


def _turn(vehicles, max_turning_diameter, turning_rudder, shape=()):
    """The turning part of the problem, checked: `max_turning_diameter` (body lengths,
    > 0, or None: the diameter only reported) and `turning_rudder` (rad, in (0, the
    smallest maximum deflection]; None: each vehicle's maximum deflection), broadcast to
    the problems' `shape`. For a robust design `shape` is () and the rudder one per
    vehicle."""
    dtype = jnp.result_type(float)
    constrained = max_turning_diameter is not None
    if constrained:
        try:
            dmax = np.asarray(max_turning_diameter, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("max_turning_diameter", "must be a number of body lengths (or None)",
                                 max_turning_diameter) from None
        if not np.all(np.isfinite(dmax)) or np.any(dmax <= 0):
            raise ParameterError("max_turning_diameter", "must be finite and > 0 (body lengths)", dmax.tolist())
    else:
        dmax = np.asarray(math.inf)
    max_deflection = np.asarray(vehicles.rudder.max_deflection, dtype=float)
    if turning_rudder is None:
        rudder = max_deflection
    else:
        try:
            rudder = np.asarray(turning_rudder, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("turning_rudder", "must be a rudder angle in rad", turning_rudder) from None
        limit = float(np.min(max_deflection))
        if not np.all(np.isfinite(rudder)) or np.any(rudder <= 0) or np.any(rudder > limit * (1 + 1e-12)):
            raise ParameterError(
                "turning_rudder", f"must be > 0 and within the rudder's maximum deflection {math.degrees(limit):.4g} "
                f"deg ({limit:.6g} rad; Rudder.max_deflection; rad, not degrees)", rudder.tolist())
    try:
        dmax = np.broadcast_to(dmax, shape)
        rudder = np.broadcast_to(rudder, shape if shape else np.shape(max_deflection))
    except ValueError:
        raise ParameterError("max_turning_diameter, turning_rudder", f"must be one number or one per problem {shape}",
                             (np.shape(dmax), np.shape(rudder))) from None
    return TurnConstraint(max_diameter=np.asarray(dmax, dtype=dtype), rudder=np.asarray(rudder, dtype=dtype),
                          constrained=constrained, stall=has_stall(vehicles))


def _arm_upper(vehicles, lo, hi, free, max_boom):
    """The upper bound on the arm scale per vehicle (numpy, the batch's shape): the
    `arm_bounds` upper bound, or where `max_boom` (m) is given the factor that puts the
    rudders `max_boom` aft of the tail, `(tail - max_boom) / arm`, if smaller. Also the
    boom as a number (inf: no geometric bound)."""
    klo, khi = float(lo[1]), float(hi[1])
    arm = np.asarray(vehicles.rudder.arm, dtype=float)
    dtype = jnp.result_type(float)
    if max_boom is None:
        return np.full(arm.shape, khi), np.asarray(math.inf, dtype=dtype)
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
    return upper, np.asarray(boom, dtype=dtype)  # an array: a new boom compiles nothing new


def _with_arm_upper(hi, upper):
    """`hi` (2,) with its arm entry replaced: (2,) for one vehicle, (n, 2) for a batch (numpy)."""
    upper = np.asarray(upper, dtype=hi.dtype)
    return np.stack([np.broadcast_to(hi[0], upper.shape), upper], axis=-1)


def _no_thrust(f):
    """`f`, refusing a thrust or speed given after the vehicles (`optimise_rudder(v, T,
    margin=0.05)`, `optimise_rudder(v, T, 0.05)`) with a ParameterError that says how to
    call it, where Python would raise a bare TypeError about `margin`."""
    @functools.wraps(f)
    def wrapper(*args, **kwargs):
        if len(args) > 2 or (len(args) == 2 and "margin" in kwargs):
            raise ParameterError("thrust", f"{f.__name__} takes no thrust or speed: the margin (-max Re(lambda) L/U0) "
                                 "and the steady turning diameter (in body lengths) do not depend on the speed "
                                 "(docs/theory.md, \"Solved for the accelerations (Eq. 11, Eq. 12)\"); call "
                                 f"{f.__name__}(vehicles, margin, ...), the margin second or as margin=...",
                                 args[1] if len(args) > 2 else None)
        return f(*args, **kwargs)

    return wrapper


@_no_thrust
def optimise_rudder(
    vehicles: Vehicle,
    margin=0.0,
    *,
    objective: AbstractObjective = Relative(),
    area_bounds=(0.25, 4.0),
    arm_bounds=(0.25, 4.0),
    max_boom: float | None = None,
    max_turning_diameter=None,
    turning_rudder=None,
    solver: KKTNewton | AugmentedLagrangian = KKTNewton(),
    robust: bool = False,
    devices=None,
) -> DesignResult:
    """The minimal rudder change that gives straight-line stability with `margin` (and,
    optionally, still turns within a given steady diameter): for one problem, a batch of
    problems (one vmapped, jitted call), or one robust design for a batch of vehicles.

    **Arguments:**

    - `vehicles`: one vehicle (its rudder is the nominal design, factors 1, 1); or a batch
      (every leaf with one leading axis, `remus_jax.stack_vehicles`): a problem per
      vehicle, or with `robust=True` one design for all of them.
    - `margin` (>= 0): required `-max Re(lambda) L / U0` of the sway-yaw eigenvalues
      (0 is the stability boundary itself); one number, or a 1-D array of one per problem.
    - `objective`: the measure of change of the factors a (area) and k (arm), a value of
      `remus_jax.objectives`: `Relative()` (a - 1)^2 + (k - 1)^2 (default); `Log()`
      log(a)^2 + log(k)^2; `Area()` (a - 1)^2 with k = 1; `Arm()` (k - 1)^2 with a = 1;
      `Weighted(w_a, w_k)` w_a (a - 1)^2 + w_k (k - 1)^2.
    - `area_bounds`, `arm_bounds`: (lower, upper) on the factors, 0 < lower < upper.
    - `max_boom` (m, >= 0, or None): how far aft of the hull's tail (`Hull.tail`) the
      rudders may sit (on a boom); the arm scale's upper bound becomes
      `min(upper, (tail - max_boom) / arm)` (per problem; for a robust design the
      smallest over the batch). None (default): no geometric bound.
    - `max_turning_diameter` (body lengths, > 0, or None): the largest steady turning
      diameter allowed at `turning_rudder` (`remus_jax.steady_turning_diameter`,
      differentiated by the implicit function theorem); one number or one per problem.
      None (default): no turning constraint (the design's diameter is still reported).
    - `turning_rudder` (rad, in (0, `Rudder.max_deflection`]): the rudder angle of that
      turn, one number or one per problem; default the maximum deflection (full rudder).
    - `solver`: `remus_jax.KKTNewton()` (default: Newton on the KKT systems, with its
      `fallback`, an `AugmentedLagrangian`, where it cannot verify a design) or
      `remus_jax.AugmentedLagrangian(max_outer=..., max_inner=...)`; see the module
      docstring. Both take the turning constraint.
    - `robust`: False (default), or True for one rudder change that gives every vehicle
      of the batch `vehicles` the margin (and, with `max_turning_diameter`, a steady
      turning diameter within it): the constraints of all vehicles imposed together
      (evaluated vmapped) and solved by the augmented Lagrangian (`solver`, or a
      `KKTNewton`'s `fallback`); `margin`, `max_turning_diameter` and `turning_rudder`
      are then one number each (`turning_rudder` default each vehicle's maximum
      deflection).
    - `devices` (a batch of problems only): a list of JAX devices to split the batch across
      (`remus_jax._sharding.shard_batch`; see its caution for CPUs); by default it runs on
      the default device.

    A batch of problems is a batch of vehicles, or one vehicle with `margin`,
    `max_turning_diameter` or `turning_rudder` given as 1-D arrays (a grid of margins or
    diameters is one call); arrays and the batch must agree in length. Each problem gets
    its own design (and its own geometric arm bound with `max_boom`). With `KKTNewton` the
    problems whose Newton design cannot be verified are solved again, together, by the
    augmented Lagrangian.

    **Returns:** a `DesignResult`: scalar fields for one problem or a robust design (then
    `margin_achieved` is the smallest margin over the batch, `turning_diameter` the
    largest, `area`, `arm` and the geometry those of the first vehicle); for a batch of
    problems fields with the batch's leading axis (`result[i]` is problem i). When no
    design within the bounds meets the constraints, the design of largest margin within
    the bounds (with a turning constraint: among those that turn within the diameter; if
    none does, the one of smallest diameter), with `feasible=False` and `method`
    "max_margin".

    **Raises:** `remus_jax.ParameterError` naming the field; a thrust or speed given after
    the vehicles (`optimise_rudder(v, T, margin=0.05)`) names `thrust`: the design takes
    none (the margin and the diameter in body lengths do not depend on the speed).
    """
    m, lo, hi, free, f = _prepare(margin, objective, area_bounds, arm_bounds)
    general = general_solver(solver)
    if robust is not False and robust is not True:
        raise ParameterError("robust", "must be True or False", robust)
    if robust:
        if devices is not None:
            raise ParameterError("devices", "splits a batch of problems; a robust design is one problem", devices)
        return _robust(vehicles, m, lo, hi, free, f, general, max_boom, max_turning_diameter, turning_rudder)
    vehicles, n, one = _problems(vehicles, margin, max_turning_diameter, turning_rudder, "optimise_rudder")
    turns = _turn(vehicles, max_turning_diameter, turning_rudder, (n,))
    upper, boom = _arm_upper(vehicles, lo, hi, free, max_boom)
    return _solve(vehicles, np.broadcast_to(m, (n,)), lo, _with_arm_upper(hi, upper), turns, free, f, boom, devices,
                  solver, one)


# Batches are padded to at least this many problems (repeating the last): one problem
# and a small batch run the same compiled programs (each compiles for a while).
_MIN_BATCH = 8


@eqx.filter_jit
def _gather(tree, idx):
    # One compiled gather: item by item, eagerly, it would cost a dispatch per leaf.
    return jax.tree.map(lambda x: jnp.asarray(x)[idx], tree)


def _first(result, n: int, one: bool = False):
    """The first `n` items of a padded batch result, or with `one` its first item alone: taken
    on the host and put back (no program compiles for it)."""
    if not one and int(result.area_scale.shape[0]) == n:
        return result
    return jax.tree.map(lambda a: jax.device_put(a[0] if one else a[:n]), jax.device_get(result))


@eqx.filter_jit
def _scatter(result, idx, sub):
    return jax.tree.map(lambda a, b: a.at[idx].set(b[: idx.shape[0]]), result, sub)


def _take(tree, idx):
    """Items `idx` of a batch (numpy), padded to a power of two of at least `_MIN_BATCH`
    (repeating the last) so that few batch shapes compile."""
    full = pad_to_multiple(np.asarray(idx), max(_MIN_BATCH, 1 << int(idx.size - 1).bit_length()))
    return jax.tree.map(lambda x: np.asarray(x)[full], tree)


def _put(result, idx, sub):
    """`result` with items `idx` replaced by the first `len(idx)` items of `sub`."""
    return _scatter(result, jnp.asarray(idx), sub)


def _problems(vehicles, margins, max_turning_diameter, turning_rudder, where):
    """The batch of problems: the vehicles (one vehicle broadcast when only the margins
    or diameters vary, or when there is one problem), their number, and whether there is
    one problem (one vehicle and every input one number)."""
    check_vehicle(vehicles, where)
    count = batch_length(vehicles, "vehicles", single=True)
    single = count is None
    sizes = {} if single else {"vehicles": count}
    for name, value in (("margin", margins), ("max_turning_diameter", max_turning_diameter),
                        ("turning_rudder", turning_rudder)):
        nd = np.ndim(value) if value is not None else 0
        if nd > 1:
            raise ParameterError(name, "must be one number or a 1-D array of one per problem", np.shape(value))
        if nd == 1:
            sizes[name] = np.shape(value)[0]
    if len(set(sizes.values())) > 1:
        raise ParameterError(", ".join(sizes), "must agree on the number of problems", sizes)
    one = not sizes
    n = 1 if one else next(iter(sizes.values()))
    if n < 1:
        raise ParameterError(next(iter(sizes)), "must hold at least one problem", n)
    # numpy: the batch is padded and taken from concretely, no eager program per leaf
    vehicles = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (n,)) if single else np.asarray(x), vehicles)
    return vehicles, n, one


def _solve(vehicles, margins, lo, his, turns, free, f, boom, devices, solver, one=False):
    """A batch of checked problems (numpy): KKT Newton (or the augmented Lagrangian) for all, the
    augmented Lagrangian for those Newton cannot verify, the design of largest margin (or
    of smallest diameter) for those still without a design that meets the constraints.
    `one`: the batch is one problem, whose design is returned (scalar fields)."""
    free_static = tuple(bool(b) for b in np.asarray(free))
    general = general_solver(solver)
    max_outer, max_inner = general.max_outer, general.max_inner
    n = int(margins.shape[0])
    if n % _MIN_BATCH:  # a multiple of _MIN_BATCH: one problem compiles what a small batch does
        vehicles, margins, his, turns = _take((vehicles, margins, his, turns), np.arange(n))
    (sharded, sh_margins, sh_his, sh_turns), _ = shard_batch((vehicles, margins, his, turns), devices)
    statics = (free, f, max_outer)
    if isinstance(solver, AugmentedLagrangian):
        result = _first(_design_batch(sharded, sh_margins, lo, sh_his, *statics, max_inner, boom, sh_turns), n)
    else:
        result, verified = _aot.call("design_kkt", _design_kkt_batch, sharded, sh_margins, lo, sh_his, *statics, boom,
                                     sh_turns, out=_KKT_OUT)
        redo = np.flatnonzero(~np.asarray(verified)[:n])
        if one and not redo.size:  # the usual problem of one: a verified design, taken from the batch at once
            head = _first(result, 1, one=True)
            if bool(head.feasible):
                return head
        result = _first(result, n)
        if redo.size:  # solved again, together, by the augmented Lagrangian
            sub_v, sub_m, sub_h, sub_t = _take((vehicles, margins, his, turns), redo)
            again = _design_batch(sub_v, sub_m, lo, sub_h, *statics, max_inner, boom, sub_t)
            result = _put(result, redo, again)
    bad = np.flatnonzero(~np.asarray(result.feasible))
    if bad.size:  # no design found that meets the constraints: the design of largest margin (or smallest diameter)
        sub_v, sub_m, sub_h, sub_t = _take((vehicles, margins, his, turns), bad)
        result = _put(result, bad, _max_margin_batch(sub_v, sub_m, lo, sub_h, free_static, f, max_outer, boom,
                                                     sub_t))
    return _gather(result, 0) if one else result


def _robust(vehicles, m, lo, hi, free, f, general: AugmentedLagrangian, max_boom, max_turning_diameter,
            turning_rudder):
    """One design for every vehicle of a batch (`optimise_rudder(..., robust=True)`)."""
    _check_batch(vehicles, "optimise_rudder(robust=True)")
    if m.ndim != 0:
        raise ParameterError("margin", "must be one number for a robust design", np.shape(m))
    if max_turning_diameter is not None and np.ndim(max_turning_diameter) != 0:
        raise ParameterError("max_turning_diameter", "must be one number for a robust design",
                             np.shape(max_turning_diameter))
    if turning_rudder is not None and np.ndim(turning_rudder) != 0:
        raise ParameterError("turning_rudder", "must be one angle for a robust design", np.shape(turning_rudder))
    turn = _turn(vehicles, max_turning_diameter, turning_rudder)
    upper, boom = _arm_upper(vehicles, lo, hi, free, max_boom)
    hi = _with_arm_upper(hi, np.min(upper))
    result = _design_jit(vehicles, m, lo, hi, free, f, True, general.max_outer, general.max_inner, boom, turn)
    if bool(result.feasible):
        return result
    free_static = tuple(bool(b) for b in np.asarray(free))
    return _max_margin_jit(vehicles, m, lo, hi, free_static, f, True, general.max_outer, boom, turn)


def _check_batch(vehicles, where):
    check_vehicle(vehicles, where)
    batch_length(vehicles, "vehicles")
