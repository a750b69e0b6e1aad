"""Movable rudders (the paper's Fig. 13): one rudder area and two arm positions, a
cruise position that gives straight-line stability with a margin and a manoeuvring
position that turns within a given steady diameter, at least total change.

## The problem

The design variables are x = (a, k_c, k_m): the scale on the rudder area Sfin (one
rudder, so one area for both positions) and the scales on its arm xfin in the cruise and
the manoeuvring positions. With V(a, k) the vehicle of `remus_jax.scale_rudder`,

    minimise    (a - 1)^2 + (k_c - 1)^2 + (k_m - 1)^2        (the total change)
    subject to  margin(V(a, k_c)) >= M                        (cruise: c1, c2 >= 0)
                diameter(V(a, k_m)) <= D                      (manoeuvre: c3 >= 0)
                lo <= a, k_c, k_m <= hi

The measure is the design's "relative" measure of change (`remus_jax.optimise_rudder`)
of the area plus that of both arms. The margin constraint is the shifted Routh-Hurwitz
pair (c1, c2) of `remus_jax._stability.margin_constraints` (exact and smooth); the diameter is the
steady turning diameter at the rudder angle `turning_rudder` (body lengths,
`remus_jax.steady_turning_diameter`). The manoeuvring position need not be straight-line
stable: a vehicle that turns is steered.

## The solver

The diameter is that of the steady turn, the ratios y = (beta, rho) = (v/u, r L/u) that
solve the sway and yaw rows F(x, y) = 0 of Eq. 11 (`remus_jax._turning`). As in the
turning-constrained design (`remus_jax._design._rudder`), the KKT systems are solved in
the full space of (x, y), so no solve is nested in a Newton step: with multipliers mu >= 0
of the inequalities g = (c1, c2, c3) and lambda of F, and an active set A,

    grad_x (f - mu.g + lambda.F) = 0,   grad_y (-mu.g + lambda.F) = 0,   F = 0,
    g_j = 0 (j in A),   mu_j = 0 (j not in A)

(10 equations, 10 unknowns; a factor held at a bound replaces its stationarity row by
x_i = bound). The default solver (`KKTNewton()`; `method` "kkt_newton") solves this system by
`optimistix.Newton` for every active set of (c1, c2, c3) at once (one vmapped solve over
the 8 sets), each from the nominal design and its steady turn, multipliers 0. A candidate is **verified**
when Newton converged, its multipliers are >= 0, it lies in the bounds, its margin
recomputed from the eigenvalues is at least M, its steady turn recomputed by the checked
solve (`TurnConstraint.diameters`: the stable turn with the rudder) is the one Newton
found and turns within D, and the Lagrangian curves upwards on the tangent space of its
active constraints. The verified candidate of least change is the design.

Where none verifies (an optimum on a bound, or no design that meets both constraints),
the problem is solved by the package's augmented Lagrangian (`remus_jax._design.
_optimiser`, L-BFGS subproblems, bounds by a change of variables) and its answer
polished by the same KKT Newton with the active set it found (constraints within 1e-7,
factors within 1e-7 of the span of a bound held there; bound multipliers of the right
sign checked): `method` "augmented_lagrangian". Whatever the path, the returned design's
margins and diameters are recomputed, and `feasible` says whether they meet M and D;
when no design is found that meets them the augmented Lagrangian's last iterate is
returned with `feasible` and `converged` False.
"""


from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._errors import ParameterError
from .._stability import vehicle_margin, vehicle_margin_constraints
from .._results import Result, finite_or_none, result_field
from .._turning import diameter_of_ratios, turn_ratios, turn_rows
from .._vehicle import Vehicle, scaled_rudder
from .._validate import check_bounds_pair, check_single
from ._optimiser import AugmentedLagrangian, KKTNewton, augmented_lagrangian, general_solver
from ._rudder import DESIGN_METHODS, _arm_upper, _check_margin, _turn

__all__ = ["MOVABLE_CONSTRAINTS", "MovableDesign", "movable_rudder"]

#: The constraints of a movable-rudder design, in the order of `MovableDesign.active`.
MOVABLE_CONSTRAINTS = ("cruise_margin", "manoeuvre_turning_diameter", "area_lower", "area_upper",
                       "cruise_arm_lower", "cruise_arm_upper", "manoeuvre_arm_lower", "manoeuvre_arm_upper")

_EPS = 1e-10  # the constraints are kept this far inside, as in optimise_rudder
_ACTIVE = 1e-7  # a constraint (relative to D for the diameter) or bound (of the span) within this is active
_MASKS = np.array([[(j >> b) & 1 for b in range(3)] for j in range(8)], dtype=bool)  # every active set of g


class MovableDesign(Result):
    """A movable-rudder design from `movable_rudder` (scalar arrays).

    `area_scale` (one area for both positions), `cruise_arm_scale`,
    `manoeuvre_arm_scale` (scales on the nominal Sfin, xfin); `area` (m^2),
    `cruise_arm`, `manoeuvre_arm` (m); `change` the total change (a - 1)^2 + (k_c - 1)^2
    + (k_m - 1)^2; `margin` and `max_turning_diameter` (body lengths) the requirements,
    `turning_rudder` (rad) the rudder angle of the turn.

    Each mode recomputed: `cruise_margin`, `manoeuvre_margin` (-max Re(lambda) L / U0
    from the eigenvalues; > 0 straight-line stable), `cruise_turning_diameter`,
    `manoeuvre_turning_diameter` (steady, at `turning_rudder`, body lengths) and their
    `remus_jax.Status` codes `cruise_turning_status`, `manoeuvre_turning_status`
    (a diameter means nothing unless 0). `feasible`: the cruise margin at least `margin`
    and the manoeuvring turn solved and within `max_turning_diameter`; `converged`: the
    design was verified as a KKT point (module docstring) and is feasible. `method` 0
    where the KKT Newton candidates gave the design, 1 where the augmented Lagrangian
    (polished) did; `iterations` its Newton steps (for the augmented Lagrangian, its
    outer iterations). `active` (8,) which of `MOVABLE_CONSTRAINTS` hold with equality.

    Geometry: `tail` (m) the hull's tail, `cruise_aft_of_tail`, `manoeuvre_aft_of_tail`
    (m, > 0 on an extension beyond the hull), `arm_scale_upper` the arm scales' upper
    bound in force (`max_boom`), `max_boom` (m; inf without a geometric bound).
    """

    _SHAPE_FIELD: ClassVar[str] = "area_scale"

    area_scale: Any
    area: Any
    change: Any
    margin: Any
    max_turning_diameter: Any
    turning_rudder: Any = result_field(("turning_rudder_deg", "deg"))
    cruise_arm_scale: Any = result_field("cruise/arm_scale")
    cruise_arm: Any = result_field("cruise/arm")
    cruise_aft_of_tail: Any = result_field("cruise/aft_of_tail")
    cruise_margin: Any = result_field("cruise/margin", ("cruise/straight_line_stable", lambda m: m > 0))
    cruise_turning_diameter: Any = result_field("cruise/turning_diameter", valid="cruise_turning_status")
    cruise_turning_status: Any = result_field("cruise/turning_status", status=True)
    manoeuvre_arm_scale: Any = result_field("manoeuvre/arm_scale")
    manoeuvre_arm: Any = result_field("manoeuvre/arm")
    manoeuvre_aft_of_tail: Any = result_field("manoeuvre/aft_of_tail")
    manoeuvre_margin: Any = result_field("manoeuvre/margin", ("manoeuvre/straight_line_stable", lambda m: m > 0))
    manoeuvre_turning_diameter: Any = result_field("manoeuvre/turning_diameter", valid="manoeuvre_turning_status")
    manoeuvre_turning_status: Any = result_field("manoeuvre/turning_status", status=True)
    feasible: Any
    converged: Any
    method: Any = result_field(("method", lambda m: DESIGN_METHODS[int(m)]))
    iterations: Any
    active: Any = result_field(("active_constraints", lambda a: [c for c, on in zip(MOVABLE_CONSTRAINTS, np.asarray(a))
                                                                 if on]))
    tail: Any
    arm_scale_upper: Any
    max_boom: Any = result_field(("max_boom", finite_or_none))

    def vehicles(self, vehicle: Vehicle):
        """`(cruise, manoeuvre)`: `vehicle` with its rudder in each position (its nominal
        rudder scaled by this design), for simulations of either mode."""
        a = float(self.area_scale)
        return (scaled_rudder(vehicle, area_scale=a, arm_scale=float(self.cruise_arm_scale)),
                scaled_rudder(vehicle, area_scale=a, arm_scale=float(self.manoeuvre_arm_scale)))


class _Problem(eqx.Module):
    """The movable-rudder problem of one vehicle: its pieces as functions of x = (a, k_c,
    k_m) and the manoeuvring turn's ratios y."""

    vehicle: Vehicle
    margin: Any
    turn: Any
    lo: Any
    hi: Any

    def modes(self, x):
        return (scaled_rudder(self.vehicle, area_scale=x[0], arm_scale=x[1]),
                scaled_rudder(self.vehicle, area_scale=x[0], arm_scale=x[2]))

    @staticmethod
    def f(x):
        return jnp.sum((x - 1.0) ** 2)

    def g(self, x, y):
        """(c1, c2, c3) >= 0: the cruise margin's Routh-Hurwitz pair, the diameter's slack."""
        cruise, _ = self.modes(x)
        c = vehicle_margin_constraints(cruise, self.margin) - _EPS
        return jnp.concatenate([c, (self.turn.max_diameter - diameter_of_ratios(y) - _EPS)[None]])

    def F(self, x, y):
        """The sway and yaw rows of Eq. 11 of the manoeuvring vehicle at the ratios y."""
        _, manoeuvre = self.modes(x)
        return turn_rows(manoeuvre, y, self.turn.rudder, self.turn.stall)

    def y_of(self, x):
        """The manoeuvring turn's ratios by Newton (no checks): a start."""
        return turn_ratios(self.modes(x)[1], self.turn.rudder, self.turn.stall)

    def nested(self, x):
        """cons(x) >= 0 for the augmented Lagrangian: the diameter by the nested Newton
        solve, differentiated by the implicit function theorem."""
        return self.g(x, self.y_of(x))

    def lagrangian(self, x, y, mu, lam):
        return self.f(x) - mu @ self.g(x, y) + lam @ self.F(x, y)


def _split(z):
    return z[:3], z[3:5], z[5:8], z[8:10]


def _kkt_parts(p: _Problem, z):
    """(grad_(x, y) of the Lagrangian (5,), F (2,), g (3,)) at z = (x, y, mu, lambda): the
    pieces of the KKT system, before its active set is applied."""
    x, y, mu, lam = _split(z)
    gx, gy = jax.grad(p.lagrangian, argnums=(0, 1))(x, y, mu, lam)
    return jnp.concatenate([gx, gy]), p.F(x, y), p.g(x, y)


def _kkt_residual(p: _Problem):
    def residual(z, args):
        mask, fixed, x_fix = args
        grad, F, g = _kkt_parts(p, z)
        return jnp.concatenate([jnp.where(fixed, z[:3] - x_fix, grad[:3]), grad[3:], F, jnp.where(mask, g, z[5:8])])

    return residual


def _solve(p: _Problem, x, y, mask, fixed, x_fix):
    """Newton on the KKT system of active set `mask` from (x, y), multipliers 0."""
    z0 = jnp.concatenate([x, y, jnp.zeros(5, dtype=x.dtype)])
    sol = optx.root_find(_kkt_residual(p), optx.Newton(rtol=1e-13, atol=1e-13), z0, args=(mask, fixed, x_fix),
                         max_steps=50, throw=False)
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(sol.value))
    return sol.value, ok, sol.stats["num_steps"]


def _verified(p: _Problem, z, ok, mask, fixed):
    """Whether the KKT point z (of active set `mask`, factors `fixed` at a bound) is a
    verified minimum: see the module docstring."""
    x, y, mu, _ = _split(z)
    span = p.hi - p.lo
    inside = jnp.all((x >= p.lo - 1e-12 * span) & (x <= p.hi + 1e-12 * span))
    # One forward-mode Jacobian of the KKT pieces gives the Hessian of the Lagrangian in
    # (x, y) and the constraints' Jacobians (what Newton differentiated).
    (grad, _, _), tangent = jax.linearize(lambda z: _kkt_parts(p, z), z)
    d_grad, d_F, d_g = (a.T for a in jax.vmap(tangent)(jnp.eye(z.shape[0], dtype=z.dtype)))
    gx = grad[:3]
    at_lo = fixed & (jnp.abs(x - p.lo) <= _ACTIVE * span)
    at_hi = fixed & (jnp.abs(x - p.hi) <= _ACTIVE * span)
    tol = 1e-9 * (1 + jnp.max(jnp.abs(gx)))
    # A factor held at a bound: the bound's multiplier (the stationarity row's residual) >= 0.
    bounds_ok = jnp.all(jnp.where(at_lo, gx >= -tol, True) & jnp.where(at_hi, gx <= tol, True)
                        & jnp.where(fixed, at_lo | at_hi, True))
    multipliers_ok = jnp.all(jnp.where(mask, mu >= 0, True))
    cruise, manoeuvre = p.modes(x)
    margin_ok = jnp.all(vehicle_margin_constraints(cruise, p.margin) - _EPS >= -1e-12)
    d, status = p.turn.diameters(manoeuvre, False)
    same = jnp.abs(diameter_of_ratios(y) - d) <= 1e-8 * (1 + d)
    turn_ok = (status == 0) & same & (p.turn.max_diameter - d - _EPS >= -1e-12)
    # Second order: the Lagrangian's Hessian in (x, y) on the tangent space of the active
    # constraints, F and the held factors (P the projector onto it).
    hess = d_grad[:, :5]
    eye = jnp.eye(5, dtype=x.dtype)
    jac = jnp.concatenate([d_g[:, :5] * mask[:, None], d_F[:, :5], eye[:3] * fixed[:, None]])
    proj = eye - jnp.linalg.pinv(jac, rtol=1e-10) @ jac
    curved = jnp.min(jnp.linalg.eigvalsh(proj @ hess @ proj + (eye - proj))) > 0
    return ok & inside & bounds_ok & multipliers_ok & margin_ok & turn_ok & curved


def _candidates(p: _Problem):
    """Every active set of (c1, c2, c3) from the nominal design, no factor held: the best
    verified candidate. **Returns:** (x, y, verified, steps)."""
    x0 = jnp.ones(3, dtype=p.lo.dtype)
    y0 = p.y_of(x0)
    masks = jnp.asarray(_MASKS)
    none = jnp.zeros(3, dtype=bool)

    def one(mask):
        z, ok, steps = _solve(p, x0, y0, mask, none, x0)
        return z, _verified(p, z, ok, mask, none), steps

    zs, valid, steps = jax.vmap(one)(masks)
    fs = jnp.where(valid, jax.vmap(lambda z: p.f(z[:3]))(zs), jnp.inf)
    i = jnp.argmin(fs)
    return zs[i, :3], zs[i, 3:5], valid[i], steps[i]


def _fallback(p: _Problem, max_outer, max_inner):
    """The augmented Lagrangian, polished by the KKT Newton on the active set it found.
    **Returns:** (x, verified, outer iterations)."""
    x0 = jnp.ones(3, dtype=p.lo.dtype)
    free = jnp.ones(3, dtype=bool)
    x, k, done, _, _ = augmented_lagrangian(p.f, p.nested, p.lo, p.hi, free, x0, max_outer=max_outer,
                                            max_inner=max_inner, feas_tol=1e-12, xtol=1e-10)
    y = p.y_of(x)
    span = p.hi - p.lo
    scale = jnp.array([1.0, 1.0, p.turn.max_diameter], dtype=x.dtype)  # c1, c2 per body length; c3 relative to D
    mask = p.g(x, y) <= _ACTIVE * scale
    at_lo, at_hi = jnp.abs(x - p.lo) <= _ACTIVE * span, jnp.abs(x - p.hi) <= _ACTIVE * span
    fixed = at_lo | at_hi
    x_fix = jnp.where(at_lo, p.lo, jnp.where(at_hi, p.hi, x))
    x = jnp.where(fixed, x_fix, x)
    z, ok, _ = _solve(p, x, y, mask, fixed, x_fix)
    polished = _verified(p, z, ok, mask, fixed)
    return jnp.where(polished, z[:3], x), polished | done, k


def _result(p: _Problem, x, verified, method, iterations, max_boom):
    cruise, manoeuvre = p.modes(x)
    mc, mm = vehicle_margin(cruise), vehicle_margin(manoeuvre)
    dc, sc = p.turn.diameters(cruise, False)
    dm, sm = p.turn.diameters(manoeuvre, False)
    feasible = (mc >= p.margin) & (sm == 0) & (dm <= p.turn.max_diameter)
    span = p.hi - p.lo
    on_lo, on_hi = jnp.abs(x - p.lo) <= 1e-8 * span, jnp.abs(x - p.hi) <= 1e-8 * span
    active = jnp.stack([
        jnp.abs(mc - p.margin) <= _ACTIVE,
        (sm == 0) & (jnp.abs(dm - p.turn.max_diameter) <= _ACTIVE * p.turn.max_diameter),
        on_lo[0], on_hi[0], on_lo[1], on_hi[1], on_lo[2], on_hi[2],
    ])
    dtype = x.dtype
    return MovableDesign(
        area_scale=x[0], cruise_arm_scale=x[1], manoeuvre_arm_scale=x[2], area=cruise.rudder.area,
        cruise_arm=cruise.rudder.arm, manoeuvre_arm=manoeuvre.rudder.arm, change=p.f(x),
        margin=jnp.asarray(p.margin, dtype), max_turning_diameter=jnp.asarray(p.turn.max_diameter, dtype),
        turning_rudder=jnp.asarray(p.turn.rudder, dtype), cruise_margin=mc, manoeuvre_margin=mm,
        cruise_turning_diameter=dc, manoeuvre_turning_diameter=dm, cruise_turning_status=sc,
        manoeuvre_turning_status=sm, feasible=feasible, converged=verified & feasible,
        method=jnp.asarray(method, jnp.int32), iterations=jnp.asarray(iterations, jnp.int32), active=active,
        tail=cruise.hull.tail, cruise_aft_of_tail=cruise.aft_of_tail, manoeuvre_aft_of_tail=manoeuvre.aft_of_tail,
        arm_scale_upper=p.hi[1], max_boom=jnp.asarray(max_boom, dtype),
    )


@eqx.filter_jit
def _kkt_design(p: _Problem, max_boom):
    x, _, verified, steps = _candidates(p)
    x = jnp.where(verified, x, jnp.ones_like(x))
    return _result(p, x, verified, 0, steps, max_boom), verified


@eqx.filter_jit
def _al_design(p: _Problem, max_boom, max_outer, max_inner):
    x, verified, k = _fallback(p, max_outer, max_inner)
    return _result(p, x, verified, 1, k, max_boom)


def movable_rudder(vehicle: Vehicle, margin: float = 0.0, *, max_turning_diameter: float,
                   turning_rudder: float | None = None, area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0),
                   max_boom: float | None = None,
                   solver: KKTNewton | AugmentedLagrangian = KKTNewton()) -> MovableDesign:
    """Movable rudders (the paper's Fig. 13): the least total change of one rudder area
    and two arm positions such that the cruise position is straight-line stable with
    `margin` and the manoeuvring position turns within `max_turning_diameter` (the module
    docstring states the problem, the measure and the solver).

    **Arguments:**

    - `vehicle`: one vehicle; its rudder is the nominal design (scales 1, 1, 1).
    - `margin` (>= 0): the cruise position's required `-max Re(lambda) L / U0`.
    - `max_turning_diameter` (body lengths, > 0): the manoeuvring position's largest
      steady turning diameter at `turning_rudder`.
    - `turning_rudder` (rad, in (0, `Rudder.max_deflection`]): the rudder angle of that
      turn; default the maximum deflection (full rudder).
    - `area_bounds`, `arm_bounds`: (lower, upper) on the area scale and on both arm
      scales; `max_boom` (m or None) bounds both arms by geometry, as in
      `optimise_rudder`; `solver` as for `optimise_rudder`: `KKTNewton()` (the default:
      the KKT candidates, then its `fallback` where none verifies) or
      `AugmentedLagrangian(...)`: its design (polished as the module docstring says)
      without the KKT candidates first.

    **Returns:** a `MovableDesign`, both modes recomputed (`feasible` False where no
    design was found that meets both requirements).
    """
    check_single(vehicle, "movable_rudder")
    general = general_solver(solver)
    if np.ndim(margin) != 0:
        raise ParameterError("margin", "must be one number", np.shape(margin))
    m = float(_check_margin(margin))
    if max_turning_diameter is None or np.ndim(max_turning_diameter) != 0:
        raise ParameterError("max_turning_diameter", "must be one number of body lengths (the manoeuvring "
                             "position's limit)", max_turning_diameter)
    if turning_rudder is not None and np.ndim(turning_rudder) != 0:
        raise ParameterError("turning_rudder", "must be one angle (rad)", np.shape(turning_rudder))
    turn = _turn(vehicle, max_turning_diameter, turning_rudder)
    alo, ahi = check_bounds_pair("area_bounds", area_bounds)
    klo, khi = check_bounds_pair("arm_bounds", arm_bounds)
    dtype = jnp.result_type(float)
    lo2, hi2 = np.array([alo, klo]), np.array([ahi, khi])
    upper, boom = _arm_upper(vehicle, lo2, hi2, np.array([True, True]), max_boom)
    upper = float(upper)
    lo = jnp.asarray([alo, klo, klo], dtype)
    hi = jnp.asarray([ahi, upper, upper], dtype)
    p = _Problem(vehicle=vehicle, margin=jnp.asarray(m, dtype), turn=turn, lo=lo, hi=hi)
    if isinstance(solver, KKTNewton):
        result, verified = _kkt_design(p, boom)
        if bool(verified):
            return result
    return _al_design(p, boom, general.max_outer, general.max_inner)
